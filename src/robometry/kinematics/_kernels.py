"""Fused numba kernels for the hot paths: forward kinematics, the geometric and the
identification Jacobians.

The chain is evaluated in modified D-H form (standard D-H models are converted
exactly beforehand, see :mod:`robometry.robot.convert`). Row j of the chain is
``Rx(α) Tx(a) Ry(β) Rz(θ + q) Tz(d)`` for a revolute joint: its rotation is
``M_j · Rz(θ + q)`` with the constant ``M_j = Rx(α) Ry(β)``, and its translation
``pA_j = (a, 0, 0) + d · M_j e_z`` does not depend on q at all. A prismatic joint's
variable adds to d instead: rotation ``M_j · Rz(θ)``, translation ``pA_j + q · M_j e_z``
(``slide[j]`` true; see :func:`_joint`).

Three paths run the chain. A batch of six revolute rows with β = 0 (the built-in
robots' nominal models, and their variants with errors of θ, d, a or α; not a model with
Hayati's β, as identified ones of parallel axes) runs in :func:`rx6_mdh`: each pose's chain in
registers (a 12-tuple of scalars), vectorised over the poses of a block. Any other
batch runs joint after joint over blocks of poses held as structure of arrays
(:func:`_chain_block`), and one pose runs in registers alone (:func:`_chain_one`).
sin/cos come from an inlined branch-free polynomial (:func:`_sincos`), about 5×
cheaper than libm's calls and vectorisable where a loop allows. A large result is
written at memory speed (a pose's 128 bytes take about as long as its chain): the
kernels ask for each block's result lines (:func:`_prefetch_result`) before its chain
runs, so that they arrive meanwhile instead of stalling the stores. The identification
Jacobian's result (2 kB a pose) goes past the caches instead where it is larger than
they are (streaming stores, :func:`_stream_intrinsic`).
"""

from __future__ import annotations

import platform

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.core import config as numba_config
from numba.extending import intrinsic

from robometry.kinematics._blas_tables import check_blas
from robometry.spatial import FloatArray

check_blas()  # numba's check for SciPy's BLAS, before its first dispatch would run it

# Cody–Waite split of π/2: the first part has 33 significant bits so n·PIO2_1 is exact.
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
# Minimax coefficients of sin and cos on [−π/4, π/4] (the classic fdlibm kernel values).
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@intrinsic
def _prefetch_intrinsic(typingctx, flat, index):  # type: ignore[no-untyped-def]
    """Hint that the cache line of flat[index] (a 1-D float64 array) is about to be
    written: LLVM's write prefetch (``prefetchw`` on x86), a no-op where the target has
    none. A result written while its lines are still in memory stalls the stores; asked
    for before the poses' chain runs, the lines are in the cache when it is written."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        array = context.make_array(signature.args[0])(context, builder, args[0])
        address = builder.bitcast(builder.gep(array.data, [args[1]]),
                                  ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        # the name mangled for the pointer type (p0i8 with typed pointers, p0 without)
        prefetch = builder.module.declare_intrinsic(
            "llvm.prefetch", [address.type],
            ir.FunctionType(ir.VoidType(), [address.type, i32, i32, i32]))
        builder.call(prefetch, [address, i32(1), i32(3), i32(1)])  # write, keep, data
        return context.get_dummy_value()

    return types.void(flat, index), codegen


def _no_prefetch(flat: object, index: int) -> None:
    """Python stands in for the hint where numba's JIT is switched off."""


_JIT_OFF = getattr(numba_config, "DISABLE_JIT", False)
_prefetch_write = _no_prefetch if _JIT_OFF else _prefetch_intrinsic


_X86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")


@intrinsic
def _stream_intrinsic(typingctx, flat, index, value):  # type: ignore[no-untyped-def]
    """flat[index] = value (a 1-D float64 array) by a streaming store (``!nontemporal``:
    ``movnti``, or AMD's ``movntsd``, on x86), which writes past the caches: a result
    larger than they are is written without first reading each line from memory, only
    to evict it. (One entry at a time: four at a time, aligned, measured no faster.)"""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        array = context.make_array(signature.args[0])(context, builder, args[0])
        store = builder.store(args[2], builder.gep(array.data, [args[1]]))
        store.set_metadata("nontemporal", builder.module.add_metadata([ir.IntType(32)(1)]))
        return context.get_dummy_value()

    return types.void(flat, index, types.float64), codegen


@intrinsic
def _stream_fence_intrinsic(typingctx):  # type: ignore[no-untyped-def]
    """Order the streaming stores before every later memory access: they are not
    ordered otherwise, and the result must be whole when the kernel returns, for any
    thread (on x86 ``sfence``: LLVM's own fence is a locked instruction there, which
    orders ordinary stores only)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        if _X86:
            sfence = cgutils.get_or_insert_function(  # type: ignore[no-untyped-call]
                builder.module, ir.FunctionType(ir.VoidType(), []), "llvm.x86.sse.sfence")
            builder.call(sfence, [])
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


def _no_stream(flat: FloatArray, index: int, value: float) -> None:
    """Python stands in for the streaming store where numba's JIT is switched off."""
    flat[index] = value


def _no_fence() -> None:
    """Python stands in for the fence where numba's JIT is switched off."""


_stream_write = _no_stream if _JIT_OFF else _stream_intrinsic
_stream_fence = _no_fence if _JIT_OFF else _stream_fence_intrinsic


@njit(inline="always")
def _prefetch_result(flat, size, k):  # type: ignore[no-untyped-def]
    """Write prefetches of pose k's result, ``size`` entries in ``flat`` (a pose of 16
    or 36 entries spans two or five lines of 64 bytes). Asked for in the loop that reads
    a block's joint values: its lines then arrive while the block's chain runs (one
    loop of prefetches alone stalls on them)."""
    b = size * k
    for t in range(0, size, 8):  # (mypy reads the intrinsic's typing signature)
        _prefetch_write(flat, b + t)  # type: ignore[call-arg]
    _prefetch_write(flat, b + size - 1)  # type: ignore[call-arg]


