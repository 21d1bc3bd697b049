"""Global sensitivity of the ISO 9283 pose characteristics: Sobol' indices and Morris
screening over every error source at once (beyond the paper, whose sensitivity is
one-at-a-time; see :mod:`robometry.analysis.sensitivity`).

Every input is an error of the study's error model, drawn from it: a kinematic
parameter ~ N(nominal, σ) (paper Table 3), a joint stiffness ~ N(k, σ_k) (Table 5),
the per-cycle joint repeatability errors of one joint ~ N(μ, σ) per cycle (Table 4),
the laser tracker's per-measurement noise, the test load's mass and CG coordinates
~ N(nominal, σ) (configuration ``[load] mass_std_kg``, ``cg_offset_std_mm``; they act
through the joints' deflection under gravity, against a controller that compensates
for the nominal load, so they are structural zeros of a rigid robot). SALib draws unit
samples u (Saltelli's scheme on a scrambled Sobol' sequence; Morris trajectories); a
normal input takes the value mean + σ·Φ⁻¹(u). The per-cycle errors of one joint
(k points × n_cycles values) form one input: u picks one of :data:`REALISATIONS`
seeded realisations of the whole per-cycle sequence, so that a sample pair that shares
u shares the draws.

The robots are evaluated as the combined Monte Carlo evaluates them — the same error
models, the nominal controller with its stiffness compensation, deflection of each
actual robot, the batched kernels over robot variants, the real ISO evaluator — in
chunks on the sweep executor (:mod:`robometry.executor`). Estimators are SALib's
(first order: Saltelli et al. 2010; total: Jansen 1999), with SALib's bootstrap, here
evaluated for every characteristic at once (the bootstrap means as one matrix
product with the resampling counts, the same resamples SALib draws).

An input is a **structural zero** of an output when no evaluation that changes that
input alone changes the output by more than :data:`ROUNDOFF` (m or rad): the output
does not depend on it (tracker noise and the angles, say). An output that varies by
less than that over all evaluations is **constant** (RP without a per-cycle error
source). Both are reported as such (NaN here, ``null`` in JSON), never as S = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache, partial

import numpy as np

from robometry.analysis.montecarlo import attained_variants
from robometry.errors import InputError
from robometry.executor import Executor, Progress, chunk_slices, default_executor
from robometry.iso9283.pose import pose_accuracy_repeatability
from robometry.plausibility import require_memory
from robometry.robot.model import RobotModel
from robometry.simulation.errors import ErrorModel, TrackerNoise, parameter_unit
from robometry.simulation.virtual_robot import VirtualRobot
from robometry.spatial import MM, FloatArray, abc_from_rot
from robometry.stiffness import LoadVariants, Payload

CHARACTERISTICS = ("AP_P", "AP_x", "AP_y", "AP_z", "AP_a", "AP_b", "AP_c",
                   "RP_l", "RP_a", "RP_b", "RP_c")
"""The ISO 9283 pose characteristics analysed (clauses 7.2.1 and 7.2.2)."""
ANGULAR = frozenset({"AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c"})
MRAD = 1e-3
REALISATIONS = 4096
"""Seeded realisations of each per-cycle error sequence among which u chooses."""
ROUNDOFF = 1e-12
"""Changes below this [m or rad] are float round-off: the structural-zero tolerance."""
MORRIS_RANGE_SIGMA = 3.0
"""Morris levels span mean ± 3 σ of each normal input (the unit interval would reach ±∞)."""
_U_MIN = 1e-15  # keeps Φ⁻¹(u) finite for a sample on the edge of the unit cube


@dataclass(frozen=True)
class SensitivityInput:
    """One input of the global analysis: its name (``theta2``, ``k3``,
    ``repeatability4``, ``tracker``), group, and the mean and standard deviation of
    its normal error model in SI (for per-cycle inputs: of each cycle's value; mean
    0 and std 1 for the tracker, whose σ follows from its MPE and distance)."""

    name: str
    group: str
    mean: float
    std: float


def sensitivity_inputs(model: RobotModel, errors: ErrorModel, tracker: TrackerNoise | None,
                       payload: Payload | None = None) -> tuple[SensitivityInput, ...]:
    """Every error of ``errors`` with a positive standard deviation, as inputs:
    kinematic parameters (in the robot's parameter order), joint stiffnesses, each
    joint's per-cycle repeatability, the tracker noise, the test load's mass
    (``load_mass``) and CG coordinates in the flange frame (``load_cg_x`` … ``_z``)
    around ``payload``."""
    v0 = model.kinematic_vector()
    names = model.parameter_names
    out = [SensitivityInput(p, "kinematic", float(v0[names.index(p)]), errors.kinematic[p])
           for p in names if errors.kinematic.get(p, 0.0) > 0]
    if errors.stiffness_std is not None:
        out += [SensitivityInput(f"k{i + 1}", "stiffness", float(model.stiffness[i]), float(s))
                for i, s in enumerate(errors.stiffness_std)
                if np.isfinite(s) and s > 0 and np.isfinite(model.stiffness[i])]
    if errors.repeatability is not None:
        rep = errors.repeatability
        out += [SensitivityInput(f"repeatability{i + 1}", "repeatability", float(rep.mean_rad[i]),
                                 float(s)) for i, s in enumerate(rep.std_rad) if s > 0]
    if tracker is not None:
        out.append(SensitivityInput("tracker", "tracker", 0.0, 1.0))
    if errors.load is not None:
        mass, cg = (0.0, np.zeros(3)) if payload is None else (payload.mass_kg, payload.cg_m)
        if errors.load.mass_std_kg > 0:
            out.append(SensitivityInput("load_mass", "load", mass, errors.load.mass_std_kg))
        out += [SensitivityInput(f"load_cg_{axis}", "load", float(cg[i]),
                                 float(errors.load.cg_std_m[i]))
                for i, axis in enumerate("xyz") if errors.load.cg_std_m[i] > 0]
    if not out:
        raise InputError("global sensitivity needs at least one error input with a positive "
                         "standard deviation (errors.kinematic, .stiffness, .repeatability, "
                         "sensitivity.tracker_noise or load.mass_std_kg, .cg_offset_std_mm)")
    return tuple(out)


@lru_cache(maxsize=32)
def _realisations(seed: int, factor: int, shape: tuple[int, ...]) -> FloatArray:
    """Standard normal realisations (REALISATIONS, *shape) of per-cycle input ``factor``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(factor,)))
    return rng.standard_normal((REALISATIONS, *shape))


