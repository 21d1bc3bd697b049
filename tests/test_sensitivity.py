"""Sensitivity of the ISO pose tests to model errors: analytic cases, first order vs
perturbation, reproducibility, structural zeros, configuration and CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import robometry
from robometry.analysis.sensitivity import (
    SensitivityResult,
    joint_parallel_to_gravity,
    sensitivity,
    sensitivity_json,
)
from robometry.cli import app
from robometry.errors import InputError
from robometry.kinematics.fk import joint_axes
from robometry.robot.model import RobotModel
from robometry.simulation.errors import load_errors
from robometry.stiffness import Payload
from robometry.study.config import load_config

Q = np.radians([[0, 10, 20, 0, 60, 0], [30, -10, 35, 20, 40, 10], [-40, 25, -5, -30, 70, -20]])
NAMES = ("P1", "P2", "P3")


def _run(model: RobotModel, seed: int = 1, payload: Payload | None = None,
         repetitions: int = 40) -> SensitivityResult:
    return sensitivity(model, model.fk(Q), load_errors("paper", model),
                       np.random.default_rng(seed), point_names=NAMES, seed_q=Q,
                       payload=payload, repetitions=repetitions)


@pytest.fixture(scope="module")
def abb() -> RobotModel:
    return robometry.load_robot("abb-irb1410").with_tool(np.array([0.0, 0.0, 0.12, 0, 0, 0]))


@pytest.fixture(scope="module")
def result(abb: RobotModel) -> SensitivityResult:
    """The test with the paper's 5 kg load on the compliant arm."""
    return _run(abb, payload=Payload(5.0, np.array([0.03, 0.0, 0.06])))


@pytest.fixture(scope="module")
def rigid(abb: RobotModel) -> SensitivityResult:
    """The same on a rigid arm: the analytic cases hold exactly there. (On the compliant
    arm a kinematic error also changes the gravity torques, a real ~1e-8 m effect.)"""
    return _run(replace(abb, stiffness=np.full(6, np.nan)))


def test_d_and_a_errors_move_the_point_by_their_size(abb: RobotModel,
                                                     rigid: SensitivityResult) -> None:
    errors = load_errors("paper", abb).kinematic
    for j, name in enumerate(rigid.parameters):
        if name[0] in "da" and not name.startswith("alpha"):
            np.testing.assert_allclose(rigid.positioning_accuracy[:, j], errors[name],
                                       rtol=1e-9, err_msg=name)


def test_theta1_error_moves_the_point_by_error_times_radius(
    abb: RobotModel, rigid: SensitivityResult
) -> None:
    sigma = load_errors("paper", abb).kinematic["theta1"]
    axes, origins = joint_axes(abb, Q)
    p = abb.fk(Q)[:, :3, 3]
    rel = p - origins[:, 0]
    radius = np.linalg.norm(rel - (rel * axes[:, 0]).sum(-1, keepdims=True) * axes[:, 0], axis=1)
    j = rigid.parameters.index("theta1")
    # a chord of angle σ: 2 r sin(σ/2) = σ r (1 − σ²/24), indistinguishable here
    np.testing.assert_allclose(rigid.positioning_accuracy[:, j], sigma * radius, rtol=1e-9)


def test_theta6_error_does_not_move_a_point_on_the_z6_axis(rigid: SensitivityResult) -> None:
    j = rigid.parameters.index("theta6")
    assert np.all(rigid.positioning_accuracy[:, j] < 1e-15)  # tool offset (0, 0, 120) mm
    assert np.all(rigid.orientation_accuracy[:, j].max(axis=-1) > 1e-4)  # but rotates it


@pytest.mark.parametrize("which", ["rigid", "result"])
def test_first_order_agrees_with_perturbation(which: str, request: pytest.FixtureRequest) -> None:
    r: SensitivityResult = request.getfixturevalue(which)
    atol = 1e-12 if which == "rigid" else 2e-8
    np.testing.assert_allclose(r.positioning_accuracy_first_order, r.positioning_accuracy,
                               rtol=2e-3, atol=atol)
    # angle components mix at second order: σ² ≈ 1e-6 rad for the wrist's errors
    finite = np.isfinite(r.orientation_accuracy)
    np.testing.assert_allclose(r.orientation_accuracy_first_order[finite],
                               r.orientation_accuracy[finite], rtol=5e-3, atol=1e-6)


def test_structural_zeros_are_marked_not_computed(result: SensitivityResult) -> None:
    base = [p.rstrip("0123456789") for p in result.parameters]
    assert result.positioning_repeatability is not None
    for j, b in enumerate(base):
        is_theta = b == "theta"
        assert np.all(np.isfinite(result.positioning_repeatability.mean[:, j]) == is_theta)
        assert np.all(np.isnan(result.orientation_accuracy[:, j])) == (b in ("d", "a"))
    assert result.stiffness_positioning_accuracy is not None
    assert np.all(np.isnan(result.stiffness_positioning_accuracy[:, 0]))  # k1 ∥ gravity
    assert np.all(np.isfinite(result.stiffness_positioning_accuracy[:, 1:]))
    data = sensitivity_json(result)
    kin = data["kinematic"]
    assert kin["positioning_repeatability"]["P1"]["d2"] is None  # type: ignore[index]
    band = kin["positioning_repeatability"]["P1"]["theta2"]  # type: ignore[index]
    assert band["p5"] <= band["mean"] <= band["p95"]
    assert data["stiffness"]["positioning_accuracy"]["P1"]["k1"] is None  # type: ignore[index]