@njit(inline="always", fastmath={"contract"})
def _sincos(x: float) -> tuple[float, float]:
    """sin and cos of x, to about 1 ulp for |x| < 1e5 rad, with no branches."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    sp = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    cp = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    k = np.int64(n) & 3
    swap = (k & 1) == 1
    s = cp if swap else sp
    c = sp if swap else cp
    s = -s if (k & 2) != 0 else s
    c = -c if ((k + 1) & 2) != 0 else c
    return s, c


@njit(inline="always", fastmath={"contract"})
def _step_rx(T, ca, sa, pa0, pa1, pa2, s, c):  # type: ignore[no-untyped-def]
    """T · row for a row with β = 0 (M = Rx(α), ca = cos α, sa = sin α): only columns
    1 and 2 mix, the usual D-H row, 3× cheaper than :func:`_step_m`."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = T
    px += r00 * pa0 + r01 * pa1 + r02 * pa2
    py += r10 * pa0 + r11 * pa1 + r12 * pa2
    pz += r20 * pa0 + r21 * pa1 + r22 * pa2
    u1, r02 = r01 * ca + r02 * sa, r02 * ca - r01 * sa
    r00, r01 = c * r00 + s * u1, c * u1 - s * r00
    u1, r12 = r11 * ca + r12 * sa, r12 * ca - r11 * sa
    r10, r11 = c * r10 + s * u1, c * u1 - s * r10
    u1, r22 = r21 * ca + r22 * sa, r22 * ca - r21 * sa
    r20, r21 = c * r20 + s * u1, c * u1 - s * r20
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz)


