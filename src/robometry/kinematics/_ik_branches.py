"""Branches of a calibrated arm, and the branch solutions its fast polish misses.

A calibrated model is solved on its structural projection (:mod:`robometry.kinematics.ik`)
and each of the 8 closed-form branches is polished on the true model. That fails for a
few branches (≈ 0.1 % of the UR5's targets): where the target lies near a *fold* —
elbow stretched or folded, wrist point near the shoulder's singular surface, a
near-singular wrist — the projection's start sits on the projection's fold, at which
the true model's Jacobian is nearly singular too, and the true model's two solutions
lie on either side of *its own* fold, a little away. Newton then stalls, or both
branches of the fold converge to the same solution.

**What a branch is.** The branch of a configuration q of the calibrated model is its
*posture cell*: the branch of the projection's closed form through q (the one that
returns q for the target ``FK_projection(q)``). The projection's Jacobian determinant
has one sign per branch (κ_b, alternating across every fold: shoulder, elbow and
wrist partners have opposite signs), and the calibrated model's two solutions near a
fold lie on either side of the calibrated model's singular surface (det J = 0), a
shifted copy of the projection's. So where a calibrated solution's det J has the sign
of its cell, that cell is its branch; where it has the other sign, the solution lies
between the two singular surfaces and belongs to the neighbouring branch across the
nearest fold — the one connected to it without crossing the calibrated model's own
singular surface, i.e. the branch it continues as the parameters move from the
projection's to the calibrated ones.

**The fold solver** (Lyapunov–Schmidt reduction). At a start q₀ near a fold, with the
singular value decomposition J = Σ σ_i u_i v_iᵀ of the true model's Jacobian: a step
along the well-conditioned directions, ``q₁ = q₀ + Σ_{i<6} v_i (u_i · e) / σ_i`` (e the
pose error), then the scalar equation left along the near-null direction v₆,
``φ(s) = u₆ · e(q₁ + s v₆) = 0``, fitted by a quadratic through s = −h, 0, h: its real
roots are the starts of the fold's two solutions (no real root: the target lies
beyond this fold on the true model, to second order — out of reach of the branch
pair). From a solution already found (two branches that converged to one) the same
construction gives the other root: the mirror image through the fold. Both roots are
finished by damped least squares on the true model.

Everything here is NumPy (plus the compiled damped least squares), for the rare
branches the compiled polish leaves unsolved.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from robometry.errors import KinematicsError
from robometry.kinematics import _ik_kernels as _k
from robometry.kinematics import _ik_numeric as _n
from robometry.kinematics.dls import dls_flat, fold_into_limits
from robometry.kinematics.fk import fk
from robometry.kinematics.jacobian import geometric_jacobian
from robometry.robot.description import RobotDescription as RobotModel
from robometry.spatial import FloatArray, rotvec_from_rot

CODE_DUPLICATE = 21
"""Status code of a branch whose solution is another branch's (two starts converged to
one solution, and no second solution was found across the fold)."""

ProjectionSolver = Callable[[FloatArray], FloatArray]
"""Targets (M, 4, 4) → the projection's 8 closed-form branches (M, 8, 6), no limits."""

FOLD_MASKS = (6, 2, 1)
"""Partner of branch b across the shoulder, elbow and wrist fold: b ^ mask (the
shoulder's partner has the other elbow sign too: t3's sign follows the shoulder's)."""

SAME = 1e-8  # [rad] two solutions closer than this (every joint, mod 2π) are one
_FOLD_H = 0.02  # [rad] half-spacing of the quadratic fit of the fold equation
_FOLD_ITER = 50  # damped least squares iterations from a fold or valley start
_SPREAD_ITER = 30  # from a spread start (those that converge take up to ~25)
_TOL = 1e-12  # [m, rad] as the polish
_FOLD_RESID = 1e-3  # [m] see complete()

_KAPPA: weakref.WeakKeyDictionary[RobotModel, FloatArray] = weakref.WeakKeyDictionary()


def wrap(x: FloatArray) -> FloatArray:
    """Angle differences x [rad] wrapped into [−π, π) (the IK's one formula for it:
    its comparisons and mirror starts depend on its rounding)."""
    return np.asarray(x - 2.0 * np.pi * np.floor(x / (2.0 * np.pi) + 0.5))


