"""IK on calibrated models, coupled controllers and arms without a closed form.

Calibrated models: every D-H parameter of the ABB IRB 1410 and the UR5 shifted by a
draw of the identified parameters' standard deviations of the paper's Table 3
(d, a in mm; α, θ in mrad), plus a Hayati β of the α size.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

import robometry
from robometry.errors import KinematicsError, UnreachableError
from robometry.kinematics import fk, geometric_jacobian
from robometry.kinematics._ik_branches import (
    CODE_DUPLICATE,
    FOLD_MASKS,
    branch_of,
    complete,
    det_signs,
)
from robometry.kinematics.ik import (
    _plan,
    _projection_branches,
    ik,
    ik_all,
    ik_numeric,
    ik_solver_kind,
)
from robometry.robot.model import RobotModel
from robometry.spatial import FloatArray, rotvec_from_rot

# paper, Table 3: standard deviations of the identified ABB IRB 1410 parameters
STD_D_M = np.array([6.07e-3, 3.41e-2, 3.41e-2, 1.19e-1, 7.92e-2, 7.54e-2]) * 1e-3
STD_A_M = np.array([1.72e-2, 7.35e-2, 7.86e-2, 8.75e-2, 8.60e-2, 1.41e-1]) * 1e-3
STD_ALPHA_RAD = np.array([8.55e-2, 9.91e-2, 4.06e-1, 3.35e-1, 1.12, 8.24e-1]) * 1e-3
STD_THETA_RAD = np.array([5.41e-2, 1.84e-1, 2.17e-1, 5.11e-1, 1.12, 1.10]) * 1e-3
MODELS = {name: robometry.load_robot(name) for name in ("abb-irb1410", "ur5")}
SETTINGS = settings(max_examples=25, deadline=None, derandomize=True, database=None)


def calibrated(model: RobotModel, seed: int) -> RobotModel:
    """``model`` with every joint parameter shifted by one draw of Table 3's spread."""
    rng = np.random.default_rng(seed)
    v = model.kinematic_vector()
    rows = v[:30].reshape(6, 5)  # theta, d, a, alpha, beta per joint (a view into v)
    for col, std in enumerate((STD_THETA_RAD, STD_D_M, STD_A_M, STD_ALPHA_RAD, STD_ALPHA_RAD)):
        rows[:, col] += rng.normal(0.0, std)
    return model.with_kinematic_vector(v)


