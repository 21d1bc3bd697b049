"""Where the report's figures are drawn: in this process, or in a helper process beside
the study.

Importing matplotlib and drawing the study report's figures (text, ticks and 3-D axes
laid out and rendered one by one) cost a single core about as long as the study's
computation. A :class:`FigureDrawer` with ``helper=True`` starts a quiet child process
(``python -P -m robometry.report.drawing``, with this process's import path) that
imports matplotlib while the study computes, and draws the figures handed over to it
while this process goes on with the study, the tables and the files. A figure is a
:data:`FigureJob`: the name of a drawing function of :mod:`robometry.report.figures` and
its arguments, plain arrays, numbers and strings (sent pickled over a pipe; unpickling
them needs NumPy only). Both processes draw with the same code and matplotlib's default
settings, so a figure is the same PNG wherever it was drawn.

The child imports matplotlib once and then forks a twin (:data:`HELPER_SLOTS`; where
the system has ``fork``), which shares that import: the two draw two figures at a time,
each taking the next waiting figure when it has delivered its last.

The child is only a help. Where it cannot start, dies, fails on a figure, or has not
delivered every figure :data:`HELPER_TIMEOUT_S` after they are asked for, this process
draws the figures it did not get (a failure of the figure's own code is then raised
here, as without the child; a figure that a dead twin owed goes to the other drawer);
the child is killed when the drawer is closed, also on an interrupt, and its twin with
it (Linux: the parent-death signal; elsewhere when its pipe of jobs closes, after the
figure it draws). A drawer serves one report.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from types import TracebackType
from typing import IO, Any

FigureJob = tuple[str, tuple[Any, ...], dict[str, Any]]
"""(name of a figure function in :mod:`robometry.report.figures`, args, kwargs)."""
HELPER_TIMEOUT_S = 120.0
"""The longest this process waits, from :meth:`FigureDrawer.results`, for the child's
figures before drawing the missing ones here."""


def draw(job: FigureJob) -> str:
    """The figure of ``job`` as a base64 PNG (100 dpi, its fixed layout), drawn with
    matplotlib's default settings whatever a caller set (so that the helper's figures
    and this process's look the same)."""
    import matplotlib

    from robometry.report import figures

    name, args, kwargs = job
    with matplotlib.rc_context():
        matplotlib.rcdefaults()
        return figures.figure_png_base64(getattr(figures, name)(*args, **kwargs))


HELPER_SLOTS = 2
"""Figures the helper draws at once: after its import of matplotlib it forks a twin
(where the system can), which shares that import and draws beside it."""


