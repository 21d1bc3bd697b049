"""Measurement files: the tidy CSV of attained poses and the CSVs that go with it.

One row per attained pose (or per sample of a settling record), columns named with
their units (docs/measurement-format.md describes the schema in full):

* labels ``pose`` (command pose name), ``cycle`` (integer, measurements only), optional
  ``direction``, ``load``, ``speed``, ``robot`` (condition labels, free text);
* position ``x_<u>``, ``y_<u>``, ``z_<u>`` with u = ``mm`` or ``m``;
* optional orientation, either ISO angles ``a_<u>``, ``b_<u>``, ``c_<u>`` with u =
  ``deg`` or ``rad``, or a unit quaternion ``qw``, ``qx``, ``qy``, ``qz``;
* optional time ``t_<u>`` with u = ``s`` or ``ms``;
* ``smr``: names the reflector when three reflectors per pose are measured instead of
  one pose (see :func:`reflectors_to_poses`).

Columns without a unit (``x``) are rejected: the file must state its units, either in
the header or through a column mapping (``{"X": "x_mm"}``). Every value is checked;
errors name the file, the 1-based line (the header is line 1) and the column, and say
how to fix them. The files are only read, never changed. Internally everything is SI.
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd  # type: ignore[import-untyped]  # pandas ships no stubs here
from numpy.typing import NDArray

from robometry.errors import InputError
from robometry.errors import where as _where
from robometry.iso9283.registration import RigidFit, apply_rigid, fit_rigid, pose_from_reflectors
from robometry.spatial import DEG, MM, FloatArray, abc_from_rot, rot_abc

__all__ = [
    "PointTable",
    "PoseTable",
    "group_codes",
    "parse_column_map",
    "read_commands",
    "read_header",
    "read_measurements",
    "read_reference_points",
    "read_tool_reflectors",
    "reflectors_to_poses",
    "register_table",
    "rotation_from_quaternion",
    "tables_from_arrays",
]

Kind = Literal["length", "angle", "time", "force", "unitless", "label", "integer"]
StrArray = NDArray[np.object_]
IntArray = NDArray[np.int64]

UNITS: dict[str, dict[str, float]] = {
    "length": {"mm": MM, "m": 1.0},
    "angle": {"deg": DEG, "rad": 1.0},
    "time": {"s": 1.0, "ms": 1e-3},
    "force": {"n": 1.0, "kn": 1e3},
}
"""Accepted unit suffixes per quantity and their factor to SI."""

QUATERNION_TOLERANCE = 1e-2
"""Largest accepted | ‖q‖ − 1 | of a quaternion row before it is normalised."""

_NOT_NUMBERS = ("nan", "na", "n/a", "null", "none", "inf", "-inf", "+inf")
"""Cell texts that pandas may read as NaN or infinity; reported as they are."""


@dataclass(frozen=True)
class _Spec:
    """Which columns a kind of file may hold and which it must hold."""

    what: str
    quantities: Mapping[str, Kind]
    required: tuple[str, ...]


_POSE_QUANTITIES: dict[str, Kind] = {
    "pose": "label", "x": "length", "y": "length", "z": "length",
    "a": "angle", "b": "angle", "c": "angle",
    "qw": "unitless", "qx": "unitless", "qy": "unitless", "qz": "unitless",
}
_JOINTS: dict[str, Kind] = {f"q{i}": "angle" for i in range(1, 13)}
"""Joint solutions that ``robometry plan`` writes beside the command poses (q1_deg …);
accepted in a commands file and not evaluated."""
_COMMANDS = _Spec("commands", {**_POSE_QUANTITIES, **_JOINTS}, ("pose", "x", "y", "z"))
_MEASUREMENTS = _Spec(
    "measurements",
    {**_POSE_QUANTITIES, "cycle": "integer", "t": "time", "direction": "label",
     "load": "label", "speed": "label", "robot": "label", "smr": "label"},
    ("pose", "cycle", "x", "y", "z"),
)
_TOOL = _Spec("tool reflectors", {"smr": "label", "x": "length", "y": "length", "z": "length"},
              ("smr", "x", "y", "z"))
_REFERENCE = _Spec(
    "reference points",
    {"point": "label", "x": "length", "y": "length", "z": "length",
     "base_x": "length", "base_y": "length", "base_z": "length"},
    ("point", "x", "y", "z", "base_x", "base_y", "base_z"),
)


@dataclass(frozen=True)
class PoseTable:
    """Rows of a commands or measurements file, validated and in SI units.

    ``position`` (N, 3) [m]; ``abc`` (N, 3) ISO angles [rad] or ``None`` without
    orientation; ``t`` (N,) [s] or ``None``; label columns as object arrays of ``str``
    (``None`` when the file lacks them); ``line`` (N,) the 1-based CSV line of each row.
    """

    path: Path
    pose: StrArray
    position: FloatArray
    line: IntArray
    abc: FloatArray | None = None
    cycle: IntArray | None = None
    t: FloatArray | None = None
    direction: StrArray | None = None
    load: StrArray | None = None
    speed: StrArray | None = None
    robot: StrArray | None = None
    smr: StrArray | None = None

    def take(self, index: NDArray[np.intp]) -> PoseTable:
        """The rows at ``index``, in that order."""
        fields: dict[str, Any] = {}
        for name in ("pose", "position", "line", "abc", "cycle", "t", "direction", "load",
                     "speed", "robot", "smr"):
            v = getattr(self, name)
            fields[name] = None if v is None else v[index]
        return PoseTable(path=self.path, **fields)


@dataclass(frozen=True)
class PointTable:
    """Named points of a tool-reflector or reference-point file, SI units.

    ``name`` (k,) point names, ``position`` (k, 3) [m]; ``base`` (k, 3) [m] holds the
    known base-frame coordinates of reference points (``None`` for tool reflectors).
    """

    path: Path
    name: StrArray
    position: FloatArray
    line: IntArray
    base: FloatArray | None = None


def parse_column_map(items: Sequence[str]) -> dict[str, str]:
    """``["X=x_mm", "Rz=c_deg"]`` → ``{"X": "x_mm", "Rz": "c_deg"}`` (column renames)."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition("=")
        if not sep or not src.strip() or not dst.strip():
            raise InputError(f"--map {item!r}: write it as FILE_COLUMN=SCHEMA_COLUMN, "
                             "e.g. --map X=x_mm")
        out[src.strip()] = dst.strip()
    return out


