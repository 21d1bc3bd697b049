"""``robometry simulate-measurements``, ``calibrate``, ``identify-stiffness`` and
``identify-repeatability``: outputs the rest of the tool reads, and bad input."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robometry
from robometry.cli import main
from robometry.identification import synthetic
from robometry.identification.data import write_measurements
from robometry.simulation.errors import load_errors

TOOL = "50,30,100"


def _cli(args: list[str], monkeypatch: pytest.MonkeyPatch,
         capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the console entry point in-process → (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["robometry", *args])
    monkeypatch.setenv("COLUMNS", "200")
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def kinematic_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("data") / "poses.csv"
    proc = subprocess.run([sys.executable, "-m", "robometry", "simulate-measurements",
                           "abb-irb1410", "--out", str(path), "--poses", "40", "--seed", "3",
                           "--tool-mm", TOOL], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return path


def test_calibrate_writes_robot_errors_json_and_figure(
        kinematic_csv: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    before = _digest(kinematic_csv)
    out = {k: tmp_path / f for k, f in (("json", "c.json"), ("robot", "cal.toml"),
                                        ("errors", "err.toml"), ("figure", "fig.png"))}
    code, stdout, stderr = _cli(
        ["calibrate", "abb-irb1410", str(kinematic_csv), "--tool-mm", TOOL,
         "--repetitions", "3", "--seed", "1", "--json", str(out["json"]),
         "--robot-out", str(out["robot"]), "--errors-out", str(out["errors"]),
         "--figure", str(out["figure"])], monkeypatch, capsys)
    assert code == 0, stderr
    assert "tool.rz" in stdout and "Hayati" in stdout
    assert _digest(kinematic_csv) == before  # inputs are never modified
    model = robometry.load_robot(out["robot"])
    assert "calibrated" in model.sources["kinematics"]
    assert str(kinematic_csv) in model.sources["kinematics"]
    errors = load_errors(out["errors"], model)
    assert "theta2" in errors.kinematic and "tool.rz" not in errors.kinematic
    doc = json.loads(out["json"].read_text())
    params = {p["name"]: p for p in doc["parameters"]}
    assert params["d2"]["unit"] == "mm" and params["theta2"]["unit"] == "mrad"
    assert params["theta2"]["std"] > 0 and params["tool.rz"]["std"] is None
    assert errors.kinematic["theta2"] == pytest.approx(params["theta2"]["std"] * 1e-3)
    assert doc["identifiability"]["rank"] == 27
    assert {r["name"] for r in doc["identifiability"]["removed"]} >= {"d3", "tool.rx"}
    assert set(doc["identifiability"]["observability"]) == {"O1", "O2", "O3", "O4", "O5"}
    assert len(doc["validation"]["rms_after_mm"]) == 3
    assert max(doc["validation"]["max_after_mm"]) < 0.1
    assert out["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_stiffness_and_repeatability_round_trip(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "s.csv"
    code, _, err = _cli(["simulate-measurements", "abb-irb1410", "--kind", "stiffness",
                         "--poses", "12", "--out", str(data), "--tool-mm", TOOL], monkeypatch,
                        capsys)
    assert code == 0, err
    code, stdout, err = _cli(["identify-stiffness", "abb-irb1410", str(data), "--tool-mm", TOOL,
                              "--repetitions", "4", "--json", str(tmp_path / "s.json"),
                              "--errors-out", str(tmp_path / "se.toml"),
                              "--robot-out", str(tmp_path / "sr.toml")], monkeypatch, capsys)
    assert code == 0, err
    assert "joint 1 is not identifiable" in stdout
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["joints"][0]["identified"] is False and doc["joints"][0]["std"] is None
    model = robometry.load_robot(tmp_path / "sr.toml")
    std = load_errors(tmp_path / "se.toml", model).stiffness_std
    assert std is not None and np.isnan(std[0]) and np.all(std[1:] > 0)

    rep = tmp_path / "r.csv"
    code, _, err = _cli(["simulate-measurements", "abb-irb1410", "--kind", "repeatability",
                         "--moves", "10", "--out", str(rep), "--tool-mm", TOOL,
                         "--no-kinematic-errors"], monkeypatch, capsys)
    assert code == 0, err
    code, _, err = _cli(["identify-repeatability", "abb-irb1410", str(rep), "--tool-mm", TOOL,
                         "--errors-out", str(tmp_path / "re.toml")], monkeypatch, capsys)
    assert code == 0, err
    errors = load_errors(tmp_path / "re.toml", robometry.load_robot("abb-irb1410"))
    assert errors.repeatability is not None and np.all(errors.repeatability.std_rad > 0)


def _edit(src: Path, dst: Path, old: str, new: str, count: int = 1) -> Path:
    dst.write_text(src.read_text().replace(old, new, count))
    return dst


@pytest.mark.parametrize(("old", "new", "message"), [
    ("x_mm", "x", r"line 1, column 'x': state units: rename to x_mm"),
    ("q3_deg", "q3", r"column 'q3': state units: rename to q3_deg"),
    ("q6_deg", "q7_deg", r"column 'q7_deg': the robot has 6 joints"),
    ("z_mm", "z_in", r"unit 'in' is not supported for z"),
])
def test_bad_headers_name_file_line_and_column(
        kinematic_csv: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], old: str, new: str, message: str) -> None:
    bad = _edit(kinematic_csv, tmp_path / "bad.csv", old, new)
    code, _, err = _cli(["calibrate", "abb-irb1410", str(bad)], monkeypatch, capsys)
    assert code == 2
    assert "bad.csv" in err
    assert re.search(message, " ".join(err.split()))
    assert "Traceback" not in err


def test_nan_short_row_missing_column_and_too_few_poses(
        kinematic_csv: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    lines = kinematic_csv.read_text().splitlines()
    cells = lines[3].split(",")
    cells[7] = "nan"
    nan = tmp_path / "nan.csv"
    nan.write_text("\n".join([*lines[:3], ",".join(cells), *lines[4:]]) + "\n")
    code, _, err = _cli(["calibrate", "abb-irb1410", str(nan)], monkeypatch, capsys)
    assert code == 2 and "line 4, column 'y_mm'" in " ".join(err.split())

    short = tmp_path / "short.csv"
    short.write_text("\n".join([*lines[:5], lines[5].rsplit(",", 1)[0], *lines[6:]]) + "\n")
    code, _, err = _cli(["calibrate", "abb-irb1410", str(short)], monkeypatch, capsys)
    assert code == 2 and "line 6: the row has 8 fields, the header 9" in " ".join(err.split())

    header = lines[0].split(",")
    keep = [k for k, h in enumerate(header) if h != "q4_deg"]
    missing = tmp_path / "missing.csv"
    missing.write_text("\n".join(",".join(r.split(",")[k] for k in keep) for r in lines) + "\n")
    code, _, err = _cli(["calibrate", "abb-irb1410", str(missing)], monkeypatch, capsys)
    assert code == 2 and "lacks the column(s) q4_deg" in " ".join(err.split())

    few = tmp_path / "few.csv"
    few.write_text("\n".join(lines[:10]) + "\n")
    code, _, err = _cli(["calibrate", "abb-irb1410", str(few), "--tool-mm", TOOL],
                        monkeypatch, capsys)
    assert code == 2
    assert "9 poses are too few" in " ".join(err.split())
    assert "at least 11 poses are needed" in " ".join(err.split())


def test_bad_input_exits_nonzero_without_traceback(kinematic_csv: Path, tmp_path: Path) -> None:
    bad = _edit(kinematic_csv, tmp_path / "bad.csv", "y_mm", "y")
    proc = subprocess.run([sys.executable, "-m", "robometry", "calibrate", "abb-irb1410",
                           str(bad)], capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "state units: rename to y_mm" in " ".join(proc.stderr.split())


def test_rank_deficient_data_warn_naming_the_parameters(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    abb = robometry.load_robot("abb-irb1410").with_tool(np.array([0.05, 0.03, 0.1, 0, 0, 0]))
    rng = np.random.default_rng(9)
    q = synthetic.random_joints(abb, 40, rng)
    q[:, 5] = 0.3  # joint 6 never moves: theta6 and the tool offset cannot be separated
    data = tmp_path / "q6.csv"
    write_measurements(data, synthetic.simulate_kinematic(abb, q, rng))
    code, out, err = _cli(["calibrate", "abb-irb1410", str(data), "--tool-mm", TOOL,
                           "--repetitions", "2"], monkeypatch, capsys)
    assert code == 0, err
    text = " ".join(out.split())
    assert "warning: the data are rank-deficient" in text and "theta6" in text


def test_repeatability_file_rejects_duplicate_moves(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    abb = robometry.load_robot("abb-irb1410")
    rng = np.random.default_rng(10)
    table = synthetic.simulate_repeatability(abb, 3, rng, synthetic.paper_repeatability(abb))
    path = tmp_path / "r.csv"
    write_measurements(path, table)
    lines = path.read_text().splitlines()
    lines[2] = lines[2].replace("1,2,", "1,1,", 1)
    path.write_text("\n".join(lines) + "\n")
    code, _, err = _cli(["identify-repeatability", "abb-irb1410", str(path)], monkeypatch, capsys)
    assert code == 2
    assert "line 3, column 'move': joint 1 move 1 appears twice" in " ".join(err.split())
