"""The study report: a self-contained folder that works offline — one HTML page
(figures embedded as PNG, readable without JavaScript), plotly.js beside it for the
interactive map, CSV of every table and JSON of all results.

The page opens on the verdict (what each ISO characteristic detects, which point
set to test at); every cell states whether it is computed, a structural zero or not
evaluated (:mod:`robometry.report.verdict`). plotly.js (the installed plotly package's
bundle, the only one a Python install has) is written as ``plotly.min.js`` and loaded
by the page only when the interactive map comes into view or is asked for, so opening
the page neither reads nor compiles its 4.8 MB.

The output folder is built next to its destination and swapped in at the end
(:func:`robometry.files.output_folder`), so a reader sees either the previous report
or the new one, never a half-written one.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from types import SimpleNamespace
from typing import cast

import jinja2
import numpy as np

from robometry import __version__
from robometry.analysis.montecarlo import monte_carlo_json
from robometry.analysis.sensitivity import MRAD, sensitivity_json, sensitivity_rows
from robometry.analysis.sobol import CHARACTERISTICS as SOBOL_OUTPUTS
from robometry.analysis.sobol import SobolResult, sobol_json, sobol_rows
from robometry.analysis.workspace import map_patterns
from robometry.files import check_output_folder, output_folder
from robometry.output.common import rows_csv
from robometry.report import REPORT_KIND
from robometry.report.drawing import FigureDrawer, FigureJob
from robometry.report.tables import ReportTable, build_tables, plans_with_labels
from robometry.report.verdict import (
    CHARACTERISTICS,
    NOT_EVALUATED,
    STRUCTURAL,
    Verdict,
    paper_reference,
    sensitivity_summary,
    verdict,
)
from robometry.report.views import plan_view
from robometry.spatial import DEG, MM
from robometry.study.pipeline import StudyResult

INTERACTION = 0.1
"""ST − S1 from which the report lists a cell as carrying interactions (a tenth of the
output's variance comes from the input together with others)."""
INTERACTIONS_LISTED = 12
"""Interaction cells named in the note (the largest; all are in tables/sobol.csv)."""
FIGURE_POINTS = 4000
"""Configurations drawn in the map figures (the first ones: they are random already);
the CSV holds them all."""


def _f32(x: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(x, dtype="<f4").tobytes()).decode("ascii")


def map_spec(r: StudyResult) -> dict[str, object]:
    """The interactive map's data: positions [mm] and, per parameter with a map, the
    AP_P sensitivity [mm], as base64 little-endian float32 (the page decodes them)."""
    w = r.workspace
    p = w.positions[:FIGURE_POINTS] / MM
    sens = w.sensitivity[:FIGURE_POINTS] / MM
    usable = [j for j in range(len(w.parameters)) if np.all(np.isfinite(sens[:, j]))]
    return {"x": _f32(p[:, 0]), "y": _f32(p[:, 1]), "z": _f32(p[:, 2]),
            "parameters": [w.parameters[j] for j in usable],
            "colors": {w.parameters[j]: _f32(sens[:, j]) for j in usable},
            "without_map": [n for j, n in enumerate(w.parameters) if j not in usable]}


def _script_json(data: object) -> str:
    """JSON safe inside a <script> element."""
    return json.dumps(data, allow_nan=False).replace("<", "\\u003c")


def write_map_csv(r: StudyResult, path: Path) -> None:
    """The whole workspace map: joints [deg; mm for prismatic joints], measuring point
    [mm] and the AP_P sensitivity to each parameter [mm] (empty: structural zero or not
    evaluated, see study.json "cells"), one row per configuration."""
    w = r.workspace
    slide = r.setup.model.prismatic
    head = [*(f"q{i + 1}_{'mm' if p else 'deg'}" for i, p in enumerate(slide)),
            "x_mm", "y_mm", "z_mm", *(f"{p}_mm" for p in w.parameters)]
    data = np.column_stack([w.q / np.where(slide, MM, DEG), w.positions / MM,
                            w.sensitivity / MM])
    # %.6g, NaN as an empty field (what pandas' to_csv wrote, without importing pandas)
    rows = (",".join("" if v != v else f"{v:.6g}" for v in row) for row in data.tolist())
    path.write_text("\n".join([",".join(head), *rows]) + "\n", encoding="utf-8", newline="")


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def verdict_json(v: Verdict) -> dict[str, object]:
    """Per ISO characteristic: parameters detected, not detected, structural zeros and
    not evaluated (with why), and "N of M evaluated"."""
    out: dict[str, object] = {}
    for char in CHARACTERISTICS:
        row = v.matrix[char]
        ev = v.counts(char)[1]
        out[char] = {
            "evaluated": f"{ev} of {len(row)}",
            "detected": [p for p, e in row.items() if e.detected],
            "not_detected": [p for p, e in row.items() if e.detected is False],
            "structural_zero": {p: e.state.why for p, e in row.items()
                                if e.state.state == STRUCTURAL},
            "not_evaluated": {p: e.state.why for p, e in row.items()
                              if e.state.state == NOT_EVALUATED},
        }
    return out


def study_json(r: StudyResult, v: Verdict | None = None) -> dict[str, object]:
    """All results as JSON-ready data (mm, mrad); no NaN: ``null`` entries are explained
    under ``verdict`` (structural zero or not evaluated, with why)."""
    v = verdict(r) if v is None else v
    cfg = r.setup.config
    thr = cfg.sensitivity.threshold_mm * MM
    othr = cfg.sensitivity.orientation_threshold_mrad * MRAD
    c = r.comparison
    out: dict[str, object] = {
        "robometry": __version__, "robot": r.setup.model.name, "seed": cfg.seed,
        "config": cfg.model_dump(),
        "plan": {p.names[k]: {"x_mm": float(x[0] / MM), "y_mm": float(x[1] / MM),
                              "z_mm": float(x[2] / MM), "set": label}
                 for p, label in plans_with_labels(r)
                 for k, x in enumerate(p.poses[:, :3, 3])},
        "verdict": {"cells": verdict_json(v),
                    "statements": [text for text, _ in v.statements]},
        "sensitivity": sensitivity_json(r.sensitivity, thr, othr),
        "map_patterns": [{"parameter": p.parameter, "mean_mm": p.mean_m / MM, "cv": p.cv,
                          "rho_axis": p.rho_axis, "rho_centre": p.rho_centre,
                          "rho_height": p.rho_height, "rho_mid_height": p.rho_mid_height,
                          "pattern": p.pattern} for p in r.patterns],
        "design": {"points": list(r.designed.names),
                   "worst_ratio": [_finite(x) for x in r.design.worst_ratio],
                   "comparison": {n: {"detected": float(c.detected[i]),
                                      "worst_ratio": _finite(c.worst_ratio[i])}
                                  for i, n in enumerate(c.names)},
                   "worst_ratio_null": "undefined: no parameter within the choice of points "
                                       "has a computed sensitivity",
                   "excluded_beyond_choice": list(c.excluded)},
    }
    if r.monte_carlo is not None:
        out["combined_monte_carlo"] = monte_carlo_json(r.monte_carlo)
    if r.sobol is not None:
        out["global_sensitivity"] = sobol_json(r.sobol)
    if r.validation is not None:
        inc = r.validation.increase_percent
        out["validation"] = {"load_kg": r.validation_load_kg, "robots": len(inc),
                             "mean_increase_percent": float(np.mean(inc)),
                             "increase_percent_p5_p50_p95":
                                 np.percentile(inc, [5, 50, 95]).tolist(),
                             "share_of_robots_with_increase": float(np.mean(inc > 0)),
                             "paper": paper_reference(r)}
    return out


def summary_lines(r: StudyResult, v: Verdict | None = None) -> list[str]:
    """The verdict's statements as plain lines (for the terminal)."""
    return [text for text, _ in (verdict(r) if v is None else v).statements]


PLOTLY_FILE = "plotly.min.js"
"""plotly.js beside the page, loaded by it only for the interactive map (the page's
script names it too)."""


def check_report_folder(out_dir: str | Path) -> Path:
    """The report folder, checked before any work: a new or empty folder or an earlier
    report (only the files robometry wrote there are replaced)."""
    return check_output_folder(out_dir, "--out", REPORT_KIND)


def _plan_job(r: StudyResult) -> FigureJob:
    c = r.setup.cube
    return ("draw_plan", (), plan_view(
        r.setup.model, r.setup.plan, c,
        None if c is None else c.plane_corners_m(r.setup.config.plan.plane),
        plans_with_labels(r)[1:], n_cloud=2000))


def _kinematic_job(r: StudyResult) -> FigureJob:
    s = r.sensitivity
    return ("sensitivity_heatmap", (
        s.positioning_accuracy / MM, s.points, s.parameters,
        r.setup.config.sensitivity.threshold_mm,
        "Positioning accuracy AP_P vs kinematic errors [mm]",
        tuple(p for p in s.no_error_given if p in s.parameters)), {})


def _maps_job(r: StudyResult) -> FigureJob | None:
    w = r.workspace
    show = [n for n in ("theta1", "theta2", "k2", "k3") if n in w.parameters and
            np.all(np.isfinite(w.sensitivity[:, w.parameters.index(n)]))]
    return None if not show else ("workspace_maps_figure", (
        w.positions[:FIGURE_POINTS],
        {n: w.sensitivity[:FIGURE_POINTS, w.parameters.index(n)] / MM for n in show}), {})


def _montecarlo_job(r: StudyResult) -> FigureJob | None:
    mc = r.monte_carlo
    return None if mc is None else ("ecdf_figure", (
        {p: mc.AP_P[:, i] / MM for i, p in enumerate(mc.points)}, "AP_P [mm]",
        "AP_P of each test point over the virtual robots (distribution functions)"), {})


def _validation_job(r: StudyResult) -> FigureJob | None:
    if r.validation is None:
        return None
    ref = paper_reference(r)
    return ("histogram", (
        {"arc vs ISO, per drawn robot": r.validation.increase_percent},
        "increase of the mean AP_P [%]", "How much larger the arc's mean AP_P is, "
        "robot by robot",
        None if ref is None else float(ref["increase_percent"]),  # type: ignore[arg-type]
        "" if ref is None else f"paper: {float(ref['increase_percent']):+.1f} % "  # type: ignore[arg-type]
        f"(one real {r.setup.model.name})"), {})


def _sobol_job(r: StudyResult) -> FigureJob | None:
    so = r.sobol
    return None if so is None else ("sobol_heatmap", (
        so.ST, so.S1, so.structural, so.constant, [x.name for x in so.inputs],
        SOBOL_OUTPUTS, so.points,
        f"Total Sobol' indices ST (colour) and first-order S1 (dots), N = {so.N}"), {})


_FIGURES: dict[str, tuple[tuple[str, ...], Callable[[StudyResult], FigureJob | None]]] = {
    "plan": (("setup", "arc", "designed", "d_optimal"), _plan_job),
    "kinematic": (("setup", "sensitivity"), _kinematic_job),
    "maps": (("workspace",), _maps_job),
    "montecarlo": (("monte_carlo",), _montecarlo_job),
    "validation": (("setup", "validation", "validation_load_kg"), _validation_job),
    "sobol": (("sobol",), _sobol_job),
}
"""The report's figures by the page's names: the :class:`StudyResult` fields each
shows (all it reads), and the function making its job."""


def figure_jobs(r: StudyResult) -> dict[str, FigureJob | None]:
    """The report's figures as jobs for :mod:`robometry.report.drawing`, by the page's
    names; None where the study has nothing to show."""
    return {name: make(r) for name, (_, make) in _FIGURES.items()}


class FigureFeed:
    """Hands each report figure to ``drawer`` as soon as a running study has made the
    fields it shows: pass it as :func:`~robometry.study.pipeline.run_study`'s ``done``;
    :func:`write_report` with the same drawer then draws only the others."""

    def __init__(self, drawer: FigureDrawer) -> None:
        self._drawer = drawer
        self._fields: dict[str, object] = {}

    def __call__(self, step: str, fields: Mapping[str, object]) -> None:
        self._fields.update(fields)
        for name, (needs, make) in _FIGURES.items():
            if name not in self._drawer and all(f in self._fields for f in needs):
                # a stand-in for the result: the function reads only the fields it needs
                job = make(cast(StudyResult, SimpleNamespace(**self._fields)))
                self._drawer.submit(name, job)


def _notes(r: StudyResult) -> dict[str, str]:
    cfg = r.setup.config
    thr = cfg.sensitivity.threshold_mm
    w, mc = r.workspace, r.monte_carlo
    ref = paper_reference(r)
    val = "No errors given: not evaluated." if r.validation is None else (
        f"{len(r.validation.increase_percent)} robots drawn from the error distributions, "
        f"each tested at the ISO points and at the arc ({cfg.sensitivity.cycles} cycles, "
        f"{r.validation_load_kg:g} kg load — "
        + ("a second load set by study.validation_load_kg)" if
           cfg.study.validation_load_kg is not None else "the study's one test load)")
        + ". The paper's experiment used one real robot; here the first drawn robot plays "
        "its part (a single draw, like the paper's one robot), and the mean and 5–95 % band "
        "over all drawn robots show how much that one draw could vary.")
    if r.validation is not None and ref is not None:
        val += (f" Measured ({ref['source']}): mean AP_P {ref['iso_mean']} mm at the ISO points, "
                f"{ref['arc_mean']} mm at the arc, {float(ref['increase_percent']):+.1f} %"  # type: ignore[arg-type]
                + (f"; {ref['note']}." if "note" in ref else "."))
    elif r.validation is not None:
        val += " The paper did not measure this robot: no paper reference is shown."
    return {
        "plan": _plan_note(r),
        "montecarlo": "No errors given: not evaluated." if mc is None else
        f"{mc.n_robots} virtual robots, every kinematic parameter, joint stiffness and joint "
        "repeatability error drawn at once from its distribution; the controller keeps the "
        "nominal model. The probability column is the share of robots whose test reports more "
        f"than {thr:g} mm. Mean and 5–95 % band over the robots.",
        "maps": f"{len(w.q)} random configurations within the joint limits (paper: 2000); at "
        "each, the AP_P one error alone would cause. Patterns: Spearman rank correlation ρ of "
        "the map with each geometric feature; 'uniform' when the coefficient of variation is "
        "below 5 %. The workspace centre is the base axis at shoulder height. A single draw "
        f"of configurations (seed {cfg.seed}).",
        "design": f"Seven points M at 30° steps on a 180° arc above the cube, high and far "
        f"(paper Sec. 5.4); {len(r.designed.names)} points D1–D{len(r.designed.names)} chosen "
        "from the map's configurations, one at a time, to maximise the worst detectability "
        "ratio (best AP_P over the set / threshold) over the parameters that some point can "
        "detect; and as many points O maximising the determinant of the identification "
        "information matrix (D-optimal calibration design, parameters scaled by their "
        "standard deviations). Left out of the worst ratio as beyond any choice of points "
        f"(undetectable anywhere, or the same everywhere): "
        f"{', '.join(r.comparison.excluded) or 'none'}. The designs are drawn from one map "
        "(a single draw of candidate configurations).",
        "validation": val,
        **({} if r.sobol is None else sobol_notes(r.sobol)),
    }


def interaction_cells(r: SobolResult, gap: float = INTERACTION
                      ) -> list[tuple[str, str, str, int, int, int]]:
    """Cells (characteristic, point, input, m, i, j) with ST − S1 ≥ ``gap`` and beyond
    the two bootstrap half-widths together (not sampling noise), largest first: the
    share of the output's variance the input causes only together with other inputs."""
    ok = np.isfinite(r.ST) & np.isfinite(r.S1)
    diff = np.where(ok, r.ST - r.S1, -np.inf)
    noise = np.where(ok, r.ST_conf + r.S1_conf, np.inf)
    found = [(float(diff[m, i, j]), m, i, j)
             for m, i, j in zip(*np.nonzero((diff >= gap) & (diff > noise)), strict=True)]
    return [(SOBOL_OUTPUTS[m], r.points[i], r.inputs[j].name, m, i, j)
            for _, m, i, j in sorted(found, key=lambda t: -t[0])]


def sobol_notes(r: SobolResult) -> dict[str, str]:
    """The Sobol' section's notes: how the indices were computed (sample count,
    estimators, bootstrap intervals, ΣS1), and the cells with large interactions."""
    conf, resamples = r.settings["conf_level"], r.settings["bootstrap_resamples"]
    sums = [float(np.nansum(r.S1[m, i])) for m in range(len(SOBOL_OUTPUTS))
            for i in range(len(r.points)) if not r.constant[m, i]]
    half = np.concatenate([r.ST_conf[np.isfinite(r.ST_conf)], r.S1_conf[np.isfinite(r.S1_conf)]])
    n_struct = int(np.sum(r.structural & ~r.constant[..., None]))
    constant = [f"{c} at {p}" for m, c in enumerate(SOBOL_OUTPUTS)
                for i, p in enumerate(r.points) if r.constant[m, i]]
    how = (f"Variance-based global sensitivity (beyond the paper's one-at-a-time analysis): "
           f"every error source drawn at once from its distribution, N = {r.N} base samples "
           f"of a scrambled Sobol' sequence in Saltelli's scheme, {r.evaluations} robots "
           f"({len(r.inputs)} inputs), each running the ISO pose test at the test plan "
           f"({r.settings['n_cycles']} cycles). S1: first-order index (Saltelli et al. 2010), "
           "ST: total index (Jansen 1999), as SALib computes them; colour ST, dot area S1; "
           "ST − S1 is the share of the variance the input causes only together with others. "
           f"Bootstrap half-widths at {100 * float(conf):g} % ({resamples} resamples)"  # type: ignore[arg-type]
           + (f": median {np.median(half):.2f}, largest {np.max(half):.2f}" if half.size
              else "") + "."
           + (f" ΣS1 over the inputs from {min(sums):.2f} to {max(sums):.2f} "
              "(1: additive)." if sums else "")
           + f" {n_struct} structural zeros (the output does not depend on the input); "
           + (f"constant outputs: {', '.join(constant)}." if constant else
              "no output is constant.")
           + " Every index with its interval in tables/sobol.csv and study.json.")
    cells = interaction_cells(r)
    if not cells:
        inter = (f"No cell has ST − S1 ≥ {INTERACTION:g} beyond its bootstrap intervals "
                 f"(ST − S1 > both half-widths together) at N = {r.N}: no interaction is "
                 "resolved at this sample count.")
    else:
        listed = "; ".join(
            f"{c} at {p}, {x}: ST {r.ST[m, i, j]:.2f} ± {r.ST_conf[m, i, j]:.2f}, "
            f"S1 {r.S1[m, i, j]:.2f} ± {r.S1_conf[m, i, j]:.2f}"
            for c, p, x, m, i, j in cells[:INTERACTIONS_LISTED])
        more = len(cells) - INTERACTIONS_LISTED
        inter = (f"Interactions, ST − S1 ≥ {INTERACTION:g} and beyond both bootstrap "
                 "half-widths together (largest first, ± bootstrap "
                 f"half-width at {100 * float(conf):g} %, N = {r.N}): {listed}"  # type: ignore[arg-type]
                 + (f"; and {more} more in tables/sobol.csv." if more > 0 else "."))
    return {"sobol": how, "sobol_interactions": inter}


def write_report(r: StudyResult, out_dir: str | Path, drawer: FigureDrawer | None = None
                 ) -> Path:
    """Write index.html, plotly.min.js, tables/*.csv and study.json into ``out_dir``: a
    new folder, or an earlier report, which is replaced whole; anything else is refused.
    The figures are drawn by ``drawer`` (say, in its helper process), else here."""
    import plotly.offline

    target = check_report_folder(out_dir)
    drawer = drawer if drawer is not None else FigureDrawer()
    for name, (_, make) in _FIGURES.items():  # first: a helper draws them meanwhile
        if name not in drawer:
            drawer.submit(name, make(r))
    cfg = r.setup.config
    v = verdict(r)
    tables = build_tables(r, v)
    s = r.sensitivity
    agreement = np.nanmax(np.abs(s.positioning_accuracy_first_order - s.positioning_accuracy)) \
        if np.any(np.isfinite(s.positioning_accuracy)) else np.nan
    plotly_js = plotly.offline.get_plotlyjs()
    files = ["study.json", PLOTLY_FILE, *(f"tables/{t.name}.csv" for t in tables.values()),
             "tables/sensitivity_cells.csv", "tables/workspace_map.csv",
             *(() if r.sobol is None else ("tables/sobol.csv",))]
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(resources.files("robometry.report") / "templates")),
        autoescape=jinja2.select_autoescape(["html", "j2"]))
    page = {"robot": r.setup.model.name, "description": r.setup.model.description,
            "seed": cfg.seed, "version": __version__,
            "threshold_mm": cfg.sensitivity.threshold_mm,
            "orientation_threshold_mrad": cfg.sensitivity.orientation_threshold_mrad,
            "statements": v.statements, "tables": {k: t.html() for k, t in tables.items()},
            "notes": _notes(r),
            "first_order_agreement": "not computed (no error given)"
            if not np.isfinite(agreement) else f"{agreement / MM:.1e} mm",
            "repetitions": cfg.sensitivity.repetitions, "cycles": cfg.sensitivity.cycles,
            "oat_note": sensitivity_summary(r),
            "load": f"{r.setup.payload.mass_kg:g} kg at "
                    f"{np.round(r.setup.payload.cg_m / MM, 1).tolist()} mm in the flange frame",
            "map_spec": _script_json(map_spec(r)), "plotly_mb": f"{len(plotly_js) / 1e6:.1f}",
            "files": files, "sobol": r.sobol is not None}
    with output_folder(target, "--out", REPORT_KIND) as folder:
        folder.write_text(PLOTLY_FILE, plotly_js)
        folder.write_text("study.json", json.dumps(study_json(r, v), indent=1,
                                                   allow_nan=False) + "\n")
        for t in tables.values():
            folder.write_text(f"tables/{t.name}.csv", t.csv())
        _write_cells_csv(r, folder.path("tables/sensitivity_cells.csv"))
        if r.sobol is not None:
            _write_rows_csv(sobol_rows(r.sobol), folder.path("tables/sobol.csv"))
        write_map_csv(r, folder.path("tables/workspace_map.csv"))
        # last: the figures, drawn meanwhile by a helper, are what the page waits for
        folder.write_text("index.html", env.get_template("index.html.j2").render(
            figures=drawer.results(), **page))
    return target / "index.html"