@dataclass(frozen=True)
class _Column:
    header: str
    quantity: str
    kind: Kind
    factor: float


def _classify(path: Path, header: list[str], spec: _Spec,
              mapping: Mapping[str, str]) -> list[_Column]:
    """Name each header cell's quantity and unit, or reject the file's header."""
    seen: dict[str, str] = {}
    cols: list[_Column] = []
    known = ", ".join(_describe(q, k) for q, k in spec.quantities.items())
    for raw in header:
        name = mapping.get(raw, raw)
        shown = raw if name == raw else f"{raw} (mapped to {name})"
        quantity, unit = name, ""
        if name not in spec.quantities and "_" in name:
            quantity, _, unit = name.rpartition("_")
        kind = spec.quantities.get(quantity)
        if kind is None:
            raise InputError(
                f"{_where(path, 1, shown)}: unknown column in the {spec.what} file. Known "
                f"columns: {known}. Rename it, map it with --map {raw}=NAME, or remove it."
            )
        if kind in UNITS:
            if not unit:
                units = " or ".join(f"{quantity}_{u}" for u in UNITS[kind])
                raise InputError(
                    f"{_where(path, 1, shown)}: the column does not state its unit. Rename it "
                    f"{units}, or map it, e.g. --map {raw}={quantity}_{next(iter(UNITS[kind]))}."
                )
            if unit not in UNITS[kind]:
                raise InputError(
                    f"{_where(path, 1, shown)}: unit '{unit}' is not supported for "
                    f"{quantity}; use one of {', '.join(UNITS[kind])}."
                )
            factor = UNITS[kind][unit]
        else:
            if unit:
                raise InputError(f"{_where(path, 1, shown)}: '{quantity}' takes no unit suffix; "
                                 f"name the column '{quantity}'.")
            factor = 1.0
        if quantity in seen:
            raise InputError(f"{_where(path, 1, shown)}: {quantity} is given twice (also as "
                             f"'{seen[quantity]}'); keep one column.")
        seen[quantity] = raw
        cols.append(_Column(raw, quantity, kind, factor))
    for group in (("a", "b", "c"), ("qw", "qx", "qy", "qz")):
        present = [g for g in group if g in seen]
        if present and len(present) != len(group):
            absent = ", ".join(g for g in group if g not in seen)
            raise InputError(f"{_where(path, 1)}: orientation columns incomplete, {absent} "
                             f"missing; give all of {', '.join(group)} or none.")
    if "a" in seen and "qw" in seen:
        raise InputError(f"{_where(path, 1)}: give the orientation either as a, b, c angles or "
                         "as a quaternion qw, qx, qy, qz, not both.")
    missing = [q for q in spec.required if q not in seen]
    if missing:
        need = ", ".join(_describe(q, spec.quantities[q]) for q in missing)
        raise InputError(f"{_where(path, 1)}: the {spec.what} file lacks the column(s) {need}; "
                         "add them (or map existing ones with --map).")
    return cols


