"""Start-up (issue #13): ``import robometry`` and ``robometry --help`` load no command
module and none of the numerical or plotting libraries; the help lists every command
from its summary, which is the command's own help."""

from __future__ import annotations

import json
import os
import subprocess
import sys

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
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # buffered
    for mode in ("plain", "thread"):
        out = subprocess.run([sys.executable, "-c", probe, mode], capture_output=True,
                             text=True, env=env)
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith("x" * 100000 + "robometry ")
        assert out.stdout.rstrip().endswith("atexit ran")
        assert ("thread done" in out.stdout) == (mode == "thread")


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
