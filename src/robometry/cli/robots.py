"""``robometry robots`` and ``robometry robot show``: the built-in robots and their data."""

from __future__ import annotations

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from robometry.robot import builtin_robots, load_robot
from robometry.robot.model import RobotModel
from robometry.spatial import MM

console = Console()


def robots_table() -> Table:
    """One row per built-in robot: name, convention, joints, rated load, description."""
    table = Table(title="Built-in robots")
    for col in ("name", "convention", "joints", "rated load [kg]", "description"):
        table.add_column(col)
    for name in builtin_robots():
        m = load_robot(name)
        table.add_row(name, m.convention.upper(), str(m.n_joints), f"{m.rated_load_kg:g}",
                      m.description)
    return table


def _fmt(value: float, digits: int = 4) -> str:
    return "—" if not np.isfinite(value) else f"{value:.{digits}g}"


def parameter_tables(model: RobotModel) -> tuple[Table, Table]:
    """Kinematic and limit parameters, then stiffness and mass parameters, in mm and deg."""
    conv = "modified D-H (a, alpha are a_{i-1}, α_{i-1})" if model.convention == "mdh" \
        else "standard D-H"
    kin = Table(title=f"{model.name}: {conv}; lengths in mm, angles in deg")
    for h in ("joint", "theta", "d", "a", "alpha", "beta", "min", "max"):
        kin.add_column(h, justify="right")
    for i in range(model.n_joints):
        kin.add_row(
            str(i + 1), f"{np.degrees(model.theta[i]):g}", f"{model.d[i] / MM:g}",
            f"{model.a[i] / MM:g}", f"{np.degrees(model.alpha[i]):g}",
            f"{np.degrees(model.beta[i]):g}", f"{np.degrees(model.q_min[i]):g}",
            f"{np.degrees(model.q_max[i]):g}",
        )
    est = " (estimate)" if "stiffness" in model.estimates else ""
    dyn = Table(title=f"{model.name}: joint stiffness{est} k ± σ_k in N·m/rad, link mass in kg, "
                "centre of gravity in the link frame in mm")
    for h in ("joint", "k", "σ_k", "mass", "CoG"):
        dyn.add_column(h, justify="right")
    for i in range(model.n_joints):
        cog = ", ".join(f"{v / MM:.2f}" for v in model.link_cog[i])
        dyn.add_row(str(i + 1), _fmt(model.stiffness[i]), _fmt(model.stiffness_std[i]),
                    f"{model.link_mass[i]:g}", cog if model.link_mass[i] else "—")
    return kin, dyn


def register(app: typer.Typer) -> None:
    """Add ``robots`` and ``robot show`` to ``app``."""

    @app.command("robots")
    def robots() -> None:
        """List the built-in robots."""
        console.print(robots_table())

    robot_app = typer.Typer(help="Inspect a robot model.", no_args_is_help=True)
    app.add_typer(robot_app, name="robot")

    @robot_app.command("show")
    def show(
        name: str = typer.Argument(..., help="Built-in robot name or robot TOML file."),
    ) -> None:
        """Print the parameter table of a robot with units and sources."""
        model = load_robot(name)
        for table in parameter_tables(model):
            console.print(table)
        b, t = model.base, model.tool
        console.print(f"base: xyz = {np.round(b[:3] / MM, 4).tolist()} mm, "
                      f"abc = {np.round(np.degrees(b[3:]), 4).tolist()} deg")
        console.print(f"tool (measuring point in the flange): xyz = "
                      f"{np.round(t[:3] / MM, 4).tolist()} mm, "
                      f"abc = {np.round(np.degrees(t[3:]), 4).tolist()} deg")
        console.print(f"rated load: {model.rated_load_kg:g} kg")
        console.print("[bold]sources[/]")
        for group, source in model.sources.items():
            flag = " [yellow](estimate)[/]" if group in model.estimates else ""
            console.print(f"  {group}: {source}{flag}", highlight=False)
