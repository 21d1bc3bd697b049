"""Benchmark of the study (issues: workspace maps, design and the study report; start-up).

From the shell (issue 13), each a fresh process of the installed console script
``robometry`` (the one beside this Python), single thread, interleaved over
``--rounds`` rounds (min and median): ``python -c "import robometry"`` and
``robometry --help`` (start-up; target ≤ 0.5 s each), ``robometry study --help``
(what the study command imports, for the record) and ``robometry study`` warm (numba
cache and ``.pyc`` files filled by a first run; target ≤ 3.5 s), as it runs (its figures
drawn in a helper process, see ``robometry.report.drawing``) and with
``ROBOMETRY_THREADS=1`` (all in one process); then ``robometry
study`` cold, ``NUMBA_CACHE_DIR`` pointing to an empty folder so that every kernel
compiles (target ≤ 8 s; the ``.pyc`` files stay, as a fresh venv has them from pip;
the command compiles half of the kernels in a child process, see
``robometry.study.compile_ahead``, whose time counts as it ends before the study).
``PYTHONDONTWRITEBYTECODE`` is removed from the runs' environment: an installed
package reads its ``.pyc``. In process: the default study (ABB IRB 1410, paper
data) in under 15 s; a 1 000 000-configuration workspace map of all 30 parameters
(24 kinematic + 6 stiffness) in at most 8 s (issue 13) and under 4 GB peak memory, on
one thread and on every core (``ROBOMETRY_THREADS``; ``--configs 0`` skips both). Each
in-process task runs in a fresh subprocess after a warm-up run in it (numba
compilation excluded), so that the peak resident memory (``ru_maxrss``) is the task's
own. ``--kernels`` lists each numba kernel a cold default study compiles, with its
compile time, all in one process (``run_study`` without the command's child).

    python benchmarks/bench_study.py [--configs 1000000] [--rounds 5] [--kernels]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from timing import cpu_model, save_results

TASK = r"""
import json, os, resource, sys, time, tempfile
for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
import numpy as np
import robometry
from robometry.analysis.workspace import workspace_map
from robometry.report.html import write_report
from robometry.simulation.errors import load_errors
from robometry.stiffness import Payload
from robometry.study.pipeline import paper_config, run_study

task, n = sys.argv[1], int(sys.argv[2])
out = tempfile.mkdtemp()
if task == "study":
    def run():
        write_report(run_study(paper_config()), out + "/study")
    run()  # warm-up: numba caches, imports
else:
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0, 0, 0.12, 0, 0, 0]))
    err = load_errors("paper", abb)
    load = Payload(5.0, np.array([0.03, 0.0, 0.06]))
    def run():
        m = workspace_map(abb, err, np.random.default_rng(1), n_configs=n, payload=load)
        assert m.sensitivity.shape == (n, 30)
    workspace_map(abb, err, np.random.default_rng(1), n_configs=1000, payload=load)
t = time.perf_counter()
run()
dt = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"seconds": dt, "peak_mb": peak}))
"""


KERNELS = r"""
import json, sys, tempfile, time
from numba.core import event

class Recorder(event.Listener):
    # one row per compilation: kernel, argument types, wall seconds (a kernel compiled
    # inside another's compilation counts in both), CPU seconds of its own (without
    # the kernels compiled inside it: the column sums to the whole compilation)
    def __init__(self):
        self.stack, self.rows = [], []
    def on_start(self, ev):
        self.stack.append([time.perf_counter(), time.process_time(), 0.0])
    def on_end(self, ev):
        f, args = ev.data["dispatcher"].py_func, str(ev.data["args"])
        t0, c0, inner = self.stack.pop()
        cpu = time.process_time() - c0
        if self.stack:
            self.stack[-1][2] += cpu
        self.rows.append([f"{f.__module__}.{f.__qualname__}", args,
                          time.perf_counter() - t0, cpu - inner])

recorder = Recorder()
event.register("numba:compile", recorder)
from robometry.report.html import write_report
from robometry.study.pipeline import paper_config, run_study
write_report(run_study(paper_config()), tempfile.mkdtemp() + "/study")
print(json.dumps(recorder.rows))
"""


def run_task(task: str, n: int, threads: int = 1) -> dict[str, float]:
    """Run one task in a fresh interpreter with ``ROBOMETRY_THREADS=threads``; its time
    [s] and peak memory [MB]."""
    proc = subprocess.run([sys.executable, "-c", TASK, task, str(n)], capture_output=True,
                          text=True, check=True,
                          env={**os.environ, "ROBOMETRY_THREADS": str(threads)})
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def console_script() -> str:
    """The ``robometry`` console script of this Python's environment."""
    script = Path(sys.executable).with_name("robometry")
    if not script.is_file():
        sys.exit(f"{script} not found: install robometry in this environment "
                 "(pip install -e .) and run the benchmark with its Python")
    return str(script)