@njit(inline="always", fastmath={"contract"})
def _step_m(T, m, pa0, pa1, pa2, s, c):  # type: ignore[no-untyped-def]
    """T · row for any constant rotation M of the row, m = M's 9 entries row-major."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = T
    px += r00 * pa0 + r01 * pa1 + r02 * pa2
    py += r10 * pa0 + r11 * pa1 + r12 * pa2
    pz += r20 * pa0 + r21 * pa1 + r22 * pa2
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    u0 = r00 * m00 + r01 * m10 + r02 * m20
    u1 = r00 * m01 + r01 * m11 + r02 * m21
    r02 = r00 * m02 + r01 * m12 + r02 * m22
    r00, r01 = c * u0 + s * u1, c * u1 - s * u0
    u0 = r10 * m00 + r11 * m10 + r12 * m20
    u1 = r10 * m01 + r11 * m11 + r12 * m21
    r12 = r10 * m02 + r11 * m12 + r12 * m22
    r10, r11 = c * u0 + s * u1, c * u1 - s * u0
    u0 = r20 * m00 + r21 * m10 + r22 * m20
    u1 = r20 * m01 + r21 * m11 + r22 * m21
    r22 = r20 * m02 + r21 * m12 + r22 * m22
    r20, r21 = c * u0 + s * u1, c * u1 - s * u0
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz)


@njit(inline="always", fastmath={"contract"})
def _step(T, Mj, pAj, s, c):  # type: ignore[no-untyped-def]
    """T · row_j for the pose T held as a 12-tuple (R row-major, then p), with
    row_j = [M_j · Rz(θ), pA_j] and (s, c) = (sin θ, cos θ)."""
    if Mj[0, 0] == 1.0 and Mj[0, 2] == 0.0:
        return _step_rx(T, Mj[1, 1], Mj[2, 1], pAj[0], pAj[1], pAj[2], s, c)
    m = (Mj[0, 0], Mj[0, 1], Mj[0, 2], Mj[1, 0], Mj[1, 1], Mj[1, 2], Mj[2, 0], Mj[2, 1], Mj[2, 2])
    return _step_m(T, m, pAj[0], pAj[1], pAj[2], s, c)


@njit(inline="always", fastmath={"contract"})
def _joint(T, x, off, Mj, pAj, slide):  # type: ignore[no-untyped-def]
    """T · row_j(x) for the joint variable x: a revolute joint turns by x (θ = off + x),
    a prismatic one (``slide``) slides by x along its axis, the z axis of the new frame
    (R · M_j e_z, which Rz(θ) leaves unchanged)."""
    if slide:
        s, c = _sincos(off)
        r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = _step(T, Mj, pAj, s, c)
        return (r00, r01, r02, r10, r11, r12, r20, r21, r22,
                px + x * r02, py + x * r12, pz + x * r22)
    s, c = _sincos(x + off)
    return _step(T, Mj, pAj, s, c)


@njit(inline="always")
def _start(base):  # type: ignore[no-untyped-def]
    return (base[0, 0], base[0, 1], base[0, 2], base[1, 0], base[1, 1], base[1, 2],
            base[2, 0], base[2, 1], base[2, 2], base[0, 3], base[1, 3], base[2, 3])


@njit(inline="always")
def _start12(v):  # type: ignore[no-untyped-def]
    """A pose packed as a 12-vector (R row-major, then p) as a 12-tuple."""
    return (v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11])


# --- structure of arrays: B poses at a time, one joint after the other ------------------
# Packed constants (built by ``kinematics.fk``): ``rows`` (R, n, ROW) per joint
# [M row-major (9), pA (3), θ offset, prismatic (0/1), β = 0 flag (0/1), 0] and ``ends``
# (R, 2, 12) = [base, tool] as 12-vectors (R row-major, then p). Holding the pose
# batch as 12 arrays of B entries lets LLVM vectorise every joint's loop (sin/cos
# included); B keeps them and the block's joints in L1.
ROW = 16
BLOCK = 64
SMALL = 8  # block path: fewer poses per robot than this run one at a time (_chain_one)
ONE_RX6 = 12  # in fk_one_mdh's chain array, the base row's slot flagging a six-row chain


@njit(inline="always")
def _load(st, i):  # type: ignore[no-untyped-def]
    return (st[0, i], st[1, i], st[2, i], st[3, i], st[4, i], st[5, i],
            st[6, i], st[7, i], st[8, i], st[9, i], st[10, i], st[11, i])


@njit(inline="always")
def _store(st, i, T):  # type: ignore[no-untyped-def]
    (st[0, i], st[1, i], st[2, i], st[3, i], st[4, i], st[5, i],
     st[6, i], st[7, i], st[8, i], st[9, i], st[10, i], st[11, i]) = T


# One joint's row applied to the first m poses of a block, one loop each, compiled once
# and called by every block kernel (inlined into each, they multiplied the first run's
# compilation; the loop inside, LLVM still vectorises it).
@njit(cache=True, nogil=True, fastmath={"contract"})
def _slide_block(st, m, x, off, m9, pa0, pa1, pa2):  # type: ignore[no-untyped-def]
    """A prismatic row (rotation m9 · Rz(off), slide x[i] along the new z axis)."""
    if st.shape[1] != BLOCK:  # never: the constant width lets LLVM vectorise the loop
        raise ValueError("block scratch of the wrong width")
    s0, c0 = _sincos(off)
    for i in range(m):
        T = _step_m(_load(st, i), m9, pa0, pa1, pa2, s0, c0)
        _store(st, i, T)
        st[9, i] += x[i] * T[2]
        st[10, i] += x[i] * T[5]
        st[11, i] += x[i] * T[8]


@njit(cache=True, nogil=True, fastmath={"contract"})
def _turn_rx_block(st, m, x, off, ca, sa, pa0, pa1, pa2):  # type: ignore[no-untyped-def]
    """A revolute row with β = 0 (see :func:`_step_rx`), angle x[i] + off."""
    if st.shape[1] != BLOCK:  # never: the constant width lets LLVM vectorise the loop
        raise ValueError("block scratch of the wrong width")
    for i in range(m):
        s, c = _sincos(x[i] + off)
        _store(st, i, _step_rx(_load(st, i), ca, sa, pa0, pa1, pa2, s, c))


@njit(cache=True, nogil=True, fastmath={"contract"})
def _turn_m_block(st, m, x, off, m9, pa0, pa1, pa2):  # type: ignore[no-untyped-def]
    """A revolute row of any constant rotation m9 (see :func:`_step_m`), angle x[i] + off."""
    if st.shape[1] != BLOCK:  # never: the constant width lets LLVM vectorise the loop
        raise ValueError("block scratch of the wrong width")
    for i in range(m):
        s, c = _sincos(x[i] + off)
        _store(st, i, _step_m(_load(st, i), m9, pa0, pa1, pa2, s, c))


@njit(cache=True, nogil=True, fastmath={"contract"})
def _chain_block(q, k0, m, rows, start, qt, st, rec, flat, size):  # type: ignore[no-untyped-def]
    """Poses st (12, B) = start · Π rows(q) of poses k0 … k0 + m − 1 of q (N, n); with
    ``rec`` of shape (n, 6, B), also each joint's axis z_j and origin o_j, with
    (n, 12, B) each joint's whole frame (as st). ``size`` > 0: the result of pose k,
    entries size·k … in ``flat``, is prefetched (:func:`_prefetch_result`)."""
    n = q.shape[1]
    for i in range(m):
        for j in range(n):
            qt[j, i] = q[k0 + i, j]
        if size > 0:
            _prefetch_result(flat, size, k0 + i)
    for t in range(12):
        v = start[t]
        for i in range(m):
            st[t, i] = v
    for j in range(n):
        row = rows[j]
        m9 = (row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8])
        pa0, pa1, pa2, off, ca, sa = row[9], row[10], row[11], row[12], row[4], row[7]
        x = qt[j]
        if row[13] != 0.0:  # prismatic: constant rotation, slide along the new z axis
            _slide_block(st, m, x, off, m9, pa0, pa1, pa2)
        elif row[14] != 0.0:
            _turn_rx_block(st, m, x, off, ca, sa, pa0, pa1, pa2)
        else:
            _turn_m_block(st, m, x, off, m9, pa0, pa1, pa2)
        if rec.shape[1] == 12:  # the whole frame
            for t in range(12):
                for i in range(m):
                    rec[j, t, i] = st[t, i]
        elif rec.shape[0] > 0:
            for i in range(m):
                rec[j, 0, i], rec[j, 1, i], rec[j, 2, i] = st[2, i], st[5, i], st[8, i]
                rec[j, 3, i], rec[j, 4, i], rec[j, 5, i] = st[9, i], st[10, i], st[11, i]


@njit(cache=True, nogil=True, fastmath={"contract"})
def _chain_one(qk, rows, start):  # type: ignore[no-untyped-def]
    """The pose of joint variables qk (n,) through the chain, held in registers (a
    12-tuple): the path for a few poses, where the blocks' set-up would cost more than
    the poses."""
    T = _start12(start)
    for j in range(qk.shape[0]):
        row = rows[j]
        m9 = (row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8])
        if row[13] != 0.0:
            s, c = _sincos(row[12])
            r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = _step_m(
                T, m9, row[9], row[10], row[11], s, c)
            x = qk[j]
            T = (r00, r01, r02, r10, r11, r12, r20, r21, r22,
                 px + x * r02, py + x * r12, pz + x * r22)
        elif row[14] != 0.0:
            s, c = _sincos(qk[j] + row[12])
            T = _step_rx(T, row[4], row[7], row[9], row[10], row[11], s, c)
        else:
            s, c = _sincos(qk[j] + row[12])
            T = _step_m(T, m9, row[9], row[10], row[11], s, c)
    return T


# --- six revolute rows with β = 0 (built-in nominal models; errors of θ, d, a, α) ------
# The whole chain of a pose in registers and vectorised over the poses of a block: no
# pose batch stored and reloaded at every joint, as the block path above does (the rows'
# constants are scalars before the loop, so the compiler keeps them in registers; with
# them in an array it could not know that the stores leave them alone). One kernel for
# poses, points and Jacobians. The same operations in the same order as the block path;
# as the chain is one expression here, not a loop over joints, the compiler may fuse
# other pairs of multiply-adds, so with twists of no special value a result may differ
# from the block path's in its last bit (the built-in nominal models: identical, tested).
# The one-pose kernel runs this same chain: a batch and its poses one at a time give the
# same numbers, bit for bit, whatever the slicing or the threads (tested).
RESULT_POSE = 0
"""Result of :func:`rx6_mdh` (and ``fk.run_chain``): poses, out (N, 4, 4)."""
RESULT_POINT = 1
"""Result of :func:`rx6_mdh` (and ``fk.run_chain``): tool points, out (N, 3, 1)."""
RESULT_JACOBIAN = 2
"""Result of :func:`rx6_mdh` (and ``fk.run_chain``): geometric Jacobians, out (N, 6, 6)."""


@njit(inline="always")
def _record(rec, j, i, T):  # type: ignore[no-untyped-def]
    """rec[j, :, i] = the axis z (the third column of R) and the origin p of pose T."""
    rec[j, 0, i], rec[j, 1, i], rec[j, 2, i] = T[2], T[5], T[8]
    rec[j, 3, i], rec[j, 4, i], rec[j, 5, i] = T[9], T[10], T[11]


@njit(inline="always")
def _rx_constants(R):  # type: ignore[no-untyped-def]
    """Packed rows R (6, ROW) of :func:`rx6_mdh` as scalars: per row (cos α, sin α, pA,
    θ offset)."""
    return ((R[0, 4], R[0, 7], R[0, 9], R[0, 10], R[0, 11], R[0, 12]),
            (R[1, 4], R[1, 7], R[1, 9], R[1, 10], R[1, 11], R[1, 12]),
            (R[2, 4], R[2, 7], R[2, 9], R[2, 10], R[2, 11], R[2, 12]),
            (R[3, 4], R[3, 7], R[3, 9], R[3, 10], R[3, 11], R[3, 12]),
            (R[4, 4], R[4, 7], R[4, 9], R[4, 10], R[4, 11], R[4, 12]),
            (R[5, 4], R[5, 7], R[5, 9], R[5, 10], R[5, 11], R[5, 12]))


@njit(cache=True, nogil=True, forceinline=True, fastmath={"contract"})
def _rx_row(T, Cj, x):  # type: ignore[no-untyped-def]
    """T · row j (constants Cj of :func:`_rx_constants`) for its joint variable x."""
    ca, sa, pa0, pa1, pa2, off = Cj
    s, c = _sincos(x + off)
    return _step_rx(T, ca, sa, pa0, pa1, pa2, s, c)


# compiled once and inlined by LLVM (forceinline) into the loops and the one-pose kernel,
# where the constant ``record`` of each call selects its branches: numba's own inlining of
# it at each call site took most of a first run's compile time
@njit(cache=True, nogil=True, forceinline=True, fastmath={"contract"})
def _rx_chain(T, C, q0, q1, q2, q3, q4, q5, rec, i, record):  # type: ignore[no-untyped-def]
    """T · Π rows(q) · tool for the six rows and the tool (12-tuple) of C = (rows of
    :func:`_rx_constants`, tool): the pose after the tool as a 12-tuple; with
    ``record``, each row's axis and origin into rec[:, :, i] and only the position of
    the tool point (the rotation is that before the tool)."""
    rows, tl = C
    T = _rx_row(T, rows[0], q0)
    if record:
        _record(rec, 0, i, T)
    T = _rx_row(T, rows[1], q1)
    if record:
        _record(rec, 1, i, T)
    T = _rx_row(T, rows[2], q2)
    if record:
        _record(rec, 2, i, T)
    T = _rx_row(T, rows[3], q3)
    if record:
        _record(rec, 3, i, T)
    T = _rx_row(T, rows[4], q4)
    if record:
        _record(rec, 4, i, T)
    T = _rx_row(T, rows[5], q5)
    if record:
        _record(rec, 5, i, T)
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = T
    t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11 = tl
    ex = r00 * t9 + r01 * t10 + r02 * t11 + px  # the tool point, as _write_pose has it
    ey = r10 * t9 + r11 * t10 + r12 * t11 + py
    ez = r20 * t9 + r21 * t10 + r22 * t11 + pz
    if record:
        return (r00, r01, r02, r10, r11, r12, r20, r21, r22, ex, ey, ez)
    return (r00 * t0 + r01 * t3 + r02 * t6, r00 * t1 + r01 * t4 + r02 * t7,
            r00 * t2 + r01 * t5 + r02 * t8, r10 * t0 + r11 * t3 + r12 * t6,
            r10 * t1 + r11 * t4 + r12 * t7, r10 * t2 + r11 * t5 + r12 * t8,
            r20 * t0 + r21 * t3 + r22 * t6, r20 * t1 + r21 * t4 + r22 * t7,
            r20 * t2 + r21 * t5 + r22 * t8, ex, ey, ez)


@njit(cache=True, nogil=True, fastmath={"contract"})
def _rx6_block(st, m, qt, C, rec, mode):  # type: ignore[no-untyped-def]
    """st[:, i] = :func:`_rx_chain` of the start in st[:, i] (12, B) for the joint
    variables qt[:, i] (6, B), i < m, for the result ``mode`` of :func:`rx6_mdh` (the
    Jacobian's records of each row's axis and origin into rec (6, 6, B)). Two loops,
    each vectorised over the poses (a branch in the loop would stop that)."""
    if (st.shape[1] != BLOCK or qt.shape[1] != BLOCK or rec.shape[1] != 6
            or rec.shape[2] != BLOCK):  # never: constant widths let LLVM vectorise
        raise ValueError("block scratch of the wrong width")
    # ``record`` a value, not a literal, so that numba compiles _rx_chain once: LLVM knows
    # it in each loop all the same
    record = mode == RESULT_JACOBIAN
    if record:
        for i in range(m):
            _store(st, i, _rx_chain(_load(st, i), C, qt[0, i], qt[1, i], qt[2, i], qt[3, i],
                                    qt[4, i], qt[5, i], rec, i, record))
        return
    for i in range(m):  # poses and points alike
        _store(st, i, _rx_chain(_load(st, i), C, qt[0, i], qt[1, i], qt[2, i], qt[3, i],
                                qt[4, i], qt[5, i], rec, i, record))


@njit(cache=True, nogil=True, fastmath={"contract"})
def rx6_mdh(q, rows, ends, out, mode, stream):  # type: ignore[no-untyped-def]
    """:func:`fk_mdh` (mode :data:`RESULT_POSE`), :func:`fk_positions_mdh`
    (:data:`RESULT_POINT`) or :func:`jacobian_mdh` (:data:`RESULT_JACOBIAN`) for chains of
    six revolute rows with β = 0 (rows (R, 6, ROW), every ``rows[..., 13]`` 0 and
    ``rows[..., 14]`` not: ``PackedChain.rx6``; ends as there), the result in ``out``
    (N, 4, 4), (N, 6, 6) or (N, 3, 1) by the mode (the caller checks both; one array
    type for the three: one compilation). Blocks of any size, also
    below :data:`SMALL` poses per robot. With ``stream`` (a result larger than the
    caches, see ``fk.streams``) poses and Jacobians are written by streaming stores, in
    order (a Jacobian made in a (6, 6) scratch first), not prefetched: the same numbers."""
    N = q.shape[0]
    G = N // rows.shape[0]
    qt = np.empty((6, BLOCK))
    st = np.empty((12, BLOCK))
    rec = np.empty((6, 6, BLOCK))
    pose, jac = mode == RESULT_POSE, mode == RESULT_JACOBIAN
    flat = out.reshape((out.size,))
    size = out.shape[1] * out.shape[2]  # entries per pose
    stream = stream and (pose or jac)
    one = np.empty((6, 6))  # a Jacobian's scratch when streamed
    one_flat = one.reshape((36,))
    for r in range(rows.shape[0]):
        C = (_rx_constants(rows[r]), _start12(ends[r, 1]))
        S = _start12(ends[r, 0])
        for k0 in range(r * G, (r + 1) * G, BLOCK):
            m = min(BLOCK, (r + 1) * G - k0)
            for i in range(m):
                for j in range(6):
                    qt[j, i] = q[k0 + i, j]
                if (pose or jac) and not stream:
                    _prefetch_result(flat, size, k0 + i)
                # the start read back per pose: were it a constant in the loop below, the
                # compiler would compute the parts of the chain that do not depend on q
                # before it, and round them otherwise than the one-pose path does
                _store(st, i, S)
            _rx6_block(st, m, qt, C, rec, mode)
            if stream:
                _stream_block(flat, k0, m, st, rec, jac, one, one_flat)
                continue
            for i in range(m):
                o = out[k0 + i]
                if pose:
                    _put_pose(o, _load(st, i))
                elif jac:  # as jacobian_mdh
                    _jacobian_of(o, st, rec, i)
                else:
                    o[0, 0], o[1, 0], o[2, 0] = st[9, i], st[10, i], st[11, i]
    if stream:
        _stream_fence()  # type: ignore[call-arg]


@njit(inline="always", fastmath={"contract"})
def _jacobian_of(o, st, rec, i):  # type: ignore[no-untyped-def]
    """o (6, 6) = the geometric Jacobian of pose i of a block (as jacobian_mdh): from
    its tool point st[9:12, i] and the joints' axes and origins rec[:, :, i]."""
    ex, ey, ez = st[9, i], st[10, i], st[11, i]
    for j in range(6):
        _screw(o, j, rec[j, 0, i], rec[j, 1, i], rec[j, 2, i],
               ex - rec[j, 3, i], ey - rec[j, 4, i], ez - rec[j, 5, i])


