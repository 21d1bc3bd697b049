"""The study pipeline and its report: reproducible numbers, the files it writes, and
the page in headless Chromium (loads without console errors, figures inside their
boxes, three cell states with their legends, the verdict first) for the ABB, UR5 and
KUKA studies and for a study whose error table lacks some parameters."""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

from robometry.report.html import write_report
from robometry.study.config import ErrorsConfig, SensitivityConfig, StudyConfig, StudySteps
from robometry.study.pipeline import StudyResult, paper_config, run_study

SMALL = paper_config().model_copy(update={
    "sensitivity": SensitivityConfig(repetitions=20, combined_robots=40),
    "study": StudySteps(map_configs=300, design_points=5, validation_robots=20),
})
TINY = {"sensitivity": SensitivityConfig(cycles=5, repetitions=10, combined_robots=10),
        "study": StudySteps(map_configs=60, design_points=3, validation_robots=5)}
"""The smallest settings the configuration allows that still exercise every step."""


def _quiet(cfg: StudyConfig, out: Path) -> tuple[StudyResult, Path]:
    """Study and report with every RuntimeWarning (All-NaN, …) an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = run_study(cfg)
        return result, write_report(result, out)


@pytest.fixture(scope="module")
def abb(tmp_path_factory: pytest.TempPathFactory) -> tuple[StudyResult, Path]:
    return _quiet(SMALL, tmp_path_factory.mktemp("abb") / "out")


@pytest.fixture(scope="module")
def study(abb: tuple[StudyResult, Path]) -> StudyResult:
    return abb[0]


@pytest.fixture(scope="module")
def report(abb: tuple[StudyResult, Path]) -> Path:
    return abb[1]


@pytest.fixture(scope="module")
def ur5(tmp_path_factory: pytest.TempPathFactory) -> tuple[StudyResult, Path]:
    return _quiet(paper_config("ur5").model_copy(update=TINY),
                  tmp_path_factory.mktemp("ur5") / "out")


@pytest.fixture(scope="module")
def kuka(tmp_path_factory: pytest.TempPathFactory) -> tuple[StudyResult, Path]:
    return _quiet(paper_config("kuka-kr240").model_copy(update=TINY),
                  tmp_path_factory.mktemp("kuka") / "out")


MISSING = ("d3", "theta6", "a6", "alpha6")


@pytest.fixture(scope="module")
def partial(tmp_path_factory: pytest.TempPathFactory) -> tuple[StudyResult, Path]:
    """The user guide's flow: a calibrated error table that lacks some parameters (here
    d3, θ6, a6, α6) and holds some beyond the paper's 24 (β3, base.x)."""
    folder = tmp_path_factory.mktemp("partial")
    text = Path(__file__).parents[1].joinpath(
        "src/robometry/simulation/data/abb-irb1410.toml").read_text(encoding="utf-8")
    kin = text[text.index("[kinematic]"):text.index("[repeatability]")]
    lines = [ln for ln in kin.splitlines()[1:] if ln.strip() and not ln.startswith("#")
             and ln.split("=")[0].strip() not in MISSING]
    table = folder / "errors.toml"
    table.write_text('format = "robometry-errors/1"\nrobot = "abb-irb1410"\n[units]\n'
                     'length = "mm"\nangle = "mrad"\n[sources]\nkinematic = "test table"\n'
                     "[kinematic]\n" + "\n".join(lines) + "\nbeta3 = 0.2\n\"base.x\" = 0.05\n",
                     encoding="utf-8")
    cfg = paper_config().model_copy(update={
        **TINY, "errors": ErrorsConfig(kinematic=str(table), repeatability="none",
                                       stiffness="none")})
    return _quiet(cfg, folder / "out")


def test_same_seed_gives_identical_numbers(study: StudyResult) -> None:
    again = run_study(SMALL)
    np.testing.assert_array_equal(again.sensitivity.positioning_accuracy,
                                  study.sensitivity.positioning_accuracy)
    assert again.monte_carlo is not None and study.monte_carlo is not None
    np.testing.assert_array_equal(again.monte_carlo.AP_P, study.monte_carlo.AP_P)
    np.testing.assert_array_equal(again.workspace.sensitivity, study.workspace.sensitivity)
    assert again.validation is not None and study.validation is not None
    np.testing.assert_array_equal(again.validation.increase_percent,
                                  study.validation.increase_percent)


