"""The workspace map (paper Sec. 5.3) against a direct evaluation of each error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import robometry
from robometry.analysis.sensitivity import PAPER_PARAMETERS, joint_parallel_to_gravity
from robometry.analysis.workspace import WorkspaceMap, map_patterns, workspace_map
from robometry.kinematics.fk import fk
from robometry.kinematics.row_variants import variant_positions
from robometry.simulation.errors import load_errors
from robometry.stiffness import Payload, compensated_command, compliance, deflected, gravity_torques


def test_map_entries_are_the_ap_of_each_error_applied_alone() -> None:
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.03, 0.0, 0.12, 0, 0, 0]))
    errors = load_errors("paper", abb)
    load = Payload(5.0, np.array([0.03, 0.0, 0.06]))
    wmap = workspace_map(abb, errors, np.random.default_rng(5), n_configs=40, payload=load,
                         chunk=16)
    q = wmap.q
    p_cmd = abb.fk(abb.to_controller(q))[:, :3, 3]
    np.testing.assert_allclose(wmap.positions, p_cmd, rtol=0, atol=1e-15)
    n_checked = 0
    for j, name in enumerate(wmap.parameters):
        column = wmap.sensitivity[:, j]
        if name.startswith("k") and name[1:].isdigit():
            i = int(name[1:]) - 1
            if np.isnan(column).all():
                continue
            stiffness = abb.stiffness.copy()
            stiffness[i] += errors.stiffness_std[i]
            # the controller compensates with the nominal stiffness; the robot settles
            # by the reference fixed point from the command (four steps)
            q_cmd = compensated_command(abb, q, load)
            q_att = deflected(abb.with_stiffness(stiffness), q_cmd, load)
            p = abb.fk(abb.to_controller(q_att))[:, :3, 3]
        else:
            if name not in errors.kinematic:
                assert np.isnan(column).all()
                continue
            value = abb.kinematic_vector()[abb.parameter_names.index(name)]
            variant = abb.with_parameters(**{name: value + errors.kinematic[name]})
            p = variant.fk(variant.to_controller(q))[:, :3, 3]
        np.testing.assert_allclose(column, np.linalg.norm(p - p_cmd, axis=1), rtol=0,
                                   atol=1e-12, err_msg=name)
        n_checked += 1
    assert n_checked >= 28


def test_map_keeps_the_numbers_of_the_variant_by_variant_evaluation() -> None:
    """The map's fast path (prepared variants, the model's cached constants for the
    stiffness variants, distances written into the columns) against the evaluation it
    replaced, one variant array at a time through the public functions: the same
    numbers (to the bit on one machine; 1e-12 relative allows another CPU's SIMD sums)."""
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0, 0, 0.12, 0, 0, 0]))
    errors = load_errors("paper", abb)
    load = Payload(5.0, np.array([0.03, 0.0, 0.06]))
    wmap = workspace_map(abb, errors, np.random.default_rng(7), n_configs=300, payload=load,
                         chunk=128)
    q = wmap.q
    p_cmd = fk(abb, q, positions=True)
    want = np.full((len(q), len(PAPER_PARAMETERS) + abb.n_joints), np.nan)
    kin = [j for j, name in enumerate(PAPER_PARAMETERS) if name in errors.kinematic]
    V = np.repeat(abb.kinematic_vector()[None], len(kin), axis=0)
    for row, j in enumerate(kin):
        V[row, abb.parameter_names.index(PAPER_PARAMETERS[j])] += errors.kinematic[
            PAPER_PARAMETERS[j]]
    d = variant_positions(abb, q, V) - p_cmd
    want[:, kin] = np.sqrt(np.einsum("...i,...i->...", d, d)).T
    stiff = [i for i in range(abb.n_joints) if np.isfinite(abb.stiffness[i])
             and np.isfinite(errors.stiffness_std[i]) and not joint_parallel_to_gravity(abb)[i]]
    K = np.repeat(abb.stiffness[None], len(stiff), axis=0)
    K[np.arange(len(stiff)), stiff] += errors.stiffness_std[stiff]
    VK = np.repeat(abb.kinematic_vector()[None], len(stiff), axis=0)
    tau = gravity_torques(abb, q, load)
    q_cmd = q - compliance(abb.stiffness) * tau
    q_att = deflected(abb, np.broadcast_to(q_cmd, (len(stiff), *q.shape)), load,
                      stiffness_nm_per_rad=K, kinematic_vectors=VK,
                      q_start=q_cmd + compliance(K)[:, None, :] * tau, iterations=2)
    d = fk(abb, q_att, kinematic_vectors=VK, positions=True) - p_cmd
    want[:, [len(PAPER_PARAMETERS) + i for i in stiff]] = np.sqrt(
        np.einsum("...i,...i->...", d, d)).T
    np.testing.assert_array_equal(np.isnan(wmap.sensitivity), np.isnan(want))
    np.testing.assert_allclose(wmap.sensitivity, want, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(wmap.positions, p_cmd)


def test_map_without_kinematic_or_stiffness_errors_leaves_those_columns_nan() -> None:
    abb = robometry.load_robot("abb-irb1410")
    errors = load_errors("paper", abb)
    # without kinematic errors the kinematic columns are NaN; without stiffness errors the
    # stiffness columns are
    for partial_errors, nan_in_stiffness in ((dataclasses.replace(errors, kinematic={}), False),
                                             (dataclasses.replace(errors, stiffness_std=None),
                                              True)):
        wmap = workspace_map(abb, partial_errors, np.random.default_rng(1), n_configs=5)
        for j, name in enumerate(wmap.parameters):
            if (name.startswith("k") and name[1:].isdigit()) == nan_in_stiffness:
                assert np.isnan(wmap.sensitivity[:, j]).all(), name
        assert np.isfinite(wmap.sensitivity).any()


def test_patterns_of_a_parameter_without_effect_and_of_ties() -> None:
    """A map zero to rounding is "no effect", not a pattern of its noise; ranks of tied
    values are shared, so the correlations do not depend on the order of the rows."""
    abb = robometry.load_robot("abb-irb1410")
    rng = np.random.default_rng(8)
    q = rng.uniform(abb.q_min, abb.q_max, size=(400, 6))
    positions = fk(abb, q, positions=True)
    reach = np.hypot(positions[:, 0], positions[:, 1])
    S = np.stack([rng.normal(0.0, 1e-17, 400) ** 2,  # rounding only
                  np.full(400, 2e-5),  # the same everywhere
                  1e-5 * reach,  # grows away from the base axis
                  np.round(1e-5 * reach, 7)], axis=1)  # the same, with ties
    names = ("theta6", "d1", "theta1", "alpha1")
    patterns = map_patterns(WorkspaceMap(q, positions, names, S), abb)
    by = {p.parameter: p for p in patterns}
    assert by["theta6"].pattern == "no effect (zero everywhere)"
    assert (by["theta6"].cv, by["theta6"].rho_axis) == (0.0, 0.0)
    assert by["d1"].pattern == "uniform (equal everywhere)" and by["d1"].rho_axis == 0.0
    assert by["theta1"].pattern == "larger farther from the base z axis"
    assert by["theta1"].rho_axis == pytest.approx(1.0)
    order = rng.permutation(400)
    again = map_patterns(WorkspaceMap(q[order], positions[order], names, S[order]), abb)
    for a, b in zip(patterns, again, strict=True):
        assert a.pattern == b.pattern
        np.testing.assert_allclose([a.rho_axis, a.rho_centre, a.rho_height, a.rho_mid_height],
                                   [b.rho_axis, b.rho_centre, b.rho_height, b.rho_mid_height],
                                   rtol=0, atol=1e-12)