@njit(inline="always")
def _stream_out(flat, b, src, count):  # type: ignore[no-untyped-def]
    """flat[b : b + count] = src[:count] by streaming stores, in order. (mypy reads the
    intrinsic's typing signature.)"""
    for t in range(count):
        _stream_write(flat, b + t, src[t])  # type: ignore[call-arg]


@njit(inline="always", fastmath={"contract"})
def _stream_block(flat, k0, m, st, rec, jac, one, one_flat):  # type: ignore[no-untyped-def]
    """The results of poses k0 … k0 + m − 1 of a block, in order, by streaming stores:
    a pose's 16 entries as :func:`_put_pose` has them, or its Jacobian made in the
    scratch ``one`` (6, 6) first (its columns come one at a time). A pose goes straight
    from the block: made by :func:`_put_pose` in the scratch too and copied by one loop
    of variable length with the Jacobian's, FK ran 3.5× slower (measured). (mypy reads
    the intrinsic's typing signature.)"""
    for i in range(m):
        if jac:
            _jacobian_of(one, st, rec, i)
            _stream_out(flat, (k0 + i) * 36, one_flat, 36)
            continue
        b = (k0 + i) * 16
        for r in range(3):
            _stream_write(flat, b + 4 * r, st[3 * r, i])  # type: ignore[call-arg]
            _stream_write(flat, b + 4 * r + 1, st[3 * r + 1, i])  # type: ignore[call-arg]
            _stream_write(flat, b + 4 * r + 2, st[3 * r + 2, i])  # type: ignore[call-arg]
            _stream_write(flat, b + 4 * r + 3, st[9 + r, i])  # type: ignore[call-arg]
        for t in range(12, 15):
            _stream_write(flat, b + t, 0.0)  # type: ignore[call-arg]
        _stream_write(flat, b + 15, 1.0)  # type: ignore[call-arg]


