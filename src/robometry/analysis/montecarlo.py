"""Combined-error Monte Carlo (beyond the paper): virtual robots drawn with all their
errors at once, each run through the ISO pose test.

Every virtual robot gets kinematic parameters ~ N(nominal, σ) for all parameters
with a known σ, joint stiffnesses ~ N(k, σ_k), per-cycle joint errors
~ N(μ, σ) (repeatability) and, where the configuration gives the load's uncertainty,
its own test load (mass and CG ~ N(nominal, σ)). The controller keeps the nominal
model and compensates with the nominal stiffness and load. The real evaluator turns
each robot's attained poses into AP and RP, so the result is the distribution of each
test characteristic per test point and the probability that a test reports more than
a threshold.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial

import numpy as np

from robometry.analysis.sensitivity import DEFAULT_THRESHOLD_M, Band
from robometry.errors import InputError
from robometry.executor import Executor, Progress, chunk_slices, default_executor
from robometry.iso9283.evaluate import evaluate_pose_arrays
from robometry.kinematics.fk import fk
from robometry.robot.model import RobotModel
from robometry.simulation.errors import ErrorModel
from robometry.simulation.virtual_robot import VirtualRobot
from robometry.spatial import MM, FloatArray, abc_from_rot
from robometry.stiffness import LoadVariants, Payload, deflected_cycles


@dataclass(frozen=True)
class MonteCarloResult:
    """Distributions over ``n_robots`` virtual robots, per test point, SI units.

    ``AP_P`` and ``RP_l`` (n_robots, k) [m] are the raw samples; ``*_band`` their
    mean and 5–95 % band; ``p_exceed_*`` the share of robots whose test result
    exceeds ``threshold_m``.
    """

    points: tuple[str, ...]
    n_robots: int
    AP_P: FloatArray
    RP_l: FloatArray
    AP_band: Band
    RP_band: Band
    p_exceed_AP: FloatArray
    p_exceed_RP: FloatArray
    threshold_m: float


def draw_robots(model: RobotModel, errors: ErrorModel, n_robots: int,
                rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """Kinematic vectors (R, P) and joint stiffnesses (R, n) of ``n_robots`` actual
    robots, every error drawn jointly from its normal distribution."""
    names = model.parameter_names
    sigma = np.zeros(len(names))
    for p, s in errors.kinematic.items():
        sigma[names.index(p)] = s
    V = model.kinematic_vector() + sigma * rng.standard_normal((n_robots, len(names)))
    k_std = np.zeros(model.n_joints) if errors.stiffness_std is None else \
        np.nan_to_num(errors.stiffness_std)
    K = model.stiffness + k_std * rng.standard_normal((n_robots, model.n_joints))
    if np.any(K[np.isfinite(K)] <= 0):
        raise InputError("a drawn joint stiffness is not positive: the stiffness standard "
                         "deviations are too large for a normal model; reduce them")
    return V, K


def draw_loads(errors: ErrorModel, payload: Payload | None, n_robots: int,
               rng: np.random.Generator) -> LoadVariants | None:
    """A test load per robot ~ N(``payload``, ``errors.load``) — mass (R,) [kg], CG
    (R, 3) [m] — or None (drawing nothing) when the load is known exactly."""
    if errors.load is None:
        return None
    p = payload or Payload(0.0)
    mass = p.mass_kg + errors.load.mass_std_kg * rng.standard_normal(n_robots)
    cg = p.cg_m + errors.load.cg_std_m * rng.standard_normal((n_robots, 3))
    if np.any(mass < 0):
        raise InputError("a drawn load mass is negative: load.mass_std_kg is too large for a "
                         "normal model; reduce it")
    return LoadVariants(mass, cg)


def attained_variants(model: RobotModel, q_cmd: FloatArray, V: FloatArray, K: FloatArray,
                      joint_errors: FloatArray | None, payload: Payload | None,
                      n_cycles: int, loads: LoadVariants | None = None) -> FloatArray:
    """Attained poses (R, k, n_cycles, 4, 4) [m] of R actual robots — kinematic vectors
    ``V`` (R, P), joint stiffnesses ``K`` (R, n) — sent the joint commands ``q_cmd``
    (k, n) [rad] of the nominal controller, with per-cycle joint errors ``joint_errors``
    (R, k, n_cycles, n) [rad] or None, deflecting under gravity and ``payload`` (or each
    robot's own load ``loads``). The cycles' equilibria come from one gravity
    evaluation each (:func:`robometry.stiffness.deflected_cycles`)."""
    shape = (len(V), len(q_cmd), n_cycles, model.n_joints)
    q = np.broadcast_to(q_cmd[None, :, None, :], shape)
    if joint_errors is not None:
        q = q + joint_errors
    if np.any(np.isfinite(model.stiffness)):
        q = deflected_cycles(model, q, payload, stiffness_nm_per_rad=K, kinematic_vectors=V,
                             loads=loads)
    T: FloatArray = fk(model, q, kinematic_vectors=V)
    return T


def _mc_chunk(model: RobotModel, q_cmd: FloatArray, T_command: FloatArray,
              payload: Payload | None, n_cycles: int,
              robots: tuple[FloatArray, FloatArray, FloatArray | None, LoadVariants | None]
              ) -> tuple[FloatArray, FloatArray]:
    """AP_P and RP_l (R, k) [m] of one chunk of robots (V, K, per-cycle joint errors,
    loads)."""
    V, K, eps, loads = robots
    T = attained_variants(model, q_cmd, V, K, eps, payload, n_cycles, loads)
    batch = evaluate_pose_arrays(T[..., :3, 3], T_command[:, :3, 3],
                                 abc_from_rot(T[..., :3, :3]), abc_from_rot(T_command[:, :3, :3]))
    return batch.accuracy.AP_P, batch.repeatability.RP_l


def combined_monte_carlo(
    model: RobotModel, T_command: FloatArray, errors: ErrorModel, rng: np.random.Generator, *,
    point_names: tuple[str, ...], seed_q: FloatArray | None = None,
    payload: Payload | None = None, n_robots: int = 1000, n_cycles: int = 30,
    threshold_m: float = DEFAULT_THRESHOLD_M, chunk: int = 500,
    robots: tuple[FloatArray, FloatArray] | None = None, loads: LoadVariants | None = None,
    executor: Executor | None = None, progress: Progress | None = None,
) -> MonteCarloResult:
    """AP_P and RP_l of the ISO pose test at the command poses (k, 4, 4) over
    ``n_robots`` virtual robots carrying all errors of ``errors`` at once.

    ``robots`` gives already drawn robots (kinematic vectors, stiffnesses) from
    :func:`draw_robots`, and ``loads`` their loads from :func:`draw_loads`, so that
    several plans can be tested on the same robots; otherwise both are drawn here (a
    load per robot only where ``errors.load`` is set).
    Robots are simulated ``chunk`` at a time on ``executor`` (default:
    :func:`~robometry.executor.default_executor`), each chunk in one batched kernel
    call per step. The chunks' per-cycle joint errors are
    drawn here, in chunk order from ``rng``, so any executor gives the same numbers.
    """
    k = len(point_names)
    q_cmd = VirtualRobot(model, model, payload).joint_commands(T_command, seed_q)
    if robots is None:
        V, K = draw_robots(model, errors, n_robots, rng)
        loads = draw_loads(errors, payload, n_robots, rng)
    else:
        V, K = robots
    n_robots = len(V)
    slices = chunk_slices(n_robots, chunk)
    rep = errors.repeatability

    def payloads() -> Iterator[tuple[FloatArray, FloatArray, FloatArray | None,
                                     LoadVariants | None]]:
        for sl in slices:
            eps = None if rep is None else rep.sample(rng, (sl.stop - sl.start, k, n_cycles))
            yield V[sl], K[sl], eps, None if loads is None else LoadVariants(
                loads.mass_kg[sl], loads.cg_m[sl])

    parts = (executor or default_executor()).map(
        partial(_mc_chunk, model, q_cmd, T_command, payload, n_cycles), payloads(),
        [sl.stop - sl.start for sl in slices], progress)
    ap = np.concatenate([a for a, _ in parts]) if parts else np.empty((0, k))
    rp = np.concatenate([r for _, r in parts]) if parts else np.empty((0, k))
    return MonteCarloResult(point_names, n_robots, ap, rp, Band.of(ap), Band.of(rp),
                            np.mean(ap > threshold_m, axis=0), np.mean(rp > threshold_m, axis=0),
                            threshold_m)


def monte_carlo_json(r: MonteCarloResult) -> dict[str, object]:
    """Per test point: mean and 5–95 % band of AP_P and RP_l [mm] and the probability
    that each exceeds the threshold."""
    def band(b: Band, i: int) -> dict[str, float]:
        return {"mean": float(b.mean[i] / MM), "p5": float(b.p5[i] / MM),
                "p95": float(b.p95[i] / MM)}

    return {
        "n_robots": r.n_robots, "threshold_mm": r.threshold_m / MM,
        "points": {p: {"AP_P": band(r.AP_band, i), "RP_l": band(r.RP_band, i),
                       "p_exceed_AP_P": float(r.p_exceed_AP[i]),
                       "p_exceed_RP_l": float(r.p_exceed_RP[i])}
                   for i, p in enumerate(r.points)},
    }


@dataclass(frozen=True)
class ArcValidation:
    """The paper's Tables 15–16 on simulated robots: AP_P of the ISO points and of the
    arc points on the same drawn robots, and the increase of the mean AP_P [%]."""

    iso: MonteCarloResult
    arc: MonteCarloResult
    increase_percent: FloatArray  # (n_robots,)


def validate_arc(
    model: RobotModel, errors: ErrorModel, rng: np.random.Generator, *,
    iso_poses: FloatArray, iso_names: tuple[str, ...], iso_q: FloatArray,
    arc_poses: FloatArray, arc_names: tuple[str, ...], arc_q: FloatArray,
    payload: Payload | None, n_robots: int = 200, n_cycles: int = 30,
    executor: Executor | None = None,
) -> ArcValidation:
    """Run the ISO test and the arc test on the same ``n_robots`` drawn robots (paper
    Sec. 5.4 used one real robot with a 4.23 kg load and 30 cycles), chunked on
    ``executor`` (default:
    :func:`~robometry.executor.default_executor`)."""
    robots = draw_robots(model, errors, n_robots, rng)
    loads = draw_loads(errors, payload, n_robots, rng)
    iso = combined_monte_carlo(model, iso_poses, errors, rng, point_names=iso_names,
                               seed_q=iso_q, payload=payload, n_cycles=n_cycles, robots=robots,
                               loads=loads, executor=executor)
    arc = combined_monte_carlo(model, arc_poses, errors, rng, point_names=arc_names,
                               seed_q=arc_q, payload=payload, n_cycles=n_cycles, robots=robots,
                               loads=loads, executor=executor)
    increase = 100.0 * (arc.AP_P.mean(axis=1) / iso.AP_P.mean(axis=1) - 1.0)
    return ArcValidation(iso, arc, increase)