@dataclass(frozen=True)
class _Problem:
    """What a chunk needs to evaluate robots from unit samples (picklable)."""

    model: RobotModel
    T_command: FloatArray
    q_cmd: FloatArray
    payload: Payload | None
    n_cycles: int
    inputs: tuple[SensitivityInput, ...]
    repeatability_mean_rad: FloatArray | None
    tracker: TrackerNoise | None
    seed: int

    def evaluate(self, U: FloatArray) -> FloatArray:
        """Characteristics (C, 11, k) in SI of the robots of unit samples U (C, D)."""
        from scipy.special import ndtri  # type: ignore[import-untyped]  # lazy: start-up

        model, k, c = self.model, len(self.q_cmd), self.n_cycles
        U = np.clip(U, _U_MIN, 1.0 - _U_MIN)
        C, names = len(U), model.parameter_names
        V = np.repeat(model.kinematic_vector()[None], C, axis=0)
        K = np.repeat(model.stiffness[None], C, axis=0)
        eps = None if self.repeatability_mean_rad is None else \
            np.broadcast_to(self.repeatability_mean_rad, (C, k, c, model.n_joints)).copy()
        noise, loads = None, None
        if any(x.group == "load" for x in self.inputs):
            p0 = self.payload or Payload(0.0)
            loads = LoadVariants(np.full(C, p0.mass_kg), np.repeat(p0.cg_m[None], C, axis=0))
        for j, x in enumerate(self.inputs):
            u = U[:, j]
            if x.group in ("kinematic", "stiffness", "load"):
                value = x.mean + x.std * ndtri(u)
                if x.group == "kinematic":
                    V[:, names.index(x.name)] = value
                elif x.group == "stiffness":
                    K[:, int(x.name[1:]) - 1] = value
                else:
                    assert loads is not None
                    if x.name == "load_mass":
                        loads.mass_kg[:] = value
                    else:
                        loads.cg_m[:, "xyz".index(x.name[-1])] = value
                continue
            pick = np.minimum((u * REALISATIONS).astype(np.intp), REALISATIONS - 1)
            if x.group == "repeatability":
                assert eps is not None
                z = _realisations(self.seed, j, (k, c))[pick]
                eps[..., int(x.name[len("repeatability"):]) - 1] += x.std * z
            else:
                noise = _realisations(self.seed, j, (k, c, 3))[pick]
        if np.any(K[np.isfinite(K)] <= 0):
            raise InputError("a drawn joint stiffness is not positive: the stiffness standard "
                             "deviations are too large for a normal model; reduce them")
        if loads is not None and np.any(loads.mass_kg < 0):
            raise InputError("a drawn load mass is negative: load.mass_std_kg is too large "
                             "for a normal model; reduce it")
        T = attained_variants(model, self.q_cmd, V, K, eps, self.payload, c, loads)
        p = T[..., :3, 3]
        if self.tracker is not None and noise is not None:
            p = self.tracker.apply(p, noise)
        abc, cmd_abc = abc_from_rot(T[..., :3, :3]), abc_from_rot(self.T_command[:, :3, :3])
        acc, rep = pose_accuracy_repeatability(p, self.T_command[:, :3, 3], abc, cmd_abc)
        assert acc.AP_abc is not None and rep.RP_abc is not None
        return np.concatenate([acc.AP_P[:, None], np.moveaxis(acc.AP_xyz, -1, 1),
                               np.moveaxis(acc.AP_abc, -1, 1), rep.RP_l[:, None],
                               np.moveaxis(rep.RP_abc, -1, 1)], axis=1)


