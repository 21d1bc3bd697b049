"""Kinematic calibration: iterative least squares on measured poses (paper Sec. 4.3.1).

The measured positions (and orientations, when the instrument gives them) of the
measuring point are fitted by the robot's forward kinematics over the identifiable
subset of *all* its kinematic parameters — joint rows, Hayati betas, base and tool
frames — with a Levenberg–Marquardt iteration on the analytic identification Jacobian
(:func:`robometry.kinematics.jacobian.identification_jacobian`). Residuals are weighted
by the measurement standard deviations (position [m], orientation [rad]), so that
positions and orientations combine into one dimensionless cost.

The paper's protocol is the default of :meth:`KinematicCalibration.cross_validate`:
the poses are split at random 80/20 into training and validation sets, 20 times; each
split is identified, the per-parameter mean and Bessel standard deviation (ddof = 1)
of the 20 estimates are the parameter uncertainties of Table 3, and the validation
RMS and maximum position errors check each identification (Fig. 9).

Units: SI inside (m, rad); reports in mm and mrad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from robometry.errors import InputError, RobometryError
from robometry.identification.observability import (
    RANK_TOLERANCE,
    Identifiability,
    analyse,
    hayati_joints,
    parameter_preference,
)
from robometry.kinematics.fk import fk
from robometry.kinematics.jacobian import identification_jacobian
from robometry.robot.model import ANGULAR_PARAMETERS, RobotModel
from robometry.spatial import DEG, MM, FloatArray, rot_abc, rotvec_from_rot

MRAD = 1e-3
"""Radians per milliradian."""
STRUCTURAL_POSES = 200
"""Random configurations of the reference pose set that tells structural redundancies
from shortcomings of the data."""


class ConvergenceError(RobometryError):
    """The least-squares iteration did not converge (diagnostics in the message)."""


def parameter_unit(name: str) -> tuple[str, float]:
    """Report unit of a kinematic parameter and its size in SI: ``("mrad", 1e-3)`` for
    angles (theta, alpha, beta, base/tool rx … rz), ``("mm", 1e-3)`` for lengths."""
    base = name.split(".")[-1].rstrip("0123456789")
    return ("mrad", MRAD) if base in ANGULAR_PARAMETERS else ("mm", MM)


@dataclass(frozen=True)
class KinematicFit:
    """One identification.

    ``model``: the robot with the identified parameters; ``vector``: its kinematic
    vector [SI]; ``identified``: indices of the fitted parameters; ``iterations``,
    ``cost`` (½ Σ weighted residual², dimensionless) and ``gradient_norm`` (largest
    scaled gradient component) of the final LM step; ``rms_m``: RMS position residual
    over the fitted poses [m].
    """

    model: RobotModel
    vector: FloatArray
    identified: tuple[int, ...]
    iterations: int
    cost: float
    gradient_norm: float
    rms_m: float


@dataclass(frozen=True)
class CalibrationStudy:
    """The repeated-split protocol (paper Sec. 4.3.1).

    ``fit``: the identification on all poses (the calibrated robot);
    ``identifiability``: of all poses at the nominal parameters; ``estimates`` (R, P):
    kinematic vector of each repetition; ``mean``/``std`` (P,): their mean and Bessel
    standard deviation (NaN for parameters not identified); ``validation_index``
    (R, v): the validation poses of each repetition; ``error_before_m`` /
    ``error_after_m`` (R, v): their position error |measured − predicted| [m] with the
    nominal and the identified model; ``train_fraction``: share of training poses.
    """

    nominal: RobotModel
    fit: KinematicFit
    identifiability: Identifiability
    estimates: FloatArray
    mean: FloatArray
    std: FloatArray
    validation_index: np.ndarray
    error_before_m: FloatArray
    error_after_m: FloatArray
    train_fraction: float

    @property
    def repetitions(self) -> int:
        """Number of repeated identifications."""
        return int(self.estimates.shape[0])

    @property
    def standard_error(self) -> FloatArray:
        """Delete-d jackknife standard error (P,) of the all-pose estimate [SI]:
        ``std · sqrt(m/d · (R − 1)/R)`` for m training and d validation poses and R
        repetitions (Shao & Wu 1989). The splits share most of their poses, so the
        spread of their estimates (``std``, the paper's Table 3 figure) understates
        the uncertainty of an identification — by about half for 80/20 splits."""
        R = self.repetitions
        d = self.validation_index.shape[1]
        m = self.identifiability.n_poses - d
        se: FloatArray = self.std * math.sqrt(m / d * (R - 1) / R)
        return se

    @property
    def validation_rms_m(self) -> FloatArray:
        """RMS validation position error of each repetition after calibration [m]."""
        rms: FloatArray = np.sqrt(np.mean(self.error_after_m**2, axis=1))
        return rms

    @property
    def validation_max_m(self) -> FloatArray:
        """Largest validation position error of each repetition after calibration [m]."""
        worst: FloatArray = self.error_after_m.max(axis=1)
        return worst


@dataclass(frozen=True)
class KinematicCalibration:
    """Kinematic calibration of ``nominal`` from measured poses (a small estimator).

    ``position_sigma_m`` and ``orientation_sigma_rad`` weight the residuals (the
    measurement standard deviations; only their ratio changes the estimate);
    ``hayati_threshold_rad``: consecutive axes closer than this to parallel get a Hayati
    ``beta`` instead of ``d``; ``rank_tolerance``: relative QR pivot below which a
    parameter is redundant; ``max_iterations``, ``step_tolerance`` (relative scaled
    step) and ``cost_tolerance`` (relative cost decrease) stop the LM iteration.
    """

    nominal: RobotModel
    position_sigma_m: float = 10e-6
    orientation_sigma_rad: float = 0.1 * MRAD
    hayati_threshold_rad: float = DEG
    rank_tolerance: float = RANK_TOLERANCE
    max_iterations: int = 50
    step_tolerance: float = 1e-11
    cost_tolerance: float = 1e-12

    # --- the weighted problem --------------------------------------------------------
    def _weights(self, orientation: bool) -> FloatArray:
        w = [1.0 / self.position_sigma_m] * 3
        w += [1.0 / self.orientation_sigma_rad] * 3 if orientation else []
        return np.array(w)

    def _residual(self, model: RobotModel, q: FloatArray, position: FloatArray,
                  R_meas: FloatArray | None) -> FloatArray:
        """Weighted residuals (N·r,) measured − predicted; r = 3 or 6 per pose."""
        T = fk(model, q)
        e = position - T[:, :3, 3]
        if R_meas is not None:
            e = np.concatenate([e, rotvec_from_rot(R_meas @ np.swapaxes(T[:, :3, :3], -1, -2))],
                               axis=1)
        r: FloatArray = (e * self._weights(R_meas is not None)).ravel()
        return r

    def _jacobian(self, model: RobotModel, q: FloatArray, orientation: bool) -> FloatArray:
        """Weighted identification Jacobian (N·r, P): d(predicted)/d(parameter)."""
        J = identification_jacobian(model, q)
        J = J if orientation else J[:, :3]
        Jw: FloatArray = (J * self._weights(orientation)[:, None]).reshape(-1, J.shape[-1])
        return Jw

    # --- identifiability -------------------------------------------------------------
    def identifiability(self, q: FloatArray, orientation: bool, *,
                        structural: Identifiability | None = None) -> Identifiability:
        """Which parameters poses ``q`` (N, n) [rad] identify, at the nominal model;
        ``orientation``: whether orientations are measured too."""
        q = np.asarray(q, dtype=np.float64)
        hayati = hayati_joints(self.nominal, self.hayati_threshold_rad)
        return analyse(self._jacobian(self.nominal, q, orientation),
                       self.nominal.parameter_names,
                       parameter_preference(self.nominal, hayati), len(q), hayati,
                       tolerance=self.rank_tolerance, structural=structural)

    def structural_identifiability(self, orientation: bool) -> Identifiability:
        """Identifiability of a rich set of random configurations within the joint
        limits: what the model structure allows, independent of any data."""
        rng = np.random.default_rng(0)
        m = self.nominal
        q = rng.uniform(m.q_min, m.q_max, size=(STRUCTURAL_POSES, m.n_joints))
        return self.identifiability(q, orientation)

    @staticmethod
    def poses_needed(n_parameters: int, orientation: bool, train_fraction: float = 1.0) -> int:
        """Fewest poses whose training share (``round(train_fraction · N)`` poses, at
        least one left for validation when the fraction is below 1) still gives one
        equation per parameter: 3 per pose for positions, 6 with orientations."""
        minimum = math.ceil(n_parameters / (6 if orientation else 3))
        if train_fraction >= 1.0:
            return minimum
        N = minimum
        while not minimum <= _n_train(N, train_fraction) < N:
            N += 1
        return N

    # --- one identification ----------------------------------------------------------
    def fit(self, q: FloatArray, position: FloatArray, abc: FloatArray | None = None, *,
            identifiability: Identifiability | None = None) -> KinematicFit:
        """Identify the parameters from poses ``q`` (N, n) [rad] with measured positions
        (N, 3) [m] and optionally ISO angles ``abc`` (N, 3) [rad].

        ``identifiability`` fixes the parameter set (default: analysed on these poses).
        Raises :class:`ConvergenceError` when the iteration does not converge within
        ``max_iterations``.
        """
        q = np.asarray(q, dtype=np.float64)
        position = np.asarray(position, dtype=np.float64)
        orientation = abc is not None
        ident = identifiability or self.identifiability(q, orientation)
        needed = self.poses_needed(ident.rank, orientation)
        if len(q) < needed:
            raise InputError(f"{len(q)} poses cannot identify {ident.rank} parameters: at "
                             f"least {needed} poses are needed.")
        R_meas = None if abc is None else rot_abc(np.asarray(abc, dtype=np.float64))
        sel = np.asarray(ident.identified, dtype=np.intp)
        v0 = self.nominal.kinematic_vector()

        def model_at(x: FloatArray) -> RobotModel:
            v = v0.copy()
            v[sel] = x
            return self.nominal.with_kinematic_vector(v)

        x = v0[sel]
        model = self.nominal
        r = self._residual(model, q, position, R_meas)
        cost = 0.5 * float(r @ r)
        lam = 1e-6
        gnorm = math.inf
        for iteration in range(1, self.max_iterations + 1):
            J = self._jacobian(model, q, orientation)[:, sel]
            D = np.linalg.norm(J, axis=0)
            D = np.where(D > 0, D, 1.0)
            Js = J / D
            gnorm = float(np.max(np.abs(Js.T @ r), initial=0.0))
            z_norm = float(np.linalg.norm(D * x))
            while True:
                A = np.vstack([Js, math.sqrt(lam) * np.eye(len(sel))])
                dz = np.linalg.lstsq(A, np.concatenate([r, np.zeros(len(sel))]), rcond=None)[0]
                if np.linalg.norm(dz) <= self.step_tolerance * (z_norm + self.step_tolerance):
                    return self._result(model, sel, iteration, cost, gnorm, r, orientation)
                x_new = x + dz / D
                model_new = model_at(x_new)
                r_new = self._residual(model_new, q, position, R_meas)
                cost_new = 0.5 * float(r_new @ r_new)
                if cost_new < cost:
                    break
                lam *= 10.0
                if lam > 1e12:
                    raise self._failure(iteration, cost, gnorm, "no step reduces the cost")
            small = cost - cost_new <= self.cost_tolerance * cost
            x, model, r, cost = x_new, model_new, r_new, cost_new
            lam = max(lam / 10.0, 1e-12)
            if small:
                return self._result(model, sel, iteration, cost, gnorm, r, orientation)
        raise self._failure(self.max_iterations, cost, gnorm,
                            f"the iteration limit ({self.max_iterations}) was reached")

    def _result(self, model: RobotModel, sel: np.ndarray, iterations: int, cost: float,
                gnorm: float, r: FloatArray, orientation: bool) -> KinematicFit:
        per_pose = r.reshape(-1, 6 if orientation else 3)[:, :3] * self.position_sigma_m
        rms = float(np.sqrt(np.mean(np.sum(per_pose**2, axis=1))))
        return KinematicFit(model, model.kinematic_vector(), tuple(int(k) for k in sel),
                            iterations, cost, gnorm, rms)

    def _failure(self, iterations: int, cost: float, gnorm: float, why: str
                 ) -> ConvergenceError:
        return ConvergenceError(
            f"kinematic calibration did not converge: {why} (iterations {iterations}, "
            f"final cost {cost:.6g}, largest scaled gradient {gnorm:.3g}). Check that the "
            "joint angles and positions belong to this robot and its base frame, that the "
            "units are right, and that the nominal model is close to the real robot.")

    # --- the paper's protocol --------------------------------------------------------
    def cross_validate(
        self, q: FloatArray, position: FloatArray, abc: FloatArray | None = None, *,
        repetitions: int = 20, train_fraction: float = 0.8,
        rng: np.random.Generator | None = None,
        progress: Callable[[int], None] | None = None, source: str = "the data",
    ) -> CalibrationStudy:
        """Repeated random splits: identify on ``train_fraction`` of the poses, validate
        on the rest, ``repetitions`` times (paper: 60 poses, 80/20, 20 repetitions).

        ``progress`` is called with the number of finished repetitions (the CLI draws a
        progress bar with it); ``source`` names the data in error messages. Raises
        :class:`~robometry.errors.InputError` when there are too few poses for the
        identifiable parameters.
        """
        q = np.asarray(q, dtype=np.float64)
        position = np.asarray(position, dtype=np.float64)
        rng = rng if rng is not None else np.random.default_rng(0)
        N = len(q)
        orientation = abc is not None
        if repetitions < 2:
            raise InputError(f"--repetitions {repetitions}: the standard deviation needs at "
                             "least 2 repetitions (the paper uses 20).")
        if not 0 < train_fraction < 1:
            raise InputError(f"training fraction {train_fraction}: give a share in (0, 1), "
                             "e.g. 0.8 for the paper's 80/20 splits.")
        structural = self.structural_identifiability(orientation)
        n_train = _n_train(N, train_fraction)
        needed = self.poses_needed(structural.rank, orientation, train_fraction)
        if needed > N:
            what = "positions and orientations" if orientation else "positions"
            raise InputError(
                f"{source}: {N} poses are too few to identify the {structural.rank} "
                f"identifiable parameters of {self.nominal.name} from {what} with "
                f"{train_fraction:.0%} training splits: at least {needed} poses are needed "
                "(the paper measures 60).")
        ident = self.identifiability(q, orientation, structural=structural)
        fit = self.fit(q, position, abc, identifiability=ident)
        P = len(self.nominal.parameter_names)
        estimates = np.empty((repetitions, P))
        val = np.empty((repetitions, N - n_train), dtype=np.intp)
        before = np.empty((repetitions, N - n_train))
        after = np.empty((repetitions, N - n_train))
        p_nominal = fk(self.nominal, q)[:, :3, 3]
        for k in range(repetitions):
            perm = rng.permutation(N)
            train, val[k] = np.sort(perm[:n_train]), np.sort(perm[n_train:])
            f = self.fit(q[train], position[train], None if abc is None else abc[train],
                         identifiability=ident)
            estimates[k] = f.vector
            before[k] = np.linalg.norm(position[val[k]] - p_nominal[val[k]], axis=1)
            after[k] = np.linalg.norm(position[val[k]] - fk(f.model, q[val[k]])[:, :3, 3],
                                      axis=1)
            if progress is not None:
                progress(k + 1)
        mean = np.full(P, np.nan)
        std = np.full(P, np.nan)
        sel = np.asarray(ident.identified, dtype=np.intp)
        mean[sel] = estimates[:, sel].mean(axis=0)
        std[sel] = estimates[:, sel].std(axis=0, ddof=1)
        return CalibrationStudy(self.nominal, fit, ident, estimates, mean, std, val, before,
                                after, train_fraction)


def _n_train(n_poses: int, train_fraction: float) -> int:
    """Training poses of a split: the nearest whole number to the fraction."""
    return round(train_fraction * n_poses)


def calibrated_robot(study: CalibrationStudy, source: str) -> RobotModel:
    """The robot identified on all poses, its kinematics source saying so."""
    r = study.repetitions
    note = (f"calibrated by robometry from {source}: {study.identifiability.n_poses} poses, "
            f"{study.identifiability.rank} parameters identified (least squares); "
            f"uncertainty from {r} random {study.train_fraction:.0%}/"
            f"{1 - study.train_fraction:.0%} splits; nominal: "
            f"{study.nominal.sources.get('kinematics', study.nominal.name)}")
    return replace(study.fit.model, sources={**study.fit.model.sources, "kinematics": note})


def kinematic_std(study: CalibrationStudy, jackknife: bool = False) -> dict[str, float]:
    """Standard deviation [SI] of every identified parameter, by name: the paper's
    spread of the split estimates (Table 3), or with ``jackknife`` the
    :attr:`CalibrationStudy.standard_error`."""
    names = study.nominal.parameter_names
    std = study.standard_error if jackknife else study.std
    return {names[i]: float(std[i]) for i in study.identifiability.identified}


def study_json(study: CalibrationStudy) -> dict[str, Any]:
    """Every parameter's estimate, mean, standard deviation and unit, the
    identifiability report and the validation figures, in mm and mrad."""
    ident = study.identifiability
    nominal = study.nominal.kinematic_vector()
    params = []
    for k, name in enumerate(study.nominal.parameter_names):
        unit, scale = parameter_unit(name)
        identified = k in ident.identified
        params.append({
            "name": name, "unit": unit, "identified": identified,
            "nominal": nominal[k] / scale, "estimate": study.fit.vector[k] / scale,
            "deviation": (study.fit.vector[k] - nominal[k]) / scale,
            "mean": study.mean[k] / scale if identified else None,
            "std": study.std[k] / scale if identified else None,
            "standard_error": study.standard_error[k] / scale if identified else None,
        })
    o = ident.observability
    return {
        "parameters": params,
        "identifiability": {
            "n_poses": ident.n_poses, "rank": ident.rank,
            "identified": list(ident.identified_names),
            "removed": [{"name": r.name, "reason": r.reason, "partners": list(r.partners),
                         "structural": r.structural} for r in ident.removed],
            "hayati_beta_joints": list(ident.hayati),
            "condition_number": ident.condition_number,
            "singular_values": ident.singular_values.tolist(),
            "observability": {"O1": o.o1, "O2": o.o2, "O3": o.o3, "O4": o.o4, "O5": o.o5},
            "correlation": {"parameters": list(ident.identified_names),
                            "matrix": ident.correlation.tolist()},
        },
        "fit": {"iterations": study.fit.iterations, "cost": study.fit.cost,
                "gradient_norm": study.fit.gradient_norm,
                "rms_residual_mm": study.fit.rms_m / MM},
        "validation": {
            "repetitions": study.repetitions, "train_fraction": study.train_fraction,
            "rms_before_mm": (np.sqrt(np.mean(study.error_before_m**2, axis=1)) / MM).tolist(),
            "max_before_mm": (study.error_before_m.max(axis=1) / MM).tolist(),
            "rms_after_mm": (study.validation_rms_m / MM).tolist(),
            "max_after_mm": (study.validation_max_m / MM).tolist(),
        },
    }
