"""Kinematic calibration: recovery, identifiability, observability and the split protocol."""

from __future__ import annotations

import numpy as np
import pytest

import robometry
from robometry.errors import InputError
from robometry.identification import synthetic
from robometry.identification.kinematic import ConvergenceError, KinematicCalibration
from robometry.identification.observability import ObservabilityIndices
from robometry.robot.model import RobotModel
from robometry.simulation.errors import TrackerNoise
from robometry.spatial import MM, rotvec_from_rot

TOOL = np.array([0.05, 0.03, 0.10, 0.0, 0.0, 0.0])  # reflector off the flange axis [m]


@pytest.fixture(scope="module")
def abb() -> RobotModel:
    return robometry.load_robot("abb-irb1410").with_tool(TOOL)


def _held_out_error(a: RobotModel, b: RobotModel, seed: int = 99) -> tuple[float, float]:
    q = synthetic.random_joints(a, 200, np.random.default_rng(seed))
    Ta, Tb = a.fk(q), b.fk(q)
    dp = float(np.abs(Ta[:, :3, 3] - Tb[:, :3, 3]).max())
    dr = float(np.abs(rotvec_from_rot(Ta[:, :3, :3] @ np.swapaxes(Tb[:, :3, :3], -1, -2))).max())
    return dp, dr


def test_noise_free_positions_predict_held_out_poses_to_a_nanometre(abb: RobotModel) -> None:
    rng = np.random.default_rng(1)
    true = synthetic.draw_true_robot(abb, rng)
    q = synthetic.random_joints(abb, 60, rng)
    data = synthetic.simulate_kinematic(true, q, rng)
    fit = KinematicCalibration(abb).fit(data.q, data.position)
    assert fit.rms_m < 1e-9
    dp, _ = _held_out_error(fit.model, true)
    assert dp < 1e-9


def test_noise_free_poses_identify_orientation_parameters_too(abb: RobotModel) -> None:
    rng = np.random.default_rng(2)
    true = synthetic.draw_true_robot(abb, rng)
    data = synthetic.simulate_kinematic(true, synthetic.random_joints(abb, 40, rng), rng,
                                        orientation=True)
    cal = KinematicCalibration(abb)
    ident = cal.identifiability(data.q, orientation=True)
    assert ident.rank == 30  # 4 per revolute joint + 6 (Hollerbach & Wampler)
    fit = cal.fit(data.q, data.position, data.abc)
    dp, dr = _held_out_error(fit.model, true)
    assert dp < 1e-9 and dr < 1e-9


def test_identifiable_parameters_are_recovered_to_1e9_relative(abb: RobotModel) -> None:
    """A truth that differs from nominal only in identified parameters is recovered
    parameter by parameter (the identified set is a basis of the identifiable space)."""
    rng = np.random.default_rng(3)
    q = synthetic.random_joints(abb, 60, rng)
    cal = KinematicCalibration(abb)
    sel = np.array(cal.identifiability(q, orientation=False).identified)
    v = abb.kinematic_vector()
    v[sel] += rng.normal(0.0, 1e-4, sel.size)
    true = abb.with_kinematic_vector(v)
    fit = cal.fit(q, true.fk(q)[:, :3, 3])
    scale = np.maximum(np.abs(v[sel]), 1.0)  # relative for large values, absolute near 0
    assert np.max(np.abs(fit.vector[sel] - v[sel]) / scale) < 1e-9


def test_position_only_identifiability_names_the_redundancies(abb: RobotModel) -> None:
    ident = KinematicCalibration(abb).structural_identifiability(orientation=False)
    assert ident.rank == 27
    removed = {r.name: r for r in ident.removed}
    for name in ("tool.rx", "tool.ry", "tool.rz"):
        assert removed[name].reason == "unobservable"
    assert removed["d3"].reason == "redundant" and removed["d3"].partners == ("d2",)
    assert "theta1" in removed["base.rz"].partners
    assert "d1" in removed["base.z"].partners
    assert "d6" in removed["tool.z"].partners
    # betas of non-parallel axes are redundant; the Hayati beta3 of axes 2 ∥ 3 is kept
    assert {"beta1", "beta2", "beta4", "beta5", "beta6"} <= set(removed)
    assert ident.hayati == (3,) and "beta3" in ident.identified_names
    assert all(r.structural for r in ident.removed)
    assert ident.correlation.shape == (27, 27)
    assert np.allclose(np.diag(ident.correlation), 1.0)
    assert ident.condition_number == pytest.approx(
        ident.singular_values[0] / ident.singular_values[-1])


