"""Forward kinematics, batched over any leading shape (float64, metres, radians).

``fk`` runs the fused kernel of :mod:`robometry.kinematics._kernels`;
``link_frames`` is a plain NumPy evaluation of the chain in the model's own
convention, vectorised over the batch, which also serves as an independent
reference for the kernel.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robometry.errors import KinematicsError
from robometry.kinematics import _kernels, _threads
from robometry.robot.description import RobotDescription as RobotModel
from robometry.spatial import FloatArray, pose, pose_from_xyzabc, rotx, roty, rotz


@dataclass(frozen=True)
class ChainConstants:
    """Per-joint constants of the modified D-H form of a model (see ``_kernels``);
    with a leading axis R when built for several variants of one model."""

    offset: FloatArray  # ([R,] n) joint offsets theta [rad]
    M: FloatArray  # ([R,] n, 3, 3) Rx(alpha) · Ry(beta)
    pA: FloatArray  # ([R,] n, 3) constant translation of each row [m]
    base: FloatArray  # ([R,] 4, 4)
    tool: FloatArray  # ([R,] 4, 4) measuring point in the last MDH frame
    flange: FloatArray  # ([R,] 4, 4) flange in the last MDH frame (the model's flange frame,
    # after the last D-H row's tail when converted from D-H)
    slide: NDArray[np.bool_]  # (n,) prismatic joints (same for every variant)


def row_tails(a: FloatArray, alpha: FloatArray, beta: FloatArray) -> FloatArray:
    """Tx(a) · Rx(α) · Ry(β) transforms (..., 4, 4) for parameter arrays (...)."""
    return pose(rotx(alpha) @ roty(beta), np.stack([a, 0 * a, 0 * a], axis=-1))


def chain_constants_batch(model: RobotModel, vectors: ArrayLike) -> ChainConstants:
    """Kernel constants of R variants of ``model`` whose kinematic parameters are the
    rows of ``vectors`` (R, P) (see ``RobotModel.kinematic_vector``); a standard D-H
    chain is converted exactly to MDH (:mod:`robometry.robot.convert`)."""
    V = np.atleast_2d(np.asarray(vectors, dtype=np.float64))
    n = model.n_joints
    if V.shape[1:] != (5 * n + 12,):
        raise KinematicsError(f"kinematic vectors need shape (R, {5 * n + 12}), got {V.shape}")
    J = V[:, : 5 * n].reshape(-1, n, 5)
    theta, d, a, alpha, beta = (J[..., i] for i in range(5))
    base = pose_from_xyzabc(V[:, 5 * n : 5 * n + 6])
    tool = pose_from_xyzabc(V[:, 5 * n + 6 :])
    flange = np.broadcast_to(model.flange_T, tool.shape).copy()
    if model.convention == "dh":
        # The last D-H row's Tx·Rx·Ry goes before the flange; the others move one row on.
        flange = row_tails(a[:, -1], alpha[:, -1], beta[:, -1]) @ flange
        zero = np.zeros((len(V), 1))
        a, alpha, beta = (np.concatenate([zero, x[:, :-1]], axis=1) for x in (a, alpha, beta))
    tool = flange @ tool
    M = rotx(alpha) @ roty(beta)
    pA = d[..., None] * M[..., :, 2]
    pA[..., 0] += a
    return ChainConstants(np.ascontiguousarray(theta), M, pA, base, tool, flange,
                          np.ascontiguousarray(model.prismatic))


def chain_constants(model: RobotModel) -> ChainConstants:
    """Kernel constants of ``model`` itself (no leading axis)."""
    c = chain_constants_batch(model, model.kinematic_vector()[None])
    return ChainConstants(c.offset[0], c.M[0], c.pA[0], c.base[0], c.tool[0], c.flange[0],
                          c.slide)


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


def kernel_constants(model: RobotModel, q: FloatArray, kinematic_vectors: ArrayLike | None
                     ) -> ChainConstants:
    """Constants with a leading robot axis for the kernels: one robot (cached per model
    object: models are immutable), or one per row of ``kinematic_vectors`` — then
    q (R, ..., n) holds each robot's own block."""
    if kinematic_vectors is None:
        return _cached(model).chain
    c = chain_constants_batch(model, kinematic_vectors)
    R = c.offset.shape[0]
    if q.ndim < 2 or q.shape[0] != R:
        raise KinematicsError(f"with {R} kinematic variants the joints need a leading axis "
                              f"of length {R}, got shape {q.shape}")
    return c