def test_patterns_are_derived_like_the_paper(study: StudyResult) -> None:
    """Paper Table 13: d and a uniform, θ1 grows away from the base z axis."""
    by = {p.parameter: p.pattern for p in study.patterns}
    assert by["d2"].startswith("uniform") and by["a3"].startswith("uniform")
    assert by["theta1"] == "larger farther from the base z axis"
    assert by["theta2"] == "larger farther from the workspace centre"


def test_report_files_are_complete(report: Path) -> None:
    folder = report.parent
    data = json.loads((folder / "study.json").read_text())
    assert data["robot"] == "abb-irb1410" and data["seed"] == 1
    assert data["sensitivity"]["threshold_mm"] == 0.02
    assert "mean_increase_percent" in data["validation"]
    tables = {p.name for p in (folder / "tables").glob("*.csv")}
    assert {"positioning_accuracy.csv", "positioning_repeatability.csv", "map_patterns.csv",
            "point_set_comparison.csv", "validation.csv", "settings.csv", "verdict.csv",
            "sensitivity_cells.csv", "error_inputs.csv", "workspace_map.csv"} <= tables
    rows = (folder / "tables" / "workspace_map.csv").read_text().splitlines()
    assert len(rows) == 1 + 300 and rows[0].startswith("q1_deg,") and "k2_mm" in rows[0]
    text = report.read_text()
    assert "class='undet'" in text and "class='struct'" in text  # marked, not hidden
    # offline: nothing from the network; plotly.js is a file of the folder, not in the page
    assert "<script" in text and not re.search(r"<script[^>]*\bsrc=", text)
    assert not re.search(r"(src|href)=[\"']?(https?:)?//", text)
    import plotly.offline

    plotly_js = plotly.offline.get_plotlyjs()
    assert (folder / "plotly.min.js").read_text(encoding="utf-8") == plotly_js
    assert plotly_js[:300] not in text and len(text) < len(plotly_js) / 2
    marker = json.loads((folder / ".robometry-output.json").read_text())
    assert "plotly.min.js" in marker["files"] and 'href="plotly.min.js"' in text
    assert not list(folder.parent.glob(".out.*"))  # no temporary folders left


def test_report_replaces_only_its_own_files(ur5: tuple[StudyResult, Path],
                                            tmp_path: Path) -> None:
    study = ur5[0]
    out = tmp_path / "out"
    write_report(study, out)
    (out / "notes.txt").write_text("mine")  # a user's file in a report stays (issue #10)
    (out / "index.html").write_text("old")
    write_report(study, out)
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "index.html").read_text() != "old"


def test_settings_show_the_values_used_and_where_they_came_from(report: Path) -> None:
    rows = {r["setting"]: r for r in csv.DictReader(
        (report.parent / "tables" / "settings.csv").open(encoding="utf-8"))}
    assert rows["test load [kg]"]["value used"] == "5"
    assert rows["test load [kg]"]["from"] == "robot file (rated load)"
    assert rows["validation load [kg]"]["value used"] == "5"  # one load throughout
    assert rows["cube centre [mm]"]["from"].startswith("searched")
    assert re.fullmatch(r"\[[-\d., ]+\]", rows["cube centre [mm]"]["value used"])
    assert rows["study.map_configs"] == {"setting": "study.map_configs", "value used": "300",
                                         "from": "config"}
    assert rows["sensitivity.threshold_mm"]["from"] == "default"
    assert not any(r["value used"] in ("None", "nan", "") for r in rows.values())