def pose_error(model: RobotModel, Tb: FloatArray, q: FloatArray) -> FloatArray:
    """Pose error (..., 6) of the measuring point at joints q (..., 6) against targets
    Tb (..., 4, 4): position [m] and rotation vector [rad], target − current, in the
    base frame (the convention of the geometric Jacobian)."""
    Tq = fk(model, q)
    rot = rotvec_from_rot(Tb[..., :3, :3] @ np.swapaxes(Tq[..., :3, :3], -1, -2))
    return np.concatenate([Tb[..., :3, 3] - Tq[..., :3, 3], rot], axis=-1)


def det_signs(proj: RobotModel, solve: ProjectionSolver) -> FloatArray:
    """κ (8,): the sign of the projection's Jacobian determinant on each branch
    (constant within a branch: det J vanishes only on the folds between branches),
    measured on the branches of a few generic poses, cached per projection model. A
    branch no such pose reaches takes the sign from the alternation across the folds:
    κ changes with the elbow and with the wrist sign (the shoulder's partner, b ^ 6,
    has the other elbow sign too)."""
    cached = _KAPPA.get(proj)
    if cached is not None:
        return cached
    mid = 0.5 * (proj.q_min + proj.q_max)
    parity = np.array([(-1.0) ** (((b >> 1) & 1) + (b & 1)) for b in range(8)])
    kappa = np.zeros(8)
    for shift in (0.3, -0.4, 0.5, -0.6, 0.7, -0.2, 0.9):
        qg = wrap(mid + shift * np.array([1.0, 0.7, -0.9, 1.3, 1.1, -0.8]))
        qb = solve(fk(proj, qg)[None])[0]
        fine = np.isfinite(qb).all(axis=1) & (kappa == 0.0)
        if fine.any():
            det = np.linalg.det(geometric_jacobian(proj, qb[fine]))
            kappa[np.flatnonzero(fine)[np.abs(det) > 1e-6]] = np.sign(det[np.abs(det) > 1e-6])
        if (kappa != 0.0).all():
            break
    known = np.flatnonzero(kappa != 0.0)
    if known.size == 0:
        raise KinematicsError(f"{proj.name}: no generic pose found for the branch signs "
                              "of its closed-form IK")
    kappa = np.where(kappa != 0.0, kappa, kappa[known[0]] * parity[known[0]] * parity)
    _KAPPA[proj] = kappa
    return kappa


