"""Pose characteristics (ISO 9283:1998 clause 7) on clusters with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robometry.iso9283.evaluate import evaluate_pose_arrays, evaluate_tables
from robometry.iso9283.measurement import tables_from_arrays
from robometry.iso9283.pose import (
    covariance_ellipsoid,
    distance_characteristics,
    drift,
    exchangeability,
    mean_rotation,
    multidirectional_variation,
    orientation_error_angle,
    pose_accuracy,
    pose_repeatability,
    position_stabilization,
    static_compliance,
    unwrap_angles,
)
from robometry.spatial import DEG, MM, abc_from_rot, rot_abc, rotz

AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def test_points_on_axes_give_exact_rp() -> None:
    # Six points at ±r on the axes: every l_j = r, so S_l = 0 and RP_l = r exactly.
    r = 0.25 * MM
    centre = np.array([1.0, -0.2, 0.5])
    p = centre + r * AXES
    rep = pose_repeatability(p)
    assert rep.l_mean == pytest.approx(r, rel=1e-12)
    assert rep.S_l == pytest.approx(0.0, abs=1e-15)
    assert rep.RP_l == pytest.approx(r, rel=1e-12)


def test_rp_with_spread_distances() -> None:
    # Points at ±1 and ±3 mm on x: l = 1, 1, 3, 3 → l̄ = 2, S_l = sqrt(4/3).
    p = np.array([[1, 0, 0], [-1, 0, 0], [3, 0, 0], [-3, 0, 0]], float) * MM
    rep = pose_repeatability(p)
    assert rep.RP_l == pytest.approx((2 + 3 * np.sqrt(4 / 3)) * MM, rel=1e-12)


def test_ap_zero_when_mean_equals_command_and_signed_components() -> None:
    c = np.array([0.8, 0.1, 0.4])
    p = c + 0.1 * MM * AXES
    acc = pose_accuracy(p, c)
    assert pytest.approx(0.0, abs=1e-15) == acc.AP_P
    shifted = pose_accuracy(p + np.array([0.3, -0.4, 0.0]) * MM, c)
    assert pytest.approx(0.5 * MM, rel=1e-9) == shifted.AP_P
    np.testing.assert_allclose(shifted.AP_xyz, np.array([0.3, -0.4, 0.0]) * MM, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(
    shift=st.tuples(*[st.floats(-2.0, 2.0, allow_nan=False)] * 3),
    seed=st.integers(0, 2**32 - 1),
)
def test_rp_invariant_under_translation(shift: tuple[float, float, float], seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.normal(0.0, 0.05 * MM, size=(30, 3)) + np.array([1.0, 0.0, 0.5])
    a = pose_repeatability(p).RP_l
    b = pose_repeatability(p + np.asarray(shift)).RP_l
    assert b == pytest.approx(a, rel=1e-6, abs=1e-12)


def test_isotropic_gaussian_rp_matches_chi3() -> None:
    # l of an isotropic 3-D Gaussian follows σ·χ₃: mean σ√(8/π), variance σ²(3 − 8/π).
    sigma = 0.02 * MM
    rng = np.random.default_rng(7)
    p = rng.normal(0.0, sigma, size=(200_000, 3))
    expected = sigma * (np.sqrt(8 / np.pi) + 3 * np.sqrt(3 - 8 / np.pi))
    assert pose_repeatability(p).RP_l == pytest.approx(expected, rel=5e-3)


def test_batched_over_poses_matches_single() -> None:
    rng = np.random.default_rng(3)
    p = rng.normal(0.0, 1e-4, size=(4, 5, 30, 3))
    c = rng.normal(0.0, 1e-4, size=(4, 5, 3))
    batch = pose_accuracy(p, c)
    rep = pose_repeatability(p)
    assert batch.AP_P.shape == (4, 5)
    assert batch.AP_P[2, 3] == pytest.approx(pose_accuracy(p[2, 3], c[2, 3]).AP_P)
    assert rep.RP_l[1, 4] == pytest.approx(pose_repeatability(p[1, 4]).RP_l)


def test_angles_across_180_degrees_unwrap() -> None:
    a = np.array([179.9, -179.9, 179.9, -179.9]) * DEG
    angles = np.stack([a, np.zeros(4), np.zeros(4)], axis=-1)
    p = np.zeros((4, 3)) + 0.1 * MM * AXES[:4]
    for command in (180.0, -180.0, 179.0):
        cmd = np.array([command * DEG, 0.0, 0.0])
        acc = pose_accuracy(p, np.zeros(3), angles, cmd)
        assert acc.AP_abc is not None
        mean_a = (acc.mean_abc[0] / DEG) % 360.0  # type: ignore[index]
        assert mean_a == pytest.approx(180.0, abs=1e-9)
        assert acc.AP_abc[0] / DEG == pytest.approx((180.0 - command + 180.0) % 360.0 - 180.0,
                                                    abs=1e-9)
    rep = pose_repeatability(p, angles, np.array([np.pi, 0.0, 0.0]))
    assert rep.RP_abc is not None
    # Unwrapped: 179.9, 180.1, ... → S = 0.1·sqrt(4/3) deg; the naive mean would give 0°.
    assert rep.RP_abc[0] / DEG == pytest.approx(3 * 0.1 * np.sqrt(4 / 3), rel=1e-6)
    assert pose_repeatability(p, angles).RP_abc[0] / DEG == pytest.approx(  # type: ignore[index]
        3 * 0.1 * np.sqrt(4 / 3), rel=1e-6)


def test_unwrap_angles_shifts_by_turns() -> None:
    out = unwrap_angles(np.array([[[-179.0, 10.0, 350.0]]]) * DEG,
                        np.array([[180.0, 10.0, -10.0]]) * DEG)
    np.testing.assert_allclose(out[0, 0] / DEG, [181.0, 10.0, -10.0], atol=1e-12)


def test_orientation_repeatability_is_positive_three_sigma() -> None:
    b = np.array([0.01, -0.01, 0.02, -0.02]) * DEG
    angles = np.stack([np.zeros(4), b, np.zeros(4)], axis=-1)
    rep = pose_repeatability(np.zeros((4, 3)) + AXES[:4] * MM, angles, np.zeros(3))
    assert rep.RP_abc is not None
    assert rep.RP_abc[1] == pytest.approx(3 * np.std(b, ddof=1))
    assert rep.RP_abc[1] > 0


def test_vap_largest_barycentre_distance() -> None:
    g = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [1.0, 0.0, 0.0]]) * MM
    m = np.array([[0.0, 0.0, 0.0], [0.1, -0.2, 0.0], [0.3, 0.0, 0.05]]) * DEG
    v = multidirectional_variation(g, m)
    assert v.vAP_P == pytest.approx(5.0 * MM)
    assert v.vAP_abc is not None
    np.testing.assert_allclose(v.vAP_abc / DEG, [0.3, 0.2, 0.05], atol=1e-12)
    g_nan = np.vstack([g, np.full((1, 3), np.nan)])
    assert multidirectional_variation(g_nan).vAP_P == pytest.approx(5.0 * MM)


def test_distance_accuracy_and_repeatability() -> None:
    c1, c2 = np.zeros(3), np.array([0.4, 0.0, 0.0])
    n = 5
    extra = np.array([0.1, 0.2, 0.3, 0.4, 0.5]) * MM
    p1 = np.zeros((n, 3))
    p2 = np.stack([0.4 + extra, np.zeros(n), np.zeros(n)], axis=-1)
    d = distance_characteristics(p1, p2, c1, c2)
    assert pytest.approx(0.3 * MM, rel=1e-9) == d.AD_P
    assert pytest.approx(3 * np.std(extra, ddof=1), rel=1e-9) == d.RD_P
    assert d.AD_xyz[0] == pytest.approx(0.3 * MM, rel=1e-9)
    a1 = np.zeros((n, 3))
    a2 = np.zeros((n, 3))
    a2[:, 2] = (90.0 + extra / MM) * DEG
    d = distance_characteristics(p1, p2, c1, c2, a1, a2, np.zeros(3),
                                 np.array([0.0, 0.0, 90.0 * DEG]))
    assert d.AD_abc is not None and d.RD_abc is not None
    assert d.AD_abc[2] / DEG == pytest.approx(0.3, rel=1e-9)
    assert d.RD_abc[2] / DEG == pytest.approx(3 * np.std(extra / MM, ddof=1), rel=1e-9)


def test_stabilization_overshoot_and_positioning_time() -> None:
    t = np.arange(8) * 0.1
    x = np.array([5.0, 0.05, 0.3, -0.2, 0.05, 0.0, 0.0, 0.0]) * MM
    p = np.stack([x, np.zeros(8), np.zeros(8)], axis=-1)
    r = position_stabilization(t, p, 0.1 * MM)
    # First inside at t = 0.1, last outside at t = 0.3 → stays inside from t = 0.4.
    assert r.stabilization_time == pytest.approx(0.3)
    assert r.overshoot == pytest.approx(0.3 * MM)
    assert r.positioning_time == pytest.approx(0.4)
    # Padded batch: the second series never leaves the band after entering it.
    t2 = np.vstack([t, np.r_[t[:5], np.nan, np.nan, np.nan]])
    p2 = np.stack([p, np.stack([np.r_[3, 2, 0.05, 0.02, 0.0, 9, 9, 9] * MM,
                                np.zeros(8), np.zeros(8)], axis=-1)])
    r2 = position_stabilization(t2, p2, 0.1 * MM)
    np.testing.assert_allclose(r2.stabilization_time, [0.3, 0.0], atol=1e-12)
    np.testing.assert_allclose(r2.overshoot, [0.3 * MM, 0.0], atol=1e-15)
    np.testing.assert_allclose(r2.positioning_time, [0.4, 0.2], atol=1e-12)


def test_drift_from_windows() -> None:
    n, w = 40, 10
    t = np.arange(n) * 60.0
    p = np.zeros((n, 3)) + AXES[np.arange(n) % 6] * 0.01 * MM
    p[:, 0] += np.repeat([0.0, 0.1, 0.2, 0.3], w) * MM
    d = drift(t, p, np.zeros(3), w)
    assert d.AP_P.shape == (4,)
    assert d.dAP == pytest.approx(0.3 * MM, rel=1e-6)
    assert d.dRP == pytest.approx(0.0, abs=1e-9)
    assert d.t_s[0] == pytest.approx(270.0)
    assert d.dropped_cycles == 0


def test_exchangeability_and_static_compliance() -> None:
    g = np.array([[0, 0, 0], [0, 0.2, 0], [0.1, 0, 0]], float) * MM
    assert exchangeability(g) == pytest.approx(np.hypot(0.1, 0.2) * MM)
    f = np.array([10.0, 20.0, 30.0])
    d = np.stack([np.zeros(3), np.zeros(3), -2e-6 * f], axis=-1)
    c = static_compliance(f, d, np.array([0.0, 0.0, -1.0]))
    assert c.compliance == pytest.approx(2e-6)
    np.testing.assert_allclose(c.per_step, 2e-6)


def test_non_iso_extras() -> None:
    p = np.array([[3, 0, 0], [-3, 0, 0], [0, 1, 0], [0, -1, 0]], float) * MM
    e = covariance_ellipsoid(p, k_sigma=1.0)
    np.testing.assert_allclose(e.semi_axes_m, [np.sqrt(6.0) * MM, np.sqrt(2 / 3) * MM, 0.0],
                               atol=1e-12)
    assert abs(e.axes[0, 0]) == pytest.approx(1.0)
    # A pure rotation about z by 0.2° shows as 0.2° whatever the angle convention.
    cmd = np.array([0.3, -0.4, 1.0])
    R = rotz(0.2 * DEG) @ rot_abc(cmd)
    attained = np.repeat(abc_from_rot(R)[None], 5, axis=0)
    assert orientation_error_angle(attained, cmd) / DEG == pytest.approx(0.2, rel=1e-6)


def test_evaluate_pose_arrays_shapes() -> None:
    rng = np.random.default_rng(11)
    p = rng.normal(0.0, 1e-4, size=(7, 30, 3))
    a = rng.normal(0.0, 1e-3, size=(7, 30, 3))
    b = evaluate_pose_arrays(p, np.zeros((7, 3)), a, np.zeros((7, 3)))
    assert b.accuracy.AP_P.shape == (7,)
    assert b.repeatability.RP_abc is not None and b.repeatability.RP_abc.shape == (7, 3)
    assert b.orientation_error is not None and b.orientation_error.shape == (7,)


def test_tables_from_arrays_match_the_kernels() -> None:
    rng = np.random.default_rng(8)
    cmd = rng.uniform(0.5, 1.0, size=(4, 3))
    cmd_abc = rng.uniform(-3.0, 3.0, size=(4, 3)) * np.array([1.0, 0.4, 1.0])
    pos = cmd[:, None] + rng.normal(0.0, 1e-4, size=(4, 30, 3))
    abc = cmd_abc[:, None] + rng.normal(0.0, 1e-4, size=(4, 30, 3))
    report = evaluate_tables(*tables_from_arrays(["A", "B", "C", "D"], cmd, pos, cmd_abc, abc))
    batch = evaluate_pose_arrays(pos, cmd, abc, cmd_abc)
    assert [r.pose for r in report.poses] == ["A", "B", "C", "D"]
    np.testing.assert_allclose([r.AP_P for r in report.poses], batch.accuracy.AP_P)
    np.testing.assert_allclose([r.RP_l for r in report.poses], batch.repeatability.RP_l)
    assert batch.repeatability.RP_abc is not None
    np.testing.assert_allclose(np.array([r.RP_c for r in report.poses], dtype=np.float64),
                               batch.repeatability.RP_abc[:, 2])


def test_kernels_reject_too_few_cycles() -> None:
    with pytest.raises(ValueError, match="at least 2 cycles"):
        pose_repeatability(np.zeros((1, 3)))


def test_mean_rotation_matches_svd_projection() -> None:
    rng = np.random.default_rng(2)
    centre = rng.uniform(-np.pi, np.pi, size=(50, 3)) * np.array([1.0, 0.45, 1.0])
    for spread in (0.01 * DEG, 20 * DEG, 80 * DEG):
        angles = centre[:, None, :] + rng.normal(0.0, spread, size=(50, 30, 3))
        M = rot_abc(angles).mean(axis=-3)
        U, _, Vt = np.linalg.svd(M)
        D = np.ones((50, 3))
        D[:, 2] = np.sign(np.linalg.det(U @ Vt))
        np.testing.assert_allclose(mean_rotation(angles), (U * D[:, None, :]) @ Vt, atol=1e-9)
    # Two opposite rotations about z average to a singular matrix: still a rotation back.
    opposite = np.array([[[0.0, 0.0, 0.5 * np.pi], [0.0, 0.0, -0.5 * np.pi]]])
    R = mean_rotation(opposite)[0]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
