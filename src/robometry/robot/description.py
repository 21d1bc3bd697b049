"""RobotDescription: the immutable data of a serial robot (revolute or prismatic joints).

This is the model as data only (like pinocchio's Model): the algorithms of
:mod:`robometry.kinematics` take it and never import the class users handle,
:class:`robometry.robot.model.RobotModel`, which adds the kinematics as convenience
methods on top (so the import graph has no loop: ``description ← kinematics ← model``).
Lengths are metres, angles radians, stiffness N·m/rad, masses kg. The kinematic chain
is one parameter vector (pybotics' view), so that calibration is a plain least-squares
problem over named entries.

Conventions (see DESIGN.md):

* modified D-H (Craig), as in the paper's Table 2, link transform of row i
  ``Rx(alpha_i) · Tx(a_i) · Ry(beta_i) · Rz(theta_i + q_i) · Tz(d_i)`` where
  ``a_i``/``alpha_i`` are the a_{i-1}/α_{i-1} of row i;
* standard D-H, ``Rz(theta_i + q_i) · Tz(d_i) · Tx(a_i) · Rx(alpha_i) · Ry(beta_i)``.

``beta`` is Hayati's extra rotation for near-parallel consecutive axes; it is zero
for a plain D-H table. Base, flange and tool frames are (x, y, z, a, b, c) with ISO
9283 fixed-axis angles, R = Rz(c) Ry(b) Rx(a). The chain is
``base · rows · flange · tool``: the flange (mechanical interface, ISO 9787) is a
constant transform from the last D-H frame, identity unless the flange does not sit on
that frame (an imported URDF's tip link off the last axis); it is data, not a kinematic
parameter (nothing to identify), so the tool — the user's measuring point — hangs off
the true flange.

Joint variables. A revolute joint's variable q adds to ``theta`` [rad]; a prismatic
joint's variable adds to ``d`` [m]. Controllers may report other values than the
model's joint variables: FANUC reports J3 relative to the horizontal, so the model's
relative angle is q3 = J3 + J2. The model holds that as a linear *coupling*
``q = C · J + o`` (C: ``coupling`` (n, n), o: ``coupling_offset`` (n,)), applied at the
model's edge: the functions of :mod:`robometry.kinematics` take model joint variables q;
the convenience methods of :class:`~robometry.robot.model.RobotModel` (``fk``, ``ik``,
``jacobian``) and every file and command speak controller values J.
Joint limits ``q_min``/``q_max`` are limits of the controller values J (as datasheets
give them).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cache
from typing import Literal, Self

import numpy as np

from robometry.errors import ModelError
from robometry.spatial import FloatArray, pose_from_xyzabc

Convention = Literal["mdh", "dh"]
JointType = Literal["revolute", "prismatic"]

JOINT_PARAMETERS = ("theta", "d", "a", "alpha", "beta")
"""Kinematic parameters of each joint, in the order of the parameter vector."""
FRAME_PARAMETERS = ("x", "y", "z", "rx", "ry", "rz")
"""Base and tool frame parameters: translation [m] then fixed-axis angles [rad]."""
ANGULAR_PARAMETERS = frozenset({"theta", "alpha", "beta", "rx", "ry", "rz"})


@cache
def kinematic_parameter_names(n_joints: int) -> tuple[str, ...]:
    """Names of the kinematic parameter vector: theta1, d1, a1, alpha1, beta1, …, base.x …
    base.rz, tool.x … tool.rz (DESIGN.md naming); built once per joint count (per-pose
    callers ask for them on every call)."""
    names = [f"{p}{i}" for i in range(1, n_joints + 1) for p in JOINT_PARAMETERS]
    names += [f"base.{p}" for p in FRAME_PARAMETERS]
    names += [f"tool.{p}" for p in FRAME_PARAMETERS]
    return tuple(names)


def _frozen(values: object, shape: tuple[int, ...], name: str) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    if arr.shape != shape:
        raise ModelError(f"field '{name}': expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A serial robot with revolute and prismatic joints.

    Attributes
    ----------
    name
        Identifier, e.g. ``"abb-irb1410"``.
    convention
        ``"mdh"`` (modified D-H) or ``"dh"`` (standard D-H).
    theta, d, a, alpha, beta
        Per-joint kinematic parameters, shape (n,): joint offsets [rad], offsets
        along z [m], link lengths [m], twists [rad], Hayati angles [rad].
    q_min, q_max
        Limits of the controller joint values [rad, or m for prismatic joints], shape (n,).
    base, tool
        (x, y, z [m], a, b, c [rad]) of the base frame in the world and of the
        measuring point in the flange frame.
    flange
        (x, y, z [m], a, b, c [rad]) of the flange in the last D-H frame (frame n of
        the model's convention); zeros (identity) when not given.
    stiffness, stiffness_std
        Joint stiffness mean and standard deviation [N·m/rad]; NaN where unknown
        (all NaN when not given).
    link_mass
        Mass of link i (the body moved by joint i) [kg], shape (n,); zeros when not given.
    link_cog
        Centre of gravity of link i in link frame i [m], shape (n, 3); zeros when not given.
    rated_load_kg
        Rated payload [kg].
    sources
        Where each value comes from, keyed by field name.
    estimates
        Fields whose values are estimates, not sourced data; shown as such.
    joint_types
        ``"revolute"`` or ``"prismatic"`` per joint; all revolute when not given.
    joint_names
        Name of each joint (e.g. from a URDF); ``J1`` … ``Jn`` when not given.
    coupling, coupling_offset
        Model joint variables from controller values, ``q = coupling · J + coupling_offset``
        (shape (n, n) and (n,), SI units); identity and zero when not given.
    """

    name: str
    convention: Convention
    theta: FloatArray
    d: FloatArray
    a: FloatArray
    alpha: FloatArray
    beta: FloatArray
    q_min: FloatArray
    q_max: FloatArray
    base: FloatArray = field(default_factory=lambda: np.zeros(6))
    tool: FloatArray = field(default_factory=lambda: np.zeros(6))
    stiffness: FloatArray = field(default_factory=lambda: np.empty(0))
    stiffness_std: FloatArray = field(default_factory=lambda: np.empty(0))
    link_mass: FloatArray = field(default_factory=lambda: np.empty(0))
    link_cog: FloatArray = field(default_factory=lambda: np.empty(0))
    rated_load_kg: float = 0.0
    description: str = ""
    sources: Mapping[str, str] = field(default_factory=dict)
    estimates: frozenset[str] = frozenset()
    joint_types: tuple[JointType, ...] = ()
    joint_names: tuple[str, ...] = ()
    coupling: FloatArray = field(default_factory=lambda: np.empty(0))
    coupling_offset: FloatArray = field(default_factory=lambda: np.empty(0))
    flange: FloatArray = field(default_factory=lambda: np.zeros(6))
    lineage: tuple[str, ...] = ()
    """Names of the robots this one was derived from, oldest first (e.g. the nominal
    robot a calibrated one came from)."""
    _coupled: bool = field(init=False, repr=False, default=False)  # set by __post_init__

    def __post_init__(self) -> None:
        if self.convention not in ("mdh", "dh"):
            raise ModelError(
                f"field 'convention': {self.convention!r} is not known; use 'mdh' or 'dh'"
            )
        n = len(np.atleast_1d(self.theta))
        if n < 1:
            raise ModelError("field 'joints': a robot needs at least one joint")
        put = object.__setattr__
        for name in ("theta", "d", "a", "alpha", "beta", "q_min", "q_max"):
            put(self, name, _frozen(getattr(self, name), (n,), name))
        put(self, "base", _frozen(self.base, (6,), "base"))
        put(self, "tool", _frozen(self.tool, (6,), "tool"))
        put(self, "flange", _frozen(self.flange, (6,), "flange"))
        for name, shape, fill in (("stiffness", (n,), np.nan), ("stiffness_std", (n,), np.nan),
                                  ("link_mass", (n,), 0.0), ("link_cog", (n, 3), 0.0)):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            value = np.full(shape, fill) if value.size == 0 else value
            put(self, name, _frozen(value, shape, name))
        put(self, "sources", dict(self.sources))
        put(self, "estimates", frozenset(self.estimates))
        self._init_joints(n)
        arrays = [self.theta, self.d, self.a, self.alpha, self.beta, self.q_min, self.q_max,
                  self.base, self.tool, self.flange, self.link_mass, self.link_cog]
        for arr_name, arr in zip(
            ("theta", "d", "a", "alpha", "beta", "q_min", "q_max", "base", "tool", "flange",
             "link_mass", "link_cog"), arrays, strict=True):
            if not np.all(np.isfinite(arr)):
                raise ModelError(f"field '{arr_name}': all values must be finite numbers")
        bad = np.flatnonzero(self.q_min >= self.q_max)
        if bad.size:
            i = int(bad[0]) + 1
            raise ModelError(
                f"joint {i}: lower limit must be below the upper limit "
                f"(got {np.degrees(self.q_min[i - 1]):g}° ≥ {np.degrees(self.q_max[i - 1]):g}°)"
            )

    def _init_joints(self, n: int) -> None:
        """Validate and default joint types, names and the controller coupling."""
        put = object.__setattr__
        types = tuple(self.joint_types) or ("revolute",) * n
        if len(types) != n or any(t not in ("revolute", "prismatic") for t in types):
            raise ModelError(f"field 'joint_types': expected {n} entries, each 'revolute' or "
                             f"'prismatic', got {types!r}")
        put(self, "joint_types", types)
        names = tuple(self.joint_names) or tuple(f"J{i}" for i in range(1, n + 1))
        if len(names) != n or len(set(names)) != n or not all(isinstance(x, str) and x
                                                              for x in names):
            raise ModelError(f"field 'joint_names': expected {n} distinct names, got {names!r}")
        put(self, "joint_names", names)
        C = np.asarray(self.coupling, dtype=np.float64)
        C = np.eye(n) if C.size == 0 else C
        put(self, "coupling", _frozen(C, (n, n), "coupling"))
        o: FloatArray = np.asarray(self.coupling_offset, dtype=np.float64)
        o = np.zeros(n) if o.size == 0 else o
        put(self, "coupling_offset", _frozen(o, (n,), "coupling_offset"))
        if not (np.all(np.isfinite(C)) and np.all(np.isfinite(o))):
            raise ModelError("field 'coupling': all values must be finite numbers")
        if abs(np.linalg.det(C)) < 1e-9:
            raise ModelError("field 'coupling': the matrix must be invertible (each controller "
                             "value must give one joint variable)")
        # decided once: per-pose calls (robot.fk of one pose) must not pay for it
        put(self, "_coupled", not (np.array_equal(C, np.eye(n)) and not np.any(o)))

    # --- joints and the controller coupling ------------------------------------------
    @property
    def prismatic(self) -> np.ndarray:
        """Boolean mask (n,) of the prismatic joints."""
        return np.array([t == "prismatic" for t in self.joint_types])

    @property
    def is_coupled(self) -> bool:
        """Whether controller values differ from the model's joint variables."""
        return self._coupled

    def to_joint_variables(self, J: FloatArray) -> FloatArray:
        """Model joint variables q (..., n) from controller values J (..., n) (SI units)."""
        J = np.asarray(J, dtype=np.float64)
        if not self.is_coupled:
            return J
        q: FloatArray = J @ self.coupling.T + self.coupling_offset
        return q

    def to_controller(self, q: FloatArray) -> FloatArray:
        """Controller values J (..., n) from model joint variables q (..., n) (SI units)."""
        q = np.asarray(q, dtype=np.float64)
        if not self.is_coupled:
            return q
        rows = (q - self.coupling_offset).reshape(-1, self.n_joints)
        J: FloatArray = (rows @ np.linalg.inv(self.coupling).T).reshape(q.shape)
        return J

    # --- shape and parameter vector -------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.theta)

    @property
    def base_T(self) -> FloatArray:
        """Base frame as a 4×4 transform [m]."""
        return pose_from_xyzabc(self.base)

    @property
    def flange_T(self) -> FloatArray:
        """Flange in the last D-H frame as a 4×4 transform [m]."""
        return pose_from_xyzabc(self.flange)

    @property
    def tool_T(self) -> FloatArray:
        """Measuring point in the flange frame as a 4×4 transform [m]."""
        return pose_from_xyzabc(self.tool)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :meth:`kinematic_vector`'s entries."""
        return kinematic_parameter_names(self.n_joints)

    def kinematic_vector(self) -> FloatArray:
        """All kinematic parameters as one vector (SI units), ordered as
        :attr:`parameter_names`: per joint theta, d, a, alpha, beta; then base, tool."""
        joints = np.stack([self.theta, self.d, self.a, self.alpha, self.beta], axis=1)
        return np.concatenate([joints.ravel(), self.base, self.tool])

    def with_kinematic_vector(self, vector: FloatArray) -> Self:
        """A copy with the kinematic parameters replaced by ``vector`` (SI units)."""
        v = np.asarray(vector, dtype=np.float64)
        n = self.n_joints
        if v.shape != (5 * n + 12,):
            raise ModelError(f"kinematic vector: expected shape ({5 * n + 12},), got {v.shape}")
        j = v[: 5 * n].reshape(n, 5)
        return replace(
            self, theta=j[:, 0], d=j[:, 1], a=j[:, 2], alpha=j[:, 3], beta=j[:, 4],
            base=v[5 * n : 5 * n + 6], tool=v[5 * n + 6 :],
        )

    def with_parameters(self, **changes: float) -> Self:
        """A copy with named kinematic parameters set, e.g. ``theta2=-1.57`` or
        ``**{"tool.z": 0.12}`` (SI units)."""
        names = self.parameter_names
        v = self.kinematic_vector()
        for key, value in changes.items():
            if key not in names:
                raise ModelError(f"unknown kinematic parameter '{key}'; known: {', '.join(names)}")
            v[names.index(key)] = value
        return self.with_kinematic_vector(v)

    def with_tool(self, tool: FloatArray) -> Self:
        """A copy with the measuring point set to (x, y, z [m], a, b, c [rad]) in the flange."""
        return replace(self, tool=np.asarray(tool, dtype=np.float64))

    def with_stiffness(self, stiffness: FloatArray) -> Self:
        """A copy with the joint stiffness means replaced [N·m/rad]."""
        return replace(self, stiffness=np.asarray(stiffness, dtype=np.float64))

    def within_limits(self, q: FloatArray, tol: float = 1e-9) -> np.ndarray:
        """Whether each configuration of controller values (..., n) [rad, m] lies within
        the joint limits."""
        q = np.asarray(q, dtype=np.float64)
        inside: np.ndarray = np.all((q >= self.q_min - tol) & (q <= self.q_max + tol), axis=-1)
        return inside
