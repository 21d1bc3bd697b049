"""Kinematics throughput: robometry against roboticstoolbox-python and pinocchio.

Usage (one command; rerun it on a quiet machine for figures to quote)::

    python benchmarks/bench_kinematics.py [--n 100000] [--rounds 7] [--out benchmarks/RESULTS.md]

For the ABB IRB 1410 and the UR5, in one run:

1. **Batched FK and Jacobians, interleaved**: every round times each route once, in
   turn — robometry ``fk`` (fresh result, ``out=``, positions only, all cores),
   RTB's compiled ``ets().eval`` (batched, same N), pinocchio
   ``forwardKinematics`` + ``updateFramePlacements`` in a Python loop over a subset,
   robometry's geometric and identification Jacobians (fresh result, ``out=``, all
   cores; the identification kernel also without its streaming stores, their A/B) —
   and the physical limits on this machine: the vectorised sin/cos alone (6 pairs per
   6-axis pose; also on all cores, what they give arithmetic that touches no memory,
   against which FK's threaded speed-up reads) and writing the (N, 4, 4), (N, 6, 6) and
   (N, 6, P) results' memory (a flat loop; the last also into a fresh array, whose pages
   the system must first supply, as for every fresh result). Min and median over the
   rounds; every route's result is checked against robometry's NumPy chain
   (``link_frames``), the residual shown.
2. **One pose per call**: ``robot.fk(q)`` against pinocchio's per-call FK with the frame
   update and RTB ``ets().eval(q)``, interleaved, min and median of rounds of 200 calls.
3. Closed-form and numerical IK against RTB's C++ ``ik_LM`` (best of repeats).

numba, BLAS and OpenMP run one thread except for the "all cores" route.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.pop("ROBOMETRY_THREADS", None)  # one thread unless a route asks for more

import argparse  # noqa: E402
import datetime as dt  # noqa: E402
import importlib  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

import robometry  # noqa: E402
from robometry.kinematics import (  # noqa: E402
    _kernels,
    _threads,
    fk,
    geometric_jacobian,
    identification_jacobian,
    joint_axes,
    link_frames,
)
from robometry.kinematics import jacobian as jacobian_module  # noqa: E402
from robometry.kinematics.fk import last_level_cache_bytes  # noqa: E402
from robometry.robot import RobotModel  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import pinocchio as pin
    import roboticstoolbox as rtb
    import spatialmath

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_crosscheck import pin_robot  # noqa: E402  (the pinocchio chain the tests check)
from timing import cpu_model, interleaved, save_results  # noqa: E402

warnings.filterwarnings("ignore")

ROBOTS = ("abb-irb1410", "ur5")
SEED = 20260101


# --- helpers ------------------------------------------------------------------------
@dataclass
class Row:
    """One line of the results table."""

    robot: str
    metric: str
    ours: str
    peer: str
    ratio: str
    target: str
    met: bool | None


def best_time(fn: Callable[[], Any], repeats: int, min_total_s: float = 1.0,
              max_repeats: int = 50) -> float:
    """Best wall time [s] of at least ``repeats`` calls of ``fn`` after one warm-up call,
    repeating further (up to ``max_repeats``) until ``min_total_s`` has been spent, so
    that a busy moment on a shared machine is less likely to spoil the minimum."""
    fn()
    times: list[float] = []
    while len(times) < repeats or (sum(times) < min_total_s and len(times) < max_repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def fmt_rate(rate: float) -> str:
    """A rate in /s with an SI prefix."""
    if rate >= 1e6:
        return f"{rate / 1e6:.2f} M/s"
    if rate >= 1e3:
        return f"{rate / 1e3:.1f} k/s"
    return f"{rate:.0f} /s"


def rtb_robot(model: RobotModel) -> Any:
    """roboticstoolbox ``DHRobot`` from robometry's table (as in tests/test_crosscheck.py)."""
    if np.any(model.beta != 0.0):
        raise ValueError(f"{model.name}: RTB's D-H links have no Hayati beta")
    link = rtb.RevoluteMDH if model.convention == "mdh" else rtb.RevoluteDH
    links = [
        link(d=d, a=a, alpha=alpha, offset=theta, qlim=[lo, hi])
        for theta, d, a, alpha, lo, hi in zip(
            model.theta, model.d, model.a, model.alpha, model.q_min, model.q_max, strict=True
        )
    ]
    robot = rtb.DHRobot(links, name=model.name)
    robot.base = spatialmath.SE3(model.base_T, check=False)
    robot.tool = spatialmath.SE3(model.tool_T, check=False)
    return robot


