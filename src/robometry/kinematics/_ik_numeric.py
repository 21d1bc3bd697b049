"""Numba kernels for numerical inverse kinematics (float64, metres, radians).

* :func:`dls` — damped least squares (Levenberg–Marquardt) per target, for any
  number of joints, revolute or prismatic; for more than six joints each step also
  pulls toward a reference configuration within the null space of the Jacobian, so
  that the redundancy is resolved toward it (the seed).
* :func:`polish` — fused over the closed-form branches of
  :mod:`robometry.kinematics._ik_kernels`: it refines the branches solved on a
  model's structural projection on the true (calibrated) model — by plain Newton
  (a direct 6 × 6 solve per step, two steps from such a start), by the damped
  iteration where Newton gives up — then folds them into the joint limits and writes
  their status codes.

Both evaluate FK and the geometric Jacobian in one pass of the ``_step`` chain; the
damped iteration solves its normal equations by Cholesky. The solves are compiled once and
called (inlined twice they lengthened the first run's compilation); the chain and the
pose error are inlined (calling them cost 40 % of the polish's speed).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robometry.kinematics._ik_kernels import (
    _FM,
    CODE_CLIPPED,
    CODE_LIMIT,
    CODE_OK,
    _atan2,
    _fold,
)
from robometry.kinematics._kernels import _joint, _start

CODE_NOT_CONVERGED = 20
"""Status code of a branch whose polishing on the true model did not converge."""
_NULL_STEP_TOL = 1e-10  # [rad, m] a redundant arm has settled when its step is this small
_NEWTON_STEPS = 3  # the polish's Newton path: 2 steps from a calibrated model's projection


@njit(inline="always", fastmath=_FM)
def _pose_error(Tt, T, tool):  # type: ignore[no-untyped-def]
    """Position [m] and rotation-vector [rad] error (target − current) in the base frame,
    and the measuring-point position, for the chain end T (12-tuple) and the tool."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = T
    tx, ty, tz = tool[0, 3], tool[1, 3], tool[2, 3]
    ex = r00 * tx + r01 * ty + r02 * tz + px
    ey = r10 * tx + r11 * ty + r12 * tz + py
    ez = r20 * tx + r21 * ty + r22 * tz + pz
    # R = R_T · R_tool; E = R_target · Rᵀ
    q00 = r00 * tool[0, 0] + r01 * tool[1, 0] + r02 * tool[2, 0]
    q01 = r00 * tool[0, 1] + r01 * tool[1, 1] + r02 * tool[2, 1]
    q02 = r00 * tool[0, 2] + r01 * tool[1, 2] + r02 * tool[2, 2]
    q10 = r10 * tool[0, 0] + r11 * tool[1, 0] + r12 * tool[2, 0]
    q11 = r10 * tool[0, 1] + r11 * tool[1, 1] + r12 * tool[2, 1]
    q12 = r10 * tool[0, 2] + r11 * tool[1, 2] + r12 * tool[2, 2]
    q20 = r20 * tool[0, 0] + r21 * tool[1, 0] + r22 * tool[2, 0]
    q21 = r20 * tool[0, 1] + r21 * tool[1, 1] + r22 * tool[2, 1]
    q22 = r20 * tool[0, 2] + r21 * tool[1, 2] + r22 * tool[2, 2]
    e00 = Tt[0, 0] * q00 + Tt[0, 1] * q01 + Tt[0, 2] * q02
    e11 = Tt[1, 0] * q10 + Tt[1, 1] * q11 + Tt[1, 2] * q12
    e22 = Tt[2, 0] * q20 + Tt[2, 1] * q21 + Tt[2, 2] * q22
    e01 = Tt[0, 0] * q10 + Tt[0, 1] * q11 + Tt[0, 2] * q12
    e10 = Tt[1, 0] * q00 + Tt[1, 1] * q01 + Tt[1, 2] * q02
    e02 = Tt[0, 0] * q20 + Tt[0, 1] * q21 + Tt[0, 2] * q22
    e20 = Tt[2, 0] * q00 + Tt[2, 1] * q01 + Tt[2, 2] * q02
    e12 = Tt[1, 0] * q20 + Tt[1, 1] * q21 + Tt[1, 2] * q22
    e21 = Tt[2, 0] * q10 + Tt[2, 1] * q11 + Tt[2, 2] * q12
    wx = 0.5 * (e21 - e12)
    wy = 0.5 * (e02 - e20)
    wz = 0.5 * (e10 - e01)
    ss = wx * wx + wy * wy + wz * wz
    c = 0.5 * (e00 + e11 + e22 - 1.0)
    if c > 0.0 and ss < 1e-8:  # small angle: θ/sin θ = 1 + s²/6 + O(s⁴) (< 1e-17 here)
        scale = 1.0 + ss * (1.0 / 6.0)
        return (Tt[0, 3] - ex, Tt[1, 3] - ey, Tt[2, 3] - ez,
                wx * scale, wy * scale, wz * scale, ex, ey, ez)
    s = math.sqrt(ss)
    if c < 0.0 and s < 1e-6:  # about π: the axis from the symmetric part (E + I) / 2
        b0, b1, b2 = e00 + 1.0, e11 + 1.0, e22 + 1.0
        if b0 >= b1 and b0 >= b2:
            wx, wy, wz = b0, 0.5 * (e01 + e10), 0.5 * (e02 + e20)
        elif b1 >= b2:
            wx, wy, wz = 0.5 * (e01 + e10), b1, 0.5 * (e12 + e21)
        else:
            wx, wy, wz = 0.5 * (e02 + e20), 0.5 * (e12 + e21), b2
        scale = _atan2(s, c) / math.sqrt(wx * wx + wy * wy + wz * wz)
    else:
        scale = _atan2(s, c) / s if s > 1e-300 else 1.0
    return (Tt[0, 3] - ex, Tt[1, 3] - ey, Tt[2, 3] - ez,
            wx * scale, wy * scale, wz * scale, ex, ey, ez)


