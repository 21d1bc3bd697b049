"""Start-up (issue #13): ``import robometry`` and ``robometry --help`` load no command
module and none of the numerical or plotting libraries; the help lists every command
from its summary, which is the command's own help."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import typer

from robometry.cli import COMMANDS, app

HEAVY = ("numpy", "numba", "scipy", "pandas", "matplotlib", "plotly", "pydantic", "jinja2",
         "rich")

PROBE = r"""
import json, sys
import robometry
after_import = sorted(sys.modules)
from robometry.cli import app
try:
    app(["--help"], prog_name="robometry")
except SystemExit:
    pass
print(json.dumps([after_import, sorted(sys.modules)]))
"""


# os._exit marked (" quick" on stdout): shows that the program took the quick exit
QUICK_MARK = ("real_exit = os._exit\n"
              "os._exit = lambda code: (os.write(1, b' quick'), real_exit(code))\n")


def _buffered_env() -> dict[str, str]:
    """This environment with standard output block-buffered, as a user's usually is."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}


def _top(names: list[str]) -> set[str]:
    return {n.split(".")[0] for n in names}


def test_import_and_help_load_no_command_module_nor_numerical_library() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True).stdout
    *text, loaded = out.strip().splitlines()
    after_import, after_help = json.loads(loaded)
    assert not _top(after_import) & {*HEAVY, "typer", "click"}
    assert not _top(after_help) & set(HEAVY)
    commands = {f"robometry.cli.{e.module}" for e in COMMANDS.values()}
    assert not commands & set(after_help)
    listed = "\n".join(text)
    for name in COMMANDS:
        assert f"\n  {name} " in listed


def test_every_summary_is_the_first_paragraph_of_its_commands_help() -> None:
    group = typer.main.get_command(app)
    assert isinstance(group, typer.core.TyperGroup)
    for name, entry in COMMANDS.items():
        command = group.get_command(None, name)  # type: ignore[arg-type]
        assert command is not None and command.help is not None, name
        assert " ".join(command.help.split("\n\n")[0].split()) == entry.summary, name


def test_the_kinematics_can_be_imported_before_the_robot_models() -> None:
    # a command module is the first robometry import of a run: no package's __init__
    # may rely on another having been imported first
    subprocess.run([sys.executable, "-c", "import robometry.kinematics.fk; "
                    "import robometry.robot.model"], check=True, capture_output=True)


def test_the_program_keeps_exit_status_and_error_messages() -> None:
    # run() (console script, python -m robometry) ends with a quick exit after main()
    ok = subprocess.run([sys.executable, "-m", "robometry", "--version"], capture_output=True,
                        text=True)
    assert ok.returncode == 0 and ok.stdout.startswith("robometry ")
    bad = subprocess.run([sys.executable, "-m", "robometry", "fk", "no-such-robot",
                          "--joints-deg", "0,0,0,0,0,0"], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "error:" in bad.stderr and "no-such-robot" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_the_quick_exit_runs_atexit_flushes_and_waits_for_threads() -> None:
    # run() skips the modules' teardown (os._exit), not what a normal exit does
    probe = ("import atexit, sys, threading, time\n"
             "from robometry.cli import run\n"
             "atexit.register(lambda: print('atexit ran'))\n"
             "def late():\n"
             "    time.sleep(0.3)\n"
             "    print('thread done', flush=True)\n"
             "if sys.argv[1] == 'thread':\n"
             "    threading.Thread(target=late).start()\n"
             "sys.argv = ['robometry', '--version']\n"
             "print('x' * 100000, end='')  # a full buffer, written at the exit\n"
             "run()\n")
    env = _buffered_env()
    for mode in ("plain", "thread"):
        out = subprocess.run([sys.executable, "-c", probe, mode], capture_output=True,
                             text=True, env=env)
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith("x" * 100000 + "robometry ")
        assert out.stdout.rstrip().endswith("atexit ran")
        assert ("thread done" in out.stdout) == (mode == "thread")


def test_the_kernels_idle_workers_do_not_keep_the_quick_exit_from_running() -> None:
    # os._exit marked: the quick exit is taken although a kernel pool had been started
    probe = ("import os, sys\n"
             "from robometry.kinematics import _threads\n"
             "from robometry.cli import run\n"
             + QUICK_MARK +
             "_threads.run_slices(lambda a, b: None, 40000, 2, 16)  # a pool of 2 workers\n"
             "sys.argv = ['robometry', '--version']\n"
             "run()\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("robometry ") and out.stdout.endswith(" quick")


def test_python_dash_m_robometry_takes_the_quick_exit(tmp_path: Path) -> None:
    # os._exit marked by a sitecustomize: the program run by python -m is its own process
    (tmp_path / "sitecustomize.py").write_text(
        "import os\n" + QUICK_MARK)
    path = os.pathsep.join([str(tmp_path), *filter(None, [os.environ.get("PYTHONPATH")])])
    out = subprocess.run([sys.executable, "-m", "robometry", "--version"], text=True,
                         capture_output=True, env={**os.environ, "PYTHONPATH": path})
    assert out.returncode == 0 and out.stdout.endswith(" quick"), out


def test_a_host_process_and_a_profiler_outlive_the_program(tmp_path: Path) -> None:
    # the quick exit only where the process is the program's: a host running it by
    # runpy goes on after it, a profiler writes its results
    host = ("import runpy, sys\n"
            "sys.argv = ['robometry', '--version']\n"
            "try:\n"
            "    runpy.run_module('robometry', run_name='__main__')\n"
            "except SystemExit as exc:\n"
            "    print('caught', exc.code)\n"
            "print('host goes on')\n")
    out = subprocess.run([sys.executable, "-c", host], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.splitlines()[1:] == ["caught 0", "host goes on"]
    prof = tmp_path / "prof.out"
    done = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(prof), "-m",
                           "robometry", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and prof.stat().st_size > 0


def test_a_failed_write_of_the_output_is_reported() -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full here")
    env = _buffered_env()
    with open("/dev/full", "w") as full:
        out = subprocess.run([sys.executable, "-m", "robometry", "--version"], stdout=full,
                             stderr=subprocess.PIPE, text=True, env=env)
    assert out.returncode == 120  # as Python's own exit where the flush fails
    assert "No space left on device" in out.stderr


def test_a_commands_help_loads_no_numerical_library() -> None:
    # ``robometry study --help`` (issue #13): the study imports its work when it runs
    probe = ("import json, sys\nfrom robometry.cli import app\ntry:\n"
             "    app(['study', '--help'], prog_name='robometry')\nexcept SystemExit:\n"
             "    pass\nprint(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    *text, loaded = out.strip().splitlines()
    # rich draws the command's progress; typer builds a command's options with pydantic
    assert not _top(json.loads(loaded)) & (set(HEAVY) - {"rich", "pydantic"})
    assert "--sobol-samples" in "\n".join(text)
