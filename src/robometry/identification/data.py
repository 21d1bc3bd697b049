"""Input files of the identification commands: tidy CSV, every column with its unit.

One row per measured configuration (docs/identification.md describes the schemas):

* ``pose`` — optional label naming the configuration (free text; the stiffness
  identification groups rows by it, else by identical joint angles);
* ``q1_deg`` … ``qn_deg`` (or ``_rad``) — the joint angles read from the controller,
  one column per joint of the robot, all required;
* ``x_mm``, ``y_mm``, ``z_mm`` (or ``_m``) — the measured position of the measuring
  point in the robot base frame, required;
* ``a_deg``, ``b_deg``, ``c_deg`` (or ``_rad``) — optional measured orientation, ISO
  9283 fixed-axis angles R = Rz(c) Ry(b) Rx(a), all three or none;
* ``load_kg`` — optional test load carried during the measurement (0 = unloaded);
* ``joint``, ``move`` — integers, required in a joint-repeatability file: the joint
  that moved (1..n) and the index of the move (paper Sec. 4.3.1, Table 4 protocol).

A column without a unit suffix (``x``) is rejected with the fix ("state units: rename
to x_mm"). Every cell is checked; errors name the file, the 1-based line (the header
is line 1) and the column. Files are only read; :func:`write_measurements` writes
new files atomically. Inside, everything is SI (m, rad, kg).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robometry.errors import InputError, where
from robometry.files import atomic_write_text
from robometry.spatial import DEG, MM, FloatArray

Schema = Literal["poses", "repeatability"]
IntArray = NDArray[np.int64]
StrArray = NDArray[np.object_]

_LENGTH = {"mm": MM, "m": 1.0}
_ANGLE = {"deg": DEG, "rad": 1.0}
_JOINT = re.compile(r"^q(\d+)$")


@dataclass(frozen=True)
class MeasurementTable:
    """Validated rows of an identification file, SI units.

    ``q`` (N, n) joint angles [rad]; ``position`` (N, 3) [m]; ``abc`` (N, 3) [rad] or
    ``None``; ``load_kg`` (N,) or ``None``; ``pose`` (N,) labels or ``None``;
    ``joint`` and ``move`` (N,) integers (repeatability files) or ``None``; ``line``
    (N,) the 1-based line of each row in ``path``.
    """

    path: Path
    q: FloatArray
    position: FloatArray
    line: IntArray
    abc: FloatArray | None = None
    load_kg: FloatArray | None = None
    pose: StrArray | None = None
    joint: IntArray | None = None
    move: IntArray | None = None

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def take(self, index: NDArray[np.intp]) -> MeasurementTable:
        """The rows at ``index``, in that order."""
        return replace(
            self, q=self.q[index], position=self.position[index], line=self.line[index],
            abc=None if self.abc is None else self.abc[index],
            load_kg=None if self.load_kg is None else self.load_kg[index],
            pose=None if self.pose is None else self.pose[index],
            joint=None if self.joint is None else self.joint[index],
            move=None if self.move is None else self.move[index],
        )


@dataclass(frozen=True)
class _Column:
    index: int
    header: str
    quantity: str
    factor: float  # to SI; 0 for labels, 1 for integers and kg


def _units_hint(quantity: str, units: dict[str, float]) -> str:
    return " or ".join(f"{quantity}_{u}" for u in units)


def _classify(path: Path, header: list[str], n_joints: int, schema: Schema) -> list[_Column]:
    cols: list[_Column] = []
    seen: dict[str, str] = {}
    for k, raw in enumerate(header):
        quantity, _, unit = raw.rpartition("_") if "_" in raw else (raw, "", "")
        at = where(path, 1, raw)
        joint = _JOINT.match(quantity)
        units: dict[str, float] | None = None
        if raw == "pose":
            factor = 0.0
        elif raw in ("joint", "move"):
            if schema != "repeatability":
                raise InputError(f"{at}: '{raw}' belongs to a joint-repeatability file; remove "
                                 "it, or read the file with `robometry identify-repeatability`.")
            factor = 1.0
        elif joint is not None:
            units = _ANGLE
            i = int(joint.group(1))
            if not 1 <= i <= n_joints:
                raise InputError(
                    f"{at}: the robot has {n_joints} joints (q1 … q{n_joints}) but the file "
                    f"has a column for joint {i}; check that the file belongs to this robot, "
                    "or remove the column.")
        elif quantity in ("x", "y", "z"):
            units = _LENGTH
        elif quantity in ("a", "b", "c"):
            units = _ANGLE
        elif quantity == "load":
            units = {"kg": 1.0}
        else:
            known = (f"pose, q1_deg … q{n_joints}_deg, x_mm, y_mm, z_mm, a_deg, b_deg, c_deg, "
                     "load_kg" + (", joint, move" if schema == "repeatability" else ""))
            raise InputError(f"{at}: unknown column; the known columns are {known} "
                             "(lengths also in m, angles also in rad). Rename or remove it.")
        if units is not None:
            if not unit:
                first, *others = units
                alt = f" (or {_units_hint(quantity, dict.fromkeys(others, 1.0))})" if others \
                    else ""
                raise InputError(f"{at}: state units: rename to {quantity}_{first}{alt}.")
            if unit not in units:
                raise InputError(f"{at}: unit '{unit}' is not supported for {quantity}; use "
                                 f"{_units_hint(quantity, units)}.")
            factor = units[unit]
        else:
            quantity = raw
        if quantity in seen:
            raise InputError(f"{at}: {quantity} is given twice (also as '{seen[quantity]}'); "
                             "keep one column.")
        seen[quantity] = raw
        cols.append(_Column(k, raw, quantity, factor))
    missing = [f"q{i}_deg" for i in range(1, n_joints + 1) if f"q{i}" not in seen]
    missing += [f"{c}_mm" for c in "xyz" if c not in seen]
    if schema == "repeatability":
        missing += [c for c in ("joint", "move") if c not in seen]
    if missing:
        raise InputError(f"{where(path, 1)}: the file lacks the column(s) {', '.join(missing)}; "
                         f"the robot has {n_joints} joints and every row needs its joint angles "
                         "and measured position (see docs/identification.md).")
    orient = [c for c in "abc" if c in seen]
    if orient and len(orient) != 3:
        absent = ", ".join(f"{c}_deg" for c in "abc" if c not in seen)
        raise InputError(f"{where(path, 1)}: orientation columns incomplete ({absent} missing); "
                         "give all of a, b, c or none.")
    return cols


def read_measurements(path: str | Path, n_joints: int, schema: Schema = "poses"
                      ) -> MeasurementTable:
    """Read and validate an identification CSV for a robot with ``n_joints`` joints.

    ``schema`` is ``"poses"`` (kinematic and stiffness data) or ``"repeatability"``
    (adds the required ``joint`` and ``move`` columns). Raises
    :class:`~robometry.errors.InputError` naming file, line and column on any problem.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file; check the path.")
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except (csv.Error, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read the CSV ({exc}); save it as comma-separated "
                         "UTF-8 text.") from None
    if not rows or not any(c.strip() for c in rows[0]):
        raise InputError(f"{where(p, 1)}: the file is empty; it needs a header line naming "
                         "its columns.")
    header = [h.strip() for h in rows[0]]
    if "" in header:
        raise InputError(f"{where(p, 1)}: column {header.index('') + 1} has no name; name it "
                         "or remove it.")
    cols = _classify(p, header, n_joints, schema)
    body = [(k + 2, r) for k, r in enumerate(rows[1:]) if any(c.strip() for c in r)]
    if not body:
        raise InputError(f"{where(p)}: the file has a header but no rows; add data.")
    values: dict[str, list[float]] = {c.quantity: [] for c in cols if c.factor != 0.0}
    labels: list[str] = []
    for line, row in body:
        if len(row) != len(header):
            raise InputError(f"{where(p, line)}: the row has {len(row)} fields, the header "
                             f"{len(header)}; give one value per column.")
        for c in cols:
            text = row[c.index].strip()
            if c.factor == 0.0:
                if not text:
                    raise InputError(f"{where(p, line, c.header)}: the label is empty; every "
                                     "row needs it.")
                labels.append(text)
                continue
            try:
                v = float(text)
            except ValueError:
                what = "is empty" if not text else f"is {text!r}, not a number"
                raise InputError(f"{where(p, line, c.header)}: the value {what}; give a "
                                 "finite number.") from None
            if not math.isfinite(v):
                raise InputError(f"{where(p, line, c.header)}: the value is {text!r}; give a "
                                 "finite number (no NaN or inf).")
            if c.quantity in ("joint", "move") and v != round(v):
                raise InputError(f"{where(p, line, c.header)}: {text!r} is not an integer; "
                                 f"give the {c.quantity} number.")
            if c.quantity == "joint" and not 1 <= v <= n_joints:
                raise InputError(f"{where(p, line, c.header)}: joint {text} does not exist; "
                                 f"the robot has joints 1 … {n_joints}.")
            if c.quantity == "load" and v < 0:
                raise InputError(f"{where(p, line, c.header)}: a load cannot be negative "
                                 f"({text} kg); give 0 for unloaded.")
            values[c.quantity].append(v * c.factor)
    lines = np.array([line for line, _ in body], dtype=np.int64)

    def stack(names: tuple[str, ...]) -> FloatArray:
        return np.stack([np.array(values[n], dtype=np.float64) for n in names], axis=-1)

    table = MeasurementTable(
        path=p, q=stack(tuple(f"q{i}" for i in range(1, n_joints + 1))),
        position=stack(("x", "y", "z")), line=lines,
        abc=stack(("a", "b", "c")) if "a" in values else None,
        load_kg=np.array(values["load"]) if "load" in values else None,
        pose=np.array(labels, dtype=object) if labels else None,
        joint=np.array(values["joint"], dtype=np.int64) if "joint" in values else None,
        move=np.array(values["move"], dtype=np.int64) if "move" in values else None,
    )
    if schema == "repeatability":
        _check_unique_moves(table)
    return table