def errors(model: RobotModel, q: FloatArray, T: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Position [m] and rotation [rad] errors of model.fk(q) (controller values) against T."""
    Tq = model.fk(q)
    ep = np.linalg.norm(Tq[..., :3, 3] - T[..., :3, 3], axis=-1)
    er = np.linalg.norm(rotvec_from_rot(Tq[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)),
                        axis=-1)
    return ep, er


def residuals(model: RobotModel, q: FloatArray, T: FloatArray) -> tuple[float, float]:
    """Largest position [m] and rotation [rad] error of model.fk(q) against T."""
    ep, er = errors(model, q, T)
    return float(ep.max()), float(er.max())


@pytest.mark.parametrize("name", list(MODELS))
@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), u=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6))
def test_every_reachable_target_of_a_calibrated_model_is_solved(
    name: str, seed: int, u: list[float]
) -> None:
    model = calibrated(MODELS[name], seed)
    assert ik_solver_kind(model) is None  # off the pattern: projection + polish
    q = model.q_min + np.array(u) * (model.q_max - model.q_min)
    T = model.fk(q)
    for s in (q, None):
        got = ik(model, T, seed=s)
        assert model.within_limits(got)
        ep, er = residuals(model, got, T)
        assert ep <= 1e-10 and er <= 1e-10


@pytest.mark.parametrize("name", list(MODELS))
def test_dense_calibrated_batch_all_solved(name: str) -> None:
    model = calibrated(MODELS[name], 1)
    q = np.random.default_rng(2).uniform(model.q_min, model.q_max, size=(20000, 6))
    T = model.fk(q)
    got = ik(model, T, seed=q)  # raised for 1 target in 20 000 before the rescue
    assert model.within_limits(got).all()
    ep, er = residuals(model, got, T)
    assert ep <= 1e-10 and er <= 1e-10
    sol = ik_all(model, T[:2000])
    assert sol.valid.any(axis=1).mean() >= 0.998  # ik() rescues the rest (above)
    ep_b, er_b = errors(model, np.where(sol.valid[..., None], sol.q, 0.0), T[:2000, None])
    assert ep_b[sol.valid].max() <= 1e-10 and er_b[sol.valid].max() <= 1e-10
    # every branch, not one: the joints each target was made from are among its branches
    # (99.5 % of these UR5 targets before the fold's second solution, 99.7 % with it,
    # all since the fold solver and the wrist's valley, see _ik_branches)
    gap = np.abs((sol.q - q[:2000, None, :] + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)
    assert (np.where(sol.valid, gap, np.inf) < 1e-7).any(axis=1).all()


def own_branch(sol_q: FloatArray, valid: NDArray[np.bool_], q: FloatArray) -> NDArray[np.bool_]:
    """Per target: whether a valid branch equals the joints q it was made from (1e-7)."""
    gap = np.abs((sol_q - q[:, None, :] + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)
    return np.asarray((np.where(valid, gap, np.inf) < 1e-7).any(axis=1))


@pytest.mark.parametrize("name", list(MODELS))
def test_every_branch_of_a_dense_calibrated_batch(name: str) -> None:
    """3000 targets from joints within the limits: every target gets valid branches
    and the one it was made from; no solution is returned twice; the branches hold
    the solutions of their own posture (branch_of); on a second draw of the model
    at least 99.9 % (near-double roots at a fold and extra solutions of a near-singular
    UR wrist remain, see _ik_branches)."""
    for seed, share in ((1, 1.0), (3, 0.999)):
        model = calibrated(MODELS[name], seed)
        q = np.random.default_rng(2).uniform(model.q_min, model.q_max, size=(3000, 6))
        T = model.fk(q)
        sol = ik_all(model, T)
        assert sol.valid.any(axis=1).all()
        assert own_branch(sol.q, sol.valid, q).mean() >= share
        ep, er = errors(model, np.where(sol.valid[..., None], sol.q, 0.0), T[:, None])
        assert ep[sol.valid].max() <= 1e-10 and er[sol.valid].max() <= 1e-10
        assert sol.status is not None
        assert not np.isnan(sol.q[sol.valid]).any() and np.isnan(sol.q[~sol.valid]).all()
        for a in range(8):  # no two valid branches of a target hold one solution
            for b in range(a + 1, 8):
                both = sol.valid[:, a] & sol.valid[:, b]
                d = np.abs((sol.q[both, a] - sol.q[both, b] + np.pi) % (2 * np.pi) - np.pi)
                assert (d.max(axis=-1) > 1e-8).all()
        plan = _plan(model)
        assert plan.proj is not None
        rows, slots = np.nonzero(sol.valid)
        _, label = branch_of(model, plan.proj, partial(_projection_branches, plan),
                             sol.q[rows, slots])
        assert (label == slots).mean() >= 0.999


@pytest.mark.parametrize("name", ["abb-irb1410", "ur5", "kuka-kr240"])
def test_branch_determinant_signs_alternate_across_folds(name: str) -> None:
    """det J of the projection has one sign per branch, opposite across each fold."""
    model = calibrated(robometry.load_robot(name), 1)
    plan = _plan(model)
    assert plan.proj is not None
    solve = lambda Tp: _projection_branches(plan, Tp)  # noqa: E731
    kappa = det_signs(plan.proj, solve)
    for m in FOLD_MASKS:
        assert np.all(kappa == -kappa[np.arange(8) ^ m])
    q = np.random.default_rng(3).uniform(model.q_min, model.q_max, size=(300, 6))
    qb = solve(fk(plan.proj, q))
    fine = np.isfinite(qb).all(axis=-1)
    det = np.linalg.det(geometric_jacobian(plan.proj, np.where(fine[..., None], qb, 0.0)))
    far = fine & (np.abs(det) > 1e-9)
    assert np.all(np.sign(det[far]) == np.broadcast_to(kappa, det.shape)[far])


def test_duplicate_branches_are_reported() -> None:
    """Two branches polished into one solution: the second gets CODE_DUPLICATE (NaN,
    not valid) when no second solution exists across the fold."""
    model = calibrated(MODELS["ur5"], 1)
    q = np.random.default_rng(2).uniform(model.q_min, model.q_max, size=(1, 6))
    sol = ik_all(model, model.fk(q))
    code = np.array(sol.status, dtype=np.uint8)
    qq = np.array(sol.q)
    ok = code == 0
    a = int(np.flatnonzero(ok[0])[0])
    b = int(np.flatnonzero(ok[0])[1])
    qq[0, b] = qq[0, a]  # as if branch b had converged to a's solution
    plan = _plan(model)
    assert plan.proj is not None
    T = model.fk(q)
    complete(model, plan.proj, lambda Tp: _projection_branches(plan, Tp), T, np.zeros((1, 6)),
             qq, code, np.zeros((1, 8)), qq.copy(), np.zeros((1, 8), dtype=np.uint8),
             plan.lo, plan.hi, 0.0, plan.deviation, True)
    held = qq[0, code[0] == 0]
    gaps = np.abs((held[:, None] - held[None] + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)
    assert (gaps + np.eye(len(held)) > 1e-8).all()  # no solution twice
    shared = np.array(sol.q)[0, a]
    holders = [s for s in (a, b) if code[0, s] == 0
               and np.abs((qq[0, s] - shared + np.pi) % (2 * np.pi) - np.pi).max() < 1e-8]
    assert len(holders) == 1  # the shared solution stays in one branch
    other = b if holders == [a] else a
    assert code[0, other] in (0, CODE_DUPLICATE)  # a second solution, or reported
    if code[0, other] == CODE_DUPLICATE:
        assert np.isnan(qq[0, other]).all()
    else:
        assert errors(model, qq[0, other], T[0])[0] <= 1e-10


def test_threads_give_the_same_solutions(monkeypatch: pytest.MonkeyPatch) -> None:
    model = calibrated(MODELS["ur5"], 4)
    q = np.random.default_rng(8).uniform(model.q_min, model.q_max, size=(1100, 6))
    T = model.fk(q)  # above the threshold (1024 targets) where IK splits the batch
    one = ik_all(model, T, threads=1)
    two = ik_all(model, T, threads=2)
    np.testing.assert_array_equal(two.q, one.q)
    np.testing.assert_array_equal(two.status, one.status)
    monkeypatch.setenv("ROBOMETRY_THREADS", "2")
    np.testing.assert_array_equal(ik(model, T, seed=q), ik(model, T, seed=q, threads=1))


def fanuc_like(model: RobotModel) -> RobotModel:
    """The ABB model behind a FANUC-style controller: J3 is measured from the
    horizontal, q3 = J3 + J2, with J3's limits binding."""
    from dataclasses import replace

    C = np.eye(6)
    C[2, 1] = 1.0
    q_min, q_max = model.q_min.copy(), model.q_max.copy()
    q_min[2], q_max[2] = np.radians(-40.0), np.radians(40.0)
    return replace(model, coupling=C, q_min=q_min, q_max=q_max)


def test_coupled_controller_limits_bind_controller_values() -> None:
    model = fanuc_like(calibrated(MODELS["abb-irb1410"], 3))
    J = np.random.default_rng(4).uniform(model.q_min, model.q_max, size=(300, 6))
    T = model.fk(J)
    got = model.ik(T, seed=J)
    assert model.within_limits(got).all()
    assert residuals(model, got, T)[0] <= 1e-10
    near = np.abs(got - J).max(axis=1) < 1e-6  # the seed's own solution
    assert near.mean() > 0.97, near.mean()
    # a pose whose model angle q3 is fine but whose controller J3 = q3 − q2 is not
    q = np.array([0.1, 1.0, 0.2, 0.1, 0.5, 0.1])  # J3 = 0.2 − 1.0 = −0.8 rad < −40°
    T_bad = robometry.kinematics.fk(model, q)
    with pytest.raises(UnreachableError, match="joint 3"):
        model.ik(T_bad)
    sol = ik_all(model, T_bad)
    assert not sol.valid.any() or model.within_limits(model.to_controller(sol.q[sol.valid])).all()


# --- arms without a closed form ---------------------------------------------------------
def panda() -> RobotModel:
    """Franka Emika Panda, modified D-H (Craig) as published by Franka
    (frankaemika.github.io/docs/control_parameters.html): a, d [m], α; flange 0.107 m
    along z of frame 7; joint limits from the same page."""
    half = np.pi / 2
    return RobotModel(
        name="panda", convention="mdh", theta=np.zeros(7),
        d=np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]),
        a=np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]),
        alpha=np.array([0.0, -half, half, half, -half, half, half]), beta=np.zeros(7),
        q_min=np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]),
        q_max=np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]),
        tool=np.array([0.0, 0.0, 0.107, 0.0, 0.0, 0.0]),
    )


