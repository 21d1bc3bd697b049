"""The ``robometry`` command line (typer + rich).

Commands load lazily: :data:`COMMANDS` maps each command name to the module under
``robometry.cli`` that defines it and to its one-line summary, and that module is
imported only when the command runs (or its own ``--help`` is asked for);
``robometry --help`` lists the commands from the summaries alone, so it imports no
command module (nor NumPy). A module adds its commands to the Typer app it is given
through ``register(app)``; to add a command, write it there and add its name, module
and the first paragraph of its docstring to :data:`COMMANDS` (a test compares them).
Errors derived from :class:`~robometry.errors.RobometryError` are printed without a
traceback and exit with status 2.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import sys
from typing import TYPE_CHECKING, Any, NamedTuple, NoReturn

import typer
from typer.core import TyperCommand, TyperGroup

from robometry.errors import RobometryError

if TYPE_CHECKING:
    from types import FrameType

    from rich.console import Console


class CommandEntry(NamedTuple):
    """Where a command is defined and what ``robometry --help`` says of it."""

    module: str
    """Module of ``robometry.cli`` whose ``register(app)`` defines the command."""
    summary: str
    """The first paragraph of the command's help, on one line."""


COMMANDS: dict[str, CommandEntry] = {
    "robots": CommandEntry("robots", "List the built-in robots."),
    "robot": CommandEntry("robots", "Inspect a robot model."),
    "fk": CommandEntry("kinematics", "Forward kinematics: pose of the measuring point for "
                       "given joint angles."),
    "ik": CommandEntry("kinematics", "Inverse kinematics: every joint solution (branch) "
                       "reaching a pose."),
    "plan": CommandEntry("plan", "Plan an ISO 9283 pose test: cube, plane, P1-P5 (and the "
                         "arc M1-M7)."),
    "sensitivity": CommandEntry("sensitivity", "Sensitivity of AP/RP to kinematic, "
                                "repeatability and stiffness errors."),
    "evaluate": CommandEntry("evaluate", "Evaluate ISO 9283:1998 pose characteristics (AP, "
                             "RP, vAP, AD/RD, stabilization, overshoot, drift, "
                             "exchangeability, minimum positioning time) of measured poses "
                             "against their command poses."),
    "evaluate-path": CommandEntry("evaluate_path", "Evaluate ISO 9283:1998 path accuracy and "
                                  "repeatability AT/RT (also on reorientation), cornering "
                                  "CR/CO, path velocity AV/RV/FV, static compliance and "
                                  "weaving WS/WF from measured paths against the command "
                                  "path."),
    "calibrate": CommandEntry("identify", "Kinematic calibration with the paper's repeated "
                              "80/20 splits (Sec. 4.3.1), in the instrument's frame, with "
                              "reflectors in the flange found from the data."),
    "identify-stiffness": CommandEntry("identify", "Joint stiffness from loaded measurements "
                                       "with repeated 30/10 splits (Sec. 4.3.2)."),
    "identify-repeatability": CommandEntry("identify", "Joint repeatability errors from "
                                           "repeated single-joint moves (Table 4)."),
    "simulate-measurements": CommandEntry("identify", "Simulated identification data from the "
                                          "virtual robot and a virtual tracker."),
    "axes": CommandEntry("axes", "Circle point analysis: each joint's axis from single-joint "
                         "moves."),
    "simulate-test": CommandEntry("simulate", "Simulate a pose test: one robot drawn with all "
                                  "errors, measured by a tracker."),
    "study": CommandEntry("study", "Run the whole sensitivity study and write DIR/index.html "
                          "with CSV and JSON."),
}
"""Command name → where it is defined and its summary, in the order ``--help`` lists them."""


class _LazyGroup(TyperGroup):
    """The top-level group: a command's module is imported when the command is asked for;
    the list in ``--help`` comes from :data:`COMMANDS` without importing any."""

    def list_commands(self, ctx: Any) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            sub = typer.Typer(rich_markup_mode=None)
            importlib.import_module(f"robometry.cli.{COMMANDS[cmd_name].module}").register(sub)
            for name, command in typer.main.get_group(sub).commands.items():
                self.commands.setdefault(name, command)
        return self.commands.get(cmd_name)

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        # the summaries stand in for the commands; click shortens them as it would the
        # commands' own help (first sentence, to the width left beside the names)
        limit = formatter.width - 6 - max(len(n) for n in COMMANDS)
        rows = [(name, TyperCommand(name, help=entry.summary).get_short_help_str(limit))
                for name, entry in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


app = typer.Typer(
    name="robometry",
    cls=_LazyGroup,
    help="Metrology of serial industrial robots: ISO 9283 tests, calibration, sensitivity.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts say "[mm]"; not rich markup
)


def _show_version(value: bool) -> None:
    if value:
        from robometry import __version__

        print(f"robometry {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: bool = typer.Option(False, "--version", callback=_show_version, is_eager=True,
                                 help="Print robometry's version and exit."),
) -> None:
    """Metrology of serial industrial robots: ISO 9283 tests, calibration, sensitivity."""


