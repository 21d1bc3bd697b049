"""numba's start without SciPy's whole linear algebra.

numba checks, the first time it compiles a kernel or loads one from its cache, that
SciPy's Cython tables of BLAS and LAPACK functions can be imported
(``import scipy.linalg.cython_blas``). Importing a submodule runs its package first,
and ``scipy.linalg``'s package imports all of SciPy's linear algebra: about 0.25 CPU-s
of every command's start on the reference machine (``benchmarks/RESULTS-study.md``),
spent on modules no robometry kernel calls. :func:`load_blas_tables`, called by
:mod:`robometry.kinematics._kernels` before any kernel runs, loads the two tables
alone, under their own names, so that numba's check finds them. ``scipy.linalg`` is
imported as usual when anything asks for it later, and then uses these same tables (a
module is loaded once per process); only the attribute ``scipy.linalg.cython_blas``
of the package object is not set by that import (``from scipy.linalg import
cython_blas`` and ``import scipy.linalg.cython_blas as blas`` find the module).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path

TABLES = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
"""SciPy's Cython BLAS and LAPACK tables, in the order they load (LAPACK's uses BLAS's)."""


def load_blas_tables() -> bool:
    """Load :data:`TABLES` without their package, unless ``scipy.linalg`` is loaded
    already (then numba's check costs nothing) or SciPy is missing or laid out
    otherwise (then numba imports them its own way, as without this). Returns whether
    the tables are in ``sys.modules`` now."""
    if "scipy.linalg" in sys.modules:
        return all(name in sys.modules for name in TABLES)
    try:
        scipy = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return False
    if scipy is None or not scipy.submodule_search_locations:
        return False
    folder = Path(next(iter(scipy.submodule_search_locations))) / "linalg"
    # in order, and no further once one fails (LAPACK's table needs BLAS's)
    return all(name in sys.modules or _load(name, folder) for name in TABLES)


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
