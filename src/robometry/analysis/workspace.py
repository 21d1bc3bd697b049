"""Workspace sensitivity maps (paper Sec. 5.3, Figs. 14–17, Tables 13–14).

For N random configurations within the joint limits (2000 in the paper), the
positioning accuracy AP_P that each single error would produce if that
configuration were a test point: kinematic parameters off by their standard
deviation, joint stiffnesses off by theirs (with the controller compensating by
the nominal stiffness). Deterministic errors repeat every cycle, so AP_P is the
distance of the attained position from the commanded one. Large N is processed in chunks by
the sweep executor (:mod:`robometry.executor`), serially or on a Dask cluster.

:func:`map_patterns` then derives the paper's qualitative tables from the data:
how each map depends on the distance from the base z axis, on the distance from
the workspace centre, and on height — or that it is uniform.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
from numba import njit

from robometry.analysis.sensitivity import PAPER_PARAMETERS, joint_parallel_to_gravity
from robometry.executor import Executor, Progress, chunk_slices, default_executor
from robometry.kinematics.fk import fk
from robometry.kinematics.row_variants import VariantChain, variant_chain, variant_positions
from robometry.robot.model import RobotModel
from robometry.simulation.errors import ErrorModel
from robometry.spatial import FloatArray
from robometry.stiffness import Payload, compliance, deflected, gravity_torques


@dataclass(frozen=True)
class WorkspaceMap:
    """AP_P sensitivity at N configurations.

    ``q`` (N, n) [rad], ``positions`` (N, 3) [m] of the measuring point;
    ``sensitivity`` (N, P) [m] for ``parameters`` (kinematic names, then k1…kn);
    NaN columns are structural zeros (a joint axis parallel to gravity) or
    parameters without a given error.
    """

    q: FloatArray
    positions: FloatArray
    parameters: tuple[str, ...]
    sensitivity: FloatArray


@njit(cache=True, nogil=True)
def _ap_columns(attained, command, columns, out):  # type: ignore[no-untyped-def]
    """out[i, columns[r]] = AP_P [m] of variant r at configuration i: the distance of the
    attained position ``attained`` (R, C, 3) from the commanded one ``command`` (C, 3)
    (ISO 9283 clause 7.2.1: the barycentre of identical cycles of a deterministic error is
    the attained position itself). The squares add in the order of NumPy's einsum (x + z,
    then y), so the map keeps its numbers to the bit."""
    C = attained.shape[1]
    for i0 in range(0, C, 256):  # a block of rows of ``out`` at a time stays in L1
        for r in range(attained.shape[0]):
            col = columns[r]
            for i in range(i0, min(i0 + 256, C)):
                dx = attained[r, i, 0] - command[i, 0]
                dy = attained[r, i, 1] - command[i, 1]
                dz = attained[r, i, 2] - command[i, 2]
                out[i, col] = np.sqrt((dx * dx + dz * dz) + dy * dy)


def _map_chunk(model: RobotModel, payload: Payload | None, variants: VariantChain,
               kin: list[int], K: FloatArray, stiff: list[int], n_params: int,
               qc: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Positions (C, 3) [m] and the map rows (C, P + n) [m] of configurations qc (C, n):
    kinematic variants ``variants`` for the columns ``kin``, stiffness variants ``K`` for
    the joints ``stiff`` (columns ``n_params + i``)."""
    out = np.empty((len(qc), n_params + model.n_joints))
    stiff_columns = [n_params + i for i in stiff]
    out[:, sorted(set(range(out.shape[1])) - {*kin, *stiff_columns})] = np.nan
    p_cmd = fk(model, qc, positions=True)
    if kin:
        _ap_columns(variant_positions(model, qc, variants), p_cmd, np.array(kin, np.int64), out)
    if stiff:
        # The controller commands qc − Δθ(qc), which its own stiffness deflects back to
        # qc; a variant (one joint's stiffness off) settles near qc, so the fixed point
        # starts there, from the torques at qc that the command already needed. Every
        # variant has the nominal kinematics: the model's own (cached) constants.
        tau = gravity_torques(model, qc, payload)
        q_cmd = qc - compliance(model.stiffness) * tau
        q_start = q_cmd + compliance(K)[:, None, :] * tau
        q_att = deflected(model, np.broadcast_to(q_cmd, (len(stiff), *qc.shape)), payload,
                          stiffness_nm_per_rad=K, q_start=q_start, iterations=2)
        _ap_columns(fk(model, q_att, positions=True), p_cmd, np.array(stiff_columns, np.int64),
                    out)
    return p_cmd, out


