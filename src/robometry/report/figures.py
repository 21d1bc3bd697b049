"""Static figures (matplotlib, Agg backend), written atomically as PNG.

The figures are plain :class:`~matplotlib.figure.Figure` objects drawn by the Agg
canvas, outside pyplot: nothing registers with pyplot's figure manager, and pyplot is
not imported for them. Importing this module still selects the Agg backend for the
callers that draw with pyplot themselves (``calibrate --figure``)."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from robometry.files import atomic_output
from robometry.spatial import MM

if TYPE_CHECKING:  # the drawing needs none of them (a helper process draws without them)
    from robometry.iso9283.geometry import Cube
    from robometry.iso9283.plan import TestPlan
    from robometry.robot.model import RobotModel

KEY_CHARS = 18
"""Characters per line of a key beside a plot (8 pt text in 1.6 in, its mark beside it)."""
_EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
          (0, 4), (1, 5), (2, 6), (3, 7)]


def save_figure(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Save ``fig`` as PNG (or the format of the suffix) atomically; returns the path."""
    target = Path(path)
    try:
        with atomic_output(target, "figure") as tmp, _drawing():
            fig.savefig(tmp, format=target.suffix.lstrip(".") or "png", dpi=dpi,
                        bbox_inches="tight")
    finally:
        if fig.canvas.manager is not None:  # a pyplot figure: pyplot lets it go
            import matplotlib.pyplot as plt

            plt.close(fig)
    return target


def _drawing() -> AbstractContextManager[None]:
    """The settings figures are drawn with: text unhinted (FreeType's hinting of every
    glyph took a sixth of the report's drawing time; at 100–130 dpi it reads the same)."""
    return matplotlib.rc_context({"text.hinting": "none"})


