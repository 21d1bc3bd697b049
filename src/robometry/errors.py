"""One exception hierarchy for everything robometry rejects.

Every message names the file, line or field at fault and says what would fix it;
the CLI prints it without a traceback and exits non-zero.
"""

from __future__ import annotations

from pathlib import Path


class RobometryError(Exception):
    """Base class of every error robometry raises on purpose."""


class ModelError(RobometryError):
    """A robot model file or object is malformed (field named in the message)."""


class KinematicsError(RobometryError):
    """A kinematic request cannot be met, e.g. an unreachable IK target."""


class UnreachableError(KinematicsError):
    """An IK target lies outside the workspace or the joint limits."""


class InputError(RobometryError):
    """A command-line argument or data file is malformed."""


def where(path: str | Path, line: int | None = None, column: str | None = None) -> str:
    """``file, line L, column 'C'`` for error messages (line 1 is a CSV's header)."""
    s = str(path)
    if line is not None:
        s += f", line {line}"
    if column is not None:
        s += f", column '{column}'"
    return s