@njit(inline="always", fastmath=_FM)
def _chain(q, off, M, pA, slide, base, zo):  # type: ignore[no-untyped-def]
    """The chain end (12-tuple) for joints q; axis and origin of every joint's MDH frame
    into zo (n, 6). A prismatic joint (``slide``) keeps θ = off and moves along its
    axis, the frame's z axis."""
    T = _start(base)
    for j in range(q.shape[0]):
        T = _joint(T, q[j], off[j], M[j], pA[j], slide[j])
        zo[j, 0], zo[j, 1], zo[j, 2] = T[2], T[5], T[8]
        zo[j, 3], zo[j, 4], zo[j, 5] = T[9], T[10], T[11]
    return T


@njit(cache=True, nogil=True, fastmath=_FM)
def _cholesky_solve(A, g, m):  # type: ignore[no-untyped-def]
    """Solve A x = g in place (x into g) for the symmetric positive m × m lower
    triangle of A, which is overwritten by its Cholesky factor."""
    for a in range(m):
        for b in range(a + 1):
            acc = A[a, b]
            for i in range(b):
                acc -= A[a, i] * A[b, i]
            if a == b:
                A[a, a] = math.sqrt(max(acc, 1e-300))
            else:
                A[a, b] = acc / A[b, b]
    for a in range(m):
        acc = g[a]
        for i in range(a):
            acc -= A[a, i] * g[i]
        g[a] = acc / A[a, a]
    for a in range(m - 1, -1, -1):
        acc = g[a]
        for i in range(a + 1, m):
            acc -= A[i, a] * g[i]
        g[a] = acc / A[a, a]


@njit(cache=True, nogil=True, fastmath=_FM)
def _pull_step(Jb, eb, ref, qb, q, mu, damp, A, g, z):  # type: ignore[no-untyped-def]
    """q = qb + μ z + Jᵀ (J Jᵀ + damp I)⁻¹ (e − μ J z), z = ref − qb (see :func:`_lm`);
    returns the step's norm."""
    n = qb.shape[0]
    for j in range(n):
        z[j] = mu * (ref[j] - qb[j])
    for a in range(6):
        acc = eb[a]
        for j in range(n):
            acc -= Jb[a, j] * z[j]
        g[a] = acc
        for b in range(a + 1):
            acc = 0.0
            for j in range(n):
                acc += Jb[a, j] * Jb[b, j]
            A[a, b] = acc
        A[a, a] += damp
    _cholesky_solve(A, g, 6)
    step = 0.0
    for j in range(n):
        acc = z[j]
        for a in range(6):
            acc += Jb[a, j] * g[a]
        q[j] = qb[j] + acc
        step += acc * acc
    return math.sqrt(step)