def _evaluate_chunk(problem: _Problem, U: FloatArray) -> FloatArray:
    return problem.evaluate(U)


def _problem(model: RobotModel, T_command: FloatArray, errors: ErrorModel,
             rng: np.random.Generator, seed_q: FloatArray | None, payload: Payload | None,
             n_cycles: int, tracker: TrackerNoise | None) -> _Problem:
    inputs = sensitivity_inputs(model, errors, tracker, payload)
    per_cycle = any(x.group in ("repeatability", "tracker") for x in inputs)
    rep = errors.repeatability
    q_cmd = VirtualRobot(model, model, payload).joint_commands(T_command, seed_q)
    return _Problem(model, T_command, q_cmd, payload, n_cycles if per_cycle else 2, inputs,
                    None if rep is None else rep.mean_rad, tracker,
                    int(rng.integers(2**63)))


def _run(problem: _Problem, U: FloatArray, chunk: int, executor: Executor | None,
         progress: Progress | None) -> FloatArray:
    """Characteristics (rows, 11, k) in SI of every sample row, in row order."""
    slices = chunk_slices(len(U), chunk)
    parts = (executor or default_executor()).map(
        partial(_evaluate_chunk, problem), (U[sl] for sl in slices),
        [sl.stop - sl.start for sl in slices], progress)
    return np.concatenate(parts)


def characteristic_scale(characteristic: str) -> float:
    """File unit of a characteristic in SI: mm for positions, mrad for angles."""
    return MRAD if characteristic in ANGULAR else MM


def _salib_problem(inputs: tuple[SensitivityInput, ...], bounds: tuple[float, float]
                   ) -> dict[str, object]:
    return {"num_vars": len(inputs), "names": [x.name for x in inputs],
            "bounds": [list(bounds)] * len(inputs)}


def saltelli_sample(D: int, N: int, rng: np.random.Generator) -> FloatArray:
    """Saltelli's scheme without second order on the unit cube, (N (D + 2), D): per base
    sample i the rows A_i, AB_i^(1) … AB_i^(D) (A_i with input j from B_i), B_i, where
    [A | B] is a scrambled Sobol' sequence of dimension 2D drawn from ``rng``. The same
    matrix, bit for bit, as ``SALib.sample.sobol.sample(..., calc_second_order=False,
    scramble=True, seed=rng)`` on unit bounds, built without its loop over rows."""
    from scipy.stats import qmc  # type: ignore[import-untyped]

    base = qmc.Sobol(d=2 * D, scramble=True, seed=rng).random(N)
    A, B = base[:, :D], base[:, D:]
    rows = np.repeat(A[:, None, :], D + 2, axis=1)  # (N, D + 2, D)
    j = np.arange(D)
    rows[:, 1 + j, j] = B
    rows[:, -1] = B
    out: FloatArray = rows.reshape(-1, D)
    return out


