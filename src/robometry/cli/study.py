"""``robometry study``: the main job — the paper's whole study for one robot, as a report."""

from __future__ import annotations

import gc
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console

from robometry.errors import InputError

if TYPE_CHECKING:
    from robometry.report.drawing import FigureDrawer
    from robometry.study.config import GlobalSensitivityConfig, StudyConfig

# The command's work and its libraries (NumPy, numba, pydantic, the report's matplotlib
# and jinja2) are imported when it runs: ``robometry study --help`` loads typer and rich.
console = Console()


def register(app: typer.Typer) -> None:
    """Add ``study`` to ``app``."""

    @app.command("study")
    def study_command(
        robot: str | None = typer.Option(
            None, "--robot", help="abb-irb1410 (default), ur5, kuka-kr240 or a robot file."),
        config: Path | None = typer.Option(None, "--config", help="Study configuration TOML."),
        out: Path = typer.Option(Path("robometry-study"), "--out", help="Report folder."),
        seed: int | None = typer.Option(None, "--seed", min=0, help="Random seed (default 1)."),
        sobol_samples: int | None = typer.Option(
            None, "--sobol-samples", min=0, help="Add the Sobol' step with N base samples (a "
            "power of two >= 16; 0: off); overrides global_sensitivity.samples."),
        dask: str | None = typer.Option(
            None, "--dask", help="Run the chunked sweeps on Dask: local:N (N worker processes) "
            "or a running scheduler's address, e.g. tcp://host:8786."),
    ) -> None:
        """Run the whole sensitivity study and write DIR/index.html with CSV and JSON."""
        from robometry.files import check_outputs
        from robometry.report import REPORT_KIND
        from robometry.report.drawing import FigureDrawer, helper_wanted
        from robometry.study.config import load_config

        with _libraries_frozen():
            # before the work, not after it
            check_outputs({}, [config, robot], folders={"--out": out}, folder_kind=REPORT_KIND)
            cfg = None
            if config is not None:
                cfg = load_config(config)
                check_outputs({}, [cfg.robot, *(v for v in cfg.errors.model_dump().values()
                                                if v)],
                              folders={"--out": out}, folder_kind=REPORT_KIND)
                updates: dict[str, object] = {}
                if robot is not None:
                    updates["robot"] = robot
                if seed is not None:
                    updates["seed"] = seed
                cfg = cfg.model_copy(update=updates)
            sobol = None if sobol_samples is None else sobol_config(sobol_samples)
            # the figures' helper process imports matplotlib while this one imports and
            # runs the study
            with FigureDrawer(helper_wanted()) as drawer:
                _study(cfg, robot, seed, sobol, out, dask, drawer)


def _study(cfg: StudyConfig | None, robot: str | None, seed: int | None,
           sobol: GlobalSensitivityConfig | None, out: Path, dask: str | None,
           drawer: FigureDrawer) -> None:
    """The study command's work on its checked input (``cfg`` from ``--config``, else the
    paper's setting for ``robot``), its figures drawn by ``drawer``."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from robometry.executor import open_executor
    from robometry.report.html import FigureFeed, write_report
    from robometry.study.compile_ahead import compile_ahead
    from robometry.study.pipeline import STEPS, paper_config, run_study

    if cfg is None:
        cfg = paper_config(robot or "abb-irb1410", 1 if seed is None else seed)
    if sobol is not None:
        cfg = cfg.model_copy(update={"global_sensitivity": sobol})
    start = time.perf_counter()
    with console.status("loading the kernels (a first run compiles them)…"):
        compile_ahead(str(cfg.robot))
    with console.status("starting the executor…"):
        executor = open_executor(dask)  # first: an unreachable scheduler fails fast
    with executor, Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  console=console, transient=False) as bar:
        task = bar.add_task(f"study of {cfg.robot}", total=len(STEPS) + 1)

        def advance(step: str) -> None:
            if bar.tasks[task].description != f"study of {cfg.robot}":
                bar.advance(task)
            bar.update(task, description=f"{cfg.robot}: {step}")

        result = run_study(cfg, progress=advance, executor=executor, done=FigureFeed(drawer))
        bar.advance(task)
        bar.update(task, description=f"{cfg.robot}: report")
        index = write_report(result, out, drawer)
        bar.advance(task)
        bar.update(task, description=f"{cfg.robot}: done")
    console.print(f"wrote {index} (and tables/*.csv, study.json) in "
                  f"{time.perf_counter() - start:.1f} s ({executor.describe()})")
    print_verdict(result)


@contextmanager
def _libraries_frozen() -> Iterator[None]:
    """The objects alive now (the imported libraries') out of the garbage collector's
    sight while the study runs: its full collections walk only what the study makes,
    which halves the collector's time. In-process callers get the collector back as it
    was."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def sobol_config(samples: int) -> GlobalSensitivityConfig:
    """The ``--sobol-samples`` value as the study's setting, checked by the same rule as
    the configuration key."""
    from pydantic import ValidationError

    from robometry.study.config import GlobalSensitivityConfig

    try:
        return GlobalSensitivityConfig(samples=samples)
    except ValidationError as exc:
        msg = exc.errors()[0]["msg"].removeprefix("Value error, ")
        raise InputError(f"--sobol-samples {samples}: {msg}") from None


def print_verdict(result: object) -> None:
    """The report's first screen for an 80-column terminal: the statements, wrapped,
    and the detection matrix transposed (a row per parameter)."""
    from rich.table import Table

    from robometry.report.verdict import CHARACTERISTICS, terminal_matrix_rows, verdict
    from robometry.study.pipeline import StudyResult

    assert isinstance(result, StudyResult)
    v = verdict(result)
    for text, _ in v.statements:
        console.print(f"  • {text}")
    s = result.setup.config.sensitivity
    table = Table(title=f"detected at the threshold ({s.threshold_mm:g} mm for AP_P and RP_l, "
                  f"{s.orientation_threshold_mrad:g} mrad for the angles)",
                  title_justify="left", box=None,
                  padding=(0, 1), caption="● detected  · below  / structural zero  "
                  "- not evaluated", caption_justify="left")
    table.add_column("parameter")
    for char in CHARACTERISTICS:
        table.add_column(char, justify="center")
    for row in terminal_matrix_rows(v):
        table.add_row(*row)
    console.print(table)
