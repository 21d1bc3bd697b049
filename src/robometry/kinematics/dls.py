"""Numerical inverse kinematics for any serial arm (float64, metres, radians).

* :func:`ik_numeric` — damped least squares (Levenberg–Marquardt) from given start
  joints, batched; for an arm with more than six joints every step also moves the
  configuration toward its start within the null space of the Jacobian, so the
  redundancy is resolved toward the start (the seed): the result is, locally, the
  solution nearest to it (kernel: :mod:`robometry.kinematics._ik_numeric`).
* :func:`solve_from_starts` — what :func:`robometry.kinematics.ik.ik` runs for an arm
  without a closed form (5 or 7 joints, prismatic axes, …): the seed first, then a
  fixed set of spread starts for targets not yet solved, each result folded into the
  joint limits.

Joint limits bound the *controller* values ``J = C⁻¹ (q − o)`` of a coupled model
(see :class:`~robometry.robot.model.RobotModel`): folding by whole turns and the limit
check therefore act on J; a prismatic joint is never folded.
"""

from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robometry.errors import KinematicsError
from robometry.kinematics import _ik_kernels as _k
from robometry.kinematics import _ik_numeric as _n
from robometry.kinematics.fk import ChainConstants, chain_constants
from robometry.robot.description import RobotDescription as RobotModel
from robometry.spatial import FloatArray

LIMIT_TOL = 1e-9  # [rad, m] slack on the joint limits (as RobotModel.within_limits)
N_STARTS = 16
"""Spread starts tried (after the seed) for a target of an arm without a closed form."""

_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53)  # Halton bases
_CHAINS: weakref.WeakKeyDictionary[RobotModel, ChainConstants] = weakref.WeakKeyDictionary()


def chain(model: RobotModel) -> ChainConstants:
    """``chain_constants(model)``, cached per model object (models are immutable)."""
    c = _CHAINS.get(model)
    if c is None:
        c = _CHAINS[model] = chain_constants(model)
    return c


# --- batching helpers -------------------------------------------------------------------
def target_name(i: int, lead: tuple[int, ...]) -> str:
    """How a message names target i of a batch of leading shape ``lead``: 1-based."""
    if len(lead) <= 1:
        return str(i + 1)
    return str(tuple(int(j) + 1 for j in np.unravel_index(i, lead)))


def as_pose_batch(T: ArrayLike) -> tuple[FloatArray, tuple[int, ...]]:
    """Targets (..., 4, 4) as a C-contiguous writable (N, 4, 4) array and the leading shape."""
    Ta = np.asarray(T, dtype=np.float64)
    if Ta.ndim < 2 or Ta.shape[-2:] != (4, 4):
        raise KinematicsError(
            f"IK targets must be poses of shape (..., 4, 4); got shape {Ta.shape}"
        )
    lead = Ta.shape[:-2]
    Tb = np.ascontiguousarray(Ta.reshape(-1, 4, 4))
    if not Tb.flags.writeable:  # a read-only array would make numba compile another variant
        Tb = Tb.copy()
    if not np.isfinite(Tb).all():
        i = int(np.flatnonzero(~np.isfinite(Tb.reshape(-1, 16)).all(axis=1))[0])
        raise KinematicsError(f"IK target {target_name(i, lead)} contains NaN or infinite "
                              "values")
    return Tb, lead


def as_joint_rows(model: RobotModel, q: ArrayLike, lead: tuple[int, ...], what: str) -> FloatArray:
    """Joints broadcast to the targets' leading shape, as (N, n) — or (1, n) if shared."""
    qa = np.asarray(q, dtype=np.float64)
    n = model.n_joints
    if qa.ndim == 0 or qa.shape[-1] != n:
        raise KinematicsError(f"{what} of shape {qa.shape}: the last axis must have {n} joints")
    if not np.isfinite(qa).all():
        raise KinematicsError(f"{what} contains NaN or infinite values")
    if qa.ndim == 1:
        return np.array(qa.reshape(1, n), order="C")
    try:
        qb = np.broadcast_to(qa, (*lead, n))
    except ValueError:
        raise KinematicsError(
            f"{what} of shape {qa.shape} does not broadcast to the targets' shape {lead}"
        ) from None
    return np.array(qb.reshape(-1, n), order="C")


