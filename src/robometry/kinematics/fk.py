"""Forward kinematics, batched over any leading shape (float64, metres, radians).

``fk`` runs the fused kernel of :mod:`robometry.kinematics._kernels`;
``link_frames`` is a plain NumPy evaluation of the chain in the model's own
convention, vectorised over the batch, which also serves as an independent
reference for the kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robometry.errors import KinematicsError
from robometry.kinematics import _kernels
from robometry.robot.convert import dh_to_mdh
from robometry.robot.model import RobotModel
from robometry.spatial import FloatArray, inv_pose, pose, rotx, roty, rotz


@dataclass(frozen=True)
class ChainConstants:
    """Per-joint constants of the modified D-H form of a model (see ``_kernels``)."""

    offset: FloatArray  # (n,) joint offsets theta [rad]
    M: FloatArray  # (n, 3, 3) Rx(alpha) · Ry(beta)
    pA: FloatArray  # (n, 3) constant translation of each row [m]
    base: FloatArray  # (4, 4)
    tool: FloatArray  # (4, 4) measuring point in the flange
    flange: FloatArray  # (4, 4) flange in the last MDH frame (identity unless converted)


def chain_constants(model: RobotModel) -> ChainConstants:
    """Kernel constants of ``model`` (standard D-H is converted exactly to MDH)."""
    mdh = dh_to_mdh(model)
    M = rotx(mdh.alpha) @ roty(mdh.beta)
    pA = np.zeros((model.n_joints, 3))
    pA[:, 0] = mdh.a
    pA += mdh.d[:, None] * M[:, :, 2]
    # For a converted DH model the MDH tool holds the last row's Tx·Rx·Ry: the flange.
    flange = mdh.tool_T @ inv_pose(model.tool_T)
    return ChainConstants(mdh.theta.copy(), M, pA, mdh.base_T, mdh.tool_T, flange)


def as_joint_batch(model: RobotModel, q: ArrayLike) -> tuple[FloatArray, tuple[int, ...]]:
    """Joints (..., n) as a C-contiguous (N, n) float64 array and the leading shape."""
    qa = np.asarray(q, dtype=np.float64)
    if qa.ndim == 0 or qa.shape[-1] != model.n_joints:
        raise KinematicsError(
            f"joint array of shape {qa.shape} does not match {model.name}'s "
            f"{model.n_joints} joints: the last axis must have length {model.n_joints}"
        )
    lead = qa.shape[:-1]
    return np.ascontiguousarray(qa.reshape(-1, model.n_joints)), lead


def fk(model: RobotModel, q: ArrayLike, *, flange: bool = False) -> FloatArray:
    """Pose of the measuring point (or of the flange) in the world frame.

    Parameters
    ----------
    model
        The robot.
    q
        Joint angles [rad], shape (..., n).
    flange
        Return the flange (mechanical interface) instead of the measuring point.

    Returns
    -------
    Poses (..., 4, 4) [m].
    """
    qb, lead = as_joint_batch(model, q)
    c = chain_constants(model)
    tool = c.flange if flange else c.tool
    out = np.empty((qb.shape[0], 4, 4))
    _kernels.fk_mdh(qb, c.offset, c.M, c.pA, c.base, tool, out)
    return out.reshape(*lead, 4, 4)


def row_transforms(model: RobotModel, theta_rad: FloatArray, i: int) -> FloatArray:
    """Transform of row i (0-based) of the model's own convention for joint angles
    ``theta_rad`` (already including the offset), batched → (..., 4, 4)."""
    joint = pose(rotz(theta_rad), np.broadcast_to([0.0, 0.0, model.d[i]], (*theta_rad.shape, 3)))
    if model.convention == "mdh":
        head = pose(rotx(model.alpha[i]) @ roty(model.beta[i]), [model.a[i], 0.0, 0.0])
        return head @ joint
    tail = pose(rotx(model.alpha[i]) @ roty(model.beta[i]), [model.a[i], 0.0, 0.0])
    return joint @ tail


def link_frames(model: RobotModel, q: ArrayLike) -> FloatArray:
    """World poses of the base (index 0) and of link frames 1..n, in the model's own
    convention, shape (..., n + 1, 4, 4) [m]."""
    qb, lead = as_joint_batch(model, q)
    frames = np.empty((qb.shape[0], model.n_joints + 1, 4, 4))
    T = np.broadcast_to(model.base_T, (qb.shape[0], 4, 4))
    frames[:, 0] = T
    for i in range(model.n_joints):
        T = T @ row_transforms(model, qb[:, i] + model.theta[i], i)
        frames[:, i + 1] = T
    return frames.reshape(*lead, model.n_joints + 1, 4, 4)


def joint_axes(model: RobotModel, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Unit axes (..., n, 3) and points on them (..., n, 3) [m] of every joint in the
    world frame. Joint i turns about z of link frame i (MDH) or i − 1 (DH)."""
    frames = link_frames(model, q)
    sel = frames[..., 1:, :, :] if model.convention == "mdh" else frames[..., :-1, :, :]
    return sel[..., :3, 2], sel[..., :3, 3]
