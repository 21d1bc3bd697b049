"""One executor for every chunked sweep: workspace maps, the combined Monte Carlo, the
ISO-vs-arc validation, the design searches' candidate Jacobians and global sensitivity.

A sweep is a pure function applied to a sequence of chunk payloads; the executor
returns the results in chunk order, whatever ran them and in whatever order they
finished. Every random input of a chunk is fixed before the chunk runs — drawn in
order by the caller as it builds the payloads (so a sweep keeps the numbers of its
single-stream seeding), or carried in the payload itself (Sobol samples) — so the
same seed gives the same numbers on the serial backend and on any Dask cluster.

* :class:`SerialExecutor` — the default; runs the chunks in this process, needs no Dask.
* :class:`ThreadExecutor` — the default when ``ROBOMETRY_THREADS`` asks for more than
  one thread: the chunks on that many threads of this process (the kernels release
  the GIL), each chunk's kernels on its own thread.
* :class:`DaskExecutor` — a ``distributed.Client`` of a running scheduler
  (``dask scheduler``; robometry only takes its address) or of a
  ``distributed.LocalCluster`` of N single-threaded worker processes. A Dask task
  carries up to :data:`MAX_CHUNKS_PER_TASK` consecutive chunks (Dask's own cost per
  task is paid once for them) and runs them one after the other; at most
  ``2 × workers`` tasks are in flight, so the caller's memory stays bounded by the
  chunk size. Every worker imports and loads the kernels when the executor opens
  (:func:`warm_up`), so that start-up is paid there, not in the first chunks, and gets
  back glibc's usual reuse of freed memory (:func:`reuse_freed_memory`). A local
  cluster runs without Dask's statistical profiler and with slower health and memory
  checks (:data:`LOCAL_DASK_CONFIG`).

``progress(done, total)`` is called after each chunk with the work done so far, in the
units of the chunk ``sizes`` the caller gives (configurations, robots, samples).
"""

from __future__ import annotations

import ctypes
import logging
import platform
import re
import socket
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence
from itertools import islice
from typing import Any, TypeVar

from robometry.errors import InputError

Progress = Callable[[int, int], None]
P = TypeVar("P")
R = TypeVar("R")
CONNECT_TIMEOUT_S = 3.0
"""How long to wait for a Dask scheduler before giving up (the CLI answers within 10 s)."""


def chunk_slices(n: int, size: int) -> list[slice]:
    """Consecutive slices of at most ``size`` items covering ``range(n)``."""
    if size < 1:
        raise InputError(f"chunk size must be at least 1, got {size}")
    return [slice(start, min(start + size, n)) for start in range(0, n, size)]


class Executor(ABC):
    """Runs a pure function over chunk payloads; results in chunk order."""

    workers: int = 1

    @abstractmethod
    def map(self, fn: Callable[[P], R], payloads: Iterable[P], sizes: Sequence[int],
            progress: Progress | None = None) -> list[R]:
        """``[fn(p) for p in payloads]``; ``sizes`` (one per payload) weigh the progress."""

    def close(self) -> None:  # noqa: B027 - a no-op unless the executor holds something
        """Release what the executor holds (a local cluster, a client connection)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @abstractmethod
    def describe(self) -> str:
        """Where the chunks run, in words (stated in outputs)."""


class SerialExecutor(Executor):
    """Every chunk in this process, one after the other (payloads built lazily)."""

    def map(self, fn: Callable[[P], R], payloads: Iterable[P], sizes: Sequence[int],
            progress: Progress | None = None) -> list[R]:
        total, done, out = sum(sizes), 0, []
        for payload, size in zip(payloads, sizes, strict=True):
            out.append(fn(payload))
            done += size
            if progress is not None:
                progress(done, total)
        return out

    def describe(self) -> str:
        return "serial (this process)"


class ThreadExecutor(Executor):
    """Chunks on ``threads`` threads of this process, at most ``2 × threads`` in flight
    (payloads built lazily, in order, on the calling thread); a chunk's kernels do not
    split again (:func:`robometry.kinematics._threads.one_thread`)."""

    def __init__(self, threads: int) -> None:
        self.workers = threads

    def map(self, fn: Callable[[P], R], payloads: Iterable[P], sizes: Sequence[int],
            progress: Progress | None = None) -> list[R]:
        from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

        from robometry.kinematics._threads import one_thread

        def run(payload: P) -> R:
            with one_thread():
                return fn(payload)

        total, done = sum(sizes), 0
        results: dict[int, R] = {}
        index_of: dict[Future[R], int] = {}
        pending = iter(enumerate(payloads))
        with ThreadPoolExecutor(self.workers, thread_name_prefix="robometry-chunk") as pool:
            def submit() -> None:
                item = next(pending, None)
                if item is not None:
                    index_of[pool.submit(run, item[1])] = item[0]

            for _ in range(2 * self.workers):
                submit()
            while index_of:
                finished, _ = wait(index_of, return_when=FIRST_COMPLETED)
                for future in finished:
                    i = index_of.pop(future)
                    results[i] = future.result()
                    done += sizes[i]
                    if progress is not None:
                        progress(done, total)
                    submit()
        return [results[i] for i in range(len(results))]

    def describe(self) -> str:
        return f"{self.workers} threads of this process (ROBOMETRY_THREADS)"


def default_executor() -> Executor:
    """The executor of a sweep given none: :class:`ThreadExecutor` on
    ``ROBOMETRY_THREADS`` threads when that asks for more than one, else
    :class:`SerialExecutor`."""
    from robometry.kinematics._threads import thread_count

    threads = thread_count()
    return ThreadExecutor(threads) if threads > 1 else SerialExecutor()


MAX_CHUNKS_PER_TASK = 8
"""Most chunks one Dask task carries. Each task costs Dask about 20 ms of CPU time
(11 ms in the driver — client and a local scheduler —, 8 ms on the worker), 6–8 % of a
0.25 s Sobol' chunk taken from the cores that run the chunks; 8 chunks a task cut that
to 1 % (benchmarks/RESULTS-sobol.md)."""


def chunks_per_task(remaining: int, workers: int) -> int:
    """Chunks the next Dask task carries when ``remaining`` are still to hand out: at
    most :data:`MAX_CHUNKS_PER_TASK`, and few enough that about 4 tasks per worker
    remain, so the last tasks are single chunks and the workers finish within about a
    chunk of each other."""
    return max(1, min(MAX_CHUNKS_PER_TASK, remaining // (4 * workers)))


def _call(fn: Callable[[P], R], payloads: list[P]) -> list[R]:
    """``fn`` on each payload of a task, in order, on a Dask worker (``fn`` arrives there
    once, scattered); one chunk's temporaries at a time."""
    return [fn(payload) for payload in payloads]


