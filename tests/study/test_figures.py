"""make_figures: every figure drawn from a contract-shaped results directory, valid files, skips.

The results directory is synthetic but follows /work/notes/study_contract.md exactly (names,
dimensions, units), with plausible magnitudes for the reference vehicle at V = 6 m/s.
:func:`write_results` is also used by test_report.py and conftest.py (``synthetic_results``,
the directory drawn once for this file, test_report.py and test_report_browser.py).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from robustmbs.errors import InputError
from robustmbs.study._figures import FIGURE_NAMES, FigureFiles, make_figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PDF_MAGIC = b"%PDF-"

D_INIT = [2217.0, 318.0]
D_OPT = [702.0, 655.0]
V = 6.0


def _stats(G: np.ndarray, solver: str) -> dict:
    """The contract's per-design block, from samples G [n, 2] with normal-theory 95 % intervals."""
    n = G.shape[0]
    m, v = G.mean(axis=0), G.var(axis=0, ddof=1)
    se_m = np.sqrt(v / n)
    se_v = v * np.sqrt(2.0 / (n - 1))
    y = np.sum(G**2, axis=1)
    D, se_D = y.mean(), y.std(ddof=1) / np.sqrt(n)
    return {
        "n_samples": n, "n_failed": 0,
        "mean_G": m.tolist(), "mean_G_ci": np.stack([m - 1.96 * se_m, m + 1.96 * se_m], axis=1).tolist(),
        "var_G": v.tolist(), "var_G_ci": np.stack([v - 1.96 * se_v, v + 1.96 * se_v], axis=1).tolist(),
        "D": float(D), "D_ci": [float(D - 1.96 * se_D), float(D + 1.96 * se_D)], "solver": solver,
    }