def test_rank_deficient_data_are_flagged_by_name(abb: RobotModel) -> None:
    """Poses that never move joint 6 cannot separate theta6 from the tool offset."""
    rng = np.random.default_rng(4)
    q = synthetic.random_joints(abb, 60, rng)
    q[:, 5] = 0.3
    cal = KinematicCalibration(abb)
    ident = cal.identifiability(q, False, structural=cal.structural_identifiability(False))
    limited = {r.name for r in ident.data_limited}
    assert limited and ident.rank < 27
    assert limited <= set(abb.parameter_names)


def test_observability_indices_follow_their_definitions() -> None:
    s = np.array([4.0, 2.0, 1.0])
    o = ObservabilityIndices.from_singular_values(s, n_poses=16)
    assert o.o1 == pytest.approx(2.0 / 4.0)
    assert o.o2 == pytest.approx(0.25)
    assert o.o3 == pytest.approx(1.0)
    assert o.o4 == pytest.approx(0.25)
    assert o.o5 == pytest.approx(1.0 / 1.75)


def test_split_std_agrees_with_monte_carlo(abb: RobotModel) -> None:
    """Re-draw the tracker noise, identify on all poses, take the std: the delete-d
    jackknife standard error of the 80/20 protocol matches it within 30 %; the raw
    spread of the split estimates (the paper's Table 3 figure) is about half of it."""
    rng = np.random.default_rng(5)
    true = synthetic.draw_true_robot(abb, rng)
    q = synthetic.random_joints(abb, 60, rng)
    cal = KinematicCalibration(abb)
    ident = cal.identifiability(q, False)
    sel = np.array(ident.identified)
    tracker = TrackerNoise()
    p_true = true.fk(q)[:, :3, 3]
    draws = np.array([cal.fit(q, tracker.sample(rng, p_true), identifiability=ident).vector[sel]
                      for _ in range(60)])
    mc = draws.std(axis=0, ddof=1)
    ratios = []
    raw = []
    for _ in range(2):
        study = cal.cross_validate(q, tracker.sample(rng, p_true), repetitions=20,
                                   rng=rng)
        ratios.append(np.exp(np.mean(np.log(study.standard_error[sel] / mc))))
        raw.append(np.exp(np.mean(np.log(study.std[sel] / mc))))
    assert 0.7 < np.mean(ratios) < 1.3
    assert 0.35 < np.mean(raw) < 0.8


def test_protocol_reports_validation_errors(abb: RobotModel) -> None:
    rng = np.random.default_rng(6)
    true = synthetic.draw_true_robot(abb, rng)
    data = synthetic.simulate_kinematic(true, synthetic.random_joints(abb, 30, rng), rng,
                                        TrackerNoise())
    calls: list[int] = []
    study = KinematicCalibration(abb).cross_validate(
        data.q, data.position, repetitions=3, rng=np.random.default_rng(0),
        progress=calls.append)
    assert calls == [1, 2, 3]
    assert study.validation_index.shape == (3, 6)
    assert np.all(study.validation_rms_m < 0.05 * MM)
    assert np.all(study.validation_max_m >= study.validation_rms_m)
    assert np.mean(study.error_before_m) > 5 * np.mean(study.error_after_m)
    names = abb.parameter_names
    assert np.isnan(study.std[names.index("tool.rz")])
    assert np.all(np.isfinite(study.std[list(study.identifiability.identified)]))


def test_too_few_poses_say_how_many_are_needed(abb: RobotModel) -> None:
    rng = np.random.default_rng(7)
    q = synthetic.random_joints(abb, 9, rng)
    with pytest.raises(InputError, match=r"at least 11 poses are needed"):
        KinematicCalibration(abb).cross_validate(q, abb.fk(q)[:, :3, 3], repetitions=2)


def test_non_convergence_reports_diagnostics(abb: RobotModel) -> None:
    rng = np.random.default_rng(8)
    true = synthetic.draw_true_robot(abb, rng, {"d2": 0.05, "theta2": 0.2})
    q = synthetic.random_joints(abb, 30, rng)
    cal = KinematicCalibration(abb, max_iterations=1)
    with pytest.raises(ConvergenceError, match=r"iterations 1, final cost .*gradient"):
        cal.fit(q, true.fk(q)[:, :3, 3])