def _describe(quantity: str, kind: Kind) -> str:
    if kind not in UNITS:
        return quantity
    first, *others = UNITS[kind]
    return f"{quantity}_{first} (or {', '.join(f'{quantity}_{u}' for u in others)})"


def read_header(path: str | Path) -> list[str]:
    """The header cells of a CSV file, stripped; rejects a missing or empty file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file; check the path.")
    with path.open(newline="", encoding="utf-8-sig") as fh:
        try:
            header = next(csv.reader(fh), [])
        except (csv.Error, UnicodeDecodeError) as exc:
            raise InputError(f"{_where(path, 1)}: cannot read the header ({exc}); save the "
                             "file as comma-separated UTF-8 text.") from exc
    header = [h.strip() for h in header]
    if not header or not any(header):
        raise InputError(f"{_where(path, 1)}: the file is empty; it needs a header line "
                         "naming its columns.")
    if len(header) == 1 and any(sep in header[0] for sep in ";\t"):
        raise InputError(f"{_where(path, 1)}: the header is one cell, {header[0]!r}; the file "
                         "seems separated by semicolons or tabs — save it comma-separated.")
    if "" in header:
        raise InputError(f"{_where(path, 1)}: column {header.index('') + 1} has no name; "
                         "name it or remove it.")
    return header


def _too_many_fields(path: Path, n: int) -> InputError | None:
    """The error for the first line of ``path`` with more than ``n`` fields, if any."""
    with path.open(newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        for row in reader:
            if len(row) > n:
                return InputError(
                    f"{_where(path, reader.line_num)}: {len(row)} fields, but the header "
                    f"names {n} columns; remove the extra fields (a trailing comma or an "
                    "unquoted comma in a value?) or name the column in the header.")
    return None


def _read_csv(path: Path, names: list[str], dtype: Any, kw: dict[str, Any]) -> Any:
    """``pd.read_csv`` with the header replaced by ``names`` and no implicit index: a
    line with more fields than the header is an error naming that line (pandas would
    otherwise use the first column as the index when every line has one field more, or
    drop the extra fields)."""
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message="Length of header or names",
                                    category=pd.errors.ParserWarning)
            return pd.read_csv(path, dtype=dtype, header=0, names=names, index_col=False,
                               **kw)
    except (pd.errors.ParserWarning, pd.errors.ParserError) as exc:
        too_many = _too_many_fields(path, len(names))
        if too_many is not None:
            raise too_many from None
        if isinstance(exc, pd.errors.ParserWarning):
            raise InputError(f"{path}: the number of fields does not match the header "
                             f"({exc}); give every line one field per column.") from None
        raise


def _read_frame(path: Path, cols: list[_Column]) -> tuple[Any, IntArray]:
    """The file as a DataFrame with numeric columns parsed, and each row's line number.

    The typed fast path parses numbers in C; when it fails, the file is read again as
    text and every cell checked, to report the first offending line and column.
    """
    dtypes: dict[str, Any] = {}
    for c in cols:
        dtypes[c.header] = "int64" if c.kind == "integer" else (
            str if c.kind == "label" else "float64")
    kw: dict[str, Any] = dict(keep_default_na=False, skip_blank_lines=False,
                              skipinitialspace=True, encoding="utf-8-sig")
    names = [c.header for c in cols]
    try:
        df = _read_csv(path, names, dtypes, kw)
    except ValueError:
        df = None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot parse the CSV ({str(exc).strip()}); check the "
                         "quoting and the number of fields on that line.") from exc
    if df is not None:
        lines = np.arange(2, len(df) + 2, dtype=np.int64)
        for c in cols:
            if c.kind in ("length", "angle", "time", "unitless"):
                bad = ~np.isfinite(df[c.header].to_numpy(dtype=np.float64))
                if bad.any():
                    i = int(np.argmax(bad))
                    raise InputError(f"{_where(path, int(lines[i]), c.header)}: the value is "
                                     f"{str(float(df[c.header].iloc[i]))!r}; give a finite number.")
        return df, lines
    try:
        df = _read_csv(path, names, str, kw)
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot parse the CSV ({str(exc).strip()}); check the "
                         "quoting and the number of fields on that line.") from exc
    lines = np.arange(2, len(df) + 2, dtype=np.int64)
    text = df.to_numpy(dtype=object)
    blank = np.all(text == "", axis=1)
    df, lines = df[~blank].reset_index(drop=True), lines[~blank]
    for c in cols:
        if c.kind == "label":
            continue
        raw = df[c.header].to_numpy(dtype=object)
        num = pd.to_numeric(df[c.header], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(num)
        if c.kind == "integer":
            bad |= num != np.round(num)
        if bad.any():
            i = int(np.argmax(bad))
            v = str(raw[i]).strip()
            if v == "":
                what = "is empty"
            elif v.lower() in _NOT_NUMBERS or c.kind == "integer":
                what = f"is {v!r}"
            else:
                what = f"is {v!r}, not a number"
            need = "an integer" if c.kind == "integer" else "a finite number"
            raise InputError(f"{_where(path, int(lines[i]), c.header)}: the value {what}; "
                             f"give {need}.")
        df[c.header] = num.astype(np.int64) if c.kind == "integer" else num
    return df, lines


def _labels(path: Path, column: Any, lines: IntArray, header: str) -> StrArray:
    """A label column as stripped ``str`` objects; rejects empty cells."""
    codes, uniques = pd.factorize(column)
    stripped = np.array([str(u).strip() for u in uniques] + [""], dtype=object)
    values: StrArray = stripped[np.asarray(codes)]  # code −1 (missing) maps to ""
    empty = values == ""
    if empty.any():
        i = int(np.argmax(empty))
        raise InputError(f"{_where(path, int(lines[i]), header)}: the value is empty; every "
                         "row needs it.")
    return values


def _read(path: str | Path, spec: _Spec, mapping: Mapping[str, str] | None
          ) -> tuple[Path, dict[str, NDArray[Any]], IntArray]:
    p = Path(path)
    header = read_header(p)
    cols = _classify(p, header, spec, dict(mapping or {}))
    df, lines = _read_frame(p, cols)
    if len(df) == 0:
        raise InputError(f"{_where(p)}: the {spec.what} file has a header but no rows; add data.")
    out: dict[str, NDArray[Any]] = {}
    for c in cols:
        if c.kind == "label":
            out[c.quantity] = _labels(p, df[c.header], lines, c.header)
        elif c.kind == "integer":
            out[c.quantity] = df[c.header].to_numpy(dtype=np.int64)
        else:
            out[c.quantity] = df[c.header].to_numpy(dtype=np.float64) * c.factor
    return p, out, lines


def rotation_from_quaternion(q: FloatArray) -> FloatArray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) ordered (qw, qx, qy, qz)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=-1).reshape(-1, 3, 3)


def _orientation(path: Path, cols: dict[str, NDArray[Any]], lines: IntArray) -> FloatArray | None:
    if "a" in cols:
        return np.stack([cols["a"], cols["b"], cols["c"]], axis=-1)
    if "qw" not in cols:
        return None
    q = np.stack([cols["qw"], cols["qx"], cols["qy"], cols["qz"]], axis=-1)
    norm = np.linalg.norm(q, axis=-1)
    bad = np.abs(norm - 1.0) > QUATERNION_TOLERANCE
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{_where(path, int(lines[i]), 'qw')}: the quaternion has norm "
                         f"{norm[i]:.6g}, not 1; give a unit quaternion (qw, qx, qy, qz).")
    return abc_from_rot(rotation_from_quaternion(q / norm[:, None]))


def read_commands(path: str | Path, mapping: Mapping[str, str] | None = None) -> PoseTable:
    """Command poses: one row per pose name, position and optional orientation.

    Same schema as the measurements without ``cycle`` (and without time or condition
    columns). Names must be unique.
    """
    p, cols, lines = _read(path, _COMMANDS, mapping)
    names = cols["pose"]
    _, first, counts = np.unique(names, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = names[first[np.argmax(counts > 1)]]
        where = lines[names == dup]
        raise InputError(f"{_where(p, int(where[1]), 'pose')}: pose {dup!r} is commanded twice "
                         f"(lines {int(where[0])} and {int(where[1])}); keep one row per pose.")
    pos = np.stack([cols["x"], cols["y"], cols["z"]], axis=-1)
    return PoseTable(path=p, pose=names, position=pos, line=lines,
                     abc=_orientation(p, cols, lines))


def read_measurements(path: str | Path, mapping: Mapping[str, str] | None = None) -> PoseTable:
    """Attained poses: one row per (pose, cycle[, direction, load, speed, robot]), or per
    sample.

    Rows sharing pose, cycle and conditions but differing in ``t`` form a settling record
    (the last sample is the attained pose); with an ``smr`` column, three or more rows per
    pose hold reflector centres (convert with :func:`reflectors_to_poses`). Duplicate keys
    are rejected here, naming both lines.
    """
    p, cols, lines = _read(path, _MEASUREMENTS, mapping)
    if "smr" in cols and ("a" in cols or "qw" in cols):
        raise InputError(f"{_where(p, 1)}: reflector (smr) rows carry points, not "
                         "orientations; remove the orientation columns.")
    table = PoseTable(
        path=p, pose=cols["pose"], position=np.stack([cols["x"], cols["y"], cols["z"]], axis=-1),
        line=lines, abc=_orientation(p, cols, lines), cycle=cols["cycle"], t=cols.get("t"),
        direction=cols.get("direction"), load=cols.get("load"), speed=cols.get("speed"),
        robot=cols.get("robot"),
        smr=cols.get("smr"),
    )
    _check_unique(table)
    return table


def group_codes(*columns: NDArray[Any] | None) -> tuple[IntArray, int]:
    """Integer codes 0..k−1 of the distinct rows of ``columns`` (``None`` columns are
    skipped; at least one must be given), numbered in order of first appearance."""
    codes: IntArray | None = None
    for col in columns:
        if col is None:
            continue
        c, uniq = pd.factorize(col)
        c = np.asarray(c, dtype=np.int64)
        if codes is None:
            codes = c
        else:
            combined, _ = pd.factorize(codes * len(uniq) + c)
            codes = np.asarray(combined, dtype=np.int64)
    if codes is None:
        raise ValueError("group_codes needs at least one column")
    return codes, int(codes.max()) + 1 if codes.size else 0


def _key_codes(table: PoseTable, with_time: bool) -> tuple[IntArray, list[str]]:
    """One integer code per distinct row key, and the names of the key's columns."""
    names = ["pose", "cycle", "direction", "load", "speed", "robot", "smr"]
    if with_time and table.t is not None:
        names.append("t")
    cols = [getattr(table, n) for n in names]
    codes, _ = group_codes(*cols)
    return codes, [("t_s" if n == "t" else n) for n, c in zip(names, cols, strict=True)
                   if c is not None]


