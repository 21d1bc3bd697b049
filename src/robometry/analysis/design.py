"""Test-point design (paper Sec. 5.4 and beyond): which test points reveal the model
errors best.

* the paper's seven-point arc M1–M7 for any robot: :func:`robometry.iso9283.plan.plan_arc`;
* :func:`greedy_detectability` — K test points chosen from candidate configurations
  (a workspace map) to maximise the worst detectability over the parameters: the
  detectability of parameter p by a set S is max_{i∈S} s_ip / threshold, and the
  set is grown greedily by the point that raises the smallest one most;
* :func:`compare_point_sets` — ISO P1–P5, the arc and the designed set side by side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robometry.analysis.workspace import WorkspaceMap
from robometry.errors import InputError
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
    ``parameters`` restricts them). Parameters below the threshold at every candidate
    cannot be revealed by any choice and are left out of the objective (see
    :func:`undetectable_everywhere`) — unless no parameter is detectable anywhere, when
    all of them count."""
    if not 1 <= k <= len(wmap.q):
        raise InputError(f"number of designed points must lie in 1..{len(wmap.q)}, got {k}")
    hopeless = set(undetectable_everywhere(wmap, threshold_m))
    usable = [j for j, p in enumerate(wmap.parameters)
              if np.all(np.isfinite(wmap.sensitivity[:, j])) and
              (parameters is None or p in parameters)]
    if not usable:
        raise InputError("the map holds no parameter with a finite sensitivity: give error "
                         "inputs (errors.kinematic or errors.stiffness)")
    # When nothing is detectable anywhere, still pick the points that come closest.
    cols = [j for j in usable if wmap.parameters[j] not in hopeless] or usable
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
    parameters that are not in ``excluded`` (undetectable anywhere)."""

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
    keep = [j for j, p in enumerate(parameters) if p not in excluded]
    worst = np.nanmin(best[:, keep], axis=1) / threshold_m
    return PointSetComparison(names, parameters, best, detected, worst, excluded)