@njit(cache=True, nogil=True, fastmath=_FM)
def _lm(Tk, q, ref, pull, off, M, pA, slide, base, tool, tol_m, tol_rad,  # type: ignore[no-untyped-def]
        max_iter, zo, Jb, A, g, qb, eb, z):
    """Levenberg–Marquardt for one target Tk (4, 4): q (n,) holds the start and
    receives the best configuration; returns (converged, iterations, position
    residual [m], rotation residual [rad]).

    Step: (Jᵀ J + (E + λ) I) dq = Jᵀ e at the best point so far, E the squared error;
    a step that does not lower the error is rejected and λ raised. With ``pull`` (more
    joints than six) the step is dq = μ z + Jᵀ (J Jᵀ + (E + λ) I)⁻¹ (e − μ J z) with
    z = ref − q: the pose error is removed while the null-space part of z — the way
    toward ``ref`` along the self-motion — is taken too (μ halves on a rejected step).
    Stops when both residuals are within half their tolerance (a re-evaluation of FK,
    rounded differently, still finds them within it) and, with ``pull``, the step has
    become negligible; a pull not settled after half the iterations is dropped.
    Scratch: zo (n, 6), Jb (6, n), A (m, m), g (m,), qb (n,), eb (6,), z (n,) with
    m = max(n, 6).
    """
    n = q.shape[0]
    lam = 1e-9
    mu = 1.0
    best = np.inf
    it = 0
    conv = False
    for j in range(n):
        qb[j] = q[j]
    while True:
        T = _chain(q, off, M, pA, slide, base, zo)
        r = _pose_error(Tk, T, tool)
        err = 0.0
        for i in range(6):
            err += r[i] * r[i]
        ep = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        er = math.sqrt(r[3] * r[3] + r[4] * r[4] + r[5] * r[5])
        inside = ep <= 0.5 * tol_m and er <= 0.5 * tol_rad
        if err < best or (pull and inside):
            best = err
            for j in range(n):
                qb[j] = q[j]
            for i in range(6):
                eb[i] = r[i]
            _jacobian_into(Jb, zo, slide, r[6], r[7], r[8])
            lam = max(lam * 0.1, 1e-12)
            mu = min(2.0 * mu, 1.0)
            if inside and not pull:
                conv = True
                break
        else:
            lam = max(lam * 10.0, 1e-9)
            mu *= 0.5
        if it >= max_iter:
            break
        if pull and 2 * it >= max_iter:  # the pull has not settled: plain LM from here
            pull = False
            if inside:
                conv = True
                break
        it += 1
        damp = best + lam
        if pull:
            step = _pull_step(Jb, eb, ref, qb, q, mu, damp, A, g, z)
            if (math.sqrt(eb[0] * eb[0] + eb[1] * eb[1] + eb[2] * eb[2]) <= 0.5 * tol_m
                    and math.sqrt(eb[3] * eb[3] + eb[4] * eb[4] + eb[5] * eb[5]) <= 0.5 * tol_rad
                    and mu == 1.0 and step <= _NULL_STEP_TOL):
                conv = True
                break
            continue
        for a in range(n):
            acc = 0.0
            for i in range(6):
                acc += Jb[i, a] * eb[i]
            g[a] = acc
            for b in range(a + 1):
                acc = 0.0
                for i in range(6):
                    acc += Jb[i, a] * Jb[i, b]
                A[a, b] = acc
            A[a, a] += damp
        _cholesky_solve(A, g, n)
        for j in range(n):
            q[j] = qb[j] + g[j]
    for j in range(n):
        q[j] = qb[j]
    ep = math.sqrt(eb[0] * eb[0] + eb[1] * eb[1] + eb[2] * eb[2])
    er = math.sqrt(eb[3] * eb[3] + eb[4] * eb[4] + eb[5] * eb[5])
    return conv or (ep <= tol_m and er <= tol_rad), it, ep, er


