"""Test-point design (paper Sec. 5.4 and beyond): which test points reveal the model
errors best.

* the paper's seven-point arc M1–M7 for any robot: :func:`robometry.iso9283.plan.plan_arc`;
* :func:`greedy_detectability` — K test points chosen from candidate configurations
  (a workspace map) to maximise the worst detectability over the parameters: the
  detectability of parameter p by a set S is max_{i∈S} s_ip / threshold, and the
  set is grown greedily by the point that raises the smallest one most;
* :func:`greedy_d_optimal` — K points maximising the determinant of the
  identification information matrix (D-optimality, the calibration view);
* :func:`compare_point_sets` — ISO P1–P5, the arc and the designed set side by side.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from robometry.analysis.workspace import WorkspaceMap
from robometry.errors import InputError
from robometry.executor import Executor, chunk_slices, default_executor
from robometry.kinematics.jacobian import identification_jacobian
from robometry.robot.model import RobotModel
from robometry.spatial import FloatArray


@dataclass(frozen=True)
class DesignedPoints:
    """Indices into the candidate map, the chosen configurations (K, n) [rad] and
    positions (K, 3) [m], and the worst detectability ratio after each addition."""

    indices: tuple[int, ...]
    q: FloatArray
    positions: FloatArray
    worst_ratio: FloatArray


def greedy_detectability(wmap: WorkspaceMap, k: int, threshold_m: float,
                         parameters: tuple[str, ...] | None = None) -> DesignedPoints:
    """Choose ``k`` candidate configurations that maximise, greedily, the smallest
    detectability ratio max_i s_ip / threshold over the parameters (those with a map;
    ``parameters`` restricts them). Parameters that no choice can help — below the
    threshold everywhere, or the same everywhere — are left out of the objective (see
    :func:`beyond_choice`), unless that leaves none, when all of them count."""
    if not 1 <= k <= len(wmap.q):
        raise InputError(f"number of designed points must lie in 1..{len(wmap.q)}, got {k}")
    cols = _objective_columns(wmap, threshold_m, parameters)
    S = wmap.sensitivity[:, cols] / threshold_m  # (N, P)
    best = np.zeros(len(cols))
    chosen: list[int] = []
    worst = []
    for _ in range(k):
        # worst ratio of each candidate set S ∪ {i}; ties broken by the mean ratio
        new = np.maximum(S, best)
        score = new.min(axis=1) + 1e-9 * new.mean(axis=1)
        score[chosen] = -np.inf
        i = int(np.argmax(score))
        chosen.append(i)
        best = np.maximum(best, S[i])
        worst.append(best.min())
    idx = tuple(chosen)
    return DesignedPoints(idx, wmap.q[list(idx)], wmap.positions[list(idx)], np.array(worst))


UNIFORM_CV = 0.05
"""Coefficient of variation below which a map counts as uniform (as in
:func:`robometry.analysis.workspace.map_patterns`)."""


def beyond_choice(wmap: WorkspaceMap, threshold_m: float) -> tuple[str, ...]:
    """Parameters no choice of test points can help: undetectable at every
    configuration, or (nearly) the same everywhere (coefficient of variation below
    :data:`UNIFORM_CV`, like a d or a error, which moves every point alike)."""
    s = wmap.sensitivity
    out = list(undetectable_everywhere(wmap, threshold_m))
    for j, p in enumerate(wmap.parameters):
        col = s[:, j]
        if p not in out and np.all(np.isfinite(col)) and np.mean(col) > 0 and \
                np.std(col) < UNIFORM_CV * np.mean(col):
            out.append(p)
    return tuple(out)


def _objective_columns(wmap: WorkspaceMap, threshold_m: float,
                       parameters: tuple[str, ...] | None = None) -> list[int]:
    """Map columns a design is judged on: finite ones (and in ``parameters``), less those
    :func:`beyond_choice` — unless that leaves none, then all finite ones."""
    hopeless = set(beyond_choice(wmap, threshold_m))
    usable = [j for j, p in enumerate(wmap.parameters)
              if np.all(np.isfinite(wmap.sensitivity[:, j])) and
              (parameters is None or p in parameters)]
    if not usable:
        raise InputError("the map holds no parameter with a finite sensitivity: give error "
                         "inputs (errors.kinematic or errors.stiffness)")
    return [j for j in usable if wmap.parameters[j] not in hopeless] or usable


def _worst_ratios(wmap: WorkspaceMap, indices: list[int], threshold_m: float) -> FloatArray:
    """Worst detectability ratio of the first 1, 2, … chosen points."""
    cols = _objective_columns(wmap, threshold_m)
    best = np.maximum.accumulate(wmap.sensitivity[np.ix_(indices, cols)], axis=0)
    ratios: FloatArray = best.min(axis=1) / threshold_m
    return ratios


def undetectable_everywhere(wmap: WorkspaceMap, threshold_m: float) -> tuple[str, ...]:
    """Parameters whose AP_P sensitivity stays below the threshold at every
    configuration of the map (no test point can reveal them)."""
    s = wmap.sensitivity
    finite = np.all(np.isfinite(s), axis=0)
    return tuple(p for j, p in enumerate(wmap.parameters)
                 if finite[j] and np.max(s[:, j]) < threshold_m)


@dataclass(frozen=True)
class PointSetComparison:
    """Per point set: the best sensitivity of each parameter over its points [m], how
    many parameters it detects (≥ threshold at some point) and its worst ratio over the
    parameters that are not in ``excluded`` (those beyond the choice of points)."""

    names: tuple[str, ...]
    parameters: tuple[str, ...]
    best_sensitivity: FloatArray  # (sets, P)
    detected: FloatArray  # (sets,)
    worst_ratio: FloatArray  # (sets,)
    excluded: tuple[str, ...]


def compare_point_sets(names: tuple[str, ...], sensitivities: list[FloatArray],
                       parameters: tuple[str, ...], threshold_m: float,
                       excluded: tuple[str, ...] = ()) -> PointSetComparison:
    """Compare point sets from their (points × parameters) AP_P sensitivity matrices;
    NaN (structural zero) entries are ignored, ``excluded`` parameters left out of the
    worst ratio."""
    best = np.stack([np.nanmax(np.where(np.isfinite(s), s, -np.inf), axis=0)
                     for s in sensitivities])
    best = np.where(np.isfinite(best), best, np.nan)
    finite = np.isfinite(best)
    detected = np.sum(np.where(finite, best >= threshold_m, False), axis=1).astype(float)
    # As in the designs' objective: the parameters within the choice of points, unless
    # none of them was evaluated, then every evaluated one; undefined (NaN) when none was.
    evaluated = [j for j in range(len(parameters)) if np.any(finite[:, j])]
    keep = [j for j in evaluated if parameters[j] not in excluded] or evaluated
    worst = np.full(len(names), np.nan)
    if keep:
        kept = best[:, keep]
        worst = np.where(np.any(np.isfinite(kept), axis=1),
                         np.min(np.where(np.isfinite(kept), kept, np.inf), axis=1), np.nan) \
            / threshold_m
    return PointSetComparison(names, parameters, best, detected, worst, excluded)


def _position_jacobian(model: RobotModel, cols: list[int], scale: FloatArray, q: FloatArray
                       ) -> FloatArray:
    """Position rows of the identification Jacobian (C, 3, P) [m] at q (C, n), each
    parameter column ``cols`` scaled by its standard deviation ``scale``."""
    J: FloatArray = identification_jacobian(model, q)[:, :3, cols] * scale
    return J


def greedy_d_optimal(model: RobotModel, wmap: WorkspaceMap, sigma: dict[str, float], k: int,
                     threshold_m: float, ridge: float = 1e-6, *, chunk: int = 20_000,
                     executor: Executor | None = None) -> DesignedPoints:
    """Choose ``k`` candidate configurations of the map, greedily, to maximise the
    determinant of the information matrix M = Σ_i J_iᵀ J_i of the measured positions,
    J_i the identification Jacobian's position rows with each parameter column scaled
    by its standard deviation ``sigma`` (SI, by name): the D-optimal criterion of
    calibration design (the volume of the parameters' confidence ellipsoid shrinks
    fastest). Each step adds the candidate with the largest det(I₃ + J_i M⁻¹ J_iᵀ)
    (matrix determinant lemma); ``ridge`` keeps M invertible while it is rank deficient
    (redundant parameters). ``worst_ratio`` is filled from the map as in
    :func:`greedy_detectability`, so that both designs compare on the same scale.
    The candidates' Jacobians are computed ``chunk`` at a time on ``executor`` (default:
    serial); the greedy steps, each depending on the last, run here."""
    if not 1 <= k <= len(wmap.q):
        raise InputError(f"number of designed points must lie in 1..{len(wmap.q)}, got {k}")
    names = [p for p in model.parameter_names if np.isfinite(sigma.get(p, np.nan))]
    if not names:
        raise InputError("D-optimal design needs kinematic error inputs (errors.kinematic)")
    cols = [model.parameter_names.index(p) for p in names]
    scale = np.array([sigma[p] for p in names])
    slices = chunk_slices(len(wmap.q), chunk)
    J = np.concatenate((executor or default_executor()).map(
        partial(_position_jacobian, model, cols, scale), (wmap.q[sl] for sl in slices),
        [sl.stop - sl.start for sl in slices]))  # (N, 3, P) [m]
    J /= np.sqrt(np.mean(np.sum(J * J, axis=(1, 2))))  # unit mean size: ridge is relative
    P = len(names)
    M = ridge * np.eye(P)
    chosen: list[int] = []
    for _ in range(k):
        Minv = np.linalg.inv(M)
        S = np.eye(3) + np.einsum("nip,pq,njq->nij", J, Minv, J, optimize=True)
        gain = np.linalg.slogdet(S)[1]
        gain[chosen] = -np.inf
        i = int(np.argmax(gain))
        chosen.append(i)
        M = M + J[i].T @ J[i]
    return DesignedPoints(tuple(chosen), wmap.q[chosen], wmap.positions[chosen],
                          _worst_ratios(wmap, chosen, threshold_m))
