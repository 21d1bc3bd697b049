"""Inverse kinematics benchmark: robometry's ik_all / ik against roboticstoolbox-python.

Like for like: every route's result is checked (position and rotation residual of its
FK against the target, success rate), and RTB's ``ets().ik_LM`` and ``ets().ik_NR``
(C++) get ``tol`` = 1e-20 — their tolerance applies to E = ½ eᵀe, so 1e-20 means
|e| ≈ 1.4e-10 (the default 1e-6 allows about 1.4 mm). Routes, per robot (ABB IRB
1410, UR5) and model (exact, calibrated: every θ, d, a, α shifted by one draw of the
paper's Table 3 spreads; RTB has no β):

* ``ik_all``: all 8 closed-form branches (polished on the calibrated model), on one
  thread and on every core (``threads=``);
* ``ik seeded``: one solution nearest a seed (the true joints + 0.05 rad noise);
* ``ik unseeded``: one solution, no seed;
* ``ik seeded, one target per call``: a Python loop of single-target calls over the
  subset RTB's loop takes (what a user's control code pays per pose);
* RTB ``ik_LM`` and ``ik_NR`` seeded (q0 = the same seed) and unseeded (RTB's random
  restarts), a Python loop over a subset of the targets (scaled to a rate).

Accuracy of ``ik_all``: the share of targets with a valid branch, and the share whose
own configuration (the joints the target was made from, within the limits) is among
the returned branches — every branch found, not only one.

The routes are interleaved round by round (≥ 5 rounds); min and median are reported,
then the issue-13 target (calibrated model, all branches: ≥ 500 k poses/s, 100 % of
reachable targets solved) as met / not met.
Run: ``python benchmarks/bench_ik.py`` (writes benchmarks/RESULTS-ik.md).
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import datetime as dt  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
import robometry  # noqa: E402
from bench_kinematics import rtb_robot  # noqa: E402
from robometry.kinematics import _ik_branches  # noqa: E402
from robometry.kinematics._ik_branches import CODE_DUPLICATE  # noqa: E402
from robometry.kinematics._threads import available_cores  # noqa: E402
from robometry.kinematics.ik import ik, ik_all  # noqa: E402
from robometry.robot import RobotModel  # noqa: E402
from robometry.spatial import rotvec_from_rot  # noqa: E402
from timing import cpu_model, interleaved, save_results  # noqa: E402

# paper, Table 3: standard deviations of the identified ABB IRB 1410 parameters
STD = {"theta": np.array([5.41e-2, 1.84e-1, 2.17e-1, 5.11e-1, 1.12, 1.10]) * 1e-3,
       "d": np.array([6.07e-3, 3.41e-2, 3.41e-2, 1.19e-1, 7.92e-2, 7.54e-2]) * 1e-3,
       "a": np.array([1.72e-2, 7.35e-2, 7.86e-2, 8.75e-2, 8.60e-2, 1.41e-1]) * 1e-3,
       "alpha": np.array([8.55e-2, 9.91e-2, 4.06e-1, 3.35e-1, 1.12, 8.24e-1]) * 1e-3}
RTB_TOL = 1e-20  # on ½ eᵀe: |e| ≈ 1.4e-10


def calibrated(model: RobotModel, seed: int) -> RobotModel:
    rng = np.random.default_rng(seed)
    v = model.kinematic_vector()
    rows = v[:30].reshape(6, 5)
    for col, key in enumerate(("theta", "d", "a", "alpha")):
        rows[:, col] += rng.normal(0.0, STD[key])
    return model.with_kinematic_vector(v)


def residual(model: RobotModel, q: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """Largest position [m] and rotation [rad] residual of FK(q) against T."""
    Tq = model.fk(q)
    ep = np.linalg.norm(Tq[..., :3, 3] - T[..., :3, 3], axis=-1)
    er = np.linalg.norm(rotvec_from_rot(Tq[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)),
                        axis=-1)
    return float(np.nanmax(ep)), float(np.nanmax(er))


def rtb_loop(ets: Any, method: str, T: np.ndarray, q0: np.ndarray | None) -> np.ndarray:
    """RTB's ``method`` (ik_LM / ik_NR) per target; NaN rows where it reports failure."""
    solve = getattr(ets, method)
    out = np.full((len(T), 6), np.nan)
    for i in range(len(T)):
        sol = solve(T[i], tol=RTB_TOL) if q0 is None else solve(T[i], q0=q0[i], tol=RTB_TOL)
        if sol.success:
            out[i] = sol.q
    return out


