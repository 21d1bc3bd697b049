"""The report's figures drawn in a helper process: the same PNGs as drawn here, every
figure delivered when the helper fails, dies or is not wanted, the study's partial
results handed over as each step ends, and the CLI's report identical to the API's."""

from __future__ import annotations

import base64
import filecmp
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import cast

import numpy as np
import pytest

from robometry.report import drawing
from robometry.report.drawing import FigureDrawer, FigureJob, draw
from robometry.report.html import _FIGURES, FigureFeed, figure_jobs, write_report
from robometry.study.config import SensitivityConfig, StudySteps, load_config
from robometry.study.pipeline import StudyResult, paper_config, run_study

RNG = np.random.default_rng(3)
JOBS: dict[str, FigureJob] = {
    "ecdf": ("ecdf_figure", ({f"P{i}": RNG.normal(size=40) for i in range(5)}, "AP_P [mm]",
                             "t"), {}),
    "hist": ("histogram", ({"arc vs ISO": RNG.normal(size=60)}, "x", "t", 0.3,
                           "paper: +37.4 % (one real abb-irb1410)"), {}),
}


def test_a_helper_draws_the_same_png_as_this_process() -> None:
    with FigureDrawer(helper=True) as drawer:
        assert drawer.helper_running
        for key, job in JOBS.items():
            drawer.submit(key, job)
        drawer.submit("none", None)
        got = drawer.results()
        assert drawer.delivered == set(JOBS)  # the helper drew them, not the fallback
    assert got["none"] is None
    for key, job in JOBS.items():
        png = got[key]
        assert png is not None and base64.b64decode(png).startswith(b"\x89PNG")
        assert png == draw(job), key


def test_figures_a_dead_helper_owed_are_drawn_here() -> None:
    with FigureDrawer(helper=True) as drawer:
        assert drawer._helper is not None
        drawer._helper.proc.kill()  # dies before or while it draws
        for key, job in JOBS.items():
            drawer.submit(key, job)
        got = drawer.results()
    assert got == {key: draw(job) for key, job in JOBS.items()}


def test_a_figure_that_fails_in_the_helper_fails_here_with_its_own_error() -> None:
    bad: FigureJob = ("ecdf_figure", ({"P1": np.zeros(3)},), {})  # xlabel, title missing
    with FigureDrawer(helper=True) as drawer:
        drawer.submit("bad", bad)
        drawer.submit("ecdf", JOBS["ecdf"])
        with pytest.raises(TypeError, match="xlabel"):
            drawer.results()


def test_the_helper_is_gone_when_the_drawer_closes() -> None:
    with FigureDrawer(helper=True) as drawer:
        assert drawer._helper is not None
        proc = drawer._helper.proc
        assert proc.poll() is None
    assert proc.poll() is not None


def _twin_pid(drawer: FigureDrawer) -> int:
    """The pid of the helper's twin, once the helper has imported matplotlib and forked
    it (Linux: the kernel lists a process's children)."""
    assert drawer._helper is not None
    pid = drawer._helper.proc.pid
    children = Path(f"/proc/{pid}/task/{pid}/children")
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        found = children.read_text().split()
        if found:
            return int(found[0])
        time.sleep(0.05)
    raise AssertionError("the helper forked no twin")


linux_only = pytest.mark.skipif(not Path("/proc/self/task").is_dir(),
                                reason="reads a process's children from /proc")


@linux_only
def test_the_helper_draws_with_its_twin_and_a_dead_twin_costs_no_figure() -> None:
    with FigureDrawer(helper=True) as drawer:
        assert drawer._helper is not None and len(drawer._helper.slots) == drawing.HELPER_SLOTS
        twin = _twin_pid(drawer)
        os.kill(twin, signal.SIGKILL)
        for key, job in JOBS.items():
            drawer.submit(key, job)
        got = drawer.results()
        assert drawer.delivered == set(JOBS)  # the helper drew both, none fell back here
    assert got == {key: draw(job) for key, job in JOBS.items()}


@linux_only
def test_the_twin_ends_with_the_drawer() -> None:
    with FigureDrawer(helper=True) as drawer:
        twin = _twin_pid(drawer)
        drawer.submit("ecdf", JOBS["ecdf"])
        drawer.results()
    deadline = time.monotonic() + 30.0
    while not _ended(twin) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _ended(twin)