def _running(G: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    y = np.sum(G**2, axis=1)
    D = np.array([y[:k].mean() for k in n])
    se = np.array([y[:k].std(ddof=1) / np.sqrt(k) for k in n])
    return D, D - 1.96 * se, D + 1.96 * se


def write_results(out: Path, *, drop: tuple[str, ...] = (), keep: tuple[str, ...] | None = None) -> dict:
    """Write summary.json, study.nc and table1.* into ``out``.

    ``drop`` leaves variables out of study.nc; ``keep`` (if given) leaves out all but those,
    so that a test about one figure draws only that one (each figure costs ~0.5 s).
    """
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(12345)
    # road: spectral representation of ISO 8608 class D, S(f) = Gd(f/V)/V in the band (0.011 V, 2.83 V) Hz
    dt, T = 0.01, 100.0
    t = np.arange(0.0, T, dt)
    f_road = np.fft.rfftfreq(t.size, dt)
    band = (f_road >= 0.011 * V) & (f_road <= 2.83 * V)
    target = np.zeros_like(f_road)
    target[band] = 1024e-6 * (f_road[band] / V / 0.1) ** -2.0 / V
    df = f_road[1] - f_road[0]
    phase = rng.uniform(0.0, 2.0 * np.pi, f_road.size)
    z = np.fft.irfft(np.sqrt(target * df / 2.0) * np.exp(1j * phase) * t.size, n=t.size)
    Z = np.fft.rfft(z)
    estimate = 2.0 * np.abs(Z) ** 2 * dt / t.size
    # seat accelerations: a body mode near 1.2 Hz and a seat mode near 4 Hz
    f_acc = np.linspace(0.0, 40.0, 401)

    def psd(scale: float) -> np.ndarray:
        body = 1.0 / np.abs(1 - (f_acc / 1.2) ** 2 + 0.6j * f_acc / 1.2)
        h = body + 0.6 / np.abs(1 - (f_acc / 4.0) ** 2 + 0.5j * f_acc / 4.0)
        return scale * 0.05 * h**2 * (1e-3 + f_acc**2) / (1.0 + f_acc**2)

    acc_init = np.stack([psd(1.0), psd(1.2)])
    acc_opt = np.stack([psd(0.7), psd(0.72)])
    f_w = np.geomspace(0.1, 400.0, 300)
    wk = np.where(f_w < 4.0, 0.5 * np.sqrt(1.0 + (f_w / 2.0) ** 2) / np.sqrt(1.0 + (0.4 / f_w) ** 4), 4.0 / f_w)
    # cost map: a bowl with its minimum near the optimum
    d3 = np.linspace(200.0, 4000.0, 9)
    d5 = np.linspace(100.0, 2000.0, 8)
    A, B = np.meshgrid(d3, d5, indexing="ij")
    bias2 = 0.93 + 0.25 * ((A - D_OPT[0]) / 1500.0) ** 2 + 0.15 * ((B - D_OPT[1]) / 800.0) ** 2
    var = 0.017 + 0.01 * ((A - D_OPT[0]) / 3000.0) ** 2 + 0.005 * ((B - D_OPT[1]) / 1500.0) ** 2
    D = bias2 + var
    # Monte Carlo samples of G [m/s^2]
    G_init = rng.normal([0.82, 0.90], np.sqrt([1.2e-2, 1.7e-2]), size=(400, 2))
    G_opt = rng.normal([0.68, 0.69], np.sqrt([7.8e-3, 9.1e-3]), size=(400, 2))
    G_init_time = G_init[:24] * 1.01
    G_opt_time = G_opt[:24] * 0.99
    conv_n = np.unique(np.geomspace(10, 400, 16).astype(int))
    ci, cil, cih = _running(G_init, conv_n)
    co, col, coh = _running(G_opt, conv_n)
    levels = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    rob_d = np.stack([700.0 + 30.0 * levels, 660.0 - 20.0 * levels], axis=1)
    rob_D = 0.95 + 0.02 * levels**2
    rob_ref = rob_D + 0.004 * (levels - 1.0) ** 2

    m2s4 = {"units": "m^2 s^-4"}
    ds = xr.Dataset(
        {
            "road_t": ("t_road", t, {"units": "s", "long_name": "time"}),
            "road_z": ("t_road", z, {"units": "m", "long_name": "front-left road elevation"}),
            "road_f": ("f_road", f_road, {"units": "Hz"}),
            "road_psd_target": ("f_road", target, {"units": "m^2/Hz"}),
            "road_psd_estimate": ("f_road", estimate, {"units": "m^2/Hz"}),
            "acc_f": ("f_acc", f_acc, {"units": "Hz"}),
            "acc_psd_init": (("point", "f_acc"), acc_init, {"units": "(m/s^2)^2/Hz"}),
            "acc_psd_opt": (("point", "f_acc"), acc_opt, {"units": "(m/s^2)^2/Hz"}),
            "acc_psd_init_freq": (("point", "f_acc"), acc_init * 0.97, {"units": "(m/s^2)^2/Hz"}),
            "acc_psd_opt_freq": (("point", "f_acc"), acc_opt * 0.97, {"units": "(m/s^2)^2/Hz"}),
            "weight_f": ("f_w", f_w, {"units": "Hz"}),
            "weight_wk": ("f_w", wk, {"units": "1"}),
            "map_d3": ("d3", d3, {"units": "N s/m"}),
            "map_d5": ("d5", d5, {"units": "N s/m"}),
            "map_D": (("d3", "d5"), D, m2s4),
            "map_D_stderr": (("d3", "d5"), 0.01 * D, m2s4),
            "map_var": (("d3", "d5"), var, m2s4),
            "map_bias2": (("d3", "d5"), bias2, m2s4),
            "G_init": (("sample", "g"), G_init, {"units": "m/s^2"}),
            "G_opt": (("sample", "g"), G_opt, {"units": "m/s^2"}),
            "G_init_time": (("sample_time", "g"), G_init_time, {"units": "m/s^2"}),
            "G_opt_time": (("sample_time", "g"), G_opt_time, {"units": "m/s^2"}),
            "conv_n": ("conv", conv_n),
            "conv_D_init": ("conv", ci, m2s4), "conv_D_init_lo": ("conv", cil, m2s4),
            "conv_D_init_hi": ("conv", cih, m2s4),
            "conv_D_opt": ("conv", co, m2s4), "conv_D_opt_lo": ("conv", col, m2s4),
            "conv_D_opt_hi": ("conv", coh, m2s4),
            "rob_level": ("level", levels),
            "rob_d_opt": (("level", "design"), rob_d, {"units": "N s/m"}),
            "rob_D_opt": ("level", rob_D, m2s4), "rob_D_opt_lo": ("level", rob_D - 0.01, m2s4),
            "rob_D_opt_hi": ("level", rob_D + 0.01, m2s4),
            "rob_D_ref": ("level", rob_ref, m2s4), "rob_D_ref_lo": ("level", rob_ref - 0.01, m2s4),
            "rob_D_ref_hi": ("level", rob_ref + 0.01, m2s4),
        },
        coords={"point": ["P1", "P2"], "g": ["G1", "G2"], "design": ["d3", "d5"]},
        attrs={"d_init": D_INIT, "d_opt": D_OPT, "V": V, "V_units": "m/s", "d_units": "N s/m"},
    )
    if keep is not None:
        drop = (*drop, *(v for v in ds.data_vars if v not in keep))
    ds = ds.drop_vars(list(drop))
    # netCDF-3 through scipy, as the results store writes: h5netcdf alone cannot write (no h5py)
    ds.to_netcdf(out / "study.nc", engine="scipy", format="NETCDF3_64BIT")

    summary = {
        "name": "synthetic <study> & co",  # markup characters: the report must escape them
        "V": V,
        "V_calibration": {"method": "bisection on mean G1 at d_init (frequency domain)", "target_G1": 0.82,
                          "achieved_G1": 0.8203, "bracket_m_s": [3.0, 12.0]},
        "d_init": D_INIT, "d_opt": D_OPT, "target": [0.0, 0.0],
        "init": _stats(G_init, "frequency"), "opt": _stats(G_opt, "frequency"),
        "init_time": _stats(G_init_time, "nonlinear"), "opt_time": _stats(G_opt_time, "nonlinear"),
        "time_vs_frequency": {"samples": 24, "mean_relative_difference": [[0.01, 0.01], [-0.01, -0.01]]},
        "budget": {"n_samples": 400, "n_samples_time": 24, "map_grid": [9, 8], "T_s": 100.0},
        "seed": 20240501,
        "timings_s": {"calibration": 12.5, "cost_map": 340.2, "optimise": 55.0, "verify_time": 610.7,
                      "robustness": 410.1},
        "paper": {"init": {"mean_G": [0.82, 0.90], "var_G": [1.2e-2, 1.7e-2]},
                  "opt": {"mean_G": [0.68, 0.69], "var_G": [7.8e-3, 9.1e-3]}, "d_opt": [665, 669]},
        "robustness": {"levels": levels.tolist(), "reference_level": 1.0, "d_opt": rob_d.tolist(),
                       "D_opt": rob_D.tolist(), "D_opt_ci": np.stack([rob_D - 0.01, rob_D + 0.01], -1).tolist(),
                       "D_ref": rob_ref.tolist(), "D_ref_ci": np.stack([rob_ref - 0.01, rob_ref + 0.01], -1).tolist(),
                       "regret": (rob_ref - rob_D).tolist()},
        "optimisation": {"method": "Nelder-Mead", "success": True, "nfev": 41, "neighbour_step": 0.05,
                         "is_local_minimum": True},
        "distinguishable": True,
        "versions": {"robustmbs": "0.1.0", "numpy": np.__version__},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    (out / "table1.md").write_text("| | initial | optimal |\n|---|---|---|\n", encoding="utf-8")
    (out / "table1.csv").write_text("quantity,initial,optimal\n", encoding="utf-8")
    return summary


@pytest.fixture(scope="module")
def results(synthetic_results) -> tuple[Path, FigureFiles]:
    # write_results(out) and make_figures(out), drawn once for this file, test_report.py and
    # test_report_browser.py (tests/study/conftest.py); the tests here only read it
    out, _, files, _ = synthetic_results
    return out, files


def test_every_figure_is_written_as_valid_png_and_pdf(results):
    out, files = results
    assert list(files) == list(FIGURE_NAMES) and files.skipped == {}
    for name in FIGURE_NAMES:
        assert [p.name for p in files[name]] == [f"{name}.png", f"{name}.pdf", f"{name}.svg"]
        png, pdf, svg = (p.read_bytes() for p in files[name])
        assert png.startswith(PNG_MAGIC) and pdf.startswith(PDF_MAGIC)
        # an SVG the report can inline: one root element, text kept as text, under 1.5 MB
        assert svg.startswith(b"<?xml") and svg.count(b"<svg") == 1 and b"<text" in svg, name
        assert len(svg) < 1_500_000, (name, len(svg))
        assert pdf.rstrip().endswith(b"%%EOF")
        # a drawn figure with axes, text and lines is tens of kB; an empty canvas is ~5 kB
        assert len(png) > 20_000 and len(pdf) > 5_000, name
        assert files[name][0].parent == out / "figures"
        assert files.captions[name]


def test_png_has_report_size(results):
    # 6.4 x 4 in at 150 dpi is 960 x 600 pixels: width and height sit at bytes 16-24 of the IHDR chunk
    _, files = results
    head = files["fig6_cost_map"][0].read_bytes()[16:24]
    assert (int.from_bytes(head[:4], "big"), int.from_bytes(head[4:], "big")) == (960, 600)


def test_every_panel_has_title_labels_with_units_and_a_legend(results):
    # drawn without saving (cheap); the private registry is the list make_figures walks
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(results[0]))
    with mpl.rc_context(_figures._RC):
        for spec in _figures._SPECS:
            fig, caption = spec.draw(r)
            panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
            assert caption and panels, spec.name
            for ax in panels:
                assert ax.get_title(), spec.name
                assert "[" in ax.get_xlabel() and "]" in ax.get_xlabel(), (spec.name, ax.get_xlabel())
            assert "[" in panels[0].get_ylabel(), (spec.name, panels[0].get_ylabel())
            assert any(ax.get_legend() for ax in panels) or fig.legends, spec.name


def test_cost_map_markers_are_named_outside_the_axes(results):
    # the labels once drawn beside the markers covered the two optima's markers (issue 14)
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(results[0]))
    with mpl.rc_context(_figures._RC):
        fig, _ = _figures._fig6_cost_map(r)
    fig.draw_without_rendering()
    ax = fig.axes[0]
    assert not ax.texts and ax.get_legend() is None  # nothing drawn over the map
    (legend,) = fig.legends
    names = [t.get_text() for t in legend.get_texts()]
    assert any(n.startswith("d_opt = (702, 655)") for n in names) and any(n.startswith("paper d_opt") for n in names)
    box = ax.get_window_extent()
    assert legend.get_window_extent().y1 <= box.y0 + 1.0  # below the axes, not over them
    # an optimum on a bound sits on the axes' edge: its marker is not clipped to a quarter
    assert _marked(ax) and not any(ln.get_clip_on() for ln in ax.get_lines())


