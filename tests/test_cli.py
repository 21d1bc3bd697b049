"""The robometry command line: robots, robot show, fk — and errors without tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from robometry.cli import app

runner = CliRunner()


def test_robots_lists_the_builtins() -> None:
    result = runner.invoke(app, ["robots"])
    assert result.exit_code == 0
    for name in ("abb-irb1410", "ur5", "kuka-kr240"):
        assert name in result.output


def test_robot_show_prints_parameters_units_and_sources() -> None:
    result = runner.invoke(app, ["robot", "show", "kuka-kr240"], env={"COLUMNS": "160"})
    assert result.exit_code == 0
    assert "lengths in mm, angles in deg" in result.output
    assert "1100" in result.output  # d4
    assert "Dumas" in result.output
    assert "(estimate)" in result.output


def test_fk_json_gives_the_abb_zero_pose() -> None:
    result = runner.invoke(app, ["fk", "abb-irb1410", "--joints-deg", "0,0,0,0,0,0", "--json"])
    assert result.exit_code == 0
    pose = json.loads(result.output)["pose"]
    assert abs(pose["x_mm"] - 955.0) < 1e-9 and abs(pose["z_mm"] - 1195.0) < 1e-9


def test_fk_warns_outside_joint_limits() -> None:
    result = runner.invoke(app, ["fk", "abb-irb1410", "--joints-deg", "0,80,0,0,0,0"])
    assert result.exit_code == 0
    assert "outside their limits" in result.output


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "robometry", *args],
                          capture_output=True, text=True, check=False)


def test_bad_input_exits_nonzero_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nconvention = "mdh"\n')
    for args in (["fk", "ur5", "--joints-deg", "1,2"],
                 ["fk", "no-such-robot", "--joints-deg", "0,0,0,0,0,0"],
                 ["robot", "show", str(bad)]):
        proc = _run(*args)
        assert proc.returncode == 2, args
        assert "Traceback" not in proc.stderr + proc.stdout
        assert "error:" in proc.stderr
    assert "bad.toml: units: missing" in _run("robot", "show", str(bad)).stderr


def test_ik_lists_branches_that_reach_the_pose() -> None:
    result = runner.invoke(app, ["ik", "ur5", "--pose", "400,100,300,180,0,0", "--json"])
    assert result.exit_code == 0
    data = json.loads(result.output)
    assert len(data["solutions"]) >= 4
    import numpy as np

    import robometry
    from robometry.spatial import pose_from_xyzabc

    ur5 = robometry.load_robot("ur5")
    target = pose_from_xyzabc(np.array([0.4, 0.1, 0.3, np.pi, 0.0, 0.0]))
    for sol in data["solutions"]:
        np.testing.assert_allclose(ur5.fk(np.radians(sol["joints_deg"])), target, atol=1e-9)


def test_ik_says_why_a_pose_is_unreachable() -> None:
    far = _run("ik", "abb-irb1410", "--pose", "5000,0,1195,0,-90,180")
    assert far.returncode == 2 and "out of reach" in far.stderr
    limits = _run("ik", "abb-irb1410", "--pose", "300,0,300,0,0,0")
    assert limits.returncode == 2 and "joint limits" in limits.stderr
