"""What the report's figures show that is computed from the robot model, apart from
the drawing (which needs neither the model nor the kinematics kernels: a figure can be
drawn in a process that has only matplotlib, see :mod:`robometry.report.drawing`)."""

from __future__ import annotations

import numpy as np

from robometry.iso9283.plan import TestPlan
from robometry.robot.model import RobotModel
from robometry.spatial import MM


def plan_view(model: RobotModel, plan: TestPlan, seed: int = 0, n_cloud: int = 4000
              ) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`robometry.report.figures.plan_figure` computes from the model: the
    positions [mm] of ``n_cloud`` random configurations within the limits (seeded), and
    the arm's frame origins [mm] at the plan's first point, ending at its measuring
    point."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.q_min, model.q_max, (n_cloud, model.n_joints))
    arm = model.link_frames(plan.joints[0])[:, :3, 3]
    return model.fk(q)[:, :3, 3] / MM, np.vstack([arm, plan.poses[0, :3, 3]]) / MM


__all__ = ["plan_view"]
