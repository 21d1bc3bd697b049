"""Inverse kinematics, batched over any leading shape (float64, metres, radians).

Targets are poses (..., 4, 4) [m] of the *measuring point* in the world frame, i.e.
what ``model.fk(q)`` returns.

* :func:`ik_all` — every closed-form branch (8) of a spherical-wrist arm (ABB IRB
  1410, KUKA KR 240) or a UR-type arm (UR5), with joint limits applied;
* :func:`ik` — one solution per target, chosen by configuration flags, else the
  branch nearest to a seed, else the first valid branch; raises
  :class:`~robometry.errors.UnreachableError` naming the target and the reason;
* :func:`ik_numeric` — damped least squares (Levenberg–Marquardt) for any model.

Method. Everything runs on the modified D-H form of the model (exact for D-H
models, see :mod:`robometry.robot.convert`); row i is
``Rx(α_i) Tx(a_i) Ry(β_i) Rz(t_i) Tz(d_i)`` with ``t_i = θ_i + q_i`` and we write
``M_i = Rx(α_i) Ry(β_i)``. Base, tool and the constant head of row 1 are stripped:
``P = inv(Rx(α1) Tx(a1) Ry(β1)) · inv(base) · T · inv(tool) = Rz(t1) Tz(d1) · rows 2..6``.

1. *Shoulder (t1).* A wrist point ``p`` (the wrist centre ``P_pos − d6 z6`` of a
   spherical wrist; the origin of frame 5 of a UR arm) has a fixed component ``b``
   along the axis of joint 2, whose direction in frame 1 is ``g = M2 e_z``:
   ``g · (Rz(t1)ᵀ p − d1 e_z − a2 e_x) = b``, i.e. ``A cos t1 + B sin t1 = C`` →
   ``t1 = atan2(B, A) ± acos(C / hypot(A, B))``. No solution: out of reach.
2. *Spherical wrist.* ``u = M2ᵀ (p1 − a2 e_x) = Rz(t2) [(a3, 0) + Rz(t3) w]`` in the
   plane of axes 2 and 3, ``w`` the wrist centre in frame 3 (from a4, d4, α4, β4):
   a law of cosines gives t3 (two branches, elbow), an atan2 difference t2. The wrist
   rotation ``N = (R03 M4)ᵀ R = Rz(t4) M5 Rz(t5) M6 Rz(t6)`` gives
   ``N22 = A5 cos t5 + B5 sin t5 + C5`` (two branches, wrist), t4 from the third
   column and t6 from the third row of N.
3. *UR arm.* Axes 2, 3, 4 are parallel, so ``Rz(t2 + t3 + t4) M5 Rz(t5) M6 Rz(t6)``
   is known once t1 is: the same wrist solution gives t2+t3+t4, t5, t6; the origin
   of frame 4 then follows (``p − d5 z5``) and a planar law of cosines gives t3 and t2.
4. At a wrist singularity (axes 4 and 6 aligned) the free angle — t4 of a spherical
   wrist, t6 of a UR arm — is taken from the seed (0 without one). On a UR arm the
   choice also moves frame 4 (by d5 z5); where the seed's choice leaves the elbow out
   of reach, t2+t3+t4 is taken so that the elbow is bent by 90° instead.
5. ``q_i = t_i − θ_i`` is folded into the joint limits: of the representations
   ``q + 2πk`` within the limits the one nearest the seed (or 0) is kept; a branch
   with no representation within the limits of some joint is invalid.

The closed forms are exact for any α1, a1, β1, d1, α2 (axes 1 and 2 not parallel),
β2, a2, d2, a3, d3, α4, β4, a4, d4, α5, β5, α6, β6, d6 and any base and tool; they
need α3 = β3 = 0 (axes 2 ∥ 3), a5 = a6 = 0 and, for a spherical wrist, d5 = 0; for
a UR arm α4 = β4 = 0 (axes 3 ∥ 4). A model a little off this pattern (calibrated
parameters) is solved on its *structural projection* — those parameters set to 0 —
and every branch is then polished by damped least squares on the true model. The
few branches that polish misses (near a fold or a singular wrist) are searched for by
a fold solver, spread starts and a walk along the wrist's valley, and a branch of the
calibrated model is its posture — the projection's branch through the solution,
corrected across the nearest fold by the sign of the Jacobian determinant
(:mod:`robometry.kinematics._ik_branches`).

Branches (index ``4·shoulder + 2·elbow + wrist``, names in :data:`BRANCHES`):

* shoulder ``front``: the wrist point lies on the +x side of MDH frame 1 (for the
  ABB IRB 1410 and the KUKA: in front of axis 1, on the side of the a2 offset, the
  usual working configuration); ``back``: turned by about 180° and reaching over
  backwards. For the UR5's frames the home pose (arm stretched along −x) is ``back``.
* elbow ``up``: the elbow lies above the line shoulder–wrist centre (toward +z of
  frame 1) in the front configuration, mirrored consistently for ``back`` (the
  ABB's q = 0 and the KUKA's mastering pose q2 = −90°, q3 = 90° are front/up);
  ``down``: below it. Exact while the wrist centre is ahead of the shoulder.
* wrist ``noflip``: sin(θ5 + q5) > 0 (for the ABB and KUKA, q5 > 0); ``flip``: < 0.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robometry.errors import KinematicsError, UnreachableError
from robometry.kinematics import _ik_branches as _b
from robometry.kinematics import _ik_kernels as _k
from robometry.kinematics import _ik_numeric as _n
from robometry.kinematics import _threads
from robometry.kinematics.dls import (
    LIMIT_TOL,
    N_STARTS,
    as_joint_rows,
    as_pose_batch,
    chain,
    dls_flat,
    fold_into_limits,
    fold_model_joints,
    solve_from_starts,
    target_name,
)
from robometry.kinematics.dls import ik_numeric as ik_numeric  # re-exported: public API
from robometry.robot.convert import dh_to_mdh
from robometry.robot.description import RobotDescription as RobotModel
from robometry.spatial import FloatArray, inv_pose, pose, rotx, roty, rotz, wrap_angle

SolverKind = Literal["spherical-wrist", "ur"]

SHOULDER = ("front", "back")
ELBOW = ("up", "down")
WRIST = ("noflip", "flip")
BRANCHES: tuple[str, ...] = tuple(f"{s}/{e}/{w}" for s in SHOULDER for e in ELBOW for w in WRIST)
"""Names of the 8 closed-form branches, in the order of :attr:`IKSolutions.q`."""

CODE_NOT_CONVERGED = _n.CODE_NOT_CONVERGED
"""Status code of a branch whose polishing on the true model did not converge."""

_LOOSE_TOL = 0.02  # [m, rad]: deviation from the pattern still solved by projection + polish
_POLISH_TOL = 1e-12  # [m, rad] convergence of the polishing step
_POLISH_ITER = 10  # fused pass: 2–3 iterations from a calibrated model's projection
_POLISH_ITER_SLOW = 100  # second pass, for the rare unclipped start that needs more
_POLISH_MARGIN = 0.05  # [rad] starts beyond the limits by more are not polished
_POLISH_SLACK = 0.05  # a cosine up to 1.05 on the projection still seeds the polishing
_MIN_PARALLEL = 1024  # targets per call below which IK runs on one thread


@dataclass(frozen=True)
class IKSolutions:
    """All closed-form IK branches for a batch of targets.

    Attributes
    ----------
    q
        Joint angles (..., 8, n) [rad]; NaN where the branch has no valid solution.
    valid
        (..., 8): whether the branch reaches the target within the joint limits.
    branches
        The 8 branch names, "shoulder/elbow/wrist" (see :data:`BRANCHES`).
    status
        (..., 8) uint8 codes: 0 solved, 1 out of reach (shoulder), 2 out of reach
        (elbow), 3 orientation out of reach (wrist), 10 + j joint j (0-based) outside
        its limits, 20 polishing did not converge, 21 the branch converged to another
        branch's solution (a calibrated model, no second solution across the fold;
        see :mod:`robometry.kinematics._ik_branches`). None if not recorded.
    """

    q: FloatArray
    valid: NDArray[np.bool_]
    branches: tuple[str, ...] = BRANCHES
    status: NDArray[np.uint8] | None = None


# --- structure ------------------------------------------------------------------------
def _m(alpha: float, beta: float) -> FloatArray:
    return np.ascontiguousarray(rotx(alpha) @ roty(beta))


def _wrist_coefficients(M5: FloatArray, M6: FloatArray) -> tuple[float, float, float]:
    """(A5, B5, C5) of ``N22 = A5 cos t5 + B5 sin t5 + C5`` for N = Rz·M5·Rz(t5)·M6·Rz."""
    m, v = M5[2, :], M6[:, 2]
    return (float(m[0] * v[0] + m[1] * v[1]), float(m[1] * v[0] - m[0] * v[1]),
            float(m[2] * v[2]))


def _pattern_deviation(mdh: RobotModel, kind: SolverKind) -> float:
    """Largest |value| [m or rad] among the parameters the closed form needs at zero."""
    ang = np.abs(wrap_angle(np.array([mdh.alpha[2], mdh.beta[2], mdh.alpha[3], mdh.beta[3]])))
    if kind == "spherical-wrist":
        vals = [ang[0], ang[1], abs(mdh.a[4]), abs(mdh.d[4]), abs(mdh.a[5])]
    else:
        vals = [*ang, abs(mdh.a[4]), abs(mdh.a[5])]
    return float(max(vals))


def _nondegenerate(mdh: RobotModel, kind: SolverKind) -> bool:
    """Whether the closed form's divisions are well posed for ``mdh``."""
    G = _m(mdh.alpha[1], mdh.beta[1])
    if abs(G[2, 2]) > 1.0 - 1e-6:  # axes 1 and 2 parallel
        return False
    A5, B5, _ = _wrist_coefficients(_m(mdh.alpha[4], mdh.beta[4]), _m(mdh.alpha[5], mdh.beta[5]))
    if np.hypot(A5, B5) < 1e-3:
        return False
    if kind == "spherical-wrist":
        w = _m(mdh.alpha[3], mdh.beta[3])[:, 2] * mdh.d[3] + [mdh.a[3], 0.0, 0.0]
        return bool(abs(mdh.a[2]) > 1e-6 and np.hypot(w[0], w[1]) > 1e-6)
    return bool(abs(mdh.a[2]) > 1e-6 and abs(mdh.a[3]) > 1e-6)