def _check_unique_moves(t: MeasurementTable) -> None:
    assert t.joint is not None and t.move is not None
    seen: dict[tuple[int, int], int] = {}
    for k in range(len(t)):
        key = (int(t.joint[k]), int(t.move[k]))
        if key in seen:
            raise InputError(f"{where(t.path, int(t.line[k]), 'move')}: joint {key[0]} move "
                             f"{key[1]} appears twice (lines {t.line[seen[key]]} and "
                             f"{t.line[k]}); number the moves of each joint uniquely.")
        seen[key] = k


def write_measurements(path: str | Path, table: MeasurementTable) -> None:
    """Write ``table`` as an identification CSV (mm, deg, kg), atomically."""
    n = table.q.shape[1]
    header: list[str] = []
    cols: list[NDArray[np.generic]] = []
    if table.pose is not None:
        header.append("pose")
        cols.append(table.pose)
    if table.joint is not None and table.move is not None:
        header += ["joint", "move"]
        cols += [table.joint, table.move]
    header += [f"q{i}_deg" for i in range(1, n + 1)]
    cols += list((table.q / DEG).T)
    header += ["x_mm", "y_mm", "z_mm"]
    cols += list((table.position / MM).T)
    if table.abc is not None:
        header += ["a_deg", "b_deg", "c_deg"]
        cols += list((table.abc / DEG).T)
    if table.load_kg is not None:
        header.append("load_kg")
        cols.append(table.load_kg)

    def cell(v: object) -> str:
        return f"{v:.15g}" if isinstance(v, float | np.floating) else str(v)

    lines = [",".join(header)]
    lines += [",".join(cell(c[k]) for c in cols) for k in range(len(table))]
    atomic_write_text(path, "\n".join(lines) + "\n")