@njit(inline="always")
def _put_pose(o, T):  # type: ignore[no-untyped-def]
    """o (4, 4) = the pose T (12-tuple: R row-major, then p) as a homogeneous matrix."""
    o[0, 0], o[0, 1], o[0, 2], o[0, 3] = T[0], T[1], T[2], T[9]
    o[1, 0], o[1, 1], o[1, 2], o[1, 3] = T[3], T[4], T[5], T[10]
    o[2, 0], o[2, 1], o[2, 2], o[2, 3] = T[6], T[7], T[8], T[11]
    o[3, 0] = o[3, 1] = o[3, 2] = 0.0
    o[3, 3] = 1.0


@njit(inline="always", fastmath={"contract"})
def _screw(J, col, ux, uy, uz, dx, dy, dz):  # type: ignore[no-untyped-def]
    """Column col of J (6, P) = [u × d; u]: a rotation about the axis u, d the lever from
    a point on the axis to the measuring point."""
    J[0, col] = uy * dz - uz * dy
    J[1, col] = uz * dx - ux * dz
    J[2, col] = ux * dy - uy * dx
    J[3, col], J[4, col], J[5, col] = ux, uy, uz


@njit(inline="always", fastmath={"contract"})
def _write_pose(o, T, tl):  # type: ignore[no-untyped-def]
    """o (4, 4) = T · tool for the pose T (12-tuple) and the tool tl (12-vector)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = T
    for col in range(3):
        o[0, col] = r00 * tl[col] + r01 * tl[3 + col] + r02 * tl[6 + col]
        o[1, col] = r10 * tl[col] + r11 * tl[3 + col] + r12 * tl[6 + col]
        o[2, col] = r20 * tl[col] + r21 * tl[3 + col] + r22 * tl[6 + col]
        o[3, col] = 0.0
    o[0, 3] = r00 * tl[9] + r01 * tl[10] + r02 * tl[11] + px
    o[1, 3] = r10 * tl[9] + r11 * tl[10] + r12 * tl[11] + py
    o[2, 3] = r20 * tl[9] + r21 * tl[10] + r22 * tl[11] + pz
    o[3, 3] = 1.0


@njit(cache=True, nogil=True, fastmath={"contract"})
def fk_mdh(q, rows, ends, out):  # type: ignore[no-untyped-def]
    """Poses out (N, 4, 4) = base · Π rows(q) · tool for joint variables q (N, n) [rad, m].

    The constants have a leading robot axis R (``rows`` (R, n, ROW), ``ends`` (R, 2, 12),
    see above); poses come in R equal contiguous blocks, block r moved by robot r
    (R = 1: one robot for all)."""
    N, n = q.shape
    G = N // rows.shape[0]
    if G < SMALL:
        for k in range(N):
            r = k // G
            _write_pose(out[k], _chain_one(q[k], rows[r], ends[r, 0]), ends[r, 1])
        return
    qt = np.empty((n, BLOCK))
    st = np.empty((12, BLOCK))
    rec = np.empty((0, 6, BLOCK))
    flat = out.reshape((out.size,))
    for r in range(rows.shape[0]):
        for k0 in range(r * G, (r + 1) * G, BLOCK):
            m = min(BLOCK, (r + 1) * G - k0)
            _chain_block(q, k0, m, rows[r], ends[r, 0], qt, st, rec, flat, 16)
            for i in range(m):
                _write_pose(out[k0 + i], _load(st, i), ends[r, 1])


@njit(cache=True, nogil=True, fastmath={"contract"})
def fk_one_mdh(q, chain, out):  # type: ignore[no-untyped-def]
    """Pose out (4, 4) of one configuration q (n,): the chain of :func:`rx6_mdh` (six
    revolute rows with β = 0) or of :func:`fk_mdh`'s few-pose path, without the batch's
    views (per-call costs dominate one pose), for one robot's
    constants in one array ``chain`` (n + 2, ROW) = [rows, base, end] (the last two as
    12-vectors; ``chain[n, ONE_RX6]`` 1 for the six-row chain). The caller allocates
    ``out``: NumPy's allocation is cheaper than boxing an array numba allocated."""
    n = q.shape[0]
    if chain[n, ONE_RX6] != 0.0:  # as rx6_mdh runs it: the same numbers as a batch
        C = (_rx_constants(chain[:6]), _start12(chain[7]))
        # no records: ``none`` is False here (n == 6), so the view of out that stands in
        # for the records' array is never written; False and 0 as values, not literals, as
        # in _rx6_block (one compilation of _rx_chain)
        none, first = n != 6, n - 6
        T = _rx_chain(_start12(chain[6]), C, q[0], q[1], q[2], q[3], q[4], q[5],
                      out.reshape((1, 4, 4)), first, none)
        _put_pose(out, T)
        return
    _write_pose(out, _chain_one(q, chain[:n], chain[n]), chain[n + 1])