@njit(inline="always", fastmath=_FM)
def _jacobian_into(A, zo, slide, ex, ey, ez):  # type: ignore[no-untyped-def]
    """Geometric Jacobian (6, n) at the point (ex, ey, ez) into A, from the joints' axes
    and origins zo (n, 6): [z × (p − o); z] per revolute joint, [z; 0] per prismatic."""
    for j in range(zo.shape[0]):
        zx, zy, zz = zo[j, 0], zo[j, 1], zo[j, 2]
        if slide[j]:
            A[0, j], A[1, j], A[2, j] = zx, zy, zz
            A[3, j] = A[4, j] = A[5, j] = 0.0
            continue
        dx, dy, dz = ex - zo[j, 3], ey - zo[j, 4], ez - zo[j, 5]
        A[0, j] = zy * dz - zz * dy
        A[1, j] = zz * dx - zx * dz
        A[2, j] = zx * dy - zy * dx
        A[3, j] = zx
        A[4, j] = zy
        A[5, j] = zz


@njit(cache=True, nogil=True, fastmath=_FM)
def _solve6(A, g):  # type: ignore[no-untyped-def]
    """Solve the square system A x = g (6 × 6) in place (x into g) by Gaussian
    elimination with partial pivoting; A is overwritten. Returns False where a pivot
    is below 1e-9 of the column's largest entry (A near singular: Newton's step would
    be unreliable there)."""
    for col in range(6):
        p = col
        big = abs(A[col, col])
        size = big
        for r in range(col + 1, 6):
            v = abs(A[r, col])
            if v > big:
                big, p = v, r
            size = max(size, v)
        if big <= 1e-9 * max(size, 1e-300) or big == 0.0:
            return False
        if p != col:
            for c in range(col, 6):
                A[col, c], A[p, c] = A[p, c], A[col, c]
            g[col], g[p] = g[p], g[col]
        inv = 1.0 / A[col, col]
        for r in range(col + 1, 6):
            f = A[r, col] * inv
            if f != 0.0:
                for c in range(col + 1, 6):
                    A[r, c] -= f * A[col, c]
                g[r] -= f * g[col]
    for r in range(5, -1, -1):
        acc = g[r]
        for c in range(r + 1, 6):
            acc -= A[r, c] * g[c]
        g[r] = acc / A[r, r]
    return True


@njit(inline="always", fastmath=_FM)
def _newton(Tk, q, off, M, pA, slide, base, tool, reach, tol, max_steps, zo, A, Jc, g):  # type: ignore[no-untyped-def]
    """Plain Newton for one target Tk (4, 4) of a 6-joint revolute arm from q (6,) (in
    place), each step the direct solution of J dq = e with the exact geometric Jacobian
    — the fast path of the polish, whose starts (a calibrated model's projection) lie
    within its quadratic range: 1e-4 → 1e-8 → 1e-16 in two steps. Returns (converged,
    position residual [m]); converged when both residuals are within ``tol``/2, as
    :func:`_lm`.

    The last step is accepted without evaluating the chain again when a bound on the
    residual it leaves is within ``tol``/2: Taylor's remainder of the position,
    ``|e − J dq| + ½ R S²`` with S = Σ|dq_j| and ``reach`` R ≥ every distance from a
    joint axis to the measuring point (the second derivatives ``z_i × (z_j × (p − o_j))``
    are at most that long), and of the rotation ``|e − J dq| + S² + |e_r| S`` (the
    change of the axes along the step, and the rotation vector's composition with the
    current error). Gives up (False) as soon as an error does not fall by 4×, a step
    exceeds 0.1 rad, or J is near singular: the caller then runs :func:`_lm`.
    Scratch: zo (6, 6), A and Jc (6, 6), g (6,)."""
    prev = np.inf
    it = 0
    half = 0.5 * tol
    while True:
        T = _chain(q, off, M, pA, slide, base, zo)
        r = _pose_error(Tk, T, tool)
        ep2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        er2 = r[3] * r[3] + r[4] * r[4] + r[5] * r[5]
        if ep2 <= half * half and er2 <= half * half:
            return True, math.sqrt(ep2)
        err = ep2 + er2
        if it >= max_steps or err > 0.0625 * prev:
            return False, math.sqrt(ep2)
        prev = err
        _jacobian_into(A, zo, slide, r[6], r[7], r[8])
        for a in range(6):
            g[a] = r[a]
            for b in range(6):
                Jc[a, b] = A[a, b]
        if not _solve6(A, g):
            return False, math.sqrt(ep2)
        S = 0.0
        for j in range(6):
            S += abs(g[j])
        if S > 0.1:
            return False, math.sqrt(ep2)
        for j in range(6):
            q[j] += g[j]
        if S <= 1e-6:  # bound the residual the step leaves (see above)
            rp = rr = 0.0
            for a in range(6):
                acc = r[a]
                for b in range(6):
                    acc -= Jc[a, b] * g[b]
                if a < 3:
                    rp += acc * acc
                else:
                    rr += acc * acc
            bound_p = math.sqrt(rp) + 0.5 * reach * S * S
            bound_r = math.sqrt(rr) + S * S + math.sqrt(er2) * S
            if bound_p <= half and bound_r <= half:
                return True, bound_p
        it += 1