def load_ik() -> Any | None:
    """robometry.kinematics.ik if it is importable and has ``ik_all``/``ik_numeric``."""
    try:
        ik = importlib.import_module("robometry.kinematics.ik")
    except Exception as exc:  # any import failure means "not available yet"
        print(f"  (ik import failed: {type(exc).__name__}: {exc})")
        return None
    if not (hasattr(ik, "ik_all") and hasattr(ik, "ik_numeric")):
        print("  (ik module lacks ik_all/ik_numeric)")
        return None
    return ik


def thread_info() -> str:
    """Thread settings of numba and, when threadpoolctl is installed, of BLAS/OpenMP."""
    parts = [f"numba threads {numba.get_num_threads()}"]
    try:
        from threadpoolctl import threadpool_info  # type: ignore[import-not-found]
    except ImportError:
        parts.append("threadpoolctl not installed (BLAS pools not listed)")
    else:
        for pool in threadpool_info():
            parts.append(
                f"{pool.get('internal_api', '?')} ({pool.get('user_api', '?')}) "
                f"threads {pool.get('num_threads', '?')}"
            )
    env = ", ".join(f"{v}={os.environ.get(v)}" for v in
                    ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                     "MKL_NUM_THREADS"))
    return "; ".join(parts) + f"; env {env}"


# --- benchmarks -----------------------------------------------------------------------

@njit(cache=True, nogil=True, fastmath={"contract"})
def _sincos_only(x, out):  # type: ignore[no-untyped-def]
    """sin + cos of every angle x (M,) with the kernels' polynomial, out (M,) = s + c
    (one flat loop LLVM vectorises, as in the FK kernel: the trig-only rate)."""
    for k in range(x.shape[0]):
        s, c = _kernels._sincos(x[k])
        out[k] = s + c


@njit(cache=True, nogil=True)
def _fill(out):  # type: ignore[no-untyped-def]
    """out[...] = 1 in one flat loop: the write-only rate of a result of out's size."""
    flat = out.reshape(-1)
    for k in range(flat.shape[0]):
        flat[k] = 1.0


def pose_residual(T: np.ndarray, ref: np.ndarray) -> float:
    """Largest |ΔT| entry [m or 1] between poses (..., 4, 4) or positions (..., 3)."""
    return float(np.abs(T - (ref if T.shape == ref.shape else ref[..., :3, 3])).max())