@njit(cache=True, nogil=True, fastmath={"contract"})
def fk_positions_mdh(q, rows, ends, out):  # type: ignore[no-untyped-def]
    """Positions out (N, 3) [m] of the tool point, as :func:`fk_mdh` without rotations."""
    N, n = q.shape
    G = N // rows.shape[0]
    qt = np.empty((n, BLOCK))
    st = np.empty((12, BLOCK))
    rec = np.empty((0, 6, BLOCK))
    none = np.empty(0)  # 24 bytes a pose: not worth a prefetch each (size 0: none)
    for r in range(rows.shape[0]):
        tl = ends[r, 1]
        for k0 in range(r * G, (r + 1) * G, BLOCK):
            m = min(BLOCK, (r + 1) * G - k0)
            _chain_block(q, k0, m, rows[r], ends[r, 0], qt, st, rec, none, 0)
            for i in range(m):
                for row in range(3):
                    out[k0 + i, row] = (st[3 * row, i] * tl[9] + st[3 * row + 1, i] * tl[10]
                                        + st[3 * row + 2, i] * tl[11] + st[9 + row, i])


@njit(cache=True, nogil=True, fastmath={"contract"})
def jacobian_mdh(q, rows, ends, out):  # type: ignore[no-untyped-def]
    """Geometric Jacobians out (N, 6, n) at the tool point, base frame: rows vx, vy, vz,
    ωx, ωy, ωz; column j = [z_j × (p − o_j); z_j] for a revolute joint and [z_j; 0] for
    a prismatic one, with z_j, o_j the axis and origin of MDH frame j (the axis of
    joint j). Constants per robot as in :func:`fk_mdh`."""
    N, n = q.shape
    G = N // rows.shape[0]
    qt = np.empty((n, BLOCK))
    st = np.empty((12, BLOCK))
    rec = np.empty((n, 6, BLOCK))
    flat = out.reshape((out.size,))
    for r in range(rows.shape[0]):
        tl = ends[r, 1]
        for k0 in range(r * G, (r + 1) * G, BLOCK):
            m = min(BLOCK, (r + 1) * G - k0)
            _chain_block(q, k0, m, rows[r], ends[r, 0], qt, st, rec, flat, 6 * n)
            for i in range(m):
                ex = st[0, i] * tl[9] + st[1, i] * tl[10] + st[2, i] * tl[11] + st[9, i]
                ey = st[3, i] * tl[9] + st[4, i] * tl[10] + st[5, i] * tl[11] + st[10, i]
                ez = st[6, i] * tl[9] + st[7, i] * tl[10] + st[8, i] * tl[11] + st[11, i]
                J = out[k0 + i]
                for j in range(n):
                    zx, zy, zz = rec[j, 0, i], rec[j, 1, i], rec[j, 2, i]
                    if rows[r, j, 13] != 0.0:
                        J[0, j], J[1, j], J[2, j] = zx, zy, zz
                        J[3, j] = J[4, j] = J[5, j] = 0.0
                        continue
                    _screw(J, j, zx, zy, zz, ex - rec[j, 3, i], ey - rec[j, 4, i],
                           ez - rec[j, 5, i])


