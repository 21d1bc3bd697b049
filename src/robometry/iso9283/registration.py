"""Rigid fits for measurement data: tracker-to-base registration and 3-SMR poses.

ISO 9283:1998 expresses attained poses in a frame parallel to the robot base frame, so
the laser tracker's frame must be registered to the base from reference points whose
base coordinates are known; the residuals of that fit belong in the report. The same
least-squares rigid fit (SVD / Kabsch) turns three reflectors (SMRs) mounted on the
tool, measured once per pose, into a full pose of the tool frame.

All positions in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robometry.spatial import FloatArray

__all__ = ["RigidFit", "apply_rigid", "fit_rigid", "pose_from_reflectors"]


@dataclass(frozen=True)
class RigidFit:
    """Least-squares rigid transform ``target ≈ R · source + t``, batched, SI units.

    ``R`` (..., 3, 3), ``t`` (..., 3) [m]; ``residuals`` (..., k, 3) [m] are
    ``target − (R · source + t)`` for each of the k points; ``rms`` and ``max`` (...,)
    [m] summarise their norms.
    """

    R: FloatArray
    t: FloatArray
    residuals: FloatArray
    rms: FloatArray
    max: FloatArray


def fit_rigid(source_m: ArrayLike, target_m: ArrayLike) -> RigidFit:
    """Rigid transform (rotation and translation, no scale) best mapping ``source`` onto
    ``target`` in the least-squares sense (Kabsch's SVD solution), batched.

    ``source_m`` and ``target_m`` are (..., k, 3) corresponding points [m], k >= 3 and
    not all on one line (checked: the fit is rejected as ill-posed otherwise).
    """
    A = np.asarray(source_m, dtype=np.float64)
    B = np.asarray(target_m, dtype=np.float64)
    if A.shape != B.shape or A.ndim < 2 or A.shape[-1] != 3:
        raise ValueError(f"point sets need equal shapes (..., k, 3), got {A.shape} and {B.shape}")
    if A.shape[-2] < 3:
        raise ValueError(f"a rigid fit needs at least 3 points, got {A.shape[-2]}")
    ca = A.mean(axis=-2, keepdims=True)
    cb = B.mean(axis=-2, keepdims=True)
    H = np.swapaxes(A - ca, -1, -2) @ (B - cb)
    U, S, Vt = np.linalg.svd(H)
    scale = np.maximum(S[..., :1], np.finfo(np.float64).tiny)
    if np.any(S[..., 1] / scale[..., 0] < 1e-9):
        raise ValueError("the points lie on one line (or coincide): the rotation is not defined")
    V = np.swapaxes(Vt, -1, -2)
    D = np.ones(S.shape)
    D[..., -1] = np.sign(np.linalg.det(V @ np.swapaxes(U, -1, -2)))
    R = (V * D[..., None, :]) @ np.swapaxes(U, -1, -2)
    t = cb[..., 0, :] - (R @ ca[..., 0, :, None])[..., 0]
    res = B - apply_rigid(R, t, A)
    norms = np.linalg.norm(res, axis=-1)
    return RigidFit(R=R, t=t, residuals=res, rms=np.sqrt((norms**2).mean(axis=-1)),
                    max=norms.max(axis=-1))


def apply_rigid(R: ArrayLike, t: ArrayLike, points_m: ArrayLike) -> FloatArray:
    """Points (..., k, 3) [m] mapped by ``R`` (..., 3, 3) and ``t`` (..., 3): R · p + t."""
    Rm = np.asarray(R, dtype=np.float64)
    p = np.asarray(points_m, dtype=np.float64)
    return p @ np.swapaxes(Rm, -1, -2) + np.asarray(t, dtype=np.float64)[..., None, :]


def pose_from_reflectors(measured_m: ArrayLike, tool_points_m: ArrayLike) -> RigidFit:
    """Poses of the tool frame from three (or more) reflectors measured at each pose.

    ``tool_points_m`` (k, 3) are the reflector centres in the tool frame [m] and
    ``measured_m`` (..., k, 3) the same reflectors measured at each pose, in the same
    order [m]. The returned fit's ``R``, ``t`` are the tool frame's orientation and origin
    in the measuring frame; its residuals show how well the reflectors kept their spacing.
    """
    tool = np.asarray(tool_points_m, dtype=np.float64)
    meas = np.asarray(measured_m, dtype=np.float64)
    return fit_rigid(np.broadcast_to(tool, meas.shape), meas)