def bench_batched(name: str, model: RobotModel, ets: Any, Q: np.ndarray, rounds: int
                  ) -> list[Row]:
    """Section 1: batched FK and Jacobians, every route interleaved in each round."""
    n = len(Q)
    cores = _threads.available_cores()
    n_pin, n_id = min(n, 5000), min(n, 20000)
    pm, data, frame = pin_robot(model)
    ref = link_frames(model, Q)[:, -1] @ model.tool_T
    out = np.empty((n, 4, 4))
    pos = np.empty((n, 3))
    n_par = len(model.parameter_names)
    jac_out = np.empty((n, 6, model.n_joints))
    id_out = np.empty((n_id, 6, n_par))
    prog = jacobian_module._program(model)
    key_cached = "identification Jacobian out=, not streamed"
    angles = (Q + model.theta).ravel()
    trig = np.empty_like(angles)
    # a calibrated model with Hayati's β on joint 3 runs the general block path, the
    # nominal one (six revolute rows with β = 0) the six-row register path
    general = model.with_parameters(beta3=1e-9)

    def pin_loop() -> np.ndarray:
        res = np.empty((n_pin, 4, 4))
        for k in range(n_pin):
            pin.forwardKinematics(pm, data, Q[k])
            pin.updateFramePlacements(pm, data)
            res[k] = data.oMf[frame].homogeneous
        return res

    routes: dict[str, Callable[[], Any]] = {
        "fk": lambda: fk(model, Q),
        "fk out=": lambda: fk(model, Q, out=out),
        "fk positions out=": lambda: fk(model, Q, positions=True, out=pos),
        f"fk out=, {cores} threads": lambda: fk(model, Q, out=out, threads=cores),
        "fk out=, general path (β3 ≠ 0)": lambda: fk(general, Q, out=out),
        "fk positions out=, general path (β3 ≠ 0)": lambda: fk(general, Q, positions=True,
                                                                out=pos),
        "RTB ets().eval": lambda: ets.eval(Q),
        "pinocchio loop": pin_loop,
        "geometric Jacobian": lambda: geometric_jacobian(model, Q),
        "geometric Jacobian out=": lambda: geometric_jacobian(model, Q, out=jac_out),
        "geometric Jacobian, general path (β3 ≠ 0)": lambda: geometric_jacobian(general, Q),
        f"geometric Jacobian, {cores} threads": lambda: geometric_jacobian(model, Q,
                                                                            threads=cores),
        "identification Jacobian": lambda: identification_jacobian(model, Q[:n_id]),
        "identification Jacobian out=": lambda: identification_jacobian(model, Q[:n_id],
                                                                        out=id_out),
        # A/B: the same kernel into the same out=, written through the caches
        key_cached: lambda: _kernels.identification_chain(
            Q[:n_id], prog.rows, prog.ends, prog.groups, prog.fixed, id_out, False),
        f"identification Jacobian out=, {cores} threads": lambda: identification_jacobian(
            model, Q[:n_id], out=id_out, threads=cores),
        # a calibration's size: the result (2 MB) stays in the cache
        "identification Jacobian out=, 10 × 1000 poses": lambda: [identification_jacobian(
            model, Q[:1000], out=id_out[:1000]) for _ in range(10)],
        "limit: sin+cos alone": lambda: _sincos_only(angles, trig),
        f"limit: sin+cos alone, {cores} threads": lambda: _threads.run_slices(
            lambda a, b: _sincos_only(angles[a:b], trig[a:b]), len(angles), cores),
        "limit: write (N,4,4)": lambda: out.fill(0.0),
        "limit: write (N,6,6)": lambda: _fill(jac_out),
        "limit: write (N,6,P)": lambda: _fill(id_out),
        "limit: write (N,6,P), fresh array": lambda: _fill(np.empty(id_out.shape)),
    }
    work = {"pinocchio loop": n_pin}
    work.update({k: n_id for k in routes if "identification" in k or "(N,6,P)" in k})
    work["identification Jacobian out=, 10 × 1000 poses"] = 10_000
    residual = {
        "fk": pose_residual(fk(model, Q), ref),
        "fk out=": pose_residual(fk(model, Q, out=np.empty((n, 4, 4))), ref),
        "fk positions out=": pose_residual(fk(model, Q, positions=True), ref),
        f"fk out=, {cores} threads": pose_residual(fk(model, Q, threads=cores), ref),
        "RTB ets().eval": pose_residual(ets.eval(Q), ref),
        "fk out=, general path (β3 ≠ 0)": pose_residual(
            fk(general, Q), link_frames(general, Q)[:, -1] @ general.tool_T),
        "fk positions out=, general path (β3 ≠ 0)": pose_residual(
            fk(general, Q, positions=True), link_frames(general, Q)[:, -1] @ general.tool_T),
        "pinocchio loop": pose_residual(pin_loop(), ref[:n_pin]),
    }
    Jg = geometric_jacobian(model, Q[:500])
    J_pin = np.stack([pin.computeFrameJacobian(pm, data, q, frame,
                                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                      for q in Q[:500]])
    residual["geometric Jacobian"] = float(np.abs(Jg - J_pin).max())
    residual["geometric Jacobian out="] = float(np.abs(  # the whole batch: streamed
        geometric_jacobian(model, Q, out=jac_out)[:500] - J_pin).max())
    axes, origins = joint_axes(general, Q[:500])  # [z_j × (p − o_j); z_j] from NumPy
    lever = fk(general, Q[:500])[:, None, :3, 3] - origins
    J_ref = np.concatenate([np.swapaxes(np.cross(axes, lever), 1, 2), np.swapaxes(axes, 1, 2)], 1)
    residual["geometric Jacobian, general path (β3 ≠ 0)"] = float(
        np.abs(geometric_jacobian(general, Q[:500]) - J_ref).max())
    residual[f"geometric Jacobian, {cores} threads"] = float(
        np.abs(geometric_jacobian(model, Q, threads=cores) - geometric_jacobian(model, Q)).max())
    J_id = identification_jacobian(model, Q[:n_id])
    residual["identification Jacobian out="] = float(np.abs(
        identification_jacobian(model, Q[:n_id], out=np.empty_like(J_id)) - J_id).max())
    _kernels.identification_chain(Q[:n_id], prog.rows, prog.ends, prog.groups, prog.fixed,
                                  id_out, False)
    residual[key_cached] = float(np.abs(id_out - J_id).max())
    residual[f"identification Jacobian out=, {cores} threads"] = float(np.abs(
        identification_jacobian(model, Q[:n_id], threads=cores) - J_id).max())
    times = interleaved(routes, rounds)
    print(f"\n== {name}: batched, N = {n}, {rounds} interleaved rounds ==")
    rows: list[Row] = []
    rate = {k: work.get(k, n) / min(v) for k, v in times.items()}
    for key, v in times.items():
        m = work.get(key, n)
        res = residual.get(key)
        res_text = "" if res is None else f"; residual {res:.1e}"
        if key.startswith("limit: sin+cos alone"):
            what = f"{6 * n / min(v) / 1e6:.0f} M sin+cos pairs/s → {fmt_rate(rate[key])} " \
                   "poses (6 pairs per pose)"
        elif key.startswith("limit: write"):
            size = {"(N,4,4)": 128, "(N,6,6)": 48 * model.n_joints}.get(key[13:20], 48 * n_par)
            what = f"{size * m / min(v) / 1e9:.1f} GB/s → {fmt_rate(rate[key])} poses"
        else:
            what = f"min {fmt_rate(m / min(v))}, median {fmt_rate(m / float(np.median(v)))}"
        print(f"  {key:34s} {what}{res_text}")
        label = key if m == n or "×" in key else f"{key} (N = {m})"
        rows.append(Row(name, label, what + res_text, "", "", "", None))
    one = rate["fk out="]
    targets = [
        ("FK one thread, N = 1e5, out= (poses/s)", one, "≥ 18 M/s", one >= 18e6),
        ("FK one thread vs RTB `ets().eval`", one / rate["RTB ets().eval"], "≥ 15×",
         one / rate["RTB ets().eval"] >= 15),
        ("FK fresh result vs RTB `ets().eval`", rate["fk"] / rate["RTB ets().eval"], "≥ 15×",
         rate["fk"] / rate["RTB ets().eval"] >= 15),
        (f"FK {cores} threads vs one", rate[f"fk out=, {cores} threads"] / one,
         "≥ 1.7× on 2 free cores", rate[f"fk out=, {cores} threads"] / one >= 1.7),
        ("geometric Jacobian, one thread (/s)", rate["geometric Jacobian"], "≥ 10 M/s",
         rate["geometric Jacobian"] >= 10e6),
        ("geometric Jacobian, one thread, out= (/s)", rate["geometric Jacobian out="],
         "≥ 10 M/s", rate["geometric Jacobian out="] >= 10e6),
        ("identification Jacobian, one thread, fresh result (/s)",
         rate["identification Jacobian"], "≥ 3 M/s", rate["identification Jacobian"] >= 3e6),
        ("identification Jacobian, one thread, out= (/s)",
         rate["identification Jacobian out="], "≥ 3 M/s",
         rate["identification Jacobian out="] >= 3e6),
        ("identification Jacobian, one thread, out=, 1000 poses (result in cache) (/s)",
         rate["identification Jacobian out=, 10 × 1000 poses"], "≥ 3 M/s",
         rate["identification Jacobian out=, 10 × 1000 poses"] >= 3e6),
    ]
    trig_poses = rate["limit: sin+cos alone"]  # the 6 sin+cos pairs of a 6-axis pose
    # what the cores give pure arithmetic (no memory traffic), next to what FK gets
    rows.append(Row(name, f"limit: {cores} threads vs one, sin+cos alone",
                    f"{rate[f'limit: sin+cos alone, {cores} threads'] / trig_poses:.2f}× "
                    f"(FK out=: {rate[f'fk out=, {cores} threads'] / one:.2f}×)",
                    "", "", "", None))
    write_poses = rate["limit: write (N,4,4)"]
    rows.append(Row(name, "distance to the limits: FK one thread, out=",
                    f"{100 * one / trig_poses:.0f} % of the sin/cos-only rate, "
                    f"{100 * one / write_poses:.0f} % of the write-only rate", "", "", "", None))
    geo_limit = rate["limit: write (N,6,6)"]
    rows.append(Row(name, "distance to the limits: geometric Jacobian, one thread",
                    f"{100 * rate['geometric Jacobian'] / geo_limit:.0f} % of the write-only "
                    f"rate of its {48 * model.n_joints} B per pose ({fmt_rate(geo_limit)}), "
                    f"{100 * rate['geometric Jacobian'] / trig_poses:.0f} % of the "
                    "sin/cos-only rate", "", "", "", None))
    rows.append(Row(name, "identification Jacobian out=: streaming stores vs through the caches",
                    f"{rate['identification Jacobian out='] / rate[key_cached]:.2f}× (result "
                    f"{id_out.nbytes / 2**20:.0f} MiB, last-level cache "
                    f"{last_level_cache_bytes() / 2**20:.0f} MiB)", "", "", "", None))
    id_limit, id_fresh = rate["limit: write (N,6,P)"], rate["limit: write (N,6,P), fresh array"]
    rows.append(Row(name, "distance to the limits: identification Jacobian, one thread",
                    f"out=: {100 * rate['identification Jacobian out='] / id_limit:.0f} % of the "
                    f"write-only rate of its {48 * n_par} B per pose ({fmt_rate(id_limit)}); "
                    f"fresh result: {100 * rate['identification Jacobian'] / id_fresh:.0f} % of "
                    f"the rate of filling a fresh array ({fmt_rate(id_fresh)})", "", "", "",
                    None))
    for metric, value, target, met in targets:
        text = f"{value:.2f}×" if "vs" in metric else fmt_rate(value)
        rows.append(Row(name, metric, text, "", "", target, met))
    return rows


def bench_single_pose(name: str, model: RobotModel, ets: Any, q: np.ndarray, rounds: int
                      ) -> list[Row]:
    """Section 2: one pose per call, interleaved rounds of 200 calls."""
    pm, data, frame = pin_robot(model)

    def pin_one() -> Any:
        pin.forwardKinematics(pm, data, q)
        pin.updateFramePlacements(pm, data)
        return data.oMf[frame]

    calls = 200
    routes: dict[str, Callable[[], Any]] = {
        "robot.fk(q)": lambda: [model.fk(q) for _ in range(calls)],
        "pinocchio FK + frame update": lambda: [pin_one() for _ in range(calls)],
        "RTB ets().eval(q)": lambda: [ets.eval(q) for _ in range(calls)],
    }
    ref = link_frames(model, q)[-1] @ model.tool_T
    residual = {"robot.fk(q)": pose_residual(model.fk(q), ref),
                "pinocchio FK + frame update": pose_residual(pin_one().homogeneous, ref),
                "RTB ets().eval(q)": pose_residual(np.asarray(ets.eval(q)), ref)}
    times = interleaved(routes, max(rounds, 50))
    us = {k: 1e6 * min(v) / calls for k, v in times.items()}
    print(f"\n== {name}: one pose per call ==")
    rows: list[Row] = []
    for key, v in times.items():
        text = (f"min {us[key]:.2f} µs, median {1e6 * float(np.median(v)) / calls:.2f} µs; "
                f"residual {residual[key]:.1e}")
        print(f"  {key:30s} {text}")
        rows.append(Row(name, f"one pose: {key}", text, "", "", "", None))
    ratio = us["robot.fk(q)"] / us["pinocchio FK + frame update"]
    rows.append(Row(name, "one pose: robot.fk per call", f"{us['robot.fk(q)']:.2f} µs", "", "",
                    "≤ 3 µs", us["robot.fk(q)"] <= 3.0))
    rows.append(Row(name, "one pose: robot.fk / pinocchio (incl. frame update)", f"{ratio:.2f}×",
                    "", "", "≤ 3×", ratio <= 3.0))
    return rows

def bench_robot(name: str, n: int, repeats: int, rounds: int, n_peer_ik: int,
                ik: Any | None) -> list[Row]:
    """All measurements for one robot; prints as it goes and returns table rows."""
    model = robometry.load_robot(name)
    ets = rtb_robot(model).ets()
    rng = np.random.default_rng(SEED)
    Q = rng.uniform(model.q_min, model.q_max, size=(n, model.n_joints))
    rows: list[Row] = []
    print(f"\n== {name} (N = {n}) ==")

    rows += bench_batched(name, model, ets, Q, rounds)
    rows += bench_single_pose(name, model, ets, Q[0], rounds)
    T = model.fk(Q)
    if ik is None:
        print("c. closed-form IK: skipped: ik not available")
        print("d. numerical IK:   skipped: ik not available")
        return rows

    # c. closed-form IK, all branches, vs RTB ik_LM per pose
    sol = ik.ik_all(model, T, polish=False)
    q_all = np.asarray(sol.q)
    valid = np.asarray(sol.valid, dtype=bool)
    T_back = model.fk(np.where(valid[..., None], q_all, 0.0))
    perr = np.linalg.norm(T_back[..., :3, 3] - T[:, None, :3, 3], axis=-1)
    rerr = np.abs(T_back[..., :3, :3] - T[:, None, :3, :3]).max(axis=(-1, -2))
    max_perr = float(perr[valid].max()) if valid.any() else float("nan")
    max_rerr = float(rerr[valid].max()) if valid.any() else float("nan")
    # the configuration that generated each pose must be one of the valid branches
    dq = np.angle(np.exp(1j * (q_all - Q[:, None, :])))  # wrapped to (-pi, pi]
    recovered = np.any(valid & (np.abs(dq).max(axis=-1) < 1e-6), axis=1)
    mean_branches = float(valid.sum(axis=1).mean())
    t_ours = best_time(lambda: ik.ik_all(model, T, polish=False), repeats)
    r_ours = n / t_ours
    Tp = T[:n_peer_ik]

    def rtb_ik() -> list[Any]:
        return [ets.ik_LM(Tep) for Tep in Tp]

    rtb_sols = rtb_ik()
    rtb_success = float(np.mean([bool(s.success) for s in rtb_sols]))
    t_rtb = best_time(rtb_ik, repeats)
    r_rtb = n_peer_ik / t_rtb
    ratio = r_ours / r_rtb
    print(f"c. IK all    robometry {fmt_rate(r_ours):>12}  RTB ik_LM loop {fmt_rate(r_rtb):>12}  "
          f"ratio {ratio:5.1f}x  RTB success {100 * rtb_success:.1f} %")
    print(f"   ours: true q among the valid branches for {100 * recovered.mean():.3f} % of poses; "
          f"mean valid branches {mean_branches:.2f}; valid branches reproduce the pose to "
          f"{max_perr:.1e} m / {max_rerr:.1e} (rotation entries), polish=False")
    rows.append(Row(name, "closed-form IK, all branches, polish=False (poses/s)", fmt_rate(r_ours),
                    f"{fmt_rate(r_rtb)} (RTB C++ `ets().ik_LM` loop over {n_peer_ik}, scaled; "
                    f"success {100 * rtb_success:.1f} %)",
                    f"{ratio:.0f}×", "≥ 500 k/s and ≥ 30×", r_ours >= 5e5 and ratio >= 30.0))
    rows.append(Row(name, "closed-form IK: generating q among the valid branches",
                    f"{100 * recovered.mean():.3f} % of poses; {mean_branches:.2f} valid "
                    f"branches/pose; max pose error of valid branches {max_perr:.1e} m, "
                    f"{max_rerr:.1e} (rotation)", "", "", "100 % (diagnostic)",
                    bool(recovered.all())))

    # d. batched numerical IK from noisy seeds
    q0 = Q + rng.normal(0.0, 0.1, size=Q.shape)
    q_num, conv = ik.ik_numeric(model, T, q0)
    q_num = np.asarray(q_num)
    conv = np.asarray(conv, dtype=bool)
    T_num = model.fk(q_num)
    res = np.linalg.norm(T_num[..., :3, 3] - T[..., :3, 3], axis=-1)
    rres = np.abs(T_num[..., :3, :3] - T[..., :3, :3]).max(axis=(-1, -2))
    max_res = float(res[conv].max()) if conv.any() else float("nan")
    max_rres = float(rres[conv].max()) if conv.any() else float("nan")
    t_ours = best_time(lambda: ik.ik_numeric(model, T, q0), repeats)
    r_ours = n / t_ours
    print(f"d. IK num    robometry {fmt_rate(r_ours):>12}  converged {100 * conv.mean():.2f} %  "
          f"max residual (converged) {max_res:.3g} m, {max_rres:.3g} (rotation entries)")
    rows.append(Row(name, "numerical IK, batched, seeds q + N(0, 0.1 rad) (solves/s)",
                    f"{fmt_rate(r_ours)}; converged {100 * conv.mean():.2f} %; "
                    f"max residual {max_res:.3g} m, {max_rres:.3g} (rotation)", "", "",
                    "≥ 20 k/s, residual ≤ 1e-10 m", r_ours >= 2e4 and max_res <= 1e-10))
    return rows


def write_results(path: Path, rows: list[Row], header: dict[str, str]) -> None:
    """Write the Markdown report: the tables, then the notes of the file it replaces."""
    lines = ["# Kinematics benchmark results", ""]
    lines += [f"- **{k}**: {v}" for k, v in header.items()]
    lines += ["", "All numbers below are computed by `benchmarks/bench_kinematics.py`.", ""]
    lines += ["| robot | metric | robometry | peer | ratio | target | met? |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        met = "n/a" if r.met is None else ("yes" if r.met else "**no**")
        lines.append(f"| {r.robot} | {r.metric} | {r.ours} | {r.peer} | {r.ratio} | "
                     f"{r.target} | {met} |")
    save_results(path, "\n".join(lines))  # the notes after the tables kept


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=100_000, help="batch size N")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/RESULTS.md"))
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (best is kept)")
    parser.add_argument("--rounds", type=int, default=7,
                        help="interleaved rounds of the FK/Jacobian routes (min and median)")
    parser.add_argument("--peer-ik", type=int, default=500, help="poses for RTB's ik_LM loop")
    args = parser.parse_args(argv)
    if args.repeats < 5 or args.rounds < 5:
        parser.error("--repeats and --rounds must be at least 5")

    started = dt.datetime.now(dt.UTC)
    threads = thread_info()
    print(f"threads: {threads}")
    ik = load_ik()
    rows: list[Row] = []
    for name in ROBOTS:
        rows += bench_robot(name, args.n, args.repeats, args.rounds, min(args.peer_ik, args.n),
                            ik)

    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    header = {
        "date (UTC)": started.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": f"{cpu_model()}; nproc {os.cpu_count()} (usable {affinity}); "
                   f"{platform.system()} {platform.machine()}",
        "versions": f"Python {platform.python_version()}, NumPy {np.__version__}, "
                    f"numba {numba.__version__}, roboticstoolbox-python {rtb.__version__}, "
                    f"spatialmath {spatialmath.__version__}, robometry {robometry.__version__}",
        "threads": threads,
        "command": f"`python benchmarks/bench_kinematics.py --n {args.n} --rounds {args.rounds}"
                   f" --out {args.out}"
                   + ("" if args.repeats == 5 else f" --repeats {args.repeats}") + "`",
        "load": f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start "
                "(other jobs ran at the same time: absolute rates are low, the ratios of one "
                "run are the figures to read)",
        "method": f"N = {args.n} random configurations within the joint limits (seed {SEED}); "
                  "every function warmed up once. FK/Jacobians: "
                  f"{args.rounds} rounds, each timing every route once in turn "
                  "(`time.perf_counter`), min and median; residual = largest entry of the "
                  "difference to robometry's NumPy chain (`link_frames`), for Jacobians to "
                  "pinocchio's `computeFrameJacobian`. pinocchio has no batch call: its "
                  "loop over a subset is scaled to a rate. One pose: rounds of 200 calls. "
                  f"IK: best of ≥ {args.repeats} repeats; `ik_LM` uses RTB's defaults "
                  "(random restarts, tol 1e-6).",
        "ik module": "available" if ik is not None else "not available (c, d skipped)",
    }
    write_results(args.out, rows, header)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