@njit(cache=True, nogil=True, fastmath={"contract"})
def gravity_torques_mdh(q, off, M, pA, slide, base, mass, cog_all, load_mass, lp_all, g, out):  # type: ignore[no-untyped-def]
    """Joint torques out (N, n) [N·m] of gravity g (3,) [m/s²] on link masses (n,) [kg]
    at centres cog (R, n, 3) [m] in the MDH link frames, plus a load of ``load_mass``
    at ``load_point`` (R, 3) in the last MDH frame: τ_j = z_j · Σ_{i≥j} (c_i − o_j) × m_i g
    for a revolute joint, the force along its axis f_j = z_j · Σ_{i≥j} m_i g [N] for a
    prismatic one. Constants per robot as in :func:`fk_mdh`."""
    N, n = q.shape
    G = N // off.shape[0]
    qt = np.empty((n, BLOCK))
    st = np.empty((12, BLOCK))
    zoc = np.empty((n, 9, BLOCK))  # axis z_j, origin o_j, centre of gravity c_j (world)
    acc = np.empty((6, BLOCK))  # force and moment about the base origin of links ≥ j
    for r in range(off.shape[0]):
        cog = cog_all[r]
        load_point = lp_all[r]
        b = base[r]
        for k0 in range(r * G, (r + 1) * G, BLOCK):
            m = min(BLOCK, (r + 1) * G - k0)
            for i in range(m):
                for j in range(n):
                    qt[j, i] = q[k0 + i, j]
                _store(st, i, _start(b))
            for j in range(n):
                Mj = M[r, j]
                pa0, pa1, pa2, offj = pA[r, j, 0], pA[r, j, 1], pA[r, j, 2], off[r, j]
                x = qt[j]
                m9 = (Mj[0, 0], Mj[0, 1], Mj[0, 2], Mj[1, 0], Mj[1, 1], Mj[1, 2],
                      Mj[2, 0], Mj[2, 1], Mj[2, 2])
                if slide[j]:
                    _slide_block(st, m, x, offj, m9, pa0, pa1, pa2)
                elif Mj[0, 0] == 1.0 and Mj[0, 2] == 0.0:
                    _turn_rx_block(st, m, x, offj, Mj[1, 1], Mj[2, 1], pa0, pa1, pa2)
                else:
                    _turn_m_block(st, m, x, offj, m9, pa0, pa1, pa2)
                rec = zoc[j]
                g0, g1, g2 = cog[j, 0], cog[j, 1], cog[j, 2]
                for i in range(m):
                    rec[0, i], rec[1, i], rec[2, i] = st[2, i], st[5, i], st[8, i]
                    rec[3, i], rec[4, i], rec[5, i] = st[9, i], st[10, i], st[11, i]
                    rec[6, i] = st[0, i] * g0 + st[1, i] * g1 + st[2, i] * g2 + st[9, i]
                    rec[7, i] = st[3, i] * g0 + st[4, i] * g1 + st[5, i] * g2 + st[10, i]
                    rec[8, i] = st[6, i] * g0 + st[7, i] * g1 + st[8, i] * g2 + st[11, i]
            f0, f1, f2 = load_mass * g[0], load_mass * g[1], load_mass * g[2]
            for i in range(m):
                T = _load(st, i)
                lx = T[0] * load_point[0] + T[1] * load_point[1] + T[2] * load_point[2] + T[9]
                ly = T[3] * load_point[0] + T[4] * load_point[1] + T[5] * load_point[2] + T[10]
                lz = T[6] * load_point[0] + T[7] * load_point[1] + T[8] * load_point[2] + T[11]
                acc[0, i], acc[1, i], acc[2, i] = f0, f1, f2
                acc[3, i] = ly * f2 - lz * f1
                acc[4, i] = lz * f0 - lx * f2
                acc[5, i] = lx * f1 - ly * f0
            for j in range(n - 1, -1, -1):
                rec = zoc[j]
                wx, wy, wz = mass[j] * g[0], mass[j] * g[1], mass[j] * g[2]
                for i in range(m):
                    cx, cy, cz = rec[6, i], rec[7, i], rec[8, i]
                    fx, fy, fz = acc[0, i] + wx, acc[1, i] + wy, acc[2, i] + wz
                    mx = acc[3, i] + (cy * wz - cz * wy)
                    my = acc[4, i] + (cz * wx - cx * wz)
                    mz = acc[5, i] + (cx * wy - cy * wx)
                    acc[0, i], acc[1, i], acc[2, i] = fx, fy, fz
                    acc[3, i], acc[4, i], acc[5, i] = mx, my, mz
                if slide[j]:
                    for i in range(m):
                        out[k0 + i, j] = (rec[0, i] * acc[0, i] + rec[1, i] * acc[1, i]
                                          + rec[2, i] * acc[2, i])
                    continue
                for i in range(m):
                    fx, fy, fz = acc[0, i], acc[1, i], acc[2, i]
                    ox, oy, oz = rec[3, i], rec[4, i], rec[5, i]
                    ax = acc[3, i] - (oy * fz - oz * fy)
                    ay = acc[4, i] - (oz * fx - ox * fz)
                    az = acc[5, i] - (ox * fy - oy * fx)
                    out[k0 + i, j] = rec[0, i] * ax + rec[1, i] * ay + rec[2, i] * az


