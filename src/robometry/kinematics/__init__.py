"""Batched kinematics: forward kinematics, Jacobians and inverse kinematics."""

from robometry.kinematics.fk import fk, joint_axes, link_frames
from robometry.kinematics.jacobian import (
    geometric_jacobian,
    identification_jacobian,
    point_jacobian,
)

__all__ = [
    "fk",
    "geometric_jacobian",
    "identification_jacobian",
    "joint_axes",
    "link_frames",
    "point_jacobian",
]