def test_verdict_agrees_with_the_tables(study: StudyResult, report: Path) -> None:
    """The first screen's ranking of the point sets is the comparison table's, and the
    paper's reference (Tables 15–16) shows for the robot it measured."""
    from robometry.report.verdict import verdict

    v = verdict(study)
    c = study.comparison
    best = max(range(len(c.names)), key=lambda i: (c.detected[i], c.worst_ratio[i]))
    ranking = next(text for text, anchor in v.statements if anchor == "design")
    assert ranking.endswith(f"Best: {c.names[best]}.")
    det, ev, _ = v.counts("AP_P")
    assert f"AP_P detects {det} of {ev} evaluated" in v.statements[0][0]
    assert ev == 29  # 24 kinematic + k2..k6; k1 is a structural zero (axis ∥ gravity)
    assert v.matrix["RP_l"]["d2"].state.state == "structural zero"
    data = json.loads((report.parent / "study.json").read_text())
    assert data["validation"]["paper"]["increase_percent"] == 37.4
    assert any("datasheet" in text and "Table 4" in text for text, _ in v.statements)
    # Table 3's σ come from 20 identifications: 1/√38 ≈ 16 % carried by every value
    assert "standard error about 16% of σ" in report.read_text()


def test_no_reference_lines_for_robots_the_paper_did_not_measure(
        kuka: tuple[StudyResult, Path]) -> None:
    data = json.loads((kuka[1].parent / "study.json").read_text())
    assert data["validation"]["paper"] is None
    page = kuka[1].read_text()
    assert "+37.4 %" not in page and "Tables 15–16) [mm]" not in page


def test_a_table_missing_parameters_shows_them_not_evaluated(
        partial: tuple[StudyResult, Path]) -> None:
    result, page = partial
    assert "beta3" in result.sensitivity.parameters and "base.x" in result.sensitivity.parameters
    data = json.loads((page.parent / "study.json").read_text())
    ap = data["verdict"]["cells"]["AP_P"]
    assert set(MISSING) <= set(ap["not_evaluated"])
    assert all("no error value given" in ap["not_evaluated"][p] for p in MISSING)
    assert ap["evaluated"] == f"{26 - len(MISSING)} of {26 + 6}"  # 24 + β3 + base.x; k1–k6
    assert "no repeatability errors given" in data["verdict"]["cells"]["RP_l"][
        "not_evaluated"]["theta1"]
    rows = list(csv.reader((page.parent / "tables" / "positioning_accuracy.csv").open()))
    col = rows[0].index("d3 [mm]")
    assert {r[col] for r in rows[2:]} == {"not evaluated"}
    text = page.read_text()
    assert "20 of 24" not in text and f"{26 - len(MISSING)} of 26 parameters evaluated" in text


def test_terminal_verdict_fits_80_columns(ur5: tuple[StudyResult, Path],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from rich.console import Console

    from robometry.cli import study as cli

    buf = io.StringIO()
    monkeypatch.setattr(cli, "console", Console(file=buf, width=80, color_system=None))
    cli.print_verdict(ur5[0])
    lines = buf.getvalue().splitlines()
    assert lines and max(len(ln) for ln in lines) <= 80
    assert not re.search(r"\b(nan|NaN|None)\b", buf.getvalue())


def test_report_figures_keep_keys_off_the_data() -> None:
    from robometry.report import figures

    rng = np.random.default_rng(0)
    for fig in (figures.histogram({"a": rng.normal(size=50)}, "x", "t", 0.5, "ref"),
                figures.histogram({"arc vs ISO, per drawn robot": rng.normal(size=50)}, "x",
                                  "t", 0.5, "paper: +37.4 % (one real abb-irb1410)"),
                figures.ecdf_figure({f"P{i}": rng.normal(size=30) for i in range(5)}, "x",
                                    "t")):
        fig.canvas.draw()
        ax = fig.axes[0].get_window_extent()
        legend = fig.legends[0].get_window_extent()
        assert legend.x0 >= ax.x1 or legend.y1 <= ax.y0, (legend, ax)
        assert fig.bbox.contains(legend.x0, legend.y0) and fig.bbox.contains(legend.x1,
                                                                             legend.y1)


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
         "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--virtual-time-budget=60000",
         "--hide-scrollbars"]

