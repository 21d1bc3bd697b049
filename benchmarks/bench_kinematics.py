"""Single-thread kinematics throughput: robometry against roboticstoolbox-python.

Usage::

    python benchmarks/bench_kinematics.py [--n 100000] [--out benchmarks/RESULTS.md]

Measures, in one run and on one thread, for the ABB IRB 1410 and the UR5:

a. batched forward kinematics (``model.fk``) vs RTB's compiled ``ets().eval``;
b. batched geometric Jacobian vs RTB ``ets().jacob0`` called per configuration;
c. closed-form IK, all branches (``ik_all(..., polish=False)``) vs RTB's C++
   ``ets().ik_LM`` called per pose;
d. batched numerical IK (``ik_numeric``) from seeds near the true solution.

Every function is called once before timing (numba compilation); each timing is
the best (minimum) of at least ``--repeats`` runs of ``time.perf_counter``, repeated
further until one second is spent. Peer loops run over a
subset of the batch and are scaled to a rate (stated in the table).
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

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

import robometry  # noqa: E402
from robometry.kinematics import geometric_jacobian  # noqa: E402
from robometry.robot import RobotModel  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import roboticstoolbox as rtb
    import spatialmath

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


def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (or the platform string)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


# --- benchmarks -----------------------------------------------------------------------
def bench_robot(name: str, n: int, repeats: int, n_peer_jac: int, n_peer_ik: int,
                ik: Any | None) -> list[Row]:
    """All measurements for one robot; prints as it goes and returns table rows."""
    model = robometry.load_robot(name)
    ets = rtb_robot(model).ets()
    rng = np.random.default_rng(SEED)
    Q = rng.uniform(model.q_min, model.q_max, size=(n, model.n_joints))
    rows: list[Row] = []
    print(f"\n== {name} (N = {n}) ==")

    # a. batched FK
    T = model.fk(Q)
    T_rtb = ets.eval(Q)
    diff = float(np.abs(T - T_rtb).max())
    t_ours = best_time(lambda: model.fk(Q), repeats)
    t_rtb = best_time(lambda: ets.eval(Q), repeats)
    r_ours, r_rtb = n / t_ours, n / t_rtb
    ratio = r_ours / r_rtb
    print(f"a. FK        robometry {fmt_rate(r_ours):>12}  RTB ets().eval {fmt_rate(r_rtb):>12}  "
          f"ratio {ratio:5.1f}x  max |ΔT| {diff:.1e}")
    rows.append(Row(name, "FK, batched (poses/s)", fmt_rate(r_ours),
                    f"{fmt_rate(r_rtb)} (RTB `ets().eval`, batched, same N)", f"{ratio:.1f}×",
                    "≥ 5 M/s and ≥ 5×", r_ours >= 5e6 and ratio >= 5.0))

    # b. batched geometric Jacobian
    Qj = Q[:n_peer_jac]
    J_ours = geometric_jacobian(model, Qj)
    J_rtb = np.stack([ets.jacob0(q) for q in Qj])
    diff = float(np.abs(J_ours - J_rtb).max())
    t_ours = best_time(lambda: geometric_jacobian(model, Q), repeats)
    t_rtb = best_time(lambda: [ets.jacob0(q) for q in Qj], repeats)
    r_ours, r_rtb = n / t_ours, n_peer_jac / t_rtb
    ratio = r_ours / r_rtb
    print(f"b. Jacobian  robometry {fmt_rate(r_ours):>12}  RTB jacob0 loop {fmt_rate(r_rtb):>11}  "
          f"ratio {ratio:5.1f}x  max |ΔJ| {diff:.1e}")
    rows.append(Row(name, "geometric Jacobian, batched (/s)", fmt_rate(r_ours),
                    f"{fmt_rate(r_rtb)} (RTB `ets().jacob0` loop over {n_peer_jac}, scaled)",
                    f"{ratio:.1f}×", "≥ 2 M/s", r_ours >= 2e6))

    if ik is None:
        print("c. closed-form IK: skipped: ik not available")
        print("d. numerical IK:   skipped: ik not available")
        rows.append(Row(name, "closed-form IK, all branches (poses/s)", "skipped: ik not available",
                        "", "", "≥ 500 k/s and ≥ 30×", None))
        rows.append(Row(name, "numerical IK, batched (solves/s)", "skipped: ik not available",
                        "", "", "≥ 20 k/s, residual ≤ 1e-10 m", None))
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
    """Write the Markdown report (to a temporary file, then renamed)."""
    lines = ["# Kinematics benchmark results", ""]
    lines += [f"- **{k}**: {v}" for k, v in header.items()]
    lines += ["", "All numbers below are computed by `benchmarks/bench_kinematics.py`.", ""]
    lines += ["| robot | metric | robometry | peer | ratio | target | met? |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        met = "n/a" if r.met is None else ("yes" if r.met else "**no**")
        lines.append(f"| {r.robot} | {r.metric} | {r.ours} | {r.peer} | {r.ratio} | "
                     f"{r.target} | {met} |")
    lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=100_000, help="batch size N")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/RESULTS.md"))
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (best is kept)")
    parser.add_argument("--peer-jac", type=int, default=2000,
                        help="configurations for RTB's per-call jacob0 loop")
    parser.add_argument("--peer-ik", type=int, default=500, help="poses for RTB's ik_LM loop")
    args = parser.parse_args(argv)
    if args.repeats < 5:
        parser.error("--repeats must be at least 5")

    started = dt.datetime.now(dt.UTC)
    threads = thread_info()
    print(f"threads: {threads}")
    ik = load_ik()
    rows: list[Row] = []
    for name in ROBOTS:
        rows += bench_robot(name, args.n, args.repeats, min(args.peer_jac, args.n),
                            min(args.peer_ik, args.n), ik)

    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    header = {
        "date (UTC)": started.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": f"{cpu_model()}; nproc {os.cpu_count()} (usable {affinity}); "
                   f"{platform.system()} {platform.machine()}",
        "versions": f"Python {platform.python_version()}, NumPy {np.__version__}, "
                    f"numba {numba.__version__}, roboticstoolbox-python {rtb.__version__}, "
                    f"spatialmath {spatialmath.__version__}, robometry {robometry.__version__}",
        "threads": threads,
        "command": f"`python benchmarks/bench_kinematics.py --n {args.n} --out {args.out}"
                   + ("" if args.repeats == 5 else f" --repeats {args.repeats}") + "`",
        "method": f"N = {args.n} random configurations within the joint limits (seed {SEED}); "
                  f"every function warmed up once; time = best of ≥ {args.repeats} repeats "
                  "(more, up to 50, until 1 s is spent; `time.perf_counter`); "
                  "rates = N / time. RTB `jacob0` and `ik_LM` are Python-level loops over a "
                  "subset, scaled to a rate. `ik_LM` uses RTB's defaults "
                  "(random restarts, tol 1e-6).",
        "ik module": "available" if ik is not None else "not available (c, d skipped)",
    }
    write_results(args.out, rows, header)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
