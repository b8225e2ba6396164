"""The package installs like one: ``python -m build`` makes an sdist and a wheel, the wheel
installs into a fresh virtual environment and its ``robustmbs`` script runs there.

No network: the build runs without isolation (setuptools and wheel come with the ``test``
extra), the fresh environment gets the wheel with ``--no-deps`` and finds the dependencies
in this environment's site-packages through a path file, so only the package itself comes
from the wheel (the test checks that it does).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from importlib.metadata import version
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VERSION = version("robustmbs")

pytest.importorskip("build", reason="`build` comes with the test extra: pip install -e '.[test]'")


def _run(cmd: list[str], *, cwd: Path, env: dict[str, str] | None = None, timeout: float = 120.0) -> str:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    assert res.returncode == 0, f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stdout}\n{res.stderr}"
    return res.stdout


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    # build from a copy of the tree, so that the build's egg-info and build/ folders never
    # land in the working tree
    src = tmp_path_factory.mktemp("tree")
    for name in ("pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "MANIFEST.in"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.nbi",
                                                                             "*.nbc"))
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(src)], cwd=src)
    return out


def test_sdist_and_wheel_carry_the_license_and_the_package_data(dist):
    wheel = dist / f"robustmbs-{VERSION}-py3-none-any.whl"
    sdist = dist / f"robustmbs-{VERSION}.tar.gz"
    assert wheel.is_file() and sdist.is_file(), sorted(p.name for p in dist.iterdir())
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        meta = z.read(f"robustmbs-{VERSION}.dist-info/METADATA").decode()
    assert {"robustmbs/study/reference_study.toml", "robustmbs/py.typed", "robustmbs/cli.py",
            "robustmbs/models/reference_vehicle.toml", "robustmbs/models/quarter_car.toml"} <= names
    assert f"robustmbs-{VERSION}.dist-info/licenses/LICENSE" in names
    assert "License-Expression: BSD-3-Clause" in meta and f"Version: {VERSION}" in meta
    assert "Provides-Extra: docs" in meta and "Provides-Extra: test" in meta
    with tarfile.open(sdist) as t:
        members = {m.name.split("/", 1)[1] for m in t.getmembers() if "/" in m.name}
    expected = {"LICENSE", "CHANGELOG.md", "README.md", "pyproject.toml", "src/robustmbs/study/reference_study.toml"}
    assert expected <= members


def test_wheel_installs_into_a_fresh_venv_and_runs(dist, tmp_path):
    wheel = dist / f"robustmbs-{VERSION}-py3-none-any.whl"
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    # this environment's packages (numpy, numba, ...) as a path entry appended after the fresh
    # site-packages; a path line does not run the .pth files there, so the editable
    # install of the working tree is not seen
    purelib = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        cwd=tmp_path).strip())
    purelib.mkdir(parents=True, exist_ok=True)
    (purelib / "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n", encoding="utf-8")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "-q", str(wheel)],
         cwd=tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    exe = str(venv / "bin" / "robustmbs")
    assert _run([exe, "--version"], cwd=tmp_path, env=env).strip() == f"robustmbs {VERSION}"
    where = _run([str(py), "-c", "import robustmbs; print(robustmbs.__file__)"], cwd=tmp_path, env=env).strip()
    assert Path(where).is_relative_to(purelib), where  # the wheel's copy, not the working tree
    # a tiny command that reads the packaged reference study and a results directory
    # (the reference study's own summary, docs/reference-study: a summary of this version)
    (tmp_path / "res").mkdir()
    summary = json.loads((Path(__file__).parents[1] / "docs" / "reference-study" / "summary.json").read_text("utf-8"))
    (tmp_path / "res" / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    shown = _run([exe, "show", str(tmp_path / "res")], cwd=tmp_path, env=env)
    assert f"{summary['V']:.3f}"[:5] in shown and str(int(summary["d_opt"][0])) in shown
    cfg = _run([str(py), "-c", "from robustmbs.study import load_config; c = load_config(None); print(c.seed)"],
               cwd=tmp_path, env=env)
    assert cfg.strip().isdigit()
