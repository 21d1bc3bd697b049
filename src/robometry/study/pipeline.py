"""The whole study (the main job): sensitivity matrices, combined Monte Carlo,
workspace maps and their patterns, test-point design and the arc validation —
the paper's Secs. 4–5 for any robot, from one validated configuration.

The API is quiet; ``progress(step_name)`` is called before each step so that the
CLI can draw its bar. The same configuration and seed give identical numbers:
every step draws from its own generator spawned from the seed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from robometry.analysis.design import (
    DesignedPoints,
    PointSetComparison,
    beyond_choice,
    compare_point_sets,
    greedy_d_optimal,
    greedy_detectability,
)
from robometry.analysis.montecarlo import (
    ArcValidation,
    MonteCarloResult,
    combined_monte_carlo,
    validate_arc,
)
from robometry.analysis.sensitivity import PAPER_PARAMETERS, SensitivityResult, sensitivity
from robometry.analysis.sobol import SobolResult, sobol_sensitivity
from robometry.analysis.workspace import MapPattern, WorkspaceMap, map_patterns, workspace_map
from robometry.executor import Executor
from robometry.iso9283.geometry import Cube
from robometry.iso9283.plan import TestPlan, plan_arc
from robometry.simulation.errors import ErrorModel
from robometry.spatial import MM
from robometry.stiffness import Payload
from robometry.study.config import StudyConfig
from robometry.study.setup import StudySetup, setup_study, tracker_of

STEPS = ("plan", "sensitivity", "monte carlo", "workspace map", "design", "validation",
         "global sensitivity")
"""The study's steps; each draws from its own generator spawned from the seed in this
order (a step added at the end leaves the others' numbers as they were). They run in
this order but for the workspace map and the choice of the design's points from it,
which run right after the plan."""
PAPER_VALIDATION_LOAD_KG = 4.23
"""Test load of the paper's arc experiment (Sec. 5.4), on a 5 kg robot."""


@dataclass(frozen=True)
class StudyResult:
    """Everything the report shows, in SI units."""

    setup: StudySetup
    arc: TestPlan
    designed: TestPlan
    d_optimal: TestPlan | None
    sensitivity: SensitivityResult
    monte_carlo: MonteCarloResult | None
    workspace: WorkspaceMap
    patterns: list[MapPattern]
    design: DesignedPoints
    d_design: DesignedPoints | None
    comparison: PointSetComparison
    validation: ArcValidation | None
    validation_load_kg: float
    """Test load of the arc-vs-ISO validation [kg] (see :func:`validation_load_kg`)."""
    sobol: SobolResult | None = None
    """Sobol' indices at the test plan (``global_sensitivity.samples``; None: step off)."""


def validation_load_kg(cfg: StudyConfig, payload: Payload) -> float:
    """The validation's test load [kg]: ``study.validation_load_kg`` when set, else the
    study's one test load (``payload``), so that every step runs under the same load."""
    if cfg.study.validation_load_kg is not None:
        return float(cfg.study.validation_load_kg)
    return float(payload.mass_kg)


def study_parameters(errors: ErrorModel) -> tuple[str, ...]:
    """The kinematic parameters a study evaluates: the paper's 24 (θ, d, a, α per joint,
    Table 3 order), then every other parameter the error inputs give a σ for (β of a
    Hayati joint, base.*, tool.*), in the order the error input lists them, so none
    given is left unused."""
    extra = [p for p in errors.kinematic if p not in PAPER_PARAMETERS]
    return (*PAPER_PARAMETERS, *extra)


def run_study(cfg: StudyConfig, progress: Callable[[str], None] | None = None, *,
              executor: Executor | None = None,
              done: Callable[[str, Mapping[str, object]], None] | None = None) -> StudyResult:
    """Run every step of the study configured by ``cfg``; the chunked sweeps (Monte
    Carlo, maps, design, validation, global sensitivity) run on ``executor`` (default:
    serial, or threads by ``ROBOMETRY_THREADS``). The Sobol' step runs only when
    ``global_sensitivity.samples`` > 0. ``done(step, fields)`` is called after each
    step with the :class:`StudyResult` fields it made, by name (for a caller that
    starts on them before the study ends, such as drawing the report's figures)."""
    def step(name: str) -> None:
        if progress is not None:
            progress(name)

    def made(name: str, **fields: object) -> None:
        if done is not None:
            done(name, fields)

    seeds = np.random.SeedSequence(cfg.seed).spawn(len(STEPS))
    rng = {name: np.random.default_rng(s) for name, s in zip(STEPS, seeds, strict=True)}
    s = cfg.sensitivity
    tracker = tracker_of(cfg)
    threshold = s.threshold_mm * MM

    step("plan")
    setup = setup_study(cfg)
    model, plan, errors, load = setup.model, setup.plan, setup.errors, setup.payload
    arc = plan_arc(model, setup.cube) if setup.cube is not None else plan_arc(
        model, _cube_around(plan))

    made("plan", setup=setup, arc=arc)
    # the map before the one-at-a-time tests: its figure, the largest, is drawn while
    # they run (steps need not run in the order of STEPS: each has its own generator)
    step("workspace map")
    params = study_parameters(errors)
    wmap = workspace_map(model, errors, rng["workspace map"], n_configs=cfg.study.map_configs,
                         payload=load, executor=executor, parameters=params)
    patterns = map_patterns(wmap, model)
    made("workspace map", workspace=wmap, patterns=patterns)
    # the design's points come from the map alone (and draw nothing): chosen now, the
    # plan's figure, which shows them, is drawn while the tests below run
    design = greedy_detectability(wmap, cfg.study.design_points, threshold)
    designed = TestPlan(model.name, tuple(f"D{i + 1}" for i in range(len(design.indices))),
                        model.fk(design.q), design.q, "as designed", model.tool.copy(),
                        {"kind": "designed", "criterion": "greedy max-min detectability"})
    d_design = d_optimal = None
    if errors.kinematic:
        d_design = greedy_d_optimal(model, wmap, errors.kinematic, cfg.study.design_points,
                                    threshold, executor=executor)
        d_optimal = TestPlan(model.name, tuple(f"O{i + 1}" for i in range(len(d_design.indices))),
                             model.fk(d_design.q), d_design.q, "as designed", model.tool.copy(),
                             {"kind": "designed", "criterion": "greedy D-optimal"})
    made("design points", designed=designed, d_optimal=d_optimal, design=design,
         d_design=d_design)

    step("sensitivity")
    sens = sensitivity(model, plan.poses, errors, rng["sensitivity"], point_names=plan.names,
                       seed_q=plan.joints, payload=load, n_cycles=s.cycles,
                       repetitions=s.repetitions, tracker=tracker, parameters=params)
    made("sensitivity", sensitivity=sens)

    step("monte carlo")
    mc = None
    if s.combined_robots:
        mc = combined_monte_carlo(model, plan.poses, errors, rng["monte carlo"],
                                  point_names=plan.names, seed_q=plan.joints, payload=load,
                                  n_robots=s.combined_robots, n_cycles=s.cycles,
                                  threshold_m=threshold, executor=executor)
    made("monte carlo", monte_carlo=mc)

    step("design")
    mats = [_accuracy_matrix(sens)]
    others = [arc, designed] + ([] if d_optimal is None else [d_optimal])
    accuracy_only = replace(errors, repeatability=None)

    def accuracy(poses: np.ndarray, names: tuple[str, ...], joints: np.ndarray) -> np.ndarray:
        return _accuracy_matrix(sensitivity(
            model, poses, accuracy_only, rng["design"], point_names=names, seed_q=joints,
            payload=load, n_cycles=s.cycles, tracker=tracker, parameters=params))

    if tracker is None:
        # Noise-free accuracy tests draw nothing and each point's numbers are its own:
        # the sets run as one batch (the numbers of set by set, a third of the loops).
        batch = accuracy(np.concatenate([p.poses for p in others]),
                         tuple(n for p in others for n in p.names),
                         np.concatenate([p.joints for p in others]))
        mats += np.split(batch, np.cumsum([len(p.names) for p in others])[:-1])
    else:
        mats += [accuracy(p.poses, p.names, p.joints) for p in others]
    n = model.n_joints
    all_params = (*sens.parameters, *(f"k{i + 1}" for i in range(n))) if \
        sens.stiffness_positioning_accuracy is not None else sens.parameters
    ordered = sorted(plan.names)
    set_names = (f"test plan {ordered[0]}-{ordered[-1]}", "arc M1-M7",
                 f"max-min detectability D1-D{len(designed.names)}",
                 *(() if d_optimal is None else (f"D-optimal O1-O{len(d_optimal.names)}",)))
    comparison = compare_point_sets(set_names, mats, all_params, threshold,
                                    beyond_choice(wmap, threshold))

    made("design", comparison=comparison)

    step("validation")
    validation = None
    vload_kg = validation_load_kg(cfg, load)
    if errors.kinematic or errors.stiffness_std is not None:
        vload = Payload(vload_kg, load.cg_m)
        validation = validate_arc(model, errors, rng["validation"], iso_poses=plan.poses,
                                  iso_names=plan.names, iso_q=plan.joints, arc_poses=arc.poses,
                                  arc_names=arc.names, arc_q=arc.joints, payload=vload,
                                  n_robots=cfg.study.validation_robots, n_cycles=s.cycles,
                                  executor=executor)
    made("validation", validation=validation, validation_load_kg=vload_kg)
    step("global sensitivity")
    sobol = None
    if cfg.global_sensitivity.samples:
        sobol = sobol_sensitivity(model, plan.poses, errors, rng["global sensitivity"],
                                  point_names=plan.names,
                                  samples=cfg.global_sensitivity.samples, seed_q=plan.joints,
                                  payload=load, n_cycles=s.cycles, tracker=tracker,
                                  executor=executor)
    made("global sensitivity", sobol=sobol)
    return StudyResult(setup, arc, designed, d_optimal, sens, mc, wmap, patterns, design,
                       d_design, comparison, validation, vload_kg, sobol)


def _accuracy_matrix(r: SensitivityResult) -> np.ndarray:
    """AP_P (k, P [+ n]) [m] of one error at a time: kinematic, then stiffness columns."""
    k_mat = r.stiffness_positioning_accuracy
    return r.positioning_accuracy if k_mat is None else \
        np.concatenate([r.positioning_accuracy, k_mat], axis=1)


def _cube_around(plan: TestPlan) -> Cube:
    """A nominal cube enclosing user-given test points (for placing the arc above them)."""
    p = plan.poses[:, :3, 3]
    edge = max(float(np.max(p.max(axis=0) - p.min(axis=0))), 0.05)
    return Cube(0.5 * (p.max(axis=0) + p.min(axis=0)), edge)


def paper_config(robot: str = "abb-irb1410", seed: int = 1) -> StudyConfig:
    """The paper's test setting for any robot: measuring point 120 mm along the flange
    axis, the rated load with its CG 60 mm axial and 30 mm radial (ISO 9283 Annex A
    category of a 5 kg robot, paper Sec. 5), and the paper's error data where the robot
    has them (ABB IRB 1410: Tables 3–5; KUKA KR 240: 10 % stiffness errors). Groups
    without built-in data are made the paper's way on a virtual robot ("simulated"),
    and stiffness errors are left out when the robot has no stiffness model."""
    from robometry.study.config import default_errors

    # the configuration's defaults are this setting (one set for CLI and files alike)
    return StudyConfig(robot=robot, seed=seed, errors=default_errors(robot))
