"""The ``loadcap`` command: exit statuses, one-line errors, the result file, progress, plots."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SEED_URDF, URDF_DIR

from loadcap import PayloadResult, load_task, solve
from loadcap.cli import main, parse_vector
from loadcap.errors import InputError
from loadcap.settings import MAX_NODES

SEED = str(ROOT / "robots" / "yang3dof.toml")
UR5 = str(ROOT / "robots" / "ur5.toml")
UR5_QUICK = [
    "solve",
    "--robot",
    "ur5",
    "--frame",
    "tool0",
    "--start-deg=0,-100,100,-90,-90,0",
    "--goal-deg=45,-80,80,-90,-90,0",
    "--duration",
    "1.0",
]
#: the fixed names of the result file (issue 3, "Interfaces")
JSON_KEYS = (
    "payload_kg",
    "status",
    "t",
    "q",
    "v",
    "a",
    "tau",
    "tau_check",
    "history",
    "verification",
    "timing_s",
    "task",
)


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str, *fragments: str) -> str:
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    line = lines[0]
    assert line.startswith("loadcap: error: "), line
    for fragment in fragments:
        assert fragment in line, f"{fragment!r} not in {line!r}"
    return line


def command() -> list[str]:
    """The installed console script, or the module when it is not next to the interpreter."""
    script = Path(sys.executable).with_name("loadcap")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "loadcap.cli"]


def seed_file(tmp_path, old: str = "", new: str = "", name: str = "task.toml") -> str:
    """A copy of the seed task (URDF by absolute path) with ``old`` replaced by ``new``."""
    text = Path(SEED).read_text().replace('urdf = "yang3dof.urdf"', f'urdf = "{SEED_URDF}"')
    if old:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.fixture(scope="module")
def short_result_file(tmp_path_factory) -> Path:
    """A (not converged) result file of the seed task, quick to make."""
    path = tmp_path_factory.mktemp("result") / "seed.json"
    solve(load_task(SEED), nodes=20, max_iterations=2, simulate=False).to_json(path)
    return path


# ------------------------------------------------------------------ solve


def test_seed_task_converges_and_writes_the_result(capsys, tmp_path):
    out_file = tmp_path / "result.json"
    code, out, err = run(capsys, "solve", SEED, "--nodes", 50, "--out", out_file)
    assert code == 0, out + err
    assert "status:          converged" in out
    assert "payload:" in out and "before optimisation" in out
    progress = [line for line in err.splitlines() if line.startswith("iteration")]
    assert progress and all(" kg " in line and "trust radius" in line for line in progress)
    assert "accepted" in progress[0]
    data = json.loads(out_file.read_text())
    for key in JSON_KEYS:
        assert key in data, key
    assert data["status"] == "converged"
    assert 80 < data["payload_kg"] < 90
    assert np.shape(data["t"]) == (50,)
    for key in ("q", "v", "a", "tau", "tau_check"):
        assert np.shape(data[key]) == (50, 3), key
    assert len(data["history"]) == len(progress)
    assert all("payload_kg" in entry for entry in data["history"])
    assert "total" in data["timing_s"]
    assert data["task"]["solver"]["nodes"] == 50
    assert PayloadResult.from_json(out_file).payload_kg == data["payload_kg"]


def test_quick_form_on_ur5(capsys, tmp_path):
    out_file = tmp_path / "ur5.json"
    argv = [*UR5_QUICK, "--nodes", 20, "--max-iterations", 3, "--out", out_file]
    code, out, err = run(capsys, *argv)
    assert code in (0, 1), err
    data = json.loads(out_file.read_text())
    assert (code == 0) == (data["status"] == "converged")
    assert np.shape(data["q"]) == (20, 6)
    assert data["task"]["robot"] == {"payload_frame": "tool0", "name": "ur5"}
    np.testing.assert_allclose(data["q"][0], np.radians([0, -100, 100, -90, -90, 0]), atol=1e-12)
    np.testing.assert_allclose(data["q"][-1], np.radians([45, -80, 80, -90, -90, 0]), atol=1e-9)
    assert data["task"]["actuators"]["model"] == "box"
    assert len(data["history"]) <= 3
    assert f"status:          {data['status']}" in out


def test_quick_form_linear_motors_and_prismatic_metres(capsys, tmp_path):
    out_file = tmp_path / "rcp3.json"
    argv = [
        "solve",
        "--urdf",
        URDF_DIR / "rcp3.urdf",
        "--frame",
        "tool",
        "--start-deg=10,0,0.2",
        "--goal-deg=-20,90,0",
        "--duration",
        "1.5",
        "--stall-torque=40,20,100",
        "--nodes",
        20,
        "--max-iterations",
        2,
        "--quiet",
        "--out",
        out_file,
    ]
    code, out, err = run(capsys, *argv)
    assert code in (0, 1) and err == ""
    data = json.loads(out_file.read_text())
    np.testing.assert_allclose(data["q"][0], [math.radians(10), 0.0, 0.2], atol=1e-12)
    actuators = data["task"]["actuators"]
    assert actuators["model"] == "linear"
    assert actuators["stall_torque"] == [40.0, 20.0, 100.0]
    assert actuators["no_load_speed"] == [2.5, 3.0, 0.5]  # the URDF's velocity limits


def test_quick_form_locked_joints(capsys, tmp_path):
    out_file = tmp_path / "panda.json"
    argv = [
        "solve",
        "--robot",
        "panda",
        "--frame",
        "panda_hand_tcp",
        "--lock",
        "panda_finger_joint1=0",
        "--lock",
        "panda_finger_joint2=0.01",
        "--start-rad=0,-0.785,0,-2.356,0,1.571,0.785",
        "--goal-rad=0.5,-0.785,0,-2.356,0,1.571,0.785",
        "--duration",
        "1",
        "--nodes",
        10,
        "--max-iterations",
        1,
        "--quiet",
        "--out",
        out_file,
    ]
    code, _, err = run(capsys, *argv)
    assert code in (0, 1), err
    robot = json.loads(out_file.read_text())["task"]["robot"]
    assert robot["locked_joints"] == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.01}


def test_not_a_success_exits_1_and_still_writes(capsys, tmp_path):
    out_file = tmp_path / "short.json"
    argv = ["solve", SEED, "--nodes", 20, "--max-iterations", 2, "--out", out_file]
    code, out, _ = run(capsys, *argv)
    assert code == 1
    assert "status:          max_iterations" in out
    assert json.loads(out_file.read_text())["status"] == "max_iterations"


def test_quiet_prints_nothing_on_stderr(capsys):
    code, out, err = run(capsys, "solve", SEED, "--nodes", 20, "--max-iterations", 2, "--quiet")
    assert code == 1
    assert err == ""
    assert "payload:" in out


def test_settings_reach_the_solver(capsys, tmp_path):
    out_file = tmp_path / "euler.json"
    argv = [
        "solve",
        SEED,
        "--nodes",
        15,
        "--scheme",
        "euler",
        "--terminal",
        "soft",
        "--solver",
        "highs",
        "--max-iterations",
        1,
        "--time-limit",
        "30",
        "--duration",
        "0.7",
        "--quiet",
        "--out",
        out_file,
    ]
    code, _, err = run(capsys, *argv)
    assert code == 1, err
    data = json.loads(out_file.read_text())
    solver = data["task"]["solver"]
    assert (solver["nodes"], solver["scheme"], solver["terminal"]) == (15, "euler", "soft")
    assert (solver["lp_solver"], solver["max_iterations"]) == ("highs", 1)
    assert solver["time_limit_s"] == 30.0
    assert data["task"]["motion"]["duration_s"] == 0.7
    assert data["t"][-1] == pytest.approx(0.7)


def test_result_file_has_the_usual_permissions(capsys, tmp_path):
    out_file = tmp_path / "mode.json"
    run(capsys, "solve", SEED, "--nodes", 10, "--max-iterations", 1, "--quiet", "--out", out_file)
    assert out_file.stat().st_mode & 0o044  # readable by others as a plain open() would make it


# ------------------------------------------------------------------ bad input


BAD_TOML = "[robot\nurdf = 1\n"


#: bad task files: name -> (text of the seed task replaced, by)
BAD_FILES = {
    "unknown_key.toml": ("duration_s = 0.65", "duration_s = 0.65\nspeed = 2"),
    "outside.toml": ("start_deg = [0.0, 30.0, 30.0]", "start_deg = [0, -30, 30]"),
    "frame.toml": ('payload_frame = "tool"', 'payload_frame = "universe"'),
}


def write_bad_files(tmp_path) -> None:
    (tmp_path / "broken.toml").write_text(BAD_TOML)
    for name, (old, new) in BAD_FILES.items():
        seed_file(tmp_path, old, new, name)


def _bad_cases(tmp_path) -> dict[str, tuple[list, tuple[str, ...]]]:
    not_toml = tmp_path / "broken.toml"
    unknown_key = tmp_path / "unknown_key.toml"
    outside = tmp_path / "outside.toml"
    frame = tmp_path / "frame.toml"
    return {
        "not TOML": (["solve", not_toml], ("broken.toml", "not a valid TOML")),
        "unknown key": (["solve", unknown_key], ("'speed'", "[motion]")),
        "file missing": (["solve", tmp_path / "none.toml"], ("none.toml", "does not exist")),
        "show not TOML": (["show", not_toml], ("not a valid TOML",)),
        "start outside range (file)": (["solve", outside], ("joint2", "outside its range")),
        "payload frame on the base (file)": (["solve", frame], ("'universe'", "moved chain")),
        "wrong length": (
            [*UR5_QUICK[:5], "--start-deg=0,-100,100", *UR5_QUICK[6:]],
            ("--start-deg", "expected 6 values", "got 3"),
        ),
        "goal wrong length": (
            [*UR5_QUICK[:6], "--goal-rad=0,1,2,3,4,5,6", *UR5_QUICK[7:]],
            ("--goal-rad", "expected 6", "got 7"),
        ),
        "start outside range": (
            [*UR5_QUICK[:5], "--start-deg=0,-100,200,-90,-90,0", *UR5_QUICK[6:]],
            ("start", "'elbow_joint'", "3.49066", "outside its range"),
        ),
        "bad number": (
            [*UR5_QUICK[:5], "--start-deg=0,-100,1OO,-90,-90,0", *UR5_QUICK[6:]],
            ("--start-deg", "'1OO'"),
        ),
        "empty token": (
            [*UR5_QUICK[:5], "--start-deg=0,-100,,-90,-90,0", *UR5_QUICK[6:]],
            ("--start-deg", "''"),
        ),
        "nan in a vector": (
            [*UR5_QUICK[:6], "--goal-deg=nan,-80,80,-90,-90,0", *UR5_QUICK[7:]],
            ("--goal-deg", "'nan'", "finite"),
        ),
        "duration 0": ([*UR5_QUICK[:-1], "0"], ("--duration", "0 s")),
        "duration negative": ([*UR5_QUICK[:-1], "-1"], ("--duration", "-1 s")),
        "duration nan": ([*UR5_QUICK[:-1], "nan"], ("--duration", "nan")),
        "duration absurd": ([*UR5_QUICK[:-1], "1e9"], ("--duration", "1e+09")),
        "duration not a number": ([*UR5_QUICK[:-1], "fast"], ("--duration", "'fast'")),
        "duration override absurd": (["solve", SEED, "--duration", "1e9"], ("--duration",)),
        "duration missing": (UR5_QUICK[:-2], ("--duration",)),
        "nodes 1": (["solve", SEED, "--nodes", "1"], ("nodes", "got 1")),
        "nodes too many": (
            ["solve", SEED, "--nodes", str(MAX_NODES + 1)],
            ("nodes", str(MAX_NODES), str(MAX_NODES + 1)),
        ),
        "nodes not an integer": (["solve", SEED, "--nodes", "5.5"], ("--nodes", "'5.5'")),
        "max-iterations 0": (["solve", SEED, "--max-iterations", "0"], ("max_iterations", "0")),
        "time-limit negative": (["solve", SEED, "--time-limit", "-5"], ("time_limit_s", "-5")),
        "unknown scheme": (["solve", SEED, "--scheme", "rk4"], ("--scheme", "'rk4'")),
        "unknown frame": (
            [*UR5_QUICK[:3], "--frame", "gripper", *UR5_QUICK[5:]],
            ("'gripper'", "tool0"),
        ),
        "frame on the base": (
            [*UR5_QUICK[:3], "--frame", "base_link", *UR5_QUICK[5:]],
            ("'base_link'", "not on the moved chain"),
        ),
        "unknown solver": (["solve", SEED, "--solver", "gurobo"], ("'gurobo'", "clarabel")),
        "unknown robot": ([UR5_QUICK[0], "--robot", "ur55", *UR5_QUICK[3:]], ("'ur55'",)),
        "missing urdf": (
            ["solve", "--urdf", tmp_path / "arm.urdf", *UR5_QUICK[5:]],
            ("--urdf", "arm.urdf", "does not exist"),
        ),
        "task file and robot": (["solve", UR5, "--robot", "ur5"], ("--robot", "not both")),
        "task file and urdf": (["solve", SEED, "--urdf", SEED_URDF], ("--urdf", "not both")),
        "task file and quick option": (
            ["solve", SEED, "--start-deg=0,0,0"],
            ("--start-deg", "quick form"),
        ),
        "robot and urdf": (
            ["solve", "--robot", "ur5", "--urdf", SEED_URDF],
            ("--urdf", "--robot"),
        ),
        "nothing to solve": (["solve"], ("task file", "--robot")),
        "a robot name as task": (["solve", "ur5"], ("'ur5'", "--robot ur5")),
        "angles without unit": (
            [*UR5_QUICK[:5], "--start=0,-100,100,-90,-90,0", *UR5_QUICK[6:]],
            ("--start", "--start-deg"),
        ),
        "both units": (
            [*UR5_QUICK, "--start-rad=0,0,0,0,0,0"],
            ("--start-rad", "--start-deg"),
        ),
        "start missing": ([*UR5_QUICK[:5], *UR5_QUICK[6:]], ("--start-deg", "--start-rad")),
        "minus without equals": (
            ["solve", "--robot", "ur5", "--start-deg", "-10,0,0,0,0,0"],
            ("--start-deg", "--option=-10,20"),
        ),
        "lock without value": (
            [*UR5_QUICK, "--lock", "elbow_joint"],
            ("--lock", "NAME=VALUE", "'elbow_joint'"),
        ),
        "lock bad value": ([*UR5_QUICK, "--lock", "elbow_joint=up"], ("elbow_joint", "'up'")),
        "lock unknown joint": ([*UR5_QUICK, "--lock", "knee=0"], ("'knee'",)),
        "stall torque wrong length": (
            [*UR5_QUICK, "--stall-torque=1,2"],
            ("--stall-torque", "expected 6", "got 2"),
        ),
        "no-load speed negative": (
            [*UR5_QUICK, "--no-load-speed=3,3,3,-3,3,3"],
            ("--no-load-speed", "'wrist_1_joint'", "-3"),
        ),
        "out directory missing": (
            ["solve", SEED, "--out", tmp_path / "no" / "r.json"],
            ("--out", "does not exist"),
        ),
        "out is a directory": (["solve", SEED, "--out", tmp_path], ("--out", "directory")),
        "unknown command": (["optimise"], ("'optimise'", "solve")),
        "plot missing file": (
            ["plot", tmp_path / "none.json", "--out", tmp_path],
            ("none.json", "does not exist"),
        ),
        "plot not a result": (["plot", not_toml, "--out", tmp_path], ("not a JSON result",)),
        "plot without out": (["plot", not_toml], ("--out",)),
    }


BAD_CASE_NAMES = sorted(_bad_cases(Path("/nonexistent")))


@pytest.mark.parametrize("case", BAD_CASE_NAMES)
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, case):
    write_bad_files(tmp_path)
    argv, fragments = _bad_cases(tmp_path)[case]
    code, out, err = run(capsys, *argv)
    assert code == 2, (out, err)
    one_error_line(err, *fragments)
    assert "Traceback" not in err  # and, being one line, no progress: refused before any LP


def test_parse_vector():
    np.testing.assert_array_equal(parse_vector("0,30,30", "--x"), [0.0, 30.0, 30.0])
    np.testing.assert_array_equal(parse_vector(" -1.5, 2e-3 ", "--x"), [-1.5, 0.002])
    with pytest.raises(InputError, match="--x: 'a' is not a number"):
        parse_vector("1,a", "--x")
    with pytest.raises(InputError, match="--x: 'inf' is not a finite number"):
        parse_vector("1,inf", "--x")


# ------------------------------------------------------------------ other subcommands


def test_robots_lists_example_robot_data(capsys):
    code, out, _ = run(capsys, "robots")
    assert code == 0
    names = out.split()
    assert "ur5" in names and "panda" in names


def test_show_prints_robot_and_task(capsys):
    code, out, _ = run(capsys, "show", SEED)
    assert code == 0
    assert "robot 'yang3dof'" in out
    assert "joint2" in out and "revolute" in out
    assert "stall_torque [500, 1000, 400]" in out
    assert "[0, 30, 30] deg" in out
    assert "0.65 s" in out
    assert "nodes = 100" in out


def test_help_and_version(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "solve" in out
    code, out, _ = run(capsys, "solve", "--help")
    assert code == 0 and "--start-deg" in out and "--stall-torque" in out
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.startswith("loadcap ")


# ------------------------------------------------------------------ plots


def fake_plots(monkeypatch) -> list:
    calls: list = []
    module = types.ModuleType("loadcap.plots")

    def plot_result(result, out, formats=("png",)):
        calls.append((result, Path(out), tuple(formats)))

    module.plot_result = plot_result
    monkeypatch.setitem(sys.modules, "loadcap.plots", module)
    return calls


def test_plot_subcommand_calls_plot_result(capsys, monkeypatch, tmp_path, short_result_file):
    calls = fake_plots(monkeypatch)
    figures = tmp_path / "figures"
    code, _, err = run(capsys, "plot", short_result_file, "--out", figures, "--svg")
    assert code == 0, err
    (result, out, formats), *_ = calls
    assert isinstance(result, PayloadResult) and result.status == "max_iterations"
    assert out == figures and figures.is_dir()
    assert formats == ("png", "svg")
    run(capsys, "plot", short_result_file, "--out", figures)
    assert calls[-1][2] == ("png",)


def test_plot_unavailable_is_one_line(capsys, monkeypatch, tmp_path, short_result_file):
    monkeypatch.setitem(sys.modules, "loadcap.plots", None)  # import fails
    code, out, err = run(capsys, "plot", short_result_file, "--out", tmp_path / "fig")
    assert code == 1
    assert err.strip().splitlines() == [err.strip()]
    assert "plotting is not available" in err


def test_solve_plot_option(capsys, monkeypatch, tmp_path):
    calls = fake_plots(monkeypatch)
    argv = ["solve", SEED, "--nodes", 10, "--max-iterations", 1, "--quiet"]
    code, _, _ = run(capsys, *argv, "--plot", tmp_path / "fig")
    assert code == 1
    assert calls and calls[0][2] == ("png",) and calls[0][1] == tmp_path / "fig"
    # without loadcap.plots the run goes on: the summary, the result file, one line on stderr
    monkeypatch.setitem(sys.modules, "loadcap.plots", None)
    out_file = tmp_path / "r.json"
    code, out, err = run(capsys, *argv, "--plot", tmp_path / "fig2", "--out", out_file)
    assert code == 1 and "payload:" in out and out_file.is_file()
    assert [line for line in err.splitlines()] == [err.strip()]
    assert "plotting is not available" in err


# ------------------------------------------------------------------ real processes


def test_subprocess_success_quiet(tmp_path):
    out_file = tmp_path / "seed.json"
    argv = [*command(), "solve", SEED, "--nodes", "50", "--quiet", "--out", str(out_file)]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "converged" in proc.stdout
    assert json.loads(out_file.read_text())["status"] == "converged"


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        ([*UR5_QUICK[:5], "--start-deg=0,-100,abc,-90,-90,0", *UR5_QUICK[6:]], ("'abc'",)),
        (["solve", "--robot", "ur5", "--start", "0"], ("--start",)),
        (["solve", SEED, "--nodes", "1"], ("nodes",)),
    ],
)
def test_subprocess_bad_input(argv, fragments):
    proc = subprocess.run([*command(), *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    one_error_line(proc.stderr, *fragments)


def test_subprocess_not_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(BAD_TOML)
    proc = subprocess.run([*command(), "solve", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    one_error_line(proc.stderr, "broken.toml")


def test_ctrl_c_still_writes_the_result(tmp_path):
    out_file = tmp_path / "interrupted.json"
    argv = [*command(), "solve", SEED, "--nodes", "800", "--out", str(out_file)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()  # the first LP is done: the loop is running
        assert first.startswith("iteration"), first
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    assert "status:          interrupted" in out
    data = json.loads(out_file.read_text())
    assert data["status"] == "interrupted"
    assert data["payload_kg"] > 0
    # the answer is on the grid in use when the signal came (grid continuation: possibly a
    # coarser one than the 800 nodes asked for); the file says which
    assert np.shape(data["q"]) == (len(data["t"]), 3)
    assert data["task"]["solver"]["nodes"] == 800
    assert not data.get("grids") or data["grids"][-1]["nodes"] == len(data["t"])


def test_ctrl_c_before_any_result_exits_130(capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sys.modules["loadcap.solve"], "solve", interrupted)
    code, _, err = run(capsys, "solve", SEED, "--nodes", 10)
    assert code == 130
    assert err.strip() == "loadcap: interrupted before a result existed; nothing written"


def test_a_bug_is_one_line_and_exit_3(capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("oops")

    monkeypatch.setattr(sys.modules["loadcap.solve"], "solve", broken)
    monkeypatch.delenv("LOADCAP_DEBUG", raising=False)
    code, _, err = run(capsys, "solve", SEED, "--nodes", 10)
    assert code == 3
    assert err.strip().splitlines() == [
        "loadcap: internal error: ZeroDivisionError: oops (a bug; set LOADCAP_DEBUG=1 for the "
        "traceback)"
    ]
    monkeypatch.setenv("LOADCAP_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["solve", SEED, "--nodes", "10"])


# ------------------------------------------------------------------ issue 9: the arm asked for


def test_summary_names_the_urdf_and_the_frame(capsys):
    argv = ["solve", "--robot", "ur3", *UR5_QUICK[3:], "--nodes", 10, "--max-iterations", 1]
    code, out, err = run(capsys, *argv, "--quiet")
    assert code in (0, 1), err
    lines = out.splitlines()
    robot = next(line for line in lines if line.startswith("robot:"))
    assert robot.split()[1] == "ur3"
    assert robot.rstrip().endswith("ur3_robot.urdf)")
    assert any(line.split() == ["payload", "frame:", "tool0"] for line in lines)


def test_a_loader_of_another_robot_is_exit_2(capsys, monkeypatch):
    from example_robot_data.robots_loader import ROBOTS

    monkeypatch.setitem(ROBOTS, "ur7", ROBOTS["ur5"])
    code, out, err = run(capsys, "solve", "--robot", "ur7", *UR5_QUICK[3:])
    assert code == 2 and out == ""
    one_error_line(err, "'ur7'", "ur5_robot.urdf")


# ------------------------------------------------------------------ issue 9: SIGTERM


def _terminate_after_first_line(argv, timeout=120):
    """Run ``argv``, send SIGTERM once a first line is on stderr; (process, first, out, err)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()  # the run is under way
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc, first, out, err