class DaskExecutor(Executor):
    """Chunks as futures of a ``distributed.Client``; progress follows the futures."""

    def __init__(self, client: Any, cluster: Any = None, label: str = "") -> None:
        self.client = client
        self.cluster = cluster
        self.label = label
        self.workers = max(1, sum(client.nthreads().values()))

    def map(self, fn: Callable[[P], R], payloads: Iterable[P], sizes: Sequence[int],
            progress: Progress | None = None) -> list[R]:
        from distributed import as_completed

        total, done = sum(sizes), 0
        results: dict[int, R] = {}
        first_of: dict[str, int] = {}  # a task's first chunk
        pending = iter(payloads)
        window = as_completed()
        # the function (with what it carries: the model, the plan) goes to every worker
        # once, not with each chunk: a worker unpickles it once and keeps its caches
        shared = self.client.scatter(fn, broadcast=True, hash=False)
        handed_out = 0

        def submit() -> bool:
            nonlocal handed_out
            batch = list(islice(pending, chunks_per_task(len(sizes) - handed_out,
                                                         self.workers)))
            if not batch:
                return False
            future = self.client.submit(_call, shared, batch, pure=False)
            first_of[future.key] = handed_out
            handed_out += len(batch)
            window.add(future)
            return True

        try:
            for _ in range(2 * self.workers):
                if not submit():
                    break
            for future in window:
                first = first_of.pop(future.key)
                for i, result in enumerate(future.result(), start=first):
                    results[i] = result
                    done += sizes[i]
                    if progress is not None:
                        progress(done, total)
                future.release()
                submit()
        finally:
            shared.release()
        return [results[i] for i in range(len(results))]

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def describe(self) -> str:
        return f"Dask {self.label} ({self.workers} worker threads)"


SINGLE_THREADED = {"ROBOMETRY_THREADS": "1", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                   "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Environment of local workers: one thread each (one worker per core does the parallel
work; threads inside a worker would compete with the other workers)."""


LOCAL_DASK_CONFIG = {"distributed.worker.profile.enabled": False,
                     "distributed.admin.tick.interval": "500ms",
                     "distributed.worker.memory.monitor-interval": "1s",
                     "distributed.admin.system-monitor.interval": "5s"}
"""Dask settings of the LocalCluster that ``local:N`` starts, which shares the machine's
cores with it. Dask's statistical profiler wakes each worker's event loop every 10 ms
to walk the running chunk's stack (a worker spent 3.3 s of CPU time beside 12.2 s of
chunks with it, 0.7 s without); the event-loop health tick every 20 ms, the memory
monitor every 100 ms and the system monitor every 500 ms in the scheduler, the
nannies and the workers took 0.19 s of CPU time per second of an idle 2-worker
cluster, 0.025 s at these intervals (benchmarks/RESULTS-sobol.md). robometry reads no
profile or dashboard; a running scheduler's workers (an address) keep their own
settings."""


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
"""glibc's ``mallopt`` parameter numbers (``<malloc.h>``)."""
MMAP_THRESHOLD_BYTES = 32 << 20
"""Blocks up to this size come from the heap and are reused when freed: the ceiling
glibc's adaptive threshold reaches by itself (``DEFAULT_MMAP_THRESHOLD_MAX``, 64-bit)."""