def test_seven_joints_redundancy_resolved_toward_the_seed() -> None:
    model = panda()
    assert ik_solver_kind(model) is None
    rng = np.random.default_rng(5)
    q = rng.uniform(model.q_min + 0.2, model.q_max - 0.2, size=(200, 7))
    T = model.fk(q)
    seed = q + rng.normal(0.0, 0.1, q.shape)
    got = ik(model, T, seed=seed)
    assert model.within_limits(got).all()
    ep, er = residuals(model, got, T)
    assert ep <= 1e-10 and er <= 1e-10
    # the seed's nearest point of the self-motion: never farther than the drawn q
    d_got = np.linalg.norm(got - seed, axis=1)
    d_q = np.linalg.norm(q - seed, axis=1)
    assert np.all(d_got <= d_q + 1e-9) and np.mean(d_got < d_q - 1e-6) > 0.5
    assert np.abs(ik(model, T[:5], seed=q[:5]) - q[:5]).max() < 1e-8
    with pytest.raises(KinematicsError, match="seed instead"):
        ik(model, T[:1], shoulder="front")
    with pytest.raises(KinematicsError, match="no closed-form"):
        ik_all(model, T[:1])
    far = T[:3].copy()
    far[0, :3, 3] = [2.0, 0.0, 0.5]  # beyond the reach (0.855 m)
    with pytest.raises(UnreachableError, match=r"IK target 1 of panda at \(2000\.0, 0\.0, "
                                               r"500\.0\) mm.*did not converge"):
        ik(model, far, seed=q[:3])


