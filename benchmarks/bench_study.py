"""Benchmark of the study (issue: workspace maps, design and the study report).

Targets: the default study (``robometry study``: ABB IRB 1410, paper data) in under
15 s; a 1 000 000-configuration workspace map of all 30 parameters (24 kinematic +
6 stiffness) in under 30 s and under 4 GB peak memory. Single thread. Each task runs
in a fresh subprocess after a warm-up run in the same process (numba compilation
excluded), so that the peak resident memory (``ru_maxrss``) is the task's own.

    python benchmarks/bench_study.py [--configs 1000000] [--out benchmarks/RESULTS-study.md]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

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


def run_task(task: str, n: int) -> dict[str, float]:
    """Run one task in a fresh interpreter; its time [s] and peak memory [MB]."""
    proc = subprocess.run([sys.executable, "-c", TASK, task, str(n)], capture_output=True,
                          text=True, check=True)
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1_000_000)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/RESULTS-study.md"))
    args = parser.parse_args()
    study = run_task("study", 0)
    wmap = run_task("map", args.configs)
    lines = [
        "# Study benchmark results", "",
        f"- **date (UTC)**: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M:%S}",
        f"- **machine**: {platform.processor() or platform.machine()}, nproc {os.cpu_count()}",
        f"- **versions**: Python {platform.python_version()}",
        "- **threads**: 1 (NUMBA/OMP/OPENBLAS/MKL_NUM_THREADS=1)",
        f"- **command**: `python benchmarks/bench_study.py --configs {args.configs}`",
        "- **method**: each task in a fresh subprocess after a warm-up run in it (numba "
        "compilation excluded); peak memory = ru_maxrss of that process (includes the "
        "interpreter and libraries, about 250 MB)", "",
        "| task | time [s] | target [s] | peak memory [MB] | target [MB] | met? |",
        "|---|---|---|---|---|---|",
        f"| default study (`robometry study`: sensitivity, Monte Carlo 1000 robots, 2000-config "
        f"maps, design, validation, HTML report) | {study['seconds']:.2f} | < 15 | "
        f"{study['peak_mb']:.0f} | — | {'yes' if study['seconds'] < 15 else 'NO'} |",
        f"| workspace map, {args.configs} configurations × 30 parameters | {wmap['seconds']:.2f}"
        f" | < 30 | {wmap['peak_mb']:.0f} | < 4096 | "
        f"{'yes' if wmap['seconds'] < 30 and wmap['peak_mb'] < 4096 else 'NO'} |",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
