"""The timers the benchmarks use: the best of repeated calls after a warm-up, and routes
interleaved round by round; the CPU they ran on, and the writing of their reports."""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from robometry.files import atomic_write_text


def best_of(fn: Callable[[], object], repeats: int) -> float:
    """Seconds of the fastest of ``repeats`` calls, after one warm-up call (numba
    compilation and caches excluded)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def interleaved(routes: dict[str, Callable[[], Any]], rounds: int,
                clock: Callable[[], float] = time.perf_counter) -> dict[str, list[float]]:
    """Seconds (by ``clock``: wall time, or ``time.thread_time`` for the calling thread's
    CPU) of each route in each of ``rounds`` rounds; in every round the routes run once
    each, in turn (after one warm-up call each), so load changes hit all alike."""
    for fn in routes.values():
        fn()
    times: dict[str, list[float]] = {k: [] for k in routes}
    for _ in range(rounds):
        for key, fn in routes.items():
            t0 = clock()
            fn()
            times[key].append(clock() - t0)
    return times


def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (or the platform string)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def save_results(path: Path, text: str) -> None:
    """The results file ``path`` = ``text`` (a benchmark's tables), followed by the notes
    of the file it replaces, from its first ``## `` heading on (written whole or not at
    all; the file is the benchmark's own)."""
    notes = ""
    if path.is_file():
        old = path.read_text(encoding="utf-8")
        notes = old[old.index("\n## "):] if "\n## " in old else ""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text.rstrip("\n") + "\n" + notes, replace_any=True)
