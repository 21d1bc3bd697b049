"""numba's start without SciPy's whole linear algebra.

numba checks, the first time it compiles a kernel or loads one from its cache, that
SciPy's Cython tables of BLAS and LAPACK functions can be imported
(``import scipy.linalg.cython_blas``, in ``numba.np.arraymath``). Importing a
submodule runs its package first, and ``scipy.linalg``'s package imports all of SciPy's
linear algebra: about 0.25 CPU-s of every command's start on the reference machine
(``benchmarks/RESULTS-study.md``), spent on modules no robometry kernel calls.
:func:`check_blas`, called by :mod:`robometry.kinematics._kernels` before any kernel
runs, loads the two tables alone, under their own names, lets numba run its check, and
takes them out of ``sys.modules`` again: a later import of them or of ``scipy.linalg``
(by numba compiling a user's ``np.dot``, or by SciPy itself) is an ordinary one, which
sets the package's attributes and finds the same extension modules (an extension module
is initialised once per process).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path

TABLES = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
"""SciPy's Cython BLAS and LAPACK tables, in the order they load (LAPACK's uses BLAS's)."""


def check_blas() -> None:
    """Run numba's BLAS check (the import of ``numba.np.arraymath``) with :data:`TABLES`
    loaded alone (:func:`load_blas_tables`), then forget the ones loaded here. Nothing
    to do where numba has checked already or ``scipy.linalg`` is loaded."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    loaded = load_blas_tables()
    try:
        import numba.np.arraymath  # noqa: F401  (numba's check, which finds them)
    finally:
        for name in loaded:
            sys.modules.pop(name, None)


def load_blas_tables() -> list[str]:
    """Load :data:`TABLES` without their package, in order, each unless loaded already;
    none where SciPy is missing or laid out otherwise (numba then imports them its own
    way, as without this). Returns the names loaded here."""
    try:
        scipy = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return []
    if scipy is None or not scipy.submodule_search_locations:
        return []
    folder = Path(next(iter(scipy.submodule_search_locations))) / "linalg"
    loaded: list[str] = []
    for name in TABLES:  # no further once one fails (LAPACK's table needs BLAS's)
        if name in sys.modules:
            continue
        if not _load(name, folder):
            break
        loaded.append(name)
    return loaded


def _load(name: str, folder: Path) -> bool:
    """The extension module ``name`` from its file in ``folder``, registered under its
    name (removed again if it fails to load)."""
    stem = name.rpartition(".")[2]
    path = next((folder / f"{stem}{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES
                 if (folder / f"{stem}{suffix}").is_file()), None)
    spec = None if path is None else importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        return False
    try:
        module = importlib.util.module_from_spec(spec)  # an extension module runs here
        sys.modules[name] = module
        spec.loader.exec_module(module)
    except Exception:  # any failure: numba imports it its own way
        sys.modules.pop(name, None)
        return False
    return True
