"""ISO 9283 test geometry: cube, diagonal planes, P1–P5, arc and paths."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robometry.errors import InputError
from robometry.iso9283.geometry import (
    PLANES,
    Cube,
    arc_points,
    arc_positions,
    circle_path,
    iso_points,
    line_path,
    plane_normal,
    rectangle_path,
)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    center=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    edge=st.floats(0.05, 1.5),
    plane=st.sampled_from(sorted(PLANES)),
    fraction=st.floats(0.08, 0.12),
)
def test_points_are_coplanar_at_the_diagonal_fraction(
    center: list[float], edge: float, plane: str, fraction: float
) -> None:
    cube = Cube(np.array(center), edge)
    pts = iso_points(cube, plane, fraction)
    n = plane_normal(cube, plane)
    corners = cube.plane_corners_m(plane)
    diagonal = edge * np.sqrt(3.0)  # the plane's diagonals are cube space diagonals
    np.testing.assert_allclose(pts["P1"], cube.center_m)
    for k, corner in enumerate(corners, start=2):
        p = pts[f"P{k}"]
        assert abs(np.dot(p - cube.center_m, n)) < 1e-12
        np.testing.assert_allclose(np.linalg.norm(p - corner), fraction * diagonal, rtol=1e-12)
    # the four corners of a diagonal plane form an L × L√2 rectangle
    sides = [np.linalg.norm(corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    np.testing.assert_allclose(sorted(sides), [edge, edge, edge * np.sqrt(2), edge * np.sqrt(2)])


def test_default_points_are_at_plus_minus_point_four_edge() -> None:
    cube = Cube(np.array([1.0, 0.0, 1.0]), 0.5)
    pts = iso_points(cube)
    offsets = np.array([pts[f"P{k}"] - cube.center_m for k in range(2, 6)])
    np.testing.assert_allclose(np.abs(offsets), 0.4 * 0.5 * np.ones((4, 3)), atol=1e-15)


def test_arc_has_seven_points_thirty_degrees_apart() -> None:
    pts = arc_points(1.2, 1.5)
    assert list(pts) == [f"M{k}" for k in range(1, 8)]
    az = np.degrees([np.arctan2(p[1], p[0]) for p in pts.values()])
    np.testing.assert_allclose(np.diff(az), 30.0)
    np.testing.assert_allclose([np.hypot(p[0], p[1]) for p in pts.values()], 1.2)
    np.testing.assert_allclose([p[2] for p in pts.values()], 1.5)


def test_many_arcs_at_once_are_the_arcs_one_by_one() -> None:
    radii, heights = np.array([0.3, 1.2, 2.0]), np.array([0.5, 1.5, -0.2])
    many = arc_positions(radii, heights, center_azimuth_rad=0.4, n_points=5)
    assert many.shape == (3, 5, 3)
    for arc, r, h in zip(many, radii, heights, strict=True):
        one = arc_points(float(r), float(h), center_azimuth_rad=0.4, n_points=5)
        assert np.array_equal(arc, np.stack(list(one.values())))  # bit for bit
    with pytest.raises(InputError, match="radius must be positive"):
        arc_positions(np.array([1.0, 0.0]), np.array([1.0, 1.0]))


def test_paths_lie_in_the_test_plane() -> None:
    cube = Cube(np.array([0.8, 0.1, 0.9]), 0.4)
    plane = "C1-C2-C7-C8"
    n = plane_normal(cube, plane)
    pts = iso_points(cube, plane)
    circle = circle_path(cube, plane, 0.3, 36)
    np.testing.assert_allclose((circle - cube.center_m) @ n, 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(circle - cube.center_m, axis=1), 0.15)
    rect = rectangle_path(cube, plane, 0.1, 10)
    np.testing.assert_allclose((rect - cube.center_m) @ n, 0.0, atol=1e-15)
    np.testing.assert_allclose(rect[0], pts["P2"])
    line = line_path(pts["P2"], pts["P4"], 11)
    np.testing.assert_allclose(line[5], cube.center_m, atol=1e-15)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: Cube(np.array([0.0, 0.0]), 0.4), "three finite numbers"),
        (lambda: Cube(np.zeros(3), -1.0), "positive length"),
        (lambda: iso_points(Cube(np.zeros(3), 0.4), "C9-C9"), "unknown test plane"),
        (lambda: iso_points(Cube(np.zeros(3), 0.4), fraction=0.6), "fraction of the diagonal"),
        (lambda: arc_points(-1.0, 1.0), "radius must be positive"),
    ],
)
def test_bad_geometry_is_rejected(call: object, message: str) -> None:
    with pytest.raises(InputError, match=message):
        call()  # type: ignore[operator]
