"""Static figures (matplotlib, Agg backend), written atomically as PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from robometry.files import atomic_output
from robometry.iso9283.geometry import Cube
from robometry.iso9283.plan import TestPlan
from robometry.robot.model import RobotModel
from robometry.spatial import MM

_EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
          (0, 4), (1, 5), (2, 6), (3, 7)]


def save_figure(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Save ``fig`` as PNG (or the format of the suffix) atomically; returns the path."""
    target = Path(path)
    try:
        with atomic_output(target, "figure") as tmp:
            fig.savefig(tmp, format=target.suffix.lstrip(".") or "png", dpi=dpi,
                        bbox_inches="tight")
    finally:
        plt.close(fig)
    return target


def plan_figure(model: RobotModel, plan: TestPlan, cube: Cube | None = None,
                plane_corners_m: np.ndarray | None = None, seed: int = 0) -> Figure:
    """3-D view [mm] of the robot's reachable positions (random configurations within
    the limits), the test cube and plane, the plan's points and the arm at the first
    point."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.q_min, model.q_max, (4000, model.n_joints))
    cloud = model.fk(q)[:, :3, 3] / MM
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*cloud.T, s=2, alpha=0.12, color="tab:gray", label="reachable (random q)")
    if cube is not None:
        c = cube.corners_m / MM
        for i, j in _EDGES:
            ax.plot(*np.stack([c[i], c[j]]).T, color="tab:blue", lw=1)
    if plane_corners_m is not None:
        k = np.vstack([plane_corners_m, plane_corners_m[:1]]) / MM
        ax.plot(*k.T, color="tab:orange", lw=1.5, label="test plane")
    pts = plan.poses[:, :3, 3] / MM
    ax.scatter(*pts.T, s=30, color="tab:red", depthshade=False, label="command poses")
    for name, p in zip(plan.names, pts, strict=True):
        ax.text(*p, f" {name}", fontsize=9)
    arm = model.link_frames(plan.joints[0])[:, :3, 3] / MM
    tip = plan.poses[0, :3, 3] / MM
    ax.plot(*np.vstack([arm, tip]).T, "-o", color="k", lw=2, ms=3,
            label=f"arm at {plan.names[0]} ({plan.branch})")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(f"{model.name}: test plan in the workspace (base frame)")
    lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))  # true proportions
    ax.legend(loc="upper left", fontsize=8)
    return fig


def figure_png_base64(fig: Figure, dpi: int = 110) -> str:
    """A figure as a base64 PNG for embedding in a self-contained page."""
    import base64
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def sensitivity_heatmap(values_mm: np.ndarray, points: tuple[str, ...],
                        parameters: tuple[str, ...], threshold_mm: float, title: str) -> Figure:
    """Points × parameters heat map [mm]; cells below the threshold hatched, structural
    zeros blank."""
    size = (min(2 + 0.42 * len(parameters), 16), 1.2 + 0.45 * len(points))
    fig, ax = plt.subplots(figsize=size)
    masked = np.ma.masked_invalid(values_mm)
    im = ax.imshow(masked, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(parameters)), parameters, rotation=90, fontsize=8)
    ax.set_yticks(range(len(points)), points, fontsize=9)
    for i in range(len(points)):
        for j in range(len(parameters)):
            v = values_mm[i, j]
            if np.isfinite(v) and v < threshold_mm:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                           edgecolor="white", lw=0))
    fig.colorbar(im, ax=ax, label="mm", fraction=0.03)
    ax.set_title(f"{title} (hatched: below {threshold_mm:g} mm, blank: structural zero)",
                 fontsize=10)
    return fig


def histogram(samples: dict[str, np.ndarray], xlabel: str, title: str,
              marker: float | None = None, marker_label: str = "") -> Figure:
    """Overlaid histograms of named samples, with an optional vertical marker."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for name, s in samples.items():
        ax.hist(s, bins=40, alpha=0.55, label=name)
    if marker is not None:
        ax.axvline(marker, color="k", ls="--", lw=1, label=marker_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("robots")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return fig


def workspace_maps_figure(positions_m: np.ndarray, values_mm: dict[str, np.ndarray]) -> Figure:
    """3-D scatter maps [mm] of AP_P sensitivity, one panel per parameter (paper Figs. 14–17)."""
    names = list(values_mm)
    cols = 2
    rows = (len(names) + 1) // 2
    fig = plt.figure(figsize=(10, 4.4 * rows))
    p = positions_m / MM
    for k, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        sc = ax.scatter(*p.T, c=values_mm[name], s=4, cmap="viridis")
        ax.set_title(f"AP_P sensitivity to {name}", fontsize=10)
        ax.set_xlabel("x [mm]", fontsize=8)
        ax.set_ylabel("y [mm]", fontsize=8)
        ax.set_zlabel("z [mm]", fontsize=8)
        ax.tick_params(labelsize=7)
        fig.colorbar(sc, ax=ax, shrink=0.6, label="mm")
    return fig
