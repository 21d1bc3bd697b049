"""File helpers shared by every writer: outputs are written whole or not at all."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from robometry.errors import InputError


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and an
    atomic rename, so a reader never sees a half-written file."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def refuse_input_as_output(path: Path | None, inputs: list[Path], option: str) -> None:
    """Raise if the output ``path`` of ``option`` is one of the input files: inputs are
    never overwritten."""
    if path is None:
        return
    for p in inputs:
        if p.exists() and path.resolve() == p.resolve():
            raise InputError(f"{option} {path}: that is an input file, which is never "
                             "overwritten; choose another output path.")
