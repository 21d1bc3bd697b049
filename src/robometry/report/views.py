"""What the report's figures show that is computed from the robot model and the test
plans, as plain arrays and names [mm], apart from the drawing: a figure can then be drawn
in a process that has matplotlib alone (see :mod:`robometry.report.drawing`), without
the model, the plans or the kinematics kernels."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from robometry.iso9283.geometry import Cube
from robometry.iso9283.plan import TestPlan
from robometry.robot.model import RobotModel
from robometry.spatial import MM


def plan_view(model: RobotModel, plan: TestPlan, cube: Cube | None = None,
              plane_corners_m: np.ndarray | None = None,
              extra: Sequence[tuple[TestPlan, str]] = (), seed: int = 0, n_cloud: int = 4000
              ) -> dict[str, Any]:
    """The arguments of :func:`robometry.report.figures.draw_plan` [mm]: the positions of
    ``n_cloud`` random configurations within the limits (seeded), the arm's frame
    origins at the plan's first point ending at its measuring point, and each point set
    (the plan, then ``extra`` (plan, label)) with its label, legend label, names and
    positions."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.q_min, model.q_max, (n_cloud, model.n_joints))
    arm = model.link_frames(plan.joints[0])[:, :3, 3]
    every = [(plan, "command poses" if not extra else "test plan"), *extra]
    sets = [(label, f"{min(tp.names)}–{max(tp.names)}: {label}" if extra else label,
             tp.names, tp.poses[:, :3, 3] / MM) for tp, label in every]
    return {"robot_name": model.name, "cloud_mm": model.fk(q)[:, :3, 3] / MM,
            "arm_mm": np.vstack([arm, plan.poses[0, :3, 3]]) / MM,
            "arm_label": f"arm at {plan.names[0]} ({plan.branch})", "sets": sets,
            "cube_corners_mm": None if cube is None else cube.corners_m / MM,
            "plane_corners_mm": None if plane_corners_m is None else plane_corners_m / MM}


__all__ = ["plan_view"]
