"""Implausible or misspelt input is a clear error, not a silent wrong answer (issue #10,
items 7–19 and the tracebacks), and one vocabulary across commands (issue #12, 6–9)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robometry
from robometry.cli import main
from robometry.errors import InputError, ModelError
from robometry.simulation.errors import load_errors
from robometry.study.config import default_errors, load_config
from robometry.study.pipeline import paper_config


def run(args: list[str], capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> tuple[int, str, str]:
    """The console entry point in-process: status, stdout, stderr (joined lines)."""
    monkeypatch.setattr(sys, "argv", ["robometry", *args])
    code = 0
    try:
        main()
    except SystemExit as exc:
        code = int(exc.code) if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err
    return code, out.out, " ".join(out.err.split())


ABB = robometry.load_robot("abb-irb1410")
ABB_FILE = Path(str(robometry.robot.loader.builtin_path("abb-irb1410")))
ERRORS_FILE = Path(str(ABB_FILE).replace("robot/data", "simulation/data"))


# --- unknown keys in every TOML, with the closest known name; a BOM is fine ------------

@pytest.mark.parametrize(("old", "new", "expected"), [
    ('cog_frame = "base-at-zero"', 'cog_fram = "base-at-zero"',
     "links.cog_fram: unknown key; did you mean 'cog_frame'?"),
    ('length = "mm"', 'length = "mm"\nlenght = "mm"', "units.lenght: unknown key; did you "
                                                       "mean 'length'?"),
    ('convention = "mdh"', 'convention = "mdh"\nrated_load = 5', "rated_load: unknown key; did "
                                                                 "you mean 'rated_load_kg'?"),
])
def test_robot_file_typos_name_the_key_and_the_closest_name(tmp_path: Path, old: str, new: str,
                                                            expected: str) -> None:
    text = ABB_FILE.read_text()
    assert old in text
    path = tmp_path / "r.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ModelError) as info:
        robometry.load_robot(path)
    assert f"{path}: {expected}" in str(info.value)


@pytest.mark.parametrize(("old", "new", "expected"), [
    ("[kinematic]", "[kinematics]", "kinematics: unknown key; did you mean 'kinematic'?"),
    ("[repeatability]", "[repeatibility]", "repeatibility: unknown key; did you mean "
                                           "'repeatability'?"),
    ('angle = "mrad"', 'angle = "mrad"\nangel = "mrad"', "units.angel: unknown key; did you "
                                                         "mean 'angle'?"),
    ("d1 = ", "dd1 = ", "kinematic.dd1: unknown parameter of this robot; did you mean 'd1'?"),
])
def test_error_table_typos_name_the_key(tmp_path: Path, old: str, new: str,
                                        expected: str) -> None:
    text = ERRORS_FILE.read_text()
    assert old in text
    path = tmp_path / "e.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as info:
        load_errors(path, ABB)
    assert f"{path}: {expected}" in str(info.value)


def test_a_byte_order_mark_is_accepted_in_every_toml(tmp_path: Path) -> None:
    for src, name in ((ABB_FILE, "r.toml"), (ERRORS_FILE, "e.toml")):
        (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
    (tmp_path / "c.toml").write_bytes(b"\xef\xbb\xbfseed = 3\n")
    assert robometry.load_robot(tmp_path / "r.toml").name == "abb-irb1410"
    assert load_errors(tmp_path / "e.toml", ABB).kinematic
    assert load_config(tmp_path / "c.toml").seed == 3


@pytest.mark.parametrize(("text", "expected"), [
    ("[sensitivty]\ncycles = 30\n", "sensitivty: unknown key; did you mean 'sensitivity'?"),
    ("[sensitivity]\nrepetitons = 30\n", "sensitivity.repetitons: unknown key; did you mean "
                                         "'repetitions'?"),
    ("seed = true\n", "seed: Input should be a valid integer, got True"),
    ('[sensitivity]\nrepetitions = "20"\n', "sensitivity.repetitions: Input should be a valid "
                                            "integer, got '20'"),
    ("[sensitivity]\nthreshold_mm = inf\n", "sensitivity.threshold_mm: Input should be a "
                                            "finite number, got inf"),
    ("[sensitivity]\nrepetitions = 1000000000000\n",
     "sensitivity.repetitions = 1000000000000: would need at least"),
    ("[study]\nmap_configs = 100000000000\n", "study.map_configs = 100000000000: would need"),
])
def test_study_configs_are_strict(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_config(path)
    assert f"{path}: {expected}" in " ".join(str(info.value).split())


def test_config_defaults_are_the_command_lines(tmp_path: Path) -> None:
    """A config holding only ``seed = 1`` is the study without a config (item 13)."""
    path = tmp_path / "c.toml"
    path.write_text("seed = 1\n")
    cfg, paper = load_config(path), paper_config()
    assert cfg.plan == paper.plan and cfg.load == paper.load
    assert cfg.sensitivity == paper.sensitivity and cfg.study == paper.study
    assert default_errors(cfg.robot, cfg.errors) == paper.errors


def test_config_paths_are_relative_to_the_config(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "cfg").mkdir()
    robometry.save_robot(ABB.with_tool(np.array([0, 0, 0.1, 0, 0, 0])),
                         tmp_path / "cfg" / "myrobot")
    (tmp_path / "cfg" / "c.toml").write_text('robot = "myrobot"\n')
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    cfg = load_config(Path("..") / "cfg" / "c.toml")
    assert Path(cfg.robot).resolve() == (tmp_path / "cfg" / "myrobot").resolve()


# --- units and scale against the robot ----------------------------------------------------

def test_a_robot_file_in_mm_declaring_metres_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "r.toml"
    path.write_text(ABB_FILE.read_text().replace('length = "mm"', 'length = "m"'))
    with pytest.raises(ModelError, match=r"reach of .* m, beyond any industrial robot.*"
                                         r"length = \"mm\""):
        robometry.load_robot(path)


@pytest.fixture(scope="module")
def kin_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("kin") / "kin.csv"
    sys.argv = ["robometry", "simulate-measurements", "abb-irb1410", "--poses", "20",
                "--out", str(path)]
    try:
        main()
    except SystemExit as exc:
        assert not exc.code
    return path


def _rewrite(src: Path, dst: Path, column: str, factor: float) -> Path:
    lines = src.read_text().splitlines()
    header = lines[0].split(",")
    cols = [i for i, h in enumerate(header) if h.startswith(column)]
    out = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        for i in cols:
            cells[i] = repr(float(cells[i]) * factor)
        out.append(",".join(cells))
    dst.write_text("\n".join(out) + "\n")
    return dst


@pytest.mark.parametrize(("column", "factor", "expected"), [
    ("x_mm", 1e-3, "look like metres"), ("y_mm", 1e-3, "look like metres"),
])
def test_metres_under_mm_columns_are_refused(kin_csv: Path, tmp_path: Path, column: str,
                                             factor: float, expected: str,
                                             capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "m.csv"
    for col in ("x_mm", "y_mm", "z_mm"):
        _rewrite(bad if bad.exists() else kin_csv, bad, col, factor)
    code, _, err = run(["calibrate", "abb-irb1410", str(bad), "--repetitions", "2"], capsys,
                       monkeypatch)
    assert code == 2 and f"{bad}: columns x_mm, y_mm, z_mm" in err and expected in err


def test_a_scaled_column_is_refused_against_the_model(kin_csv: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "s.csv"
    for col in ("x_mm", "y_mm", "z_mm"):
        _rewrite(bad if bad.exists() else kin_csv, bad, col, 0.1)  # cm read as mm
    code, _, err = run(["calibrate", "abb-irb1410", str(bad), "--repetitions", "2"], capsys,
                       monkeypatch)
    assert code == 2 and "times the" in err and "check the unit" in err


def test_radians_under_deg_columns_warn(kin_csv: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "r.csv"
    _rewrite(kin_csv, bad, "q", np.pi / 180)
    code, out, err = run(["calibrate", "abb-irb1410", str(bad), "--repetitions", "2"], capsys,
                         monkeypatch)
    text = " ".join((out + err).split())
    assert code == 2 and "look like radians" in text and str(bad) in text


def test_grams_as_load_kg_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    data = tmp_path / "st.csv"
    assert run(["simulate-measurements", "abb-irb1410", "--kind", "stiffness", "--poses", "4",
                "--out", str(data)], capsys, monkeypatch)[0] == 0
    bad = _rewrite(data, tmp_path / "g.csv", "load_kg", 1000.0)
    code, _, err = run(["identify-stiffness", "abb-irb1410", str(bad), "--repetitions", "2"],
                       capsys, monkeypatch)
    assert code == 2 and f"{bad}: column load_kg" in err and "grams?" in err
    code, _, err = run(["simulate-test", "abb-irb1410", "--commands", str(bad), "--load-kg",
                        "4230", "--out", str(tmp_path / "o.csv")], capsys, monkeypatch)
    assert code == 2


def test_calibrate_refuses_repeated_rows_and_infinite_sigmas(
        kin_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    lines = kin_csv.read_text().splitlines()
    dup = tmp_path / "d.csv"
    dup.write_text("\n".join([*lines, lines[1]]) + "\n")
    code, _, err = run(["calibrate", "abb-irb1410", str(dup), "--repetitions", "2"], capsys,
                       monkeypatch)
    assert code == 2 and f"{dup}: lines 2, {len(lines) + 1} hold the same joint values" in err
    for v in ("inf", "nan"):
        code, _, err = run(["calibrate", "abb-irb1410", str(kin_csv), "--position-sigma-um", v],
                           capsys, monkeypatch)
        assert code == 2 and "--position-sigma-um" in err and "positive finite" in err


def test_huge_counts_state_the_memory(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    code, _, err = run(["simulate-measurements", "abb-irb1410", "--poses", "1000000000000",
                        "--out", str(tmp_path / "x.csv")], capsys, monkeypatch)
    assert code == 2 and "would need at least" in err and "TB of memory" in err
    code, _, err = run(["simulate-test", "abb-irb1410", "--commands", str(tmp_path / "no.csv"),
                        "--cycles", "99999999999999999999999", "--out",
                        str(tmp_path / "y.csv")], capsys, monkeypatch)
    assert code == 2 and "--cycles" in err
    assert not (tmp_path / "x.csv").exists()


# --- the command line: quoting, stdout, vocabulary -------------------------------------

def test_simulate_test_quotes_pose_names_and_evaluate_reads_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    cmd = tmp_path / "cmd.csv"
    cmd.write_text('pose,x_mm,y_mm,z_mm,a_deg,b_deg,c_deg\n"P,1",900,0,700,180,0,0\n'
                   "P2,900,200,600,180,0,0\n")
    meas = tmp_path / "meas.csv"
    assert run(["simulate-test", "abb-irb1410", "--commands", str(cmd), "--cycles", "3",
                "--out", str(meas)], capsys, monkeypatch)[0] == 0
    assert meas.read_text().splitlines()[1].startswith('"P,1",1,')
    code, _, _ = run(["evaluate", "--commands", str(cmd), "--measurements", str(meas),
                      "--json", str(tmp_path / "e.json")], capsys, monkeypatch)
    assert code == 0 and "P,1" in json.loads((tmp_path / "e.json").read_text())["poses"]


def test_fk_json_stays_json_with_warnings_on_stderr(capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    code, out, err = run(["fk", "abb-irb1410", "--joints-deg", "200,0,0,0,0,0", "--json",
                          "--tool-mm", "0,0,100"], capsys, monkeypatch)
    assert code == 0 and "warning" in err and "outside their limits" in err
    flange = json.loads(out)
    code, out, _ = run(["fk", "abb-irb1410", "--joints-deg", "200,0,0,0,0,0", "--json"], capsys,
                       monkeypatch)
    assert flange["pose"] != json.loads(out)["pose"]


@pytest.mark.parametrize(("args", "new"), [
    (["plan", "abb-irb1410", "--auto", "--out", "p.csv", "--tool", "0,0,1"], "--tool-mm"),
    (["simulate-test", "abb-irb1410", "--commands", "c.csv", "--out", "m.csv", "--tool",
      "0,0,1"], "--tool-mm"),
    (["simulate-test", "abb-irb1410", "--commands", "c.csv", "--out", "m.csv", "--cg",
      "0,0,1"], "--load-cg-mm"),
])
def test_old_option_names_name_the_new_one(args: list[str], new: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run(args, capsys, monkeypatch)
    assert code == 2 and f"is now {new}" in err
    assert list(tmp_path.iterdir()) == []


def test_version(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    code, out, _ = run(["--version"], capsys, monkeypatch)
    assert code == 0 and out.strip() == f"robometry {robometry.__version__}"


def test_ctrl_c_is_a_message_not_a_traceback(capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    import robometry.cli as cli

    def interrupted() -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "app", interrupted)
    code, _, err = run(["robots"], capsys, monkeypatch)
    assert code == 130 and "interrupted" in err


def test_a_real_ctrl_c_in_a_command_is_the_message_and_status_130(tmp_path: Path) -> None:
    # typer turns KeyboardInterrupt into a silent exit 130: the program still says why
    probe = ("import sys, time\n"
             "import robometry.study.compile_ahead as ahead\n"
             "import robometry.study.pipeline as pipeline\n"
             "from robometry.cli import run\n"
             "def stuck(*args, **kwargs):\n"
             "    print('working', flush=True)\n"
             "    time.sleep(60)\n"
             "pipeline.run_study = stuck\n"
             "ahead.compile_ahead = lambda robot: False  # no kernels needed here\n"
             f"sys.argv = ['robometry', 'study', '--out', {str(tmp_path / 'r')!r}]\n"
             "run()\n")
    proc = subprocess.Popen([sys.executable, "-c", probe], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if "working" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted; no output was left half-written" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_plan_warns_near_gimbal_lock(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    _, _, err = run(["plan", "abb-irb1410", "--cube-center", "900,0,700", "--cube-edge", "200",
                     "--orientation", "0,90,0", "--out", str(tmp_path / "p.csv")], capsys,
                    monkeypatch)
    assert "gimbal lock" in err and "frame-independent orientation error" in err


# --- saved robots: clean numbers, their own name and lineage --------------------------

def test_save_robot_writes_clean_numbers_and_a_derived_name(tmp_path: Path) -> None:
    edited = ABB.with_parameters(theta2=ABB.theta[1] + 1e-4, a2=ABB.a[1] + 0.01 * 1e-3 * 3)
    path = tmp_path / "my-robot.toml"
    robometry.save_robot(edited, path)
    text = path.read_text()
    assert "e-1" not in text and "99999999" not in text and "00000000" not in text
    back = robometry.load_robot(path)
    assert back.name == "my-robot" and back.lineage == ("abb-irb1410",)
    np.testing.assert_allclose(back.kinematic_vector(), edited.kinematic_vector(), atol=1e-11)
    assert load_errors("paper", back).kinematic  # the paper's data still apply to it
    robometry.save_robot(ABB, tmp_path / "same.toml")  # unchanged: keeps its name
    assert robometry.load_robot(tmp_path / "same.toml").name == "abb-irb1410"
    with pytest.raises(ModelError, match="exists"):
        robometry.save_robot(ABB, path, overwrite=False)


# --- single-joint moves, options that do nothing, registration, unmeasured poses ------

def test_repeatability_rows_where_another_joint_moved_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    data = tmp_path / "rep.csv"
    assert run(["simulate-measurements", "abb-irb1410", "--kind", "repeatability", "--moves",
                "3", "--out", str(data)], capsys, monkeypatch)[0] == 0
    lines = data.read_text().splitlines()
    header = lines[0].split(",")
    j, q2 = header.index("joint"), header.index(next(h for h in header if h.startswith("q2")))
    row = lines[1].split(",")  # a joint-1 move
    assert row[j] == "1"
    row[q2] = str(float(row[q2]) + 5.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], ",".join(row), *lines[2:]]) + "\n")
    code, _, err = run(["identify-repeatability", "abb-irb1410", str(bad)], capsys, monkeypatch)
    assert code == 2 and f"{bad}, lines 2 and" in err and "differ in joint 2" in err


def test_ap_direction_without_a_direction_column_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    cmd, meas = _pose_test(tmp_path, capsys, monkeypatch)
    code, _, err = run(["evaluate", "--commands", str(cmd), "--measurements", str(meas),
                        "--ap-direction", "+x"], capsys, monkeypatch)
    assert code == 2 and "--ap-direction +x" in err and "no 'direction' column" in err


def _pose_test(tmp_path: Path, capsys: pytest.CaptureFixture[str],
               monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Path]:
    cmd = tmp_path / "cmd.csv"
    cmd.write_text("pose,x_mm,y_mm,z_mm,a_deg,b_deg,c_deg\nP1,900,0,700,180,0,0\n"
                   "P2,900,200,600,180,0,0\n")
    meas = tmp_path / "meas.csv"
    assert run(["simulate-test", "abb-irb1410", "--commands", str(cmd), "--cycles", "3",
                "--out", str(meas)], capsys, monkeypatch)[0] == 0
    return cmd, meas


def test_commanded_poses_without_measurements_are_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    cmd, meas = _pose_test(tmp_path, capsys, monkeypatch)
    cmd.write_text(cmd.read_text() + "P3,900,-200,600,180,0,0\n")
    code, _, err = run(["evaluate", "--commands", str(cmd), "--measurements", str(meas)],
                       capsys, monkeypatch)
    assert code == 0 and "1 commanded pose(s) have no measurements" in err and "P3" in err


def test_a_mirrored_registration_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    cmd, meas = _pose_test(tmp_path, capsys, monkeypatch)
    ref = tmp_path / "ref.csv"
    pts = [(0, 0, 0), (1000, 0, 0), (0, 1000, 0), (0, 0, 1000)]
    ref.write_text("point,x_mm,y_mm,z_mm,base_x_mm,base_y_mm,base_z_mm\n" + "".join(
        f"R{i},{x},{y},{z},{-x},{y},{z}\n" for i, (x, y, z) in enumerate(pts, 1)))
    code, _, err = run(["evaluate", "--commands", str(cmd), "--measurements", str(meas),
                        "--registration", str(ref)], capsys, monkeypatch)
    assert code == 2 and f"{ref}: the reference points fit" in err and "mirrored" in err


def test_positions_in_messages_count_from_one(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('[plan]\ntool_offset_mm = [0.0, "x", 0.0]\n')
    with pytest.raises(InputError, match=r"plan\.tool_offset_mm\[2\]"):
        load_config(path)
    robot = tmp_path / "r.toml"
    robot.write_text(ABB_FILE.read_text().replace("cog = [176.23, 0.43, 743.21]",
                                                  "cog = [176.23, nan, 743.21]"))
    with pytest.raises(ModelError, match=r"joints\[2\]\.cog\[2\]"):
        robometry.load_robot(robot)
    from robometry.kinematics.ik import ik

    with pytest.raises(robometry.errors.KinematicsError, match=r"IK target 2 contains"):
        ik(ABB, np.stack([ABB.fk(np.zeros(6)), np.full((4, 4), np.nan)]))


def test_infinite_options_and_huge_numbers_are_clear_errors(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    cmd, meas = _pose_test(tmp_path, capsys, monkeypatch)
    out = tmp_path / "o.json"
    code, _, err = run(["evaluate", "--commands", str(cmd), "--measurements", str(meas),
                        "--band-mm", "inf", "--json", str(out)], capsys, monkeypatch)
    assert code == 2 and "--band-mm inf: give a finite number" in err and not out.exists()
    lines = meas.read_text().splitlines()
    big = tmp_path / "big.csv"
    big.write_text("\n".join([lines[0], lines[1].replace(",1,", ",99999999999999999999999,", 1),
                              *lines[2:]]) + "\n")
    code, _, err = run(["evaluate", "--commands", str(cmd), "--measurements", str(big)], capsys,
                       monkeypatch)
    assert code == 2 and f"{big}, line 2, column 'cycle'" in err and "too large" in err
    code, _, err = run(["calibrate", "abb-irb1410", str(meas), "--repetitions",
                        "99999999999999999999"], capsys, monkeypatch)
    assert code == 2 and "--repetitions" in err