@linux_only
def test_the_twin_ends_with_the_helper_even_mid_figure() -> None:
    # a twin stuck in a figure reads no end of its jobs: it ends with its parent
    with FigureDrawer(helper=True) as drawer:
        twin = _twin_pid(drawer)
        for key, job in JOBS.items():  # one each: the twin is past its start-up then
            drawer.submit(key, job)
        deadline = time.monotonic() + 120.0
        while drawer.delivered != set(JOBS) and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(twin, signal.SIGSTOP)  # stands in for a figure that never ends
        assert drawer._helper is not None
        drawer._helper.proc.kill()
        deadline = time.monotonic() + 30.0
        while not _ended(twin) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _ended(twin)


def _ended(pid: int) -> bool:
    """Whether process ``pid`` has ended (gone, or a zombie its new parent has not yet
    reaped)."""
    try:
        return "State:\tZ" in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True


def test_no_helper_on_one_core_or_when_asked_for_one_thread(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("robometry.kinematics._threads.available_cores", lambda: 4)
    for one in ("1", " 01 "):
        monkeypatch.setenv("ROBOMETRY_THREADS", one)
        assert not drawing.helper_wanted()
    monkeypatch.setenv("ROBOMETRY_THREADS", "2")
    assert drawing.helper_wanted()
    monkeypatch.delenv("ROBOMETRY_THREADS")
    assert drawing.helper_wanted()
    monkeypatch.setattr("robometry.kinematics._threads.available_cores", lambda: 1)
    assert not drawing.helper_wanted()
    with FigureDrawer() as drawer:  # no helper: drawn here, on request
        drawer.submit("ecdf", JOBS["ecdf"])
        assert not drawer.helper_running
        assert drawer.results() == {"ecdf": draw(JOBS["ecdf"])}


def test_a_job_that_cannot_be_pickled_is_drawn_here_without_waiting(
        capsys: pytest.CaptureFixture[str]) -> None:
    class Samples(dict[str, np.ndarray]):  # a local class: its objects do not pickle
        pass

    unpicklable: FigureJob = ("ecdf_figure", (Samples(P1=RNG.normal(size=20)), "x", "t"), {})
    with pytest.raises(Exception, match="local"):
        pickle.dumps(unpicklable)
    with FigureDrawer(helper=True) as drawer:
        drawer.submit("local", unpicklable)
        drawer.submit("hist", JOBS["hist"])
        start = time.monotonic()
        got = drawer.results()
        assert time.monotonic() - start < 30.0  # not the timeout's wait
        assert drawer.delivered == {"hist"}
    assert got == {"local": draw(unpicklable), "hist": draw(JOBS["hist"])}
    assert "Traceback" not in capsys.readouterr().err


def test_a_drawer_serves_one_report() -> None:
    drawer = FigureDrawer()
    drawer.submit("ecdf", JOBS["ecdf"])
    with pytest.raises(ValueError, match="submitted already"):
        drawer.submit("ecdf", JOBS["hist"])
    drawer.results()
    with pytest.raises(RuntimeError, match="new one"):
        drawer.submit("hist", JOBS["hist"])
    with pytest.raises(RuntimeError, match="called already"):
        drawer.results()


def test_what_the_helper_prints_does_not_spoil_its_answers(tmp_path: Path) -> None:
    # a library writing to the helper's stdout would corrupt the answers on that pipe
    (tmp_path / "sitecustomize.py").write_text("print('noise from a library')\n")
    env_path = os.environ.get("PYTHONPATH", "")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env_path])
    sys.path.insert(0, str(tmp_path))  # the helper gets this process's path
    try:
        with FigureDrawer(helper=True) as drawer:
            drawer.submit("hist", JOBS["hist"])
            got = drawer.results()
            assert drawer.delivered == {"hist"}
    finally:
        sys.path.remove(str(tmp_path))
        os.environ["PYTHONPATH"] = env_path
    assert got["hist"] == draw(JOBS["hist"])


TINY = paper_config().model_copy(update={
    "sensitivity": SensitivityConfig(cycles=5, repetitions=10, combined_robots=10),
    "study": StudySteps(map_configs=60, design_points=3, validation_robots=5)})


