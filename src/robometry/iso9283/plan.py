"""ISO 9283 test plans: command poses with their joint solutions, for one robot.

A plan is what a test engineer sends to the robot and the tracker: named command
poses of the measuring point (P1–P5 in a cube's diagonal plane, the paper's arc
M1–M7, or the user's own), the joint solution of each on one consistent IK branch,
the visiting sequence and the settings that produced them (clause 6.8).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from robometry.errors import InputError, UnreachableError
from robometry.iso9283.geometry import (
    ISO_POSE_SEQUENCE,
    PLANES,
    STANDARD_EDGES_M,
    Cube,
    arc_points,
    arc_positions,
    iso_points,
)
from robometry.kinematics.ik import BRANCHES, ik_all, ik_numeric, ik_solver_kind
from robometry.robot.model import RobotModel
from robometry.spatial import DEG, MM, FloatArray, pose, rot_abc, xyzabc_from_pose

NUMERIC_BRANCH = "numeric (damped least squares from the seed)"
"""The one "branch" of an arm without closed-form IK (5 or 7 joints, prismatic axes…):
every pose solved from the same seed, so the solutions stay on one continuous family."""

DEFAULT_ORIENTATION_RAD = np.array([np.pi, 0.0, 0.0])
"""Default test orientation: the tool axis pointing straight down (a = 180°, b = c = 0)."""


@dataclass(frozen=True)
class TestPlan:
    """Named command poses of the measuring point and their joint solutions.

    Attributes
    ----------
    robot
        Name of the robot model the joint solutions belong to.
    names
        Pose names in visiting order of one cycle (e.g. P1, P5, P4, P3, P2).
    poses
        Command poses (k, 4, 4) [m], base frame, in the order of ``names``.
    joints
        Joint solutions (k, n) [rad, m for prismatic joints] on the single branch ``branch``.
    branch
        IK branch name (see :data:`robometry.kinematics.ik.BRANCHES`), or
        :data:`NUMERIC_BRANCH` for an arm without a closed-form IK.
    tool
        Measuring point in the flange (x, y, z [m], a, b, c [rad]).
    settings
        How the plan was made (cube, plane, fraction, arc radius…), for the report.
    prismatic
        Which joints are prismatic (their values are lengths [m]); none when empty.
    """

    robot: str
    names: tuple[str, ...]
    poses: FloatArray
    joints: FloatArray
    branch: str
    tool: FloatArray
    settings: dict[str, object] = field(default_factory=dict)
    prismatic: tuple[bool, ...] = ()

    def joint_units(self) -> list[tuple[str, float]]:
        """Per joint, the file unit and its size in SI: ("deg", DEG) or ("mm", MM)."""
        kinds = self.prismatic or (False,) * self.joints.shape[1]
        return [("mm", MM) if p else ("deg", DEG) for p in kinds]

    def xyzabc(self) -> FloatArray:
        """(k, 6) positions [m] and ISO angles [rad] of the command poses."""
        return xyzabc_from_pose(self.poses)


def _orientations(orientation_abc_rad: ArrayLike, k: int) -> FloatArray:
    abc = np.asarray(orientation_abc_rad, dtype=np.float64)
    if abc.shape == (3,):
        abc = np.broadcast_to(abc, (k, 3))
    if abc.shape != (k, 3) or not np.all(np.isfinite(abc)):
        raise InputError(f"test orientation must be (a, b, c) or one (a, b, c) per point "
                         f"({k} points), got shape {abc.shape}")
    return rot_abc(abc)


def branch_solutions(model: RobotModel, T: FloatArray, *, polish: bool = True,
                     seed_q: ArrayLike | None = None
                     ) -> tuple[FloatArray, np.ndarray, tuple[str, ...]]:
    """Joint solutions (..., B, n) in controller values, whether each lies within the
    joint limits (..., B), and the B branch names, for poses T (..., 4, 4) [m].

    Arms with a closed-form IK: its 8 branches (:func:`~robometry.kinematics.ik.ik_all`).
    Any other arm: one solution per pose by damped least squares from ``seed_q``
    (controller values; default the middle of the joint ranges), revolute joints taken
    by whole turns toward the middle of their range (:data:`NUMERIC_BRANCH`)."""
    if ik_solver_kind(model) is not None:
        sols = ik_all(model, T, polish=polish)
        return model.to_controller(sols.q), sols.valid, BRANCHES
    middle = 0.5 * (model.q_min + model.q_max)
    seed = middle if seed_q is None else np.asarray(seed_q, dtype=np.float64)
    q0 = np.broadcast_to(model.to_joint_variables(seed), (*T.shape[:-2], model.n_joints))
    q, converged = ik_numeric(model, T, q0)
    centre = model.to_joint_variables(middle)
    turns = np.where(model.prismatic, 0.0, np.round((centre - q) / (2 * np.pi)))
    J = model.to_controller(q + 2 * np.pi * turns)
    valid = converged & model.within_limits(J)
    return J[..., None, :], valid[..., None], (NUMERIC_BRANCH,)


def common_branch(
    model: RobotModel, poses: FloatArray, names: tuple[str, ...],
    seed_q: ArrayLike | None = None,
) -> tuple[str, FloatArray]:
    """The IK branch that reaches every pose within the joint limits and the joint
    solutions (k, n) on it; among several, the one nearest ``seed_q`` (default: the
    middle of the joint ranges) summed over the poses."""
    q_all, valid, branches = branch_solutions(model, poses, seed_q=seed_q)
    ok = np.all(valid, axis=0)
    if not np.any(ok):
        missing = [n for n, v in zip(names, np.any(valid, axis=1), strict=True) if not v]
        if missing:
            where = ", ".join(f"{n} at {np.round(poses[i, :3, 3] / MM, 1).tolist()} mm"
                              for i, n in enumerate(names) if n in missing)
            raise UnreachableError(f"no joint solution within the limits of {model.name} "
                                   f"reaches {where}; move or shrink the test geometry")
        raise UnreachableError(
            f"every point is reachable but no single IK branch of {model.name} reaches them "
            "all; choose a smaller cube or another orientation")
    seed = 0.5 * (model.q_min + model.q_max) if seed_q is None else np.asarray(seed_q)
    cost = np.where(ok, np.nansum(np.abs(q_all - seed), axis=(0, 2)), np.inf)
    b = int(np.argmin(cost))
    return branches[b], q_all[:, b, :]


def plan_points(
    model: RobotModel, points_m: dict[str, FloatArray], orientation_abc_rad: ArrayLike,
    *, sequence: tuple[str, ...] | None = None, seed_q: ArrayLike | None = None,
    settings: dict[str, object] | None = None,
) -> TestPlan:
    """A plan through named points [m] at a fixed or per-point orientation [rad]."""
    names = tuple(points_m) if sequence is None else sequence
    unknown = [n for n in names if n not in points_m]
    if unknown:
        raise InputError(f"sequence names points that are not defined: {', '.join(unknown)}")
    P = np.array([points_m[n] for n in names], dtype=np.float64)
    poses = pose(_orientations(orientation_abc_rad, len(names)), P)
    branch, q = common_branch(model, poses, names, seed_q)
    return TestPlan(model.name, names, poses, q, branch, model.tool.copy(),
                    dict(settings or {}), tuple(bool(p) for p in model.prismatic))


def plan_iso(
    model: RobotModel, cube: Cube, *, plane: str = "C1-C2-C7-C8",
    orientation_abc_rad: ArrayLike = DEFAULT_ORIENTATION_RAD, fraction: float = 0.1,
    seed_q: ArrayLike | None = None,
) -> TestPlan:
    """The ISO pose test plan P1–P5 (clause 6.8) in the order of one cycle."""
    pts = iso_points(cube, plane, fraction)
    settings = {"kind": "iso", "cube_center_m": cube.center_m.tolist(), "cube_edge_m":
                cube.edge_m, "plane": plane, "fraction_of_diagonal": fraction,
                "corner_naming": "unverified (see robometry.iso9283.geometry)"}
    return plan_points(model, pts, orientation_abc_rad, sequence=ISO_POSE_SEQUENCE,
                       seed_q=seed_q, settings=settings)


def _reachable_cubes(
    model: RobotModel, centers: FloatArray, edges: FloatArray, plane: str,
    orientation_abc_rad: ArrayLike, fraction: float,
) -> np.ndarray:
    """Whether each cube (centre i, edge i) has its 8 corners and P1–P5 reachable on
    one IK branch within the joint limits."""
    half = 0.5 * edges[:, None, None]
    signs = Cube(np.zeros(3), 2.0).corners_m  # ±1 corners
    corners = centers[:, None, :] + half * signs
    shrink = 1.0 - 2.0 * fraction
    plane_idx = [i - 1 for i in PLANES[plane]]
    p25 = centers[:, None, :] + shrink * half * signs[plane_idx]
    pts = np.concatenate([corners, centers[:, None, :], p25], axis=1)  # (C, 13, 3)
    R = _orientations(orientation_abc_rad, 1)[0]
    valid = branch_solutions(model, pose(R, pts), polish=False)[1]
    ok: np.ndarray = np.any(np.all(valid, axis=1), axis=-1)
    return ok


def default_region(model: RobotModel) -> tuple[FloatArray, FloatArray]:
    """A search box [m] for :func:`find_cube` in front of the robot, sized by the
    distance of the flange from the base at q = 0 (about the reach)."""
    # a batch of one, through the batch kernel that a study compiles anyway: the
    # one-pose kernel would add 4 CPU-s to a first run's compilation for this one pose
    flange = model.fk(np.zeros((1, model.n_joints)), flange=True)[0]
    reach = float(np.linalg.norm(flange[:3, 3] - model.base[:3]))
    lo = model.base[:3] + np.array([0.2 * reach, -0.6 * reach, 0.0])
    hi = model.base[:3] + np.array([1.1 * reach, 0.6 * reach, 1.2 * reach])
    return lo, hi


def find_cube(
    model: RobotModel, region_min_m: ArrayLike, region_max_m: ArrayLike, *,
    plane: str = "C1-C2-C7-C8", orientation_abc_rad: ArrayLike = DEFAULT_ORIENTATION_RAD,
    fraction: float = 0.1, standard_edges: bool = False, grid: int = 7,
) -> Cube:
    """The largest cube inside the box [region_min_m, region_max_m] whose eight
    corners and test points are all reachable at the test orientation on one IK
    branch within the joint limits (clause 6.8.1: "the largest volume").

    A grid of candidate centres (``grid``³) is searched, each with a bisection on the
    edge; with ``standard_edges`` the edge is the largest of 250/400/630/1000 mm
    (unverified list) that fits.
    """
    lo = np.asarray(region_min_m, dtype=np.float64)
    hi = np.asarray(region_max_m, dtype=np.float64)
    if lo.shape != (3,) or hi.shape != (3,) or np.any(hi <= lo):
        raise InputError("the search region needs min < max on x, y and z "
                         f"(got min {lo.tolist()}, max {hi.tolist()} m)")
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 1:
        raise InputError(f"the cube search needs a grid of at least 1 centre per axis, got "
                         f"{grid!r}")
    axes = [np.linspace(lo[i], hi[i], grid + 2)[1:-1] for i in range(3)]
    centers = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    fit = 2.0 * np.minimum(centers - lo, hi - centers).min(axis=1)  # edge bound by the box
    if standard_edges:
        edges = np.zeros(len(centers))
        for e in sorted(STANDARD_EDGES_M):
            ok = (e <= fit) & _reachable_cubes(model, centers, np.full(len(centers), e), plane,
                                                orientation_abc_rad, fraction)
            edges = np.where(ok, e, edges)
    else:
        small = np.minimum(1e-3, fit)  # the first cube tried: 1 mm, or what the box allows
        lo_e = np.where(_reachable_cubes(model, centers, small, plane, orientation_abc_rad,
                                         fraction), small, 0.0)
        hi_e = fit.copy()
        live = lo_e > 0
        for _ in range(24):
            # a centre whose upper bound is below the best lower bound can no longer be
            # the largest: its bisection stops (each centre's is independent of the
            # others', so the largest cube is the one the full search finds)
            live &= hi_e > lo_e.max()
            mid = 0.5 * (lo_e + hi_e)
            ok = np.zeros(len(centers), dtype=bool)
            if live.any():
                ok[live] = _reachable_cubes(model, centers[live], mid[live], plane,
                                            orientation_abc_rad, fraction)
            lo_e = np.where(ok, mid, lo_e)
            hi_e = np.where(ok | ~live, hi_e, mid)
        edges = lo_e
    best = int(np.argmax(edges))
    if edges[best] <= 0:
        raise UnreachableError(
            f"no cube with reachable corners fits in the region {np.round(lo / MM).tolist()} – "
            f"{np.round(hi / MM).tolist()} mm at orientation "
            f"{np.round(np.asarray(orientation_abc_rad) / DEG, 1).tolist()} deg; widen the "
            "region or change the orientation")
    return Cube(centers[best], float(edges[best]))


def plan_arc(
    model: RobotModel, cube: Cube, *, orientation_abc_rad: ArrayLike = DEFAULT_ORIENTATION_RAD,
    clearance_m: float = 0.05, margin_m: float = 0.05, n_points: int = 7,
    radius_m: float | None = None, height_m: float | None = None, seed_q: ArrayLike | None = None,
) -> TestPlan:
    """The seed paper's improved test points M1–M7 (Sec. 5.4): a 180° horizontal arc
    about the base z axis, centred on the cube's azimuth, above the cube and as high
    and far as the robot reaches with one IK branch at the test orientation.

    Unless given, the height is searched from ``clearance_m`` above the cube's top
    upwards and the radius outwards; the result is pulled back by ``margin_m`` from
    the reachable boundary (both radius and height), so the points sit near — not on —
    the workspace boundary.
    """
    azimuth = float(np.arctan2(cube.center_m[1], cube.center_m[0]))
    top = float(cube.center_m[2] + 0.5 * cube.edge_m + clearance_m)
    R = _orientations(orientation_abc_rad, 1)[0]

    def reachable(radii: FloatArray, heights: FloatArray) -> np.ndarray:
        pts = arc_positions(radii, heights, center_azimuth_rad=azimuth, n_points=n_points)
        valid = branch_solutions(model, pose(R, pts), polish=False)[1]
        ok: np.ndarray = np.any(np.all(valid, axis=1), axis=-1)
        return ok

    reach = float(np.max(np.linalg.norm(model.fk(
        np.random.default_rng(0).uniform(model.q_min, model.q_max, (2000, model.n_joints))
    )[:, :3, 3] - model.base[:3], axis=1)))
    heights = np.array([height_m]) if height_m is not None else \
        np.linspace(top, model.base[2] + reach, 40)
    radii = np.array([radius_m]) if radius_m is not None else np.linspace(0.05, reach, 80)
    H, Rr = np.meshgrid(heights, radii, indexing="ij")
    ok = reachable(Rr.ravel(), H.ravel()).reshape(H.shape)
    if not np.any(ok):
        raise UnreachableError(
            f"no {n_points}-point arc above the cube (top at {top / MM:.0f} mm) is reachable by "
            f"{model.name} at this orientation; lower the cube or change the orientation")
    # "High and far": maximise height + radius among reachable arcs, then back off.
    score = np.where(ok, H + Rr, -np.inf)
    i, j = np.unravel_index(int(np.argmax(score)), score.shape)
    r_best = float(Rr[i, j]) - (margin_m if radius_m is None else 0.0)
    h_best = float(H[i, j]) - (margin_m if height_m is None else 0.0)
    h_best = max(h_best, top) if height_m is None else h_best
    pts = arc_points(r_best, h_best, center_azimuth_rad=azimuth, n_points=n_points)
    settings = {"kind": "arc", "radius_m": r_best, "height_m": h_best,
                "center_azimuth_rad": azimuth, "margin_m": margin_m, "clearance_m": clearance_m,
                "source": "seed paper Sec. 5.4 (180 deg arc, 30 deg steps, high and far)"}
    return plan_points(model, pts, orientation_abc_rad, seed_q=seed_q, settings=settings)


def plan_csv(plan: TestPlan) -> str:
    """The plan as CSV in the measurement schema for command poses (``pose``,
    ``x_mm`` … ``c_deg``), with the joint solution as ``q1_deg`` … ``qn_deg`` (a
    prismatic joint's as ``qi_mm``)."""
    units = plan.joint_units()
    head = ["pose", "x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg",
            *[f"q{i + 1}_{unit}" for i, (unit, _) in enumerate(units)]]
    lines = [",".join(head)]
    v = plan.xyzabc()
    size = np.array([f for _, f in units])
    for k, name in enumerate(plan.names):
        row = [*(v[k, :3] / MM), *(v[k, 3:] / DEG), *(plan.joints[k] / size)]
        lines.append(",".join([name, *(f"{x:.6f}" for x in row)]))
    return "\n".join(lines) + "\n"