def run() -> None:
    """The program ``robometry`` (console script and ``python -m robometry``): :func:`main`,
    then a quick exit. The interpreter's last garbage collection walks every object the
    run made (NumPy, numba's compiled kernels, matplotlib: about 0.5 s), only for the OS
    to free the memory anyway; objects are frozen out of it instead, and where the
    process is the program's own the teardown of every imported module (about 0.06 s)
    is skipped (:func:`_quick_exit`). atexit handlers and the flushing of streams still
    run, and every output is closed before this."""
    try:
        main()
    except SystemExit as exc:
        code = exc.code
    else:
        code = 0
    finally:
        gc.disable()
        gc.freeze()
    if (code is None or isinstance(code, int)) and _own_process():
        _quick_exit(code or 0)
    sys.exit(code)


def _own_process() -> bool:
    """Whether this process is the program alone: :func:`run` called by the console
    script's module code or by ``python -m robometry`` — not by a host that goes on
    after it (``runpy``, IPython's ``%run``, a test runner), nor under a profiler,
    tracer or debugger, which write their results after the program returns."""
    if sys.getprofile() is not None or sys.gettrace() is not None:
        return False
    try:
        frame: FrameType | None = sys._getframe(2)  # run()'s caller
    except (AttributeError, ValueError):  # not CPython
        return False
    callers: list[FrameType] = []
    while frame is not None:
        callers.append(frame)
        frame = frame.f_back
    if len(callers) == 1:  # the console script's module code
        return True
    outer = callers[-1]  # python -m robometry: runpy's frames only above __main__
    return (outer.f_code.co_name == "_run_module_as_main"
            and outer.f_locals.get("mod_name") in ("robometry", "robometry.__main__")
            and all(f.f_globals.get("__name__") == "runpy" for f in callers[1:]))


def _quick_exit(code: int) -> None:
    """End the process with status ``code`` as the interpreter would — atexit handlers
    run, standard streams flushed (where a flush fails: the error on stderr, status
    120, as Python's; nothing said of a closed pipe) — without tearing down every
    module. Where another (non-daemon) thread still runs, the interpreter's own exit
    waits for it instead."""
    import atexit
    import errno
    import os
    import threading

    kernel_threads = sys.modules.get("robometry.kinematics._threads")
    if kernel_threads is not None:  # idle workers: what a normal exit would join
        kernel_threads.shutdown()
    if any(t.is_alive() and not t.daemon for t in threading.enumerate()
           if t is not threading.main_thread()):
        sys.exit(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        if stream is None or getattr(stream, "closed", False):
            continue
        try:
            stream.flush()
        except OSError as exc:
            code = 120
            if exc.errno != errno.EPIPE:
                with contextlib.suppress(OSError, ValueError):
                    os.write(2, f"robometry: writing the output failed: {exc}\n".encode())
    os._exit(code)


def main() -> None:
    """Console entry point (in-process callers, e.g. tests, use this one)."""
    try:
        app()
    except RobometryError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:  # outputs are whole or absent, so nothing half-written stays
        _interrupted()
    except SystemExit as exc:  # typer turns Ctrl-C into exit status 130, silently
        if exc.code == 130 and _from_interrupt(exc):
            _interrupted()
        raise
    except OSError as exc:  # a file that cannot be read or written, named by the OS
        where = f"{exc.filename}: " if exc.filename else ""
        _fail(f"{where}{exc.strerror or exc}")


def _interrupted() -> NoReturn:
    _err_console().print("interrupted; no output was left half-written", highlight=False)
    sys.exit(130)


def _from_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while handling a KeyboardInterrupt (its chain of
    causes and contexts holds one)."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return False


def _err_console() -> Console:
    from rich.console import Console  # lazy: --help and successful runs do without it

    return Console(stderr=True)


def _fail(message: str) -> None:
    from rich.markup import escape

    _err_console().print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    sys.exit(2)