def reuse_freed_memory() -> bool:
    """Let this process reuse freed blocks of up to :data:`MMAP_THRESHOLD_BYTES` instead
    of mapping fresh pages for every array; True when set (Linux with glibc).

    Dask starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``. Setting any malloc
    tunable switches off glibc's adaptive mmap threshold, so every array above 128 kB
    is then a fresh ``mmap``: page faults and zero-filling on each allocation, which
    made a Sobol' chunk cost 1.6–2× the CPU time in a worker that it costs in a plain
    process (benchmarks/RESULTS-sobol.md). This sets the threshold the adaptive rule
    would reach, and a trim threshold twice that (as the adaptive rule does)."""
    if sys.platform != "linux" or platform.libc_ver()[0] != "glibc":
        return False
    libc = ctypes.CDLL(None)
    return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
                and libc.mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD_BYTES))


def warm_up() -> None:
    """Import the kernels on a worker and load their compiled code (numba's cache), so
    that the first chunk a worker gets costs what the others cost; and let the worker
    reuse freed memory as a plain process does (:func:`reuse_freed_memory`)."""
    import numpy as np

    reuse_freed_memory()

    # the layers the sweeps evaluate with (not the analyses: they import this module)
    import robometry.iso9283.evaluate
    import robometry.simulation.virtual_robot  # noqa: F401
    from robometry.robot import load_robot
    from robometry.stiffness import deflected_cycles

    model = load_robot("abb-irb1410")
    q = np.zeros((1, 1, 2, model.n_joints))
    deflected_cycles(model, q, stiffness_nm_per_rad=model.stiffness[None],
                     kinematic_vectors=model.kinematic_vector()[None])
    model.fk(q[0, 0])


_LOCAL = re.compile(r"local:(\d+)")
_ADDRESS = re.compile(r"([a-z]+://)?[^\s:/]+(:\d+)?")


def open_executor(spec: str | None) -> Executor:
    """The executor named by a ``--dask`` value: None → :func:`default_executor`
    (serial, or threads by ``ROBOMETRY_THREADS``); ``local:N`` → a
    LocalCluster of N single-threaded worker processes; otherwise the address of a
    running Dask scheduler (``tcp://host:8786``). Raises :class:`InputError` when Dask
    is not installed or the scheduler cannot be reached within
    :data:`CONNECT_TIMEOUT_S`."""
    if spec is None:
        return default_executor()
    local = _LOCAL.fullmatch(spec)
    if local is None and (spec.startswith("local") or not _ADDRESS.fullmatch(spec)):
        raise InputError(f"--dask {spec!r}: give local:N (N worker processes on this machine, "
                         "e.g. local:2) or the address of a running Dask scheduler, e.g. "
                         "tcp://host:8786")
    if local is not None and int(local.group(1)) < 1:
        raise InputError(f"--dask {spec!r}: a local cluster needs at least one worker, e.g. "
                         "local:2")
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("--dask needs Dask's distributed scheduler, an optional extra: "
                         "pip install 'robometry[dask]'") from None
    if local is not None:
        with dask.config.set(LOCAL_DASK_CONFIG):  # the scheduler, the nannies, their workers
            cluster = LocalCluster(n_workers=int(local.group(1)), threads_per_worker=1,
                                   processes=True, dashboard_address=":0",
                                   silence_logs=logging.ERROR, env=dict(SINGLE_THREADED))
        client = Client(cluster)
        client.run(warm_up)
        return DaskExecutor(client, cluster, f"LocalCluster {spec}")
    address = spec if "://" in spec else f"tcp://{spec}"
    try:
        if address.startswith("tcp://"):  # a refused or silent port fails here, at once
            host, _, port = address[len("tcp://"):].rpartition(":")
            socket.create_connection((host or port, int(port) if host else 8786),
                                     timeout=CONNECT_TIMEOUT_S).close()
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except Exception as exc:  # refused, timed out, or something else answered there
        raise InputError(f"--dask {spec}: no Dask scheduler answered at {address} within "
                         f"{CONNECT_TIMEOUT_S:g} s ({exc.__class__.__name__}); start one "
                         "(`dask scheduler`, then `dask worker ADDRESS` on each machine) and "
                         "give its address, or use --dask local:N") from None
    client.run(warm_up)
    return DaskExecutor(client, None, f"scheduler {address}")