def new_figure(figsize: tuple[float, float]) -> Figure:
    """An empty figure of ``figsize`` [in] on its own Agg canvas (not pyplot's)."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _solid_dot(area_pt2: float) -> float:
    """Marker area [pt²] of a dot without outline as large as a scatter dot of
    ``area_pt2`` with its default outline (``lines.linewidth`` wide, 1.5 pt)."""
    return float((np.sqrt(area_pt2) + matplotlib.rcParams["lines.linewidth"]) ** 2)


_SET_STYLE = {"ISO": ("tab:red", "o"), "arc": ("tab:green", "^"),
              "max-min": ("tab:purple", "s"), "D-optimal": ("tab:orange", "D")}


def plan_figure(model: RobotModel, plan: TestPlan, cube: Cube | None = None,
                plane_corners_m: np.ndarray | None = None, seed: int = 0,
                extra: Sequence[tuple[TestPlan, str]] = (), n_cloud: int = 4000) -> Figure:
    """3-D view [mm] of the robot's reachable positions (random configurations within
    the limits), the test cube and plane, the plan's points and the arm at the first
    point; ``extra`` point sets (plan, label) are drawn beside them, each in its own
    colour and marker. Fixed layout (no tight bounding box: it redraws the figure)."""
    from robometry.report.views import plan_view

    return draw_plan(**plan_view(model, plan, cube, plane_corners_m, extra, seed, n_cloud))


def draw_plan(robot_name: str, cloud_mm: np.ndarray, arm_mm: np.ndarray, arm_label: str,
              sets: Sequence[tuple[str, str, Sequence[str], np.ndarray]],
              cube_corners_mm: np.ndarray | None, plane_corners_mm: np.ndarray | None
              ) -> Figure:
    """:func:`plan_figure` from plain arrays and names [mm] (what
    :func:`robometry.report.views.plan_view` computes from the model and the plans), so
    that a process with matplotlib alone can draw it: ``sets`` are (the set's label,
    which picks its colour and marker, its legend label, point names, positions (k, 3))."""
    fig = new_figure((9, 5.6))
    ax: Any = fig.add_axes((0.0, 0.0, 0.7, 0.94), projection="3d")  # mplot3d: untyped
    # dots without outline (the size of outlined s=2 dots) and without depth shading:
    # half the drawing, and the faint cloud stays visible behind the points
    ax.scatter(*cloud_mm.T, s=_solid_dot(2.0), linewidths=0, depthshade=False, alpha=0.12,
               color="tab:gray", label="reachable (random q)")
    if cube_corners_mm is not None:
        for i, j in _EDGES:
            ax.plot(*np.stack([cube_corners_mm[i], cube_corners_mm[j]]).T, color="tab:blue",
                    lw=1)
    if plane_corners_mm is not None:
        k = np.vstack([plane_corners_mm, plane_corners_mm[:1]])
        ax.plot(*k.T, color="tab:orange", lw=1.5, label="test plane")
    for label, legend, names, pts in sets:
        color, marker = next((v for key, v in _SET_STYLE.items() if label.startswith(key)),
                             ("tab:red", "o"))
        ax.scatter(*pts.T, s=30, color=color, marker=marker, depthshade=False, label=legend)
        for name, p in zip(names, pts, strict=True):
            ax.text(*p, f" {name}", fontsize=8, color=color)
    ax.plot(*arm_mm.T, "-o", color="k", lw=2, ms=3, label=arm_label)
    _label_3d(ax, ticks=6)
    fig.suptitle(f"{robot_name}: test points in the workspace (base frame)", fontsize=10,
                 x=0.35, y=0.985)
    lo, hi = cloud_mm.min(axis=0), cloud_mm.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo), zoom=0.85)  # true proportions; room for the labels
    fig.legend(loc="upper left", bbox_to_anchor=(0.68, 0.92), fontsize=8)
    return fig


def _label_3d(ax: Any, ticks: int) -> None:  # an mplot3d Axes3D (untyped)
    # at most about ``ticks`` intervals per axis: matplotlib's default of up to 11 ticks
    # crowds a small 3-D panel, and each tick is a line and a text drawn one by one
    ax.locator_params(nbins=ticks)
    ax.set_xlabel("x [mm]", fontsize=8, labelpad=6)
    ax.set_ylabel("y [mm]", fontsize=8, labelpad=6)
    ax.set_zlabel("z [mm]", fontsize=8, labelpad=10)
    ax.tick_params(labelsize=7)
    ax.tick_params(axis="z", pad=5)


def figure_png_base64(fig: Figure, dpi: int = 100) -> str:
    """A figure as a base64 PNG for embedding in a self-contained page (drawn once, in
    its own fixed layout)."""
    import base64
    import io

    buf = io.BytesIO()
    with _drawing():
        fig.savefig(buf, format="png", dpi=dpi)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def sensitivity_heatmap(values_mm: np.ndarray, points: tuple[str, ...],
                        parameters: tuple[str, ...], threshold_mm: float, title: str,
                        not_evaluated: Sequence[str] = ()) -> Figure:
    """Points × parameters heat map [mm]: below the threshold hatched, structural zeros
    blank with "/", parameters ``not_evaluated`` grey with "n/e" (three states, key
    below the map)."""
    w, h = min(2.5 + 0.42 * len(parameters), 16), 2.3 + 0.42 * len(points)
    fig = new_figure((w, h))
    # fixed layout, in inches: tick labels left, names and key below, colour bar right
    ax = fig.add_axes((0.6 / w, 1.35 / h, 1 - 1.6 / w, 1 - 1.75 / h))
    cax = fig.add_axes((1 - 0.85 / w, 1.35 / h, 0.15 / w, 1 - 1.75 / h))
    masked = np.ma.masked_invalid(values_mm)
    im = ax.imshow(masked, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(parameters)), parameters, rotation=90, fontsize=8)
    ax.set_yticks(range(len(points)), points, fontsize=9)
    grey: list[Rectangle] = []
    below: list[Rectangle] = []
    for i in range(len(points)):
        for j, p in enumerate(parameters):
            v = values_mm[i, j]
            if p in not_evaluated:
                grey.append(Rectangle((j - 0.5, i - 0.5), 1, 1))
                ax.text(j, i, "n/e", ha="center", va="center", fontsize=6, color="#4a5663")
            elif not np.isfinite(v):
                ax.text(j, i, "/", ha="center", va="center", fontsize=8, color="#98a2ad")
            elif v < threshold_mm:
                below.append(Rectangle((j - 0.5, i - 0.5), 1, 1))
    # one artist per kind of cell, not one per cell (the cells lie within the image)
    ax.add_collection(PatchCollection(grey, facecolor="#d5d9de", linewidth=0), autolim=False)
    ax.add_collection(PatchCollection(below, facecolor="none", edgecolor="white", hatch="///",
                                      linewidth=0), autolim=False)
    fig.colorbar(im, cax=cax, label="mm")
    ax.set_title(title, fontsize=10)
    key = [Patch(facecolor="tab:olive", hatch="///", edgecolor="white",
                 label=f"below {threshold_mm:g} mm (not detected)"),
           Patch(facecolor="white", edgecolor="#98a2ad", label="/ structural zero"),
           Patch(facecolor="#d5d9de", label="n/e not evaluated (no error value given)")]
    fig.legend(handles=key, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=3,
               fontsize=8, frameon=False)
    return fig


def ecdf_figure(samples: dict[str, np.ndarray], xlabel: str, title: str) -> Figure:
    """Empirical distribution functions of named samples, one line each (readable where
    overlaid histograms are not); key outside the axes."""
    fig, ax = _with_key_right()
    for name, s in samples.items():
        x = np.sort(s)
        ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post", label=name, lw=1.4)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("share of robots ≤ x")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)
    _key_right(fig, ax)
    return fig


def _with_key_right() -> tuple[Figure, Any]:
    """An 8 × 3.6 in figure, fixed layout, the right fifth kept for the key."""
    fig = new_figure((8, 3.6))
    return fig, fig.add_axes((0.08, 0.15, 0.7, 0.75))


def _key_right(fig: Figure, ax: Any) -> None:
    """The key of ``ax`` in the right fifth of a :func:`_with_key_right` figure, long
    labels wrapped to its width (1.6 in) instead of running off the figure."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, [textwrap.fill(t, KEY_CHARS) for t in labels], loc="upper left",
               bbox_to_anchor=(0.8, 0.9), fontsize=8)


