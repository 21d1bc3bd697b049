"""Joint-stiffness identification (Table 5 protocol) and joint repeatability (Table 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import robometry
from robometry.errors import InputError
from robometry.identification import synthetic
from robometry.identification.data import MeasurementTable
from robometry.identification.repeatability import identify_repeatability
from robometry.identification.stiffness import StiffnessIdentification, deformation_groups
from robometry.robot.model import RobotModel
from robometry.simulation.errors import JointRepeatability, TrackerNoise

TOOL = np.array([0.05, 0.03, 0.10, 0.0, 0.0, 0.0])
LOAD_CG = np.array([0.03, 0.0, 0.06])


@pytest.fixture(scope="module")
def abb() -> RobotModel:
    return robometry.load_robot("abb-irb1410").with_tool(TOOL)


def test_noise_free_loads_recover_the_stiffness_and_leave_joint_1_out(abb: RobotModel) -> None:
    rng = np.random.default_rng(1)
    data = synthetic.simulate_stiffness(abb, synthetic.random_joints(abb, 20, rng), [2.0, 4.0],
                                        rng, load_cg_m=LOAD_CG)
    groups = deformation_groups(data)
    assert len(groups) == 40
    study = StiffnessIdentification(abb, LOAD_CG).cross_validate(groups, repetitions=5, rng=rng)
    assert study.unidentifiable == (1,)
    assert study.identifiability.removed[0].reason == "unobservable"
    assert np.isnan(study.stiffness[0]) and np.isnan(study.mean[0]) and np.isnan(study.std[0])
    assert np.allclose(study.stiffness[1:], abb.stiffness[1:], rtol=1e-6)
    assert np.allclose(study.mean[1:], abb.stiffness[1:], rtol=1e-6)
    assert np.all(study.validation_rms_m < 1e-6 * study.deflection_rms_m)


def test_tracker_noise_gives_a_spread_like_table_5() -> None:
    """With tracker noise (20 poses, 2 and 4 kg, a reflector 160 mm off the flange axis)
    the strongly loaded joints come back within 25 %; joint 4, whose deflection under
    these loads is a few µm, is the weakest (as in the paper's Table 5)."""
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.15, 0.05, 0.1, 0, 0, 0]))
    cg = np.array([0.1, 0.0, 0.06])
    rng = np.random.default_rng(2)
    data = synthetic.simulate_stiffness(abb, synthetic.random_joints(abb, 20, rng), [2.0, 4.0],
                                        rng, TrackerNoise(), cg)
    study = StiffnessIdentification(abb, cg).cross_validate(
        deformation_groups(data), repetitions=20, rng=rng)
    assert study.estimates.shape == (20, 6)
    assert np.all(np.isfinite(study.std[1:])) and np.all(study.std[1:] > 0)
    strong = [1, 2, 4, 5]
    assert np.allclose(study.mean[strong], abb.stiffness[strong], rtol=0.25)
    assert np.all(study.validation_rms_m < 0.15 * study.deflection_rms_m)  # tracker noise


def test_load_on_joint_6_axis_makes_joint_6_unidentifiable() -> None:
    abb = robometry.load_robot("abb-irb1410")  # no tool: the point and load on axis 6
    rng = np.random.default_rng(3)
    data = synthetic.simulate_stiffness(abb, synthetic.random_joints(abb, 10, rng), [4.0], rng)
    ident = StiffnessIdentification(abb).identifiability(deformation_groups(data))
    assert {r.name for r in ident.removed} == {"k1", "k6"}


def _table(q: np.ndarray, p: np.ndarray, load: np.ndarray, pose: list[str]) -> MeasurementTable:
    return MeasurementTable(Path("s.csv"), q, p, np.arange(2, len(q) + 2), load_kg=load,
                            pose=np.array(pose, dtype=object))


def test_groups_need_an_unloaded_row_with_the_same_joints(abb: RobotModel) -> None:
    q = np.zeros((2, 6))
    p = np.zeros((2, 3))
    with pytest.raises(InputError, match=r"s.csv, line 3, column 'load_kg'.*no unloaded"):
        deformation_groups(_table(q, p, np.array([0.0, 2.0]), ["P1", "P2"]))
    q[1, 2] = 0.01
    with pytest.raises(InputError, match=r"line 3: the joint angles differ"):
        deformation_groups(_table(q, p, np.array([0.0, 2.0]), ["P1", "P1"]))


def test_repeatability_recovers_each_moves_joint_error(abb: RobotModel) -> None:
    rng = np.random.default_rng(4)
    moves = 25
    home = synthetic.random_joints(abb, 1, rng)[0]
    joint = np.repeat(np.arange(1, 7), moves)
    q = np.repeat(home[None], joint.size, axis=0)
    k = np.arange(joint.size)
    q[k, joint - 1] = rng.uniform(abb.q_min[joint - 1], abb.q_max[joint - 1])
    eps = rng.normal(5e-4, 3e-4, joint.size)
    q_true = q.copy()
    q_true[k, joint - 1] += eps
    table = MeasurementTable(Path("r.csv"), q, abb.fk(q_true)[:, :3, 3],
                             np.arange(2, joint.size + 2), joint=joint,
                             move=np.tile(np.arange(1, moves + 1), 6))
    res = identify_repeatability(abb, table)
    assert np.allclose(res.error_rad, eps, rtol=5e-3, atol=1e-8)
    for j in range(6):
        true = eps[joint == j + 1]
        assert res.mean_rad[j] == pytest.approx(true.mean(), rel=5e-3)
        assert res.std_rad[j] == pytest.approx(true.std(ddof=1), rel=1e-2)
    assert np.all(res.moves == moves)


def test_simulated_single_joint_moves_give_table_4_back(abb: RobotModel) -> None:
    rng = np.random.default_rng(5)
    rep = JointRepeatability(np.array([1e-4, 1e-3, 1e-4, 9e-4, 9e-4, 9e-4]),
                             np.array([2e-4, 5e-4, 1e-4, 3e-4, 3e-4, 3e-4]))
    data = synthetic.simulate_repeatability(abb, 300, rng, rep)
    res = identify_repeatability(abb, data)
    se_mean = rep.std_rad / np.sqrt(300)
    assert np.all(np.abs(res.mean_rad - rep.mean_rad) < 4 * se_mean)
    assert np.allclose(res.std_rad, rep.std_rad, rtol=0.2)


def test_joint_on_the_measuring_axis_is_reported_not_guessed() -> None:
    abb = robometry.load_robot("abb-irb1410")
    rng = np.random.default_rng(6)
    data = synthetic.simulate_repeatability(abb, 5, rng, synthetic.paper_repeatability(abb))
    res = identify_repeatability(abb, data)
    assert res.unobserved == (6,)
    assert np.isnan(res.std_rad[5]) and res.moves[5] == 0