CHECK = """<script>
window.addEventListener("load", function () {
  var atLoad = {plotly: typeof window.Plotly !== "undefined",
    requested: performance.getEntriesByType("resource").some(function (e) {
      return /plotly\\.min\\.js$/.test(e.name); }),
    script: !!document.querySelector('script[src$="plotly.min.js"]'),
    map: !!document.querySelector("#map3d .main-svg"),
    script_chars: Math.max.apply(null, Array.prototype.map.call(document.scripts,
      function (e) { return e.text.length; }))};
  var map = document.getElementById("map3d"), tries = 0;
  if (BRING === "click") document.getElementById("mapopen").click();
  else map.scrollIntoView();
  (function wait() {  // the map loads plotly.min.js and draws
    if (!map.querySelector(".main-svg") && ++tries < 600) { setTimeout(wait, 100); return; }
    setTimeout(function () { check(atLoad); }, 300);
  })();
});
function check(atLoad) {
  var bad = [];
  function box(el) {
    var r = el.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }
  function inside(el, outer, what) {
    var a = box(el), b = box(outer);
    if (a[2] - a[0] < 2 || a[3] - a[1] < 2) { bad.push(what + ": not drawn"); return; }
    if (a[0] < b[0] - 1 || a[1] < b[1] - 1 || a[2] > b[2] + 1 || a[3] > b[3] + 1)
      bad.push(what + ": outside its box " + JSON.stringify([a, b]));
  }
  function overlap(x, y) { var a = box(x), b = box(y);
    return a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]; }
  document.querySelectorAll(".figure img").forEach(function (img) {
    if (!img.complete || img.naturalWidth === 0) bad.push(img.alt + ": not loaded");
    inside(img, img.closest("section"), img.alt);
  });
  var map = document.getElementById("map3d"), svg = map.querySelector(".main-svg");
  if (!svg) bad.push("map: not drawn"); else {
    inside(svg, map.closest("section"), "map");
    map.querySelectorAll("canvas").forEach(function (c) { inside(c, map, "map canvas"); });
    var bar = map.querySelector(".modebar");
    if (bar && overlap(bar, document.getElementById("mapcontrols"))) bad.push("menu over toolbar");
  }
  document.querySelectorAll("table").forEach(function (t) {
    inside(t.parentElement, t.closest("section"), t.id + " wrapper");
    var first = t.querySelector("tbody td");
    if (first && getComputedStyle(first).position !== "sticky")
      bad.push(t.id + ": first column not sticky");
    var wrap = t.parentElement;  // fits at 1400 px: no scrolling inside its box
    if (wrap.scrollWidth > wrap.clientWidth + 1)
      bad.push(t.id + ": scrolls " + wrap.scrollWidth + " > " + wrap.clientWidth + " px");
  });
  if (document.documentElement.scrollWidth > window.innerWidth + 1)
    bad.push("page scrolls sideways");
  var pre = document.createElement("pre"); pre.id = "robometry-check";
  pre.textContent = JSON.stringify({bad: bad, text: document.body.innerText, at_load: atLoad,
    map_options: document.querySelectorAll("#mapparam option").length,
    noeval: document.querySelectorAll("td.noeval").length,
    struct: document.querySelectorAll("td.struct").length,
    verdict_rows: document.querySelectorAll("#t-verdict tbody tr").length,
    first: document.querySelector("main section").id});
  document.body.appendChild(pre);
}
</script></body>"""
"""The page's own check, appended to a copy: at the load event it notes whether
plotly.js was requested or run; then it brings the interactive map into view (BRING:
"scroll" or "click" on its button), waits for the map and checks every box."""


def _render(page: Path, tmp: Path, bring: str = "scroll"
            ) -> tuple[dict[str, object], list[str]]:
    """Load ``page`` (a copy with the check appended) at 1400 × 1000 px, bring the map
    into view by ``bring`` ("scroll" or "click"): the check's findings and the console
    errors."""
    assert CHROMIUM is not None
    probe = page.with_name("probe.html")
    probe.write_text(page.read_text(encoding="utf-8").replace(
        "</body>", CHECK.replace("BRING", json.dumps(bring))), encoding="utf-8")
    try:
        # Virtual time runs on while plotly.min.js compiles off the main thread, so on a
        # busy machine the budget can end before the map is drawn and the check runs:
        # then Chromium runs once more (fresh profile); the check must run in one of two.
        for attempt in range(2):
            dom = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp / str(attempt)}",
                                  "--window-size=1400,1000", "--enable-logging=stderr",
                                  "--v=0", "--dump-dom", probe.resolve().as_uri()],
                                 capture_output=True, text=True, timeout=240, check=True)
            found = re.search(r'<pre id="robometry-check">(.*?)</pre>', dom.stdout, re.S)
            if found:
                break
    finally:
        probe.unlink()
    console = [line for line in dom.stderr.splitlines() if ":CONSOLE" in line]
    errors = [line for line in console if re.search(r"Uncaught|Error|Failed to load", line)]
    assert found, f"the page's check did not run (twice); console errors: {errors}"
    import html

    return json.loads(html.unescape(found.group(1))), errors


