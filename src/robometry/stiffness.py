"""Joint stiffness: the virtual joint model (VJM) with rigid links (paper Sec. 3.2, 4.2).

Gravity acts on every link's mass at its centre of gravity (carried with its link)
and on the test load at its CG offset in the flange frame. The joint torques
τ = Σ_i J_i(q)ᵀ m_i g deflect the joints by Δθ = K⁻¹ τ. A controller that knows a
stiffness model compensates by commanding q − Δθ_controller(q); any error in its
model leaves a residual joint error and so a residual pose error.

Joints with unknown stiffness (NaN, e.g. ABB joint 1 in paper Table 5) are treated
as rigid: the paper argues that joint 1 of a floor-mounted arm carries no gravity
torque about its vertical axis.

Units: N·m, rad, N·m/rad, kg, m, m/s².
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from robometry.errors import InputError
from robometry.kinematics import _kernels
from robometry.kinematics.fk import (
    ChainConstants,
    as_joint_batch,
    chain_constants_batch,
    kernel_constants,
    row_tails,
)
from robometry.kinematics.jacobian import geometric_jacobian
from robometry.robot.model import RobotModel
from robometry.spatial import FloatArray

STANDARD_GRAVITY_M_S2 = 9.80665


def _default_gravity() -> FloatArray:
    return np.array([0.0, 0.0, -STANDARD_GRAVITY_M_S2])


@dataclass(frozen=True)
class Payload:
    """A test load: mass [kg] with its centre of gravity in the flange frame [m].

    ISO 9283 Annex A gives axial and radial CG offsets per load category; the seed
    paper uses 5 kg at 60 mm axial and 30 mm radial, i.e. ``cg_m = (0.03, 0, 0.06)``.
    """

    mass_kg: float
    cg_m: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        cg = np.asarray(self.cg_m, dtype=np.float64)
        if not (np.isfinite(self.mass_kg) and self.mass_kg >= 0):
            raise InputError(f"load mass must be zero or positive (kg), got {self.mass_kg}")
        if cg.shape != (3,) or not np.all(np.isfinite(cg)):
            raise InputError(f"load CG offset must be three finite numbers, got {self.cg_m!r}")
        object.__setattr__(self, "cg_m", cg)


@dataclass(frozen=True)
class LoadVariants:
    """One test load per robot variant (a load drawn with its errors): masses (R,) [kg]
    and centres of gravity (R, 3) [m] in the flange frame."""

    mass_kg: FloatArray
    cg_m: FloatArray


def gravity_torques(
    model: RobotModel, q: ArrayLike, payload: Payload | None = None,
    gravity_m_s2: ArrayLike | None = None, kinematic_vectors: ArrayLike | None = None,
) -> FloatArray:
    """Joint torques (..., n) [N·m] that gravity exerts on the joints at q (..., n)
    (for a prismatic joint the generalised force along its axis [N]).

    ``gravity_m_s2`` is the gravity vector in the base frame (default straight down
    the base z axis). The torque about joint j is z_j · Σ_{i ≥ j} (c_i − o_j) × m_i g
    over the links i that joint j carries, plus the load on the last link; a prismatic
    joint j carries z_j · Σ_{i ≥ j} m_i g (fused
    kernel, :func:`robometry.kinematics._kernels.gravity_torques_mdh`).
    ``kinematic_vectors`` (R, P): R variants of the model, q (R, ..., n), as in ``fk``.
    """
    qa = np.asarray(q, dtype=np.float64)
    setup = _gravity_setup(model, kernel_constants(model, qa, kinematic_vectors), payload,
                           gravity_m_s2, kinematic_vectors)
    qb, lead = as_joint_batch(model, qa)
    return _gravity(setup, qb).reshape(*lead, model.n_joints)


@dataclass(frozen=True)
class _GravitySetup:
    """What the gravity kernel needs besides the joints: chain constants with a robot
    axis, link CoGs (R, n, 3) and load point (R, 3) in the MDH link frames, load mass,
    gravity (3,), link masses (n,)."""

    c: ChainConstants
    cog: FloatArray
    load_mass: float | FloatArray
    load_point: FloatArray
    g: FloatArray
    link_mass: FloatArray


def _gravity_setup(model: RobotModel, c: ChainConstants, payload: Payload | None,
                   gravity_m_s2: ArrayLike | None, kinematic_vectors: ArrayLike | None,
                   loads: LoadVariants | None = None) -> _GravitySetup:
    g = _default_gravity() if gravity_m_s2 is None else np.asarray(gravity_m_s2, np.float64)
    R, n = c.offset.shape
    # a fresh C array always: a read-only view would compile a second specialisation
    cog = np.array(np.broadcast_to(model.link_cog, (R, n, 3)), order="C")
    if model.convention == "dh":
        # A D-H link frame is the MDH frame of the same joint times its row's Tx·Rx·Ry.
        V = np.atleast_2d(model.kinematic_vector() if kinematic_vectors is None
                          else np.asarray(kinematic_vectors, dtype=np.float64))
        J = V[:, : 5 * n].reshape(R, n, 5)
        tails = row_tails(J[..., 2], J[..., 3], J[..., 4])
        cog = np.einsum("rnij,nj->rni", tails[..., :3, :3], model.link_cog) + tails[..., :3, 3]
    load_mass: float | FloatArray = 0.0 if payload is None else payload.mass_kg
    load_cg = np.zeros(3) if payload is None else payload.cg_m
    if loads is not None:
        load_mass, load_cg = loads.mass_kg, loads.cg_m
    load_point = np.einsum("rij,rj->ri" if np.ndim(load_cg) == 2 else "rij,j->ri",
                           c.flange[:, :3, :3], load_cg) + c.flange[:, :3, 3]
    return _GravitySetup(c, np.ascontiguousarray(cog), load_mass,
                         np.ascontiguousarray(load_point), g, model.link_mass)


def _gravity(s: _GravitySetup, qb: FloatArray) -> FloatArray:
    """Joint torques (N, n) at joints qb (N, n), C-contiguous, R equal robot blocks. A
    load mass per robot takes a second kernel call: the torques are linear in it."""
    c, out = s.c, np.empty_like(qb)
    per_robot = np.ndim(s.load_mass) > 0
    _kernels.gravity_torques_mdh(qb, c.offset, c.M, c.pA, c.slide, c.base, s.link_mass, s.cog,
                                 0.0 if per_robot else s.load_mass, s.load_point, s.g, out)
    if per_robot:
        unit = np.empty_like(qb)  # 1 kg at each robot's load point, massless links
        _kernels.gravity_torques_mdh(qb, c.offset, c.M, c.pA, c.slide, c.base,
                                     np.zeros_like(s.link_mass), s.cog, 1.0, s.load_point,
                                     s.g, unit)
        out += np.repeat(s.load_mass, len(qb) // len(s.load_point))[:, None] * unit
    return out


def compliance(stiffness_nm_per_rad: ArrayLike) -> FloatArray:
    """Joint compliances 1/k [rad/(N·m)]; unknown (NaN) or infinite stiffness → 0 (rigid)."""
    k = np.asarray(stiffness_nm_per_rad, dtype=np.float64)
    if np.any(k <= 0):
        raise InputError(f"joint stiffness must be positive (N·m/rad), got {k.tolist()}")
    return np.where(np.isfinite(k), 1.0 / np.where(np.isfinite(k), k, 1.0), 0.0)


def joint_deflection(
    model: RobotModel, q: ArrayLike, payload: Payload | None = None,
    stiffness_nm_per_rad: ArrayLike | None = None, gravity_m_s2: ArrayLike | None = None,
    kinematic_vectors: ArrayLike | None = None,
) -> FloatArray:
    """Joint deflections Δθ = K⁻¹ τ (..., n) [rad] under gravity and the load.

    ``stiffness_nm_per_rad`` (n,) overrides the model's stiffness means. For R
    variants (``kinematic_vectors`` (R, P), q (R, ..., n)) it may be (R, n): one
    stiffness per variant.
    """
    k = np.asarray(model.stiffness if stiffness_nm_per_rad is None else stiffness_nm_per_rad,
                   dtype=np.float64)
    tau = gravity_torques(model, q, payload, gravity_m_s2, kinematic_vectors)
    c = compliance(k)
    if c.ndim == 2:  # one row per variant: broadcast over the variant's own batch
        c = c.reshape(c.shape[0], *([1] * (tau.ndim - 2)), c.shape[1])
    # in place where the shapes allow: the torques are a fresh array (saves a large one)
    in_place = np.broadcast_shapes(tau.shape, c.shape) == tau.shape
    deflection: FloatArray = np.multiply(c, tau, out=tau if in_place else None)
    return deflection


def compensated_command(
    controller: RobotModel, q_target: ArrayLike, payload: Payload | None = None,
    gravity_m_s2: ArrayLike | None = None,
) -> FloatArray:
    """Joint command (..., n) [rad] that, by the controller's own stiffness model,
    deflects into ``q_target``. The robot settles where q = q_command + Δθ(q), so
    reaching q_target needs q_command = q_target − Δθ_controller(q_target)."""
    q_target = np.asarray(q_target, dtype=np.float64)
    return q_target - joint_deflection(controller, q_target, payload, gravity_m_s2=gravity_m_s2)


def deflected(
    robot: RobotModel, q_command: ArrayLike, payload: Payload | None = None,
    gravity_m_s2: ArrayLike | None = None, iterations: int = 4, *,
    stiffness_nm_per_rad: ArrayLike | None = None, kinematic_vectors: ArrayLike | None = None,
    q_start: ArrayLike | None = None,
) -> FloatArray:
    """Attained joint angles (..., n) [rad] of a compliant robot commanded to
    ``q_command``: the static equilibrium q = q_command + Δθ(q), by fixed-point
    iteration (the map contracts by about |∂Δθ/∂q| ~ 1e-4, so four steps reach
    float precision). ``q_start`` (default ``q_command``) is where the iteration
    starts: a start closer to the equilibrium needs fewer steps. Variants as in
    :func:`joint_deflection`."""
    q_command = np.asarray(q_command, dtype=np.float64)
    q = q_command.copy() if q_start is None else np.asarray(q_start, dtype=np.float64)
    for _ in range(iterations):
        step = joint_deflection(robot, q, payload, stiffness_nm_per_rad, gravity_m_s2,
                                kinematic_vectors)
        in_place = np.broadcast_shapes(step.shape, q_command.shape) == step.shape
        q = np.add(q_command, step, out=step if in_place else None)
    return q


DIFFERENCE_STEP = 1e-6
"""Forward-difference step [rad, m] of the deflection Jacobian in :func:`deflected_cycles`."""


def deflected_cycles(
    robot: RobotModel, q_command: ArrayLike, payload: Payload | None = None, *,
    stiffness_nm_per_rad: ArrayLike, kinematic_vectors: ArrayLike,
    loads: LoadVariants | None = None,
) -> FloatArray:
    """The equilibria of :func:`deflected` for R robot variants whose commands
    ``q_command`` (R, ..., n_cycles, n) [rad] scatter from cycle to cycle by small joint
    errors around each pose, with one gravity evaluation per cycle instead of four:

    1. the equilibrium q̄ of each pose's mean command c̄ (over the cycles), by four
       fixed-point steps as :func:`deflected`;
    2. the deflection Jacobian D = ∂Δθ/∂q there, by forward differences;
    3. each cycle predicted by the linearised equilibrium q₀ = q̄ + (I − D)⁻¹ (c − c̄)
       ((I − D)⁻¹ by its Neumann series to D³);
    4. and corrected by one Newton step with that Jacobian,
       q = q₀ + (I − D)⁻¹ (c + Δθ(q₀) − q₀).

    The prediction errs by the second order of the scatter δ, |Δθ''| δ² / 2 (3e-9 rad for
    the ABB IRB 1410's 1 mrad deflections and 2 mrad scatter); the Newton step shrinks
    that by |D(q) − D| ~ |Δθ''| δ (2e-6), to ~1e-14 rad, the residual of four fixed-point
    steps (~1e-13 rad for cycles 6 mrad apart). ``stiffness_nm_per_rad`` (R, n) and
    ``kinematic_vectors`` (R, P) per variant as in :func:`joint_deflection`; ``loads``
    a load per variant (else ``payload`` for all)."""
    qc = np.asarray(q_command, dtype=np.float64)
    V = np.asarray(kinematic_vectors, dtype=np.float64)
    R, n = len(V), robot.n_joints
    setup = _gravity_setup(robot, chain_constants_batch(robot, V), payload, None, V, loads)
    comp = compliance(stiffness_nm_per_rad)

    def dtheta(q: FloatArray) -> FloatArray:
        tau = _gravity(setup, np.ascontiguousarray(q.reshape(-1, n))).reshape(q.shape)
        out: FloatArray = comp.reshape(R, *([1] * (q.ndim - 2)), n) * tau
        return out

    c_mean = np.full(qc.shape[-2], 1.0 / qc.shape[-2]) @ qc  # (matmul: a fast mean)
    q_mean = c_mean.copy()
    for _ in range(4):
        q_mean = c_mean + dtheta(q_mean)
    d0 = dtheta(q_mean)
    # Dᵀ[..., j, i] = ∂Δθ_i/∂q_j; row vectors times (I − D)ᵀ⁻¹ = I + Dᵀ + Dᵀ² + Dᵀ³ + …
    # (|D| ~ 1e-3: the terms left out are ~1e-12); every operand C-contiguous for matmul
    D_T = (dtheta(q_mean[..., None, :] + DIFFERENCE_STEP * np.eye(n)) - d0[..., None, :]) \
        / DIFFERENCE_STEP
    D2_T = D_T @ D_T
    A_T = np.eye(n) + D_T + D2_T + D2_T @ D_T
    q0 = (c_mean + d0)[..., None, :] + (qc - c_mean[..., None, :]) @ A_T
    q: FloatArray = q0 + (qc + dtheta(q0) - q0) @ A_T
    return q


def static_compliance(model: RobotModel, q: ArrayLike) -> FloatArray:
    """Cartesian compliance C_X = J K⁻¹ Jᵀ (..., 6, 6) at the measuring point
    (ISO 9283 clause 10 measures its translational block, in m/N)."""
    J = geometric_jacobian(model, q)
    C: FloatArray = np.einsum("...ik,k,...jk->...ij", J, compliance(model.stiffness), J)
    return C