def test_sigterm_still_writes_the_result(tmp_path):
    # the UR5 task's classic form (free ends) at 200 nodes takes tens of subproblems: the
    # run is far from done after the first (held, it stops at its holding bound in 2 LPs)
    out_file = tmp_path / "terminated.json"
    argv = [*command(), "solve", UR5, "--nodes", "200", "--ends", "free", "--out", str(out_file)]
    proc, first, out, err = _terminate_after_first_line(argv)
    assert first.startswith("iteration"), first
    assert proc.returncode == 1, err
    assert "status:          interrupted (interrupted by SIGTERM; " in out
    assert "payload:" in out and "Traceback" not in err
    data = json.loads(out_file.read_text())
    assert data["status"] == "interrupted" and "SIGTERM" in data["message"]
    assert data["payload_kg"] > 0
    assert np.shape(data["q"]) == (len(data["t"]), 6)  # the grid in use (see above)
    assert data["task"]["solver"]["nodes"] == 200
    assert not data.get("grids") or data["grids"][-1]["nodes"] == len(data["t"])


def test_sigterm_stops_a_sweep_with_the_finished_points(tmp_path):
    out_file = tmp_path / "sweep.csv"
    argv = [
        *command(),
        *("sweep", "duration", SEED, "--from", "0.5", "--to", "2", "--steps", "12"),
        *("--nodes", "40", "--workers", "2", "--out", str(out_file)),
    ]
    proc, first, _, err = _terminate_after_first_line(argv)
    assert "1/12 points done" in first, first
    assert proc.returncode == 130, err
    assert err.strip().endswith("--resume continues)") and "SIGTERM" in err
    rows = out_file.read_text().splitlines()
    assert rows[0].startswith("point,") and 2 <= len(rows) < 13