def test_five_joints() -> None:
    base = MODELS["abb-irb1410"]
    model = RobotModel(name="five", convention=base.convention, theta=base.theta[:5],
                       d=base.d[:5], a=base.a[:5], alpha=base.alpha[:5], beta=base.beta[:5],
                       q_min=base.q_min[:5], q_max=base.q_max[:5],
                       tool=np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]))
    q = np.random.default_rng(6).uniform(model.q_min, model.q_max, size=(100, 5))
    T = model.fk(q)
    got = ik(model, T)  # unseeded: from the middle of the ranges, then spread starts
    assert got.shape == (100, 5) and model.within_limits(got).all()
    ep, er = residuals(model, got, T)
    assert ep <= 1e-10 and er <= 1e-10
    off = T[:2].copy()
    off[1, :3, :3] = off[1, :3, :3] @ np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    with pytest.raises(UnreachableError, match="IK target 2 of five"):
        ik(model, off)
    _, conv = ik_numeric(model, T, q + 0.05)
    assert conv.all()


def test_prismatic_lift_under_an_arm() -> None:
    """A vertical lift (prismatic, metres) under the ABB arm: 7 joints, DLS; the lift
    is never folded by 2π and its limits hold."""
    abb = MODELS["abb-irb1410"]
    model = RobotModel(
        name="lift-abb", convention="mdh", theta=np.r_[0.0, abb.theta],
        d=np.r_[0.0, abb.d], a=np.r_[0.0, abb.a], alpha=np.r_[0.0, abb.alpha],
        beta=np.r_[0.0, abb.beta], q_min=np.r_[0.0, abb.q_min], q_max=np.r_[0.8, abb.q_max],
        joint_types=("prismatic",) + ("revolute",) * 6,
    )
    rng = np.random.default_rng(7)
    q = rng.uniform(model.q_min + 0.05, model.q_max - 0.05, size=(50, 7))
    T = model.fk(q)
    got = ik(model, T, seed=q + rng.normal(0.0, 0.02, q.shape))
    assert model.within_limits(got).all()
    ep, er = residuals(model, got, T)
    assert ep <= 1e-10 and er <= 1e-10
    high = T[:1].copy()
    high[0, 2, 3] += 3.0  # 3 m above: only a lift of 3 m would reach it
    with pytest.raises(UnreachableError, match="IK target 1 of lift-abb"):
        ik(model, high, seed=q[:1])
