"""Forward kinematics: known poses, batching, the kernel against the NumPy chain, and
exact conversion between standard and modified D-H."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robometry
from conftest import random_q
from robometry.errors import KinematicsError
from robometry.kinematics import fk, link_frames
from robometry.robot.convert import dh_to_mdh, mdh_to_dh
from robometry.robot.model import RobotModel


def test_abb_flange_at_zero_joints() -> None:
    """Paper Table 2: at q = 0 the ABB IRB 1410 flange is at (955, 0, 1195) mm."""
    T = robometry.load_robot("abb-irb1410").fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [0.955, 0.0, 1.195], atol=1e-12)


def test_ur5_flange_at_upright_pose() -> None:
    """UR5 straight up (q2 = q4 = −90°): the flange is d1 + |a2| + |a3| + d5 high and
    d4 + d6 to the side (Universal Robots' D-H table)."""
    T = robometry.load_robot("ur5").fk(np.radians([0, -90, 0, -90, 0, 0]))
    np.testing.assert_allclose(T[:3, 3], [0.0, -0.10915 - 0.0823, 0.089159 + 0.425 + 0.39225
                                          + 0.09465], atol=1e-12)


def test_kernel_matches_numpy_chain(robot: RobotModel) -> None:
    q = random_q(robot, 500)
    model = robot.with_parameters(beta3=0.02, **{"base.z": 0.3, "tool.x": 0.05, "tool.ry": 0.3})
    expected = link_frames(model, q)[:, -1] @ model.tool_T
    np.testing.assert_allclose(fk(model, q), expected, atol=1e-14)


def test_fk_keeps_any_leading_shape(robot: RobotModel) -> None:
    q = random_q(robot, 12)
    T = robot.fk(q)
    assert robot.fk(q.reshape(3, 4, 6)).shape == (3, 4, 4, 4)
    np.testing.assert_array_equal(robot.fk(q.reshape(3, 4, 6)).reshape(12, 4, 4), T)
    np.testing.assert_array_equal(robot.fk(q[0]), T[0])
    np.testing.assert_array_equal(robot.fk(q[0], flange=True), robot.fk(q, flange=True)[0])


def test_fk_rejects_wrong_joint_count(robot: RobotModel) -> None:
    with pytest.raises(KinematicsError, match="last axis must have length 6"):
        robot.fk(np.zeros(5))


def test_tool_transform_is_applied_in_the_flange_frame(robot: RobotModel) -> None:
    q = random_q(robot, 10)
    tool = np.array([0.03, 0.0, 0.12, 0.1, -0.2, 0.3])
    model = robot.with_tool(tool)
    np.testing.assert_allclose(model.fk(q), model.fk(q, flange=True) @ model.tool_T, atol=1e-14)
    np.testing.assert_allclose(model.fk(q, flange=True), robot.fk(q), atol=1e-15)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    params=st.lists(st.floats(-2.0, 2.0), min_size=24, max_size=24),
    betas=st.lists(st.floats(-0.1, 0.1), min_size=6, max_size=6),
    frames=st.lists(st.floats(-1.0, 1.0), min_size=18, max_size=18),
    convention=st.sampled_from(["mdh", "dh"]),
)
def test_convention_round_trip_preserves_kinematics(
    params: list[float], betas: list[float], frames: list[float], convention: str
) -> None:
    p = np.array(params).reshape(4, 6)
    model = RobotModel(
        name="random", convention=convention,  # type: ignore[arg-type]
        theta=p[0], d=p[1], a=p[2], alpha=p[3], beta=np.array(betas),
        q_min=-np.pi * np.ones(6), q_max=np.pi * np.ones(6),
        base=np.array(frames[:6]), tool=np.array(frames[6:12]), flange=np.array(frames[12:]),
        link_mass=np.ones(6), link_cog=p[:3].T.copy() * 0.1,
    )
    other = mdh_to_dh(model) if convention == "mdh" else dh_to_mdh(model)
    back = dh_to_mdh(other) if convention == "mdh" else mdh_to_dh(other)
    assert other.convention != model.convention and back.convention == model.convention
    q = random_q(model, 50, seed=7)
    # A standard D-H model's last row ends in Tx·Rx·Ry, which modified D-H puts into the
    # flange frame: the measuring point and the flange are both kept, and the tool too.
    for m in (other, back):
        np.testing.assert_allclose(fk(m, q), fk(model, q), atol=1e-12)
        np.testing.assert_allclose(fk(m, q, flange=True), fk(model, q, flange=True),
                                   atol=1e-12)
        np.testing.assert_allclose(m.tool, model.tool, atol=1e-12)
        # centres of gravity move with the frames but stay the same physical points
        world = np.einsum("nkij,kj->nki", link_frames(m, q)[:, 1:],
                          np.c_[m.link_cog, np.ones(6)])[..., :3]
        expected = np.einsum("nkij,kj->nki", link_frames(model, q)[:, 1:],
                             np.c_[model.link_cog, np.ones(6)])[..., :3]
        np.testing.assert_allclose(world, expected, atol=1e-12)


def test_ur5_dh_and_its_mdh_form_share_parameters() -> None:
    """UR5's last D-H row has a = α = 0, so the round trip returns the same table."""
    ur5 = robometry.load_robot("ur5")
    back = mdh_to_dh(dh_to_mdh(ur5))
    np.testing.assert_allclose(back.kinematic_vector(), ur5.kinematic_vector(), atol=1e-15)
