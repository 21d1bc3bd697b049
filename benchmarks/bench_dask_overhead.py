"""What Dask adds to the chunks of a sweep (issue 14): the Sobol' evaluation of the ABB
paper study (N = 4096 by default, chunks of 1024 robots) serially, on a 2-worker
LocalCluster as Dask configures one with one task per chunk (robometry before
2026-12-16 23:15 UTC), and on robometry's ``local:2`` (``LOCAL_DASK_CONFIG``, tasks of
several chunks). Each cluster runs alone, in turn, round by round.

Measured in CPU seconds, which a shared machine's load disturbs far less than wall
time: each chunk's ``time.thread_time()`` where it runs, and the user + system time of
the driver's process and of the workers' (psutil). "Beyond the chunks" is what the
client, the scheduler, the nannies and the workers' event loops used besides.

    python benchmarks/bench_dask_overhead.py [--samples 4096] [--rounds 2]
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "ROBOMETRY_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import logging  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402
import psutil  # type: ignore[import-untyped]  # noqa: E402  # a dependency of distributed

import robometry.executor as executor_module  # noqa: E402
from robometry.analysis.sobol import _evaluate_chunk, _problem, saltelli_sample  # noqa: E402
from robometry.executor import (  # noqa: E402
    SINGLE_THREADED,
    DaskExecutor,
    Executor,
    SerialExecutor,
    chunk_slices,
    open_executor,
    warm_up,
)
from robometry.spatial import FloatArray  # noqa: E402
from robometry.study.pipeline import paper_config  # noqa: E402
from robometry.study.setup import setup_study  # noqa: E402

CHUNK = 1024


@dataclass(frozen=True)
class _Timed:
    """A chunk's function that also returns the chunk's CPU time on its thread [s]."""

    fn: partial[FloatArray]

    def __call__(self, U: FloatArray) -> tuple[FloatArray, float]:
        c0 = time.thread_time()
        out = self.fn(U)
        return out, time.thread_time() - c0


def _cpu_s(processes: list[psutil.Process]) -> float:
    times = [p.cpu_times() for p in processes]
    return float(sum(t.user + t.system for t in times))


def _dask_defaults() -> Executor:
    """A 2-worker LocalCluster with Dask's own settings (robometry's warm-up only)."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR,
                           env=dict(SINGLE_THREADED))
    client = Client(cluster)
    client.run(warm_up)
    return DaskExecutor(client, cluster, "LocalCluster with Dask's defaults")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    setup = setup_study(paper_config())
    problem = _problem(setup.model, setup.plan.poses, setup.errors, np.random.default_rng(1),
                       setup.plan.joints, setup.payload, 30, None)
    U = saltelli_sample(len(problem.inputs), args.samples, np.random.default_rng(1))
    problem.evaluate(U[:16])  # kernels loaded, realisations cached
    slices = chunk_slices(len(U), CHUNK)
    fn = _Timed(partial(_evaluate_chunk, problem))
    routes = {"serial": (SerialExecutor, 1),
              "Dask's defaults, 1 chunk a task": (_dask_defaults, 1),
              "robometry's local:2": (lambda: open_executor("local:2"),
                                      executor_module.MAX_CHUNKS_PER_TASK)}
    print(f"{args.samples} base samples: {len(U)} robots in {len(slices)} chunks; "
          f"load average {os.getloadavg()[0]:.1f}")
    print("| round | route | wall [s] | chunks' CPU [s] | CPU beyond the chunks [s] | "
          "beyond / chunks | ratio to serial (wall) | same arrays |")
    print("|---|---|---|---|---|---|---|---|")
    for r in range(args.rounds):
        reference: list[FloatArray] | None = None
        serial_wall = 0.0
        for name, (make, per_task) in routes.items():
            executor_module.MAX_CHUNKS_PER_TASK = per_task  # the old route: 1 chunk a task
            ex = make()
            processes = [psutil.Process()]
            if isinstance(ex, DaskExecutor):
                processes += [psutil.Process(pid) for pid in ex.client.run(os.getpid).values()]
            c0, t0 = _cpu_s(processes), time.perf_counter()
            out = ex.map(fn, (U[s] for s in slices), [s.stop - s.start for s in slices])
            wall, cpu = time.perf_counter() - t0, _cpu_s(processes) - c0
            ex.close()
            chunks_cpu = sum(t for _, t in out)
            arrays = [a for a, _ in out]
            reference = reference or arrays
            same = all(np.array_equal(a, b) for a, b in zip(reference, arrays, strict=True))
            serial_wall = serial_wall or wall
            print(f"| {r + 1} | {name} | {wall:.1f} | {chunks_cpu:.1f} | "
                  f"{cpu - chunks_cpu:.1f} | {(cpu - chunks_cpu) / chunks_cpu:.1%} | "
                  f"{serial_wall / wall:.2f} | {same} |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