@njit(inline="always")
def _scratch(n):  # type: ignore[no-untyped-def]
    m = max(n, 6)
    return (np.empty((n, 6)), np.empty((6, n)), np.empty((m, m)), np.empty(m), np.empty(n),
            np.empty(6), np.empty(n))


@njit(cache=True, nogil=True, fastmath=_FM)
def dls(Tt, q0, ref, off, M, pA, slide, base, tool, tol_m, tol_rad,  # type: ignore[no-untyped-def]
        max_iter, q_out, conv_out, iter_out, res_out):
    """:func:`_lm` for targets Tt (N, 4, 4) from starts q0 (N or 1, n); a redundant arm
    is pulled toward ``ref`` (N or 1, n) (the seed). Writes q_out (N, n), conv_out (N,),
    iter_out (N,) and res_out (N, 2) = (position residual [m], rotation residual [rad])."""
    N = Tt.shape[0]
    n = off.shape[0]
    n0 = q0.shape[0]
    pull = n > 6
    zo, Jb, A, g, qb, eb, z = _scratch(n)
    for k in range(N):
        kq = k if n0 > 1 else 0
        q = q_out[k]
        for j in range(n):
            q[j] = q0[kq, j]
        kr = k if ref.shape[0] > 1 else 0
        conv, it, ep, er = _lm(Tt[k], q, ref[kr], pull, off, M, pA, slide, base, tool, tol_m,
                               tol_rad, max_iter, zo, Jb, A, g, qb, eb, z)
        conv_out[k] = conv
        iter_out[k] = it
        res_out[k, 0] = ep
        res_out[k, 1] = er


@njit(cache=True, nogil=True, fastmath=_FM)
def polish(Tt, q, code, want, ref, off, M, pA, slide, base, tool, lo, hi,  # type: ignore[no-untyped-def]
           check, margin, nan_bad, reach, tol, max_iter, res_out):
    """Refine in place every wanted branch of q (N, B, 6) whose code marks a start
    (``CODE_OK`` or ``CODE_CLIPPED + x``) on the true model (tolerance ``tol`` [m,
    rad]): by :func:`_newton` (``reach`` [m] as there), and where that gives up by
    :func:`_lm` from the start again (``max_iter`` iterations); then fold it toward
    ``ref`` (N or 1, 6) and, if ``check``, into [lo, hi]; a start beyond [lo, hi] by
    more than ``margin`` [rad] (the most a polish moves a joint away from a
    singularity) is not refined. Codes: 0 solved,
    ``CODE_LIMIT + j`` outside joint j's limits, the start's reach code if it was
    clipped and did not converge, else ``CODE_NOT_CONVERGED``; ``nan_bad`` writes NaN
    for branches not solved. res_out (N, B) receives the position residuals [m] of the
    refined branches."""
    N, B = code.shape
    n = off.shape[0]
    n_ref = ref.shape[0]
    pull = n > 6  # never for the closed-form arms: a variable, not a literal, so that
    # polish and dls share one compiled _lm
    newton = n == 6
    for j in range(n):
        newton = newton and not slide[j]
    zo, Jb, A, g, qb, eb, z = _scratch(n)
    for k in range(N):
        kr = k if n_ref > 1 else 0
        for b in range(B):
            res_out[k, b] = 0.0
            start = code[k, b]
            if not want[b] or (start != CODE_OK and start < CODE_CLIPPED):
                continue
            o = q[k, b]
            if check:  # a start beyond the limits by more than the polish can move it
                far = -1
                for j in range(n):
                    _, inside = _fold(o[j], ref[kr, j], lo[j] - margin, hi[j] + margin, True)
                    if not inside and far < 0:
                        far = j
                if far >= 0:
                    code[k, b] = CODE_LIMIT + far
                    for j in range(n):
                        o[j] = np.nan if nan_bad else _fold(o[j], ref[kr, j], lo[j], hi[j],
                                                            False)[0]
                    continue
            conv = False
            if newton:
                for j in range(n):
                    z[j] = o[j]
                conv, ep = _newton(Tt[k], o, off, M, pA, slide, base, tool, reach, tol,
                                   _NEWTON_STEPS, zo, A, Jb, g)
                if not conv:  # back to the start, for the damped iteration
                    for j in range(n):
                        o[j] = z[j]
            if not conv:
                conv, _, ep, _ = _lm(Tt[k], o, o, pull, off, M, pA, slide, base, tool, tol,
                                     tol, max_iter, zo, Jb, A, g, qb, eb, z)
            res_out[k, b] = ep
            c = CODE_OK
            if not conv:
                c = start - CODE_CLIPPED if start >= CODE_CLIPPED else CODE_NOT_CONVERGED
            for j in range(n):
                v, inside = _fold(o[j], ref[kr, j], lo[j], hi[j], check)
                o[j] = v
                if not inside and c == CODE_OK:
                    c = CODE_LIMIT + j
            code[k, b] = c
            if c != CODE_OK and nan_bad:
                for j in range(n):
                    o[j] = np.nan


