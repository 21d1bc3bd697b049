"""``robometry evaluate-path`` end to end on synthetic data with known answers, and every
kind of bad input (ISO 9283:1998 clauses 8, 10, 11)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from robometry.cli import app, main

Z0 = 500.0  # mm, height of every synthetic path


def _csv(header: str, rows: list[tuple[Any, ...]]) -> str:
    return header + "\n" + "\n".join(",".join(str(v) if isinstance(v, int | str) else f"{v:.9f}"
                                              for v in r) for r in rows) + "\n"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _invoke(tmp_path: Path, *args: str) -> dict[str, Any]:
    """Run the CLI in-process, check it succeeded and that its inputs are unchanged; return
    the JSON it wrote."""
    inputs = [Path(a) for a in args if a.endswith(".csv")]
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in inputs}
    out = tmp_path / "out.json"
    result = CliRunner().invoke(app, ["evaluate-path", *args, "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in inputs} == before
    data: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
    assert data["standard"] == "ISO 9283:1998"
    assert data["units"]["position"] == "mm"
    return data


def _line(tmp_path: Path, n_cycles: int = 10, c_cmd: tuple[float, float] = (0.0, 0.0),
          c_offset: float = 0.0) -> tuple[Path, Path]:
    """A 400 mm line along x; attained 0.2 mm off in y, 0.1 mm in z, ±0.05 mm alternately in
    z; a = 180° commanded, attained 180.01° (written as −179.99°), c ramped along x."""
    xc = np.linspace(0.0, 400.0, 9)
    cc = np.interp(xc, [0.0, 400.0], c_cmd)
    cmd = _csv("point,x_mm,y_mm,z_mm,a_deg,b_deg,c_deg",
               [(f"C{i + 1}", x, 0.0, Z0, 180.0, 0.0, c) for i, (x, c) in enumerate(zip(
                   xc, cc, strict=True))])
    rows = []
    for j in range(1, n_cycles + 1):
        dz = 0.05 if j % 2 else -0.05
        for k, x in enumerate(np.arange(-20.0, 421.0, 2.0 + 0.1 * (j % 3))):  # unequal counts
            c = c_cmd[0] + (c_cmd[1] - c_cmd[0]) * x / 400.0 + c_offset  # linear beyond ends
            rows.append((j, 0.01 * k, x, 0.2, Z0 + 0.1 + dz, -179.99, 0.0, c))
    meas = _csv("cycle,t_s,x_mm,y_mm,z_mm,a_deg,b_deg,c_deg", rows)
    return _write(tmp_path, "line_cmd.csv", cmd), _write(tmp_path, "line_meas.csv", meas)


def test_straight_line_path_accuracy_and_repeatability(tmp_path: Path) -> None:
    c, m = _line(tmp_path)
    data = _invoke(tmp_path, "--commands", str(c), "--measurements", str(m))
    r = data["results"]
    assert data["kind"] == "path" and r["clause"] == "8.2*"
    assert r["AT_P"] == pytest.approx(np.hypot(0.2, 0.1), abs=1e-9)
    assert r["RT_P"] == pytest.approx(0.05, abs=1e-9)
    assert r["AT_a"] == pytest.approx(0.01, abs=1e-9)  # 180° vs −179.99°, unwrapped
    assert r["AT_c"] == pytest.approx(0.0, abs=1e-9)
    assert r["RT_a"] == pytest.approx(0.0, abs=1e-9)
    assert len(r["points"]) == 9 and r["points"][0]["point"] == "C1"
    assert data["units"]["orientation"] == "deg"
    assert data["settings"]["warnings"] == []


def test_reorientation_is_labelled(tmp_path: Path) -> None:
    c, m = _line(tmp_path, c_cmd=(0.0, 30.0), c_offset=0.05)
    data = _invoke(tmp_path, "--commands", str(c), "--measurements", str(m))
    r = data["results"]
    assert data["kind"] == "reorientation"
    assert r["characteristic"] == "path accuracy on reorientation" and r["clause"] == "8.3*"
    assert r["AT_c"] == pytest.approx(0.05, abs=1e-6)
    assert any("reorientation" in u for u in data["settings"]["unverified"])


def test_circle_with_radial_offset_and_noise(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    R, delta = 100.0, 0.3
    th_c = np.radians(np.arange(0.0, 360.0, 10.0))
    cmd = _csv("point,x_mm,y_mm,z_mm", [(f"K{i}", 1000 + R * np.cos(t), R * np.sin(t), Z0)
                                        for i, t in enumerate(th_c)])
    th = np.linspace(-0.1, 2 * np.pi, 3000)
    rows = []
    for j in range(1, 7):  # 6 cycles: fewer than ISO's 10, a warning
        dz = 0.05 if j % 2 else -0.05
        noise = rng.normal(0.0, 0.002, (th.size, 3))
        for k, t in enumerate(th):
            rows.append((j, 1000 + (R + delta) * np.cos(t) + noise[k, 0],
                         (R + delta) * np.sin(t) + noise[k, 1], Z0 + dz + noise[k, 2]))
    c = _write(tmp_path, "circle_cmd.csv", cmd)
    m = _write(tmp_path, "circle_meas.csv", _csv("cycle,x_mm,y_mm,z_mm", rows))
    data = _invoke(tmp_path, "--commands", str(c), "--measurements", str(m))
    r = data["results"]
    assert r["AT_P"] == pytest.approx(delta, abs=0.01)
    assert r["RT_P"] == pytest.approx(0.05, abs=0.02)
    assert r["AT_a"] is None
    assert any("6 cycle(s)" in w for w in data["settings"]["warnings"])


def _corner_path(overshoot: float, r: float = 2.0) -> list[tuple[float, float]]:
    """(0,0) → (100,0) → (100,100) mm, rounded with radius r and overshooting past the
    outgoing line by ``overshoot`` mm after the corner."""
    pts = [(x, 0.0) for x in np.arange(0.0, 100.0 - r, 0.1)]
    pts += [(100.0 - r + r * np.sin(p), r - r * np.cos(p))
            for p in np.linspace(0.0, np.pi / 2, 60)]
    pts += [(100.0 + overshoot * np.sin(np.pi * (y - r) / 20.0), y)
            for y in np.arange(r + 0.1, r + 20.0, 0.1)]
    pts += [(100.0, y) for y in np.arange(r + 20.0, 100.0, 0.5)]
    return pts


def test_cornering_with_known_overshoot(tmp_path: Path) -> None:
    cmd = _csv("point,x_mm,y_mm,z_mm", [("S", 0.0, 0.0, Z0), ("corner", 100.0, 0.0, Z0),
                                         ("E", 100.0, 100.0, Z0)])
    rows = [(j, x, y, Z0) for j, o in enumerate((4.9, 5.0, 5.1), start=1)
            for x, y in _corner_path(o)]
    c = _write(tmp_path, "corner_cmd.csv", cmd)
    m = _write(tmp_path, "corner_meas.csv", _csv("cycle,x_mm,y_mm,z_mm", rows))
    data = _invoke(tmp_path, "--kind", "cornering", "--commands", str(c), "--measurements",
                   str(m))
    (corner,) = data["results"]["corners"]
    assert corner["corner"] == "corner"
    assert corner["CR"] == pytest.approx(2.0 * (np.sqrt(2) - 1), abs=1e-3)
    assert corner["CO"] == pytest.approx(5.1, abs=1e-3)
    assert [cy["CO"] for cy in corner["cycles"]] == pytest.approx([4.9, 5.0, 5.1], abs=1e-3)
    assert data["settings"]["warnings"] == []


def test_velocity_with_known_speed(tmp_path: Path) -> None:
    cmd = _csv("point,x_mm,y_mm,z_mm", [("A", 0.0, 0.0, Z0), ("B", 500.0, 0.0, Z0)])
    rows: list[tuple[Any, ...]] = []
    ripple, w = 0.01, 2 * np.pi * 5.0  # mm, rad/s: speed ripple ±0.314 mm/s
    for j in range(1, 11):
        v = 202.0 + (1.0 if j % 2 else -1.0)  # mm/s
        ramp = 25.0  # mm of acceleration and deceleration, inside the trimmed ends
        ta = 2 * ramp / v
        t_end = ta + (500.0 - 2 * ramp) / v + ta
        t = np.arange(0.0, t_end, 0.002)
        x = np.where(t < ta, 0.5 * v / ta * t ** 2,
                     np.where(t < t_end - ta, ramp + v * (t - ta),
                              500.0 - 0.5 * v / ta * (t_end - t) ** 2))
        x = x + ripple * np.sin(w * t)
        rows += [(j, tt, xx, 0.0, Z0) for tt, xx in zip(t, x, strict=True)]
    c = _write(tmp_path, "v_cmd.csv", cmd)
    m = _write(tmp_path, "v_meas.csv", _csv("cycle,t_s,x_mm,y_mm,z_mm", rows))
    data = _invoke(tmp_path, "--kind", "velocity", "--commands", str(c), "--measurements",
                   str(m), "--command-speed-mm-s", "200")
    r = data["results"]
    assert r["AV"] == pytest.approx(1.0, abs=0.02)
    assert r["RV"] == pytest.approx(3 * np.sqrt(10 / 9) / 200 * 100, abs=0.02)
    assert r["FV"] == pytest.approx(2 * ripple * w, rel=0.03)
    assert r["section_start"] == pytest.approx(50.0) and r["section_end"] == pytest.approx(450.0)
    assert data["units"]["AV"] == "%" and data["units"]["speed"] == "mm/s"


def test_static_compliance_with_known_stiffness(tmp_path: Path) -> None:
    compliance = {"+x": 0.002, "-x": 0.0021, "+y": 0.003, "-y": 0.0031, "+z": 0.001,
                  "-z": 0.0011}  # mm/N
    units = {"x": 0, "y": 1, "z": 2}
    rows = []
    for cycle in (1, 2, 3):
        for d, cc in compliance.items():
            u = np.zeros(3)
            u[units[d[1]]] = 1.0 if d[0] == "+" else -1.0
            for f in (0.0, 50.0, 100.0, 150.0, 200.0):
                p = np.array([1000.0, 0.0, Z0]) + cc * f * u + 0.0005 * f * np.roll(u, 1)
                rows.append((d, f, cycle, *p))
    m = _write(tmp_path, "compliance.csv", _csv("direction,force_n,cycle,X,y_mm,z_mm", rows))
    data = _invoke(tmp_path, "--kind", "compliance", "--measurements", str(m), "--map", "X=x_mm")
    dirs = data["results"]["directions"]
    assert set(dirs) == set(compliance)
    for d, cc in compliance.items():
        assert dirs[d]["compliance"] == pytest.approx(cc, rel=1e-9)
        assert dirs[d]["per_step"] == pytest.approx([cc] * 12, rel=1e-9)
        assert dirs[d]["n_cycles"] == 3
    assert data["units"]["compliance"] == "mm/N"


def test_weaving_with_known_stroke_and_frequency(tmp_path: Path) -> None:
    cmd = _csv("point,x_mm,y_mm,z_mm", [("A", 0.0, 0.0, Z0), ("B", 200.0, 0.0, Z0)])
    rows: list[tuple[Any, ...]] = []
    for j in range(1, 4):
        t = np.arange(0.05, 9.9, 0.002)
        y = 2.1 * np.sin(2 * np.pi * 2.04 * t + 0.3 * j)  # stroke 4.2 mm, 2.04 Hz
        rows += [(j, tt, 20.0 * tt, yy, Z0) for tt, yy in zip(t, y, strict=True)]
    c = _write(tmp_path, "weave_cmd.csv", cmd)
    m = _write(tmp_path, "weave_meas.csv", _csv("cycle,t_ms,x_mm,y_mm,z_mm",
                                                [(r[0], r[1] * 1000, *r[2:]) for r in rows]))
    data = _invoke(tmp_path, "--kind", "weaving", "--commands", str(c), "--measurements",
                   str(m), "--weave-stroke-mm", "4", "--weave-frequency-hz", "2")
    r = data["results"]
    assert r["stroke"] == pytest.approx(4.2, rel=1e-3)
    assert r["frequency"] == pytest.approx(2.04, rel=1e-3)
    assert r["WS"] == pytest.approx(5.0, abs=0.1)
    assert r["WF"] == pytest.approx(2.0, abs=0.1)
    assert np.abs(r["lateral_direction"]) == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)
    assert len(r["cycles"]) == 3 and data["units"]["WS"] == "%"


# ------------------------------------------------------------------------ bad inputs

_LINE_CMD = "point,x_mm,y_mm,z_mm\nA,0,0,500\nB,100,0,500\n"


def _samples(n_cycles: int = 2, header: str = "cycle,t_s,x_mm,y_mm,z_mm") -> str:
    rows = [(j, 0.1 * k, -10.0 + 10.0 * k, 0.1, Z0) for j in range(1, n_cycles + 1)
            for k in range(13)]
    return _csv(header, rows)


def _run_main(args: list[str], capsys: pytest.CaptureFixture[str],
              monkeypatch: pytest.MonkeyPatch) -> tuple[int, str]:
    """The real console entry point (with its error wrapper), in-process."""
    monkeypatch.setattr(sys, "argv", ["robometry", *args])
    code = 0
    try:
        main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out + out.err


BAD_CASES: list[tuple[str, str, list[str], tuple[str, ...]]] = [
    ("missing column", _samples().replace("cycle,", "run,"), [],
     ("unknown column", "run")),
    ("no cycle column", "\n".join(",".join(r.split(",")[1:]) for r in
                                  _samples().splitlines()) + "\n", [],
     ("lacks the column", "cycle")),
    ("unit not stated", _samples().replace("x_mm", "x"), [],
     ("does not state its unit", "x_mm")),
    ("non-monotonic time", _samples().replace("\n1,0.500000000,", "\n1,0.050000000,"), [],
     ("line 7", "does not increase")),
    ("too few samples", _samples() + "3,0.0,0.0,0.0,500.0\n", [],
     ("cycle 3 has 1 sample(s)", "at least 2")),
    ("NaN", _samples().replace("\n2,0.300000000,20.000000000", "\n2,0.3,nan"), [],
     ("line 18", "column 'x_mm'", "nan")),
    ("one cycle", _samples(n_cycles=1), [], ("at least 2 cycles",)),
    ("path misses a plane", _samples().replace(",-10.000000000,", ",5.000000000,").replace(
        ",0.000000000,0.100000000,", ",6.000000000,0.100000000,"), [],
     ("never crosses", "'A'")),
    ("velocity without speed", _samples(), ["--kind", "velocity"],
     ("--command-speed-mm-s",)),
    ("weaving without stroke", _samples(), ["--kind", "weaving"], ("--weave-stroke-mm",)),
]


@pytest.mark.parametrize(("meas", "extra", "expected"), [c[1:] for c in BAD_CASES],
                         ids=[c[0] for c in BAD_CASES])
def test_bad_measurements_exit_2_without_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        meas: str, extra: list[str], expected: tuple[str, ...]) -> None:
    c = _write(tmp_path, "cmd.csv", _LINE_CMD)
    m = _write(tmp_path, "meas.csv", meas)
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (c, m)}
    out = tmp_path / "out.json"
    code, text = _run_main(["evaluate-path", "--commands", str(c), "--measurements", str(m),
                            "--json", str(out), *extra], capsys, monkeypatch)
    assert code == 2, text
    assert "Traceback" not in text
    flat = " ".join(text.split())
    for e in expected:
        assert e in flat, f"{e!r} not in {flat!r}"
    assert not out.exists()
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (c, m)} == before


@pytest.mark.parametrize(("commands", "expected"), [
    ("point,x_mm,y_mm,z_mm\nA,0,0,500\nA,100,0,500\n", "line 3, column 'point': point 'A'"),
    ("point,x_mm,y_mm,z_mm\nA,0,0,500\nB,0,0,500\n", "repeats the previous point"),
    ("point,x_mm,y_mm,z_mm\nA,0,0,500\n", "at least 2 points"),
    ("point,x_mm,y_mm\nA,0,0\nB,1,0\n", "lacks the column(s) z_mm"),
])
def test_bad_command_paths(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           monkeypatch: pytest.MonkeyPatch, commands: str, expected: str) -> None:
    c = _write(tmp_path, "cmd.csv", commands)
    m = _write(tmp_path, "meas.csv", _samples())
    code, text = _run_main(["evaluate-path", "--commands", str(c), "--measurements", str(m)],
                           capsys, monkeypatch)
    assert code == 2 and "Traceback" not in text
    assert expected in " ".join(text.split())


def test_velocity_needs_a_time_column(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    c = _write(tmp_path, "cmd.csv", _LINE_CMD)
    rows = [(j, -10.0 + 10.0 * k, 0.1, Z0) for j in (1, 2) for k in range(13)]
    m = _write(tmp_path, "meas.csv", _csv("cycle,x_mm,y_mm,z_mm", rows))
    code, text = _run_main(["evaluate-path", "--kind", "velocity", "--commands", str(c),
                            "--measurements", str(m), "--command-speed-mm-s", "100"],
                           capsys, monkeypatch)
    assert code == 2 and "add a column t_s" in " ".join(text.split())


@pytest.mark.parametrize(("text", "expected"), [
    ("direction,force_n,x_mm,y_mm,z_mm\n+x,0,0,0,0\nx+,10,0.1,0,0\n", "'x+' is not one of"),
    ("direction,force,x_mm,y_mm,z_mm\n+x,0,0,0,0\n+x,10,0.1,0,0\n",
     "does not state its unit. Rename it force_n or force_kn"),
    ("direction,force_n,x_mm,y_mm,z_mm\n+x,5,0,0,0\n+x,10,0.1,0,0\n", "no unloaded step"),
    ("direction,force_n,x_mm,y_mm,z_mm\n+x,0,0,0,0\n+x,-10,0.1,0,0\n", "is negative"),
])
def test_bad_compliance_files(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                              monkeypatch: pytest.MonkeyPatch, text: str, expected: str) -> None:
    m = _write(tmp_path, "compliance.csv", text)
    code, out = _run_main(["evaluate-path", "--kind", "compliance", "--measurements", str(m)],
                          capsys, monkeypatch)
    assert code == 2 and "Traceback" not in out
    assert expected in " ".join(out.split())


def test_errors_in_a_subprocess(tmp_path: Path) -> None:
    """The installed entry point: bad input and an output naming an input both exit 2,
    print no traceback and leave the inputs as they were."""
    c = _write(tmp_path, "cmd.csv", _LINE_CMD)
    bad = _write(tmp_path, "bad.csv", _samples().replace("\n1,0.500000000,", "\n1,0.050000000,"))
    good = _write(tmp_path, "good.csv", _samples())
    before = {p: p.read_bytes() for p in (c, bad, good)}
    for args, expected in (
        (["--measurements", str(bad)], "does not increase"),
        (["--measurements", str(good), "--json", str(good)], "never overwritten"),
    ):
        proc = subprocess.run([sys.executable, "-m", "robometry", "evaluate-path", "--commands",
                               str(c), *args], capture_output=True, text=True, check=False)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        assert "Traceback" not in proc.stdout + proc.stderr
        assert expected in " ".join(proc.stderr.split())
    assert {p: p.read_bytes() for p in (c, bad, good)} == before


def test_compliance_force_in_kilonewtons(tmp_path: Path) -> None:
    """force_kn is converted: 0.01 kN moving the point 0.1 mm is 0.01 mm/N."""
    from robometry.iso9283.path_io import read_compliance

    f = tmp_path / "c.csv"
    f.write_text("direction,force_kn,x_mm,y_mm,z_mm\n+x,0,0,0,0\n+x,0.01,0.1,0,0\n")
    steps = read_compliance(f)
    np.testing.assert_allclose(steps.force, [0.0, 10.0])