@pytest.fixture(scope="module")
def handed_over() -> tuple[StudyResult, list[tuple[str, dict[str, object]]]]:
    steps: list[tuple[str, dict[str, object]]] = []
    result = run_study(TINY, done=lambda step, fields: steps.append((step, dict(fields))))
    return result, steps


def test_each_step_hands_over_the_result_fields_it_made(
        handed_over: tuple[StudyResult, list[tuple[str, dict[str, object]]]]) -> None:
    result, steps = handed_over
    seen: dict[str, object] = {}
    for _, fields in steps:
        assert not set(fields) & set(seen)  # each field once
        seen.update(fields)
    assert set(seen) == set(StudyResult.__dataclass_fields__)
    for name, value in seen.items():
        assert value is getattr(result, name), name


def test_a_feed_submits_every_figure_while_the_study_runs(
        handed_over: tuple[StudyResult, list[tuple[str, dict[str, object]]]],
        tmp_path: Path) -> None:
    result, steps = handed_over
    drawer = FigureDrawer()
    feed = FigureFeed(drawer)
    for step, fields in steps[:-2]:  # before validation: its histogram not yet
        feed(step, fields)
    assert "maps" in drawer and "plan" in drawer and "validation" not in drawer
    for step, fields in steps[-2:]:
        feed(step, fields)
    fed = write_report(result, tmp_path / "fed", drawer)
    plain = write_report(result, tmp_path / "plain")
    assert fed.read_bytes() == plain.read_bytes()


def test_the_cli_report_equals_the_api_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from robometry.cli import main

    monkeypatch.setattr(drawing, "helper_wanted", lambda: True)  # a helper on any machine
    delivered: list[frozenset[str]] = []
    results = FigureDrawer.results

    def recorded(self: FigureDrawer) -> dict[str, str | None]:
        got = results(self)
        delivered.append(self.delivered)
        return got
    monkeypatch.setattr(FigureDrawer, "results", recorded)
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[sensitivity]\ncycles = 5\nrepetitions = 10\ncombined_robots = 10\n"
                   "[study]\nmap_configs = 60\ndesign_points = 3\nvalidation_robots = 5\n")
    monkeypatch.setattr("sys.argv", ["robometry", "study", "--config", str(cfg),
                                     "--out", str(tmp_path / "cli")])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code in (0, None), capsys.readouterr().err
    # every figure came from the helper, none from the fallback
    assert delivered == [{"plan", "kinematic", "maps", "montecarlo", "validation"}]
    write_report(run_study(load_config(cfg)), tmp_path / "api")
    cmp = filecmp.dircmp(tmp_path / "cli", tmp_path / "api")
    assert not cmp.diff_files and not cmp.left_only and not cmp.right_only
    assert not cmp.subdirs["tables"].diff_files


def test_an_unknown_figure_is_an_error_not_a_hang() -> None:
    with FigureDrawer(helper=True) as drawer:
        drawer.submit("x", ("no_such_figure", (), {}))
        with pytest.raises(AttributeError):
            drawer.results()


def test_each_figure_reads_only_the_fields_it_names(
        handed_over: tuple[StudyResult, list[tuple[str, dict[str, object]]]]) -> None:
    # what lets the feed build a figure before the study has ended
    result = handed_over[0]
    jobs = figure_jobs(result)
    for name, (needs, make) in _FIGURES.items():
        part = cast(StudyResult, SimpleNamespace(**{f: getattr(result, f) for f in needs}))
        assert pickle.dumps(make(part)) == pickle.dumps(jobs[name]), name


def test_the_helper_unpickles_the_jobs_without_the_kinematics(
        handed_over: tuple[StudyResult, list[tuple[str, dict[str, object]]]]) -> None:
    jobs = {k: v for k, v in figure_jobs(handed_over[0]).items() if v is not None}
    assert {"plan", "maps", "kinematic"} <= set(jobs)
    probe = ("import pickle, sys; pickle.loads(sys.stdin.buffer.read()); "
             "import robometry.report.figures; "
             "print(sorted(m for m in sys.modules if m.split('.')[0] in "
             "('numba', 'scipy', 'pandas', 'pydantic') or m.startswith('robometry.kinematics')))")
    out = subprocess.run([sys.executable, "-c", probe], input=pickle.dumps(jobs),
                         capture_output=True, check=True).stdout.decode()
    assert out.strip() == "[]"