# ------------------------------------------------------------------ issue 9: frames


def test_a_shared_frame_name_is_not_an_internal_error(capsys):
    argv = [
        *("solve", "--robot", "z1", "--frame", "gripperStator", "--lock", "jointGripper=0"),
        *("--start-deg=0,30,-30,0,0,0", "--goal-deg=30,30,-30,0,0,0", "--duration", "1"),
        *("--nodes", 10, "--max-iterations", 1, "--quiet"),
    ]
    code, out, err = run(capsys, *argv)
    assert code in (0, 1), err
    assert any(line.split() == ["payload", "frame:", "gripperStator"] for line in out.splitlines())


@pytest.mark.parametrize(
    ("robot", "start", "fragments"),
    [
        ("kinova", "0,180,180,0,0,0", ("3 frames", "finger_tip_1", "--frame")),
        ("double_pendulum", "0,0", ("'link2'", "'joint2'", "axis", "--frame")),
    ],
)
def test_no_single_tip_needs_frame(capsys, robot, start, fragments):
    argv = ["solve", "--robot", robot, f"--start-deg={start}", f"--goal-deg={start}"]
    code, out, err = run(capsys, *argv, "--duration", "1")
    assert code == 2 and out == ""
    one_error_line(err, *fragments)


# ------------------------------------------------------------------ issue 9: limits, show, robots


