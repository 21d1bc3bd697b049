"""Prismatic joints through every kinematics path: the fused kernels and the NumPy
chain against pinocchio (``JointModelPZ``) and against finite differences.

The test arm is a 6R arm on a linear track (joint 1 slides horizontally) with a
second prismatic joint in the middle of the chain, non-zero offsets θ on the
prismatic rows, Hayati β and non-trivial base and tool frames; it is checked in its
own modified D-H form and converted to standard D-H.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest

import robometry
from robometry.kinematics import (
    fk,
    geometric_jacobian,
    identification_jacobian,
    joint_axes,
    link_frames,
    point_jacobian,
    row_variants,
)
from robometry.kinematics.row_variants import variant_positions
from robometry.robot.convert import dh_to_mdh, mdh_to_dh
from robometry.robot.model import RobotModel
from robometry.spatial import pose, rotvec_from_rot, rotx, roty, rotz
from robometry.stiffness import STANDARD_GRAVITY_M_S2, Payload, gravity_torques

H = 1e-6
LOAD = Payload(4.0, np.array([0.02, -0.01, 0.05]))


def track_arm() -> RobotModel:
    """An ABB IRB 1410 on a 3 m linear track, with joint 4 made prismatic as well."""
    abb = robometry.load_robot("abb-irb1410")
    mdh = dh_to_mdh(abb)
    n = mdh.n_joints + 1
    rng = np.random.default_rng(7)
    theta = np.concatenate([[0.2], mdh.theta])
    d = np.concatenate([[0.15], mdh.d])
    a = np.concatenate([[0.05], mdh.a])
    alpha = np.concatenate([[np.pi / 2], mdh.alpha])
    alpha[1] = -np.pi / 2  # the arm's axis 1 vertical again
    beta = np.concatenate([[0.0], mdh.beta])
    beta[3] = 0.01
    types = ["prismatic"] + ["revolute"] * 6
    types[4] = "prismatic"
    q_min = np.concatenate([[0.0], mdh.q_min])
    q_max = np.concatenate([[3.0], mdh.q_max])
    q_min[4], q_max[4] = -0.2, 0.2
    return RobotModel(
        name="track-arm", convention="mdh", theta=theta, d=d, a=a, alpha=alpha, beta=beta,
        q_min=q_min, q_max=q_max, base=np.array([0.1, -0.2, 0.3, 0.02, -0.03, 0.4]),
        tool=np.array([0.03, 0.01, 0.12, 0.1, -0.2, 0.3]),
        link_mass=rng.uniform(1.0, 20.0, n), link_cog=rng.uniform(-0.2, 0.2, (n, 3)),
        joint_types=tuple(types),  # type: ignore[arg-type]
    )


MODELS = {"mdh": track_arm(), "dh": mdh_to_dh(track_arm())}


@pytest.fixture(params=sorted(MODELS))
def model(request: pytest.FixtureRequest) -> RobotModel:
    return MODELS[request.param]


def random_q(model: RobotModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.q_min, model.q_max, size=(n, model.n_joints))


def _pose_difference(T_plus: np.ndarray, T_minus: np.ndarray) -> np.ndarray:
    dp = T_plus[..., :3, 3] - T_minus[..., :3, 3]
    dphi = rotvec_from_rot(T_plus[..., :3, :3] @ np.swapaxes(T_minus[..., :3, :3], -1, -2))
    return np.concatenate([dp, dphi], axis=-1) / (2 * H)


# --- pinocchio ------------------------------------------------------------------------
def pin_robot(model: RobotModel) -> tuple[Any, Any, Any, int]:
    """(pinocchio, model, data, measuring-point frame id) for an MDH chain of RZ and PZ
    joints: joint frame i is MDH frame i before its ``Tz(d_i)`` (a PZ joint's q adds to
    that translation along the same z)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pin = pytest.importorskip("pinocchio")
    mdh = dh_to_mdh(model)
    pm = pin.Model()
    parent, previous = 0, mdh.base_T
    for i in range(mdh.n_joints):
        row = pose(rotx(mdh.alpha[i]) @ roty(mdh.beta[i]) @ rotz(mdh.theta[i]),
                   [mdh.a[i], 0.0, 0.0])
        placement = previous @ row
        joint = pin.JointModelPZ() if mdh.joint_types[i] == "prismatic" else pin.JointModelRZ()
        parent = pm.addJoint(parent, joint, pin.SE3(placement[:3, :3], placement[:3, 3]),
                             f"joint{i + 1}")
        previous = pose(np.eye(3), [0.0, 0.0, mdh.d[i]])
    tool = previous @ mdh.tool_T
    frame = pm.addFrame(pin.Frame("tcp", parent, pin.SE3(tool[:3, :3], tool[:3, 3]),
                                  pin.FrameType.OP_FRAME))
    return pin, pm, pm.createData(), frame