PICK_NONE, PICK_FIRST, PICK_NEAREST = 0, 1, 2
"""What :func:`settled_pick` chooses: nothing, the first solved branch, or the solved
branch nearest to the reference."""
UNSETTLED = -1
""":func:`settled_pick`: a later pass of the batch pipeline may change a branch."""
NONE_SOLVED = -2
""":func:`settled_pick`: settled, and no allowed branch solved."""


@njit(cache=True, nogil=True)
def settled_pick(q, code, starts, start_code, polished, allowed, ref, choose, theta5,  # type: ignore[no-untyped-def]
                 r5_near, same):
    """One target's 8 branches after the closed form and the fused polish (q (8, 6),
    code (8,), the polish's starts (8, 6) and their codes): whether the batch
    pipeline's later passes (``ik._solve_all``: the slow polish, the fold partners,
    the missed-branch search) would leave them as they are, and the branch ``ik``
    returns. Checked on the safe side, so that only a target they would leave alone
    is settled here: no clipped start, no branch that did not converge, no branch
    refused at the limits from an unclipped start near the singular wrist
    (|sin(start q5 + θ5)| below sin ``r5_near``), no two solved branches within
    ``same`` [rad] on every joint (mod 2π). Returns :data:`UNSETTLED`,
    :data:`NONE_SOLVED`, 8 for ``choose`` = :data:`PICK_NONE`, else the branch: the
    first solved and ``allowed`` one, or the one nearest to ``ref`` (6,) by the squared
    joint distance, summed in order as NumPy sums a row (no fused multiply-add, no
    reassociation: not fastmath), the first of equals."""
    two_pi = 2.0 * np.pi
    if polished:
        for b in range(8):
            if start_code[b] >= CODE_CLIPPED or code[b] == CODE_NOT_CONVERGED:
                return UNSETTLED
            if start_code[b] == CODE_OK and code[b] >= CODE_LIMIT:
                t5 = starts[b, 4] + theta5
                if abs(t5 - np.pi * np.rint(t5 / np.pi)) < r5_near:
                    return UNSETTLED
        for a in range(8):
            if code[a] != CODE_OK:
                continue
            for b in range(a + 1, 8):
                if code[b] != CODE_OK:
                    continue
                far = 0.0
                for j in range(6):
                    d = q[a, j] - q[b, j]
                    far = max(far, abs(d - two_pi * np.floor(d / two_pi + 0.5)))
                if far < same:
                    return UNSETTLED
    if choose == PICK_NONE:
        return 8
    best, best_d = NONE_SOLVED, np.inf
    for b in range(8):
        if code[b] != CODE_OK or not allowed[b]:
            continue
        if choose == PICK_FIRST:
            return b
        d = q[b, 0] - ref[0]
        dist = d * d
        for j in range(1, 6):
            d = q[b, j] - ref[j]
            dist += d * d
        if dist < best_d:
            best, best_d = b, dist
    return best
