"""Path characteristics (ISO 9283:1998 clauses 8, 11) on synthetic paths with known offsets."""

from __future__ import annotations

import numpy as np
import pytest

from robometry.iso9283.path import (
    cornering_deviations,
    normal_plane_intersections,
    path_characteristics,
    path_speed,
    path_tangents,
    path_velocity,
    weaving_errors,
)
from robometry.spatial import DEG, MM


def test_straight_line_with_known_offsets() -> None:
    calc = np.stack([np.linspace(0.05, 0.45, 9), np.zeros(9), np.zeros(9)], axis=-1)
    dirs = path_tangents(calc)
    np.testing.assert_allclose(dirs, [[1, 0, 0]] * 9)
    rng = np.random.default_rng(0)
    offset = np.array([0.0, 0.2, 0.1]) * MM
    spread = np.array([0.05, -0.05, 0.05, -0.05]) * MM
    paths, angles = [], []
    for dz in spread:
        x = np.sort(np.r_[0.0, rng.uniform(0.0, 0.5, 300), 0.5])  # irregular sampling
        p = np.stack([x, np.full_like(x, offset[1]), np.full_like(x, offset[2] + dz)], axis=-1)
        paths.append(p)
        a = np.stack([0.1 * DEG + 2 * DEG * x, np.zeros_like(x), np.full_like(x, 179.99 * DEG)],
                     axis=-1)
        angles.append(a)
    cmd_abc = np.stack([2 * DEG * calc[:, 0], np.zeros(9), np.full(9, -179.99 * DEG)], axis=-1)
    r = path_characteristics(calc, dirs, np.array(paths), cmd_abc, np.array(angles))
    assert pytest.approx(np.hypot(0.2, 0.1) * MM, rel=1e-9) == r.AT_P
    assert pytest.approx(0.05 * MM, rel=1e-9) == r.RT_P
    np.testing.assert_allclose(r.AT_P_i, np.hypot(0.2, 0.1) * MM, rtol=1e-9)
    assert r.AT_abc is not None and r.RT_abc is not None
    # a: constant 0.1° offset; c: 179.99° vs −179.99° is 0.02° once unwrapped, not 359.98°.
    np.testing.assert_allclose(r.AT_abc / DEG, [0.1, 0.0, 0.02], atol=1e-9)
    np.testing.assert_allclose(r.RT_abc, 0.0, atol=1e-12)


def test_circle_with_radial_offset_picks_the_near_crossing() -> None:
    R, delta, n_samples = 0.1, 0.3 * MM, 4000
    m = 240  # 240 planes × 4 cycles × 3999 segments: more than one block of work
    theta_c = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    calc = R * np.stack([np.cos(theta_c), np.sin(theta_c), np.zeros(m)], axis=-1)
    dirs = np.stack([-np.sin(theta_c), np.cos(theta_c), np.zeros(m)], axis=-1)
    th = np.linspace(-0.1, 2 * np.pi + 0.1, n_samples)
    paths = np.array([(R + delta) * np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], -1)
                      + np.array([0.0, 0.0, dz]) for dz in (0.05 * MM, -0.05 * MM, 0.05 * MM,
                                                           -0.05 * MM)])
    r = path_characteristics(calc, dirs, paths)
    sag = (R + delta) * (th[1] - th[0]) ** 2 / 8  # chord error of the sampled circle
    assert pytest.approx(delta, abs=2 * sag) == r.AT_P
    assert pytest.approx(0.05 * MM, abs=2 * sag) == r.RT_P
    x = normal_plane_intersections(calc, dirs, paths)
    np.testing.assert_allclose(np.linalg.norm(x.points[:, 0, :2], axis=-1), R + delta,
                               atol=2 * sag)


def test_path_that_misses_a_plane_is_rejected() -> None:
    calc = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    short = np.array([[[0.2, 0, 0], [0.8, 0, 0]]] * 2)
    with pytest.raises(ValueError, match="never crosses"):
        normal_plane_intersections(calc, path_tangents(calc), short)


def test_cornering_round_off_and_overshoot() -> None:
    corner = np.array([0.1, 0.0, 0.0])
    r = 0.1 * MM
    bump = 0.15 * MM
    leg_in = np.stack([np.linspace(0.0, 0.1 - r, 200), np.zeros(200), np.zeros(200)], -1)
    phi = np.linspace(-np.pi / 2, 0.0, 200)
    arc = np.stack([0.1 - r + r * np.cos(phi), r + r * np.sin(phi), np.zeros(200)], -1)
    y = np.linspace(r, 0.05, 400)
    e = bump * np.sin(np.pi * (y - r) / (0.05 - r))
    leg_out = np.stack([0.1 + e, y, np.zeros_like(y)], -1)
    path = np.concatenate([leg_in, arc, leg_out])
    res = cornering_deviations(np.stack([path, path]), corner, np.array([0.0, 1.0, 0.0]))
    assert res.CR_max == pytest.approx(r * (np.sqrt(2) - 1), rel=1e-4)
    assert res.CO_max == pytest.approx(bump, rel=1e-4)
    assert res.CR.shape == (2,)


def test_path_velocity() -> None:
    t = np.linspace(0.0, 1.0, 101)
    v_c = 0.5
    cycles = []
    for k, v in enumerate((0.49, 0.50, 0.51, 0.50)):
        x = v * t + (0.001 * np.sin(2 * np.pi * 5 * t) if k == 0 else 0.0)
        cycles.append(np.stack([x, np.zeros_like(x), np.zeros_like(x)], -1))
    speeds = path_speed(np.tile(t, (4, 1)), np.array(cycles))
    res = path_velocity(speeds[1:], v_c)  # cycles 2..4: constant speeds 0.50, 0.51, 0.50
    vj = np.array([0.50, 0.51, 0.50])
    assert pytest.approx((vj.mean() - v_c) / v_c * 100, rel=1e-9) == res.AV
    assert pytest.approx(3 * vj.std(ddof=1) / v_c * 100, rel=1e-9) == res.RV
    assert pytest.approx(0.0, abs=1e-9) == res.FV
    assert path_velocity(speeds, v_c).FV > 0.01


def test_weaving_errors() -> None:
    t = np.linspace(0.0, 2.0, 20001)
    f, stroke = 3.0, 4.0 * MM
    y = 0.5 * stroke * np.sin(2 * np.pi * f * t + 0.3) + 0.01
    exact = weaving_errors(t, y, stroke, f)
    assert exact.frequency_hz == pytest.approx(f, rel=1e-6)
    assert exact.stroke_m == pytest.approx(stroke, rel=1e-5)
    off = weaving_errors(t, y, 0.8 * stroke, 1.2 * f)
    assert pytest.approx(25.0, rel=1e-4) == off.WS
    assert pytest.approx((1 / 1.2 - 1) * 100, rel=1e-4) == off.WF
