"""A/B of the Jacobian kernels: today's against those of an earlier revision, interleaved.

Usage (one command; ``--old`` is any git revision of this repository)::

    python benchmarks/bench_jacobian_ab.py --old ae75207 [--n 100000] [--n-id 20000] [--rounds 9]

The earlier revision's ``kinematics/_kernels.py`` and ``kinematics/jacobian.py`` are read
with ``git show`` and loaded as separate modules from a temporary folder (their numba
cache beside them). For the ABB IRB 1410 and the UR5, every round times each route once,
in turn: the geometric Jacobian kernel (N poses, preallocated result), the
identification Jacobian through its public function (fresh result, as the old one had
no ``out=``) and its kernel alone (preallocated result; also 10 × 1000 poses, whose
2 MB result stays in cache), and one pose per call of the identification Jacobian.
Times are CPU seconds of the calling thread (``time.thread_time``), which a shared
machine disturbs less than wall time; min and median over the rounds, and the largest
difference between old and new results.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.pop("ROBOMETRY_THREADS", None)

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from types import ModuleType  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

import robometry  # noqa: E402
from robometry.kinematics import _kernels, identification_jacobian  # noqa: E402
from robometry.kinematics import jacobian as new_jacobian  # noqa: E402
from robometry.kinematics.fk import as_joint_batch, kernel_chain, streams  # noqa: E402
from timing import interleaved  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SEED = 20260101


def load_old(rev: str, folder: Path) -> tuple[ModuleType, ModuleType]:
    """The kernels and Jacobian modules of revision ``rev``, loaded under other names."""
    mods = []
    for name in ("_kernels", "jacobian"):
        text = subprocess.run(["git", "show", f"{rev}:src/robometry/kinematics/{name}.py"],
                              cwd=ROOT, capture_output=True, text=True, check=True).stdout
        path = folder / f"old{name}.py"
        path.write_text(text, encoding="utf-8")
        spec = importlib.util.spec_from_file_location(f"old{name}", path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mods.append(mod)
    return mods[0], mods[1]


def main(argv: list[str] | None = None) -> int:
    """Run the A/B and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", required=True, help="git revision of the old kernels")
    parser.add_argument("--n", type=int, default=100_000, help="poses, geometric Jacobian")
    parser.add_argument("--n-id", type=int, default=20_000,
                        help="poses, identification Jacobian")
    parser.add_argument("--rounds", type=int, default=9)
    args = parser.parse_args(argv)
    if args.n_id < 1000 or args.n < args.n_id:
        parser.error("--n-id must be at least 1000 (the in-cache route uses 1000 poses) and "
                     "at most --n")
    with tempfile.TemporaryDirectory() as tmp:
        old_k, old_j = load_old(args.old, Path(tmp))
        print(f"old = {args.old}, load average {os.getloadavg()[0]:.1f} on "
              f"{os.cpu_count()} cores at the start; CPU time of the calling thread")
        for name in ("abb-irb1410", "ur5"):
            run_robot(name, old_k, old_j, args)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


def run_robot(name: str, old_k: ModuleType, old_j: ModuleType, args: argparse.Namespace
              ) -> None:
    """The routes for one robot: print min, median, ratio and the old/new difference."""
    model = robometry.load_robot(name)
    rng = np.random.default_rng(SEED)
    Q = rng.uniform(model.q_min, model.q_max, size=(args.n, model.n_joints))
    Qi = Q[: args.n_id]
    c = kernel_chain(model, Q, None)
    P = len(model.parameter_names)
    geo_old, geo_new = np.empty((args.n, 6, model.n_joints)), np.empty((args.n, 6, model.n_joints))
    id_old, id_new = np.empty((args.n_id, 6, P)), np.empty((args.n_id, 6, P))
    prog = new_jacobian._program(model)

    def old_identification(q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        qb, lead = as_joint_batch(model, q)
        res = np.empty((qb.shape[0], 6, P)) if out is None else out
        old_k.identification_chain(qb, old_j._program(model), res)
        return res.reshape(*lead, 6, P)

    calls = 200
    routes: dict[str, tuple[Callable[[], Any], int]] = {
        "geometric kernel, old": (lambda: old_k.jacobian_mdh(Q, c.rows, c.tool, geo_old), args.n),
        "geometric kernel, new": (lambda: _kernels.jacobian_mdh(Q, c.rows, c.tool, geo_new),
                                  args.n),
        "identification_jacobian, old": (lambda: old_identification(Qi), args.n_id),
        "identification_jacobian, new": (lambda: identification_jacobian(model, Qi), args.n_id),
        "identification, preallocated, old": (lambda: old_identification(Qi, id_old), args.n_id),
        "identification, preallocated, new": (
            lambda: _kernels.identification_chain(Qi, prog.rows, prog.ends, prog.groups,
                                                  prog.fixed, id_new, streams(id_new.nbytes)),
            args.n_id),
        "identification, N = 1000 (result in cache), old": (
            lambda: [old_identification(Q[:1000], id_old[:1000]) for _ in range(10)], 10_000),
        "identification, N = 1000 (result in cache), new": (
            lambda: [_kernels.identification_chain(Q[:1000], prog.rows, prog.ends, prog.groups,
                                                   prog.fixed, id_new[:1000],
                                                   streams(id_new[:1000].nbytes))
                     for _ in range(10)], 10_000),
        "identification, one pose per call, old": (
            lambda: [old_identification(Q[k]) for k in range(calls)], calls),
        "identification, one pose per call, new": (
            lambda: [identification_jacobian(model, Q[k]) for k in range(calls)], calls),
    }
    times = interleaved({k: fn for k, (fn, _) in routes.items()}, args.rounds, time.thread_time)
    print(f"\n== {name}: geometric N = {args.n}, identification N = {args.n_id}, "
          f"{args.rounds} rounds ==")
    for key, (_, count) in routes.items():
        v = times[key]
        if "one pose" in key:
            text = (f"min {1e6 * min(v) / count:.2f} µs, "
                    f"median {1e6 * float(np.median(v)) / count:.2f} µs per call")
        else:
            text = (f"min {count / min(v) / 1e6:.3f} M/s, "
                    f"median {count / float(np.median(v)) / 1e6:.3f} M/s")
        print(f"  {key:48s} {text}")
        if key.endswith(", new"):
            old = times[key[:-3] + "old"]
            print(f"  {'':48s} new/old: {min(old) / min(v):.2f}× (min), "
                  f"{float(np.median(old)) / float(np.median(v)):.2f}× (median)")
    print(f"  max |new − old|: geometric {np.abs(geo_new - geo_old).max():.1e}, identification "
          f"{np.abs(identification_jacobian(model, Qi) - old_identification(Qi)).max():.1e}")


if __name__ == "__main__":
    sys.exit(main())
