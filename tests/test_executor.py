"""The sweep executor: chunk order, progress, bad --dask values, and a LocalCluster
that gives the serial numbers bit for bit."""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest

import robometry
from robometry.analysis.montecarlo import combined_monte_carlo
from robometry.analysis.sobol import sobol_json, sobol_sensitivity
from robometry.analysis.workspace import workspace_map
from robometry.errors import InputError
from robometry.executor import (
    MAX_CHUNKS_PER_TASK,
    DaskExecutor,
    Executor,
    SerialExecutor,
    ThreadExecutor,
    chunk_slices,
    chunks_per_task,
    default_executor,
    open_executor,
)
from robometry.kinematics._threads import thread_count
from robometry.simulation.errors import load_errors
from robometry.stiffness import Payload


def _square_sum(x: np.ndarray) -> float:
    return float(np.sum(x * x))


def test_serial_executor_keeps_chunk_order_and_reports_progress() -> None:
    x = np.arange(10.0)
    slices = chunk_slices(10, 3)
    assert [(s.start, s.stop) for s in slices] == [(0, 3), (3, 6), (6, 9), (9, 10)]
    calls: list[tuple[int, int]] = []
    out = SerialExecutor().map(_square_sum, (x[s] for s in slices), [3, 3, 3, 1],
                               lambda done, total: calls.append((done, total)))
    assert out == [5.0, 50.0, 149.0, 81.0]
    assert calls == [(3, 10), (6, 10), (9, 10), (10, 10)]


def test_thread_executor_keeps_chunk_order_whatever_finishes_first() -> None:
    delays = [0.05, 0.0, 0.03, 0.0, 0.01]

    def chunk(i: int) -> tuple[int, int]:
        time.sleep(delays[i])  # later chunks finish first
        return i, thread_count()

    calls: list[tuple[int, int]] = []
    out = ThreadExecutor(2).map(chunk, range(5), [2, 2, 2, 2, 1],
                                lambda done, total: calls.append((done, total)))
    assert [i for i, _ in out] == [0, 1, 2, 3, 4]
    assert {t for _, t in out} == {1}  # a chunk's kernels stay on its own thread
    assert [total for _, total in calls] == [9] * 5 and calls[-1][0] == 9
    assert sorted(done for done, _ in calls) == [done for done, _ in calls]


def test_robometry_threads_chooses_the_default_executor(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    monkeypatch.delenv("ROBOMETRY_THREADS", raising=False)
    assert isinstance(default_executor(), SerialExecutor)
    assert isinstance(open_executor(None), SerialExecutor)
    monkeypatch.setenv("ROBOMETRY_THREADS", "2")
    ex = open_executor(None)
    assert isinstance(ex, ThreadExecutor) and ex.workers == 2
    assert thread_count() == 2  # outside a chunk the kernels split as before


@pytest.mark.parametrize("spec", ["local:0", "local:two", "localhost 8786", "local"])
def test_malformed_dask_values_are_refused(spec: str) -> None:
    with pytest.raises(InputError, match="--dask"):
        open_executor(spec)


def test_unreachable_scheduler_is_a_clear_error_within_10_s() -> None:
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"no Dask scheduler answered at tcp://127\.0\.0\.1:9"):
        open_executor("127.0.0.1:9")
    assert time.perf_counter() - start < 10.0


@pytest.fixture(scope="module")
def cluster() -> Iterator[Executor]:
    """One LocalCluster of two worker processes for the whole module (it is slow to start)."""
    with open_executor("local:2") as ex:
        assert ex.workers == 2
        yield ex


def test_dask_tasks_carry_several_chunks_and_end_with_single_ones() -> None:
    for n, workers in ((148, 2), (9, 2), (1000, 16), (3, 1)):
        batches, remaining = [], n
        while remaining:
            batches.append(min(remaining, chunks_per_task(remaining, workers)))
            remaining -= batches[-1]
        assert max(batches) <= MAX_CHUNKS_PER_TASK and batches[-1] == 1
        assert batches == sorted(batches, reverse=True)  # big tasks first, single ones last
    assert chunks_per_task(148, 2) == MAX_CHUNKS_PER_TASK and chunks_per_task(7, 2) == 1


def test_a_local_cluster_keeps_chunk_order_and_progress_over_many_chunks(
        cluster: Executor) -> None:
    """More chunks than tasks: each task's chunks come back in order, one progress call
    each, and a chunk's result is its own."""
    x = np.arange(300.0)
    slices = chunk_slices(300, 2)  # 150 chunks, tasks of up to 8
    calls: list[tuple[int, int]] = []
    out = cluster.map(_square_sum, (x[s] for s in slices), [2] * 150,
                      lambda done, total: calls.append((done, total)))
    assert out == [_square_sum(x[s]) for s in slices]
    assert len(calls) == 150 and calls[-1] == (300, 300)
    assert [done for done, _ in calls] == sorted(done for done, _ in calls)


