"""One target per call: the settled fast path of ``ik`` and ``ik_all`` gives what the
whole batch pipeline gives, to the bit, and hands the rest to it."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import pytest

import robometry
from robometry.errors import InputError
from robometry.kinematics import _ik_kernels as _k
from robometry.kinematics import _ik_numeric as _n
from robometry.kinematics import fk
from robometry.kinematics.ik import ik, ik_all
from robometry.robot.model import RobotModel
from test_ik_calibrated import calibrated

ik_module = sys.modules["robometry.kinematics.ik"]  # (the package's ``ik`` is the function)
ROBOTS = ("abb-irb1410", "ur5", "kuka-kr240")


def _targets(model: RobotModel, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random configurations, a third of them near the wrist singularity (q5 ≈ −θ5),
    their poses and seeds near them."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.q_min, model.q_max, size=(60, 6))
    theta5 = model.kinematic_vector()[20]  # theta5 (theta, d, a, alpha, beta per joint)
    q[:20, 4] = -theta5 + rng.normal(0.0, 2e-3, 20)
    q = np.clip(q, model.q_min, model.q_max)
    return fk(model, q), q + rng.normal(0.0, 0.3, q.shape)


def _whole_pipeline(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ik_module, "_one_target", lambda *args, **kwargs: None)


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("model_kind", ["exact", "calibrated"])
def test_one_target_is_the_whole_pipelines(name: str, model_kind: str,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    nominal = robometry.load_robot(name)
    model = nominal if model_kind == "exact" else calibrated(nominal, 4)
    T, seeds = _targets(model, 9)
    settled: list[bool] = []
    real = ik_module._one_target

    def counted(*args: Any, **kwargs: Any) -> Any:
        out = real(*args, **kwargs)
        settled.append(out is not None and out[0] != _n.NONE_SOLVED)
        return out

    monkeypatch.setattr(ik_module, "_one_target", counted)
    fast_q, fast_seeded, fast_all = [], [], []
    fast_front: list[Any] = []
    for k in range(len(T)):
        fast_all.append(ik_all(model, T[k]))
        fast_q.append(ik(model, T[k]))
        fast_seeded.append(ik(model, T[k], seed=seeds[k]))
        try:
            fast_front.append(ik(model, T[k], shoulder="front", wrist="flip", seed=seeds[k]))
        except robometry.errors.UnreachableError as exc:
            fast_front.append(str(exc))
    # settled for most targets; a calibrated model's near the singular wrist are not
    assert sum(settled) >= 0.5 * len(settled)
    assert model_kind == "exact" or sum(settled) < len(settled)
    _whole_pipeline(monkeypatch)
    for k in range(len(T)):
        whole = ik_all(model, T[k])
        np.testing.assert_array_equal(fast_all[k].q, whole.q)
        np.testing.assert_array_equal(fast_all[k].status, whole.status)
        np.testing.assert_array_equal(fast_q[k], ik(model, T[k]))
        np.testing.assert_array_equal(fast_seeded[k], ik(model, T[k], seed=seeds[k]))
        try:
            front: Any = ik(model, T[k], shoulder="front", wrist="flip", seed=seeds[k])
        except robometry.errors.UnreachableError as exc:
            front = str(exc)
        if isinstance(front, str):
            assert fast_front[k] == front
        else:
            np.testing.assert_array_equal(fast_front[k], front)


def test_nearest_branch_sums_as_numpy_does() -> None:
    """The pick's squared distance is NumPy's row sum to the bit: branches whose
    squared differences are permutations of each other (equal in exact arithmetic,
    apart by rounding) are told apart as ``np.argmin`` of ``np.sum`` does."""
    rng = np.random.default_rng(3)
    ok = np.zeros(8, dtype=np.uint8)
    allowed = np.ones(8, dtype=np.bool_)
    agree = 0
    for _ in range(3000):
        ref = rng.normal(0.0, 1.0, 6)
        base = rng.normal(0.0, 1.0, 6)
        q = ref + np.stack([rng.permutation(base) for _ in range(8)])
        want = int(np.argmin(np.sum((q - ref) ** 2, axis=-1)))
        got = _n.settled_pick(q, ok, q, ok, False, allowed, ref, _n.PICK_NEAREST, 0.0, 0.0,
                              0.0)
        assert got == want
        agree += int(len(set(np.sum((q - ref) ** 2, axis=-1))) > 1)
    assert agree > 1000  # the permutations did round differently


def test_unsettled_targets_go_to_the_whole_pipeline() -> None:
    """Two solved branches on one solution, a clipped start, a branch that did not
    converge: each is left to the pipeline."""
    q = np.random.default_rng(1).uniform(-3.0, 3.0, (8, 6))
    code = np.zeros(8, dtype=np.uint8)
    allowed = np.ones(8, dtype=np.bool_)
    args = (np.zeros(6), _n.PICK_FIRST, 0.0, 0.02, 2e-8)
    assert _n.settled_pick(q, code, q, code, True, allowed, *args) == 0
    dup = q.copy()
    dup[5] = dup[2] + np.array([2 * np.pi, 0, 0, 0, 0, -2 * np.pi]) + 1e-9
    assert _n.settled_pick(dup, code, q, code, True, allowed, *args) == _n.UNSETTLED
    clipped = code.copy()
    clipped[3] = _k.CODE_CLIPPED + 2
    assert _n.settled_pick(q, code, q, clipped, True, allowed, *args) == _n.UNSETTLED
    stuck = code.copy()
    stuck[6] = _n.CODE_NOT_CONVERGED
    assert _n.settled_pick(q, stuck, q, code, True, allowed, *args) == _n.UNSETTLED
    none = np.full(8, _k.CODE_LIMIT, dtype=np.uint8)
    far = q.copy()
    far[:, 4] = 1.0  # no start near the singular wrist
    assert _n.settled_pick(far, none, far, code, True, allowed, *args) == _n.NONE_SOLVED
    near = far.copy()
    near[4, 4] = np.pi + 0.01  # |sin q5| < 0.02, refused at a limit
    assert _n.settled_pick(near, none, near, code, True, allowed, *args) == _n.UNSETTLED


def test_one_target_checks_the_thread_count() -> None:
    model = robometry.load_robot("abb-irb1410")
    T = model.fk(np.zeros(6))
    for call in (ik, ik_all):
        with pytest.raises(InputError, match="threads must be a positive integer"):
            call(model, T, threads=0)