# --- joint limits -----------------------------------------------------------------------
def foldable(model: RobotModel) -> NDArray[np.bool_]:
    """Controller joints whose whole turn (2π) leaves the pose unchanged: revolute, and
    moving the model's joint variables by whole turns only (an integer column of the
    coupling, zero on prismatic rows). A prismatic joint is never folded."""
    C, slide = model.coupling, model.prismatic
    whole = np.all(np.abs(C[~slide] - np.round(C[~slide])) < 1e-12, axis=0)
    return np.asarray(~slide & whole & np.all(C[slide] == 0.0, axis=0))


def fold_into_limits(
    q: FloatArray, ref: FloatArray, lo: FloatArray, hi: FloatArray,
    can_fold: NDArray[np.bool_] | None = None,
) -> tuple[FloatArray, NDArray[np.uint8]]:
    """Vectorised twin of the kernels' fold: of the representations q + 2πk within
    [lo, hi] the one nearest ``ref``; returns (folded q (..., n), status codes (...)):
    0, or ``CODE_LIMIT + j`` for the first joint j with no representation inside.
    Joints not ``can_fold`` keep their value and are only checked against the limits."""
    two_pi = 2.0 * np.pi
    with np.errstate(invalid="ignore"):
        k = np.floor((ref - q) / two_pi + 0.5)
        klo = np.ceil((lo - q) / two_pi)
        khi = np.floor((hi - q) / two_pi)
        if can_fold is not None:
            fixed = ~can_fold
            k = np.where(fixed, 0.0, k)
            klo = np.where(fixed, np.where(q >= lo, 0.0, 1.0), klo)
            khi = np.where(fixed, np.where(q <= hi, 0.0, -1.0), khi)
        inside = klo <= khi
    k = np.where(inside, np.clip(k, klo, khi), k)
    first_bad = np.argmin(inside, axis=-1)
    codes = np.where(inside.all(axis=-1), _k.CODE_OK, _k.CODE_LIMIT + first_bad)
    return q + two_pi * k, codes.astype(np.uint8)


def fold_model_joints(
    model: RobotModel, q: FloatArray, ref: FloatArray
) -> tuple[FloatArray, NDArray[np.uint8]]:
    """Model joint variables q (..., n) folded so that their controller values lie in
    the joint limits, nearest ``ref`` (model variables, broadcast); with the codes."""
    lo, hi = model.q_min - LIMIT_TOL, model.q_max + LIMIT_TOL
    ref_b = np.broadcast_to(ref, q.shape)
    if not model.is_coupled:
        return fold_into_limits(q, ref_b, lo, hi, foldable(model))
    J, codes = fold_into_limits(model.to_controller(q), model.to_controller(ref_b), lo, hi,
                                foldable(model))
    return model.to_joint_variables(J), codes


# --- solvers ----------------------------------------------------------------------------
def dls_flat(
    model: RobotModel, Tb: FloatArray, q0: FloatArray, tol_m: float, tol_rad: float,
    max_iter: int, ref: FloatArray | None = None,
) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.int64], FloatArray]:
    """DLS on flat batches: (q (N, n), converged (N,), iterations (N,), residuals (N, 2));
    a redundant arm is pulled toward ``ref`` (N or 1, n), default the start q0."""
    c = chain(model)
    N, n = Tb.shape[0], model.n_joints
    q = np.empty((N, n))
    conv = np.empty(N, dtype=np.bool_)
    iters = np.empty(N, dtype=np.int64)
    res = np.empty((N, 2))
    q0 = np.ascontiguousarray(q0)
    _n.dls(Tb, q0, q0 if ref is None else np.ascontiguousarray(ref), c.offset, c.M, c.pA,
           c.slide, c.base, c.tool, float(tol_m), float(tol_rad), int(max_iter), q,
           conv, iters, res)
    return q, conv, iters, res