def _marked(ax) -> list[str]:
    """Labels of ``ax``'s visible lines drawn with markers."""
    return [ln.get_label() for ln in ax.get_lines()
            if ln.get_visible() and ln.get_marker() not in (None, "None", "", " ")]


def test_no_legend_covers_a_marker(results):
    # issue 14: labels must never cover the markers they name. Where markers are drawn their
    # positions are data (any corner, whatever "best" finds), so a legend sits inside an axes
    # only over unmarked lines, and a figure legend lies outside every axes. (The road PSD's
    # log-bin average and the robustness plot's designs were hidden under legends inside.)
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(results[0]))
    with mpl.rc_context(_figures._RC):
        for spec in _figures._SPECS:
            fig, _ = spec.draw(r)
            fig.draw_without_rendering()
            for ax in fig.axes:
                if ax.get_legend() is not None:
                    assert not _marked(ax), (spec.name, ax.get_title(), _marked(ax))
            for legend in fig.legends:
                lb = legend.get_window_extent()
                for ax in fig.axes:
                    b = ax.get_window_extent()
                    assert lb.y1 <= b.y0 + 1.0 or lb.y0 >= b.y1 - 1.0 or lb.x1 <= b.x0 + 1.0 or lb.x0 >= b.x1 - 1.0, \
                        (spec.name, ax.get_title())

