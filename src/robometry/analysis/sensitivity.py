"""Sensitivity of the ISO 9283 pose tests to model errors (paper Secs. 4–5, Tables 7–12).

One error at a time (OAT): each kinematic parameter is set off by its standard
deviation, the virtual robot runs the test, and the real evaluator computes AP and
RP. Repeatability comes from Monte Carlo over seeded repetitions (mean and 5–95 %
band), joint by joint. Stiffness errors leave a residual pose error after the
controller's compensation. A first-order estimate from the identification Jacobian
cross-checks the perturbation result. Structural zeros are NaN here (``None`` in
JSON, "/" in tables), not computed zeros:

* repeatability vs d, a, alpha (and beta, base, tool): joint errors only enter
  through the joint angles, so only the theta columns carry values (paper Table 8);
* orientation accuracy vs d and a (and base/tool x, y, z): lengths cannot rotate the
  tool (Table 9);
* orientation repeatability vs d, a, alpha (Table 10);
* stiffness of a joint whose axis is parallel to gravity in every configuration (Table 11).

Entries without an error to apply (no σ given for a parameter, a joint of unknown
stiffness) are NaN too; :attr:`SensitivityResult.structural_zeros` and
:attr:`SensitivityResult.no_error_given` tell the two apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robometry.iso9283.evaluate import evaluate_pose_arrays
from robometry.kinematics.fk import joint_axes
from robometry.kinematics.jacobian import identification_jacobian
from robometry.robot.model import RobotModel
from robometry.simulation.errors import (
    ErrorModel,
    JointRepeatability,
    TrackerNoise,
    parameter_is_angle,
    parameter_unit,
)
from robometry.simulation.virtual_robot import VirtualRobot
from robometry.spatial import MM, FloatArray, abc_from_rot, abc_rate_matrix
from robometry.stiffness import STANDARD_GRAVITY_M_S2, Payload

MRAD = 1e-3
DEFAULT_THRESHOLD_M = 0.02 * MM
"""Detectability threshold for positions (paper Sec. 5.1: 0.02 mm, a laser tracker's MPE)."""
DEFAULT_ORIENTATION_THRESHOLD_RAD = 0.05 * MRAD
"""Detectability threshold for orientations (a setting; the paper gives none)."""
PAPER_PARAMETERS = tuple(f"{p}{i}" for i in range(1, 7) for p in ("theta", "d", "a", "alpha"))
"""The paper's 24 kinematic parameters, in its table order (θ, d, a, α per joint)."""


@dataclass(frozen=True)
class Band:
    """Monte Carlo summary of a characteristic: mean and 5 % / 95 % percentiles."""

    mean: FloatArray
    p5: FloatArray
    p95: FloatArray

    @staticmethod
    def of(samples: FloatArray, axis: int = 0) -> Band:
        """Summary over ``axis`` of ``samples``."""
        return Band(np.mean(samples, axis=axis), np.percentile(samples, 5, axis=axis),
                    np.percentile(samples, 95, axis=axis))


@dataclass(frozen=True)
class SensitivityResult:
    """Sensitivity matrices, SI units, NaN for structural zeros and where no error was
    given.

    Shapes: k points × P kinematic parameters × (3 for a, b, c); stiffness k × n.
    ``structural_zeros``: per test (``"orientation_accuracy"``, …), the parameters the
    test cannot respond to; ``no_error_given``: parameters (and stiffnesses ``k{i}``)
    left out because their error is not given or their stiffness is unknown.
    """

    points: tuple[str, ...]
    parameters: tuple[str, ...]
    errors: dict[str, float]
    positioning_accuracy: FloatArray  # (k, P) AP_P [m]
    orientation_accuracy: FloatArray  # (k, P, 3) |AP_a|, |AP_b|, |AP_c| [rad]
    positioning_accuracy_first_order: FloatArray  # (k, P) [m]
    orientation_accuracy_first_order: FloatArray  # (k, P, 3) [rad]
    positioning_repeatability: Band | None  # (k, P) RP_l [m]
    orientation_repeatability: Band | None  # (k, P, 3) RP_a, RP_b, RP_c [rad]
    stiffness_positioning_accuracy: FloatArray | None  # (k, n) [m]
    stiffness_orientation_accuracy: FloatArray | None  # (k, n, 3) [rad]
    stiffness_errors: FloatArray | None  # (n,) [N·m/rad]
    settings: dict[str, object] = field(default_factory=dict)
    structural_zeros: dict[str, tuple[str, ...]] = field(default_factory=dict)
    no_error_given: tuple[str, ...] = ()


def _accuracy(positions: FloatArray, angles: FloatArray, T_command: FloatArray
              ) -> tuple[FloatArray, FloatArray]:
    """AP_P (..., k) [m] and |AP_a|, |AP_b|, |AP_c| (..., k, 3) [rad] by the ISO evaluator,
    of attained positions and angles (..., k, cycles, 3) at the k command poses."""
    cmd_abc = abc_from_rot(T_command[:, :3, :3])
    batch = evaluate_pose_arrays(positions, T_command[:, :3, 3], angles, cmd_abc)
    acc = batch.accuracy
    assert acc.AP_abc is not None
    return acc.AP_P, np.abs(acc.AP_abc)


def _measured(T: FloatArray, tracker: TrackerNoise | None, rng: np.random.Generator
              ) -> tuple[FloatArray, FloatArray]:
    """Positions and ISO angles of attained poses as the (virtual) tracker reports them."""
    p = T[..., :3, 3] if tracker is None else tracker.sample(rng, T[..., :3, 3])
    return p, abc_from_rot(T[..., :3, :3])


def joint_parallel_to_gravity(model: RobotModel, gravity_m_s2: FloatArray | None = None,
                              tol: float = 1e-9) -> np.ndarray:
    """Joints (n,) whose axis is parallel to gravity in every configuration: only joint
    1's axis is fixed in the base, so only it can be."""
    g = np.array([0.0, 0.0, -STANDARD_GRAVITY_M_S2]) if gravity_m_s2 is None else gravity_m_s2
    axes, _ = joint_axes(model, np.zeros(model.n_joints))
    out = np.zeros(model.n_joints, dtype=bool)
    out[0] = np.linalg.norm(np.cross(axes[0], g / np.linalg.norm(g))) < tol
    return out


def sensitivity(
    model: RobotModel, T_command: FloatArray, errors: ErrorModel, rng: np.random.Generator, *,
    point_names: tuple[str, ...], seed_q: FloatArray | None = None,
    payload: Payload | None = None, n_cycles: int = 30, repetitions: int = 200,
    parameters: tuple[str, ...] = PAPER_PARAMETERS, tracker: TrackerNoise | None = None,
) -> SensitivityResult:
    """OAT sensitivity of AP and RP at the command poses (k, 4, 4) of ``model``'s
    measuring point to each error of ``errors`` (paper Tables 7–12).

    ``tracker`` adds laser-tracker noise to every simulated measurement (off by
    default, as in the paper, so that the matrices show the model errors alone).
    Without it the accuracy tests are noise-free, every cycle attains the same pose,
    so they simulate 2 cycles instead of ``n_cycles`` (the same numbers).
    """
    k = len(point_names)
    nominal = VirtualRobot(model, model, payload)
    q_cmd = nominal.joint_commands(T_command, seed_q)
    q_ref = nominal.attained_joints(q_cmd)
    v0 = model.kinematic_vector()
    names = model.parameter_names
    sigma = np.array([errors.kinematic.get(p, np.nan) for p in parameters])
    P = len(parameters)
    acc_cycles = n_cycles if tracker is not None else min(n_cycles, 2)
    structural: dict[str, tuple[str, ...]] = {}
    missing = [p for p, s in zip(parameters, sigma, strict=True) if not np.isfinite(s)]

    # --- kinematic accuracy: perturbation and first order --------------------------
    pos_acc = np.full((k, P), np.nan)
    ori_acc = np.full((k, P, 3), np.nan)
    q_acc = np.broadcast_to(q_cmd[:, None, :], (k, acc_cycles, model.n_joints))
    given = [j for j in range(P) if np.isfinite(sigma[j])]
    attained = []
    for j in given:
        v = v0.copy()
        v[names.index(parameters[j])] += sigma[j]
        robot = VirtualRobot(model, model.with_kinematic_vector(v), payload)
        attained.append(robot.attained_poses(q_acc))
    if given:  # one evaluation of every error's test (J, k, cycles, 4, 4)
        ap, abc = _accuracy(*_measured(np.stack(attained), tracker, rng), T_command)
        pos_acc[:, given], ori_acc[:, given] = ap.T, abc.transpose(1, 0, 2)
    J = identification_jacobian(model, q_ref)  # (k, 6, all)
    cols = [names.index(p) for p in parameters]
    d = J[:, :, cols] * np.where(np.isfinite(sigma), sigma, np.nan)  # (k, 6, P)
    pos_first = np.linalg.norm(d[:, :3, :], axis=1)
    E = abc_rate_matrix(abc_from_rot(T_command[:, :3, :3]))  # (k, 3, 3)
    ori_first = np.abs(np.linalg.solve(E, d[:, 3:, :])).transpose(0, 2, 1)
    base = [p.rstrip("0123456789") for p in parameters]
    length = np.array([not parameter_is_angle(p) for p in parameters], dtype=bool)
    ori_acc[:, length] = np.nan
    ori_first[:, length] = np.nan
    structural["orientation_accuracy"] = structural["orientation_accuracy_first_order"] = \
        tuple(p for p, is_len in zip(parameters, length, strict=True) if is_len)

    # --- kinematic repeatability: Monte Carlo, joint by joint ----------------------
    pos_rep = ori_rep = None
    if errors.repeatability is not None:
        rep = errors.repeatability
        n = model.n_joints
        rp_l = np.full((repetitions, k, P), np.nan)
        rp_abc = np.full((repetitions, k, P, 3), np.nan)
        for j, name in enumerate(parameters):
            if base[j] != "theta":
                continue
            i = int(name[len("theta"):]) - 1
            only = JointRepeatability(np.where(np.arange(n) == i, rep.mean_rad, 0.0),
                                      np.where(np.arange(n) == i, rep.std_rad, 0.0))
            eps = only.sample(rng, (repetitions, k, n_cycles))
            T = nominal.attained_poses(q_cmd[None, :, None, :], eps)
            pos, ang = _measured(T, tracker, rng)
            batch = evaluate_pose_arrays(pos, T_command[:, :3, 3], ang,
                                         abc_from_rot(T_command[:, :3, :3]))
            r = batch.repeatability
            assert r.RP_abc is not None
            rp_l[:, :, j] = r.RP_l
            rp_abc[:, :, j] = r.RP_abc
        pos_rep, ori_rep = Band.of(rp_l), Band.of(rp_abc)
        structural["positioning_repeatability"] = structural["orientation_repeatability"] = \
            tuple(p for p, b in zip(parameters, base, strict=True) if b != "theta")

    # --- stiffness accuracy -------------------------------------------------------
    st_pos = st_ori = None
    k_std = errors.stiffness_std
    if k_std is not None:
        n = model.n_joints
        st_pos = np.full((k, n), np.nan)
        st_ori = np.full((k, n, 3), np.nan)
        parallel = joint_parallel_to_gravity(model)
        structural["stiffness_positioning_accuracy"] = \
            structural["stiffness_orientation_accuracy"] = \
            tuple(f"k{i + 1}" for i in range(n) if parallel[i])
        known = np.isfinite(k_std) & np.isfinite(model.stiffness)
        missing += [f"k{i + 1}" for i in range(n) if not known[i]]
        joints = [i for i in range(n) if not parallel[i] and known[i]]
        attained = []
        for i in joints:
            stiffness = model.stiffness.copy()
            stiffness[i] += k_std[i]
            robot = VirtualRobot(model, model.with_stiffness(stiffness), payload)
            attained.append(robot.attained_poses(q_acc))
        if joints:
            ap, abc = _accuracy(*_measured(np.stack(attained), tracker, rng), T_command)
            st_pos[:, joints], st_ori[:, joints] = ap.T, abc.transpose(1, 0, 2)

    return SensitivityResult(
        points=point_names, parameters=parameters,
        errors={p: float(s) for p, s in zip(parameters, sigma, strict=True)},
        positioning_accuracy=pos_acc, orientation_accuracy=ori_acc,
        positioning_accuracy_first_order=pos_first, orientation_accuracy_first_order=ori_first,
        positioning_repeatability=pos_rep, orientation_repeatability=ori_rep,
        stiffness_positioning_accuracy=st_pos, stiffness_orientation_accuracy=st_ori,
        stiffness_errors=None if k_std is None else np.asarray(k_std),
        settings={"n_cycles": n_cycles, "repetitions": repetitions,
                  "payload_kg": 0.0 if payload is None else payload.mass_kg,
                  "payload_cg_m": None if payload is None else payload.cg_m.tolist(),
                  "tracker_noise": None if tracker is None else {
                      "mpe_constant_m": tracker.mpe_constant_m,
                      "mpe_per_metre": tracker.mpe_per_metre, "coverage_k": tracker.coverage_k},
                  "sources": dict(errors.sources)},
        structural_zeros=structural, no_error_given=tuple(missing),
    )


def _num(x: float, scale: float) -> float | None:
    return None if not np.isfinite(x) else float(x) / scale


def _band(b: Band, idx: tuple[int, ...], scale: float) -> dict[str, float | None] | None:
    mean = b.mean[idx]
    if not np.isfinite(mean):
        return None
    return {"mean": _num(mean, scale), "p5": _num(b.p5[idx], scale),
            "p95": _num(b.p95[idx], scale)}


def sensitivity_json(
    r: SensitivityResult, threshold_m: float = DEFAULT_THRESHOLD_M,
    orientation_threshold_rad: float = DEFAULT_ORIENTATION_THRESHOLD_RAD,
) -> dict[str, object]:
    """The result as JSON-ready data in mm and mrad; ``None`` marks structural zeros
    (and untested parameters); repeatability entries carry their Monte Carlo band."""
    abc = ("a", "b", "c")

    def matrix(values: FloatArray, names: tuple[str, ...], scale: float) -> dict[str, object]:
        return {p: {n: _num(values[i, j], scale) for j, n in enumerate(names)}
                for i, p in enumerate(r.points)}

    def matrix3(values: FloatArray, names: tuple[str, ...], scale: float) -> dict[str, object]:
        return {p: {n: None if not np.any(np.isfinite(values[i, j])) else
                    {c: _num(values[i, j, m], scale) for m, c in enumerate(abc)}
                    for j, n in enumerate(names)} for i, p in enumerate(r.points)}

    kin: dict[str, object] = {
        "positioning_accuracy": matrix(r.positioning_accuracy, r.parameters, MM),
        "orientation_accuracy": matrix3(r.orientation_accuracy, r.parameters, MRAD),
        "positioning_accuracy_first_order": matrix(r.positioning_accuracy_first_order,
                                                   r.parameters, MM),
        "orientation_accuracy_first_order": matrix3(r.orientation_accuracy_first_order,
                                                    r.parameters, MRAD),
    }
    if r.positioning_repeatability is not None and r.orientation_repeatability is not None:
        pr, orr = r.positioning_repeatability, r.orientation_repeatability
        kin["positioning_repeatability"] = {
            p: {n: _band(pr, (i, j), MM) for j, n in enumerate(r.parameters)}
            for i, p in enumerate(r.points)}
        kin["orientation_repeatability"] = {
            p: {n: None if not np.isfinite(orr.mean[i, j, 0]) else
                {c: _band(orr, (i, j, m), MRAD) for m, c in enumerate(abc)}
                for j, n in enumerate(r.parameters)} for i, p in enumerate(r.points)}
    out: dict[str, object] = {
        "units": {"position": "mm", "orientation": "mrad", "stiffness": "N*m/rad"},
        "threshold_mm": threshold_m / MM,
        "orientation_threshold_mrad": orientation_threshold_rad / MRAD,
        "points": list(r.points),
        "errors": {"kinematic": {p: _num(v, parameter_unit(p)[1])
                                 for p, v in r.errors.items()}},
        "kinematic": kin,
        "settings": r.settings,
        "notes": {"null": "structural zero (the test cannot respond to this parameter: "
                          "see structural_zeros) or no error given for it (see "
                          "no_error_given)",
                  "structural_zeros": {t: list(ps) for t, ps in r.structural_zeros.items()},
                  "no_error_given": list(r.no_error_given),
                  "repeatability": "Monte Carlo over seeded repetitions: mean and 5-95 % band"},
    }
    if r.stiffness_positioning_accuracy is not None and r.stiffness_orientation_accuracy \
            is not None and r.stiffness_errors is not None:
        ks = tuple(f"k{i + 1}" for i in range(r.stiffness_positioning_accuracy.shape[1]))
        out["stiffness"] = {
            "positioning_accuracy": matrix(r.stiffness_positioning_accuracy, ks, MM),
            "orientation_accuracy": matrix3(r.stiffness_orientation_accuracy, ks, MRAD),
        }
        out["errors"]["stiffness_std"] = {  # type: ignore[index]
            k: _num(v, 1.0) for k, v in zip(ks, r.stiffness_errors, strict=True)}
    return out


def sensitivity_rows(
    r: SensitivityResult, threshold_m: float = DEFAULT_THRESHOLD_M,
    orientation_threshold_rad: float = DEFAULT_ORIENTATION_THRESHOLD_RAD,
) -> list[dict[str, object]]:
    """Tidy rows (test, point, parameter, component, unit, value, p5, p95, detectable,
    structural_zero, reason) in mm / mrad (``unit`` says which), for CSV. ``reason`` says
    why a value is missing: ``"structural zero"`` (the test cannot respond to the
    parameter) or ``"no error given"`` (no σ for it, or its stiffness is unknown); ``""``
    for values."""
    rows: list[dict[str, object]] = []

    def add(test: str, values: FloatArray, names: tuple[str, ...], scale: float,
            thr: float, band: Band | None = None) -> None:
        comps = ("P",) if values.ndim == 2 else ("a", "b", "c")
        zero = set(r.structural_zeros.get(test, ()))
        for i, p in enumerate(r.points):
            for j, n in enumerate(names):
                for m, comp in enumerate(comps):
                    idx = (i, j) if values.ndim == 2 else (i, j, m)
                    v = values[idx]
                    structural = n in zero
                    reason = "structural zero" if structural else (
                        "" if np.isfinite(v) else "no error given")
                    rows.append({
                        "test": test, "point": p, "parameter": n, "component": comp,
                        "unit": "mm" if comp == "P" else "mrad", "value": _num(v, scale),
                        "p5": None if band is None else _num(band.p5[idx], scale),
                        "p95": None if band is None else _num(band.p95[idx], scale),
                        "detectable": None if not np.isfinite(v) else bool(v >= thr),
                        "structural_zero": structural,
                        "reason": reason,
                    })

    add("positioning_accuracy", r.positioning_accuracy, r.parameters, MM, threshold_m)
    add("orientation_accuracy", r.orientation_accuracy, r.parameters, MRAD,
        orientation_threshold_rad)
    if r.positioning_repeatability is not None and r.orientation_repeatability is not None:
        add("positioning_repeatability", r.positioning_repeatability.mean, r.parameters, MM,
            threshold_m, r.positioning_repeatability)
        add("orientation_repeatability", r.orientation_repeatability.mean, r.parameters, MRAD,
            orientation_threshold_rad, r.orientation_repeatability)
    if r.stiffness_positioning_accuracy is not None and \
            r.stiffness_orientation_accuracy is not None:
        ks = tuple(f"k{i + 1}" for i in range(r.stiffness_positioning_accuracy.shape[1]))
        add("stiffness_positioning_accuracy", r.stiffness_positioning_accuracy, ks, MM,
            threshold_m)
        add("stiffness_orientation_accuracy", r.stiffness_orientation_accuracy, ks, MRAD,
            orientation_threshold_rad)
    return rows