@dataclass(frozen=True)
class SobolResult:
    """First-order and total Sobol' indices (11 characteristics, k points, D inputs),
    with bootstrap half-widths at ``conf_level``; NaN where ``structural`` (the output
    does not depend on the input) or ``constant`` (the output does not vary).
    ``convergence_N`` (L,) base sample counts and ``convergence_S1`` / ``_ST`` (L, 11,
    k, D) the indices from the first N/4, N/2 and N base samples; ``output_std`` (11, k)
    the spread of each characteristic over all evaluations [m or rad]."""

    points: tuple[str, ...]
    inputs: tuple[SensitivityInput, ...]
    N: int
    S1: FloatArray
    S1_conf: FloatArray
    ST: FloatArray
    ST_conf: FloatArray
    structural: np.ndarray
    constant: np.ndarray
    output_std: FloatArray
    convergence_N: tuple[int, ...]
    convergence_S1: FloatArray
    convergence_ST: FloatArray
    settings: dict[str, object] = field(default_factory=dict)

    @property
    def evaluations(self) -> int:
        """Robots simulated: N (D + 2) (Saltelli's scheme without second order)."""
        return self.N * (len(self.inputs) + 2)


def check_samples(method: str, n: int) -> None:
    """Refuse a sample count the method cannot use: Sobol' needs a power of two of at
    least 16 (N/4 for the convergence record), Morris at least 2 trajectories."""
    if method == "sobol" and (n < 16 or n & (n - 1)):
        raise InputError(f"--samples {n}: Sobol' samples must be a power of two of at least "
                         "16 (the Sobol' sequence is balanced only then), e.g. 1024 or 4096")
    if method == "morris" and n < 2:
        raise InputError(f"--samples {n}: Morris screening needs at least 2 trajectories")


def _sobol_indices(Y: FloatArray, D: int, rng: np.random.Generator, num_resamples: int,
                   conf_level: float) -> tuple[FloatArray, ...]:
    """SALib's Sobol' estimators and bootstrap (``SALib.analyze.sobol.analyze``, no
    second order) for M outputs and D inputs at once: Y (N (D + 2), M) in SALib's row
    order → S1, S1_conf, ST, ST_conf (M, D). Outputs are normalised as SALib does;
    S1 = mean(B (AB_j − A)) / var (Saltelli et al. 2010), ST = mean((A − AB_j)²) / 2 var
    (Jansen 1999), var that of A and B together; the bootstrap resamples the base
    samples as SALib does (the same draws from ``rng``) and takes every resample's
    means as one matrix product with its counts."""
    from scipy.special import ndtri  # lazy: start-up

    N = len(Y) // (D + 2)
    Y = (Y - Y.mean(axis=0)) / np.where(Y.std(axis=0) > 0, Y.std(axis=0), 1.0)
    Yr = Y.reshape(N, D + 2, -1)
    A, AB, B = Yr[:, 0], Yr[:, 1:-1], Yr[:, -1]  # (N, M), (N, D, M), (N, M)
    first = B[:, None] * (AB - A[:, None])  # (N, D, M)
    total = (A[:, None] - AB) ** 2
    var = np.var(np.concatenate([A, B]), axis=0)  # (M,)
    varies = var > np.finfo(float).eps  # SALib's indices of a constant output are 0

    def ratio(x: FloatArray) -> FloatArray:  # (D, M)
        out: FloatArray = np.divide(x, var, out=np.zeros_like(x), where=varies)
        return out

    S1, ST = ratio(first.mean(axis=0)), ratio(0.5 * total.mean(axis=0))
    r = rng.integers(N, size=(N, num_resamples))
    W = np.zeros((num_resamples, N))
    np.add.at(W, (np.tile(np.arange(num_resamples), N), r.ravel()), 1.0)

    def mean(x: FloatArray) -> FloatArray:  # the resamples' means (R, ...) of x (N, ...)
        return (W @ x.reshape(N, -1)).reshape(num_resamples, *x.shape[1:]) / N

    var_r = 0.5 * (mean(A * A) + mean(B * B)) - (0.5 * (mean(A) + mean(B))) ** 2  # (R, M)
    safe = np.where(var_r > np.finfo(float).eps, var_r, np.inf)[:, None]
    S1_r, ST_r = mean(first) / safe, 0.5 * mean(total) / safe
    Z = ndtri(0.5 + conf_level / 2)
    return (S1.T, Z * S1_r.std(axis=0, ddof=1).T, ST.T, Z * ST_r.std(axis=0, ddof=1).T)