def branch_of(
    model: RobotModel, proj: RobotModel, solve: ProjectionSolver, q: FloatArray
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Branch of calibrated solutions q (M, 6) (see the module's docstring): (cell,
    across) — ``cell`` the projection's branch through q, ``across`` (M,) the branch
    q belongs to: ``cell``, or where det J of the true model has the other sign than
    the cell's, the cell's partner across its nearest fold (nearest: the partner's
    solution of ``FK_projection(q)`` closest to q in joint space)."""
    kappa = det_signs(proj, solve)
    qc = solve(fk(proj, q))  # (M, 8, 6)
    gap = np.abs(wrap(qc - q[:, None, :])).max(axis=-1)
    gap = np.where(np.isfinite(gap), gap, np.inf)
    cell = np.argmin(gap, axis=1)
    sign = np.sign(np.linalg.det(geometric_jacobian(model, q)))
    across = cell.copy()
    other = sign != kappa[cell]
    if other.any():
        rows = np.flatnonzero(other)
        partners = cell[rows, None] ^ np.array(FOLD_MASKS)
        pgap = np.linalg.norm(wrap(qc[rows[:, None], partners] - q[rows, None, :]), axis=-1)
        pgap = np.where(np.isfinite(pgap), pgap, np.inf)
        across[rows] = partners[np.arange(rows.size), np.argmin(pgap, axis=1)]
    return cell, across


def fold_starts(model: RobotModel, Tb: FloatArray, q0: FloatArray) -> tuple[FloatArray,
                                                                             NDArray[np.bool_]]:
    """The two starts (M, 2, 6) of the solutions at the fold nearest to q0 (M, 6) for
    targets Tb (M, 4, 4), and whether they are real (M,) (see the module's docstring)."""
    J = geometric_jacobian(model, q0)
    U, S, Vt = np.linalg.svd(J)
    e0 = pose_error(model, Tb, q0)
    coef = np.einsum("mai,ma->mi", U[:, :, :5], e0) / np.maximum(S[:, :5], 1e-300)
    q1 = q0 + np.einsum("mi,mij->mj", coef, Vt[:, :5, :])
    u, v = U[:, :, 5], Vt[:, 5, :]
    h = _FOLD_H
    phi = [np.einsum("ma,ma->m", u, pose_error(model, Tb, q1 + s * v)) for s in (-h, 0.0, h)]
    c0, c1, c2 = phi[1], (phi[2] - phi[0]) / (2 * h), (phi[2] + phi[0] - 2 * phi[1]) / (2 * h * h)
    disc = c1 * c1 - 4.0 * c2 * c0
    real = disc >= 0.0
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.stack([(-c1 - root) / (2 * c2), (-c1 + root) / (2 * c2)], axis=1)
    linear = np.abs(c2) * h < 1e-9 * np.maximum(np.abs(c1), 1e-300)
    s = np.where(linear[:, None], (-c0 / np.where(c1 == 0.0, 1.0, c1))[:, None], s)
    real = (real | linear) & np.isfinite(s).all(axis=1)
    return q1[:, None, :] + s[..., None] * v[:, None, :], real


_SPREAD = (0.3, 1.0)  # [rad] steps along the near-null directions


def spread_starts(model: RobotModel, q0: FloatArray) -> FloatArray:
    """Starts (M, 8, 6) around q0 (M, 6): ± each step of :data:`_SPREAD` along the two
    right singular vectors of the true model's Jacobian with the smallest singular
    values (the directions along which a start near a singularity is least sure)."""
    _, _, Vt = np.linalg.svd(geometric_jacobian(model, q0))
    steps = np.concatenate([np.array(_SPREAD), -np.array(_SPREAD)])
    dirs = Vt[:, 4:, :]  # (M, 2, 6)
    out = q0[:, None, None, :] + steps[None, None, :, None] * dirs[:, :, None, :]
    return np.asarray(out.reshape(q0.shape[0], -1, 6))


WRIST_SINGULAR = 0.02  # |sin t5| of a start below which the wrist's valley is walked
_VALLEY_STEP = 0.1  # [rad] step of the walk along the near-singular self-motion
_VALLEY_STEPS = 32  # steps each way: ±3.2 rad, the whole self-motion of a wrist joint


def valley_starts(model: RobotModel, Tb: FloatArray, q0: FloatArray) -> FloatArray:
    """Starts (M, 2·S, 6) for targets Tb (M, 4, 4) whose start q0 (M, 6) lies at a
    singularity with a self-motion (a UR wrist with axis 6 parallel to 2, 3, 4; a
    spherical wrist with axes 4 and 6 aligned): there the projection fixes the free
    angle arbitrarily, and the true model's solution lies up to π away along a valley
    of near-solutions. Walk the valley both ways — a step along the near-null
    direction v₆ (kept continuous), then a correction along the other five (as in
    :func:`fold_starts`) — and start where the reduced error φ = u₆ · e changes sign
    between two steps (at the linear interpolation). Where it never does, NaN rows."""
    M = q0.shape[0]
    S = _VALLEY_STEPS
    out = np.full((2 * M, S, 6), np.nan)
    T2 = np.concatenate([Tb, Tb])
    way = np.repeat([1.0, -1.0], M)[:, None] * _VALLEY_STEP
    q = np.concatenate([q0, q0])
    v_prev = u_prev = phi_prev = q_prev = None
    for step in range(S + 1):
        U, Sv, Vt = np.linalg.svd(geometric_jacobian(model, q))
        e = pose_error(model, T2, q)
        u, v = U[:, :, 5], Vt[:, 5, :]
        if v_prev is not None and u_prev is not None:
            v = v * np.where(np.einsum("mj,mj->m", v, v_prev) < 0.0, -1.0, 1.0)[:, None]
            u = u * np.where(np.einsum("ma,ma->m", u, u_prev) < 0.0, -1.0, 1.0)[:, None]
        coef = np.einsum("mai,ma->mi", U[:, :, :5], e) / np.maximum(Sv[:, :5], 1e-300)
        q = q + np.einsum("mi,mij->mj", coef, Vt[:, :5, :])
        phi = np.einsum("ma,ma->m", u, e)  # unchanged by the correction to first order
        if phi_prev is not None and q_prev is not None:
            cross = np.sign(phi) != np.sign(phi_prev)
            w = phi_prev / np.where(cross, phi_prev - phi, 1.0)
            out[cross, step - 1] = q_prev[cross] + w[cross, None] * (q - q_prev)[cross]
        phi_prev, q_prev, v_prev, u_prev = phi, q.copy(), v, u
        q = q + way * v
    return np.concatenate([out[:M], out[M:]], axis=1)


def _beyond_limits(q: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """(M,): how far [rad] the nearest whole-turn representation of joints q (M, 6)
    lies beyond [lo, hi], the largest over the joints (0 within the limits)."""
    two_pi = 2.0 * np.pi
    width = hi - lo
    with np.errstate(invalid="ignore"):
        r = np.mod(q - lo, two_pi)
        out = np.where((width >= two_pi) | (r <= width), 0.0,
                       np.minimum(r - width, two_pi - r))
    return np.asarray(np.nan_to_num(out, nan=0.0).max(axis=1))


_PAIR_A, _PAIR_B = np.triu_indices(8, 1)  # the 28 pairs of branches a < b
_DUPLICATE_ROWS = 1024  # targets compared at a time


def _duplicates(q: FloatArray, ok: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(N, 8): solved branches whose solution an earlier branch of the target holds
    (every joint within :data:`SAME`, mod 2π); the first joint finds the candidate
    targets. All 28 pairs at once, and only those of two solved branches: a few array
    operations whatever the batch (a single target's search costs microseconds, not a
    loop over the pairs)."""
    dup = np.zeros(ok.shape, dtype=bool)  # C order: written through its flat view
    flat = q.reshape(-1, q.shape[-1])  # branch (row, a) is flat[8 · row + a]
    with np.errstate(invalid="ignore"):
        for c in range(0, q.shape[0], _DUPLICATE_ROWS):  # the temporaries stay in cache
            t1 = np.ascontiguousarray(q[c:c + _DUPLICATE_ROWS, :, 0].T)  # (8, rows)
            okT = np.ascontiguousarray(ok[c:c + _DUPLICATE_ROWS].T)
            d1 = np.abs(t1[_PAIR_A] - t1[_PAIR_B])  # (28, rows)
            close = ((d1 < SAME) | (np.abs(d1 - 2.0 * np.pi) < SAME)).any(axis=0)
            if not close.any():  # no candidate target (the usual after a polish)
                continue
            pairs, rows = np.nonzero(close & okT[_PAIR_A] & okT[_PAIR_B])
            a, b = 8 * (c + rows) + _PAIR_A[pairs], 8 * (c + rows) + _PAIR_B[pairs]
            same = np.abs(wrap(flat[a] - flat[b])).max(axis=-1) < SAME
            dup.reshape(-1)[b[same]] = True
    return dup


def complete(
    model: RobotModel, proj: RobotModel, solve: ProjectionSolver, Tb: FloatArray,
    ref: FloatArray, q: FloatArray, code: NDArray[np.uint8], resid: FloatArray,
    starts: FloatArray, start_code: NDArray[np.uint8], lo: FloatArray, hi: FloatArray,
    theta5: float, deviation: float, nan_bad: bool,
) -> None:
    """Find the branches the fast polish missed, in place on q (N, 8, 6), code (N, 8)
    and resid (N, 8) [m]: branches that had a start (``start_code`` 0, or clipped and
    stopped within :data:`_FOLD_RESID` of the target) but did not converge, and
    branches that converged to another branch's solution. First the fold roots
    (:func:`fold_starts`) from their starts, from the shared solutions and from solved
    fold partners, and the wrist valley (:func:`valley_starts`, a start with
    |sin(q5 + ``theta5``)| below :data:`WRIST_SINGULAR`); then, for unclipped
    starts (or targets with no branch at all) still unsolved, starts spread along the
    near-null directions (:func:`spread_starts`). Each is finished by damped least
    squares; every distinct new solution goes to its branch (:func:`branch_of`) where
    that branch is free. A branch still sharing another's solution gets
    :data:`CODE_DUPLICATE`. Folding toward ``ref`` (N or 1, 6) into [lo, hi] as the
    polish."""
    ok = code == _k.CODE_OK
    bad = ((code > _k.CODE_OK) & (code < _k.CODE_LIMIT)) | (code == _n.CODE_NOT_CONVERGED)
    failed = bad & ((start_code == _k.CODE_OK)
                    | ((start_code >= _k.CODE_CLIPPED) & (resid <= _FOLD_RESID)))
    # a start at a singular wrist, refused as beyond the limits: its free angle was
    # arbitrary (t4 moves by about deviation / |sin t5| between projection and model),
    # the true model's solution may lie within them where the start is not farther
    # beyond than that (``deviation`` [m, rad], the model's distance from the pattern,
    # with a factor 10)
    limit = np.flatnonzero(((code >= _k.CODE_LIMIT) & (code < _n.CODE_NOT_CONVERGED)
                            & (start_code == _k.CODE_OK)).ravel())
    if limit.size:  # (a few array operations saved on every small batch without one)
        t5 = starts.reshape(-1, 6)[limit, 4] + theta5
        r5 = np.abs(t5 - np.pi * np.rint(t5 / np.pi))  # |sin t5| = sin r5 (cheaper than sin)
        near = r5 < math.asin(WRIST_SINGULAR)
        limit, sin5 = limit[near], np.sin(r5[near])
        excess = _beyond_limits(starts.reshape(-1, 6)[limit], lo, hi)
        failed.ravel()[limit[sin5 * excess <= 10.0 * deviation]] = True
    dup = _duplicates(q, ok)
    rows_f, br_f = np.nonzero(failed)
    rows_d, br_d = np.nonzero(dup)
    if rows_f.size + rows_d.size == 0:
        return
    # a fold pair's branches share their start: one fold analysis per distinct start
    keys = np.concatenate([rows_f[:, None], starts[rows_f, br_f]], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)
    # the mirror image of a solved branch whose partner across a fold failed: from the
    # same fold start, or from an unclipped start
    sub = np.unique(rows_f)
    mirror = np.zeros((sub.size, 8), dtype=bool)
    sc, fl = start_code[sub], failed[sub]
    for m, level in zip(FOLD_MASKS, (_k.CODE_SHOULDER, _k.CODE_ELBOW, _k.CODE_WRIST),
                        strict=True):
        partner = np.arange(8) ^ m
        pair = (sc == _k.CODE_CLIPPED + level) & (sc[:, partner] == sc)
        mirror |= ok[sub] & fl[:, partner] & (pair | (sc[:, partner] == _k.CODE_OK))
    mirror &= ~dup[sub]
    rows_m, br_m = np.nonzero(mirror)
    rows_m = sub[rows_m]
    rows = np.concatenate([rows_f[first], rows_d, rows_m])
    q0 = np.concatenate([starts[rows_f[first], br_f[first]], q[rows_d, br_d], q[rows_m, br_m]])
    fs, real = fold_starts(model, Tb[rows], q0)
    shared = rows_d, br_d
    fs_rows, fs_q = np.repeat(rows, 2)[real.repeat(2)], fs[real].reshape(-1, 6)
    _place(model, proj, solve, Tb, ref, q, code, resid, ok, dup, fs_rows, fs_q, shared, lo,
           hi, nan_bad)
    none = np.empty(0, dtype=np.intp)
    # what is left at an unclipped start (a second singularity: wrist and elbow, or
    # the other angles of a singular shoulder fixed arbitrarily), or of a target with
    # no branch at all: starts spread along the two least well-conditioned directions
    hard = failed & ~ok & ((start_code == _k.CODE_OK) | ~ok.any(axis=1)[:, None])
    rows_h, br_h = np.nonzero(hard)
    if rows_h.size:
        sp = spread_starts(model, starts[rows_h, br_h])
        _place(model, proj, solve, Tb, ref, q, code, resid, ok, np.zeros_like(ok),
               np.repeat(rows_h, sp.shape[1]), sp.reshape(-1, 6), (none, none), lo, hi,
               nan_bad, _SPREAD_ITER)
    # and what is still left at a singular wrist: the walk along its valley
    # (not for starts refused by the limits: rounds 1 and 2 cover those)
    rows_w, br_w = np.nonzero(failed & ~ok & ((code < _k.CODE_LIMIT)
                                              | (code >= _n.CODE_NOT_CONVERGED)))
    wrist = np.abs(np.sin(starts[rows_w, br_w, 4] + theta5)) < WRIST_SINGULAR
    if wrist.any():
        rows_w, br_w = rows_w[wrist], br_w[wrist]
        sv = valley_starts(model, Tb[rows_w], starts[rows_w, br_w])
        found = np.isfinite(sv).all(axis=-1)
        if found.any():
            _place(model, proj, solve, Tb, ref, q, code, resid, ok, np.zeros_like(ok),
                   np.repeat(rows_w, sv.shape[1])[found.ravel()], sv[found], (none, none),
                   lo, hi, nan_bad)


def _place(
    model: RobotModel, proj: RobotModel, solve: ProjectionSolver, Tb: FloatArray,
    ref: FloatArray, q: FloatArray, code: NDArray[np.uint8], resid: FloatArray,
    ok: NDArray[np.bool_], dup: NDArray[np.bool_], rows: NDArray[np.intp], s: FloatArray,
    shared: tuple[NDArray[np.intp], NDArray[np.intp]], lo: FloatArray, hi: FloatArray,
    nan_bad: bool, max_iter: int = _FOLD_ITER,
) -> None:
    """Damped least squares (``max_iter``) from starts s (M, 6) of targets rows (M,); the converged
    solutions within the limits that the targets do not hold yet, and the ``shared``
    (rows, branches) ones, go to their branches (:func:`_assign`); ``ok`` updated."""
    rows_d, br_d = shared
    qs, conv, _, res = dls_flat(model, np.ascontiguousarray(Tb[rows]),
                                np.ascontiguousarray(s), _TOL, _TOL, max_iter)
    refs = ref[rows] if ref.shape[0] > 1 else np.broadcast_to(ref, qs.shape)
    qf, codes = fold_into_limits(qs, refs, lo, hi)
    keep = conv & (codes == _k.CODE_OK)
    held = ok & ~dup
    held[dup.any(axis=1)] = False  # a pair's targets: every solution is re-placed
    same = (np.abs(wrap(q[rows] - qf[:, None, :])).max(axis=-1) < SAME) & held[rows]
    keep &= ~same.any(axis=1)
    pool_rows = np.concatenate([rows[keep], rows_d])
    if pool_rows.size == 0:
        return
    pool_q = np.concatenate([qf[keep], q[rows_d, br_d]])
    pool_res = np.concatenate([res[keep, 0], resid[rows_d, br_d]])
    _, across = branch_of(model, proj, solve, pool_q)
    _assign(q, code, resid, ok, dup, pool_rows, pool_q, pool_res, across, np.unique(rows_d),
            int(keep.sum()), nan_bad)
    ok[:] = code == _k.CODE_OK


def _assign(
    q: FloatArray, code: NDArray[np.uint8], resid: FloatArray, ok: NDArray[np.bool_],
    dup: NDArray[np.bool_], rows: NDArray[np.intp], qp: FloatArray, res: FloatArray,
    across: NDArray[np.intp], shared: NDArray[np.intp], n_new: int, nan_bad: bool,
) -> None:
    """Place the pool — solutions qp[i] of targets rows[i], each of branch across[i], the
    first ``n_new`` new, the others shared by two branches —
    into the free branches: those not solved by the fast path, and both branches of a
    pair that converged to one solution (their shared solution is in the pool). A
    solution goes to its own branch if free and if the target does not hold it yet;
    a shared one that cannot goes back to the first branch of its pair. A branch of
    such a pair left without a solution of its own gets :data:`CODE_DUPLICATE`."""
    free = ~ok | dup
    for k in np.unique(np.concatenate([rows, shared])):
        mine = np.flatnonzero(rows == k)
        pair = np.flatnonzero(ok[k] & (dup[k] | _partner_of_dup(q[k], ok[k], dup[k])))
        slots_free = free[k].copy()
        slots_free[pair] = True
        held = [q[k, b] for b in range(8) if not slots_free[b]]
        placed: dict[int, tuple[FloatArray, float]] = {}
        order = sorted(mine, key=lambda i: (i < n_new, i))  # the shared solutions first
        for i in order:
            b = int(across[i])
            if any(np.abs(wrap(h - qp[i])).max() < SAME for h in held):
                continue
            if slots_free[b] and b not in placed:
                placed[b] = (qp[i], float(res[i]))
                held.append(qp[i])
        for bp in pair:
            b = int(bp)
            if b not in placed and not dup[k, b] and not any(
                    np.abs(wrap(h - q[k, b])).max() < SAME for h in held):
                placed[b] = (q[k, b].copy(), float(resid[k, b]))  # back where it was
                held.append(q[k, b])
        for bp in pair:
            b = int(bp)
            if b not in placed:
                code[k, b] = CODE_DUPLICATE
                if nan_bad:
                    q[k, b] = np.nan
        for b, (qb, rb) in placed.items():
            q[k, b], code[k, b], resid[k, b] = qb, _k.CODE_OK, rb


def _partner_of_dup(qk: FloatArray, okk: NDArray[np.bool_], dupk: NDArray[np.bool_]
                    ) -> NDArray[np.bool_]:
    """The branches (8,) whose solution a duplicate branch of the same target shares."""
    out = np.zeros(8, dtype=bool)
    for b in np.flatnonzero(dupk):
        out |= okk & (np.abs(wrap(qk - qk[b])).max(axis=-1) < SAME)
    return out