def test_the_psd_lines_end_at_the_axis_edge(results):
    # Fig. 4 shows [0, 20] Hz of PSDs that go further (76 Hz on the reference study): its lines
    # carry the points up to the first beyond 20 Hz, which still reaches the edge, and no more
    # (whole, every line was over the rasterisation limit: a bitmap inside the SVG and the PDF)
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(results[0]))
    f = r.var("acc_f", (r.dim("acc_f"),))
    edge = f[f > 20.0][0]  # 20.1 Hz on the synthetic 0.1 Hz grid to 40 Hz
    with mpl.rc_context(_figures._RC):
        fig, _ = _figures._fig4_acc_psd(r)
    lines = [ln for ax in fig.axes for ln in ax.get_lines()]
    assert len(lines) == 8  # two designs, time and frequency domain, at two points
    for ln in lines:
        assert np.max(ln.get_xdata()) == edge, ln.get_label()


def test_every_component_gets_a_psd_panel_over_the_excitations_band(tmp_path):
    # A machine on mounts (examples/machine_mount.toml) has three components and a floor excited
    # to 80 Hz: Fig. 4 drew the first two components only, on [0, 20] Hz (the paper's axis), and
    # the report titled it "Seat acceleration PSDs". Now a panel per component, the axis to 15 %
    # past the end of the excitation's PSD (here 30 Hz -> 34.5 Hz of the 40 Hz PSDs), the
    # legend below the narrow panels, and titles that name no seat and no road.
    write_results(tmp_path, keep=("acc_f", "acc_psd_init", "acc_psd_opt", "road_f", "road_psd_target",
                                  "road_psd_estimate", "road_t", "road_z"))
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary.pop("paper", None)
    summary["case"] = {"performance": [{"name": "vibration", "units": "m/s^2"},
                                       {"name": "mount_force", "units": "N"},
                                       {"name": "mount_travel", "units": "m"}]}
    summary["V"] = None  # a PSD excitation has no speed
    _edit_results(tmp_path, summary, "floor", drop_speed=True)
    with xr.open_dataset(tmp_path / "study.nc", engine="scipy") as ds:
        ds = ds.load()
    third = {k: (ds[k].dims, np.vstack([ds[k].values, ds[k].values[:1]])) for k in ("acc_psd_init", "acc_psd_opt")}
    ds = ds.drop_vars([*third, *(["point"] if "point" in ds.coords else [])]).assign(third)
    f = ds["road_f"].values
    ds["road_psd_target"] = ("f_road", np.where((f > 1.0) & (f <= 30.0), 1e-6, 0.0))
    (tmp_path / "study.nc").unlink()
    ds.to_netcdf(tmp_path / "study.nc", engine="scipy")
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(tmp_path))
    with mpl.rc_context(_figures._RC):
        fig, cap = _figures._fig4_acc_psd(r)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["vibration", "mount_force", "mount_travel"]
    assert [ax.get_xlim()[1] for ax in axes] == [pytest.approx(34.5)] * 3
    assert "N$^{2}$/Hz" in axes[1].get_ylabel() and "m$^{2}$/Hz" in axes[2].get_ylabel()
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in axes)
    assert "vibration, mount_force and mount_travel (panels in that order)" in cap
    files = make_figures(tmp_path, formats=("png",))
    index = json.loads((tmp_path / "figures" / "index.json").read_text())
    titles = {k: v["title"] for k, v in index["figures"].items() if files[k]}
    assert titles == {"fig2_road_psd": "Input PSD", "fig3_road_realisation": "Input realisation",
                      "fig4_acc_psd": "PSDs of the performance components"}
    assert all(v["paper"] is None for v in index["figures"].values())
    from robustmbs.study._report import write_report

    html = write_report(tmp_path).read_text("utf-8")
    assert "PSDs of the performance components." in html and "Seat acceleration" not in html