def _check_unique(table: PoseTable) -> None:
    codes, names = _key_codes(table, with_time=True)
    order = np.argsort(codes, kind="stable")
    dup = np.flatnonzero(np.diff(codes[order]) == 0)
    if dup.size:
        a, b = table.line[order[dup[0]]], table.line[order[dup[0] + 1]]
        first, second = min(int(a), int(b)), max(int(a), int(b))
        key = ", ".join(names)
        hint = "number the cycles uniquely" if table.t is None else \
            "give each sample of a settling record its own t"
        raise InputError(f"{_where(table.path, second, 'cycle')}: duplicated ({key}) — the same "
                         f"as line {first}; {hint}.")


def _read_points(path: str | Path, spec: _Spec, mapping: Mapping[str, str] | None) -> PointTable:
    p, cols, lines = _read(path, spec, mapping)
    label = spec.required[0]
    names = cols[label]
    uniq, counts = np.unique(names, return_counts=True)
    if np.any(counts > 1):
        dup = uniq[np.argmax(counts > 1)]
        where = lines[names == dup]
        raise InputError(f"{_where(p, int(where[1]), label)}: {label} {dup!r} appears twice "
                         f"(also line {int(where[0])}); names must be unique.")
    base = None
    if "base_x" in cols:
        base = np.stack([cols["base_x"], cols["base_y"], cols["base_z"]], axis=-1)
    return PointTable(path=p, name=names, position=np.stack([cols["x"], cols["y"], cols["z"]],
                                                            axis=-1), line=lines, base=base)