def _page_is_sound(page: Path, tmp: Path, bring: str = "scroll") -> dict[str, object]:
    check, errors = _render(page, tmp, bring)
    assert not errors, errors
    assert not check["bad"], check["bad"]  # the map among them: drawn once in view
    assert int(check["map_options"]) > 0  # type: ignore[call-overload]
    text = str(check["text"])
    assert not re.search(r"\b(nan|NaN|None|RuntimeWarning)\b", text)
    assert check["first"] == "verdict" and check["verdict_rows"] == 8
    assert "structural zero" in text and "not evaluated" in text  # the legends
    assert "corner naming is unverified" not in text
    return check


needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian package chromium is not "
                                    "installed (.ci/run installs it)")


@pytest.fixture(scope="module")
def abb_rendered(report: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The ABB page checked in Chromium, the map brought into view by scrolling."""
    return _page_is_sound(report, tmp_path_factory.mktemp("chromium"))


@needs_chromium
def test_report_renders_in_headless_chromium(abb_rendered: dict[str, object],
                                             report: Path) -> None:
    assert int(abb_rendered["struct"]) > 0  # type: ignore[call-overload]
    assert report.read_text().count("data:image/png;base64,") >= 4  # static figures embedded


@needs_chromium
def test_the_page_loads_without_reading_plotly(abb_rendered: dict[str, object]) -> None:
    # at the load event plotly.js is neither in the page (as text or script) nor
    # requested nor run, the map not drawn; scrolling to the map then loaded and drew it
    # (abb_rendered checks that)
    at_load = dict(abb_rendered["at_load"])  # type: ignore[call-overload]
    assert at_load.pop("script_chars") < 1e6  # the largest: the map's data; plotly 4.8 MB
    assert at_load == {"plotly": False, "requested": False, "script": False, "map": False}


@needs_chromium
@pytest.mark.parametrize(("which", "bring"),
                         [("ur5", "click"), ("kuka", "scroll"), ("partial", "click")])
def test_every_study_page_is_sound(which: str, bring: str, request: pytest.FixtureRequest,
                                   tmp_path: Path) -> None:
    page: Path = request.getfixturevalue(which)[1]
    check = _page_is_sound(page, tmp_path / "a", bring)
    assert int(check["struct"]) > 0  # type: ignore[call-overload]
    if which != "kuka":  # UR5: simulated table without some; partial: the table lacks them
        assert int(check["noeval"]) > 0  # type: ignore[call-overload]


def test_robots_without_paper_data_get_simulated_error_inputs() -> None:
    from robometry.study.setup import setup_study

    cfg = paper_config("ur5")
    assert (cfg.errors.kinematic, cfg.errors.repeatability, cfg.errors.stiffness) == \
        ("simulated", "simulated", "none")
    setup = setup_study(cfg)
    assert setup.errors.kinematic and all(v > 0 for v in setup.errors.kinematic.values())
    assert "SIMULATED" in setup.errors.sources["kinematic"]
    assert paper_config("kuka-kr240").errors.stiffness == "paper"  # 10 % (paper Sec. 5.2)


def test_report_figures_stay_out_of_pyplot() -> None:
    # drawn on their own Agg canvas: a long-running caller collects no open pyplot figures
    import matplotlib.pyplot as plt

    from robometry.report import figures

    before = plt.get_fignums()
    fig = figures.ecdf_figure({"P1": np.arange(5.0)}, "x", "t")
    assert figures.figure_png_base64(fig).startswith("iVBOR")  # a PNG
    assert plt.get_fignums() == before
