"""Test-point design: max-min detectability and D-optimality over a workspace map."""

from __future__ import annotations

import numpy as np
import pytest

import robometry
from robometry.analysis.design import (
    beyond_choice,
    compare_point_sets,
    greedy_d_optimal,
    greedy_detectability,
)
from robometry.analysis.workspace import WorkspaceMap, workspace_map
from robometry.kinematics.jacobian import identification_jacobian
from robometry.robot.model import RobotModel
from robometry.simulation.errors import load_errors

THRESHOLD = 0.02e-3


@pytest.fixture(scope="module")
def abb() -> RobotModel:
    return robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0, 0.12, 0, 0, 0]))


@pytest.fixture(scope="module")
def wmap(abb: RobotModel) -> WorkspaceMap:
    return workspace_map(abb, load_errors("paper", abb), np.random.default_rng(4), n_configs=400)


def _logdet(model: RobotModel, q: np.ndarray, sigma: dict[str, float]) -> float:
    names = [p for p in model.parameter_names if p in sigma]
    cols = [model.parameter_names.index(p) for p in names]
    J = identification_jacobian(model, q)[:, :3, cols] * np.array([sigma[p] for p in names])
    M = np.einsum("nip,niq->pq", J, J)
    return float(np.linalg.slogdet(M + 1e-18 * np.eye(len(names)))[1])


def test_max_min_design_never_lowers_its_worst_ratio(wmap: WorkspaceMap) -> None:
    d = greedy_detectability(wmap, 6, THRESHOLD)
    assert len(set(d.indices)) == 6
    assert np.all(np.diff(d.worst_ratio) >= 0)
    # the first point is the best single candidate for the worst ratio
    hopeless = set(beyond_choice(wmap, THRESHOLD))
    cols = [j for j, p in enumerate(wmap.parameters)
            if np.all(np.isfinite(wmap.sensitivity[:, j])) and p not in hopeless]
    assert d.worst_ratio[0] == pytest.approx(wmap.sensitivity[:, cols].min(axis=1).max()
                                             / THRESHOLD)


def test_d_optimal_design_beats_random_sets(abb: RobotModel, wmap: WorkspaceMap) -> None:
    sigma = load_errors("paper", abb).kinematic
    d = greedy_d_optimal(abb, wmap, sigma, 8, THRESHOLD)
    assert len(set(d.indices)) == 8
    chosen = _logdet(abb, d.q, sigma)
    rng = np.random.default_rng(0)
    random_sets = [_logdet(abb, wmap.q[rng.choice(len(wmap.q), 8, replace=False)], sigma)
                   for _ in range(20)]
    assert chosen > max(random_sets)


def test_comparison_counts_detected_parameters() -> None:
    s1 = np.array([[0.03e-3, 0.01e-3, np.nan]])
    s2 = np.array([[0.01e-3, 0.05e-3, np.nan], [0.04e-3, 0.0, np.nan]])
    c = compare_point_sets(("a", "b"), [s1, s2], ("p", "q", "r"), THRESHOLD)
    np.testing.assert_array_equal(c.detected, [1, 2])
    np.testing.assert_allclose(c.worst_ratio, [0.5, 2.0])


def test_uniform_and_undetectable_parameters_are_beyond_choice(wmap: WorkspaceMap) -> None:
    out = set(beyond_choice(wmap, THRESHOLD))
    assert {"d2", "a3", "d1"} <= out  # uniform (d, a) and undetectable (d1: 0.006 mm)
    assert "theta1" not in out and "k2" not in out  # these depend on the point
