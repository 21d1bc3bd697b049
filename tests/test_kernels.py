"""The structure-of-arrays kernels against the NumPy chain: every batch size around the
block and small-batch boundaries, variants, positions only, ``out=`` and threads."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import robometry
from conftest import random_q
from robometry.errors import InputError, KinematicsError
from robometry.kinematics import (
    _kernels,
    _threads,
    fk,
    geometric_jacobian,
    identification_jacobian,
    joint_axes,
    link_frames,
)
from robometry.kinematics.fk import as_joint_batch, kernel_chain
from robometry.robot.convert import mdh_to_dh
from robometry.robot.model import RobotModel, kinematic_parameter_names
from robometry.spatial import pose, rotx, roty, rotz

SIZES = (1, _kernels.SMALL - 1, _kernels.SMALL, _kernels.BLOCK - 1, _kernels.BLOCK + 1, 200)


def _model(robot: RobotModel) -> RobotModel:
    return robot.with_parameters(beta3=0.02, **{"base.z": 0.3, "base.rx": 0.1, "tool.x": 0.05,
                                                "tool.ry": 0.3})


def _reference_jacobian(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """[z_j × (p − o_j); z_j] from the NumPy chain (all joints revolute here)."""
    axes, origins = joint_axes(model, q)
    p = fk(model, q)[..., :3, 3]
    lin = np.cross(axes, p[..., None, :] - origins)
    return np.concatenate([np.swapaxes(lin, -1, -2), np.swapaxes(axes, -1, -2)], axis=-2)


@pytest.mark.parametrize("n", SIZES)
def test_kernels_match_numpy_chain_at_every_batch_size(robot: RobotModel, n: int) -> None:
    model = _model(robot)
    q = random_q(model, n, seed=n)
    T = fk(model, q)
    np.testing.assert_allclose(T, link_frames(model, q)[:, -1] @ model.tool_T, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(fk(model, q, positions=True), T[:, :3, 3])
    np.testing.assert_allclose(geometric_jacobian(model, q), _reference_jacobian(model, q),
                               rtol=0, atol=1e-13)
    np.testing.assert_array_equal(fk(model, q[0]), T[0])  # the one-pose path
    np.testing.assert_array_equal(model.fk(q[0]), T[0])  # its method
    np.testing.assert_array_equal(model.fk(q[0], flange=True), fk(model, q, flange=True)[0])


def test_one_pose_takes_any_array_form(robot: RobotModel) -> None:
    # the lean path calls numba's compiled code past its dispatcher for an aligned,
    # C-contiguous float64 q; read-only, strided, other dtypes, lists: same pose
    fk_module = sys.modules["robometry.kinematics.fk"]  # the package's fk is the function
    model = _model(robot)
    q = random_q(model, 3, seed=5)
    T = fk(model, q)
    assert fk_module.one_pose(model, q[1], False) is not None
    assert fk_module._one_kernel is not None and fk_module._one_kernel is not _kernels.fk_one_mdh
    frozen = q[1].copy()
    frozen.flags.writeable = False
    strided = np.repeat(q[1], 2)[::2]
    raw = np.zeros(6 * 8 + 1, np.uint8)[1:].view(np.float64)  # unaligned storage
    raw[:] = q[1]
    assert not raw.flags.aligned and fk_module.one_pose(model, raw, False) is None
    for form in (frozen, strided, raw, q[1].tolist()):
        np.testing.assert_array_equal(model.fk(form), T[1])
    single = q[1].astype(np.float32)
    np.testing.assert_array_equal(model.fk(single), fk(model, single.astype(np.float64)[None])[0])
    with pytest.raises(KinematicsError, match="must have length 6"):
        model.fk(q[1, :5])


def _rx6_model(robot: RobotModel) -> RobotModel:
    """The robot with a base and tool that move every entry and twists of no special
    value (as identified ones), its rows still revolute with β = 0 (the six-row
    register path of the kernels)."""
    twists = {f"alpha{j}": robot.alpha[j - 1] + 1e-3 * j for j in range(1, 7)}
    return robot.with_parameters(**{"base.z": 0.3, "base.rx": 0.1, "base.y": -0.2,
                                    "tool.x": 0.05, "tool.z": 0.1, "tool.ry": 0.3,
                                    "tool.rz": -0.4, "a3": 0.0123, "d4": 0.3456, **twists})


def _rx6(model: RobotModel) -> bool:
    return kernel_chain(model, np.zeros((1, model.n_joints)), None).rx6


def test_six_row_path_is_taken_where_it_applies(robot: RobotModel) -> None:
    from test_prismatic import MODELS

    assert _rx6(robot) and _rx6(_rx6_model(robot))
    assert not _rx6(robot.with_parameters(beta3=0.02))  # a general row: the block path
    assert not any(_rx6(model) for model in MODELS.values())  # prismatic rows


@pytest.mark.parametrize("n", SIZES)
def test_six_row_path_matches_the_one_pose_path_bit_for_bit(robot: RobotModel, n: int
                                                            ) -> None:
    # the batch's register chain and the one-pose chain run the same operations in the
    # same order: the same numbers, not just close ones
    model = _rx6_model(robot)
    q = random_q(model, n, seed=n + 7)
    T = fk(model, q)
    for k in range(n):
        np.testing.assert_array_equal(T[k], fk(model, q[k]))
    np.testing.assert_array_equal(fk(model, q, positions=True), T[:, :3, 3])
    np.testing.assert_array_equal(fk(model, q, flange=True)[-1], model.fk(q[-1], flange=True))
    np.testing.assert_allclose(T, link_frames(model, q)[:, -1] @ model.tool_T, rtol=0,
                               atol=1e-13)
    J = geometric_jacobian(model, q)
    np.testing.assert_allclose(J, _reference_jacobian(model, q), rtol=0, atol=1e-13)
    np.testing.assert_array_equal(J[-1], geometric_jacobian(model, q[-1:])[0])


@pytest.mark.parametrize("beta3", [0.0, 0.02], ids=["six-row", "general"])
def test_empty_batches(robot: RobotModel, beta3: float) -> None:
    model = robot.with_parameters(beta3=beta3)
    q = np.zeros((0, 6))
    assert fk(model, q).shape == (0, 4, 4)
    assert fk(model, q, positions=True).shape == (0, 3)
    assert geometric_jacobian(model, q).shape == (0, 6, 6)
    V = np.repeat(model.kinematic_vector()[None], 2, axis=0)
    assert fk(model, np.zeros((2, 0, 6)), kinematic_vectors=V).shape == (2, 0, 4, 4)


def test_six_row_variants_match_one_model_at_a_time() -> None:
    # errors of θ, d, a, α only (the ABB's paper errors): every variant keeps β = 0
    abb = robometry.load_robot("abb-irb1410")
    names = kinematic_parameter_names(abb.n_joints)
    rng = np.random.default_rng(3)
    V = np.repeat(abb.kinematic_vector()[None], 4, axis=0)
    for i, name in enumerate(names):
        if not name.startswith("beta"):
            V[:, i] += rng.normal(0.0, 1e-3, 4)
    q = random_q(abb, 4 * 70, seed=4).reshape(4, 70, 6)
    assert kernel_chain(abb, q, V).rx6
    T = fk(abb, q, kinematic_vectors=V)
    P = fk(abb, q, kinematic_vectors=V, positions=True)
    J = geometric_jacobian(abb, q, kinematic_vectors=V)
    for r in range(4):
        variant = abb.with_kinematic_vector(V[r])
        np.testing.assert_array_equal(T[r], fk(variant, q[r]))
        np.testing.assert_array_equal(T[r, 7], fk(variant, q[r, 7]))  # one pose
        np.testing.assert_array_equal(P[r], T[r, :, :3, 3])
        np.testing.assert_array_equal(J[r], geometric_jacobian(variant, q[r]))


@pytest.mark.parametrize("per_variant", [3, 70])
def test_variants_match_one_model_at_a_time(per_variant: int) -> None:
    abb = robometry.load_robot("abb-irb1410")
    rng = np.random.default_rng(1)
    V = abb.kinematic_vector() + rng.normal(0.0, 1e-3, (4, len(abb.kinematic_vector())))
    q = random_q(abb, 4 * per_variant, seed=2).reshape(4, per_variant, 6)
    T = fk(abb, q, kinematic_vectors=V)
    J = geometric_jacobian(abb, q, kinematic_vectors=V)
    for r in range(4):
        variant = abb.with_kinematic_vector(V[r])
        np.testing.assert_array_equal(T[r], fk(variant, q[r]))
        np.testing.assert_array_equal(J[r], geometric_jacobian(variant, q[r]))


def test_out_receives_the_result_and_bad_out_is_refused() -> None:
    ur5 = robometry.load_robot("ur5")
    q = random_q(ur5, 100, seed=3).reshape(10, 10, 6)
    out = np.full((10, 10, 4, 4), np.nan)
    assert fk(ur5, q, out=out) is out
    np.testing.assert_array_equal(out, fk(ur5, q))
    pos = np.empty((10, 10, 3))
    assert fk(ur5, q, positions=True, out=pos) is pos
    np.testing.assert_array_equal(pos, out[..., :3, 3])
    for bad in (np.empty((100, 4, 4)), np.empty((10, 10, 4, 4), np.float32),
                np.empty((10, 10, 4, 8))[..., :4]):
        with pytest.raises(KinematicsError, match="out= must be"):
            fk(ur5, q, out=bad)


def test_threads_give_identical_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    kuka = _model(robometry.load_robot("kuka-kr240"))
    q = random_q(kuka, _threads.MIN_PARALLEL + 37, seed=4)
    T1 = fk(kuka, q, threads=1)
    np.testing.assert_array_equal(fk(kuka, q, threads=2), T1)
    np.testing.assert_array_equal(geometric_jacobian(kuka, q, threads=3),
                                  geometric_jacobian(kuka, q, threads=1))
    monkeypatch.setenv(_threads.ENV, "2")
    np.testing.assert_array_equal(fk(kuka, q), T1)
    V = np.stack([kuka.kinematic_vector()] * 3)
    qv = np.stack([q[:6000]] * 3)
    np.testing.assert_array_equal(fk(kuka, qv, kinematic_vectors=V)[2], T1[:6000])


def test_thread_count_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(_threads.ENV, raising=False)
    assert _threads.thread_count() == 1
    monkeypatch.setenv(_threads.ENV, "all")
    assert _threads.thread_count() == _threads.available_cores()
    monkeypatch.setenv(_threads.ENV, "3")
    assert _threads.thread_count() == 3
    assert _threads.thread_count(2) == 2
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(_threads.ENV, bad)
        with pytest.raises(InputError, match="ROBOMETRY_THREADS"):
            _threads.thread_count()
    with pytest.raises(InputError, match="positive integer"):
        _threads.thread_count(0)


@pytest.mark.parametrize("convert", [False, True], ids=["own", "other-convention"])
def test_identification_kernel_matches_numpy_reference(robot: RobotModel, convert: bool) -> None:
    model = _model(mdh_to_dh(robot) if convert else robot).with_parameters(
        **{"tool.rz": 0.4, "base.ry": -0.05, "beta2": 0.01})
    q = random_q(model, 30, seed=5).reshape(5, 6, 6)
    J = identification_jacobian(model, q)
    assert J.shape == (5, 6, 6, len(model.parameter_names))
    np.testing.assert_allclose(J, reference_identification_jacobian(model, q), rtol=0,
                               atol=1e-12)


ID_SIZES = (_kernels.ID_BLOCK - 1, _kernels.ID_BLOCK + 1, 2 * _kernels.ID_BLOCK + 3)


@pytest.mark.parametrize("n", ID_SIZES)
def test_identification_kernel_across_blocks(robot: RobotModel, n: int) -> None:
    model = _model(robot)
    q = random_q(model, n, seed=n)
    np.testing.assert_allclose(identification_jacobian(model, q),
                               reference_identification_jacobian(model, q), rtol=0, atol=1e-12)


def test_identification_kernel_with_prismatic_joints() -> None:
    from test_prismatic import MODELS

    for model in MODELS.values():
        q = random_q(model, 20, seed=6)
        np.testing.assert_allclose(identification_jacobian(model, q),
                                   reference_identification_jacobian(model, q), rtol=0,
                                   atol=1e-12)


def test_identification_out_and_threads_give_identical_numbers() -> None:
    abb = _model(robometry.load_robot("abb-irb1410"))
    q = random_q(abb, _threads.MIN_PARALLEL + 37, seed=7)
    J1 = identification_jacobian(abb, q)
    out = np.full_like(J1, np.nan)
    assert identification_jacobian(abb, q, out=out, threads=2) is out
    np.testing.assert_array_equal(out, J1)
    np.testing.assert_array_equal(identification_jacobian(abb, q[5]), J1[5])  # cached program
    with pytest.raises(KinematicsError, match="out= must be"):
        identification_jacobian(abb, q[:3], out=np.empty((3, 6, 5)))


def test_identification_streamed_result_is_the_cached_one(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    # a result beyond a quarter of the last-level cache goes out by streaming stores,
    # each pose's result made in a scratch first: the same numbers, signs of zeros too
    fk_module = sys.modules["robometry.kinematics.fk"]
    abb = _model(robometry.load_robot("abb-irb1410"))
    q = random_q(abb, _threads.MIN_PARALLEL + 2 * _kernels.ID_BLOCK + 3, seed=8)
    J = identification_jacobian(abb, q)
    assert not fk_module.streams(J[:100].nbytes)
    monkeypatch.setattr(fk_module, "last_level_cache_bytes", lambda: 0)
    assert fk_module.streams(J[:1].nbytes)
    for threads in (1, 2):
        out = np.full_like(J, np.nan)
        identification_jacobian(abb, q, out=out, threads=threads)
        np.testing.assert_array_equal(out, J)
        np.testing.assert_array_equal(np.signbit(out), np.signbit(J))
    np.testing.assert_array_equal(identification_jacobian(abb, q[:7]), J[:7])


def test_six_row_results_streamed_are_the_cached_ones(monkeypatch: pytest.MonkeyPatch
                                                       ) -> None:
    # poses and Jacobians into an out= beyond a quarter of the last-level cache go out
    # by streaming stores (a Jacobian made in a scratch first): the same numbers
    fk_module = sys.modules["robometry.kinematics.fk"]
    ur5 = robometry.load_robot("ur5")
    q = random_q(ur5, _threads.MIN_PARALLEL + _kernels.BLOCK + 5, seed=9)
    assert kernel_chain(ur5, q, None).rx6
    T, J = fk(ur5, q), geometric_jacobian(ur5, q)
    monkeypatch.setattr(fk_module, "last_level_cache_bytes", lambda: 0)
    for threads in (1, 2):
        out_T, out_J = np.full_like(T, np.nan), np.full_like(J, np.nan)
        assert fk(ur5, q, out=out_T, threads=threads) is out_T
        assert geometric_jacobian(ur5, q, out=out_J, threads=threads) is out_J
        np.testing.assert_array_equal(out_T, T)
        np.testing.assert_array_equal(out_J, J)
        np.testing.assert_array_equal(np.signbit(out_J), np.signbit(J))
    pos = np.full((len(q), 3), np.nan)  # points: never streamed, the same either way
    np.testing.assert_array_equal(fk(ur5, q, positions=True, out=pos), T[:, :3, 3])
    with pytest.raises(KinematicsError, match="out= must be"):
        geometric_jacobian(ur5, q[:3], out=np.empty((3, 6, 5)))


def test_cache_sizes_are_read_in_sysfs_units() -> None:
    fk_module = sys.modules["robometry.kinematics.fk"]
    assert fk_module._cache_bytes("512K\n") == 512 * 1024
    assert fk_module._cache_bytes("16M") == 16 << 20
    assert fk_module._cache_bytes("65536") == 65536
    assert fk_module.last_level_cache_bytes() >= 32 * 1024  # this machine's, or 8 MiB


# --- the NumPy reference --------------------------------------------------------------
def _screw_columns(
    T_pre: np.ndarray, axis_local: int, revolute: bool, p_end: np.ndarray
) -> np.ndarray:
    """(…, 6) derivative of the end pose with respect to an elementary motion along or
    about local axis ``axis_local`` (0 x, 1 y, 2 z) of the frame ``T_pre``."""
    u = T_pre[..., :3, axis_local]
    out = np.zeros((*u.shape[:-1], 6))
    if revolute:
        out[..., :3] = np.cross(u, p_end - T_pre[..., :3, 3])
        out[..., 3:] = u
    else:
        out[..., :3] = u
    return out


def reference_identification_jacobian(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The NumPy identification Jacobian the fused kernel replaced (kept as the reference
    it must reproduce to 1e-12): one screw column per parameter from chained 4×4 products.

    Each parameter enters the chain as one elementary motion (a translation along or
    a rotation about an axis of an intermediate frame), so each column is a screw:
    ``[u; 0]`` for a length and ``[u × (p − o); u]`` for an angle, with u the axis and
    o the origin of the frame where the parameter acts. For a prismatic joint the
    joint variable adds to d, and theta is a constant rotation of the row.
    """
    qb, lead = as_joint_batch(model, q)
    N, n = qb.shape
    T_end = link_frames(model, qb)[:, -1] @ model.tool_T
    p_end = T_end[:, :3, 3]
    cols: dict[str, np.ndarray] = {}

    # base: T = Trans(x, y, z) · Rz(c) · Ry(b) · Rx(a), acting in the world frame.
    xb = model.base
    world = np.broadcast_to(np.eye(4), (N, 4, 4))
    for k, name in enumerate(("x", "y", "z")):
        cols[f"base.{name}"] = _screw_columns(world, k, False, p_end)
    T = np.broadcast_to(pose(np.eye(3), xb[:3]), (N, 4, 4))
    cols["base.rz"] = _screw_columns(T, 2, True, p_end)
    T = T @ pose(rotz(xb[5]), np.zeros(3))
    cols["base.ry"] = _screw_columns(T, 1, True, p_end)
    T = T @ pose(roty(xb[4]), np.zeros(3))
    cols["base.rx"] = _screw_columns(T, 0, True, p_end)
    T = T @ pose(rotx(xb[3]), np.zeros(3))

    for i in range(n):
        j = i + 1
        slides = model.joint_types[i] == "prismatic"
        theta = np.full(N, model.theta[i]) if slides else qb[:, i] + model.theta[i]
        d = model.d[i] + qb[:, i] if slides else np.full(N, model.d[i])
        along_d = pose(np.eye(3), np.stack([np.zeros(N), np.zeros(N), d], axis=-1))
        if model.convention == "mdh":  # Rx(alpha) Tx(a) Ry(beta) Rz(theta) Tz(d)
            cols[f"alpha{j}"] = _screw_columns(T, 0, True, p_end)
            T = T @ pose(rotx(model.alpha[i]), np.zeros(3))
            cols[f"a{j}"] = _screw_columns(T, 0, False, p_end)
            T = T @ pose(np.eye(3), [model.a[i], 0.0, 0.0])
            cols[f"beta{j}"] = _screw_columns(T, 1, True, p_end)
            T = T @ pose(roty(model.beta[i]), np.zeros(3))
            cols[f"theta{j}"] = _screw_columns(T, 2, True, p_end)
            T = T @ pose(rotz(theta), np.zeros((N, 3)))
            cols[f"d{j}"] = _screw_columns(T, 2, False, p_end)
            T = T @ along_d
        else:  # Rz(theta) Tz(d) Tx(a) Rx(alpha) Ry(beta)
            cols[f"theta{j}"] = _screw_columns(T, 2, True, p_end)
            T = T @ pose(rotz(theta), np.zeros((N, 3)))
            cols[f"d{j}"] = _screw_columns(T, 2, False, p_end)
            T = T @ along_d
            cols[f"a{j}"] = _screw_columns(T, 0, False, p_end)
            T = T @ pose(np.eye(3), [model.a[i], 0.0, 0.0])
            cols[f"alpha{j}"] = _screw_columns(T, 0, True, p_end)
            T = T @ pose(rotx(model.alpha[i]), np.zeros(3))
            cols[f"beta{j}"] = _screw_columns(T, 1, True, p_end)
            T = T @ pose(roty(model.beta[i]), np.zeros(3))

    # tool: flange · Trans(x, y, z) · Rz · Ry · Rx
    xt = model.tool
    for k, name in enumerate(("x", "y", "z")):
        cols[f"tool.{name}"] = _screw_columns(T, k, False, p_end)
    T = T @ pose(np.eye(3), xt[:3])
    cols["tool.rz"] = _screw_columns(T, 2, True, p_end)
    T = T @ pose(rotz(xt[5]), np.zeros(3))
    cols["tool.ry"] = _screw_columns(T, 1, True, p_end)
    T = T @ pose(roty(xt[4]), np.zeros(3))
    cols["tool.rx"] = _screw_columns(T, 0, True, p_end)

    J = np.stack([cols[name] for name in model.parameter_names], axis=-1)
    return J.reshape(*lead, 6, len(model.parameter_names))



