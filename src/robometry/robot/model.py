"""RobotModel: the robot users handle — its data with the kinematics as methods.

The data (D-H table, joint types and coupling, limits, frames, stiffness, masses, the
parameter vector) is :class:`~robometry.robot.description.RobotDescription`; the
algorithms live in :mod:`robometry.kinematics` and take that data. This class only adds
the convenient calls ``robot.fk(q)``, ``robot.ik(T)``, ``robot.link_frames(q)`` and
``robot.jacobian(q)``, which speak controller joint values J and apply the model's
coupling q = C · J + o at this edge. Imports run one way, description ← kinematics ←
model, so the model module is the only one that knows both.
"""

from __future__ import annotations

import numpy as np

from robometry.kinematics.fk import fk, link_frames, one_pose
from robometry.kinematics.ik import ik
from robometry.kinematics.jacobian import geometric_jacobian
from robometry.robot.description import (
    ANGULAR_PARAMETERS,
    FRAME_PARAMETERS,
    JOINT_PARAMETERS,
    Convention,
    JointType,
    RobotDescription,
    kinematic_parameter_names,
)
from robometry.spatial import FloatArray

__all__ = [
    "ANGULAR_PARAMETERS",
    "FRAME_PARAMETERS",
    "JOINT_PARAMETERS",
    "Convention",
    "JointType",
    "RobotModel",
    "kinematic_parameter_names",
]


class RobotModel(RobotDescription):
    """A serial robot: :class:`~robometry.robot.description.RobotDescription` (all fields
    and their validation) plus thin wrappers over :mod:`robometry.kinematics` that take
    and return controller joint values [rad, m]."""

    def fk(self, q: FloatArray, *, flange: bool = False) -> FloatArray:
        """Pose (..., 4, 4) [m] of the measuring point (or the flange) for controller
        joint values q (..., n) [rad, m]; see :func:`robometry.kinematics.fk`."""
        if type(q) is np.ndarray and not self._coupled:  # no conversion; one pose: lean
            pose = one_pose(self, q, flange)
            return fk(self, q, flange=flange) if pose is None else pose
        return fk(self, self.to_joint_variables(q), flange=flange)

    def ik(self, T: FloatArray, **options: object) -> FloatArray:
        """Controller joint values (..., n) [rad, m] reaching measuring-point poses
        (..., 4, 4) [m]; options as :func:`robometry.kinematics.ik.ik` (seed, shoulder,
        elbow, wrist), a seed in controller values."""
        if self.is_coupled and options.get("seed") is not None:
            options = {**options, "seed": self.to_joint_variables(options["seed"])}  # type: ignore[arg-type]
        return self.to_controller(ik(self, T, **options))  # type: ignore[arg-type]

    def link_frames(self, q: FloatArray) -> FloatArray:
        """All link frames (..., n + 1, 4, 4) [m] in the model's own convention, for
        controller joint values q (..., n)."""
        return link_frames(self, self.to_joint_variables(q))

    def jacobian(self, q: FloatArray) -> FloatArray:
        """Geometric Jacobian (..., 6, n) at the measuring point in the base frame, with
        respect to the controller values q (..., n): J_model(C q + o) · C."""
        J = geometric_jacobian(self, self.to_joint_variables(q))
        return J @ self.coupling if self.is_coupled else J