def tables_from_arrays(
    names: Sequence[str],
    command_position_m: FloatArray,
    attained_position_m: FloatArray,
    command_abc_rad: FloatArray | None = None,
    attained_abc_rad: FloatArray | None = None,
    label: str = "<arrays>",
) -> tuple[PoseTable, PoseTable]:
    """Commands and measurements tables from arrays (simulated or already parsed data).

    ``names`` (P,) pose names; ``command_position_m`` (P, 3) [m]; ``attained_position_m``
    (P, n_cycles, 3) [m]; optional ISO angles ``command_abc_rad`` (P, 3) and
    ``attained_abc_rad`` (P, n_cycles, 3) [rad]. Cycles are numbered 1..n_cycles; the
    tables' ``path`` is ``label`` and their line numbers count rows as a CSV would.
    """
    p_att = np.asarray(attained_position_m, dtype=np.float64)
    n_poses, n_cycles = p_att.shape[0], p_att.shape[1]
    pose = np.array([str(n) for n in names], dtype=object)
    if pose.shape != (n_poses,) or p_att.shape != (n_poses, n_cycles, 3):
        raise ValueError(f"need names (P,) and attained positions (P, n_cycles, 3), got "
                         f"{pose.shape} and {p_att.shape}")
    commands = PoseTable(
        path=Path(f"{label}/commands"), pose=pose,
        position=np.asarray(command_position_m, dtype=np.float64),
        line=np.arange(2, n_poses + 2, dtype=np.int64),
        abc=None if command_abc_rad is None else np.asarray(command_abc_rad, dtype=np.float64),
    )
    n = n_poses * n_cycles
    abc = None if attained_abc_rad is None else np.asarray(
        attained_abc_rad, dtype=np.float64).reshape(n, 3)
    measurements = PoseTable(
        path=Path(f"{label}/measurements"), pose=np.repeat(pose, n_cycles),
        position=p_att.reshape(n, 3), line=np.arange(2, n + 2, dtype=np.int64), abc=abc,
        cycle=np.tile(np.arange(1, n_cycles + 1, dtype=np.int64), n_poses),
    )
    return commands, measurements


