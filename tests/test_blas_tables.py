"""numba starts without SciPy's linear algebra package (robometry.kinematics._blas_tables):
the kernels run, numba finds BLAS and LAPACK for code that calls them, and SciPy's
linear algebra still imports and works afterwards as in a process without robometry
(its tables as attributes of the package, numba's and SciPy's solves the same)."""

from __future__ import annotations

import json
import subprocess
import sys

PROBE = r"""
import json, sys
import numpy as np
import robometry
model = robometry.load_robot("abb-irb1410")
T = model.fk(np.full(6, 0.3))
before = "scipy.linalg" in sys.modules
tables = [name in sys.modules for name in ("scipy.linalg.cython_blas",
                                           "scipy.linalg.cython_lapack")]
import numba
import numba.np.arraymath

@numba.njit
def solve(A, b):  # numba's LAPACK and BLAS, through the tables loaded alone
    return np.linalg.solve(A, b), np.dot(A, b)

A = np.array([[4.0, 1.0], [2.0, 3.0]])
x, Ab = solve(A, np.array([1.0, 2.0]))
import scipy.linalg.cython_lapack
capi = "dgetrf" in scipy.linalg.cython_lapack.__pyx_capi__  # the package's attribute
import scipy.linalg
from scipy.linalg import cython_blas
y = scipy.linalg.solve(A, np.array([1.0, 2.0]))
print(json.dumps({"linalg_before": before, "tables": tables,
                  "have_blas": numba.np.arraymath._HAVE_BLAS,
                  "x": x.tolist(), "Ab": Ab.tolist(), "y": y.tolist(),
                  "same_table": cython_blas is sys.modules["scipy.linalg.cython_blas"],
                  "capi": capi,
                  "T": T[:3, 3].tolist()}))
"""


def test_kernels_run_without_scipy_linalg_and_it_still_works_after() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert got["linalg_before"] is False  # the package was not imported for numba
    assert got["tables"] == [False, False]  # loaded for numba's check, then forgotten
    assert got["have_blas"] is True
    assert max(abs(a - b) for a, b in zip(got["x"], [0.1, 0.6], strict=True)) < 1e-15
    assert got["Ab"] == [6.0, 8.0]
    assert max(abs(a - b) for a, b in zip(got["y"], got["x"], strict=True)) < 1e-15
    assert got["same_table"] is True
    assert got["capi"] is True


def test_nothing_is_loaded_alone_once_scipy_linalg_is_imported() -> None:
    probe = ("import sys, scipy.linalg\n"
             "from robometry.kinematics._blas_tables import check_blas\n"
             "before = dict(sys.modules)\n"
             "check_blas()\n"
             "print(all(sys.modules.get(k) is v for k, v in before.items()),\n"
             "      'numba.np.arraymath' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout.split()
    # scipy.linalg imported: numba's check costs nothing, nothing is loaded or replaced
    assert out == ["True", "False"]
