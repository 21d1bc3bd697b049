"""One-row variants' positions against the full chain of each variant."""

from __future__ import annotations

import numpy as np
import pytest

import robometry
from robometry.kinematics import row_variants
from robometry.kinematics.fk import fk
from robometry.kinematics.row_variants import differing_row, variant_chain, variant_positions


@pytest.fixture(params=["fused", "batched FK"])
def route(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Either route of :func:`variant_positions`: the fused kernel (from any size on) or
    the batched FK (up to any size)."""
    monkeypatch.setattr(row_variants, "FUSED_MIN", 0 if request.param == "fused" else 1 << 62)
    return str(request.param)


@pytest.mark.parametrize("name", ["abb-irb1410", "ur5", "kuka-kr240", "fanuc-r2000ic-165f"])
def test_every_single_parameter_variant_matches_its_own_chain(name: str, route: str) -> None:
    model = robometry.load_robot(name).with_tool(np.array([0.03, -0.01, 0.12, 0.1, 0.2, 0.3]))
    n_params = len(model.kinematic_vector())
    V = np.repeat(model.kinematic_vector()[None], n_params + 2, axis=0)
    V[np.arange(n_params), np.arange(n_params)] += 1e-3
    V[n_params, [0, n_params - 1]] += 1e-3  # a joint row and the tool: the full chain
    q = np.random.default_rng(3).uniform(model.q_min, model.q_max, size=(2, 70, model.n_joints))
    got = variant_positions(model, q, V)
    want = fk(model, np.broadcast_to(q, (len(V), *q.shape)), kinematic_vectors=V,
              positions=True)
    assert got.shape == (len(V), 2, 70, 3)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    # prepared once, the same variants give the same positions to the bit
    np.testing.assert_array_equal(variant_positions(model, q, variant_chain(model, V)), got)
    which = differing_row(model, V)
    assert which[n_params] == -2 and which[n_params + 1] == model.n_joints + 1
    assert set(which[:n_params]) <= set(range(-1, model.n_joints + 1))


def test_the_route_follows_the_size(monkeypatch: pytest.MonkeyPatch) -> None:
    model = robometry.load_robot("abb-irb1410")
    V = np.repeat(model.kinematic_vector()[None], 4, axis=0)
    V[np.arange(4), np.arange(4)] += 1e-3
    q = np.random.default_rng(5).uniform(model.q_min, model.q_max, size=(25, 6))
    calls: list[int] = []
    fused = row_variants._positions

    def counted(*args: object) -> None:
        calls.append(len(args[0]))  # type: ignore[arg-type]
        fused(*args)

    monkeypatch.setattr(row_variants, "_positions", counted)
    monkeypatch.setattr(row_variants, "FUSED_MIN", 100)
    small = variant_positions(model, q[:24], V)  # 4 × 24 < 100: batched FK
    assert calls == []
    large = variant_positions(model, q, V)  # 4 × 25 = 100: the fused kernel
    assert calls == [25]
    np.testing.assert_allclose(large[:, :24], small, rtol=0, atol=1e-14)