class FigureDrawer:
    """Draws :data:`FigureJob` s into base64 PNGs, keyed by the caller's names, for one
    report.

    ``submit`` hands a job over without waiting: it is queued for the helper process
    when one runs (each of the helper's :data:`HELPER_SLOTS` drawers takes the next job
    when it has finished the last), else kept and drawn here by ``results``, which
    returns every submitted figure. Use it as a context manager: entering starts the
    helper (with ``helper=True``), leaving stops it.
    """

    def __init__(self, helper: bool = False) -> None:
        self._want_helper = helper
        self._helper: _Helper | None = None
        self._lock = threading.Condition()
        self._pending: deque[tuple[str, bytes]] = deque()
        self._jobs: dict[str, FigureJob | None] = {}
        self._got: dict[str, str] = {}
        self._done = False

    def __enter__(self) -> FigureDrawer:
        child = _start_child(HELPER_SLOTS) if self._want_helper else None
        if child is not None:
            proc, pipes = child
            helper = self._helper = _Helper(proc, [_Slot(*p) for p in pipes])
            for slot in helper.slots:
                threading.Thread(target=self._send, args=(slot,), daemon=True).start()
                threading.Thread(target=self._receive, args=(helper, slot),
                                 daemon=True).start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def helper_running(self) -> bool:
        """Whether a child process draws the submitted figures."""
        with self._lock:
            return self._helper is not None and self._helper.alive

    @property
    def delivered(self) -> frozenset[str]:
        """The keys of the figures the child has drawn so far."""
        with self._lock:
            return frozenset(self._got)

    def submit(self, key: str, job: FigureJob | None) -> None:
        """Hand ``job`` over, to be returned by :meth:`results` under ``key`` (None: no
        figure there, returned as None). A job that cannot be pickled is drawn here."""
        with self._lock:
            if self._done:
                raise RuntimeError("this FigureDrawer has returned its figures: use a new "
                                   "one for another report")
            if key in self._jobs:
                raise ValueError(f"figure {key!r} was submitted already")
            self._jobs[key] = job
            if job is None or self._helper is None or not self._helper.alive:
                return
            try:
                data = pickle.dumps((key, job), protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # not picklable: drawn here by results()
                return
            self._pending.append((key, data))
            self._dispatch()

    def __contains__(self, key: object) -> bool:
        """Whether a job was submitted under ``key``."""
        return key in self._jobs

    def results(self) -> dict[str, str | None]:
        """Every submitted figure as base64 PNG (None where its job was None), by key;
        what the child did not deliver is drawn here. Called once: the drawer is then
        done."""
        deadline = time.monotonic() + HELPER_TIMEOUT_S
        with self._lock:
            if self._done:
                raise RuntimeError("FigureDrawer.results() was called already")
            self._done = True
            while self._outstanding() and time.monotonic() < deadline:
                self._lock.wait(timeout=max(1e-3, deadline - time.monotonic()))
        self.close()
        return {key: None if job is None else self._got[key] if key in self._got
                else draw(job) for key, job in self._jobs.items()}

    def close(self) -> None:
        """Stop the child and its twin (the child killed: nothing it holds is worth
        waiting for; the twin ends with it, see :func:`_end_with`)."""
        with self._lock:
            helper, self._helper = self._helper, None
            self._pending.clear()
            for slot in helper.slots if helper is not None else ():
                slot.alive, slot.busy = False, None  # a late answer is not taken
        if helper is not None:
            for slot in helper.slots:
                slot.outbox.put(None)
            if helper.proc.poll() is None:
                helper.proc.kill()
            helper.proc.wait()

    def _outstanding(self) -> bool:
        """Whether the child still owes a figure (called holding the lock)."""
        h = self._helper
        return h is not None and h.alive and (
            bool(self._pending) or any(s.busy is not None for s in h.slots if s.alive))

    def _dispatch(self) -> None:
        """The next waiting jobs to the child's idle slots (called holding the lock)."""
        h = self._helper
        if h is None:
            return
        for slot in h.slots:
            if self._pending and slot.alive and slot.busy is None:
                slot.busy = self._pending.popleft()
                slot.outbox.put(slot.busy[1])

    def _gone(self, slot: _Slot) -> None:
        """A slot of the child cannot be used any more: its job goes to another slot, or
        with the last slot every waiting figure is drawn here (called holding the lock)."""
        slot.alive = False
        if slot.busy is not None:
            self._pending.appendleft(slot.busy)
            slot.busy = None
        h = self._helper
        if h is None or not h.alive:
            self._pending.clear()
        else:
            self._dispatch()
        self._lock.notify_all()

    def _send(self, slot: _Slot) -> None:
        """Writer thread: the pickled jobs to one slot, one at a time, until ``None``."""
        try:
            for data in iter(slot.outbox.get, None):
                slot.jobs.write(data)
                slot.jobs.flush()
        except Exception:  # the slot's drawer is gone (a broken pipe)
            with self._lock:
                self._gone(slot)
        finally:
            with contextlib.suppress(OSError):
                slot.jobs.close()

    def _receive(self, helper: _Helper, slot: _Slot) -> None:
        """Reader thread: one slot's answers (key, ok, png), until its output ends."""
        try:
            while True:
                key, ok, png = pickle.load(slot.answers)
                with self._lock:
                    if slot.busy is not None and key == slot.busy[0]:
                        if ok:
                            self._got[key] = png
                        slot.busy = None  # a failed figure is drawn here, and raises here
                    self._dispatch()
                    self._lock.notify_all()
        except Exception:  # end of output, or a cut-off answer: the rest drawn here
            with self._lock:
                self._gone(slot)
        finally:
            slot.answers.close()


@dataclass
class _Slot:
    """One drawer of the child (the child itself, or its twin): its pipes and what this
    process knows of it."""

    jobs: IO[bytes]
    answers: IO[bytes]
    outbox: queue.Queue[bytes | None] = field(default_factory=queue.Queue)
    busy: tuple[str, bytes] | None = None
    """The job it draws now: key and pickled job."""
    alive: bool = True


@dataclass
class _Helper:
    """The child process and its slots."""

    proc: subprocess.Popen[bytes]
    slots: list[_Slot]

    @property
    def alive(self) -> bool:
        return any(s.alive for s in self.slots)


def _start_child(slots: int) -> tuple[subprocess.Popen[bytes],
                                      list[tuple[IO[bytes], IO[bytes]]]] | None:
    """The helper process, quiet, on this process's import path (so that it imports
    the same robometry and matplotlib), with ``slots`` pairs of pipes (jobs to it,
    answers from it: descriptors of their own, so that whatever a library prints in the
    child cannot mix with them); None where it cannot start (a frozen application has
    no ``python -m``; no descriptors to hand over on Windows)."""
    if getattr(sys, "frozen", False) or os.name == "nt":
        return None
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    ours: list[int] = []
    theirs: list[int] = []
    for _ in range(slots):
        jobs_r, jobs_w = os.pipe()
        answers_r, answers_w = os.pipe()
        ours += [jobs_w, answers_r]
        theirs += [jobs_r, answers_w]
    try:
        # -P: the working folder does not go first on the child's path (a file there
        # named like a library would be imported instead of it)
        proc = subprocess.Popen([sys.executable, "-P", "-m", __name__, *map(str, theirs)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env, pass_fds=theirs)
    except (OSError, ValueError):
        for fd in ours:
            os.close(fd)
        return None
    finally:
        for fd in theirs:
            os.close(fd)
    return proc, [(os.fdopen(ours[2 * k], "wb"), os.fdopen(ours[2 * k + 1], "rb"))
                  for k in range(slots)]


def _serve(fds: list[int]) -> None:
    """The child: import matplotlib, fork a twin for each further pair of descriptors
    (jobs, answers) where the system can, and draw each job read from its pair's jobs,
    writing (key, ok, png) back. The twin shares the import (copy on write); a pair
    without its twin is closed, so that the command gives its jobs to the others."""
    from robometry.report import figures  # noqa: F401  (matplotlib, before the first job)

    pairs = [(fds[k], fds[k + 1]) for k in range(0, len(fds), 2)]
    mine, twin = pairs[0], False
    if len(pairs) > 1 and hasattr(signal, "SIGCHLD"):
        signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # a twin that ends is reaped at once
    parent = os.getpid()
    for pair in pairs[1:]:
        with contextlib.suppress(OSError):  # no twin: its pair is closed below
            twin = hasattr(os, "fork") and os.fork() == 0
        if twin:  # this pair only
            _end_with(parent)
            mine = pair
            break
    for pair in pairs:
        if pair != mine:
            for fd in pair:
                os.close(fd)
    try:
        _draw_jobs(os.fdopen(mine[0], "rb"), os.fdopen(mine[1], "wb"))
    finally:
        if twin:
            os._exit(0)  # nothing of the child's own exit to run twice


def _end_with(parent: int) -> None:
    """The twin ends when the child that forked it does, killed by the command or not
    (Linux: the kernel's parent-death signal; elsewhere the twin ends when its jobs' pipe
    closes, after the figure it draws)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(Exception):  # no prctl: as elsewhere
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the child ended before the signal was asked for
        os._exit(0)


def _draw_jobs(jobs: IO[bytes], answers: IO[bytes]) -> None:
    """Draw each job read from ``jobs`` and write (key, ok, png) to ``answers``, until
    the jobs end."""
    while True:
        try:
            key, job = pickle.load(jobs)
        except EOFError:
            return
        try:
            answer = (key, True, draw(job))
        except Exception as exc:  # redrawn in the study's process, which reports it
            answer = (key, False, repr(exc))
        pickle.dump(answer, answers, protocol=pickle.HIGHEST_PROTOCOL)
        answers.flush()


def helper_wanted() -> bool:
    """Whether a command draws its report's figures in a helper process: when this
    process may use two cores or more, unless ``ROBOMETRY_THREADS=1`` keeps the command
    on one core."""
    from robometry.kinematics._threads import ENV, available_cores

    value = os.environ.get(ENV, "").strip()
    return available_cores() >= 2 and not (value.isdigit() and int(value) == 1)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command handles an interrupt
    _serve([int(fd) for fd in sys.argv[1:]])


__all__ = ["HELPER_SLOTS", "HELPER_TIMEOUT_S", "FigureDrawer", "FigureJob", "draw", "helper_wanted"]
