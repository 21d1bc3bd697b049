"""Test plans: consistent joint solutions, the automatic cube, the arc, CSV and CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import robometry
from robometry.cli import app
from robometry.errors import InputError, UnreachableError
from robometry.iso9283.geometry import Cube, iso_points
from robometry.iso9283.plan import default_region, find_cube, plan_arc, plan_csv, plan_iso

ABB = robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0.0, 0.12, 0, 0, 0]))


def test_iso_plan_joints_reach_the_command_poses() -> None:
    cube = Cube(np.array([0.9, 0.0, 0.7]), 0.4)
    plan = plan_iso(ABB, cube)
    assert plan.names == ("P1", "P5", "P4", "P3", "P2")
    np.testing.assert_allclose(ABB.fk(plan.joints), plan.poses, atol=1e-10)
    assert np.all(ABB.within_limits(plan.joints))
    pts = iso_points(cube)
    for name, T in zip(plan.names, plan.poses, strict=True):
        np.testing.assert_allclose(T[:3, 3], pts[name], atol=1e-15)


def test_auto_cube_fits_the_region_and_is_reachable() -> None:
    lo, hi = np.array([0.4, -0.6, 0.2]), np.array([1.4, 0.6, 1.6])
    cube = find_cube(ABB, lo, hi, grid=5)
    assert np.all(cube.corners_m >= lo - 1e-12) and np.all(cube.corners_m <= hi + 1e-12)
    assert cube.edge_m > 0.3
    plan_iso(ABB, cube)  # raises if not reachable on one branch
    std = find_cube(ABB, lo, hi, grid=5, standard_edges=True)
    assert std.edge_m in (0.25, 0.40, 0.63, 1.00) and std.edge_m <= cube.edge_m + 1e-9


def _every_bisection(model: robometry.RobotModel, lo: np.ndarray, hi: np.ndarray, plane: str,
                     grid: int) -> tuple[np.ndarray, float]:
    """The cube search as a reference: every centre's bisection run to the end."""
    from robometry.iso9283.plan import DEFAULT_ORIENTATION_RAD, _reachable_cubes

    axes = [np.linspace(lo[i], hi[i], grid + 2)[1:-1] for i in range(3)]
    centers = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    lo_e = np.zeros(len(centers))
    hi_e = 2.0 * np.minimum(centers - lo, hi - centers).min(axis=1)
    small = np.minimum(1e-3, hi_e)
    start = _reachable_cubes(model, centers, small, plane, DEFAULT_ORIENTATION_RAD, 0.1)
    lo_e[start] = small[start]
    for _ in range(24):
        mid = 0.5 * (lo_e + hi_e)
        ok = _reachable_cubes(model, centers, mid, plane, DEFAULT_ORIENTATION_RAD, 0.1) & start
        lo_e, hi_e = np.where(ok, mid, lo_e), np.where(ok, hi_e, mid)
    best = int(np.argmax(lo_e))
    return centers[best], float(lo_e[best])


@pytest.mark.parametrize("name", ["abb-irb1410", "ur5"])
@pytest.mark.parametrize("plane", ["C1-C2-C7-C8", "C3-C4-C5-C6"])
def test_the_cube_search_finds_what_every_bisection_finds(name: str, plane: str) -> None:
    # the search stops the bisection of centres that can no longer be the largest
    model = robometry.load_robot(name)
    lo, hi = default_region(model)
    cube = find_cube(model, lo, hi, plane=plane, grid=5)
    center, edge = _every_bisection(model, lo, hi, plane, grid=5)
    assert cube.edge_m == edge and np.array_equal(cube.center_m, center)