def test_joint_one_stiffness_matters_when_gravity_is_not_along_its_axis(abb: RobotModel) -> None:
    assert joint_parallel_to_gravity(abb)[0]
    tilted = abb.with_parameters(**{"base.ry": 0.3})
    assert not joint_parallel_to_gravity(tilted)[0]


def test_same_seed_gives_the_same_numbers(abb: RobotModel) -> None:
    a, b = _run(abb, seed=7, repetitions=20), _run(abb, seed=7, repetitions=20)
    c = _run(abb, seed=8, repetitions=20)
    assert a.positioning_repeatability is not None and b.positioning_repeatability is not None
    assert c.positioning_repeatability is not None
    np.testing.assert_array_equal(a.positioning_repeatability.mean,
                                  b.positioning_repeatability.mean)
    assert not np.array_equal(a.positioning_repeatability.mean, c.positioning_repeatability.mean,
                              equal_nan=True)


def test_noise_free_accuracy_of_points_together_is_each_points_own(abb: RobotModel) -> None:
    # the study's design step evaluates its point sets in one batch (issue #13): without
    # tracker noise nothing is drawn, so each point's numbers must not depend on the others
    errors = replace(load_errors("paper", abb), repeatability=None)
    load = Payload(5.0, np.array([0.03, 0.0, 0.06]))

    def run(rows: slice) -> SensitivityResult:
        return sensitivity(abb, abb.fk(Q[rows]), errors, np.random.default_rng(0),
                           point_names=NAMES[rows], seed_q=Q[rows], payload=load)

    together, alone = run(slice(None)), [run(slice(0, 1)), run(slice(1, 3))]
    for field in ("positioning_accuracy", "orientation_accuracy",
                  "stiffness_positioning_accuracy"):
        parts = np.concatenate([getattr(r, field) for r in alone])
        np.testing.assert_array_equal(getattr(together, field), parts)  # bit for bit


def test_repeatability_follows_the_joint_error_spread(abb: RobotModel) -> None:
    """A single joint's N(μ, σ) error spreads the point along one direction: RP_l of a
    1-D Gaussian of σ·r is σ·r (√(2/π) + 3 √(1 − 2/π)) up to sampling error."""
    rigid = replace(abb, stiffness=np.full(6, np.nan))
    r = _run(rigid, repetitions=200)
    assert r.positioning_repeatability is not None
    sigma = load_errors("paper", abb).repeatability.std_rad[1]  # type: ignore[union-attr]
    G = rigid.jacobian(Q)[:, :3, 1]
    expected = sigma * np.linalg.norm(G, axis=1) * (np.sqrt(2 / np.pi)
                                                    + 3 * np.sqrt(1 - 2 / np.pi))
    j = r.parameters.index("theta2")
    np.testing.assert_allclose(r.positioning_repeatability.mean[:, j], expected, rtol=0.05)


BAD_CONFIGS = {
    "unknown key": ('robot = "abb-irb1410"\n[plann]\n', "plann: unknown key"),
    "vector length": ('[plan]\ntool_offset_mm = [1.0, 2.0]\n', "plan.tool_offset_mm"),
    "negative mass": ('[load]\nmass_kg = -1.0\n', "load.mass_kg"),
    "two ways": ('[plan]\ncube_edge_mm = 400\ncube_center_mm = [900, 0, 700]\n'
                 '[plan.points_mm]\nP1 = [900, 0, 700]\n', "give only one of"),
    "cycles": ('[sensitivity]\ncycles = 1\n', "sensitivity.cycles"),
    "syntax": ('robot = \n', "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_malformed_configuration_is_rejected(tmp_path: Path, case: str) -> None:
    text, message = BAD_CONFIGS[case]
    path = tmp_path / "study.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_config(path)


def test_missing_error_data_names_the_fix(tmp_path: Path) -> None:
    ur5 = robometry.load_robot("ur5")
    with pytest.raises(InputError, match="robometry calibrate --errors-out"):
        load_errors("paper", ur5)


def test_sensitivity_command_writes_the_documented_json(tmp_path: Path) -> None:
    cfg = tmp_path / "study.toml"
    cfg.write_text('robot = "abb-irb1410"\nseed = 1\n[plan]\ntool_offset_mm = [30.0, 0.0, 120.0]\n'
                   '[plan.joints_deg]\nP1 = [0.0, 10.0, 20.0, 0.0, 60.0, 0.0]\n'
                   'P2 = [20.0, 0.0, 10.0, 0.0, 50.0, 0.0]\n[load]\nmass_kg = 5.0\n'
                   'cg_offset_mm = [30.0, 0.0, 60.0]\n[sensitivity]\nrepetitions = 20\n')
    out = tmp_path / "s.json"
    result = CliRunner().invoke(app, ["sensitivity", str(cfg), "--json", str(out),
                                      "--csv-dir", str(tmp_path / "csv")])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["units"] == {"position": "mm", "orientation": "mrad", "stiffness": "N*m/rad"}
    assert data["threshold_mm"] == 0.02 and data["points"] == ["P1", "P2"]
    pa = data["kinematic"]["positioning_accuracy"]["P1"]
    assert set(pa) >= {"theta1", "d1", "a1", "alpha1"} and 0.03 < pa["theta1"] < 0.08
    assert set(data["kinematic"]["orientation_accuracy"]["P1"]["theta1"]) == {"a", "b", "c"}
    assert data["stiffness"]["positioning_accuracy"]["P1"]["k1"] is None
    assert (tmp_path / "csv" / "sensitivity.csv").read_text().startswith("test,point,parameter")
