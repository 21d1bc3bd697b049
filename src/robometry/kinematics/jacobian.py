"""Jacobians, batched over any leading shape (base frame, metres, radians).

* :func:`geometric_jacobian` — 6 × n at the measuring point, rows (v; ω), from the
  fused kernel;
* :func:`point_jacobian` — 3 × n translational Jacobian of a point fixed to link i
  (centres of gravity for the joint-stiffness model);
* :func:`identification_jacobian` — 6 × P derivatives of the measuring-point
  position and orientation with respect to every kinematic parameter
  (``RobotModel.parameter_names``), the basis of calibration and first-order
  sensitivity.

Orientation rows are the small rotation vector δφ in the base frame, i.e.
``R(p + δp) ≈ exp([δφ]×) R(p)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robometry.errors import KinematicsError
from robometry.kinematics import _kernels, _threads
from robometry.kinematics.fk import (
    as_joint_batch,
    joint_axes,
    kernel_chain,
    link_frames,
    output_array,
    run_chain,
    streams,
)
from robometry.robot.description import FRAME_PARAMETERS
from robometry.robot.description import RobotDescription as RobotModel
from robometry.spatial import FloatArray, roty, rotz


def geometric_jacobian(model: RobotModel, q: ArrayLike, *, flange: bool = False,
                       kinematic_vectors: ArrayLike | None = None,
                       out: FloatArray | None = None,
                       threads: int | None = None) -> FloatArray:
    """Geometric Jacobian (..., 6, n) of the measuring point (or flange) in the base
    frame: ``[v; ω] = J q̇`` with v [m/s] and ω [rad/s] for q̇ [rad/s] (a prismatic
    joint's column, ``[z_j; 0]``, is per m/s).
    ``kinematic_vectors`` (R, P): R variants of the model, ``out`` (a C-contiguous
    float64 array of the result's shape, returned) and ``threads``, as in :func:`fk`."""
    qa = np.asarray(q, dtype=np.float64)
    c = kernel_chain(model, qa, kinematic_vectors)
    qb, lead = as_joint_batch(model, qa)
    res = output_array(out, (*lead, 6, model.n_joints))
    run_chain(c, qb, c.flange if flange else c.tool,
              res.reshape(qb.shape[0], 6, model.n_joints), _kernels.RESULT_JACOBIAN, threads,
              out is not None and streams(res.nbytes))
    return res


def point_jacobian(model: RobotModel, q: ArrayLike, link: int, point_m: ArrayLike) -> FloatArray:
    """Translational Jacobian (..., 3, n) of a point fixed to link ``link`` (1..n).

    ``point_m`` (3,) or (..., 3) is given in link frame ``link`` [m]. Columns of the
    joints beyond ``link`` are zero: they do not move the point.
    """
    if not 1 <= link <= model.n_joints:
        raise KinematicsError(
            f"link {link} does not exist; {model.name} has links 1..{model.n_joints}"
        )
    frames = link_frames(model, q)
    axes, origins = joint_axes(model, q)
    F = frames[..., link, :, :]
    p = np.einsum("...ij,...j->...i", F[..., :3, :3], np.asarray(point_m, dtype=np.float64))
    p = p + F[..., :3, 3]
    J = np.zeros((*p.shape[:-1], 3, model.n_joints))
    lever = p[..., None, :] - origins[..., :link, :]
    moves = np.cross(axes[..., :link, :], lever)
    slides = model.prismatic[:link]
    moves[..., slides, :] = axes[..., :link, :][..., slides, :]
    J[..., :, :link] = np.swapaxes(moves, -1, -2)
    return J


@dataclass(frozen=True)
class _Program:
    """The parameters of a model laid out for ``_kernels.identification_chain``: its
    FK chain (``rows``, ``ends``), one group of joint parameters per MDH frame
    (``groups``) and the base and tool axes (``fixed``)."""

    rows: FloatArray
    ends: FloatArray
    groups: FloatArray
    fixed: FloatArray
    n_parameters: int


_PROGRAM_ATTRIBUTE = "_identification_program"


def _program(model: RobotModel) -> _Program:
    """The identification program of ``model``, built once per model object (models are
    immutable; as the FK constants, see ``fk._cached``).

    Frame F_k (k = 0 … n: the base, then the MDH frame of each joint, standard D-H
    chains converted as for FK) carries the group of the motions Rx(α) Tx(a) Ry(β)
    that follow it and the Rz(θ) Tz(d) of the next row: in modified D-H they are all
    joint k + 1's; in standard D-H, where a row is Rz(θ) Tz(d) Tx(a) Rx(α) Ry(β),
    α, a, β after F_k are joint k's (k ≥ 1) and θ, d joint k + 1's."""
    cached: _Program | None = getattr(model, _PROGRAM_ATTRIBUTE, None)
    if cached is not None:
        return cached
    names = model.parameter_names
    n = model.n_joints
    chain = kernel_chain(model, np.empty((0, n)), None)
    col = names.index
    groups = np.zeros((n + 1, 8))
    groups[:, 0] = 1.0  # cos α of a group without α
    groups[:, 3:] = -1.0
    for k in range(n + 1):
        head = k + 1 if model.convention == "mdh" else k  # the joint of α, a, β
        if 1 <= head <= n:
            alpha = model.alpha[head - 1]
            groups[k, :6] = (np.cos(alpha), np.sin(alpha), model.a[head - 1],
                             col(f"alpha{head}"), col(f"a{head}"), col(f"beta{head}"))
        if k < n:
            groups[k, 6:] = col(f"theta{k + 1}"), col(f"d{k + 1}")
    fixed = np.zeros((12, 4))
    for frame, R, x in (("base", np.eye(3), model.base),
                        ("tool", chain.chain.flange[0, :3, :3], model.tool)):
        # Trans(x, y, z) along R's axes, then Rz(c) · Ry(b) · Rx(a): about z, the new y,
        # the newest x
        Rz = R @ rotz(x[5])
        axes = (R[:, 0], R[:, 1], R[:, 2], Rz @ roty(x[4])[:, 0], Rz[:, 1], R[:, 2])
        first = 0 if frame == "base" else 6
        for f, (axis, name) in enumerate(zip(axes, FRAME_PARAMETERS, strict=True)):
            fixed[first + f] = (*axis, names.index(f"{frame}.{name}"))
    program = _Program(chain.rows[0], chain.tool[0], groups, fixed, len(names))
    object.__setattr__(model, _PROGRAM_ATTRIBUTE, program)
    return program


def identification_jacobian(model: RobotModel, q: ArrayLike, *, out: FloatArray | None = None,
                            threads: int | None = None) -> FloatArray:
    """Derivatives (..., 6, P) of the measuring-point pose with respect to the P
    kinematic parameters ``model.parameter_names`` (SI units: m and rad).

    Each parameter enters the chain as one elementary motion (a translation along or
    a rotation about an axis of an intermediate frame), so each column is a screw:
    ``[u; 0]`` for a length and ``[u × (p − o); u]`` for an angle, with u the axis and
    o the origin of the frame where the parameter acts (fused kernel,
    :func:`robometry.kinematics._kernels.identification_chain`). For a prismatic joint
    the joint variable adds to d, and theta is a constant rotation of the row.
    ``out`` (a C-contiguous float64 array of the result's shape, returned) and
    ``threads`` as in :func:`robometry.kinematics.fk`: at 8 · 6 · P bytes per pose the
    result is large, and writing fresh memory costs as much as computing it; into an
    ``out`` larger than a quarter of the last-level cache the result is written past
    the caches (:func:`robometry.kinematics.fk.streams`), the same numbers.
    """
    qb, lead = as_joint_batch(model, q)
    p = _program(model)
    res = output_array(out, (*lead, 6, p.n_parameters))
    flat = res.reshape(qb.shape[0], 6, p.n_parameters)
    # a fresh result's pages come from the system as they are touched, zeroed and in
    # the cache: written through it (0.8× streamed, 40 MB); a given one past it
    stream = out is not None and streams(res.nbytes)

    def work(a: int, b: int) -> None:
        _kernels.identification_chain(qb[a:b], p.rows, p.ends, p.groups, p.fixed, flat[a:b],
                                      stream)

    _threads.run_slices(work, qb.shape[0], _threads.thread_count(threads))
    return res
