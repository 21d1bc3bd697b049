"""Batched SE(3)/SO(3) kernels, ISO 9283 orientation angles, and unit helpers.

Poses are homogeneous transforms of shape (..., 4, 4) in metres; rotations are
(..., 3, 3). Orientation angles a, b, c follow ISO 9283:1998 (clause 7.2 notes):
rotations about the *fixed* x, y, z axes of the base frame, R = Rz(c) Ry(b) Rx(a).
Internal units are SI; the trade's mm and degrees are converted here, at the edges.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

MM = 1e-3
"""Metres per millimetre."""
DEG = np.pi / 180.0
"""Radians per degree."""


def rotx(angle_rad: ArrayLike) -> FloatArray:
    """Rotation about x by ``angle_rad``, batched over the angle's shape → (..., 3, 3)."""
    t = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    o, z = np.ones_like(t), np.zeros_like(t)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(*t.shape, 3, 3)


def roty(angle_rad: ArrayLike) -> FloatArray:
    """Rotation about y by ``angle_rad`` → (..., 3, 3)."""
    t = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    o, z = np.ones_like(t), np.zeros_like(t)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(*t.shape, 3, 3)


def rotz(angle_rad: ArrayLike) -> FloatArray:
    """Rotation about z by ``angle_rad`` → (..., 3, 3)."""
    t = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    o, z = np.ones_like(t), np.zeros_like(t)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(*t.shape, 3, 3)


def rot_abc(abc_rad: ArrayLike) -> FloatArray:
    """Rotation from ISO fixed-axis angles (a, b, c) [rad], shape (..., 3) → (..., 3, 3).

    R = Rz(c) · Ry(b) · Rx(a): a about the fixed x axis first, then b about fixed y,
    then c about fixed z (ISO 9283:1998, orientation of the attained pose).
    """
    abc = np.asarray(abc_rad, dtype=np.float64)
    if abc.shape[-1:] != (3,):
        raise ValueError(f"orientation angles need a last axis of length 3, got shape {abc.shape}")
    return rotz(abc[..., 2]) @ roty(abc[..., 1]) @ rotx(abc[..., 0])


def abc_from_rot(R: ArrayLike) -> FloatArray:
    """ISO fixed-axis angles (a, b, c) [rad] of rotations (..., 3, 3) → (..., 3).

    b lies in [−π/2, π/2]; a and c in (−π, π]. At b = ±π/2 (gimbal lock) a is set to 0
    and c carries the whole rotation about z.
    """
    R = np.asarray(R, dtype=np.float64)
    sb = -R[..., 2, 0]
    b = np.arcsin(np.clip(sb, -1.0, 1.0))
    cb = np.hypot(R[..., 0, 0], R[..., 1, 0])
    locked = cb < 1e-12
    a = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    c = np.where(
        locked,
        np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
        np.arctan2(R[..., 1, 0], R[..., 0, 0]),
    )
    # arcsin loses accuracy near ±π/2; atan2 of the full column is exact there.
    b = np.where(locked, b, np.arctan2(sb, cb))
    return np.stack([a, b, c], axis=-1)


def pose(R: ArrayLike, p: ArrayLike) -> FloatArray:
    """Homogeneous transforms from rotations (..., 3, 3) and positions (..., 3) [m]."""
    R = np.asarray(R, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros((*shape, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pose_from_xyzabc(xyzabc: ArrayLike) -> FloatArray:
    """Poses from (x, y, z [m], a, b, c [rad]) rows, shape (..., 6) → (..., 4, 4)."""
    v = np.asarray(xyzabc, dtype=np.float64)
    return pose(rot_abc(v[..., 3:6]), v[..., 0:3])


def xyzabc_from_pose(T: ArrayLike) -> FloatArray:
    """(x, y, z [m], a, b, c [rad]) of poses (..., 4, 4) → (..., 6)."""
    T = np.asarray(T, dtype=np.float64)
    return np.concatenate([T[..., :3, 3], abc_from_rot(T[..., :3, :3])], axis=-1)


def inv_pose(T: ArrayLike) -> FloatArray:
    """Inverse of rigid transforms (..., 4, 4), using Rᵀ rather than a general inverse."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return pose(Rt, -(Rt @ T[..., :3, 3, None])[..., 0])


def rotvec_from_rot(R: ArrayLike) -> FloatArray:
    """Rotation vectors (axis × angle [rad]) of rotations (..., 3, 3) → (..., 3).

    Accurate for small angles (the usual case: orientation errors) and up to π.
    """
    R = np.asarray(R, dtype=np.float64)
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = 0.5 * np.linalg.norm(w, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    angle = np.arctan2(s, c)
    # angle / sin(angle) → 1 as the angle → 0; near π the antisymmetric part vanishes.
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, 2.0 * s, 1.0), 0.5)
    out = w * scale[..., None]
    near_pi = (c < -0.99) & (s < 1e-6)
    if np.any(near_pi):
        Rn = R[near_pi]
        B = 0.5 * (Rn + np.eye(3))
        k = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        axis = B[np.arange(len(k)), :, k]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        out[near_pi] = axis * angle[near_pi][:, None]
    return out


def wrap_angle(angle_rad: ArrayLike) -> FloatArray:
    """Angles wrapped into [−π, π)."""
    t = np.asarray(angle_rad, dtype=np.float64)
    return (t + np.pi) % (2.0 * np.pi) - np.pi


def abc_rate_matrix(abc_rad: ArrayLike) -> FloatArray:
    """E (..., 3, 3) mapping ISO angle rates to the angular velocity in the base frame,
    ω = E · (ȧ, ḃ, ċ), for R = Rz(c) Ry(b) Rx(a): columns Rz(c)Ry(b)e_x, Rz(c)e_y, e_z.
    Singular at b = ±π/2."""
    abc = np.asarray(abc_rad, dtype=np.float64)
    b, c = abc[..., 1], abc[..., 2]
    cb, sb, cc, sc = np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    z, o = np.zeros_like(b), np.ones_like(b)
    cols = [np.stack([cc * cb, sc * cb, -sb], -1), np.stack([-sc, cc, z], -1),
            np.stack([z, z, o], -1)]
    return np.stack(cols, axis=-1)