@dataclass(frozen=True)
class PackedChain:
    """The constants of :class:`ChainConstants` in the packed layout of the
    structure-of-arrays kernels (``_kernels.ROW``): rows (R, n, ROW), and
    [base, tool] / [base, flange] as (R, 2, 12); ``q_shape`` = (n,), the shape of one
    configuration; ``one_tool`` / ``one_flange`` (n + 2, ROW): robot 0's rows, base and
    end in one array for :func:`~robometry.kinematics._kernels.fk_one_mdh` (every array
    argument adds to the per-call cost that dominates one pose); ``rx6``: six revolute
    rows with β = 0 in every robot, the chains of
    :func:`~robometry.kinematics._kernels.rx6_mdh`."""

    chain: ChainConstants
    rows: FloatArray
    tool: FloatArray
    flange: FloatArray
    q_shape: tuple[int]
    one_tool: FloatArray
    one_flange: FloatArray
    rx6: bool


def _twelve(T: FloatArray) -> FloatArray:
    """Poses (R, 4, 4) as (R, 12): rotation row-major, then position."""
    return np.concatenate([T[:, :3, :3].reshape(-1, 9), T[:, :3, 3]], axis=1)


def packed(c: ChainConstants) -> PackedChain:
    """Pack constants with a leading robot axis for the structure-of-arrays kernels."""
    R, n = c.offset.shape
    rows = np.zeros((R, n, _kernels.ROW))
    rows[..., :9] = c.M.reshape(R, n, 9)
    rows[..., 9:12] = c.pA
    rows[..., 12] = c.offset
    rows[..., 13] = c.slide
    rows[..., 14] = (c.M[..., 0, 0] == 1.0) & (c.M[..., 0, 2] == 0.0)  # β = 0: M = Rx(α)
    base = _twelve(c.base)
    tool = np.ascontiguousarray(np.stack([base, _twelve(c.tool)], 1))
    flange = np.ascontiguousarray(np.stack([base, _twelve(c.flange)], 1))

    rx6 = n == 6 and bool(np.all(rows[..., 13] == 0.0) and np.all(rows[..., 14] != 0.0))

    def one(ends: FloatArray) -> FloatArray:
        o = np.zeros((n + 2, _kernels.ROW))
        if R:  # robot 0's; an empty batch of variants has none
            o[:n] = rows[0]
            o[n:, :12] = ends[0]
            o[n, _kernels.ONE_RX6] = rx6
        return o

    return PackedChain(c, rows, tool, flange, (n,), one(tool), one(flange), rx6)


def run_chain(c: PackedChain, q: FloatArray, ends: FloatArray, out: FloatArray,
              result: int, threads: int | None, stream: bool = False) -> None:
    """The kernel of ``result`` (``_kernels.RESULT_POSE``, ``RESULT_POINT`` or
    ``RESULT_JACOBIAN``) for joint variables q (N, n) into ``out`` ((N, 4, 4), (N, 3) or
    (N, 6, n), C-contiguous), on ``threads`` threads: the six-row register kernel where
    the chain allows it, else the general one. ``stream``: poses and Jacobians written
    past the caches (:func:`streams`; the six-row kernel only)."""
    t = _threads.thread_count(threads)
    if c.rx6:
        if not out.flags.c_contiguous:  # never: a reshaped copy would lose the results
            raise KinematicsError("run_chain needs a C-contiguous result array")
        flat = out.reshape(*out.shape[:2], math.prod(out.shape[2:]))  # points: (N, 3, 1)

        def kernel(q: FloatArray, rows: FloatArray, ends: FloatArray, o: FloatArray) -> None:
            _kernels.rx6_mdh(q, rows, ends, o, result, stream)

        _threads.run_split(kernel, q, c.rows, ends, flat, t)
        return
    general = {_kernels.RESULT_POSE: _kernels.fk_mdh,
               _kernels.RESULT_POINT: _kernels.fk_positions_mdh,
               _kernels.RESULT_JACOBIAN: _kernels.jacobian_mdh}[result]
    _threads.run_split(general, q, c.rows, ends, out, t)


_CACHE_ATTRIBUTE = "_kinematics_constants"
_F64 = np.dtype(np.float64)  # the native float64 descriptor (a singleton)


def _cached(model: RobotModel) -> PackedChain:
    """The packed constants of ``model`` itself, built once per model object (models are
    immutable; a private attribute of the model is cheaper to read than a weak map)."""
    p: PackedChain | None = getattr(model, _CACHE_ATTRIBUTE, None)
    if p is None:
        p = packed(chain_constants_batch(model, model.kinematic_vector()[None]))
        object.__setattr__(model, _CACHE_ATTRIBUTE, p)
    return p