def histogram(samples: dict[str, np.ndarray], xlabel: str, title: str,
              marker: float | None = None, marker_label: str = "") -> Figure:
    """Histograms of named samples, with an optional vertical marker; key outside the
    axes, never over the data."""
    fig, ax = _with_key_right()
    for name, s in samples.items():
        # one filled outline per sample, not one patch per bar: the same picture
        ax.hist(s, bins=40, histtype="stepfilled", alpha=0.8 if len(samples) == 1 else 0.55,
                label=name)
    if marker is not None:
        ax.axvline(marker, color="k", ls="--", lw=1, label=marker_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("robots")
    ax.set_title(title, fontsize=10)
    _key_right(fig, ax)
    return fig


def workspace_maps_figure(positions_m: np.ndarray, values_mm: dict[str, np.ndarray]) -> Figure:
    """3-D scatter maps [mm] of AP_P sensitivity, one panel per parameter (paper
    Figs. 14–17); room kept for the z ticks and label beside each colour bar."""
    names = list(values_mm)
    cols = 2
    rows = (len(names) + 1) // 2
    fig = new_figure((11, 4.0 * rows))
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.95, wspace=0.15, hspace=0.12)
    p = positions_m / MM
    for k, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        # the colour is the value: no depth shading (it would fade the colours the bar
        # reads); dots without outline, the size of outlined s=4 dots, draw in half the time
        sc = ax.scatter(*p.T, c=values_mm[name], s=_solid_dot(4.0), linewidths=0,
                        depthshade=False, cmap="viridis")
        ax.set_title(f"AP_P sensitivity to {name}", fontsize=10)
        _label_3d(ax, ticks=4)
        ax.set_box_aspect(None, zoom=0.8)
        fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.12, label="mm")
    return fig