def test_quick_form_sets_the_limits(capsys, tmp_path):
    from loadcap.task import task_from_dict

    out_file = tmp_path / "limited.json"
    argv = [
        *UR5_QUICK,
        *("--effort", "100", "--velocity=2,2,2,3,3,3"),
        *("--lower-deg=-200", "--upper-deg=200,10,170,180,180,180"),
        *("--nodes", 10, "--max-iterations", 1, "--quiet", "--out", out_file),
    ]
    code, _, err = run(capsys, *argv)
    assert code in (0, 1), err
    task = json.loads(out_file.read_text())["task"]
    assert task["actuators"]["effort"] == [100.0] * 6  # one number for every joint
    assert task["actuators"]["velocity"] == [2.0, 2.0, 2.0, 3.0, 3.0, 3.0]
    np.testing.assert_allclose(task["robot"]["lower_rad"], [math.radians(-200)] * 6, rtol=1e-15)
    np.testing.assert_allclose(
        task["robot"]["upper_rad"], np.radians([200, 10, 170, 180, 180, 180]), rtol=1e-15
    )
    again = task_from_dict(task)  # the result file describes the task that was solved
    np.testing.assert_array_equal(again.robot.limits.upper, task["robot"]["upper_rad"])
    np.testing.assert_array_equal(again.actuators.effort, [100.0] * 6)


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (["--effort=-1"], ("--effort", "'shoulder_pan_joint'", "-1", "positive")),
        (["--velocity=1,2"], ("--velocity", "expected 6", "or one for all", "got 2")),
        (["--effort", "big"], ("--effort", "'big'")),
        (
            ["--lower-deg=0,-80,0,0,0,0", "--upper-deg=10,-90,10,10,10,10"],
            ("'shoulder_lift_joint'", "-1.39626 rad (-80 deg)", "-1.5708 rad (-90 deg)"),
        ),
        (["--lower-deg=0", "--lower-rad=0"], ("--lower-rad", "--lower-deg")),
        (  # the start leaves the range the options give: the message in both units
            ["--upper-deg=180,-110,180,180,180,180"],
            ("'shoulder_lift_joint'", "-1.74533 rad (-100 deg)", "-110] deg)"),
        ),
    ],
)
def test_bad_limit_options_are_exit_2(capsys, extra, fragments):
    code, out, err = run(capsys, *UR5_QUICK, *extra)
    assert code == 2 and out == ""
    one_error_line(err, *fragments)


