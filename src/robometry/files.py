"""File helpers shared by every writer: outputs are written whole or not at all,
inputs are never overwritten, and a bad output path is a clear error."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from robometry.errors import InputError


def _umask_mode(mode: int) -> int:
    """``mode`` less the process umask (what an ordinary ``open`` would give)."""
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask


def prepare_output(path: str | Path, option: str = "output") -> Path:
    """The output path, with its folder created; an error if it cannot be written."""
    target = Path(path)
    if target.name in ("", ".", ".."):
        raise InputError(f"{option} {path}: not a file name; give a path ending in a name")
    if target.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{option} {path}: a part of the path is a file, not a folder") from None
    except PermissionError:
        raise InputError(f"{option} {path}: no permission to create its folder") from None
    return target


@contextmanager
def atomic_output(path: str | Path, option: str = "output") -> Iterator[Path]:
    """Yield a temporary path in the target's folder; when the block succeeds it is
    renamed onto ``path`` (atomic on one file system) with ordinary permissions, so a
    reader never sees a half-written file; when it fails nothing is left behind."""
    target = prepare_output(path, option)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.",
                                   suffix=".tmp")
    except PermissionError:
        raise InputError(f"{option} {path}: no permission to write in its folder") from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _umask_mode(0o666))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str, option: str = "output") -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    with atomic_output(path, option) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")


def replace_folder(build: Path, target: Path, marker: str) -> None:
    """Move the finished folder ``build`` onto ``target``, replacing an earlier output
    folder there (recognised by the file ``marker`` in it). Anything else at
    ``target`` is refused, never deleted; if the swap fails the earlier folder is put
    back."""
    if target.exists() and not (target.is_dir() and (target / marker).is_file()):
        raise InputError(f"{target}: exists and is not an earlier robometry output (no "
                         f"{marker} in it); choose a new folder, it is never overwritten")
    os.chmod(build, _umask_mode(0o777))
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.replace(target, old)
    try:
        os.replace(build, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old)


def refuse_input_as_output(path: Path | None, inputs: list[Path], option: str) -> None:
    """Raise if the output ``path`` of ``option`` is one of the input files: inputs are
    never overwritten."""
    if path is None:
        return
    for p in inputs:
        if p.exists() and path.resolve() == p.resolve():
            raise InputError(f"{option} {path}: that is an input file, which is never "
                             "overwritten; choose another output path.")