def test_a_cube_in_a_tiny_region_stays_inside_it() -> None:
    model = robometry.load_robot("abb-irb1410")
    lo = np.array([0.8, -0.0006, 0.8])
    hi = lo + 0.0012  # grid 2: each centre's box allows 0.4 mm
    cube = find_cube(model, lo, hi, grid=2)
    assert np.all(cube.corners_m >= lo - 1e-15) and np.all(cube.corners_m <= hi + 1e-15)
    center, edge = _every_bisection(model, lo, hi, "C1-C2-C7-C8", grid=2)
    assert cube.edge_m == edge and np.array_equal(cube.center_m, center)
    with pytest.raises(InputError, match="grid"):
        find_cube(model, lo, hi, grid=0)


def test_arc_is_above_the_cube_and_reachable() -> None:
    cube = Cube(np.array([0.9, 0.0, 0.6]), 0.4)
    arc = plan_arc(ABB, cube)
    assert arc.names == tuple(f"M{k}" for k in range(1, 8))
    z = arc.poses[:, 2, 3]
    assert np.all(z >= cube.center_m[2] + 0.5 * cube.edge_m)
    np.testing.assert_allclose(ABB.fk(arc.joints), arc.poses, atol=1e-10)


def test_unreachable_cube_names_the_points() -> None:
    with pytest.raises(UnreachableError, match=r"P\d at"):
        plan_iso(ABB, Cube(np.array([2.5, 0.0, 0.5]), 0.4))


def test_plan_csv_has_the_measurement_schema() -> None:
    plan = plan_iso(ABB, Cube(np.array([0.9, 0.0, 0.7]), 0.4))
    lines = plan_csv(plan).splitlines()
    assert lines[0].split(",") == ["pose", "x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg",
                                   "q1_deg", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"]
    assert len(lines) == 6 and lines[1].startswith("P1,900.000000,0.000000,700.000000")


def test_plan_command_writes_csv_and_figure(tmp_path: Path) -> None:
    out, fig = tmp_path / "plan.csv", tmp_path / "plan.png"
    result = CliRunner().invoke(app, ["plan", "abb-irb1410", "--cube-center", "900,0,700",
                                      "--cube-edge", "400", "--tool-mm", "30,0,120", "--arc",
                                      "--out", str(out), "--figure", str(fig)])
    assert result.exit_code == 0, result.output
    assert out.read_text().count("\n") == 1 + 5 + 7
    assert fig.stat().st_size > 10_000


def test_plan_command_rejects_conflicting_options(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["plan", "abb-irb1410", "--auto", "--cube-edge", "400",
                                      "--out", str(tmp_path / "x.csv")])
    assert result.exit_code != 0
    assert not (tmp_path / "x.csv").exists()


def test_plan_simulate_evaluate_round_trip(tmp_path: Path) -> None:
    """plan → simulated test → evaluate: with no errors and no tracker noise the robot
    hits every command pose, so AP and RP vanish; with the paper's errors they do not."""
    import json

    run = CliRunner()
    plan, meas, out = tmp_path / "plan.csv", tmp_path / "meas.csv", tmp_path / "eval.json"
    assert run.invoke(app, ["plan", "abb-irb1410", "--cube-center", "900,0,700", "--cube-edge",
                            "400", "--tool-mm", "0,0,120", "--out", str(plan)]).exit_code == 0
    for errors, noise, expect_zero in (("none", "--no-noise", True), ("paper", "--noise", False)):
        r = run.invoke(app, ["simulate-test", "abb-irb1410", "--commands", str(plan), "--tool-mm",
                             "0,0,120", "--errors", errors, noise, "--out", str(meas)])
        assert r.exit_code == 0, r.output
        r = run.invoke(app, ["evaluate", "--commands", str(plan), "--measurements", str(meas),
                             "--json", str(out)])
        assert r.exit_code == 0, r.output
        poses = json.loads(out.read_text())["poses"]
        ap = max(p["AP_P"] for p in poses.values())
        rp = max(p["RP_l"] for p in poses.values())
        if expect_zero:
            assert ap < 1e-4 and rp < 1e-4  # 5-decimal CSV rounding only
        else:
            assert ap > 0.1 and rp > 0.05