def test_a_local_cluster_runs_without_the_profiler_and_with_slow_health_checks(
        cluster: Executor) -> None:
    """Dask's statistical profiler and its 20 ms event-loop tick cost a local worker CPU
    time taken from the chunks; robometry's LocalCluster runs without the first and
    with a 500 ms tick, in the workers and in the scheduler."""
    def settings(dask_worker: object) -> tuple[bool, float]:
        callbacks = dask_worker.periodic_callbacks  # type: ignore[attr-defined]
        return "profile" in callbacks, callbacks["tick"].callback_time

    assert isinstance(cluster, DaskExecutor)
    assert set(cluster.client.run(settings).values()) == {(False, 500.0)}
    scheduler = cluster.client.run_on_scheduler(
        lambda dask_scheduler: dask_scheduler.periodic_callbacks["tick"].callback_time)
    assert scheduler == 500.0


def test_chunks_threads_and_a_local_cluster_leave_the_numbers_unchanged(cluster: Executor) -> None:
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0.0, 0.12, 0, 0, 0]))
    errors = load_errors("paper", abb)
    load = Payload(5.0, np.array([0.03, 0.0, 0.06]))
    q = np.radians([[0, 10, 20, 0, 60, 0], [30, -10, 35, 20, 40, 10]])

    def sweeps(executor: Executor | None, chunk: int) -> list[np.ndarray]:
        wmap = workspace_map(abb, errors, np.random.default_rng(2), n_configs=60, payload=load,
                             chunk=chunk, executor=executor)
        mc = combined_monte_carlo(abb, abb.fk(q), errors, np.random.default_rng(3),
                                  point_names=("P1", "P2"), seed_q=q, payload=load,
                                  n_robots=40, chunk=chunk, executor=executor)
        return [wmap.sensitivity, wmap.positions, mc.AP_P, mc.RP_l]

    reference = sweeps(None, 1000)
    for got in (sweeps(None, 7), sweeps(ThreadExecutor(2), 7), sweeps(cluster, 7)):
        for a, b in zip(reference, got, strict=True):
            np.testing.assert_array_equal(a, b)


def test_sobol_json_is_the_same_serial_on_threads_and_on_local_2(cluster: Executor) -> None:
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0.0, 0.12, 0, 0, 0]))
    q = np.radians([[0, 10, 20, 0, 60, 0], [30, -10, 35, 20, 40, 10]])
    load = Payload(5.0, np.array([0.03, 0.0, 0.06]))

    def run(executor: Executor | None) -> str:
        r = sobol_sensitivity(abb, abb.fk(q), load_errors("paper", abb), np.random.default_rng(9),
                              point_names=("P1", "P2"), samples=16, seed_q=q, payload=load,
                              n_cycles=5, chunk=10, executor=executor)  # tasks of up to 7 chunks
        return json.dumps(sobol_json(r))

    assert run(None) == run(cluster) == run(ThreadExecutor(2))


def test_local_workers_are_single_threaded_and_warm(cluster: Executor) -> None:
    import os

    assert isinstance(cluster, DaskExecutor)
    env = cluster.client.run(lambda: os.environ.get("ROBOMETRY_THREADS"))
    assert set(env.values()) == {"1"} and len(env) == 2
    loaded = cluster.client.run(lambda: "robometry.stiffness" in sys.modules)
    assert all(loaded.values())


@pytest.mark.skipif(sys.platform != "linux" or platform.libc_ver()[0] != "glibc",
                    reason="glibc's malloc tunables")
def test_local_workers_reuse_freed_memory_despite_dasks_malloc_setting(
        cluster: Executor) -> None:
    """Dask starts workers with MALLOC_TRIM_THRESHOLD_ set, which alone would map fresh
    pages for every array above 128 kB (1024 page faults for each 4 MB array); after
    the warm-up a worker reuses the freed block as a plain process does."""
    def faults_per_array() -> tuple[str | None, float]:
        import os
        import resource

        import numpy as np

        np.ones(1 << 19).sum()
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(20):
            np.ones(1 << 19).sum()  # 4 MB, allocated, touched and freed
        after = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        return os.environ.get("MALLOC_TRIM_THRESHOLD_"), (after - before) / 20

    assert isinstance(cluster, DaskExecutor)
    for setting, faults in cluster.client.run(faults_per_array).values():
        assert setting is not None  # Dask's setting is there, and overridden
        assert faults < 100
