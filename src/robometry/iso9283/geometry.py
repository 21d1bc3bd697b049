"""ISO 9283:1998 test geometry (clause 6.8): the cube, its diagonal planes, the test
points P1–P5, the standard paths, and the seed paper's seven-point arc M1–M7.

Positions are metres in the robot base frame; the points are positions of the
measuring point. Corner numbering of the cube (our convention; the standard's
figure is not available to us, so which physical corners it calls C1…C8 is
**unverified** and the plane is a configuration choice)::

    bottom (z−): C1 (−,−,−)  C2 (+,−,−)  C3 (+,+,−)  C4 (−,+,−)
    top    (z+): C5 (−,−,+)  C6 (+,−,+)  C7 (+,+,+)  C8 (−,+,+)

The four diagonal planes contain two opposite horizontal edges each; P2…P5 follow
the order of the corners in the plane's name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robometry.errors import InputError
from robometry.spatial import FloatArray

_SIGNS = np.array([
    [-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
    [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1],
], dtype=np.float64)

PLANES: dict[str, tuple[int, int, int, int]] = {
    "C1-C2-C7-C8": (1, 2, 7, 8),
    "C3-C4-C5-C6": (3, 4, 5, 6),
    "C2-C3-C8-C5": (2, 3, 8, 5),
    "C1-C4-C7-C6": (1, 4, 7, 6),
}
"""The four diagonal planes, by the corners they hold (in the order P2…P5 use).
``C1-C2-C7-C8`` is the plane the standard names; its physical corners are unverified."""

STANDARD_EDGES_M = (0.25, 0.40, 0.63, 1.00)
"""Standard cube edges for comparison tests [m] (unverified, see the ISO notes)."""

ISO_POSE_SEQUENCE = ("P1", "P5", "P4", "P3", "P2")
"""Order in which the five poses are visited in every cycle (clause 7.2.1)."""


@dataclass(frozen=True)
class Cube:
    """A test cube with edges parallel to the base axes.

    Attributes
    ----------
    center_m
        Centre [m], shape (3,), base frame.
    edge_m
        Edge length [m].
    """

    center_m: FloatArray
    edge_m: float

    def __post_init__(self) -> None:
        c = np.asarray(self.center_m, dtype=np.float64)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InputError(f"cube centre must be three finite numbers, got {self.center_m!r}")
        if not (np.isfinite(self.edge_m) and self.edge_m > 0):
            raise InputError(f"cube edge must be a positive length, got {self.edge_m!r}")
        object.__setattr__(self, "center_m", c)

    @property
    def corners_m(self) -> FloatArray:
        """Corners C1…C8 [m], shape (8, 3)."""
        return self.center_m + 0.5 * self.edge_m * _SIGNS

    def plane_corners_m(self, plane: str) -> FloatArray:
        """The four corners [m] of a diagonal plane, (4, 3), in the order of its name."""
        return self.corners_m[[i - 1 for i in _plane(plane)]]


def _plane(name: str) -> tuple[int, int, int, int]:
    if name not in PLANES:
        raise InputError(f"unknown test plane '{name}'; choose one of {', '.join(PLANES)}")
    return PLANES[name]


def iso_points(
    cube: Cube, plane: str = "C1-C2-C7-C8", fraction: float = 0.1
) -> dict[str, FloatArray]:
    """Test points P1–P5 [m] (clause 6.8.4).

    P1 is the centre of the cube (the intersection of the plane's diagonals); P2…P5
    lie on the diagonals at ``fraction`` of the diagonal length from the plane's
    corners (ISO: (10 ± 2) %), i.e. ``P_k = c + (1 − 2·fraction)(C_k − c)``.
    """
    if not 0.0 < fraction < 0.5:
        raise InputError(f"fraction of the diagonal must lie in (0, 0.5), got {fraction}")
    corners = cube.plane_corners_m(plane)
    c = cube.center_m
    points = {"P1": c.copy()}
    for k, corner in enumerate(corners, start=2):
        points[f"P{k}"] = c + (1.0 - 2.0 * fraction) * (corner - c)
    return points


def plane_normal(cube: Cube, plane: str) -> FloatArray:
    """Unit normal of a diagonal plane, shape (3,)."""
    k = cube.plane_corners_m(plane)
    n = np.cross(k[1] - k[0], k[2] - k[0])
    unit: FloatArray = n / np.linalg.norm(n)
    return unit


def arc_points(
    radius_m: float, height_m: float, *, center_azimuth_rad: float = 0.0, n_points: int = 7,
    span_rad: float = np.pi,
) -> dict[str, FloatArray]:
    """The seed paper's improved test points M1…Mn (Sec. 5.4): n points evenly spaced
    over a horizontal arc of ``span_rad`` (180° → 30° steps for 7 points) centred on
    the base z axis, at ``radius_m`` from it and ``height_m`` above the base, the arc
    centred on azimuth ``center_azimuth_rad`` (the forward direction of joint 1)."""
    pts = arc_positions(np.array([radius_m]), np.array([height_m]),
                        center_azimuth_rad=center_azimuth_rad, n_points=n_points,
                        span_rad=span_rad)[0]
    return {f"M{k + 1}": p for k, p in enumerate(pts)}


def arc_positions(
    radii_m: FloatArray, heights_m: FloatArray, *, center_azimuth_rad: float = 0.0,
    n_points: int = 7, span_rad: float = np.pi,
) -> FloatArray:
    """The points of :func:`arc_points` for B arcs at once: (B, n_points, 3) [m] for
    radii and heights (B,) [m] (one array operation, for searches over many arcs)."""
    if n_points < 2:
        raise InputError(f"an arc needs at least 2 points, got {n_points}")
    bad = ~((radii_m > 0) & np.isfinite(heights_m))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError(f"arc radius must be positive and height finite, got "
                         f"{radii_m[i]}, {heights_m[i]}")
    phi = center_azimuth_rad + np.linspace(-span_rad / 2, span_rad / 2, n_points)
    r = radii_m[:, None]
    return np.stack([r * np.cos(phi), r * np.sin(phi),
                     np.broadcast_to(heights_m[:, None], (len(r), n_points))], axis=-1)


def line_path(start_m: FloatArray, end_m: FloatArray, n_points: int) -> FloatArray:
    """Equally spaced points (n, 3) [m] on the straight path start → end (clause 8.2;
    the standard path is P2 → P4 of the test plane)."""
    t = np.linspace(0.0, 1.0, n_points)[:, None]
    return (1.0 - t) * np.asarray(start_m) + t * np.asarray(end_m)


def circle_path(cube: Cube, plane: str, diameter_m: float, n_points: int) -> FloatArray:
    """Points (n, 3) [m] on a circle about P1 in the test plane (clause 8.2; the
    standard's two diameters are unverified — give the diameter explicitly)."""
    k = cube.plane_corners_m(plane)
    u = k[1] - k[0]
    u /= np.linalg.norm(u)
    n = plane_normal(cube, plane)
    v = np.cross(n, u)
    t = np.linspace(0.0, 2.0 * np.pi, n_points, endpoint=False)[:, None]
    points: FloatArray = cube.center_m + 0.5 * diameter_m * (np.cos(t) * u + np.sin(t) * v)
    return points


def rectangle_path(cube: Cube, plane: str, inset_fraction: float, n_per_side: int) -> FloatArray:
    """Points [m] around a rectangle in the test plane whose corners are inset from the
    plane's corners by ``inset_fraction`` of the diagonal towards the centre (the
    standard rectangle's size is unverified), starting at the inset first corner."""
    corners = [cube.center_m + (1.0 - 2.0 * inset_fraction) * (c - cube.center_m)
               for c in cube.plane_corners_m(plane)]
    # In-plane order around the rectangle: the plane's corners are (edge 1, edge 2)
    # pairs, so walk k0 → k1 → k2 → k3 when k0k1 and k2k3 are the two cube edges.
    order = [corners[0], corners[1], corners[2], corners[3]]
    sides = [line_path(order[i], order[(i + 1) % 4], n_per_side + 1)[:-1] for i in range(4)]
    return np.concatenate(sides)