def sobol_heatmap(ST: np.ndarray, S1: np.ndarray, structural: np.ndarray,
                  constant: np.ndarray, inputs: Sequence[str], characteristics: Sequence[str],
                  points: Sequence[str], title: str) -> Figure:
    """Total Sobol' indices ST (C characteristics, k points, D inputs) as a heat map:
    rows the inputs, columns characteristic × point (characteristics named on top),
    a white dot of area ∝ S1 in each computed cell; structural zeros blank with "/",
    constant outputs grey with "=" (three states, key below). Fixed layout, in inches."""
    C, k, D = ST.shape
    cols = C * k
    cell = min(0.2, 14.0 / cols)
    w, h = 1.5 + cell * cols + 1.0, 2.2 + 0.18 * D
    fig = new_figure((w, h))
    ax = fig.add_axes((1.3 / w, 1.3 / h, cell * cols / w, 0.18 * D / h))
    cax = fig.add_axes((1 - 0.8 / w, 1.3 / h, 0.12 / w, 0.18 * D / h))
    grid = ST.transpose(2, 0, 1).reshape(D, cols)  # (D, C k): columns by characteristic
    s1 = S1.transpose(2, 0, 1).reshape(D, cols)
    zero = structural.transpose(2, 0, 1).reshape(D, cols)
    const = np.repeat(constant.reshape(1, cols), D, axis=0)
    im = ax.imshow(np.ma.masked_where(zero | const | ~np.isfinite(grid), grid),
                   cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(cols), [points[i % k] for i in range(cols)], rotation=90, fontsize=6)
    ax.set_yticks(range(D), list(inputs), fontsize=7)
    top = ax.secondary_xaxis("top")
    top.set_xticks([m * k + (k - 1) / 2 for m in range(C)], list(characteristics), fontsize=7)
    top.tick_params(length=0)
    for m in range(1, C):
        ax.axvline(m * k - 0.5, color="white", lw=2)
    for j in range(cols):
        if const[0, j]:
            ax.add_patch(Rectangle((j - 0.5, -0.5), 1, D, color="#d5d9de", lw=0))
    yy, xx = np.nonzero(zero & ~const)
    for y, x in zip(yy, xx, strict=True):
        ax.text(float(x), float(y), "/", ha="center", va="center", fontsize=6, color="#98a2ad")
    for col in np.flatnonzero(const[0]):
        ax.text(float(col), -0.5 + D / 2, "=", ha="center", va="center", fontsize=7,
                color="#4a5663")
    area = 110.0 * cell / 0.2  # points² of a dot for S1 = 1 (inside its cell)
    ok = np.isfinite(s1) & ~zero & ~const
    yy, xx = np.nonzero(ok)
    ax.scatter(xx, yy, s=area * np.clip(s1[ok], 0.0, 1.0), color="white", edgecolors="k",
               linewidths=0.3)
    fig.colorbar(im, cax=cax, label="ST (total index)")
    fig.suptitle(title, fontsize=10, y=1 - 0.12 / h, va="top")
    key = [*(ax.scatter([], [], s=area * v, color="white", edgecolors="k", linewidths=0.3,
                         label=f"S1 = {v:g}") for v in (0.25, 0.5, 1.0)),
           Patch(facecolor="white", edgecolor="#98a2ad",
                 label="/ structural zero (the output does not depend on the input)"),
           Patch(facecolor="#d5d9de", label="= constant output (does not vary)")]
    fig.legend(handles=key, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=5,
               fontsize=7, frameon=False)
    return fig