def _classify(mdh: RobotModel, tol: float) -> SolverKind | None:
    if mdh.n_joints != 6 or mdh.prismatic.any():  # the closed forms are for 6 revolute joints
        return None
    kinds: tuple[SolverKind, ...] = ("spherical-wrist", "ur")
    for kind in kinds:
        if _pattern_deviation(mdh, kind) <= tol and _nondegenerate(mdh, kind):
            return kind
    return None


def ik_solver_kind(model: RobotModel, *, tol: float = 1e-6) -> SolverKind | None:
    """Structural class of the model's MDH form: ``"spherical-wrist"`` (axes 2 ∥ 3,
    wrist axes 4, 5, 6 meeting in one point), ``"ur"`` (axes 2 ∥ 3 ∥ 4, a5 = a6 = 0)
    or None when neither holds within ``tol`` [m, rad]. :func:`ik_all` also solves
    models within 0.02 m / rad of a class (projection and polishing)."""
    return _classify(dh_to_mdh(model), tol)


def _projection(mdh: RobotModel, kind: SolverKind) -> RobotModel:
    """The structural projection: the parameters the closed form needs at 0 set to 0."""
    alpha, beta, a, d = mdh.alpha.copy(), mdh.beta.copy(), mdh.a.copy(), mdh.d.copy()
    alpha[2] = beta[2] = 0.0
    a[4] = a[5] = 0.0
    if kind == "spherical-wrist":
        d[4] = 0.0
    else:
        alpha[3] = beta[3] = 0.0
    return replace(mdh, alpha=alpha, beta=beta, a=a, d=d)