def test_the_kernels_run_with_numba_switched_off() -> None:
    # NUMBA_DISABLE_JIT=1 (debugging a kernel in Python): the same numbers, to round-off
    script = (
        "import json, numpy as np, robometry\n"
        "from robometry.kinematics import fk, geometric_jacobian, identification_jacobian\n"
        "m = robometry.load_robot('ur5')\n"
        "q = np.linspace(-1.0, 1.0, 60).reshape(10, 6)\n"
        "Jid = identification_jacobian(m, q[:3]).tolist()\n"
        "import sys; sys.modules['robometry.kinematics.fk'].last_level_cache_bytes = int\n"
        "out = identification_jacobian(m, q[:3], out=np.empty((3, 6, 42)))  # int() is 0\n"
        "assert out.tolist() == Jid  # written by the streaming stores' stand-in\n"
        "print(json.dumps([m.fk(q[0]).tolist(), fk(m, q).tolist(),\n"
        "                  geometric_jacobian(m, q).tolist(), Jid]))\n")
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    one, poses, J, Jid = (np.array(x) for x in json.loads(run.stdout))
    m = robometry.load_robot("ur5")
    q = np.linspace(-1.0, 1.0, 60).reshape(10, 6)
    np.testing.assert_allclose(one, m.fk(q[0]), rtol=0, atol=1e-13)
    np.testing.assert_allclose(poses, fk(m, q), rtol=0, atol=1e-13)
    np.testing.assert_allclose(J, geometric_jacobian(m, q), rtol=0, atol=1e-13)
    np.testing.assert_allclose(Jid, identification_jacobian(m, q[:3]), rtol=0, atol=1e-13)