def _write_cells_csv(r: StudyResult, path: Path) -> None:
    """Every sensitivity cell as one tidy row (test, point, parameter, component, value,
    p5, p95, detectable, structural_zero, reason) [mm, mrad]."""
    cfg = r.setup.config.sensitivity
    _write_rows_csv(sensitivity_rows(r.sensitivity, cfg.threshold_mm * MM,
                                     cfg.orientation_threshold_mrad * MRAD), path)


def _write_rows_csv(rows: list[dict[str, object]], path: Path) -> None:
    """Tidy rows as CSV, ``None`` as an empty field."""
    path.write_text(rows_csv(rows), encoding="utf-8", newline="")


def _plan_note(r: StudyResult) -> str:
    c = r.setup.cube
    kind = r.setup.plan.settings.get("kind", "")
    sets = ("Then the arc M1–M7 (paper Sec. 5.4) and the designed points D (max-min "
            "detectability) and O (D-optimal), chosen from the workspace map.")
    if c is not None:
        order = ", ".join(r.setup.plan.names)
        return (f"ISO 9283 cube: centre {np.round(c.center_m / MM, 1).tolist()} mm, edge "
                f"{c.edge_m / MM:.1f} mm, plane {r.setup.config.plan.plane}; P1 at the centre "
                f"of the plane, P2–P5 at {r.setup.config.plan.fraction:.0%} of the diagonal "
                f"from the corners (ISO 9283 clause 6.8). Listed in the order the robot "
                f"visits them in every cycle ({order}: the pose sequence ISO 9283 prescribes "
                f"for the AP and RP tests, P1 first and then round the plane). {sets} Joint "
                "solutions on one IK branch.")
    return f"Test points given in the configuration ({kind}). {sets}"


__all__ = ["ReportTable", "build_tables", "map_patterns", "study_json", "summary_lines",
           "write_report"]