def _sign(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0


# --- closed form ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Plan:
    """Everything the kernels need for one model, computed once (see :func:`_plan`)."""

    kind: SolverKind | None
    deviation: float  # [m, rad] distance of the model from its structural pattern
    args: tuple[FloatArray, ...]  # closed-form kernel constants, in the kernel's order
    flip_pi: bool  # N(ta + π, −t5, tb + π) = N(ta, t5, tb) for this wrist
    lo: FloatArray  # joint limits with their slack [rad]
    hi: FloatArray
    reach: float  # [m] ≥ every distance from a joint axis to the measuring point
    proj: RobotModel | None  # the structural projection (MDH form)


_PLANS: weakref.WeakKeyDictionary[RobotModel, _Plan] = weakref.WeakKeyDictionary()
def _plan(model: RobotModel) -> _Plan:
    """Class, pattern deviation and closed-form constants of ``model``'s structural
    projection, cached per model object (models are immutable)."""
    cached = _PLANS.get(model)
    if cached is not None:
        return cached
    mdh = dh_to_mdh(model)
    lo, hi = model.q_min - LIMIT_TOL, model.q_max + LIMIT_TOL
    kind = _classify(mdh, _LOOSE_TOL)
    c = chain(model)
    reach = float(np.linalg.norm(c.pA, axis=-1).sum() + np.linalg.norm(c.tool[:3, 3]))
    if kind is None:
        plan = _Plan(None, np.inf, (), False, lo, hi, reach, None)
    else:
        proj = _projection(mdh, kind)
        plan = _Plan(kind, _pattern_deviation(mdh, kind), _kernel_constants(proj, kind),
                     _wrist_flips_by_pi(proj), lo, hi, reach, proj)
    _PLANS[model] = plan
    return plan


def _wrist_flips_by_pi(mdh: RobotModel) -> bool:
    """Whether Rz(a)·M5·Rz(t)·M6·Rz(b) is unchanged by (a, t, b) → (a + π, −t, b + π)
    — true for ±90° twists without β, as on the ABB, KUKA and UR arms — checked
    numerically on a few angle triples (1e-14)."""
    M5, M6 = _m(mdh.alpha[4], mdh.beta[4]), _m(mdh.alpha[5], mdh.beta[5])
    angles = np.array([[0.3, 1.1, -0.7], [-2.0, 0.4, 2.5], [1.4, -2.2, 0.1]])

    def wrist(a: FloatArray, t: FloatArray, b: FloatArray) -> FloatArray:
        return np.asarray(rotz(a) @ M5 @ rotz(t) @ M6 @ rotz(b))

    a, t, b = angles.T
    diff = wrist(a, t, b) - wrist(a + np.pi, -t, b + np.pi)
    return bool(np.abs(diff).max() < 1e-14)


def _kernel_constants(mdh: RobotModel, kind: SolverKind) -> tuple[FloatArray, ...]:
    """Constants of the closed-form kernel of ``kind`` for the exact-pattern ``mdh``:
    (L, Rt, G, [M4,] M5, M6, geo, sig, off) as documented in ``_ik_kernels``."""
    H1 = pose(_m(mdh.alpha[0], mdh.beta[0]), [mdh.a[0], 0.0, 0.0])
    L = np.ascontiguousarray(inv_pose(H1) @ inv_pose(mdh.base_T))
    Rt = np.ascontiguousarray(inv_pose(mdh.flange_T @ mdh.tool_T))
    G = _m(mdh.alpha[1], mdh.beta[1])
    M4, M5, M6 = (_m(mdh.alpha[i], mdh.beta[i]) for i in (3, 4, 5))
    A5, B5, C5 = _wrist_coefficients(M5, M6)
    d, a = mdh.d, mdh.a
    s_front = _sign(G[1, 2])  # t1 = psi + s·delta puts the wrist on +x of frame 1
    s_noflip = _sign(A5)  # t5 = psi5 + s·delta5 has sin t5 > 0
    off = np.array(mdh.theta)
    if kind == "spherical-wrist":
        w = M4[:, 2] * d[3] + [a[3], 0.0, 0.0]  # wrist centre in frame 3
        geo = np.array([d[0], a[1], d[1] + d[2] + w[2], a[2], w[0], w[1], d[5], A5, B5, C5])
        sig = np.array([s_front, -_sign(a[2]) * _sign(G[2, 1]), s_noflip])
        return (L, Rt, G, M4, M5, M6, geo, sig, off)
    b = d[1] + d[2] + d[3] + d[4] * M5[2, 2]
    geo = np.array([d[0], a[1], b, a[2], a[3], d[4], d[5], A5, B5, C5])
    sig = np.array([s_front, -_sign(a[2] * a[3]) * _sign(G[2, 1]), s_noflip])
    return (L, Rt, G, M5, M6, geo, sig, off)


def _closed_form(
    plan: _Plan, Tb: FloatArray, ref: FloatArray, check: bool, nan_bad: bool, slack: float,
    q: FloatArray | None = None, code: NDArray[np.uint8] | None = None,
) -> tuple[FloatArray, NDArray[np.uint8]]:
    """Run the closed-form kernel of ``plan`` on targets Tb (N, 4, 4), into q (N, 8, 6)
    and code (N, 8) (new arrays by default)."""
    N = Tb.shape[0]
    q = np.empty((N, 8, 6)) if q is None else q
    code = np.empty((N, 8), dtype=np.uint8) if code is None else code
    kernel: Callable[..., None] = (
        _k.ik_spherical if plan.kind == "spherical-wrist" else _k.ik_ur
    )
    kernel(Tb, ref, *plan.args, plan.lo, plan.hi, check, nan_bad, slack, plan.flip_pi, q, code)
    return q, code


def _projection_branches(plan: _Plan, Tp: FloatArray) -> FloatArray:
    """The projection's 8 branches (M, 8, 6) for targets Tp (M, 4, 4), no limits."""
    return _closed_form(plan, np.ascontiguousarray(Tp), np.zeros((1, 6)), False, False,
                        _POLISH_SLACK)[0]


@dataclass(frozen=True, eq=False)
class _FirstPass:
    """The closed form (and, on a model off its pattern, the fused polish) of a batch:
    q (N, 8, 6), codes (N, 8) and residuals (N, 8) as :func:`_solve_all` describes
    them, with the polish's starts and their codes (the same arrays when there is no
    polish)."""

    q: FloatArray
    code: NDArray[np.uint8]
    resid: FloatArray
    starts: FloatArray
    start_code: NDArray[np.uint8]
    polished: bool


def _first_pass(model: RobotModel, plan: _Plan, Tb: FloatArray, ref: FloatArray, polish: bool,
                nan_bad: bool, wanted: NDArray[np.bool_], threads: int | None) -> _FirstPass:
    """The closed form and the fused polish over slices of the batch on ``threads``
    threads (default ``ROBOMETRY_THREADS``, else 1): the part of :func:`_solve_all`
    that every target needs."""
    coupled = model.is_coupled  # limits bound controller values: folded afterwards
    need_polish = polish and plan.deviation > 1e-13
    exact = not need_polish and not coupled
    slack = _POLISH_SLACK if need_polish else 1e-10
    N = Tb.shape[0]
    q = np.empty((N, 8, 6))
    code = np.empty((N, 8), dtype=np.uint8)
    resid = np.zeros((N, 8))
    starts = np.empty_like(q) if need_polish else q
    start_code = np.empty_like(code) if need_polish else code
    c = chain(model)

    def work(a: int, b: int) -> None:
        refs = ref[a:b] if ref.shape[0] > 1 else ref
        _closed_form(plan, Tb[a:b], refs, exact, nan_bad and exact, slack, q[a:b], code[a:b])
        if not need_polish:
            return
        starts[a:b] = q[a:b]
        start_code[a:b] = code[a:b]
        _n.polish(Tb[a:b], q[a:b], code[a:b], wanted, refs, c.offset, c.M, c.pA, c.slide,
                  c.base, c.tool, plan.lo, plan.hi, not coupled, _POLISH_MARGIN,
                  nan_bad and not coupled, plan.reach, _POLISH_TOL, _POLISH_ITER, resid[a:b])

    _threads.run_slices(work, N, _threads.thread_count(threads), _MIN_PARALLEL)
    return _FirstPass(q, code, resid, starts, start_code, need_polish)


def _closed_form_plan(model: RobotModel) -> _Plan:
    """The model's plan; a :class:`KinematicsError` for an arm without a closed form."""
    plan = _plan(model)
    if plan.kind is None:
        raise KinematicsError(
            f"{model.name}: no closed-form IK (neither a spherical wrist nor a UR-type arm "
            "of 6 revolute joints within 0.02 m / rad); use ik_numeric with a start "
            "configuration, or ik with a seed"
        )
    return plan


def _solve_all(
    model: RobotModel, Tb: FloatArray, ref: FloatArray, polish: bool, nan_bad: bool = False,
    want: NDArray[np.bool_] | None = None, threads: int | None = None,
) -> tuple[FloatArray, NDArray[np.uint8], FloatArray]:
    """q (N, 8, 6) [rad] (NaN where out of reach; folded out-of-limit values kept
    unless ``nan_bad``), status codes (N, 8) and polishing residuals (N, 8) [m].
    Only the ``want``ed branches (8,) are polished (default all). The closed form and
    the fused polish run over slices of the batch on ``threads`` threads (default
    ``ROBOMETRY_THREADS``, else 1); the rare second pass on the calling thread."""
    plan = _closed_form_plan(model)
    coupled = model.is_coupled
    N = Tb.shape[0]
    wanted = np.ones(8, dtype=np.bool_) if want is None else want
    first = _first_pass(model, plan, Tb, ref, polish, nan_bad, wanted, threads)
    q, code, resid = first.q, first.code, first.resid
    starts, start_code, need_polish = first.starts, first.start_code, first.polished
    if need_polish:
        # near a singularity, or a target of no branch at all: the full iteration budget
        # for unclipped starts, and for the clipped ones of targets still unsolved
        start_flat = start_code.ravel()
        slow = np.empty(0, dtype=np.intp)
        if (code == CODE_NOT_CONVERGED).any() or (start_flat >= _k.CODE_CLIPPED).any():
            unsolved = ~(code == _k.CODE_OK).any(axis=1)
            clipped = (start_flat >= _k.CODE_CLIPPED) & np.repeat(unsolved, 8)
            slow = np.flatnonzero(np.tile(wanted, N) & (clipped | (
                (start_flat == _k.CODE_OK) & (code.ravel() == CODE_NOT_CONVERGED))))
        if slow.size:
            _polish_slowly(model, Tb, ref, q, code, resid, slow, starts.reshape(-1, 6)[slow],
                           start_flat[slow], not coupled, nan_bad and not coupled)
        _fold_partners(model, Tb, ref, q, code, resid, starts, start_code, not coupled)
        assert plan.proj is not None
        lo, hi = (plan.lo, plan.hi) if not coupled else (np.full(6, -np.inf),
                                                         np.full(6, np.inf))
        _b.complete(model, plan.proj, lambda Tp: _projection_branches(plan, Tp), Tb, ref, q,
                    code, resid, starts, start_code, lo, hi, float(plan.args[-1][4]),
                    plan.deviation, nan_bad and not coupled)
    if coupled:  # the limits bound the controller values: fold and check those
        ok = code == _k.CODE_OK
        q[ok], code[ok] = fold_model_joints(model, q[ok],
                                            np.broadcast_to(ref[:, None, :], q.shape)[ok])
        if nan_bad:
            q[code != _k.CODE_OK] = np.nan
    return q, code, resid


# Pairs of branches that start from one fold point when a cosine is clipped: (level,
# mask) with partner = branch ^ mask — the shoulder's partner has the other elbow sign
# too (t3's sign follows the shoulder's in the closed forms).
_FOLD_PAIRS = ((_k.CODE_SHOULDER, 6, 0), (_k.CODE_ELBOW, 2, 2), (_k.CODE_WRIST, 1, 4))


def _fold_partners(
    model: RobotModel, Tb: FloatArray, ref: FloatArray, q: FloatArray,
    code: NDArray[np.uint8], resid: FloatArray, starts: FloatArray,
    start_code: NDArray[np.uint8], check: bool,
) -> None:
    """The second solution at a fold, in place. Two branches whose cosine was clipped
    at the same level (a target near the reach boundary, or near axis 1, of the
    projection) start from one point, the fold, with the true model's two solutions
    on either side of it; where both converged to the same one, the second starts
    again from the first's mirror image through the fold. The two solutions then go to
    the branches by the side of the fold their angle lies on (t = psi ± δ with the
    closed form's signs)."""
    if not (start_code >= _k.CODE_CLIPPED).any():  # no clipped start: no fold (the usual)
        return
    plan = _plan(model)
    sig = plan.args[-2]
    for level, mask, joint in _FOLD_PAIRS:
        for a in range(8):
            b = a ^ mask
            if b < a:
                continue
            sc = _k.CODE_CLIPPED + level
            rows = np.flatnonzero((start_code[:, a] == sc) & (start_code[:, b] == sc)
                                  & (code[:, a] == _k.CODE_OK) & (code[:, b] == _k.CODE_OK))
            rows = rows[(starts[rows, a] == starts[rows, b]).all(axis=1)]  # the few clipped
            if rows.size == 0:
                continue
            st = starts[rows, a]
            same = np.abs(_b.wrap(q[rows, a] - q[rows, b])).max(axis=1) < 1e-8
            if same.any():  # b from a's mirror image through the fold
                r = rows[same]
                mirror = st[same] - _b.wrap(q[r, a] - st[same])
                qm, conv, _, res = dls_flat(model, np.ascontiguousarray(Tb[r]), mirror,
                                            _POLISH_TOL, _POLISH_TOL, _POLISH_ITER)
                refs = ref[r] if ref.shape[0] > 1 else np.broadcast_to(ref, qm.shape)
                lo, hi = (plan.lo, plan.hi) if check else (np.full(6, -np.inf),
                                                           np.full(6, np.inf))
                qf, codes = fold_into_limits(qm, refs, lo, hi)
                new = conv & (codes == _k.CODE_OK) & (
                    np.abs(_b.wrap(qf - q[r, a])).max(axis=1) >= 1e-8)
                q[r[new], b] = qf[new]
                resid[r[new], b] = res[new, 0]
            # the sides: branch a's angle of the fold joint on its own side of the fold
            shs = 1.0 if (a >> 2) & 1 == 0 else -1.0
            side = {1: shs * sig[0], 2: (1.0 if (a >> 1) & 1 == 0 else -1.0) * shs * sig[1],
                    3: (1.0 if a & 1 == 0 else -1.0) * sig[2]}[level]
            d_a = _b.wrap(q[rows, a, joint] - st[:, joint])
            d_b = _b.wrap(q[rows, b, joint] - st[:, joint])
            swap = (d_a * side < 0.0) & (d_b * side > 0.0)
            r = rows[swap]
            q[r, a], q[r, b] = q[r, b], q[r, a].copy()
            resid[r, a], resid[r, b] = resid[r, b], resid[r, a].copy()


def _polish_slowly(
    model: RobotModel, Tb: FloatArray, ref: FloatArray, q: FloatArray, code: NDArray[np.uint8],
    resid: FloatArray, flat: NDArray[np.intp], starts: FloatArray,
    start_code: NDArray[np.uint8], check: bool, nan_bad: bool,
) -> None:
    """Polish the branches ``flat`` (indices into the (N·8) branches) again from their
    ``starts`` (codes ``start_code``) with the full iteration budget; in place, as the
    fused pass."""
    pose_i, branch_i = np.divmod(flat, 8)
    plan = _plan(model)
    qp, conv, _, res = dls_flat(model, np.ascontiguousarray(Tb[pose_i]), starts, _POLISH_TOL,
                                _POLISH_TOL, _POLISH_ITER_SLOW)
    refs = ref[pose_i] if ref.shape[0] > 1 else np.broadcast_to(ref, qp.shape)
    if check:
        qf, codes = fold_into_limits(qp, refs, plan.lo, plan.hi)
    else:
        qf, codes = fold_into_limits(qp, refs, np.full(6, -np.inf), np.full(6, np.inf))
    failed = np.where(start_code >= _k.CODE_CLIPPED, start_code - _k.CODE_CLIPPED,
                      CODE_NOT_CONVERGED)
    codes = np.where(conv, codes, failed).astype(np.uint8)
    if nan_bad:
        qf[codes != _k.CODE_OK] = np.nan
    q[pose_i, branch_i] = qf
    code[pose_i, branch_i] = codes
    resid[pose_i, branch_i] = res[:, 0]


_ALL_BRANCHES = np.ones(8, dtype=np.bool_)
_SAME_SETTLED = 2.0 * _b.SAME  # [rad] the safe side of the missed-branch search's test
_R5_SETTLED = 1.01 * math.asin(_b.WRIST_SINGULAR)  # and of its singular-wrist test


def _one_target(model: RobotModel, Tb: FloatArray, ref: FloatArray, polish: bool,
                nan_bad: bool, allowed: NDArray[np.bool_], choose: int, threads: int | None,
                ) -> tuple[int, _FirstPass] | None:
    """A single target (Tb (1, 4, 4), ``ref`` (1, 6)) of a closed-form arm whose
    controller joints are the model's, settled in one pass where it can be: the first
    pass, then :func:`_n.settled_pick` (``choose`` as there). The later passes of
    :func:`_solve_all` cost about a hundred small array operations and change nothing
    for nearly every target; where they might, None (the caller takes the whole
    pipeline), as for a batch or a coupled arm; an arm without a closed form raises as
    :func:`_solve_all` does. The result is the whole pipeline's, to the bit (tests
    compare)."""
    if Tb.shape[0] != 1 or model.is_coupled:
        return None
    plan = _closed_form_plan(model)
    first = _first_pass(model, plan, Tb, ref, polish, nan_bad, allowed, threads)
    theta5 = float(plan.args[-1][4]) if first.polished else 0.0
    pick = _n.settled_pick(first.q[0], first.code[0], first.starts[0], first.start_code[0],
                           first.polished, allowed, ref[0], choose, theta5, _R5_SETTLED,
                           _SAME_SETTLED)
    return None if pick == _n.UNSETTLED else (int(pick), first)


def ik_all(
    model: RobotModel, T: ArrayLike, *, polish: bool = True, threads: int | None = None
) -> IKSolutions:
    """All 8 closed-form IK branches for measuring-point poses T (..., 4, 4) [m].

    Returns :class:`IKSolutions` with q (..., 8, 6) [rad] (model joint variables), NaN
    where a branch is out of reach or outside the joint limits (limits of the
    controller values, see :class:`~robometry.robot.model.RobotModel`). Joints whose
    range exceeds 360° take the representation nearest 0. For a model slightly off
    its structural pattern (a calibrated model) the branches are solved on the
    structural projection and, with ``polish``, refined on the true model by a fused
    Levenberg–Marquardt iteration (to 1e-12 m / rad, usually 2–3 steps); the rare
    branches it misses near a fold or a singular wrist are searched for again (status
    21 where a branch only found another branch's solution); without ``polish`` they
    are the projection's solutions. Raises :class:`KinematicsError`
    for a model with no closed form (see :func:`ik_solver_kind`; such an arm has a
    continuum or an unknown number of solutions — use :func:`ik` with a seed or
    :func:`ik_numeric`); never raises for unreachable targets. ``threads``: threads
    for a batch of 1024 targets or more (default ``ROBOMETRY_THREADS``, else 1); the
    results do not depend on it.
    """
    Tb, lead = as_pose_batch(T)
    one = _one_target(model, Tb, np.zeros((1, 6)), polish, True, _ALL_BRANCHES, _n.PICK_NONE,
                      threads)
    if one is not None:
        q, code = one[1].q, one[1].code
    else:
        q, code, _ = _solve_all(model, Tb, np.zeros((1, 6)), polish, nan_bad=True,
                                threads=threads)
    valid = code == _k.CODE_OK
    return IKSolutions(q.reshape(*lead, 8, 6), valid.reshape(*lead, 8), BRANCHES,
                       code.reshape(*lead, 8))


def _allowed(shoulder: str | None, elbow: str | None, wrist: str | None) -> NDArray[np.bool_]:
    mask = np.ones(8, dtype=bool)
    for value, names, axis in ((shoulder, SHOULDER, 0), (elbow, ELBOW, 1), (wrist, WRIST, 2)):
        if value is None:
            continue
        if value not in names:
            flag = ("shoulder", "elbow", "wrist")[axis]
            raise KinematicsError(f"{flag}={value!r} is not known; use one of {', '.join(names)}")
        bit = names.index(value)
        mask &= np.array([b.split("/")[axis] == names[bit] for b in BRANCHES])
    return mask


def ik(
    model: RobotModel, T: ArrayLike, *, seed: ArrayLike | None = None,
    shoulder: str | None = None, elbow: str | None = None, wrist: str | None = None,
    threads: int | None = None,
) -> FloatArray:
    """One IK solution (..., n) (model joint variables [rad, m]) per measuring-point
    pose T (..., 4, 4) [m].

    Arms with a closed form (:func:`ik_solver_kind`, also calibrated ones): the branch
    is restricted by the flags ``shoulder`` ("front" | "back"), ``elbow`` ("up" |
    "down"), ``wrist`` ("noflip" | "flip"); among the remaining valid branches the one
    nearest to ``seed`` (..., n) (Euclidean in joint space, per pose) is returned, else
    the first valid one in :data:`BRANCHES` order. With a seed, joints with more than
    360° of range take the representation nearest the seed, and a seed also fixes the
    free angle at a wrist singularity. A target whose branches all fail to polish (rare,
    near a singularity) is solved by damped least squares from the seed, the
    branches' starts and spread starts.

    Any other arm (5, 7, … joints, prismatic axes): damped least squares from the
    seed (the middle of the joint ranges without one), then from spread starts
    (:func:`~robometry.kinematics.dls.solve_from_starts`); a 7-joint arm's redundancy
    is resolved toward the seed. The flags do not apply there.

    Raises :class:`UnreachableError` naming the first failing target (1-based index in
    the batch, its position in mm) and why: out of reach, outside the joint limits, or
    no convergence (with the residual). ``threads`` as in :func:`ik_all` (closed-form
    arms).
    """
    Tb, lead = as_pose_batch(T)
    allowed = _allowed(shoulder, elbow, wrist)
    ref = None if seed is None else as_joint_rows(model, seed, lead, "seed")
    flags = (shoulder, elbow, wrist)
    if _plan(model).kind is None:
        if any(flags):
            raise KinematicsError(f"{model.name} has no closed-form IK, so no shoulder/elbow/"
                                  "wrist branches: give a seed instead of the flags")
        qn, codes, res = solve_from_starts(model, Tb, ref, 1e-10)
        if (codes != _k.CODE_OK).any():
            raise _unreachable_numeric(model, Tb, lead, qn, codes, res)
        return qn.reshape(*lead, model.n_joints)
    refc = np.zeros((1, 6)) if ref is None else ref
    one = _one_target(model, Tb, refc, True, False, allowed,
                      _n.PICK_FIRST if ref is None else _n.PICK_NEAREST, threads)
    if one is not None and one[0] >= 0:
        return np.array(one[1].q[0, one[0]]).reshape(*lead, 6)
    q, code, resid = _solve_all(model, Tb, refc, True, want=allowed, threads=threads)
    valid = (code == _k.CODE_OK) & allowed
    if ref is None:
        pick = np.argmax(valid, axis=1)
    else:
        dist = np.sum((q - refc[:, None, :]) ** 2, axis=-1)
        pick = np.argmin(np.where(valid, dist, np.inf), axis=1)
    out: FloatArray = q[np.arange(q.shape[0]), pick]
    bad = ~valid.any(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)
        q_r, ok_r = _rescue(model, Tb[idx], refc if ref is None else refc[idx], allowed)
        out[idx[ok_r]] = q_r[ok_r]
        bad[idx[ok_r]] = False
        if bad.any():
            raise _unreachable(model, Tb, lead, bad, q, code, resid, allowed, flags)
    return out.reshape(*lead, 6)


def _rescue(
    model: RobotModel, Tb: FloatArray, ref: FloatArray, allowed: NDArray[np.bool_]
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Targets Tb (M, 4, 4) whose closed-form branches all failed (polishing did not
    converge near a singularity, or the projection's reach differs from the true
    model's): damped least squares from each allowed branch's start on the projection,
    then from the seed ``ref`` and spread starts. Returns (q (M, 6), solved (M,))."""
    M = Tb.shape[0]
    q_out = np.full((M, 6), np.nan)
    solved = np.zeros(M, dtype=bool)
    q0, code0 = _closed_form(_plan(model), Tb, ref, False, False, _POLISH_SLACK)
    ref_rows = np.broadcast_to(ref, (M, 6))
    for b in np.flatnonzero(allowed):
        todo = np.flatnonzero(~solved & ((code0[:, b] == _k.CODE_OK)
                                         | (code0[:, b] >= _k.CODE_CLIPPED)))
        if todo.size == 0:
            continue
        qs, conv, _, _ = dls_flat(model, np.ascontiguousarray(Tb[todo]),
                                  np.ascontiguousarray(q0[todo, b]), _POLISH_TOL, _POLISH_TOL,
                                  500)
        qf, codes = fold_model_joints(model, qs, ref_rows[todo])
        good = conv & (codes == _k.CODE_OK)
        q_out[todo[good]] = qf[good]
        solved[todo[good]] = True
    if not allowed.all():  # spread starts may land on any branch
        return q_out, solved
    todo = np.flatnonzero(~solved)
    if todo.size:
        qn, codes, _ = solve_from_starts(model, np.ascontiguousarray(Tb[todo]),
                                         ref_rows[todo], _POLISH_TOL)
        good = codes == _k.CODE_OK
        q_out[todo[good]] = qn[good]
        solved[todo[good]] = True
    return q_out, solved


def _where(model: RobotModel, Tb: FloatArray, lead: tuple[int, ...], first: int) -> str:
    x, y, z = Tb[first, :3, 3] * 1e3
    return (f"IK target {target_name(first, lead)} of {model.name} at "
            f"({x:.1f}, {y:.1f}, {z:.1f}) mm")


def _limit_text(model: RobotModel, q: FloatArray) -> tuple[float, str]:
    """(how far beyond [m or rad], which joint and its value) for model joints q (n,)."""
    J = model.to_controller(q)
    over = np.maximum(model.q_min - J, J - model.q_max)
    j = int(np.argmax(over))
    if model.prismatic[j]:
        return float(over[j]), (f"joint {j + 1} at {J[j] * 1e3:.1f} mm (limits "
                                f"{model.q_min[j] * 1e3:g} … {model.q_max[j] * 1e3:g} mm)")
    return float(over[j]), (f"joint {j + 1} at {np.degrees(J[j]):.2f}° (limits "
                            f"{np.degrees(model.q_min[j]):g}° … {np.degrees(model.q_max[j]):g}°)")


def _unreachable_numeric(
    model: RobotModel, Tb: FloatArray, lead: tuple[int, ...], q: FloatArray,
    codes: NDArray[np.uint8], resid: FloatArray,
) -> UnreachableError:
    """The error for the first unsolved target of an arm without a closed form."""
    bad = codes != _k.CODE_OK
    first = int(np.flatnonzero(bad)[0])
    if codes[first] == CODE_NOT_CONVERGED:
        why = (f"damped least squares did not converge from the seed and "
               f"{N_STARTS} spread starts (best position residual "
               f"{resid[first] * 1e3:.3g} mm): out of reach, or reachable only far from "
               "every start")
    else:
        why = f"reachable only outside the joint limits: {_limit_text(model, q[first])[1]}"
    more = int(bad.sum()) - 1
    tail = f" ({more} more of the {bad.size} targets fail too)" if more else ""
    return UnreachableError(f"{_where(model, Tb, lead, first)} has no solution: {why}{tail}; "
                            "move the target, give a seed nearer to it, or check the tool frame")


def _unreachable(
    model: RobotModel, Tb: FloatArray, lead: tuple[int, ...], bad: NDArray[np.bool_],
    q: FloatArray, code: NDArray[np.uint8], resid: FloatArray, allowed: NDArray[np.bool_],
    flags: tuple[str | None, str | None, str | None],
) -> UnreachableError:
    """The error for the first target of ``bad``: where it is and why it fails."""
    first = int(np.flatnonzero(bad)[0])
    sel = [f"{n}={v}" for n, v in zip(("shoulder", "elbow", "wrist"), flags, strict=True) if v]
    sel_txt = f" with {', '.join(sel)}" if sel else ""
    codes = code[first]
    branches = np.flatnonzero(allowed)
    lim = [b for b in branches if _k.CODE_LIMIT <= codes[b] < CODE_NOT_CONVERGED]
    if lim:
        texts = [_limit_text(model, q[first, b]) for b in lim]  # at most 8 branches
        i = int(np.argmin([t[0] for t in texts]))
        why = (f"reachable only outside the joint limits: the nearest branch, "
               f"{BRANCHES[lim[i]]}, needs {texts[i][1]}")
        if len(lim) > 1:
            why += f"; {len(lim) - 1} other branch(es) also violate a joint limit"
    elif any(codes[b] == CODE_NOT_CONVERGED for b in branches):
        b = next(b for b in branches if codes[b] == CODE_NOT_CONVERGED)
        why = (f"the numerical solver did not converge on branch {BRANCHES[b]} "
               f"(residual {resid[first, b] * 1e3:.3g} mm) nor from the seed and "
               f"{N_STARTS} spread starts")
    elif any(codes[b] == _k.CODE_WRIST for b in branches):
        why = "out of reach: the wrist cannot attain this orientation at this position"
    elif any(codes[b] == _k.CODE_ELBOW for b in branches):
        why = ("out of reach: the wrist point is farther from (or closer to) the shoulder "
               "than the arm can stretch (or fold)")
    else:
        why = ("out of reach: the wrist point lies where the shoulder offset cannot "
               "bring it (too close to axis 1)")
    more = int(bad.sum()) - 1
    tail = f" ({more} more of the {bad.size} targets fail too)" if more else ""
    return UnreachableError(
        f"{_where(model, Tb, lead, first)} has no solution{sel_txt}: {why}{tail}; move the "
        "target or check the tool frame"
    )
