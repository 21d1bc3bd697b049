"""Batched kinematics: forward kinematics, Jacobians and inverse kinematics."""

from robometry.kinematics.fk import fk, joint_axes, link_frames
from robometry.kinematics.ik import IKSolutions, ik, ik_all, ik_numeric, ik_solver_kind
from robometry.kinematics.jacobian import (
    geometric_jacobian,
    identification_jacobian,
    point_jacobian,
)

__all__ = [
    "IKSolutions",
    "fk",
    "geometric_jacobian",
    "identification_jacobian",
    "ik",
    "ik_all",
    "ik_numeric",
    "ik_solver_kind",
    "joint_axes",
    "link_frames",
    "point_jacobian",
]