ID_BLOCK = 32  # poses per block of the identification kernel (≤ BLOCK; its frames stay in L1)


@njit(nogil=True, fastmath={"contract"})
def _turn(J, k, col, ux, uy, uz, dx, dy, dz):  # type: ignore[no-untyped-def]
    """Column col of J[k] (6, P): :func:`_screw`."""
    _screw(J[k], col, ux, uy, uz, dx, dy, dz)


@njit(nogil=True, fastmath={"contract"})
def _slide(J, k, col, ux, uy, uz):  # type: ignore[no-untyped-def]
    """Column col of J[k] (6, P) = [u; 0]: a translation along u."""
    J[k, 0, col], J[k, 1, col], J[k, 2, col] = ux, uy, uz
    J[k, 3, col] = J[k, 4, col] = J[k, 5, col] = 0.0


@njit(cache=True, nogil=True, fastmath={"contract"})
def identification_chain(q, rows, ends, groups, fixed, out, stream):  # type: ignore[no-untyped-def]
    """Derivatives out (N, 6, P) of the measuring-point pose with respect to each
    kinematic parameter, for joint variables q (N, n).

    The chain is the FK chain of one robot (``rows`` (n, ROW), ``ends`` (2, 12) =
    [base, tool], as in :func:`fk_mdh`), with MDH frames F_0 = base, F_1 … F_n. Each
    parameter is one elementary motion, so its column is a screw: ``[u × (p − o); u]``
    for a rotation about the axis u through o, ``[u; 0]`` for a translation along u,
    p the measuring point. Joint parameters come in one group per frame F_k
    (``groups`` (n + 1, 8) = [cos α, sin α, a, then the output columns of α, a, β,
    θ, d], −1 for none): α turns about x_k through o_k, a slides along x_k, β turns
    about cos α · y_k + sin α · z_k through o_k + a x_k, and θ (about) and d (along)
    take the z axis of F_{k+1} through that same point. ``fixed`` (12, 4) = [axis,
    column] of the base's x, y, z, rx, ry, rz (world axes; the rotations through
    the base origin) and of the tool's (axes in F_n; the rotations through p).

    With ``stream`` (a result larger than the caches, see ``fk.streams``), each pose's
    result is made in a scratch (6, P) that stays in the cache and then written out in
    order by streaming stores (:func:`_stream_intrinsic`); else straight into out, its
    lines prefetched. The same numbers either way."""
    N, n = q.shape
    B = ID_BLOCK
    flat = out.reshape((out.size,))
    size = 6 * out.shape[2]  # entries per pose
    one = np.empty((1, 6, out.shape[2]))  # the scratch of one pose's result
    one_flat = one.reshape((size,))
    qt = np.empty((n, B))
    st = np.empty((12, BLOCK))
    fr = np.empty((n + 1, 12, B))  # F_0 (the base) … F_n
    J = one if stream else out  # where each pose's result is made
    start, tl = ends[0], ends[1]
    for t in range(12):
        for i in range(B):
            fr[0, t, i] = start[t]
    for k0 in range(0, N, B):
        m = min(B, N - k0)
        _chain_block(q, k0, m, rows, start, qt, st, fr[1:], flat, 0 if stream else size)
        last = fr[n]
        for i in range(m):
            k = 0 if stream else k0 + i
            r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = _load(last, i)
            ex = r00 * tl[9] + r01 * tl[10] + r02 * tl[11] + px  # the measuring point p
            ey = r10 * tl[9] + r11 * tl[10] + r12 * tl[11] + py
            ez = r20 * tl[9] + r21 * tl[10] + r22 * tl[11] + pz
            for f in range(12):
                col = int(fixed[f, 3])
                cx, cy, cz = fixed[f, 0], fixed[f, 1], fixed[f, 2]
                if f < 6:  # a world axis; the rotations through the base origin
                    ux, uy, uz = cx, cy, cz
                    dx, dy, dz = ex - start[9], ey - start[10], ez - start[11]
                else:  # an axis of F_n; the rotations through p itself
                    ux = r00 * cx + r01 * cy + r02 * cz
                    uy = r10 * cx + r11 * cy + r12 * cz
                    uz = r20 * cx + r21 * cy + r22 * cz
                    dx = dy = dz = 0.0
                if f % 6 < 3:
                    _slide(J, k, col, ux, uy, uz)
                else:
                    _turn(J, k, col, ux, uy, uz, dx, dy, dz)
            for g in range(n + 1):
                xx, xy, xz = fr[g, 0, i], fr[g, 3, i], fr[g, 6, i]
                px, py, pz = fr[g, 9, i], fr[g, 10, i], fr[g, 11, i]
                ca, sa, a = groups[g, 0], groups[g, 1], groups[g, 2]
                yx = ca * fr[g, 1, i] + sa * fr[g, 2, i]  # y_k turned by α
                yy = ca * fr[g, 4, i] + sa * fr[g, 5, i]
                yz = ca * fr[g, 7, i] + sa * fr[g, 8, i]
                h = min(g + 1, n)  # F_n has no next frame, nor θ, d columns
                zx, zy, zz = fr[h, 2, i], fr[h, 5, i], fr[h, 8, i]
                ox, oy, oz = px + a * xx, py + a * xy, pz + a * xz  # o_k + a x_k
                for slot in range(5):  # α, a, β, θ, d
                    col = int(groups[g, 3 + slot])
                    if col < 0:
                        continue
                    if slot == 1:
                        _slide(J, k, col, xx, xy, xz)
                    elif slot == 4:
                        _slide(J, k, col, zx, zy, zz)
                    elif slot == 0:
                        _turn(J, k, col, xx, xy, xz, ex - px, ey - py, ez - pz)
                    elif slot == 2:
                        _turn(J, k, col, yx, yy, yz, ex - ox, ey - oy, ez - oz)
                    else:
                        _turn(J, k, col, zx, zy, zz, ex - ox, ey - oy, ez - oz)
            if stream:
                _stream_out(flat, (k0 + i) * size, one_flat, size)
    if stream:
        _stream_fence()  # type: ignore[call-arg]