def test_fk_and_jacobian_match_pinocchio(model: RobotModel) -> None:
    pin, pm, data, frame = pin_robot(model)
    Q = random_q(model, 200, seed=1)
    T = fk(model, Q)
    J = geometric_jacobian(model, Q)
    for k, q in enumerate(Q):
        pin.framesForwardKinematics(pm, data, q)
        np.testing.assert_allclose(T[k], data.oMf[frame].homogeneous, rtol=0, atol=1e-12)
        if k < 30:
            J_ref = pin.computeFrameJacobian(pm, data, q, frame,
                                             pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(J[k], J_ref, rtol=0, atol=1e-12)
    assert np.all(J[:, 3:, model.prismatic] == 0.0)


# --- kernels against the NumPy chain, and the conversion ------------------------------
def test_kernel_matches_numpy_chain_and_conversion_is_exact(model: RobotModel) -> None:
    Q = random_q(model, 300, seed=2)
    T = fk(model, Q)
    np.testing.assert_allclose(T, link_frames(model, Q)[:, -1] @ model.tool_T, rtol=0,
                               atol=1e-13)
    other = dh_to_mdh(model) if model.convention == "dh" else mdh_to_dh(model)
    assert other.joint_types == model.joint_types
    np.testing.assert_allclose(fk(other, Q), T, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fk(other, Q, flange=True), fk(model, Q, flange=True), rtol=0,
                               atol=1e-13)


def test_prismatic_joint_moves_the_tool_along_its_axis(model: RobotModel) -> None:
    Q = random_q(model, 20, seed=3)
    axes, _ = joint_axes(model, Q)
    for j in np.flatnonzero(model.prismatic):
        dq = np.zeros(model.n_joints)
        dq[j] = 0.1
        np.testing.assert_allclose(fk(model, Q + dq)[:, :3, 3] - fk(model, Q)[:, :3, 3],
                                   0.1 * axes[:, j], rtol=0, atol=1e-13)
        np.testing.assert_allclose(fk(model, Q + dq)[:, :3, :3], fk(model, Q)[:, :3, :3],
                                   rtol=0, atol=1e-14)


# --- Jacobians against finite differences ---------------------------------------------
def test_geometric_jacobian_matches_finite_differences(model: RobotModel) -> None:
    Q = random_q(model, 10, seed=4)
    J = geometric_jacobian(model, Q)
    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = H
        np.testing.assert_allclose(J[:, :, j], _pose_difference(fk(model, Q + dq),
                                                                fk(model, Q - dq)), atol=1e-8)


def test_identification_jacobian_matches_finite_differences(model: RobotModel) -> None:
    Q = random_q(model, 6, seed=5)
    J = identification_jacobian(model, Q)
    v = model.kinematic_vector()
    for k in range(len(v)):
        dv = np.zeros_like(v)
        dv[k] = H
        fd = _pose_difference(fk(model.with_kinematic_vector(v + dv), Q),
                              fk(model.with_kinematic_vector(v - dv), Q))
        np.testing.assert_allclose(J[:, :, k], fd, atol=1e-8, err_msg=model.parameter_names[k])
    # a prismatic joint's d error acts exactly like its joint variable
    G = geometric_jacobian(model, Q)
    for j in np.flatnonzero(model.prismatic):
        k = model.parameter_names.index(f"d{j + 1}")
        np.testing.assert_allclose(J[:, :, k], G[:, :, j], rtol=0, atol=1e-12)


@pytest.mark.parametrize("link", [1, 4, 7])
def test_point_jacobian_matches_finite_differences(model: RobotModel, link: int) -> None:
    Q = random_q(model, 8, seed=6)
    point = np.array([0.1, -0.05, 0.2])
    J = point_jacobian(model, Q, link, point)

    def world_point(q: np.ndarray) -> np.ndarray:
        F = link_frames(model, q)[:, link]
        return np.einsum("nij,j->ni", F[:, :3, :3], point) + F[:, :3, 3]

    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = H
        fd = (world_point(Q + dq) - world_point(Q - dq)) / (2 * H)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-8)


# --- gravity: generalised forces are minus the gradient of potential energy ------------
def _potential_energy(model: RobotModel, q: np.ndarray, g: np.ndarray) -> np.ndarray:
    F = link_frames(model, q)[..., 1:, :, :]
    cog = np.einsum("...kij,kj->...ki", F[..., :3, :3], model.link_cog) + F[..., :3, 3]
    flange = F[..., -1, :, :]  # the last link frame is the flange in both conventions
    c_load = flange[..., :3, :3] @ LOAD.cg_m + flange[..., :3, 3]
    return -(np.einsum("k,...ki,i->...", model.link_mass, cog, g) + LOAD.mass_kg * c_load @ g)


@pytest.mark.parametrize("g", [[0.0, 0.0, -STANDARD_GRAVITY_M_S2], [-3.0, 9.0, -1.0]])
def test_gravity_forces_are_minus_the_gradient_of_potential_energy(
    model: RobotModel, g: list[float]
) -> None:
    Q = random_q(model, 10, seed=8)
    gv = np.array(g)
    tau = gravity_torques(model, Q, LOAD, gravity_m_s2=gv)
    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = H
        grad = (_potential_energy(model, Q + dq, gv) - _potential_energy(model, Q - dq, gv))
        np.testing.assert_allclose(tau[:, j], -grad / (2 * H), atol=1e-6)
    # on the track joint: the load and link weights along its axis, nothing else
    axes, _ = joint_axes(model, Q)
    total = model.link_mass.sum() + LOAD.mass_kg
    np.testing.assert_allclose(tau[:, 0], total * axes[:, 0] @ gv, rtol=1e-12)


def test_one_row_variants_of_a_chain_with_prismatic_joints(
        model: RobotModel, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(row_variants, "FUSED_MIN", 0)  # the fused kernel at any size
    V = np.repeat(model.kinematic_vector()[None], len(model.kinematic_vector()), axis=0)
    V[np.arange(len(V)), np.arange(len(V))] += 1e-3
    q = random_q(model, 80, 11)
    want = fk(model, np.broadcast_to(q, (len(V), *q.shape)), kinematic_vectors=V,
              positions=True)
    np.testing.assert_allclose(variant_positions(model, q, V), want, rtol=0, atol=1e-14)