def read_tool_reflectors(path: str | Path, mapping: Mapping[str, str] | None = None) -> PointTable:
    """Reflector (SMR) centres in the tool frame: columns ``smr``, ``x_mm``, ``y_mm``, ``z_mm``.

    The tool frame so defined is the frame whose pose :func:`reflectors_to_poses` returns:
    its origin is the measuring point. At least three reflectors, not on one line.
    """
    tool = _read_points(path, _TOOL, mapping)
    if len(tool.name) < 3:
        raise InputError(f"{_where(tool.path)}: a pose needs at least 3 reflectors, the file "
                         f"lists {len(tool.name)}; add reflectors.")
    try:
        fit_rigid(tool.position, tool.position)
    except ValueError as exc:
        raise InputError(f"{_where(tool.path)}: {exc}; place the reflectors on a triangle, "
                         "not a line.") from exc
    return tool


def read_reference_points(path: str | Path,
                          mapping: Mapping[str, str] | None = None) -> PointTable:
    """Reference points for registering the tracker to the robot base.

    Columns ``point``, ``x_mm``, ``y_mm``, ``z_mm`` (measured, tracker frame) and
    ``base_x_mm``, ``base_y_mm``, ``base_z_mm`` (known, robot base frame); 3 or more
    points, not on one line.
    """
    ref = _read_points(path, _REFERENCE, mapping)
    if len(ref.name) < 3:
        raise InputError(f"{_where(ref.path)}: registration needs at least 3 reference points, "
                         f"the file lists {len(ref.name)}; add points.")
    return ref