def workspace_map(
    model: RobotModel, errors: ErrorModel, rng: np.random.Generator, *, n_configs: int = 2000,
    payload: Payload | None = None, parameters: tuple[str, ...] = PAPER_PARAMETERS,
    chunk: int = 20_000, progress: Progress | None = None, executor: Executor | None = None,
) -> WorkspaceMap:
    """Sensitivity maps of AP_P over ``n_configs`` random configurations, ``chunk`` at a
    time on ``executor`` (default:
    :func:`~robometry.executor.default_executor`).

    ``progress(done, total)`` is called after each chunk (the CLI draws a bar).
    """
    n = model.n_joints
    q = rng.uniform(model.q_min, model.q_max, size=(n_configs, n))
    names = model.parameter_names
    sigma = np.array([errors.kinematic.get(p, np.nan) for p in parameters])
    kin = [j for j, s in enumerate(sigma) if np.isfinite(s)]
    V = np.repeat(model.kinematic_vector()[None], len(kin), axis=0)
    for row, j in enumerate(kin):
        V[row, names.index(parameters[j])] += sigma[j]
    k_std = errors.stiffness_std
    stiff = [] if k_std is None else [
        i for i in range(n) if np.isfinite(k_std[i]) and np.isfinite(model.stiffness[i])
        and not joint_parallel_to_gravity(model)[i]]
    K = np.repeat(model.stiffness[None], len(stiff), axis=0)
    for row, i in enumerate(stiff):
        assert k_std is not None
        K[row, i] += k_std[i]
    slices = chunk_slices(n_configs, chunk)
    parts = (executor or default_executor()).map(
        partial(_map_chunk, model, payload, variant_chain(model, V), kin, K, stiff,
                len(parameters)),
        (q[sl] for sl in slices), [sl.stop - sl.start for sl in slices], progress)
    positions = np.concatenate([p for p, _ in parts]) if parts else np.empty((0, 3))
    out = np.concatenate([o for _, o in parts]) if parts else np.empty((0, len(parameters) + n))
    return WorkspaceMap(q, positions, (*parameters, *(f"k{i + 1}" for i in range(n))), out)


@dataclass(frozen=True)
class MapPattern:
    """How one parameter's map varies over the workspace.

    ``cv`` is its coefficient of variation; ``rho_*`` are Spearman rank correlations
    with the distance from the base z axis, the distance from the workspace centre
    (the point of the base z axis at shoulder height — the height of joint 2's
    origin at q = 0 — around which a serial arm's workspace is roughly a sphere),
    the height, and the distance from the mid height; ``pattern`` says it in words.
    """

    parameter: str
    mean_m: float
    cv: float
    rho_axis: float
    rho_centre: float
    rho_height: float
    rho_mid_height: float
    pattern: str


def _rank(x: FloatArray) -> FloatArray:
    """Ranks 0 … N − 1 of x, tied values sharing the mean of their ranks (Spearman's
    convention: the correlation then does not depend on the order of the rows)."""
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    return (np.cumsum(counts) - 0.5 * (counts + 1))[inverse]


def _spearman(x: FloatArray, y: FloatArray) -> float:
    rx, ry = _rank(x), _rank(y)
    if np.ptp(rx) == 0.0 or np.ptp(ry) == 0.0:  # one value throughout: no order to follow
        return 0.0
    c = np.corrcoef(rx, ry)[0, 1]
    return float(c) if np.isfinite(c) else 0.0


NO_EFFECT_M = 1e-12
"""A map no larger than this everywhere [m] is a parameter that does not move the
measuring point (θ6 with the point on axis 6): zero but for the rounding of the
positions (about 1e-16 m per metre of reach), far below any measurement."""


def map_patterns(wmap: WorkspaceMap, model: RobotModel, *, uniform_cv: float = 0.05,
                 strong: float = 0.5) -> list[MapPattern]:
    """Per parameter: "no effect" when its map is zero to rounding
    (:data:`NO_EFFECT_M`), "uniform" when the coefficient of variation is below
    ``uniform_cv``, else the feature with the strongest rank correlation (at least
    ``strong``) named with its sign, else "no simple pattern" (paper Tables 13–14).
    A map without effect has cv and correlations 0: those of its rounding are noise."""
    p = wmap.positions - model.base[:3]
    axis = np.hypot(p[:, 0], p[:, 1])
    shoulder = model.link_frames(np.zeros(model.n_joints))[min(2, model.n_joints), :3, 3]
    centre_point = np.array([model.base[0], model.base[1], shoulder[2]])
    centre = np.linalg.norm(wmap.positions - centre_point, axis=1)
    height = wmap.positions[:, 2]
    mid = np.abs(height - 0.5 * (height.min() + height.max()))
    words = {
        "axis": ("larger farther from the base z axis", "larger near the base z axis"),
        "centre": ("larger farther from the workspace centre", "larger near the workspace centre"),
        "height": ("larger higher up", "larger lower down"),
        "mid": ("larger at the top and bottom of the workspace",
                "larger at mid height, smaller at the top and bottom"),
    }
    out = []
    for j, name in enumerate(wmap.parameters):
        s = wmap.sensitivity[:, j]
        if not np.all(np.isfinite(s)):
            continue
        mean = float(np.mean(s))
        if np.max(np.abs(s)) <= NO_EFFECT_M:
            out.append(MapPattern(name, mean, 0.0, 0.0, 0.0, 0.0, 0.0,
                                  "no effect (zero everywhere)"))
            continue
        cv = float(np.std(s) / mean) if mean > 0 else 0.0
        rho = {"axis": _spearman(s, axis), "centre": _spearman(s, centre),
               "height": _spearman(s, height), "mid": _spearman(s, mid)}
        best = max(rho, key=lambda key: abs(rho[key]))
        if cv < uniform_cv:
            pattern = "uniform (equal everywhere)"
        elif abs(rho[best]) >= strong:
            pattern = words[best][0 if rho[best] > 0 else 1]
        else:
            pattern = "no simple pattern"
        out.append(MapPattern(name, mean, cv, rho["axis"], rho["centre"], rho["height"],
                              rho["mid"], pattern))
    return out