def ik_numeric(
    model: RobotModel, T: ArrayLike, q0: ArrayLike, *, tol_m: float = 1e-10,
    tol_rad: float = 1e-10, max_iter: int = 100,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Damped-least-squares IK for any model, from start joints q0 [rad, m].

    Parameters
    ----------
    model
        The robot (any number of joints, revolute or prismatic, any convention).
    T
        Measuring-point poses (..., 4, 4) [m] in the world frame.
    q0
        Start configurations (..., n) (model joint variables), broadcast to T's
        leading shape. For more than six joints also the configuration toward which
        the redundancy is resolved.
    tol_m, tol_rad
        Convergence: position error ≤ tol_m [m] and rotation error ≤ tol_rad [rad].
    max_iter
        Iteration limit per target.

    Returns
    -------
    q (..., n), the best configuration found (not folded into the joint limits), and
    converged (...,). Converges quadratically near a solution (damping = squared error
    + a small adaptive term); from far starts it may stop in a local minimum. A
    5-joint arm reaches only a 5-dimensional set of poses: targets off it do not
    converge (the result is the least-squares nearest pose).
    """
    Tb, lead = as_pose_batch(T)
    q0b = as_joint_rows(model, q0, lead, "q0")
    q, conv, _, _ = dls_flat(model, Tb, q0b, tol_m, tol_rad, max_iter)
    return q.reshape(*lead, model.n_joints), conv.reshape(lead)


def spread_starts(model: RobotModel, count: int) -> FloatArray:
    """``count`` deterministic starts (count, n) spread over the joint ranges (a Halton
    sequence in controller values, revolute ranges capped at ±π about their middle),
    as model joint variables."""
    n = model.n_joints
    if n > len(_PRIMES):
        raise KinematicsError(f"{model.name}: spread starts support up to {len(_PRIMES)} "
                              f"joints, got {n}")
    primes = _PRIMES[:n]
    u = np.empty((count, n))
    for j, p in enumerate(primes):
        for i in range(count):
            f, x, k = 1.0, 0.0, i + 1
            while k:
                f /= p
                x += f * (k % p)
                k //= p
            u[i, j] = x
    mid = 0.5 * (model.q_min + model.q_max)
    half = 0.5 * (model.q_max - model.q_min)
    half = np.where(model.prismatic, half, np.minimum(half, np.pi))
    J = mid + (2.0 * u - 1.0) * half
    return np.asarray(model.to_joint_variables(J))


def solve_from_starts(
    model: RobotModel, Tb: FloatArray, seed: FloatArray | None, tol: float
) -> tuple[FloatArray, NDArray[np.uint8], FloatArray]:
    """One solution per target Tb (N, 4, 4) for any arm: DLS from the seed (N or 1, n)
    (the middle of the joint ranges without one), then from :data:`N_STARTS` spread
    starts for the targets still unsolved, each result folded into the joint limits
    nearest the seed. Returns q (N, n), codes (N,) (0 solved, ``CODE_LIMIT + j``
    reached only outside joint j's limits, ``CODE_NOT_CONVERGED``) and the best
    position residuals (N,) [m]."""
    N, n = Tb.shape[0], model.n_joints
    if seed is None:
        seed = np.asarray(model.to_joint_variables(0.5 * (model.q_min + model.q_max)))[None]
    ref = np.ascontiguousarray(np.broadcast_to(seed, (N, n)))
    q = np.full((N, n), np.nan)
    code = np.full(N, _n.CODE_NOT_CONVERGED, dtype=np.uint8)
    resid = np.full(N, np.inf)
    starts = [ref, *spread_starts(model, N_STARTS)[:, None, :]]
    for start in starts:
        todo = np.flatnonzero(code != _k.CODE_OK)
        if todo.size == 0:
            break
        q0 = np.ascontiguousarray(np.broadcast_to(start, (N, n))[todo])
        qs, conv, _, res = dls_flat(model, np.ascontiguousarray(Tb[todo]), q0, tol, tol, 200,
                                    ref[todo])
        qf, codes = fold_model_joints(model, qs, ref[todo])
        codes = np.where(conv, codes, _n.CODE_NOT_CONVERGED).astype(np.uint8)
        better = (codes == _k.CODE_OK) | ((code[todo] == _n.CODE_NOT_CONVERGED)
                                          & (codes != _n.CODE_NOT_CONVERGED))
        q[todo[better]] = qf[better]
        code[todo[better]] = codes[better]
        resid[todo] = np.minimum(resid[todo], res[:, 0])
    return q, code, resid
