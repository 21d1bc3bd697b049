"""How many threads the batched kinematics kernels use, and the splitting of a batch.

The kernels release the GIL (numba ``nogil``), so a batch split into contiguous
slices runs on a small pool of Python threads without any extra compilation. The
count comes from the ``threads`` option of a call, else from the environment
variable ``ROBOMETRY_THREADS`` (a positive integer, or ``all`` for every core the
process may use), else 1: parallel work is opt-in, so concurrent jobs on a shared
machine do not oversubscribe it. The same count runs the chunks of the chunked sweeps
on threads (:class:`robometry.executor.ThreadExecutor`), whose kernels then stay on
their own thread (:func:`one_thread`). Batches below :data:`MIN_PARALLEL` poses always
run on the calling thread, where starting threads would cost more than it saves.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from itertools import pairwise
from typing import Any

import numpy as np

from robometry.errors import InputError
from robometry.spatial import FloatArray

ENV = "ROBOMETRY_THREADS"
MIN_PARALLEL = 16384
"""Poses per call below which a kernel runs on one thread."""

_POOLS: dict[int, ThreadPoolExecutor] = {}
_LOCAL = threading.local()  # .single: this thread runs one chunk of a threaded sweep


def available_cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


def thread_count(threads: int | None = None) -> int:
    """Threads for one kernel call: ``threads`` if given, else ``ROBOMETRY_THREADS``,
    else 1. Raises :class:`InputError` for anything but a positive count (or ``all``)."""
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise InputError(f"threads must be a positive integer, got {threads!r}")
        return threads
    if getattr(_LOCAL, "single", False):
        return 1
    value = os.environ.get(ENV, "").strip()
    if not value:
        return 1
    if value.lower() == "all":
        return available_cores()
    if not value.isdigit() or int(value) < 1:
        raise InputError(f"environment variable {ENV}={value!r}: use a positive integer "
                         "(threads for the kinematics kernels) or 'all'")
    return int(value)


@contextmanager
def one_thread() -> Iterator[None]:
    """Within it, :func:`thread_count` without an explicit count is 1 on this thread: a
    chunk of a sweep that already runs on several threads does not split its kernels
    again (that would only oversubscribe the cores)."""
    before = getattr(_LOCAL, "single", False)
    _LOCAL.single = True
    try:
        yield
    finally:
        _LOCAL.single = before


def _pool(t: int) -> ThreadPoolExecutor:
    pool = _POOLS.get(t)
    if pool is None:
        pool = _POOLS[t] = ThreadPoolExecutor(t, thread_name_prefix="robometry-kernel")
    return pool


def shutdown() -> None:
    """Stop the kernels' idle worker threads (a later threaded call starts new ones):
    what the interpreter's exit would wait for."""
    while _POOLS:
        _POOLS.popitem()[1].shutdown(wait=True)


def _run_pieces(fn: Callable[..., None], pieces: Sequence[tuple[Any, ...]]) -> None:
    """``fn(*piece)`` for every piece at once: the calling thread runs the first piece
    itself (one hand-over fewer, and no core left waiting), the pool the others."""
    futures = [_pool(len(pieces) - 1).submit(fn, *piece) for piece in pieces[1:]]
    fn(*pieces[0])
    for future in futures:
        future.result()


def run_slices(work: Callable[[int, int], None], count: int, threads: int,
               min_parallel: int = MIN_PARALLEL) -> None:
    """``work(a, b)`` over contiguous slices [a, b) of ``count`` items on ``threads``
    threads (the calling thread alone below ``min_parallel`` items)."""
    if threads <= 1 or count < min_parallel:
        work(0, count)
        return
    cuts = np.linspace(0, count, threads + 1).astype(int)
    _run_pieces(work, list(pairwise(cuts)))


def run_split(kernel: Callable[..., None], q: FloatArray, rows: FloatArray, ends: FloatArray,
              out: FloatArray, threads: int) -> None:
    """``kernel(q, rows, ends, out)`` over contiguous slices of the batch on ``threads``
    threads. With R robots (``rows`` (R, …), q in R equal blocks) slices follow the
    robots' blocks, so each slice keeps its own robots' constants."""
    N, R = len(q), rows.shape[0]
    t = min(threads, R if R > 1 else threads)
    if t <= 1 or N < MIN_PARALLEL:
        kernel(q, rows, ends, out)
        return
    if R == 1:
        cuts = np.linspace(0, N, t + 1).astype(int)
        pieces = [(q[a:b], rows, ends, out[a:b]) for a, b in pairwise(cuts)]
    else:
        G = N // R
        robots = np.linspace(0, R, t + 1).astype(int)
        pieces = [(q[a * G:b * G], rows[a:b], ends[a:b], out[a * G:b * G])
                  for a, b in pairwise(robots)]
    _run_pieces(kernel, pieces)