def _edit_results(out: Path, summary: dict, road_name: str, *, drop_speed: bool = False) -> None:
    """Rewrite ``out``'s summary.json as ``summary`` and name study.nc's road input ``road_name``
    (``drop_speed``: without the dataset's V attribute, as a PSD excitation's)."""
    (out / "summary.json").write_text(json.dumps(summary))
    with xr.open_dataset(out / "study.nc", engine="scipy") as ds:
        ds = ds.load()
    if drop_speed:
        ds.attrs.pop("V", None)
    ds["road_z"].attrs["long_name"] = f"input {road_name}, sample 0"
    (out / "study.nc").unlink()
    ds.to_netcdf(out / "study.nc", engine="scipy")

def test_input_psd_of_a_psd_excitation_names_no_road(tmp_path):
    # a case with tabulated input PSDs (no speed): no ISO 8608 class, band, road or spatial axis
    write_results(tmp_path, keep=("road_f", "road_psd_target", "road_psd_estimate", "road_z", "road_t"))
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary["V"] = None
    _edit_results(tmp_path, summary, "shaker", drop_speed=True)
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(tmp_path))
    with mpl.rc_context(_figures._RC):
        fig, cap = _figures._fig2_road_psd(r)
    ax = fig.axes[0]
    words = " ".join([ax.get_title(), ax.get_xlabel(), cap, *(t.get_text() for t in fig.legends[0].get_texts())])
    assert "ISO 8608" not in words and "road" not in words.lower() and "Fig. 2" not in cap
    assert ax.get_title() == "PSD of the input shaker" and ax.get_xlabel() == "frequency f [Hz]"
    assert len(fig.axes) == 1  # no spatial-frequency axis
    assert "against the case's input PSD it is synthesised from" in cap


def test_component_psds_of_a_users_case_have_its_names_and_units(tmp_path):
    # the quarter car's comfort [m/s^2] and travel [m] were titled "Vertical acceleration at P1
    # (front-left seat)" and "P2 (rear-left seat)" on one shared "(component units)^2/Hz" axis,
    # its designs (a damping and a stiffness) both in N s/m, and the road "front-left"
    write_results(tmp_path, keep=("acc_f", "acc_psd_init", "acc_psd_opt", "road_t", "road_z"))
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary.pop("paper", None)
    summary["case"] = {"design_variables": [{"name": "damping", "units": "N s/m", "lower": 300.0, "upper": 5000.0},
                                            {"name": "spring_rate", "units": "N/m", "lower": 1e4, "upper": 6e4}],
                       "performance": [{"name": "comfort", "units": "m/s^2", "description": "sprung mass, Wk"},
                                       {"name": "travel", "units": "m", "description": "RMS suspension travel"}]}
    summary["d_init"], summary["d_opt"] = [1500.0, 22000.0], [2696.0, 10000.0]
    _edit_results(tmp_path, summary, "road")
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(tmp_path))
    with mpl.rc_context(_figures._RC):
        fig, cap = _figures._fig4_acc_psd(r)
        road, road_cap = _figures._fig3_road_realisation(r)
    a0, a1 = fig.axes
    assert (a0.get_title(), a1.get_title()) == ("comfort: sprung mass", "travel: RMS suspension travel")
    assert "m/s" in a0.get_ylabel() and a1.get_ylabel() == "mean one-sided PSD [m$^{2}$/Hz]"
    assert not a0.get_shared_y_axes().joined(a0, a1)  # two units, two scales
    assert "d_init = (1500, 22000) (dashed)" in cap and "N s/m" not in cap and "Fig. 4" not in cap
    assert road.axes[0].get_title() == "Input road, full record" and "front-left" not in road_cap
    assert "Fig. 3" not in road_cap

def test_names_come_from_the_case(tmp_path):
    # a user's case: three design variables, one component, no paper: names from summary["case"]
    write_results(tmp_path, keep=("G_init",))
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary.pop("paper", None)
    summary["case"] = {"design_variables": [{"name": n, "units": "N/m", "lower": 1.0, "upper": 2.0}
                                            for n in ("k1", "k2", "k3")],
                       "performance": [{"name": "peak", "units": "m", "target": 0.0, "weight": 1.0}]}
    summary["d_init"], summary["d_opt"] = [1.2, 1.5, 1.7], [1.1, 1.4, 1.9]
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    rng = np.random.default_rng(1)
    ds = xr.Dataset({"G_init": (("sample", "g"), rng.normal(1.0, 0.1, (50, 1))),
                     "G_opt": (("sample", "g"), rng.normal(0.8, 0.1, (50, 1))),
                     "rob_level": ("level", [0.0, 1.0]), "rob_D_opt": ("level", [0.5, 0.6]),
                     "rob_d_opt": (("level", "k"), [[1.1, 1.4, 1.9], [1.1, 1.5, 1.8]])})
    (tmp_path / "study.nc").unlink()
    ds.to_netcdf(tmp_path / "study.nc", engine="scipy")
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(*_figures.load_results(tmp_path))
    with mpl.rc_context(_figures._RC):
        fig7, cap7 = _figures._fig7_pdfs(r)
        rob, _ = _figures._fig_robustness(r)
    assert len(fig7.axes) == 1 and fig7.axes[0].get_xlabel() == "peak [m]" and "Fig. 7" not in cap7
    labels = rob.axes[0].get_legend_handles_labels()[1]
    assert labels == ["k1", "k2", "k3"]  # no paper markers for a user's case