def _invariance(Y: FloatArray, D: int) -> tuple[np.ndarray, np.ndarray]:
    """Structural zeros (M, D) — no change of one input alone moves the output by more
    than ROUNDOFF — and constant outputs (M,), from Y (N (D + 2), M) in SI."""
    Yr = Y.reshape(-1, D + 2, Y.shape[-1])
    step = np.abs(Yr[:, 1:-1] - Yr[:, :1]).max(axis=0)  # (D, M)
    constant = np.ptp(Y, axis=0) <= ROUNDOFF
    return (step <= ROUNDOFF).T | constant[:, None], constant


def sobol_sensitivity(
    model: RobotModel, T_command: FloatArray, errors: ErrorModel, rng: np.random.Generator, *,
    point_names: tuple[str, ...], samples: int = 1024, seed_q: FloatArray | None = None,
    payload: Payload | None = None, n_cycles: int = 30, tracker: TrackerNoise | None = None,
    num_resamples: int = 100, conf_level: float = 0.95, chunk: int = 1024,
    executor: Executor | None = None, progress: Progress | None = None,
) -> SobolResult:
    """Sobol' indices S1 and ST of every ISO pose characteristic (:data:`CHARACTERISTICS`)
    at every command pose (k, 4, 4) over every error of ``errors`` (and ``tracker``).

    ``samples`` N (a power of two, for the balance of the Sobol' sequence) base samples
    give N (D + 2) robots, each running the ISO pose test (``n_cycles`` cycles; 2 when
    no input varies from cycle to cycle, as the OAT sensitivity does), ``chunk`` robots
    at a time on ``executor``. Memory per chunk: about 0.35 kB per robot pose (50 MB for
    1024 robots × 5 points × 30 cycles), plus the cached per-cycle realisations
    (4096 × k × n_cycles × 8 B per per-cycle input and process).
    """
    check_samples("sobol", samples)
    problem = _problem(model, T_command, errors, rng, seed_q, payload, n_cycles, tracker)
    D = len(problem.inputs)
    M = len(CHARACTERISTICS) * len(point_names)
    require_memory(f"Sobol' samples N = {samples}", 8.0 * samples * (D + 2) * (D + 4 * M),
                   f"the sample matrix and the outputs, N (D + 2) rows × (D + 4 × {M}) "
                   "float64 values with the analysis' temporaries")
    U = saltelli_sample(D, samples, rng)
    Y = _run(problem, U, chunk, executor, progress).reshape(len(U), -1)  # (rows, 11 k)
    k = len(point_names)
    scale = np.repeat([characteristic_scale(c) for c in CHARACTERISTICS], k)
    structural, constant = _invariance(Y, D)
    levels = (samples // 4, samples // 2, samples)
    found = [_sobol_indices(Y[: n * (D + 2)] / scale, D, rng, num_resamples, conf_level)
             for n in levels]
    shape = (len(CHARACTERISTICS), k, D)

    def tidy(x: FloatArray) -> FloatArray:
        return np.where(structural, np.nan, x).reshape(shape)

    S1, S1_conf, ST, ST_conf = (tidy(x) for x in found[-1])
    return SobolResult(
        points=point_names, inputs=problem.inputs, N=samples, S1=S1, S1_conf=S1_conf, ST=ST,
        ST_conf=ST_conf, structural=structural.reshape(shape),
        constant=constant.reshape(shape[:2]), output_std=Y.std(axis=0).reshape(shape[:2]),
        convergence_N=levels, convergence_S1=np.stack([tidy(f[0]) for f in found]),
        convergence_ST=np.stack([tidy(f[2]) for f in found]),
        settings=_settings(problem, errors, num_resamples, conf_level))


def _settings(problem: _Problem, errors: ErrorModel, num_resamples: int, conf_level: float
              ) -> dict[str, object]:
    return {"n_cycles": problem.n_cycles, "bootstrap_resamples": num_resamples,
            "conf_level": conf_level, "realisations_per_cycle_input": REALISATIONS,
            "payload_kg": 0.0 if problem.payload is None else problem.payload.mass_kg,
            "tracker_noise": None if problem.tracker is None else {
                "mpe_constant_m": problem.tracker.mpe_constant_m,
                "mpe_per_metre": problem.tracker.mpe_per_metre,
                "coverage_k": problem.tracker.coverage_k},
            "sources": dict(errors.sources)}


@dataclass(frozen=True)
class MorrisResult:
    """Morris elementary effects (11 characteristics, k points, D inputs) per σ of each
    input, in SI (m or rad per σ): mean ``mu``, mean of absolute values ``mu_star``
    with its bootstrap half-width, standard deviation ``sigma``; NaN where
    ``structural`` or ``constant`` as in :class:`SobolResult`."""

    points: tuple[str, ...]
    inputs: tuple[SensitivityInput, ...]
    trajectories: int
    mu: FloatArray
    mu_star: FloatArray
    mu_star_conf: FloatArray
    sigma: FloatArray
    structural: np.ndarray
    constant: np.ndarray
    settings: dict[str, object] = field(default_factory=dict)


def morris_screening(
    model: RobotModel, T_command: FloatArray, errors: ErrorModel, rng: np.random.Generator, *,
    point_names: tuple[str, ...], trajectories: int = 20, num_levels: int = 4,
    seed_q: FloatArray | None = None, payload: Payload | None = None, n_cycles: int = 30,
    tracker: TrackerNoise | None = None, num_resamples: int = 100, conf_level: float = 0.95,
    chunk: int = 1024, executor: Executor | None = None, progress: Progress | None = None,
) -> MorrisResult:
    """Morris screening (SALib) of the same inputs and outputs as
    :func:`sobol_sensitivity`: ``trajectories`` × (D + 1) robots, each input moved over
    ``num_levels`` levels spanning ±:data:`MORRIS_RANGE_SIGMA` σ."""
    from SALib.analyze.morris import analyze
    from SALib.sample.morris import sample
    from scipy.special import ndtr

    check_samples("morris", trajectories)
    problem = _problem(model, T_command, errors, rng, seed_q, payload, n_cycles, tracker)
    D = len(problem.inputs)
    salib = _salib_problem(problem.inputs, (-MORRIS_RANGE_SIGMA, MORRIS_RANGE_SIGMA))
    Zs = sample(salib, trajectories, num_levels=num_levels, seed=rng)  # z-scores
    Y = _run(problem, ndtr(Zs), chunk, executor, progress).reshape(len(Zs), -1)
    k = len(point_names)
    shape = (len(CHARACTERISTICS), k, D)
    # which input each step of a trajectory moves, and how much the outputs moved
    Zt = Zs.reshape(trajectories, D + 1, D)
    moved = np.argmax(np.diff(Zt, axis=1) != 0, axis=2)  # (T, D)
    dY = np.abs(np.diff(Y.reshape(trajectories, D + 1, -1), axis=1))  # (T, D, M)
    step = np.zeros((D, Y.shape[1]))
    for t in range(trajectories):
        step[moved[t]] = np.maximum(step[moved[t]], dY[t])
    constant = np.ptp(Y, axis=0) <= ROUNDOFF
    structural = (step <= ROUNDOFF).T | constant[:, None]
    seed = int(rng.integers(2**31))
    stats = {key: np.empty((Y.shape[1], D)) for key in ("mu", "mu_star", "mu_star_conf",
                                                        "sigma")}
    for m in range(Y.shape[1]):
        r = analyze(salib, Zs, Y[:, m], num_resamples=num_resamples, conf_level=conf_level,
                    num_levels=num_levels, seed=seed)
        for key, values in stats.items():  # SALib's effects are per unit of the range
            values[m] = np.asarray(r[key]) / (2.0 * MORRIS_RANGE_SIGMA)

    def tidy(x: FloatArray) -> FloatArray:
        return np.where(structural, np.nan, x).reshape(shape)

    return MorrisResult(point_names, problem.inputs, trajectories, tidy(stats["mu"]),
                        tidy(stats["mu_star"]), tidy(stats["mu_star_conf"]),
                        tidy(stats["sigma"]), structural.reshape(shape),
                        constant.reshape(shape[:2]),
                        _settings(problem, errors, num_resamples, conf_level))


def input_unit(x: SensitivityInput) -> tuple[str, float]:
    """File unit of an input's mean and std and its size in SI."""
    if x.group == "kinematic":
        return parameter_unit(x.name)
    if x.group == "stiffness":
        return "N*m/rad", 1.0
    if x.group == "repeatability":
        return "mrad", MRAD
    if x.group == "load":
        return ("kg", 1.0) if x.name == "load_mass" else ("mm", MM)
    return "1 (standard normal; σ from the tracker's MPE)", 1.0


def _inputs_json(inputs: tuple[SensitivityInput, ...]) -> dict[str, object]:
    out: dict[str, object] = {}
    for x in inputs:
        unit, size = input_unit(x)
        out[x.name] = {"group": x.group, "distribution": "normal", "mean": x.mean / size,
                       "std": x.std / size, "unit": unit,
                       **({"per_cycle": True} if x.group in ("repeatability", "tracker")
                          else {})}
    return out


def _zeros_json(points: tuple[str, ...], inputs: tuple[SensitivityInput, ...],
                structural: np.ndarray, constant: np.ndarray) -> dict[str, object]:
    return {
        "structural_zeros": {c: {p: [x.name for j, x in enumerate(inputs)
                                     if structural[m, i, j] and not constant[m, i]]
                                 for i, p in enumerate(points)}
                             for m, c in enumerate(CHARACTERISTICS)},
        "constant_outputs": {c: [p for i, p in enumerate(points) if constant[m, i]]
                             for m, c in enumerate(CHARACTERISTICS)},
    }


def _value(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def sobol_json(r: SobolResult) -> dict[str, object]:
    """The indices as JSON-ready data: ``sobol.<characteristic>.<point>.<input>`` =
    {S1, S1_conf, ST, ST_conf} (``null`` for structural zeros and constant outputs),
    the sample counts, ΣS1 per output, the output spreads [mm, mrad] and the
    convergence record (the indices at N/4, N/2, N)."""
    C, P = CHARACTERISTICS, r.points

    def per_output(f: object) -> dict[str, object]:
        return {c: {p: f(m, i) for i, p in enumerate(P)} for m, c in enumerate(C)}  # type: ignore[operator]

    return {
        "method": "sobol",
        "samples": {"N": r.N, "inputs": len(r.inputs), "evaluations": r.evaluations,
                    "sampling": "Saltelli's scheme on a scrambled Sobol' sequence (SALib), "
                                "first-order and total indices (no second order)"},
        "estimators": {"S1": "Saltelli et al. (2010), as SALib computes it",
                       "ST": "Jansen (1999), as SALib computes it",
                       "conf": f"bootstrap half-width at {r.settings['conf_level']:.0%} "
                               f"({r.settings['bootstrap_resamples']} resamples)"},
        "points": list(P),
        "characteristics": {c: "mrad" if c in ANGULAR else "mm" for c in C},
        "inputs": _inputs_json(r.inputs),
        "sobol": per_output(lambda m, i: {
            x.name: {"S1": _value(r.S1[m, i, j]), "S1_conf": _value(r.S1_conf[m, i, j]),
                     "ST": _value(r.ST[m, i, j]), "ST_conf": _value(r.ST_conf[m, i, j])}
            for j, x in enumerate(r.inputs)}),
        "sum_S1": per_output(lambda m, i: None if r.constant[m, i] else
                             float(np.nansum(r.S1[m, i]))),
        "output_std": per_output(
            lambda m, i: float(r.output_std[m, i] / characteristic_scale(C[m]))),
        "convergence": {"N": list(r.convergence_N), "sobol": per_output(lambda m, i: {
            x.name: {"S1": [_value(v) for v in r.convergence_S1[:, m, i, j]],
                     "ST": [_value(v) for v in r.convergence_ST[:, m, i, j]]}
            for j, x in enumerate(r.inputs)})},
        **_zeros_json(P, r.inputs, r.structural, r.constant),
        "settings": r.settings,
        "notes": {"null": "structural zero (no change of this input alone moved the output by "
                          f"more than {ROUNDOFF:g} m or rad: see structural_zeros) or constant "
                          "output (see constant_outputs)",
                  "per_cycle": "a per-cycle input is the whole sequence of its per-cycle "
                               f"draws, one of {REALISATIONS} seeded realisations"},
    }


def morris_json(r: MorrisResult) -> dict[str, object]:
    """Morris statistics as JSON-ready data: ``morris.<characteristic>.<point>.<input>``
    = {mu_star, mu_star_conf, mu, sigma} in mm or mrad per σ of the input."""
    C, P = CHARACTERISTICS, r.points
    return {
        "method": "morris",
        "samples": {"trajectories": r.trajectories, "inputs": len(r.inputs),
                    "evaluations": r.trajectories * (len(r.inputs) + 1),
                    "levels_sigma": [-MORRIS_RANGE_SIGMA, MORRIS_RANGE_SIGMA]},
        "points": list(P),
        "characteristics": {c: ("mrad" if c in ANGULAR else "mm") + " per sigma of the input"
                            for c in C},
        "inputs": _inputs_json(r.inputs),
        "morris": {c: {p: {x.name: {
            key: _value(getattr(r, key)[m, i, j] / characteristic_scale(c))
            for key in ("mu_star", "mu_star_conf", "mu", "sigma")}
            for j, x in enumerate(r.inputs)} for i, p in enumerate(P)}
            for m, c in enumerate(C)},
        **_zeros_json(P, r.inputs, r.structural, r.constant),
        "settings": r.settings,
    }


def _reason(structural: bool, constant: bool) -> str:
    return "constant output" if constant else ("structural zero" if structural else "")


def sobol_rows(r: SobolResult) -> list[dict[str, object]]:
    """Tidy rows (characteristic, point, input, group, S1, S1_conf, ST, ST_conf,
    structural_zero, reason) for CSV."""
    return [{"characteristic": c, "point": p, "input": x.name, "group": x.group,
             "S1": _value(r.S1[m, i, j]), "S1_conf": _value(r.S1_conf[m, i, j]),
             "ST": _value(r.ST[m, i, j]), "ST_conf": _value(r.ST_conf[m, i, j]),
             "structural_zero": bool(r.structural[m, i, j] and not r.constant[m, i]),
             "reason": _reason(bool(r.structural[m, i, j]), bool(r.constant[m, i]))}
            for m, c in enumerate(CHARACTERISTICS) for i, p in enumerate(r.points)
            for j, x in enumerate(r.inputs)]


def morris_rows(r: MorrisResult) -> list[dict[str, object]]:
    """Tidy rows (characteristic, point, input, group, unit, mu_star, mu_star_conf, mu,
    sigma, structural_zero, reason) for CSV; effects per σ of the input."""
    return [{"characteristic": c, "point": p, "input": x.name, "group": x.group,
             "unit": ("mrad" if c in ANGULAR else "mm") + "/sigma",
             **{key: _value(getattr(r, key)[m, i, j] / characteristic_scale(c))
                for key in ("mu_star", "mu_star_conf", "mu", "sigma")},
             "structural_zero": bool(r.structural[m, i, j] and not r.constant[m, i]),
             "reason": _reason(bool(r.structural[m, i, j]), bool(r.constant[m, i]))}
            for m, c in enumerate(CHARACTERISTICS) for i, p in enumerate(r.points)
            for j, x in enumerate(r.inputs)]