def kernel_chain(model: RobotModel, q: FloatArray, kinematic_vectors: ArrayLike | None
                 ) -> PackedChain:
    """:func:`kernel_constants`, packed for the structure-of-arrays kernels."""
    if kinematic_vectors is None:
        return _cached(model)
    return packed(kernel_constants(model, q, kinematic_vectors))


def output_array(out: FloatArray | None, shape: tuple[int, ...]) -> FloatArray:
    """``out`` checked to be a writable C-contiguous float64 array of ``shape``, or a
    new one."""
    if out is None:
        return np.empty(shape)
    if (not isinstance(out, np.ndarray) or out.dtype != np.float64 or out.shape != shape
            or not out.flags.c_contiguous or not out.flags.writeable):
        raise KinematicsError(f"out= must be a writable C-contiguous float64 array of shape "
                              f"{shape}, got {getattr(out, 'shape', type(out).__name__)}")
    return out


def _cache_bytes(text: str) -> int:
    """A cache size as Linux's sysfs writes it ("512K", "16M", "1G" or bytes) [bytes]."""
    text = text.strip().upper()
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(text[-1:], 1)
    return int(text.rstrip("KMG")) * scale


@functools.cache
def last_level_cache_bytes() -> int:
    """Size of this machine's largest data (or unified) CPU cache [bytes]: from Linux's
    sysfs (what a virtual machine's guest is given), else the C library's
    ``sysconf``, else 8 MiB."""
    sizes = []
    for index in Path("/sys/devices/system/cpu/cpu0/cache").glob("index*"):
        with contextlib.suppress(OSError, ValueError):
            if (index / "type").read_text().strip() != "Instruction":
                sizes.append(_cache_bytes((index / "size").read_text()))
    for name in ("SC_LEVEL3_CACHE_SIZE", "SC_LEVEL2_CACHE_SIZE"):
        if not sizes and name in os.sysconf_names:
            with contextlib.suppress(OSError, ValueError):
                sizes.append(max(os.sysconf(name), 0))
    return max(sizes, default=0) or 8 << 20


def streams(nbytes: int) -> bool:
    """Whether a kernel writes a result of ``nbytes`` by streaming stores, past the
    caches: above a quarter of the last-level cache, which the result would mostly
    leave before anything reads it (written through the caches, each line is first
    read from memory, then evicted). Measured with the identification Jacobian (2 kB
    per pose) on a 2-core machine with a 16 MiB L3: through the caches faster up to a
    3.8 MiB result, streaming from 7.7 MiB on; at 38 MiB 1.0–1.6× (medians 1.0–1.3×)
    in eight interleaved A/Bs; FK and the geometric Jacobian into 13 and 29 MiB a few
    % and 5–27 % (``benchmarks/RESULTS.md``). Only into a given ``out``: a fresh
    result's pages may come from the system as they are touched, zeroed and in the
    cache, where writing past it loses."""
    return nbytes > last_level_cache_bytes() // 4


_OneKernel = Callable[[FloatArray, FloatArray, FloatArray], None]
_one_kernel: _OneKernel | None = None


def _one_entry(q: FloatArray, chain: FloatArray, out: FloatArray) -> _OneKernel:
    """:func:`~robometry.kinematics._kernels.fk_one_mdh`'s compiled code for the arrays of
    :func:`one_pose` (float64, C-contiguous, aligned), to be called past numba's
    dispatcher: matching the arguments' types there costs about a third of a one-pose
    call, and one_pose has checked them already. Compiled (or loaded from the cache) by
    a first call through the dispatcher with these arrays; the dispatcher itself where
    numba keeps no such entry."""
    global _one_kernel
    kernel = _kernels.fk_one_mdh
    kernel(q.copy(), chain, out)  # a copy: mutable, as the type looked up below
    try:
        types = tuple(kernel.typeof_pyval(x) for x in (np.zeros(1), chain, out))
        entry: _OneKernel = getattr(kernel.overloads.get(types), "entry_point", kernel)
    except AttributeError:  # no dispatcher: numba's JIT switched off (NUMBA_DISABLE_JIT)
        entry = kernel
    _one_kernel = entry
    return entry


def one_pose(model: RobotModel, q: FloatArray, flange: bool) -> FloatArray | None:
    """The pose (4, 4) [m] of one configuration q (n,) given as an aligned, C-contiguous
    float64 array, by the lean path of :func:`fk` (cached constants, no batch
    bookkeeping, numba's compiled code called directly: the per-call costs dominate one
    pose); None for any other q."""
    c: PackedChain | None = getattr(model, _CACHE_ATTRIBUTE, None)
    if c is None:
        c = _cached(model)
    if q.shape != c.q_shape or q.dtype is not _F64:
        return None
    flags = q.flags
    if not (flags.c_contiguous and flags.aligned):
        return None
    pose = np.empty((4, 4))
    chain = c.one_flange if flange else c.one_tool
    if _one_kernel is None:
        _one_entry(q, chain, pose)
    else:  # q only read: a read-only q is fine for the mutable array type compiled (the
        # entry checks nothing: the checks above, against this model's shape, are all)
        _one_kernel(q, chain, pose)
    return pose


