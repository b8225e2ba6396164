"""report.html opened in a real browser: headless Chromium renders every figure, runs the
page's script without a console error, sorts a table, and leaves a screenshot.

Chromium's command line only (no driver library): ``--dump-dom`` prints the DOM after the
page's scripts ran, and a probe copy of the page (the report plus a script that measures
each figure and clicks a column head) writes what it found into that DOM. Console messages
go to stderr with ``--enable-logging=stderr``; the page itself logs nothing, so any console
line from it is a failure. Debian's package is ``chromium`` (.ci/run installs it); without
it the test is skipped and says so.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from robustmbs.study._figures import FIGURE_NAMES

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH: `apt-get install -y chromium` "
                                "(.ci/run installs it where it is missing)")

_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
          "--disable-extensions", "--disable-sync", "--hide-scrollbars", "--mute-audio",
          "--enable-logging=stderr", "--v=0"]

#: Runs before the page's own script: records errors and console output of the page.
_PROBE_HEAD = """<script>
window.__probe = {errors: [], console: []};
window.addEventListener("error", function (e) { window.__probe.errors.push(String(e.message)); });
["error", "warn"].forEach(function (k) {
  var f = console[k];
  console[k] = function () { window.__probe.console.push(k + ": " + Array.prototype.join.call(arguments, " "));
                             return f.apply(console, arguments); };
});
</script>"""

#: Runs after it: the size of every figure, and a click on a column head of Table 1.
_PROBE_TAIL = """<script>
window.addEventListener("load", function () {
  var p = window.__probe;
  p.figures = Array.prototype.map.call(document.querySelectorAll("figure"), function (f) {
    var g = f.querySelector("svg, img"), r = g ? g.getBoundingClientRect() : {width: 0, height: 0};
    return {id: f.id, tag: g ? g.tagName.toLowerCase() : null, width: r.width, height: r.height,
            shapes: g ? g.querySelectorAll("path, use, text, image").length : 0};
  });
  var table = document.querySelector("#table1 table.sortable"), th = table.tHead.rows[0].cells[1];
  function column() { return Array.prototype.map.call(table.tBodies[0].rows,
                                                      function (r) { return r.cells[1].textContent; }); }
  p.before = column(); th.click(); p.ascending = column(); th.click(); p.descending = column();
  p.aria = th.getAttribute("aria-sort");
  var out = document.createElement("pre"); out.id = "probe-result"; out.textContent = JSON.stringify(p);
  document.body.appendChild(out);
});
</script>"""


def _chromium(*args: str, timeout: float = 90.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([CHROMIUM, *_FLAGS, *args], capture_output=True, text=True, timeout=timeout, check=False)


def _console_lines(stderr: str) -> list[str]:
    # chromium's own noise (dbus, GPU, fonts) is not the page's: keep its console records only
    return [ln for ln in stderr.splitlines() if "CONSOLE" in ln]


@pytest.fixture(scope="module")
def report(synthetic_results, tmp_path_factory) -> Path:
    # the synthetic results with every figure as SVG (inlined by the page), PNG and PDF (linked)
    # and report.html, drawn once for this file, test_figures.py and test_report.py
    # (tests/study/conftest.py); copied, as the probe page is written beside the report
    out = tmp_path_factory.mktemp("browser") / "robustmbs-results"
    shutil.copytree(synthetic_results[0], out)
    return out / synthetic_results[3].name


def test_every_figure_renders_and_the_page_raises_no_error(report, tmp_path):
    page = report.read_text(encoding="utf-8")
    probe = report.with_name("probe.html")
    probe.write_text(page.replace("<head>", "<head>\n" + _PROBE_HEAD, 1).replace("</body>", _PROBE_TAIL + "</body>"),
                     encoding="utf-8")
    res = _chromium("--virtual-time-budget=5000", "--dump-dom", probe.as_uri())
    assert res.returncode == 0, res.stderr[-2000:]
    m = re.search(r'<pre id="probe-result">(.*?)</pre>', res.stdout, re.S)
    assert m, f"the probe did not run: {res.stdout[-500:]} {res.stderr[-1500:]}"
    found = json.loads(html.unescape(m.group(1)))
    assert found["errors"] == [] and found["console"] == [], found
    assert _console_lines(res.stderr) == []
    figures = {f["id"]: f for f in found["figures"]}
    assert set(figures) == set(FIGURE_NAMES)
    for name, f in figures.items():
        # drawn at the page's width with the figure's aspect ratio (6.4 x 4 in), with content
        assert f["tag"] == "svg" and f["width"] > 400 and f["height"] > 0.3 * f["width"], (name, f)
        assert f["shapes"] > 20, (name, f)
    # the sorter: ascending then descending by value, "n/a" last
    values = [float(v) for v in found["ascending"] if v != "n/a"]
    assert values == sorted(values) and found["descending"][: len(values)] == sorted(found["ascending"],
                                                                                    key=lambda v: -float(v))
    assert found["aria"] == "descending" and sorted(found["before"]) == sorted(found["ascending"])


def test_the_page_itself_logs_nothing_and_leaves_a_screenshot(report, tmp_path):
    shot = tmp_path / "report.png"
    res = _chromium("--window-size=1280,2400", "--virtual-time-budget=5000", f"--screenshot={shot}", report.as_uri())
    assert res.returncode == 0, res.stderr[-2000:]
    assert _console_lines(res.stderr) == []
    png = shot.read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 50_000  # a page with text and figures, not blank
    print(f"screenshot: {shot}")
