"""Benchmark of global sensitivity (issue 14): Sobol' indices on the ABB paper study, serial
and on a Dask LocalCluster, and the fleet case.

Targets (issue 14, "Speed"): Sobol' with N = 4096 on the ABB paper study (kinematic +
stiffness + repeatability errors, 5 points, 30 cycles) within 60 s on one core;
``local:2`` at least 1.6 × faster than serial on 2 free cores; memory bounded by the
chunk size. The fleet case (item 5): 36 inputs at N = 2^14, on 1 and 2 local workers —
whole with ``--fleet-fraction 1`` (the default), else on a stated fraction of its robots
and extrapolated.

Single-threaded numerics everywhere (workers too). The serial, ``local:2`` and
2-thread (:class:`~robometry.executor.ThreadExecutor`, what ``ROBOMETRY_THREADS=2``
selects) runs are interleaved at the same N, each JSON is checked identical to the
serial one,
and every run's stages are timed: the evaluation (the executor's map) and the
serial rest (sampling, the structural-zero test, the estimators at N/4, N/2, N with
their bootstrap), which bounds the 2-worker time from below (Amdahl). The CPU time of
the serial and ``local:2`` runs is recorded too (of the driver and both workers for
``local:2``: what Dask adds to the chunks' own work): on a loaded machine it is closer
to a quiet core's wall time than the wall time is.

    python benchmarks/bench_sobol.py [--samples 4096] [--rounds 2]
        [--fleet-fraction 1] [--out benchmarks/RESULTS-sobol.md]
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "ROBOMETRY_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from collections.abc import Callable, Iterable, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from robometry.analysis.sobol import (  # noqa: E402
    CHARACTERISTICS,
    _invariance,
    _problem,
    _run,
    _sobol_indices,
    saltelli_sample,
    sobol_json,
    sobol_sensitivity,
)
from robometry.executor import (  # noqa: E402
    DaskExecutor,
    Executor,
    P,
    Progress,
    R,
    SerialExecutor,
    ThreadExecutor,
    open_executor,
)
from robometry.files import atomic_write_text  # noqa: E402
from robometry.simulation.errors import TrackerNoise  # noqa: E402
from robometry.study.pipeline import paper_config  # noqa: E402
from robometry.study.setup import StudySetup, setup_study  # noqa: E402

CHUNK = 1024
"""Robots per chunk (the API's default)."""


@dataclass(frozen=True)
class Run:
    total_s: float
    evaluation_s: float
    cpu_s: float  # this process and the Dask workers, if any
    json: str

    @property
    def rest_s(self) -> float:
        """Sampling, structural zeros and estimators: the part no worker shares."""
        return self.total_s - self.evaluation_s


def _worker_cpu_s(executor: Executor | None) -> float:
    """CPU time [s] (user + system) the local Dask workers' processes have used so far."""
    if not isinstance(executor, DaskExecutor):
        return 0.0
    import psutil  # type: ignore[import-untyped]  # a dependency of distributed

    times = [psutil.Process(pid).cpu_times()
             for pid in executor.client.run(os.getpid).values()]
    return float(sum(t.user + t.system for t in times))


class _Timed(Executor):
    """An executor that times its inner executor's maps (the evaluation of a run)."""

    def __init__(self, inner: Executor) -> None:
        self.inner, self.workers, self.seconds = inner, inner.workers, 0.0

    def map(self, fn: Callable[[P], R], payloads: Iterable[P], sizes: Sequence[int],
            progress: Progress | None = None) -> list[R]:
        t0 = time.perf_counter()
        out = self.inner.map(fn, payloads, sizes, progress)
        self.seconds += time.perf_counter() - t0
        return out

    def describe(self) -> str:
        return self.inner.describe()


def _sobol(setup: StudySetup, n: int, executor: Executor | None,
           tracker: TrackerNoise | None = None) -> Run:
    """One Sobol' run; its evaluation the time of the executor's map (payloads, Dask's
    tasks and the results' return included), its CPU time that of this process and of
    the workers."""
    timed = _Timed(executor or SerialExecutor())
    w0 = _worker_cpu_s(executor)
    c0, t0 = time.process_time(), time.perf_counter()
    r = sobol_sensitivity(setup.model, setup.plan.poses, setup.errors, np.random.default_rng(1),
                          point_names=setup.plan.names, samples=n, seed_q=setup.plan.joints,
                          payload=setup.payload, n_cycles=30, tracker=tracker, chunk=CHUNK,
                          executor=timed)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    cpu += _worker_cpu_s(executor) - w0
    return Run(total, timed.seconds, cpu, json.dumps(sobol_json(r)))


def _chunk_memory(setup: StudySetup) -> float:
    """tracemalloc peak [MB] of one chunk of CHUNK robots × 5 points × 30 cycles."""
    pr = _problem(setup.model, setup.plan.poses, setup.errors, np.random.default_rng(1),
                  setup.plan.joints, setup.payload, 30, None)
    U = np.random.default_rng(2).random((CHUNK, len(pr.inputs)))
    pr.evaluate(U[:4])  # realisations cached, kernels loaded
    tracemalloc.start()
    pr.evaluate(U)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6


def _fleet_part(setup: StudySetup, n_fleet: int, fraction: float,
                executor: Executor) -> tuple[list[str], float]:
    """Fleet case on a fraction of its robots: sampling and analysis whole (the analysis
    on stand-in outputs of the full size), the evaluation of the first robots timed on 1
    and 2 workers and extrapolated; the table rows and the sampling time."""
    tracker = TrackerNoise()
    pr = _problem(setup.model, setup.plan.poses, setup.errors, np.random.default_rng(1),
                  setup.plan.joints, setup.payload, 30, tracker)
    D = len(pr.inputs)
    t0 = time.perf_counter()
    U = saltelli_sample(D, n_fleet, np.random.default_rng(1))
    t_sample = time.perf_counter() - t0
    rows = int(len(U) * fraction)
    out = [f"| sampling ({len(U)} × {D}) | {t_sample:.1f} | {t_sample:.1f} |"]
    for name, ex in (("1 worker (serial)", None), ("2 workers (local:2)", executor)):
        t0 = time.perf_counter()
        _run(pr, U[:rows], CHUNK, ex, None)
        t = time.perf_counter() - t0
        out.append(f"| evaluation, {name}, {rows} robots | {t:.1f} | {t / fraction:.0f} |")
    Y = np.random.default_rng(3).standard_normal((len(U), len(CHARACTERISTICS) * 5))
    t0 = time.perf_counter()
    _invariance(Y, D)
    for n in (n_fleet // 4, n_fleet // 2, n_fleet):
        _sobol_indices(Y[: n * (D + 2)], D, np.random.default_rng(4), 100, 0.95)
    t = time.perf_counter() - t0
    out.append(f"| analysis (structural zeros; indices at N/4, N/2, N, 100 bootstrap "
               f"resamples, 55 outputs) | {t:.1f} | {t:.1f} |")
    return out, t_sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--fleet-fraction", type=float, default=1.0)
    parser.add_argument("--fleet-samples", type=int, default=2**14)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/RESULTS-sobol.md"))
    args = parser.parse_args()
    setup = setup_study(paper_config())
    _sobol(setup, 16, None)  # warm-up: numba caches, imports
    load_before = os.getloadavg()
    mem_mb = _chunk_memory(setup)

    t0 = time.perf_counter()
    executor = open_executor("local:2")  # workers warmed up as it opens
    startup = time.perf_counter() - t0
    serial: list[Run] = []
    dask: list[Run] = []
    threads: list[Run] = []
    identical = True
    with executor:
        for _ in range(args.rounds):
            serial.append(_sobol(setup, args.samples, None))
            dask.append(_sobol(setup, args.samples, executor))
            threads.append(_sobol(setup, args.samples, ThreadExecutor(2)))
            identical &= serial[-1].json == dask[-1].json == threads[-1].json
        fleet: list[str] = []
        n_fleet = args.fleet_samples
        tracker = TrackerNoise()
        if args.fleet_fraction >= 1:
            for name, ex in (("1 worker (serial)", None), ("2 workers (local:2)", executor)):
                run = _sobol(setup, n_fleet, ex, tracker)
                fleet.append(f"| whole Sobol' run, {name} (evaluation {run.evaluation_s:.0f} s, "
                             f"the rest {run.rest_s:.0f} s) | {run.total_s:.0f} | "
                             f"{run.total_s:.0f} |")
        else:
            fleet, _ = _fleet_part(setup, n_fleet, args.fleet_fraction, executor)
    load_after = os.getloadavg()

    D = len(json.loads(serial[0].json)["inputs"])
    evals = args.samples * (D + 2)
    ratio = [s.total_s / d.total_s for s, d in zip(serial, dask, strict=True)]
    ratio_t = [s.total_s / t.total_s for s, t in zip(serial, threads, strict=True)]
    best = min(serial, key=lambda r: r.total_s)
    amdahl = best.rest_s + best.evaluation_s / 2
    cpu_ratio = (statistics.median(r.cpu_s for r in dask)
                 / statistics.median(r.cpu_s for r in serial))
    fleet_robots = n_fleet * (D + 1 + 2)
    loaded = load_before[0] > 1.5 or load_after[0] > 2.5
    state = "loaded" if loaded else "quiet"
    lines = [
        "# Global sensitivity (Sobol') benchmark results",
        "",
        f"- **date (UTC)**: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M:%S}",
        f"- **machine**: {platform.machine()}, nproc {os.cpu_count()}; load average "
        f"{load_before[0]:.1f} before, {load_after[0]:.1f} after (**{state}**: this "
        "benchmark adds about 1, or 2 while `local:2` runs)",
        "- **threads**: 1 per process (NUMBA/OMP/OPENBLAS/MKL/ROBOMETRY_THREADS=1); Dask "
        "workers are single-threaded processes",
        "- **command**: `python benchmarks/bench_sobol.py "
        f"--samples {args.samples} --rounds {args.rounds} --fleet-fraction "
        f"{args.fleet_fraction:g} --fleet-samples {args.fleet_samples}`",
        "- **problem**: ABB IRB 1410 paper study (`paper_config()`): 5 ISO points, 30 "
        f"cycles, 5 kg load; {D} inputs (24 kinematic, 5 stiffness — k1 has no error in "
        "Table 5 —, 6 joints' per-cycle repeatability); 11 characteristics × 5 points",
        "",
        "| task | min [s] | median [s] | target | met? |",
        "|---|---|---|---|---|",
        f"| Sobol' N = {args.samples}: {evals} robots × 5 points × 30 cycles, serial | "
        f"{best.total_s:.1f} | {statistics.median(r.total_s for r in serial):.1f} | ≤ 60 s "
        f"on one core | {'yes' if best.total_s <= 60 else 'no'}{', ' + state} |",
        f"| same, CPU time of the process | {min(r.cpu_s for r in serial):.1f} | "
        f"{statistics.median(r.cpu_s for r in serial):.1f} | | |",
        f"| same on `local:2` | {min(r.total_s for r in dask):.1f} | "
        f"{statistics.median(r.total_s for r in dask):.1f} | | |",
        f"| same, CPU time of the driver and both workers | {min(r.cpu_s for r in dask):.1f} | "
        f"{statistics.median(r.cpu_s for r in dask):.1f} | | |",
        f"| ratio serial / `local:2` (per round) | {min(ratio):.2f} | "
        f"{statistics.median(ratio):.2f} | ≥ 1.6 on 2 free cores | "
        f"{'yes' if min(ratio) >= 1.6 else 'no'}{', ' + state} |",
        f"| same on 2 threads of one process (`ROBOMETRY_THREADS=2`, no Dask) | "
        f"{min(r.total_s for r in threads):.1f} | "
        f"{statistics.median(r.total_s for r in threads):.1f} | | |",
        f"| ratio serial / 2 threads (per round) | {min(ratio_t):.2f} | "
        f"{statistics.median(ratio_t):.2f} | | |",
        "",
        f"Stages of the fastest serial run: evaluation {best.evaluation_s:.1f} s, the rest "
        f"(sampling, structural zeros, estimators with bootstrap at N/4, N/2, N) "
        f"{best.rest_s:.1f} s; so two workers cannot beat {amdahl:.1f} s "
        f"(ratio {best.total_s / amdahl:.2f}). `local:2` runs, rest (driver) / evaluation: "
        + ", ".join(f"{r.rest_s:.1f} / {r.evaluation_s:.1f} s" for r in dask)
        + ". Rounds, serial / `local:2` / 2 threads: "
        + ", ".join(f"{s.total_s:.1f} / {d.total_s:.1f} / {t.total_s:.1f} s"
                    for s, d, t in zip(serial, dask, threads, strict=True))
        + f". CPU time of `local:2` (driver and workers) over serial: {cpu_ratio:.2f}"
        " (Dask's own work; the steadier measure on a loaded machine)"
        f". LocalCluster start with the workers' warm-up {startup:.1f} s (not in the "
        f"times). JSON of every `local:2` and 2-thread run identical to the serial one: "
        f"**{identical}**.",
        "",
        f"Fleet case, 36 inputs (the {D} above + tracker noise) at N = {n_fleet}: "
        f"{fleet_robots} robots × 5 points × 30 cycles (Saltelli without second order: "
        "N (D + 2), not the issue's N (2D + 2) ≈ 1.2 M)"
        + ("." if args.fleet_fraction >= 1 else
           f"; the evaluation ran on the first {args.fleet_fraction:.2%} of the robots and "
           "is extrapolated linearly (chunks of equal size), sampling and analysis whole "
           "(the analysis on stand-in outputs of the full size)."),
        "",
        "| stage | measured [s] | whole case [s] |",
        "|---|---|---|",
        *fleet,
        "",
        f"Memory: one chunk of {CHUNK} robots × 5 points × 30 cycles peaks at {mem_mb:.0f} MB "
        "(tracemalloc), whatever N; each process also caches the per-cycle realisations "
        "(4096 × 5 × 30 × 8 B = 4.9 MB per per-cycle input). The driver holds the sample "
        "matrix and the outputs, N (D + 2) × (D + 55) × 8 B, and the estimators' "
        "temporaries, about 2 N D × 55 × 8 B "
        f"({fleet_robots * (36 + 55) * 8 / 1e6:.0f} MB and "
        f"{2 * n_fleet * 36 * 55 * 8 / 1e6:.0f} MB for the fleet case).",
        "",
    ]
    text = "\n".join(lines)
    atomic_write_text(args.out, text, replace_any=True)  # its own results file
    print(text)


if __name__ == "__main__":
    main()
