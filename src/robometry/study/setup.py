"""Resolve a validated configuration into the objects a study runs on: the robot
with its measuring point, the test plan, the test load and the error inputs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robometry.errors import InputError
from robometry.iso9283.geometry import Cube
from robometry.iso9283.plan import (
    DEFAULT_ORIENTATION_RAD,
    TestPlan,
    default_region,
    find_cube,
    plan_iso,
    plan_points,
)
from robometry.robot import load_robot
from robometry.robot.model import RobotModel
from robometry.simulation.errors import ErrorModel, load_errors
from robometry.spatial import DEG, MM
from robometry.stiffness import Payload
from robometry.study.config import StudyConfig


@dataclass(frozen=True)
class StudySetup:
    """Everything a sensitivity study needs, in SI units."""

    config: StudyConfig
    model: RobotModel
    plan: TestPlan
    cube: Cube | None
    payload: Payload
    errors: ErrorModel


def _plan(cfg: StudyConfig, model: RobotModel) -> tuple[TestPlan, Cube | None]:
    p = cfg.plan
    abc = DEFAULT_ORIENTATION_RAD if p.orientation_deg is None else \
        np.array(p.orientation_deg) * DEG
    if p.joints_deg is not None:
        names = tuple(p.joints_deg)
        q = np.array([p.joints_deg[n] for n in names], dtype=np.float64) * DEG
        if q.ndim != 2 or q.shape[1] != model.n_joints:
            raise InputError(f"plan.joints_deg: every point needs {model.n_joints} joint angles")
        outside = [n for n, ok in zip(names, model.within_limits(q), strict=True) if not ok]
        if outside:
            raise InputError(f"plan.joints_deg: {', '.join(outside)} outside the joint limits "
                             f"of {model.name}")
        plan = TestPlan(model.name, names, model.fk(q), q, "as given", model.tool.copy(),
                        {"kind": "joints"})
        return plan, None
    if p.points_mm is not None:
        pts = {n: np.array(v) * MM for n, v in p.points_mm.items()}
        return plan_points(model, pts, abc, settings={"kind": "points"}), None
    if p.cube_center_mm is not None and p.cube_edge_mm is not None:
        cube = Cube(np.array(p.cube_center_mm) * MM, p.cube_edge_mm * MM)
    else:
        lo, hi = default_region(model) if p.auto_region_mm is None else (
            np.array(p.auto_region_mm[:3]) * MM, np.array(p.auto_region_mm[3:]) * MM)
        cube = find_cube(model, lo, hi, plane=p.plane, orientation_abc_rad=abc,
                         fraction=p.fraction, standard_edges=p.standard_edges)
    return plan_iso(model, cube, plane=p.plane, orientation_abc_rad=abc,
                    fraction=p.fraction), cube


def _errors(cfg: StudyConfig, model: RobotModel) -> ErrorModel:
    """Each group of error inputs from its own source ("paper", "none" or a file)."""
    e = cfg.errors
    picked: dict[str, ErrorModel | None] = {
        group: None if source == "none" else load_errors(source, model)
        for group, source in (("kinematic", e.kinematic), ("repeatability", e.repeatability),
                              ("stiffness", e.stiffness))
    }
    kin, rep, stf = picked["kinematic"], picked["repeatability"], picked["stiffness"]
    sources = {g: m.sources.get(g, str(getattr(e, g))) for g, m in picked.items() if m}
    return ErrorModel(
        model.name,
        kinematic={} if kin is None else kin.kinematic,
        repeatability=None if rep is None else rep.repeatability,
        stiffness_std=None if stf is None else stf.stiffness_std,
        sources=sources,
    )


def setup_study(cfg: StudyConfig) -> StudySetup:
    """The robot (with the configured measuring point), plan, load and errors."""
    model = load_robot(cfg.robot)
    model = model.with_tool(np.r_[np.array(cfg.plan.tool_offset_mm) * MM, model.tool[3:]])
    plan, cube = _plan(cfg, model)
    mass = model.rated_load_kg if cfg.load.mass_kg is None else cfg.load.mass_kg
    payload = Payload(mass, np.array(cfg.load.cg_offset_mm) * MM)
    return StudySetup(cfg, model, plan, cube, payload, _errors(cfg, model))