def own_branch_found(q_true: np.ndarray, sol_q: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per target: whether a valid branch equals the generating joints (mod 2π, 1e-7)."""
    gap = np.abs((sol_q - q_true[:, None, :] + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)
    return np.asarray((np.where(valid, gap, np.inf) < 1e-7).any(axis=1))


FAST_ONLY = "ik_all, fast path only (A/B: missed-branch search off)"
ONE_CALL = "ik seeded, one target per call"


def without_fallback(fn: Callable[[], Any]) -> Any:
    """``fn()`` with the search for missed branches of a calibrated model
    (``_ik_branches.complete``) switched off: the fast path alone, for the A/B."""
    saved = _ik_branches.complete
    _ik_branches.complete = lambda *args: None
    try:
        return fn()
    finally:
        _ik_branches.complete = saved


def draws(names: tuple[str, ...], seeds: tuple[int, ...], n: int) -> list[str]:
    """Accuracy of ``ik_all`` on further calibration draws (no timing): per robot and
    seed, the share of targets with a valid branch and with their own."""
    lines = ["", f"ik_all accuracy on other draws of the calibrated model ({n} targets each, "
             "same targets' joints):", "",
             "| robot | calibration seed | targets with a branch | with their own branch | "
             "duplicates reported | max residual |", "|---|---|---|---|---|---|"]
    for name in names:
        for seed in seeds:
            model = calibrated(robometry.load_robot(name), seed)
            q = np.random.default_rng(2).uniform(model.q_min, model.q_max, size=(n, 6))
            T = model.fk(q)
            sol = ik_all(model, T, threads=1)
            ok = sol.valid
            ep, er = residual(model, sol.q[ok],
                              np.broadcast_to(T[:, None], (*ok.shape, 4, 4))[ok])
            dup = int((np.asarray(sol.status) == CODE_DUPLICATE).sum())
            lines.append(f"| {name} | {seed} | {ok.any(axis=1).mean():.3%} | "
                         f"{own_branch_found(q, sol.q, ok).mean():.3%} | {dup} | "
                         f"{ep:.1e} m / {er:.1e} rad |")
            print(lines[-1], flush=True)
    return lines


def bench(name: str, kind: str, n: int, n_rtb: int, rounds: int, cores: int
          ) -> tuple[list[str], dict[str, float]]:
    base = robometry.load_robot(name)
    model = base if kind == "exact" else calibrated(base, 1)
    rng = np.random.default_rng(2)
    q = rng.uniform(model.q_min, model.q_max, size=(n, 6))
    T = model.fk(q)
    seed = q + rng.normal(0.0, 0.05, q.shape)
    ets = rtb_robot(model).ets()
    Tr, seed_r = T[:n_rtb], seed[:n_rtb]
    all_key = f"ik_all (8 branches), {cores} threads"
    routes: dict[str, Callable[[], Any]] = {
        "ik_all (8 branches)": lambda: ik_all(model, T, threads=1),
        all_key: lambda: ik_all(model, T, threads=cores),
    }
    if kind == "calibrated":  # A/B: the same call with the missed-branch search off
        routes[FAST_ONLY] = lambda: without_fallback(lambda: ik_all(model, T, threads=1))
    n_one = min(n, n_rtb)  # a loop of single calls, as RTB's
    routes |= {
        "ik seeded": lambda: ik(model, T, seed=seed, threads=1),
        "ik unseeded": lambda: ik(model, T, threads=1),
        ONE_CALL: lambda: [ik(model, T[k], seed=seed[k], threads=1) for k in range(n_one)],
    }
    for method in ("ik_LM", "ik_NR"):
        routes[f"RTB {method} seeded"] = lambda m=method: rtb_loop(ets, m, Tr, seed_r)
        routes[f"RTB {method} unseeded"] = lambda m=method: rtb_loop(ets, m, Tr, None)
    counts = {k: (n_rtb if k.startswith("RTB") else n) for k in routes}
    counts[ONE_CALL] = n_one
    # every route's accuracy, checked once
    checks: dict[str, str] = {}
    summary: dict[str, float] = {}
    sol = ik_all(model, T, threads=1)
    ok = sol.valid
    qa = np.where(ok[..., None], sol.q, np.nan)
    ep, er = residual(model, qa[ok], np.broadcast_to(T[:, None], (*ok.shape, 4, 4))[ok])
    own = own_branch_found(q, sol.q, ok)
    summary.update(any_branch=float(ok.any(axis=1).mean()), own_branch=float(own.mean()),
                   ep=ep, er=er)
    checks["ik_all (8 branches)"] = (f"{ok.any(axis=1).mean():.3%} of targets with a branch, "
                                     f"{own.mean():.3%} with their own branch; "
                                     f"max residual {ep:.1e} m / {er:.1e} rad")
    same = np.array_equal(ik_all(model, T, threads=cores).q, sol.q, equal_nan=True)
    checks[all_key] = f"identical to 1 thread: {same}"
    if kind == "calibrated":
        fast = without_fallback(lambda: ik_all(model, T, threads=1))
        changed = ((fast.valid != sol.valid)
                   | (np.abs(np.nan_to_num(fast.q - sol.q)).max(axis=-1) > 0.0)).any(axis=1)
        dup = int((np.asarray(sol.status) == CODE_DUPLICATE).sum())
        checks[FAST_ONLY] = (
            f"{fast.valid.any(axis=1).mean():.3%} with a branch, "
            f"{own_branch_found(q, fast.q, fast.valid).mean():.3%} with their own; the "
            f"search changes {int(changed.sum())} targets (bit-identical elsewhere): "
            f"valid branches {int(fast.valid.sum())} → {int(sol.valid.sum())}, "
            f"{dup} reported as duplicates")
    for key, fn in (("ik seeded", lambda: ik(model, T, seed=seed)),
                    ("ik unseeded", lambda: ik(model, T))):
        qs = fn()  # raises UnreachableError if any target is not solved
        ep, er = residual(model, qs, T)
        checks[key] = f"100% solved; max residual {ep:.1e} m / {er:.1e} rad"
    qs = np.array(routes[ONE_CALL]())
    ep, er = residual(model, qs, T[:n_one])
    batch = ik(model, T[:n_one], seed=seed[:n_one])
    checks[ONE_CALL] = (f"100% solved; max residual {ep:.1e} m / {er:.1e} rad; the same "
                        f"q as the batch: {np.array_equal(qs, batch)}")
    for key in routes:
        if not key.startswith("RTB"):
            continue
        qr = routes[key]()
        good = ~np.isnan(qr).any(axis=1)
        ep, er = residual(model, qr[good], Tr[good]) if good.any() else (np.nan, np.nan)
        checks[key] = (f"{good.mean():.1%} solved; max residual {ep:.1e} m / {er:.1e} rad "
                       f"(tol={RTB_TOL:g} on ½eᵀe)")
    times = interleaved(routes, rounds)
    lines = []
    ref = {k: counts[k] / min(v) for k, v in times.items()}
    summary.update(one=ref["ik_all (8 branches)"], all=ref[all_key])
    for key, ts in times.items():
        r_min, r_med = counts[key] / min(ts), counts[key] / float(np.median(ts))
        vs = ""
        if not key.startswith("RTB") and key != FAST_ONLY:
            how = "seeded" if key.startswith("ik seeded") else "unseeded"
            vs = ", ".join(f"{ref[key] / ref[f'RTB {m} {how}']:.1f}× RTB {m} {how}"
                           for m in ("ik_LM", "ik_NR"))
        if key == FAST_ONLY:
            med = {k: counts[k] / float(np.median(v)) for k, v in times.items()}
            vs = (f"ik_all with the search: {ref['ik_all (8 branches)'] / ref[key]:.3f}× "
                  f"(min), {med['ik_all (8 branches)'] / med[key]:.3f}× (median)")
        lines.append(f"| {name} | {kind} | {key} | {r_min:,.0f} | {r_med:,.0f} | {vs} | "
                     f"{checks[key]} |")
        print(lines[-1], flush=True)
    return lines, summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20000, help="targets per robot and model")
    parser.add_argument("--rtb", type=int, default=200, help="targets for RTB's loop")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3],
                        help="calibration draws for the accuracy-only table")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("RESULTS-ik.md"))
    args = parser.parse_args(argv)
    cores = available_cores()
    lines: list[str] = []
    target = ["", "Issue 13 target — IK on a calibrated model, all branches: ≥ 500 k poses/s, "
              "100 % of reachable targets solved (every target here is reachable: made from "
              "joints within the limits):", "",
              "| robot | 1 thread [/s] | all cores [/s] | targets with a branch | "
              "with their own branch | rate met? | solved met? |", "|---|---|---|---|---|---|---|"]
    for name in ("abb-irb1410", "ur5"):
        for kind in ("exact", "calibrated"):
            rows, summ = bench(name, kind, args.n, args.rtb, args.rounds, cores)
            lines += rows
            if kind == "calibrated":
                fast = max(summ["one"], summ["all"]) >= 5e5
                solved = summ["own_branch"] == 1.0
                target.append(f"| {name} | {summ['one']:,.0f} | {summ['all']:,.0f} | "
                              f"{summ['any_branch']:.3%} | {summ['own_branch']:.3%} | "
                              f"{'yes' if fast else '**no**'} | "
                              f"{'yes' if solved else '**no**'} |")
    target += draws(("abb-irb1410", "ur5"), tuple(args.seeds), args.n)
    load = os.getloadavg()
    head = [
        "# IK benchmark results", "",
        f"- **date (UTC)**: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M}",
        f"- **machine**: {platform.machine()} ({cpu_model()}), nproc {os.cpu_count()}, "
        f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 min, at the end)",
        f"- **versions**: Python {platform.python_version()}, numpy {np.__version__}",
        f"- **threads**: 1 (NUMBA/OMP/OPENBLAS/MKL_NUM_THREADS=1), and {cores} for the "
        "'threads' row (ik_all(threads=…), slices of the batch)",
        f"- **command**: `python benchmarks/bench_ik.py --n {args.n} --rtb {args.rtb} "
        f"--rounds {args.rounds} --seeds {' '.join(map(str, args.seeds))}`",
        f"- **method**: routes interleaved, {args.rounds} rounds after a warm-up; rate = "
        "targets / wall time; RTB is a Python loop over its subset; calibrated = every θ, "
        "d, a, α shifted by one draw of the paper's Table 3 standard deviations (seed 1)",
        "", "| robot | model | route | rate min-time [/s] | rate median [/s] | ratio (min) | "
        "accuracy check |", "|---|---|---|---|---|---|---|",
    ]
    print("\n".join(target))
    save_results(args.out, "\n".join(head + lines + target))  # notes after it kept
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
