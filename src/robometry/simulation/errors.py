"""Error models of a robot (DESIGN.md, "Behaviour the paper fixes"; paper Sec. 4.3).

* kinematic parameter errors — one standard deviation per named parameter
  (``theta1`` … ``tool.rz``), by default each robot's identified values;
* joint repeatability — per-cycle random joint errors drawn from N(mean, std) per joint;
* joint-stiffness errors — one standard deviation per joint stiffness;
* laser-tracker noise — an MPE of ±(A + B·distance) with a coverage factor;
* test-load errors — standard deviations of the load's mass and centre of gravity
  (a property of the test set-up, given in the study configuration's ``[load]``).

Error tables are TOML files (``format = "robometry-errors/1"``) with stated units, as
shipped in ``simulation/data`` and written by calibration. Inside: SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from robometry.errors import InputError
from robometry.files import atomic_write_text
from robometry.robot.model import ANGULAR_PARAMETERS, RobotModel
from robometry.spatial import MM, FloatArray
from robometry.tomlfile import read_toml, unknown_key, unknown_keys

FORMAT = "robometry-errors/1"
MRAD = 1e-3
_LENGTH = {"mm": MM, "m": 1.0}
_ANGLE = {"mrad": MRAD, "rad": 1.0, "deg": np.pi / 180.0}


@dataclass(frozen=True)
class JointRepeatability:
    """Per-cycle joint errors ε ~ N(mean, std) per joint [rad] (paper Table 4)."""

    mean_rad: FloatArray
    std_rad: FloatArray

    def sample(self, rng: np.random.Generator, shape: tuple[int, ...]) -> FloatArray:
        """Joint errors of shape (*shape, n) [rad]: the draws of ``rng.normal(mean, std,
        size)``, bit for bit (it computes mean + std · z from the same standard normal
        z), at about half its cost (no broadcast of mean and std per draw)."""
        eps = rng.standard_normal((*shape, len(self.std_rad)))
        eps *= self.std_rad
        eps += self.mean_rad
        return eps


@dataclass(frozen=True)
class TrackerNoise:
    """A laser tracker's 3-D point error: maximum permissible error
    ±(``mpe_constant_m`` + ``mpe_per_metre`` × distance), read as an expanded
    uncertainty with coverage factor ``coverage_k``; the simulated error is isotropic
    Gaussian with per-axis σ = MPE / (k √3), so its RMS length is MPE / k.
    Defaults: Leica AT4xx/AT9xx class, ±(15 µm + 6 µm/m), k = 2."""

    mpe_constant_m: float = 15e-6
    mpe_per_metre: float = 6e-6
    coverage_k: float = 2.0
    position_m: FloatArray = field(default_factory=lambda: np.array([2.0, 0.0, 0.5]))

    def sample(self, rng: np.random.Generator, points_m: FloatArray) -> FloatArray:
        """Noisy copies of points (..., 3) [m] measured from ``position_m``."""
        return self.apply(points_m, rng.standard_normal(points_m.shape))

    def apply(self, points_m: FloatArray, z: FloatArray) -> FloatArray:
        """Points (..., 3) [m] as measured, given standard normal draws ``z`` (..., 3)."""
        distance = np.linalg.norm(points_m - self.position_m, axis=-1, keepdims=True)
        sigma = (self.mpe_constant_m + self.mpe_per_metre * distance) / (
            self.coverage_k * math.sqrt(3.0))
        noisy: FloatArray = points_m + sigma * z
        return noisy


@dataclass(frozen=True)
class LoadErrors:
    """How well the test load is known: standard deviations of its mass [kg] and of its
    centre of gravity along the flange axes x, y, z [m]. Each virtual robot carries its
    own load drawn around the nominal one; the load acts through the deflection of the
    joints under gravity (a rigid robot does not feel it), while the controller
    compensates for the nominal load."""

    mass_std_kg: float = 0.0
    cg_std_m: FloatArray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class ErrorModel:
    """The error inputs of a sensitivity study for one robot.

    ``kinematic``: standard deviation of each named kinematic parameter (SI);
    ``repeatability``: joint repeatability or None; ``stiffness_std``: per-joint
    stiffness standard deviation [N·m/rad] (NaN where unknown) or None; ``load``: the
    test load's uncertainty or None; ``sources``: where each group comes from.
    """

    robot: str
    kinematic: dict[str, float] = field(default_factory=dict)
    repeatability: JointRepeatability | None = None
    stiffness_std: FloatArray | None = None
    sources: dict[str, str] = field(default_factory=dict)
    load: LoadErrors | None = None


def builtin_error_models() -> list[str]:
    """Robots with built-in error data (the paper's)."""
    data = resources.files("robometry.simulation") / "data"
    return sorted(p.name[:-5] for p in data.iterdir() if p.name.endswith(".toml"))


def _builtin_path(robot: str) -> Path:
    return Path(str(resources.files("robometry.simulation") / "data" / f"{robot}.toml"))


def parameter_is_angle(name: str) -> bool:
    """Whether kinematic parameter ``name`` is an angle: ``theta{i}``, ``alpha{i}``,
    ``beta{i}``, ``base.rx`` … ``base.rz``, ``tool.rx`` … ``tool.rz``; the others
    (``d{i}``, ``a{i}``, ``base.x`` … ``tool.z``) are lengths."""
    return name.split(".")[-1].rstrip("0123456789") in ANGULAR_PARAMETERS


def parameter_unit(name: str) -> tuple[str, float]:
    """File unit of kinematic parameter ``name`` and its size in SI: ``("mrad", 1e-3)``
    for angles, ``("mm", 1e-3)`` for lengths (see :func:`parameter_is_angle`)."""
    return ("mrad", MRAD) if parameter_is_angle(name) else ("mm", MM)


def paper_robot(model: RobotModel) -> str | None:
    """The robot whose built-in (paper) error data apply to ``model``: its own, or that
    of the nearest robot it was derived from (a calibrated ABB IRB 1410); None if none."""
    for name in (model.name, *reversed(model.lineage)):
        if name in builtin_error_models():
            return name
    return None


def load_errors(source: str | Path, model: RobotModel) -> ErrorModel:
    """Error inputs for ``model``: ``"paper"`` (the built-in data of this robot or of the
    robot it derives from, paper Tables 3–5 for the ABB IRB 1410) or a path to an error
    TOML file."""
    if str(source) == "paper":
        if paper_robot(model) is None:
            raise InputError(
                f"no built-in ('paper') error data for robot '{model.name}' (available: "
                f"{', '.join(builtin_error_models())}); give an error table file, e.g. one "
                "written by `robometry calibrate --errors-out`")
        path = _builtin_path(str(paper_robot(model)))
    else:
        path = Path(source)
        if not path.is_file():
            raise InputError(f"error table '{source}' does not exist or is not a file; give "
                             "'paper' or the path of an error table file")
    return parse_errors(read_toml(path, "an error table", InputError), model, path)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def parse_errors(doc: dict[str, Any], model: RobotModel, path: Path) -> ErrorModel:
    """Validate an error document against ``model`` and convert it to SI units.

    Every problem found is reported, each on its own line naming the file and field."""
    problems: list[str] = []

    def bad(where: str, what: str) -> None:
        problems.append(f"{path}: {where}: {what}")

    def table(key: str, example: str) -> dict[str, Any] | None:
        """``doc[key]`` when it is a table; None (with a problem) when it is not."""
        if key not in doc:
            return None
        value = doc[key]
        if not isinstance(value, dict):
            bad(key, f"must be a table ([{key}] with {example}), got {value!r}")
            return None
        return value

    for where, what in unknown_keys(doc, ("format", "robot", "units", "sources", "kinematic",
                                          "repeatability", "stiffness"), ""):
        bad(where, what)
    for key, known in (("units", ("length", "angle", "stiffness")),
                       ("repeatability", ("mean", "std")), ("stiffness", ("std", "relative")),
                       ("sources", ("kinematic", "repeatability", "stiffness"))):
        if isinstance(doc.get(key), dict):
            for where, what in unknown_keys(doc[key], known, key):
                bad(where, what)
    if doc.get("format") != FORMAT:
        bad("format", f"expected {FORMAT!r}, got {doc.get('format')!r}; add "
            f"format = \"{FORMAT}\"")
    units = table("units", 'length = "mm" and angle = "mrad"')
    if "units" not in doc:
        bad("units", 'missing; state the units, e.g. [units] length = "mm", angle = "mrad"')

    def unit(key: str, known: dict[str, float]) -> float:
        if units is None:
            return math.nan
        value = units.get(key)
        if not isinstance(value, str) or value not in known:
            bad(f"units.{key}", f"got {value!r}; state it as one of {', '.join(known)}, "
                f"e.g. {key} = \"{next(iter(known))}\" in [units]")
            return math.nan
        return known[value]

    L = unit("length", _LENGTH)
    A = unit("angle", _ANGLE)
    n = model.n_joints
    kinematic: dict[str, float] = {}
    for name, value in (table("kinematic", "parameter = standard deviation") or {}).items():
        if name not in model.parameter_names:
            bad(f"kinematic.{name}", unknown_key(name, model.parameter_names,
                                                 "parameter of this robot"))
            continue
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            bad(f"kinematic.{name}", f"must be a standard deviation ≥ 0, got {value!r}")
            continue
        kinematic[name] = float(value) * (A if parameter_is_angle(name) else L)

    def vector(t: dict[str, Any], key: str, where: str, allow_nan: bool) -> FloatArray:
        v = t.get(key)
        arr = np.array(v, dtype=np.float64) if isinstance(v, list) and all(
            _is_number(x) for x in v) else None
        if arr is None or arr.shape != (n,):
            bad(f"{where}.{key}", f"must be a list of {n} numbers (one per joint), got {v!r}")
            return np.full(n, np.nan)
        if np.any(arr[np.isfinite(arr)] < 0) or (not allow_nan and not np.all(np.isfinite(arr))):
            bad(f"{where}.{key}", f"values must be finite and ≥ 0, got {v!r}")
        return arr

    rep = None
    t = table("repeatability", "mean = [...] and std = [...] per joint")
    if t is not None:
        rep = JointRepeatability(vector(t, "mean", "repeatability", False) * A
                                 if "mean" in t else np.zeros(n),
                                 vector(t, "std", "repeatability", False) * A)
    k_std = None
    t = table("stiffness", "std = [...] per joint or relative = 0.1")
    if t is not None:
        if "relative" in t:
            rel = t["relative"]
            if not _is_number(rel) or not 0 < rel < 1:
                bad("stiffness.relative", f"must be a fraction in (0, 1), got {rel!r}")
                rel = math.nan
            k_std = model.stiffness * float(rel)
        else:
            k_std = vector(t, "std", "stiffness", True)
    robot = doc.get("robot")
    if robot is not None and not isinstance(robot, str):
        bad("robot", f"must be the robot's name as text, got {robot!r}")
    elif robot not in (None, model.name, *model.lineage):
        bad("robot", f"table is for '{robot}', not '{model.name}'; use a table made for "
            f"'{model.name}'")
    sources = table("sources", 'group = "where the values come from"') or {}
    for key, value in sources.items():
        if not isinstance(value, str):
            bad(f"sources.{key}", f"must be text naming where the values come from, got "
                f"{value!r}")
    if problems:
        raise InputError("\n".join(problems))
    return ErrorModel(model.name, kinematic, rep, k_std, {k: str(v) for k, v in sources.items()})


def error_document(errors: ErrorModel, model: RobotModel) -> dict[str, Any]:
    """The TOML document of ``errors`` in mm and mrad (inverse of :func:`parse_errors`)."""
    doc: dict[str, Any] = {"format": FORMAT, "robot": errors.robot,
                           "units": {"length": "mm", "angle": "mrad",
                                     "stiffness": "N*m/rad"},
                           "sources": dict(errors.sources)}
    kin = {}
    for name, value in errors.kinematic.items():
        kin[name] = value / parameter_unit(name)[1]
    if kin:
        doc["kinematic"] = kin
    if errors.repeatability is not None:
        doc["repeatability"] = {"mean": (errors.repeatability.mean_rad / MRAD).tolist(),
                                "std": (errors.repeatability.std_rad / MRAD).tolist()}
    if errors.stiffness_std is not None:
        doc["stiffness"] = {"std": errors.stiffness_std.tolist()}
    return doc


def save_errors(errors: ErrorModel, model: RobotModel, path: str | Path) -> None:
    """Write an error table (mm, mrad) atomically."""
    atomic_write_text(path, tomli_w.dumps(error_document(errors, model)))
