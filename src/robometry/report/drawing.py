"""Where the report's figures are drawn: in this process, or in a helper process beside
the study.

Importing matplotlib and drawing the study report's figures (text, ticks and 3-D axes
laid out and rendered one by one) cost a single core about as long as the study's
computation. A :class:`FigureDrawer` with ``helpers=1`` starts a quiet child process
(``python -m robometry.report.drawing``) that imports matplotlib while the study
computes and draws each figure handed over to it, one after the other, while this
process goes on with the study, the tables and the files. A figure is a
:data:`FigureJob`: the name of a drawing function of :mod:`robometry.report.figures`
and its arguments (arrays, strings and small dataclasses, sent pickled over a pipe).
Both processes draw with the same code and settings, so a figure is the same PNG
wherever it was drawn.

The child is only a help. Where it cannot start, dies, fails on a figure, or does not
answer within :data:`HELPER_TIMEOUT_S`, this process draws the figures it did not get
(a failure of the figure's own code is then raised here, as without the child); the
child is killed when the drawer is closed, also on an interrupt.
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
from collections import deque
from dataclasses import dataclass, field
from types import TracebackType
from typing import IO, Any

FigureJob = tuple[str, tuple[Any, ...], dict[str, Any]]
"""(name of a figure function in :mod:`robometry.report.figures`, args, kwargs)."""
HELPERS = 1
"""Helper processes of a command on two cores or more: one (a second one's matplotlib
import costs more than it saves on two cores: 1 → 2 helpers made the study 10–20 %
slower here)."""
HELPER_TIMEOUT_S = 120.0
"""The longest this process waits for the child's next figure before drawing it here."""


def draw(job: FigureJob) -> str:
    """The figure of ``job`` as a base64 PNG (100 dpi, its fixed layout)."""
    from robometry.report import figures

    name, args, kwargs = job
    return figures.figure_png_base64(getattr(figures, name)(*args, **kwargs))


class FigureDrawer:
    """Draws :data:`FigureJob` s into base64 PNGs, keyed by the caller's names.

    ``submit`` hands a job over: to the first idle helper process, else it waits for
    one (without helpers it is kept and drawn here by ``results``); ``results`` returns
    every submitted figure. Use it as a context manager: entering starts ``helpers``
    child processes, leaving stops them.
    """

    def __init__(self, helpers: int = 0) -> None:
        self._n_helpers = helpers
        self._helpers: list[_Helper] = []
        self._lock = threading.Condition()
        self._pending: deque[tuple[str, FigureJob]] = deque()
        self._jobs: dict[str, FigureJob | None] = {}
        self._got: dict[str, str] = {}
        self._lost: set[str] = set()  # sent, but the helper failed on it or died

    def __enter__(self) -> FigureDrawer:
        for _ in range(self._n_helpers):
            proc = _start_child()
            if proc is None:
                break
            helper = _Helper(proc)
            self._helpers.append(helper)
            assert proc.stdin is not None and proc.stdout is not None
            threading.Thread(target=_send, args=(helper.outbox, proc.stdin), daemon=True).start()
            threading.Thread(target=self._receive, args=(helper,), daemon=True).start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def helpers_running(self) -> int:
        """How many child processes draw the submitted figures."""
        with self._lock:
            return sum(h.alive for h in self._helpers)

    def submit(self, key: str, job: FigureJob | None) -> None:
        """Hand ``job`` over, to be returned by :meth:`results` under ``key`` (None: no
        figure there, returned as None)."""
        with self._lock:
            self._jobs[key] = job
            if job is not None and any(h.alive for h in self._helpers):
                self._pending.append((key, job))
                self._dispatch()

    def __contains__(self, key: object) -> bool:
        """Whether a job was submitted under ``key``."""
        return key in self._jobs

    def results(self) -> dict[str, str | None]:
        """Every submitted figure as base64 PNG (None where its job was None), by key;
        what the helpers did not deliver is drawn here."""
        with self._lock:
            while self._outstanding():
                if not self._lock.wait(timeout=HELPER_TIMEOUT_S):
                    break  # no answer for that long: the rest is drawn here
        self.close()
        return {key: None if job is None else self._got[key] if key in self._got
                else draw(job) for key, job in self._jobs.items()}

    def close(self) -> None:
        """Stop the helpers (killed: nothing they hold is worth waiting for)."""
        with self._lock:
            helpers, self._helpers = self._helpers, []
            self._pending.clear()
        for h in helpers:
            h.outbox.put(None)
            if h.proc.poll() is None:
                h.proc.kill()
            h.proc.wait()

    def _outstanding(self) -> bool:
        """Whether some helper still owes a figure (called holding the lock)."""
        alive = any(h.alive for h in self._helpers)
        return alive and (bool(self._pending) or any(h.busy is not None for h in self._helpers))

    def _dispatch(self) -> None:
        """The next waiting jobs to the idle helpers (called holding the lock)."""
        for h in self._helpers:
            if self._pending and h.alive and h.busy is None:
                h.busy, job = self._pending.popleft()
                h.outbox.put((h.busy, job))

    def _receive(self, helper: _Helper) -> None:
        """Reader thread of one helper: its answers, until its output ends."""
        assert helper.proc.stdout is not None
        while True:
            try:
                key, ok, png = pickle.load(helper.proc.stdout)
            except Exception:  # end of output, or a cut-off answer: the rest drawn here
                with self._lock:
                    helper.alive = False
                    if helper.busy is not None:
                        self._lost.add(helper.busy)
                    helper.busy = None
                    if not any(h.alive for h in self._helpers):
                        self._pending.clear()
                    self._dispatch()
                    self._lock.notify_all()
                return
            with self._lock:
                if ok:
                    self._got[key] = png
                else:
                    self._lost.add(key)
                helper.busy = None
                self._dispatch()
                self._lock.notify_all()


@dataclass
class _Helper:
    """One child process and what this process knows of it."""

    proc: subprocess.Popen[bytes]
    outbox: queue.Queue[tuple[str, FigureJob] | None] = field(default_factory=queue.Queue)
    busy: str | None = None
    """Key of the job it draws now."""
    alive: bool = True


def _start_child() -> subprocess.Popen[bytes] | None:
    try:
        # -P: the working folder does not go first on the child's path (a file there
        # named like a library would be imported instead of it)
        return subprocess.Popen([sys.executable, "-P", "-m", __name__], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def _send(outbox: queue.Queue[tuple[str, FigureJob] | None], pipe: IO[bytes]) -> None:
    """Writer thread: the jobs to the child, in order, until ``None``."""
    with contextlib.suppress(OSError, ValueError):  # the child gone: results() sees it
        for item in iter(outbox.get, None):
            pickle.dump(item, pipe, protocol=pickle.HIGHEST_PROTOCOL)
            pipe.flush()
        pipe.close()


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


def helpers_wanted() -> int:
    """How many helper processes a command draws its report's figures in:
    :data:`HELPERS` when this process may use two cores or more, none where
    ``ROBOMETRY_THREADS=1`` keeps the command on one core."""
    from robometry.kinematics._threads import ENV, available_cores

    return HELPERS if available_cores() >= 2 and os.environ.get(ENV, "").strip() != "1" else 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command handles an interrupt
    _serve(sys.stdin.buffer, sys.stdout.buffer)


__all__ = ["FigureDrawer", "FigureJob", "draw", "helpers_wanted"]
