"""Where the report's figures are drawn: in this process, or in a helper process beside
the study.

Importing matplotlib and drawing the study report's figures (text, ticks and 3-D axes
laid out and rendered one by one) cost a single core about as long as the study's
computation. A :class:`FigureDrawer` with ``helper=True`` starts a quiet child process
(``python -P -m robometry.report.drawing``, with this process's import path) that
imports matplotlib while the study computes, and draws the figures handed over to it
one after the other while this process goes on with the study, the tables and the
files. A figure is a :data:`FigureJob`: the name of a drawing function of
:mod:`robometry.report.figures` and its arguments, plain arrays, numbers and strings
(sent pickled over a pipe; unpickling them needs NumPy only). Both processes draw with
the same code and matplotlib's default settings, so a figure is the same PNG wherever
it was drawn.

The child is only a help. Where it cannot start, dies, fails on a figure, or has not
delivered every figure :data:`HELPER_TIMEOUT_S` after they are asked for, this process
draws the figures it did not get (a failure of the figure's own code is then raised
here, as without the child); the child is killed when the drawer is closed, also on an
interrupt. A drawer serves one report.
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


class FigureDrawer:
    """Draws :data:`FigureJob` s into base64 PNGs, keyed by the caller's names, for one
    report.

    ``submit`` hands a job over without waiting: it is queued for the helper process
    when one runs (the helper takes the next job when it has finished the last), else
    kept and drawn here by ``results``, which returns every submitted figure. Use it as
    a context manager: entering starts the helper (with ``helper=True``), leaving stops
    it.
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
        child = _start_child() if self._want_helper else None
        if child is not None:
            helper = self._helper = _Helper(*child)
            threading.Thread(target=self._send, args=(helper,), daemon=True).start()
            threading.Thread(target=self._receive, args=(helper,), daemon=True).start()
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
        """Stop the child (killed: nothing it holds is worth waiting for)."""
        with self._lock:
            helper, self._helper = self._helper, None
            self._pending.clear()
        if helper is not None:
            helper.outbox.put(None)
            if helper.proc.poll() is None:
                helper.proc.kill()
            helper.proc.wait()

    def _outstanding(self) -> bool:
        """Whether the child still owes a figure (called holding the lock)."""
        h = self._helper
        return h is not None and h.alive and (bool(self._pending) or h.busy is not None)

    def _dispatch(self) -> None:
        """The next waiting job to the child when it is idle (called holding the lock)."""
        h = self._helper
        if self._pending and h is not None and h.alive and h.busy is None:
            h.busy, data = self._pending.popleft()
            h.outbox.put(data)

    def _gone(self, helper: _Helper) -> None:
        """The child cannot be used any more: its figures are drawn here (called
        holding the lock)."""
        helper.alive = False
        helper.busy = None
        self._pending.clear()
        self._lock.notify_all()

    def _send(self, helper: _Helper) -> None:
        """Writer thread: the pickled jobs to the child, one at a time, until ``None``."""
        pipe = helper.proc.stdin
        assert pipe is not None
        try:
            for data in iter(helper.outbox.get, None):
                pipe.write(data)
                pipe.flush()
        except Exception:  # the child is gone (a broken pipe)
            with self._lock:
                self._gone(helper)
        finally:
            with contextlib.suppress(OSError):
                pipe.close()

    def _receive(self, helper: _Helper) -> None:
        """Reader thread: the child's answers (key, ok, png), until its output ends."""
        pipe = helper.answers
        try:
            while True:
                key, ok, png = pickle.load(pipe)
                with self._lock:
                    if ok and key == helper.busy:
                        self._got[key] = png
                    helper.busy = None  # a failed figure is drawn here, and raises here
                    self._dispatch()
                    self._lock.notify_all()
        except Exception:  # end of output, or a cut-off answer: the rest drawn here
            with self._lock:
                self._gone(helper)
        finally:
            pipe.close()


@dataclass
class _Helper:
    """The child process and what this process knows of it."""

    proc: subprocess.Popen[bytes]
    answers: IO[bytes]
    outbox: queue.Queue[bytes | None] = field(default_factory=queue.Queue)
    busy: str | None = None
    """Key of the job it draws now."""
    alive: bool = True


def _start_child() -> tuple[subprocess.Popen[bytes], IO[bytes]] | None:
    """The helper process, quiet, on this process's import path (so that it imports
    the same robometry and matplotlib), and the pipe its answers come on (a descriptor
    of their own: whatever a library prints in the child cannot mix with them); None
    where it cannot start (a frozen application has no ``python -m``; no descriptors
    to hand over on Windows)."""
    if getattr(sys, "frozen", False):
        return None
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    read_fd, write_fd = os.pipe()
    try:
        # -P: the working folder does not go first on the child's path (a file there
        # named like a library would be imported instead of it)
        proc = subprocess.Popen([sys.executable, "-P", "-m", __name__, str(write_fd)],
                                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env, pass_fds=(write_fd,))
    except (OSError, ValueError):
        os.close(read_fd)
        return None
    finally:
        os.close(write_fd)
    return proc, os.fdopen(read_fd, "rb")


def _serve(jobs: IO[bytes], answers: IO[bytes]) -> None:
    """The child: draw each job read from ``jobs`` and write (key, ok, png) back."""
    from robometry.report import figures  # noqa: F401  (matplotlib, before the first job)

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
    _serve(sys.stdin.buffer, os.fdopen(int(sys.argv[1]), "wb"))


__all__ = ["HELPER_TIMEOUT_S", "FigureDrawer", "FigureJob", "draw", "helper_wanted"]
