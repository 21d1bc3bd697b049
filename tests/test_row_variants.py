"""One-row variants' positions against the full chain of each variant."""

from __future__ import annotations

import numpy as np
import pytest

import robometry
from robometry.kinematics.fk import fk
from robometry.kinematics.row_variants import differing_row, variant_chain, variant_positions


@pytest.mark.parametrize("name", ["abb-irb1410", "ur5", "kuka-kr240", "fanuc-r2000ic-165f"])
def test_every_single_parameter_variant_matches_its_own_chain(name: str) -> None:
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