def baseline_script(checkout: Path) -> list[str]:
    """The baseline checkout's console script as a command: what the script pip would
    write for its ``[project.scripts]`` entry does (import the entry point, call it)."""
    import tomllib

    entry = tomllib.loads((checkout / "pyproject.toml").read_text(encoding="utf-8"))[
        "project"]["scripts"]["robometry"]
    module, func = entry.split(":")
    return [sys.executable, "-c", f"import sys; from {module} import {func}; "
            f"sys.argv[0] = 'robometry'; sys.exit({func}())"]


def shell_env(**extra: str) -> dict[str, str]:
    """The environment of a run from the shell: one thread, ``.pyc`` files used."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", **extra}


def shell_seconds(cmd: list[str], env: dict[str, str]) -> float:
    """Wall time [s] of ``cmd`` in a fresh process, from start to exit."""
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def shell_timings(rounds: int, cold_runs: int, tmp: Path, baseline: Path | None
                  ) -> dict[str, dict[str, list[float]]]:
    """Start-up and the warm study from the shell, interleaved (this checkout and, when
    given, the ``baseline`` checkout's ``src`` first on ``PYTHONPATH``); then
    ``cold_runs`` cold studies each, interleaved too. Result: version → route → seconds."""
    versions = {"this": ([console_script()], shell_env())}
    if baseline is not None:
        versions["baseline"] = (baseline_script(baseline),
                                shell_env(PYTHONPATH=str(baseline.resolve() / "src")))
    routes = {"import": None, "help": ["--help"], "study-help": ["study", "--help"],
              "warm": ["study", "--out", str(tmp / "study")],
              "warm-1": ["study", "--out", str(tmp / "study")]}
    one_core = {"warm-1": {"ROBOMETRY_THREADS": "1"}}  # no figure helper process

    def command(version: str, route: str) -> list[str]:
        args = routes[route]
        return [sys.executable, "-c", "import robometry"] if args is None else \
            [*versions[version][0], *args]
    out: dict[str, dict[str, list[float]]] = {
        v: {k: [] for k in [*routes, "cold"]} for v in versions}
    for version, (_, env) in versions.items():
        shell_seconds(command(version, "warm"), env)  # fills the numba cache and the .pyc
    for _ in range(rounds):
        for route in routes:
            for version, (_, env) in versions.items():
                out[version][route].append(shell_seconds(command(version, route),
                                                         {**env, **one_core.get(route, {})}))
    for _ in range(cold_runs):
        for version, (script, env) in versions.items():
            cache = tmp / f"empty-numba-cache-{version}"
            out[version]["cold"].append(shell_seconds(
                [*script, "study", "--out", str(tmp / "cold")],
                {**env, "NUMBA_CACHE_DIR": str(cache)}))
            shutil.rmtree(cache, ignore_errors=True)
    return out


def cold_kernels(tmp: Path) -> list[tuple[str, str, float, float]]:
    """Each kernel a cold default study compiles (empty numba cache), in one process:
    (kernel, argument types, wall seconds with the kernels compiled inside it, CPU
    seconds of its own), most CPU first."""
    env = shell_env(NUMBA_CACHE_DIR=str(tmp / "kernels-numba-cache"))
    proc = subprocess.run([sys.executable, "-c", KERNELS], capture_output=True, text=True,
                          check=True, env=env)
    rows = [(str(a), str(b), float(c), float(d)) for a, b, c, d in
            json.loads(proc.stdout.strip().splitlines()[-1])]
    return sorted(rows, key=lambda r: -r[3])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1_000_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--cold-runs", type=int, default=2,
                        help="cold studies per version (each compiles every kernel)")
    parser.add_argument("--kernels", action="store_true",
                        help="also list the kernels a cold study compiles")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="a checkout to compare with, e.g. `git worktree add /tmp/before "
                        "COMMIT`: its src goes first on PYTHONPATH, routes interleaved")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/RESULTS-study.md"))
    args = parser.parse_args()
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as folder:
        shells = shell_timings(args.rounds, args.cold_runs, Path(folder), args.baseline)
        kernels = cold_kernels(Path(folder)) if args.kernels else None
    study = run_task("study", 0)
    wmap = run_task("map", args.configs) if args.configs else None
    cores = len(os.sched_getaffinity(0))
    wmap_all = run_task("map", args.configs, cores) if args.configs and cores > 1 else None
    load = os.getloadavg()

    sh = shells["this"]
    base = shells.get("baseline")

    def row(label: str, ts: list[float], target: float | None) -> str:
        best, med = min(ts), float(np.median(ts))
        met = "—" if target is None else ("yes" if best <= target else "NO")
        return (f"| {label} | {best:.2f} | {med:.2f} | "
                f"{'—' if target is None else f'≤ {target:g}'} | — | — | {met} |")

    def compared(route: str) -> str:
        assert base is not None
        a, b = sh[route], base[route]
        return (f"| {route} | {min(b):.2f} | {np.median(b):.2f} | {min(a):.2f} | "
                f"{np.median(a):.2f} | {np.median(b) / np.median(a):.2f} |")
    n = args.rounds
    lines = [
        "# Study benchmark results", "",
        f"- **date (UTC)**: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M:%S}",
        f"- **machine**: {platform.machine()} ({cpu_model()}), nproc {os.cpu_count()}, "
        f"load average {load_start[0]:.1f} at the start, {load[0]:.1f} / {load[1]:.1f} / "
        f"{load[2]:.1f} (1/5/15 min) at the end: shared and loaded, times are inflated and "
        "noisy",
        f"- **versions**: Python {platform.python_version()}",
        "- **threads**: 1 (NUMBA/OMP/OPENBLAS/MKL_NUM_THREADS=1; ROBOMETRY_THREADS=1 in "
        "process, unset from the shell, except where a row says otherwise: unset, the study "
        "command draws its figures in one helper process on a machine with two cores or more)",
        f"- **command**: `python benchmarks/bench_study.py --configs {args.configs} "
        f"--rounds {args.rounds} --cold-runs {args.cold_runs}"
        f"{' --kernels' if args.kernels else ''}"
        f"{f' --baseline {args.baseline}' if args.baseline else ''}` (with the Python "
        "of the environment robometry is installed in)",
        "- **method**: from the shell, each run a fresh process of the console script "
        "`robometry` (start to exit), the routes interleaved in each round, `.pyc` files "
        "written and read; cold: `NUMBA_CACHE_DIR` an empty folder. In process: each task in "
        "a fresh subprocess after a warm-up run in it (numba compilation excluded); peak "
        "memory = ru_maxrss of that process (includes the interpreter and libraries, about "
        "250 MB)", "",
        "| task | time [s] (min) | median [s] | target [s] | peak memory [MB] | target [MB] "
        "| met? |",
        "|---|---|---|---|---|---|---|",
        row(f"`python -c \"import robometry\"` from the shell, {n} runs", sh["import"], 0.5),
        row(f"`robometry --help` from the shell (start-up), {n} runs", sh["help"], 0.5),
        row(f"`robometry study --help` from the shell (the study command's imports), {n} runs",
            sh["study-help"], None),
        row(f"`robometry study` warm from the shell (figures drawn in a helper process), "
            f"{n} runs", sh["warm"], 3.5),
        row(f"`robometry study` warm from the shell, `ROBOMETRY_THREADS=1` (one process), "
            f"{n} runs", sh["warm-1"], None),
        *([row(f"`robometry study` cold (empty NUMBA_CACHE_DIR), {args.cold_runs} runs",
               sh["cold"], 8.0)] if args.cold_runs > 0 else []),
        f"| default study (`robometry study`: sensitivity, Monte Carlo 1000 robots, 2000-config "
        f"maps, design, validation, HTML report), in process | {study['seconds']:.2f} | — | < 15 | "
        f"{study['peak_mb']:.0f} | — | {'yes' if study['seconds'] < 15 else 'NO'} |",
    ]
    if wmap is not None:
        lines.append(
            f"| workspace map, {args.configs} configurations × 30 parameters | "
            f"{wmap['seconds']:.2f} | — | ≤ 8 | {wmap['peak_mb']:.0f} | < 4096 | "
            f"{'yes' if wmap['seconds'] <= 8 and wmap['peak_mb'] < 4096 else 'NO'} |")
    if wmap_all is not None:
        lines.append(
            f"| same, on {cores} threads (`ROBOMETRY_THREADS={cores}`: chunks on threads) | "
            f"{wmap_all['seconds']:.2f} | — | ≤ 8 | {wmap_all['peak_mb']:.0f} | < 4096 | "
            f"{'yes' if wmap_all['seconds'] <= 8 and wmap_all['peak_mb'] < 4096 else 'NO'} |")
    if base is not None:
        lines += ["", f"Before and after, interleaved in the same rounds (baseline: "
                  f"`{args.baseline}`, its src first on PYTHONPATH, same environment; its "
                  "console-script entry point called as pip's script would) [s]:", "",
                  "| route | baseline min | baseline median | this min | this median | "
                  "speed-up (medians) |", "|---|---|---|---|---|---|",
                  *(compared(r) for r in sh if sh[r])]
    if kernels is not None:
        lines += ["", "Kernels a cold default study compiles, all in one process (`run_study`; "
                  "one row per compilation, most CPU first; "
                  f"{len(kernels)} in all, {sum(k[3] for k in kernels):.1f} CPU-s of "
                  "compilation; wall: with the kernels compiled inside it):",
                  "", "| kernel | argument types | wall [s] | CPU, own [s] |",
                  "|---|---|---|---|",
                  *(f"| `{k}` | `{a[:80]}` | {t:.2f} | {c:.2f} |" for k, a, t, c in kernels)]
    text = "\n".join(lines) + "\n"
    print(text)
    save_results(args.out, text)  # the notes after it stay as they are


if __name__ == "__main__":
    main()