def fk(model: RobotModel, q: ArrayLike, *, flange: bool = False,
       kinematic_vectors: ArrayLike | None = None, positions: bool = False,
       out: FloatArray | None = None, threads: int | None = None) -> FloatArray:
    """Pose of the measuring point (or of the flange) in the world frame.

    Parameters
    ----------
    model
        The robot.
    q
        Joint variables [rad, m for prismatic joints], shape (..., n); with
        ``kinematic_vectors``, (R, ..., n).
    flange
        Return the flange (mechanical interface) instead of the measuring point.
    kinematic_vectors
        Optional (R, P) kinematic parameters of R variants of ``model`` (e.g. virtual
        robots with drawn errors); variant r moves the joints ``q[r]``.
    positions
        Return positions (..., 3) only (no rotations: less to compute and to write).
    out
        Optional C-contiguous float64 array of the result's shape to write into (saves
        the allocation of a large result; returned). Poses into one larger than a
        quarter of the last-level cache go past the caches where the six-row kernel
        computes them (:func:`streams`; the same numbers).
    threads
        Threads for a large batch (default ``ROBOMETRY_THREADS``, else 1; see
        :mod:`robometry.kinematics._threads`). The numbers do not depend on it.

    Returns
    -------
    Poses (..., 4, 4) [m], or positions (..., 3) [m].
    """
    if type(q) is np.ndarray and kinematic_vectors is None and out is None and not positions:
        pose_one = one_pose(model, q, flange)
        if pose_one is not None:
            return pose_one
    qa = np.asarray(q, dtype=np.float64)
    c = kernel_chain(model, qa, kinematic_vectors)
    qb, lead = as_joint_batch(model, qa)
    ends = c.flange if flange else c.tool
    res = output_array(out, (*lead, 3) if positions else (*lead, 4, 4))
    flat = res.reshape(qb.shape[0], *res.shape[len(lead):])
    run_chain(c, qb, ends, flat, _kernels.RESULT_POINT if positions else _kernels.RESULT_POSE,
              threads, out is not None and streams(res.nbytes))
    return res


def row_transforms(model: RobotModel, q: FloatArray, i: int) -> FloatArray:
    """Transform of row i (0-based) of the model's own convention for the joint
    variable q (...) of joint i [rad, or m if prismatic], batched → (..., 4, 4)."""
    q = np.asarray(q, dtype=np.float64)
    if model.joint_types[i] == "prismatic":
        theta_rad, d_m = np.full(q.shape, model.theta[i]), model.d[i] + q
    else:
        theta_rad, d_m = q + model.theta[i], np.full(q.shape, model.d[i])
    zero = np.zeros(q.shape)
    joint = pose(rotz(theta_rad), np.stack([zero, zero, d_m], axis=-1))
    if model.convention == "mdh":
        head = pose(rotx(model.alpha[i]) @ roty(model.beta[i]), [model.a[i], 0.0, 0.0])
        return head @ joint
    tail = pose(rotx(model.alpha[i]) @ roty(model.beta[i]), [model.a[i], 0.0, 0.0])
    return joint @ tail


def link_frames(model: RobotModel, q: ArrayLike) -> FloatArray:
    """World poses of the base (index 0) and of link frames 1..n, in the model's own
    convention, shape (..., n + 1, 4, 4) [m]; the flange is frame n · ``model.flange_T``."""
    qb, lead = as_joint_batch(model, q)
    frames = np.empty((qb.shape[0], model.n_joints + 1, 4, 4))
    T = np.broadcast_to(model.base_T, (qb.shape[0], 4, 4))
    frames[:, 0] = T
    for i in range(model.n_joints):
        T = T @ row_transforms(model, qb[:, i], i)
        frames[:, i + 1] = T
    return frames.reshape(*lead, model.n_joints + 1, 4, 4)


def joint_axes(model: RobotModel, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Unit axes (..., n, 3) and points on them (..., n, 3) [m] of every joint in the
    world frame. Joint i turns about (revolute) or slides along (prismatic) z of link
    frame i (MDH) or i − 1 (DH)."""
    frames = link_frames(model, q)
    sel = frames[..., 1:, :, :] if model.convention == "mdh" else frames[..., :-1, :, :]
    return sel[..., :3, 2], sel[..., :3, 3]
