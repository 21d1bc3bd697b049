"""Batched model variants (one kinematic vector per virtual robot) and the
combined-error Monte Carlo built on them."""

from __future__ import annotations

import numpy as np

import robometry
from conftest import random_q
from robometry.analysis.montecarlo import combined_monte_carlo, draw_robots
from robometry.iso9283.evaluate import evaluate_pose_arrays
from robometry.kinematics import geometric_jacobian
from robometry.kinematics.fk import fk
from robometry.robot.model import RobotModel
from robometry.simulation.errors import JointRepeatability, load_errors
from robometry.simulation.virtual_robot import VirtualRobot
from robometry.spatial import abc_from_rot
from robometry.stiffness import Payload, deflected, gravity_torques

LOAD = Payload(5.0, np.array([0.03, 0.0, 0.06]))


def _variants(model: RobotModel, R: int) -> np.ndarray:
    rng = np.random.default_rng(3)
    v = model.kinematic_vector()
    return v + 1e-2 * rng.standard_normal((R, len(v)))


def test_variants_match_their_own_models(robot: RobotModel) -> None:
    V = _variants(robot, 4)
    q = random_q(robot, 4 * 7).reshape(4, 7, 6)
    T = fk(robot, q, kinematic_vectors=V)
    J = geometric_jacobian(robot, q, kinematic_vectors=V)
    tau = gravity_torques(robot, q, LOAD, kinematic_vectors=V)
    for r in range(4):
        m = robot.with_kinematic_vector(V[r])
        np.testing.assert_allclose(T[r], m.fk(q[r]), atol=1e-13)
        np.testing.assert_allclose(J[r], m.jacobian(q[r]), atol=1e-13)
        np.testing.assert_allclose(tau[r], gravity_torques(m, q[r], LOAD), atol=1e-9)


def test_combined_monte_carlo_matches_robot_by_robot_simulation() -> None:
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0.0, 0.12, 0, 0, 0]))
    errors = load_errors("paper", abb)
    q = np.radians([[0, 10, 20, 0, 60, 0], [30, -10, 35, 20, 40, 10]])
    T_cmd = abb.fk(q)
    result = combined_monte_carlo(abb, T_cmd, errors, np.random.default_rng(5),
                                  point_names=("P1", "P2"), seed_q=q, payload=LOAD,
                                  n_robots=6, chunk=4)
    # the same draws, one robot at a time through the VirtualRobot
    rng = np.random.default_rng(5)
    V, K = draw_robots(abb, errors, 6, rng)
    for r in range(6):
        actual = abb.with_kinematic_vector(V[r]).with_stiffness(K[r])
        eps = errors.repeatability.sample(rng, (2, 30))  # type: ignore[union-attr]
        robot = VirtualRobot(abb, actual, LOAD)
        q_cmd = robot.joint_commands(T_cmd, q)
        T = robot.attained_poses(q_cmd[:, None, :] + np.zeros((2, 30, 6)), eps)
        b = evaluate_pose_arrays(T[..., :3, 3], T_cmd[:, :3, 3], abc_from_rot(T[..., :3, :3]),
                                 abc_from_rot(T_cmd[:, :3, :3]))
        np.testing.assert_allclose(result.AP_P[r], b.accuracy.AP_P, rtol=1e-9)
        np.testing.assert_allclose(result.RP_l[r], b.repeatability.RP_l, rtol=1e-9)
    assert np.all(result.AP_band.p5 <= result.AP_band.mean)
    assert np.all((result.p_exceed_AP >= 0) & (result.p_exceed_AP <= 1))


def test_per_variant_stiffness_broadcasts() -> None:
    abb = robometry.load_robot("abb-irb1410")
    V = np.repeat(abb.kinematic_vector()[None], 3, axis=0)
    K = abb.stiffness * np.array([[1.0], [2.0], [0.5]])
    q = random_q(abb, 3 * 5).reshape(3, 5, 6)
    out = deflected(abb, q, LOAD, stiffness_nm_per_rad=K, kinematic_vectors=V)
    for r in range(3):
        np.testing.assert_allclose(out[r], deflected(abb.with_stiffness(K[r]), q[r], LOAD),
                                   atol=1e-15)


def test_combined_monte_carlo_draws_each_robot_s_load() -> None:
    """With the load's uncertainty configured each robot carries its own load (drawn
    after its kinematic and stiffness errors) against the nominal controller."""
    from robometry.analysis.montecarlo import draw_loads
    from robometry.simulation.errors import ErrorModel, LoadErrors

    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0.0, 0.12, 0, 0, 0]))
    errors = ErrorModel("abb-irb1410", load=LoadErrors(0.3, np.array([0.01, 0.01, 0.02])))
    q = np.radians([[0, 10, 20, 0, 60, 0], [30, -10, 35, 20, 40, 10]])
    T_cmd = abb.fk(q)
    result = combined_monte_carlo(abb, T_cmd, errors, np.random.default_rng(5),
                                  point_names=("P1", "P2"), seed_q=q, payload=LOAD,
                                  n_robots=4, n_cycles=2, chunk=3)
    rng = np.random.default_rng(5)
    draw_robots(abb, errors, 4, rng)
    loads = draw_loads(errors, LOAD, 4, rng)
    assert loads is not None and np.ptp(loads.mass_kg) > 0
    q_cmd = VirtualRobot(abb, abb, LOAD).joint_commands(T_cmd, q)
    for r in range(4):
        T = fk(abb, deflected(abb, q_cmd, Payload(loads.mass_kg[r], loads.cg_m[r])))
        np.testing.assert_allclose(result.AP_P[r], np.linalg.norm(T[:, :3, 3] - T_cmd[:, :3, 3],
                                                                  axis=-1), rtol=1e-9)
    assert np.ptp(result.AP_P[:, 0]) > 1e-7  # the loads make the robots differ


def test_joint_repeatability_draws_are_numpys_normal_bit_for_bit() -> None:
    rep = JointRepeatability(np.array([1e-5, -2e-5, 0.0, 3e-5, 1e-4, -1e-6]),
                             np.array([1e-4, 2e-4, 3e-4, 1e-4, 5e-5, 2e-4]))
    for shape in [(), (7,), (3, 5, 30)]:
        got = rep.sample(np.random.default_rng(11), shape)
        want = np.random.default_rng(11).normal(rep.mean_rad, rep.std_rad, size=(*shape, 6))
        assert got.shape == (*shape, 6)
        assert np.array_equal(got, want)