def register_table(table: PoseTable, reference: PointTable) -> tuple[PoseTable, RigidFit]:
    """Measurements moved from the tracker frame into the robot base frame.

    The rigid transform is fitted to the reference points (SVD / Kabsch); positions are
    mapped by it and orientations rotated by it. Returns the moved table and the fit,
    whose residuals [m] belong in the report.
    """
    assert reference.base is not None
    try:
        fit = fit_rigid(reference.position, reference.base)
    except ValueError as exc:
        raise InputError(f"{reference.path}: {exc}; choose reference points that span a "
                         "plane or a volume.") from exc
    pos = apply_rigid(fit.R, fit.t, table.position)
    abc = None if table.abc is None else abc_from_rot(fit.R @ rot_abc(table.abc))
    return replace(table, position=pos, abc=abc), fit


def reflectors_to_poses(table: PoseTable, tool: PointTable) -> tuple[PoseTable, FloatArray]:
    """Full poses from reflector rows: every (pose, cycle, conditions, t) needs one row per
    reflector named in ``tool``; the tool frame is fitted to them (SVD / Kabsch).

    Returns one row per pose (line = the first reflector row) and the largest fit
    residual of each pose [m], a check that the reflectors sat where the tool file says.
    """
    assert table.smr is not None
    path = table.path
    index = {str(n): i for i, n in enumerate(tool.name)}
    slot = np.array([index.get(str(s), -1) for s in table.smr], dtype=np.int64)
    if np.any(slot < 0):
        i = int(np.argmax(slot < 0))
        raise InputError(f"{_where(path, int(table.line[i]), 'smr')}: reflector "
                         f"{table.smr[i]!r} is not in {tool.path} (known: "
                         f"{', '.join(map(str, tool.name))}); fix the name or the tool file.")
    no_smr = replace(table, smr=None)
    codes, _ = _key_codes(no_smr, with_time=True)
    k = len(tool.name)
    n_groups = int(codes.max()) + 1
    counts = np.bincount(codes, minlength=n_groups)
    if np.any(counts != k):
        g = int(np.argmax(counts != k))
        i = int(np.argmax(codes == g))
        raise InputError(f"{_where(path, int(table.line[i]), 'smr')}: pose {table.pose[i]!r} "
                         f"cycle {int(table.cycle[i]) if table.cycle is not None else '?'} has "
                         f"{counts[g]} reflector rows, expected one for each of the {k} "
                         f"reflectors in {tool.path}.")
    order = np.lexsort((slot, codes))
    pts = table.position[order].reshape(n_groups, k, 3)
    try:
        fit = pose_from_reflectors(pts, tool.position)
    except ValueError as exc:
        raise InputError(f"{path}: at some pose {exc}; check the reflector rows.") from exc
    first = order[::k]
    out = replace(no_smr.take(first), position=fit.t, abc=abc_from_rot(fit.R))
    return out, fit.max