def test_index_records_files_and_captions(results):
    out, _ = results
    index = json.loads((out / "figures" / "index.json").read_text())
    assert list(index["figures"]) == list(FIGURE_NAMES) and index["skipped"] == {}
    assert index["figures"]["fig7_pdfs"]["paper"] == "Fig. 7"
    assert "(2217, 318)" in index["figures"]["fig7_pdfs"]["caption"]


def test_missing_variable_skips_only_its_figure(tmp_path):
    write_results(tmp_path, drop=("map_D", "rob_D_ref", "rob_D_ref_lo", "rob_D_ref_hi"))
    files = make_figures(tmp_path, formats=("png",))
    assert set(files.skipped) == {"fig6_cost_map"}
    assert "`map_D`" in files.skipped["fig6_cost_map"]
    assert files["fig6_cost_map"] == [] and not (tmp_path / "figures" / "fig6_cost_map.png").exists()
    # rob_D_ref is optional: the robustness figure is drawn without the reference curve
    for name in set(FIGURE_NAMES) - {"fig6_cost_map"}:
        assert [p.name for p in files[name]] == [f"{name}.png"]
    index = json.loads((tmp_path / "figures" / "index.json").read_text())
    assert index["skipped"] == files.skipped


G_VARS = ("G_init", "G_opt", "G_init_time", "G_opt_time")


def test_wrong_dimensions_skip_with_reason(tmp_path):
    write_results(tmp_path, keep=G_VARS)
    with xr.open_dataset(tmp_path / "study.nc", engine="scipy") as ds:
        ds = ds.load()
    ds = ds.drop_vars("G_opt").assign(G_opt=(("sample_bad", "three"), np.ones((5, 3))))
    ds.to_netcdf(tmp_path / "study.nc", engine="scipy")
    files = make_figures(tmp_path, formats=("pdf",))
    assert files.skipped["fig7_pdfs"].startswith("`G_opt` must have dims [sample, g=2]")
    assert "`G_opt`" in files.skipped["fig7_pdfs"] and "(5, 3)" in files.skipped["fig7_pdfs"]


def test_no_study_nc_skips_every_figure(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"V": 6.0}))
    files = make_figures(tmp_path)
    assert set(files.skipped) == set(FIGURE_NAMES)
    assert all(v == [] for v in files.values())
    assert "study.nc" in files.skipped["fig2_road_psd"]


def test_failed_samples_are_left_out_of_the_densities(tmp_path):
    write_results(tmp_path, keep=G_VARS)
    with xr.open_dataset(tmp_path / "study.nc", engine="scipy") as ds:
        ds = ds.load()
    G = ds["G_init"].values.copy()
    G[:10] = np.nan  # failed samples are NaN in the store, never averaged in
    ds["G_init"] = (("sample", "g"), G)
    ds.to_netcdf(tmp_path / "study.nc", engine="scipy")
    files = make_figures(tmp_path, formats=("png",))
    assert "fig7_pdfs" not in files.skipped and files["fig7_pdfs"][0].stat().st_size > 20_000
    assert "N = 390 at d_init, 400 at d_opt" in files.captions["fig7_pdfs"]


def test_pyplot_and_rc_state_are_untouched(tmp_path):
    import matplotlib
    import matplotlib.pyplot as plt

    write_results(tmp_path, keep=("weight_f", "weight_wk"))
    backend, size = matplotlib.get_backend(), matplotlib.rcParams["font.size"]
    before = plt.get_fignums()
    files = make_figures(tmp_path, formats=("png",))
    assert files["fig5_weighting"]
    assert plt.get_fignums() == before and matplotlib.get_backend() == backend
    assert matplotlib.rcParams["font.size"] == size


def test_netcdf4_study_is_read_too(tmp_path):
    # the contract names h5netcdf (netCDF-4/HDF5); the reader picks the engine by magic bytes
    pytest.importorskip("h5py")
    write_results(tmp_path, keep=("weight_f", "weight_wk"))
    with xr.open_dataset(tmp_path / "study.nc", engine="scipy") as ds:
        ds = ds.load()
    (tmp_path / "study.nc").unlink()
    ds.to_netcdf(tmp_path / "study.nc", engine="h5netcdf")
    assert (tmp_path / "study.nc").read_bytes()[:4] == b"\x89HDF"
    files = make_figures(tmp_path, formats=("png",))
    assert [p.name for p in files["fig5_weighting"]] == ["fig5_weighting.png"]


@pytest.mark.parametrize("content", [b"CDF\x02 truncated", b"not a netCDF file at all"])
def test_unreadable_study_nc_is_an_input_error(tmp_path, content):
    (tmp_path / "summary.json").write_text("{}")
    (tmp_path / "study.nc").write_bytes(content)
    with pytest.raises(InputError, match=r"`out_dir`/study.nc (could not be read|must be a netCDF-3 or netCDF-4)"):
        make_figures(tmp_path)