def test_limits_of_a_urdf_without_them_are_all_named(capsys):
    # the double pendulum's URDF gives 0 for every effort, velocity and range
    argv = ["solve", "--robot", "double_pendulum", "--frame", "link2"]
    code, _, err = run(capsys, *argv, "--start-deg=0,0", "--goal-deg=10,0", "--duration", "1")
    assert code == 2
    one_error_line(err, "effort limit 0", "velocity limit 0", "ranges are empty too", "[0, 0]")
    one_error_line(err, "--effort", "--velocity", "--lower-deg/--upper-deg")


def test_show_a_robot_without_a_task_file(capsys):
    code, out, err = run(capsys, "show", "--robot", "kinova")
    assert code == 0, err
    assert "j2s6s200_joint_2 revolute" in out and "[ 47,  313] deg" in out
    assert "velocity 0.6283 rad/s" in out and "effort 80 N m" in out
    assert "j2s6s200_end_effector: BODY, j2s6s200_joint_6  <- tip" in out
    assert "payload frame: none chosen" in out and "finger_tip_1" in out
    code, out, err = run(
        capsys, "show", "--robot", "z1", "--lock", "jointGripper=0", "--frame", "link06"
    )
    assert code == 0, err
    assert "gripperStator: FIXED_JOINT, BODY, joint6" in out
    assert "link06: BODY, joint6  <- payload frame" in out
    assert "locked joints: jointGripper = 0" in out
    code, out, err = run(capsys, "show", "--robot", "double_pendulum")
    assert code == 0, err
    assert "limit problems:" in out and "empty position range [0, 0]" in out


def test_show_bad_input_is_exit_2(capsys):
    for argv, fragments in (
        (["show"], ("task file", "--robot")),
        (["show", SEED, "--robot", "ur5"], ("--robot", "not both")),
        (["show", "--robot", "so101"], ("floating base", "so101.urdf", "--urdf")),
    ):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == "", argv
        one_error_line(err, *fragments)


def test_robots_marks_what_solve_would_refuse(capsys):
    code, out, _ = run(capsys, "robots")
    assert code == 0
    rows = {line.split()[0]: line for line in out.splitlines() if line and not line[0].isspace()}
    assert rows["ur5"] == "ur5" and rows["panda"] == "panda"
    assert "floating base" in rows["so101"] and "floating base" in rows["talos"]
    assert "ur3_robot.urdf" in rows["ur3"]
    assert "fixed-base variant" in out and "--urdf" in out
