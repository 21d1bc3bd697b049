"""Positions of many one-parameter variants of a robot at the same configurations.

A one-at-a-time sensitivity (paper Sec. 5.3's workspace maps) moves the measuring
point of R variants of a model that each differ from it in a single parameter. Such a
variant differs in one row of the modified D-H chain (or in the base, or the tool), so
its position is P_j · row'_j(q_j) · s_j: the nominal chain's pose P_j before row j and
the measuring point s_j seen from the frame after it, both shared by every variant.
One pass over the chain and one row per variant replace a whole chain per variant.
Variants that differ in more than one row run through :func:`~robometry.kinematics.fk.fk`,
as do all of them where the work is small (:data:`FUSED_MIN`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from robometry.kinematics import _kernels
from robometry.kinematics.fk import _cached, as_joint_batch, fk, packed
from robometry.kinematics.fk import chain_constants_batch as _constants
from robometry.robot.description import RobotDescription as RobotModel
from robometry.spatial import FloatArray

BASE = -1
"""Row index of a variant that differs in the base frame; ``n`` is the tool."""

FUSED_MIN = 1 << 17
"""Variant positions (variants × configurations) per call from which the fused kernel
runs. Below it every variant runs through the batched FK, which every study compiles
anyway: about 2.2× the fused kernel's time there (2000 configurations × 30 variants:
6.8 ms against 2.5 ms), while a first run spends some 8 s compiling the fused kernel."""


@njit(inline="always", fastmath={"contract"})
def _row_point(row, x, s, c, p0, p1, p2):  # type: ignore[no-untyped-def]
    """row(x) · p for a packed row (see ``_kernels.ROW``) whose angle has sine s and
    cosine c, and a point p [m]."""
    w0, w1 = c * p0 - s * p1, s * p0 + c * p1
    o0 = row[0] * w0 + row[1] * w1 + row[2] * p2 + row[9]
    o1 = row[3] * w0 + row[4] * w1 + row[5] * p2 + row[10]
    o2 = row[6] * w0 + row[7] * w1 + row[8] * p2 + row[11]
    if row[13] != 0.0:
        o0 += x * row[2]
        o1 += x * row[5]
        o2 += x * row[8]
    return o0, o1, o2


@njit(cache=True, nogil=True, fastmath={"contract"})
def _positions(q, rows, ends, which, vrows, vends, out):  # type: ignore[no-untyped-def]
    """out (R, N, 3): the measuring point of variant r at q (N, n), variant r equal to the
    nominal chain (rows (n, ROW), ends (2, 12) = [base, tool]) except row ``which[r]``
    = ``vrows[r]`` (or the base / tool = ``vends[r]`` for ``which[r]`` = −1 / n).
    Blocks of ``_kernels.BLOCK`` configurations, structure of arrays (as ``fk_mdh``)."""
    N, n = q.shape
    B = _kernels.BLOCK
    pre = np.empty((n + 1, 12, B))  # pose before row j; pre[n] = the last frame
    suf = np.empty((n + 1, 3, B))  # measuring point in the frame after row j − 1
    cs = np.empty((n, 2, B))  # sin, cos of each joint's angle
    qt = np.empty(B)
    wv = np.empty((3, B))  # a variant's point before the pose P_j
    base = ends[0]
    tool = ends[1]
    for k0 in range(0, N, B):
        m = min(B, N - k0)
        for t in range(12):
            for i in range(m):
                pre[0, t, i] = base[t]
        for j in range(n):
            row = rows[j]
            m9 = (row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8])
            pa0, pa1, pa2, off = row[9], row[10], row[11], row[12]
            st = pre[j]
            nx = pre[j + 1]
            sj = cs[j, 0]
            cj = cs[j, 1]
            if row[13] != 0.0:  # prismatic: constant angle, slide along the new z axis
                s0, c0 = _kernels._sincos(off)
                for i in range(m):
                    sj[i], cj[i] = s0, c0
                    T = _kernels._step_m(_kernels._load(st, i), m9, pa0, pa1, pa2, s0, c0)
                    _kernels._store(nx, i, T)
                    x = q[k0 + i, j]
                    nx[9, i] += x * T[2]
                    nx[10, i] += x * T[5]
                    nx[11, i] += x * T[8]
            else:
                for i in range(m):
                    qt[i] = q[k0 + i, j]
                for i in range(m):
                    s, c = _kernels._sincos(qt[i] + off)
                    sj[i], cj[i] = s, c
                    _kernels._store(nx, i, _kernels._step_m(_kernels._load(st, i), m9,
                                                            pa0, pa1, pa2, s, c))
        for i in range(m):
            suf[n, 0, i], suf[n, 1, i], suf[n, 2, i] = tool[9], tool[10], tool[11]
        for j in range(n - 1, -1, -1):
            row = rows[j]
            for i in range(m):
                suf[j, 0, i], suf[j, 1, i], suf[j, 2, i] = _row_point(
                    row, q[k0 + i, j], cs[j, 0, i], cs[j, 1, i],
                    suf[j + 1, 0, i], suf[j + 1, 1, i], suf[j + 1, 2, i])
        for r in range(which.shape[0]):
            j = which[r]
            if j == -1:
                _apply(vends[r], suf[0], out[r], k0, m)
            elif j == n:
                for i in range(m):
                    wv[0, i], wv[1, i], wv[2, i] = vends[r, 9], vends[r, 10], vends[r, 11]
                _apply_batch(pre[n], wv, out[r], k0, m)
            else:
                vrow = vrows[r]
                nxt = suf[j + 1]
                if vrow[12] == rows[j, 12]:  # the angle is the nominal one
                    sj, cj = cs[j, 0], cs[j, 1]
                    for i in range(m):
                        wv[0, i], wv[1, i], wv[2, i] = _row_point(
                            vrow, q[k0 + i, j], sj[i], cj[i], nxt[0, i], nxt[1, i], nxt[2, i])
                else:
                    for i in range(m):
                        x = q[k0 + i, j]
                        s, c = _kernels._sincos(vrow[12] if vrow[13] != 0.0 else x + vrow[12])
                        wv[0, i], wv[1, i], wv[2, i] = _row_point(
                            vrow, x, s, c, nxt[0, i], nxt[1, i], nxt[2, i])
                _apply_batch(pre[j], wv, out[r], k0, m)


@njit(inline="always", fastmath={"contract"})
def _apply(P, w, o, k0, m):  # type: ignore[no-untyped-def]
    """o[k0 + i] = P · w[:, i] for one pose P (12) and points w (3, B)."""
    for i in range(m):
        p0, p1, p2 = w[0, i], w[1, i], w[2, i]
        o[k0 + i, 0] = P[0] * p0 + P[1] * p1 + P[2] * p2 + P[9]
        o[k0 + i, 1] = P[3] * p0 + P[4] * p1 + P[5] * p2 + P[10]
        o[k0 + i, 2] = P[6] * p0 + P[7] * p1 + P[8] * p2 + P[11]


@njit(inline="always", fastmath={"contract"})
def _apply_batch(st, w, o, k0, m):  # type: ignore[no-untyped-def]
    """o[k0 + i] = st[:, i] · w[:, i] for poses st (12, B) and points w (3, B)."""
    for i in range(m):
        p0, p1, p2 = w[0, i], w[1, i], w[2, i]
        o[k0 + i, 0] = st[0, i] * p0 + st[1, i] * p1 + st[2, i] * p2 + st[9, i]
        o[k0 + i, 1] = st[3, i] * p0 + st[4, i] * p1 + st[5, i] * p2 + st[10, i]
        o[k0 + i, 2] = st[6, i] * p0 + st[7, i] * p1 + st[8, i] * p2 + st[11, i]


def differing_row(model: RobotModel, vectors: ArrayLike) -> NDArray[np.int64]:
    """For each row of ``vectors`` (R, P) (kinematic vectors of variants of ``model``),
    the one chain row it changes (0 … n − 1), −1 for the base, n for the tool, n + 1 for
    none, or −2 where it changes more than one of them."""
    nominal = _cached(model)
    var = packed(_constants(model, vectors))
    n = model.n_joints
    rows = np.any(var.rows != nominal.rows, axis=2)  # (R, n)
    base = np.any(var.tool[:, 0] != nominal.tool[:, 0], axis=1)
    tool = np.any(var.tool[:, 1] != nominal.tool[:, 1], axis=1)
    changed = np.concatenate([base[:, None], rows, tool[:, None]], axis=1)  # (R, n + 2)
    count = changed.sum(axis=1)
    first = np.argmax(changed, axis=1) - 1
    return np.where(count == 0, n + 1, np.where(count == 1, first, -2)).astype(np.int64)


@dataclass(frozen=True)
class VariantChain:
    """R variants of a model prepared for :func:`variant_positions` (built once, used for
    any number of configurations): ``vectors`` (R, P); the variants ``single`` that
    differ in at most one row, with that row ``which`` (−1 the base, n the tool or
    none), its packed constants ``rows`` (S, ROW) and ``ends`` (S, 12); the others
    ``multi``, run through :func:`~robometry.kinematics.fk.fk`."""

    vectors: FloatArray
    single: NDArray[np.int64]
    which: NDArray[np.int64]
    rows: FloatArray
    ends: FloatArray
    multi: NDArray[np.int64]


def variant_chain(model: RobotModel, vectors: ArrayLike) -> VariantChain:
    """The variants ``vectors`` (R, P) of ``model`` prepared for
    :func:`variant_positions`."""
    V = np.atleast_2d(np.asarray(vectors, dtype=np.float64))
    n = model.n_joints
    which = differing_row(model, V)
    single = np.flatnonzero(which >= -1)
    w = np.minimum(which[single], n)  # "none" → the tool, which equals the nominal one
    rows, ends = np.empty((0, _kernels.ROW)), np.empty((0, 12))
    if len(single):
        var = packed(_constants(model, V[single]))
        rows = var.rows[np.arange(len(single)), np.clip(w, 0, n - 1)]
        ends = np.where((w == BASE)[:, None], var.tool[:, 0], var.tool[:, 1])
    return VariantChain(V, single, np.ascontiguousarray(w), np.ascontiguousarray(rows),
                        np.ascontiguousarray(ends), np.flatnonzero(which == -2))


def variant_positions(model: RobotModel, q: ArrayLike,
                      vectors: ArrayLike | VariantChain) -> FloatArray:
    """Measuring-point positions (R, ..., 3) [m] of the R variants ``vectors`` (R, P) of
    ``model`` (see ``RobotModel.kinematic_vector``; or a :class:`VariantChain` of them),
    every variant at the same joint variables q (..., n) [rad, m]; equal to
    ``fk(model, q_r, kinematic_vectors=vectors, positions=True)`` with q repeated per
    variant, to rounding."""
    v = vectors if isinstance(vectors, VariantChain) else variant_chain(model, vectors)
    qb, lead = as_joint_batch(model, q)
    R = len(v.vectors)
    fused = len(v.single) > 0 and R * len(qb) >= FUSED_MIN
    rest = v.multi if fused else np.arange(R)  # through the batched FK
    out = np.empty((R, len(qb), 3))
    if fused:
        # every variant one-row (the usual case): the kernel writes the result itself
        part = out if len(v.single) == R else np.empty((len(v.single), len(qb), 3))
        nominal = _cached(model)
        _positions(qb, nominal.rows[0], nominal.tool[0], v.which, v.rows, v.ends, part)
        if part is not out:
            out[v.single] = part
    if len(rest):
        out[rest] = fk(model, np.broadcast_to(qb, (len(rest), *qb.shape)),
                       kinematic_vectors=v.vectors[rest], positions=True)
    return out.reshape(R, *lead, 3)