def test_bad_input_names_argument_and_value(tmp_path):
    with pytest.raises(InputError, match=r"`out_dir` must be an existing results directory, got '.*nowhere'"):
        make_figures(tmp_path / "nowhere")
    with pytest.raises(InputError, match=r"`out_dir` must hold the study's summary.json"):
        make_figures(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(InputError, match=r"summary.json must be valid JSON"):
        make_figures(tmp_path)
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(InputError, match=r"`formats` must be .*, got \('png', 'gif'\)"):
        make_figures(tmp_path, formats=("png", "gif"))
    with pytest.raises(InputError, match=r"`formats` must be .*, got \(\)"):
        make_figures(tmp_path, formats=())


def _map_colour_bar(z: np.ndarray):
    """``_filled_map`` on a 15 x 12 grid of ``z``, laid out: (the map's norm, the colour bar's
    labelled ticks, how many neighbouring tick labels overlap)."""
    from types import SimpleNamespace

    import matplotlib as mpl

    from robustmbs.study import _figures

    d3, d5 = np.linspace(500.0, 2500.0, 15), np.linspace(200.0, 1200.0, 12)
    with mpl.rc_context(_figures._RC):
        fig, axes = _figures._new_figure(ncols=2)  # the cost decomposition's panels, the narrower
        _figures._filled_map(fig, axes[0], d3, d5, z, "D", SimpleNamespace(summary={}))
        fig.draw_without_rendering()
        labels = [t for t in fig.axes[-1].get_yticklabels() if t.get_text()]
        boxes = [t.get_window_extent() for t in labels]
        overlaps = sum(a.overlaps(b) for a, b in itertools.pairwise(boxes))
        return axes[0].collections[0].norm, [t.get_text() for t in labels], overlaps


@pytest.mark.parametrize("span", [1.5, 3.0, 9.0, 30.0])
def test_cost_map_spanning_decades_is_log_coloured_with_round_readable_ticks(span):
    # a D from 0.44 to 10 (the reference map) is read on a log scale; a bias² map whose minimum
    # nears zero spans many decades, where 1-2-5 labels on every decade overlapped (30 of them
    # over 10 decades, 19 pairs overlapping)
    from matplotlib.colors import LogNorm

    u = np.add.outer(np.linspace(-1.0, 1.0, 15) ** 2, np.linspace(-1.0, 1.0, 12) ** 2) / 2.0
    z = 0.44 * 10.0 ** (span * u)
    norm, labels, overlaps = _map_colour_bar(z)
    assert isinstance(norm, LogNorm)
    assert 2 <= len(labels) <= 10 and overlaps == 0, labels
    values = [float(t) for t in labels]
    assert all(z.min() <= v <= z.max() for v in values)
    assert all(f"{v / 10.0 ** np.floor(np.log10(v)):.6g}" in ("1", "2", "5") for v in values), labels


@pytest.mark.parametrize("case", ["zero", "negative", "nan", "one decade"])
def test_cost_map_with_zeros_negatives_or_nan_is_linear(case):
    # a log scale needs a positive minimum more than 10 times below the maximum; else linear
    from matplotlib.colors import LogNorm

    z = np.add.outer(np.linspace(0.0, 4.0, 15), np.linspace(0.0, 4.0, 12))  # 0 .. 8
    z = {"zero": z, "negative": z - 2.0, "nan": np.where(z > 7.0, np.nan, z + 1.0),
         "one decade": z + 1.0}[case]
    norm, labels, overlaps = _map_colour_bar(z)
    assert not isinstance(norm, LogNorm) and labels and overlaps == 0
    with_nan = np.where(z > 6.0, np.nan, z + 0.01) if case == "zero" else None
    if with_nan is not None:  # NaN beside a positive minimum 600 times below the maximum: log
        assert isinstance(_map_colour_bar(with_nan)[0], LogNorm)


def test_the_slices_of_three_design_variables_colour_decades_on_a_log_scale():
    # A map over three or more design variables is drawn as slices through its best point; they
    # follow the cost maps' colour rule, on a log scale where D spans more than a decade (the
    # valley around the optimum, the part a designer reads, was one linear colour), on one scale
    # with one colour bar (they are cuts of one D; a bar per panel left three panels a sliver
    # each). Here the (b, c) slice spans 1.5 to 3 and the others 1.5 to 1000.
    import matplotlib as mpl
    from matplotlib.colors import LogNorm

    from robustmbs.study import _figures

    g = np.linspace(1.0, 5.0, 5)
    A, B, C = np.meshgrid(g, g, g, indexing="ij")
    D = 0.5 + (A - 1.0) ** 2 * 60.0 + (B - 1.0) ** 2 * 0.06 + (C - 1.0) ** 2 * 0.03 + 1.0
    ds = xr.Dataset({"map_D": (("a", "b", "c"), D, {"units": "m^2 s^-4"}),
                     **{f"map_{n}": (n, g) for n in "abc"}})
    summary = {"case": {"design_variables": [{"name": n, "units": "N s/m"} for n in "abc"]}}
    with mpl.rc_context(_figures._RC):
        fig, caption = _figures._cost_map_slices(_figures._Results(summary, ds))
    norms = {}
    for ax in fig.axes:
        filled = [c for c in ax.collections if getattr(c, "filled", False)]
        if filled:
            n = filled[0].norm
            norms[(ax.get_xlabel()[0], ax.get_ylabel()[0])] = (type(n).__name__, n.vmin, n.vmax)
    assert list(norms) == [("a", "b"), ("a", "c"), ("b", "c")]
    hi = max(D[:, :, 0].max(), D[:, 0, :].max(), D[0].max())  # the slices through the best point (1, 1, 1)
    assert set(norms.values()) == {("LogNorm", 1.5, hi)}
    assert isinstance(fig.axes[0].collections[0].norm, LogNorm)
    assert sum(ax.get_label() == "<colorbar>" for ax in fig.axes) == 1
    assert "pair of the 3 design variables" in caption


def _overlapping_tick_labels(fig) -> list[str]:
    """The axes whose visible x tick labels overlap one another, after a draw."""
    fig.draw_without_rendering()
    bad = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        boxes = [t.get_window_extent() for t in ax.get_xticklabels() if t.get_visible() and t.get_text()]
        boxes.sort(key=lambda b: b.x0)
        if any(a.x1 > b.x0 + 0.5 for a, b in itertools.pairwise(boxes)):
            bad.append(ax.get_xlabel())
    return bad


def test_a_machine_on_mounts_has_readable_pdfs_and_robustness(tmp_path):
    # The machine-mount example: three components of very different magnitudes (a travel near
    # 2.2e-4 m, whose plain tick labels "0.00020 0.00022" ran into each other on a third-width
    # panel) and two design variables of two units (a stiffness at 1e5 N/m and a damping near
    # 670 N s/m on one axis: the damping a flat line at zero). Now ticks in powers of ten past
    # [1e-3, 1e4], each design variable drawn as its place in its range, and a legend that fits.
    rng = np.random.default_rng(3)
    summary = {"case": {
        "design_variables": [{"name": "mount_stiffness", "units": "N/m", "lower": 1e5, "upper": 6e5},
                             {"name": "mount_damping", "units": "N s/m", "lower": 200.0, "upper": 8000.0}],
        "performance": [{"name": "vibration", "units": "m/s^2"}, {"name": "mount_force", "units": "N"},
                        {"name": "mount_travel", "units": "m"}]},
        "d_init": [2e5, 2000.0], "d_opt": [1e5, 667.7]}
    scale = np.array([0.6, 60.0, 2.2e-4])
    # the travel barely moves between the designs (2.17e-4 and 2.31e-4 m in the example)
    ds = xr.Dataset({"G_init": (("sample", "g"), scale * rng.normal(1.0, 0.03, (200, 3))),
                     "G_opt": (("sample", "g"), [0.5, 0.5, 1.06] * scale * rng.normal(1.0, 0.03, (200, 3))),
                     "rob_level": ("level", [0.0, 1.0, 2.0]), "rob_D_opt": ("level", [0.2, 0.201, 0.212]),
                     "rob_d_opt": (("level", "k"), [[1e5, 690.0], [1e5, 668.0], [1e5, 640.0]])})
    import matplotlib as mpl

    from robustmbs.study import _figures

    r = _figures._Results(summary, ds)
    with mpl.rc_context(_figures._RC):
        pdfs, _ = _figures._fig7_pdfs(r)
        rob, cap = _figures._fig_robustness(r)
        assert _overlapping_tick_labels(pdfs) == []
        a0 = rob.axes[0]
        y = [ln.get_ydata() for ln in a0.get_lines()]
        np.testing.assert_allclose(y[0], 0.0)
        np.testing.assert_allclose(y[1], (np.array([690.0, 668.0, 640.0]) - 200.0) / 7800.0)
        assert "place in its range" in a0.get_ylabel() and "0 at the lower bound" in cap
        rob.draw_without_rendering()
        legend, figure = rob.legends[0].get_window_extent(), rob.bbox
        assert figure.x0 <= legend.x0 and legend.x1 <= figure.x1  # it was wider than the figure


def test_psd_panels_stop_at_six_and_say_so():
    # seven components: six panels (two rows of three), and the caption says which were drawn
    import matplotlib as mpl

    from robustmbs.study import _figures

    f = np.linspace(0.0, 40.0, 401)
    a = np.tile(1e-2 / (1.0 + f**2), (7, 1))
    ds = xr.Dataset({"acc_f": ("f_acc", f), "acc_psd_init": (("point", "f_acc"), a),
                     "acc_psd_opt": (("point", "f_acc"), 0.5 * a)})
    summary = {"case": {"performance": [{"name": f"g{k}", "units": "m/s^2"} for k in range(7)]}}
    with mpl.rc_context(_figures._RC):
        fig, cap = _figures._fig4_acc_psd(_figures._Results(summary, ds))
    assert [ax.get_title() for ax in fig.axes if ax.get_visible()] == [f"g{k}" for k in range(6)]
    assert "the first 6 of the 7 components" in cap
