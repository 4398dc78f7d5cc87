"""Sweeps: the same table in-process and on a Dask cluster, load charts, CSV, resume, failures.

The seed task at 30 nodes keeps every point under a second or two.  The Dask test starts a
``LocalCluster`` of two worker processes (a few seconds); the CLI test uses the default
process pool.
"""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from conftest import ROOT

import loadcap
from loadcap.cli import main
from loadcap.errors import InputError
from loadcap.sweeps import (
    Progress,
    SerialExecutor,
    SweepTable,
    reach,
    shortest_duration,
    sweep_com_offset,
    sweep_duration,
    sweep_goals,
)
from loadcap.sweeps.plan import Axis, Point, plan_parents
from loadcap.sweeps.progress import clock_text

SEED = ROOT / "robots" / "yang3dof.toml"
DURATIONS = (0.6, 0.7, 0.8)
NODES = 30


@pytest.fixture(scope="module")
def task() -> loadcap.Task:
    return loadcap.load_task(SEED).with_settings(nodes=NODES)


@pytest.fixture(scope="module")
def serial_table(task) -> SweepTable:
    return sweep_duration(task, DURATIONS, SerialExecutor())


def assert_same_table(a: SweepTable, b: SweepTable, atol: float = 1e-9) -> None:
    """Same keys, payloads to ``atol``, same statuses, LP counts and warm starts."""
    ka, kb = a.by_key(), b.by_key()
    assert set(ka) == set(kb)
    for key, row in ka.items():
        other = kb[key]
        assert abs(row["payload_kg"] - other["payload_kg"]) <= atol, key
        for column in ("status", "iterations", "warm_from", "point"):
            assert row[column] == other[column], (key, column)


# --------------------------------------------------------------------------------------
# where the points run
# --------------------------------------------------------------------------------------


def test_serial_duration_sweep_is_a_rising_curve(serial_table):
    table = serial_table
    assert table.kind == "duration" and table.parameters == ["duration_s"]
    assert [row["duration_s"] for row in table] == list(DURATIONS)
    assert all(row["status"] == "converged" for row in table), table.to_text()
    payload = table.column("payload_kg")
    assert np.all(np.diff(payload) > 0)  # more time, more payload
    # chains run upward from the anchor at the shortest duration
    assert [row["warm_from"] for row in table] == [None, 0, 1]
    assert all(row["correction_max"] < 0.02 for row in table)
    assert all(row["iterations"] > 0 and row["time_s"] > 0 for row in table)
    assert set(table.trajectories) == {0, 1, 2}


def test_local_cluster_gives_the_serial_table(task, serial_table):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        table = sweep_duration(task, DURATIONS, client)
        # every point, no warm starts: the two workers each take points
        cold = sweep_duration(task, DURATIONS, client, warm_start=False)
    assert_same_table(table, serial_table)
    assert all(row["warm_from"] is None for row in cold)
    assert cold.by_key()[(0.6,)]["payload_kg"] == pytest.approx(
        serial_table.by_key()[(0.6,)]["payload_kg"], abs=1e-9
    )  # the anchor is a cold start either way


def test_executor_must_be_an_executor(task):
    with pytest.raises(InputError, match="concurrent.futures.Executor or a dask"):
        sweep_duration(task, DURATIONS, executor=object())
    with pytest.raises(InputError, match="not both"):
        sweep_duration(task, DURATIONS, SerialExecutor(), workers=2)
    with pytest.raises(InputError, match="durations must be positive"):
        sweep_duration(task, [0.5, -1.0], SerialExecutor())


# --------------------------------------------------------------------------------------
# load chart, workspace map, shortest time
# --------------------------------------------------------------------------------------


def test_payload_falls_as_the_centre_of_mass_moves_out(task, tmp_path):
    # x of the tool frame points along the last link: the offset lengthens the lever
    table = sweep_com_offset(task, "x", [0.0, 0.15, 0.3], SerialExecutor())
    assert table.parameters == ["axis", "offset_m"]
    assert [row["status"] for row in table] == ["converged"] * 3, table.to_text()
    assert np.all(np.diff(table.column("payload_kg")) < -1.0)
    assert table.column("com_x_m").tolist() == [0.0, 0.15, 0.3]
    paths = table.plot(tmp_path)
    assert [p.name for p in paths] == ["payload_com_offset.png"]
    assert paths[0].stat().st_size > 1000


def test_unreachable_and_failing_goals_keep_their_rows(task):
    target = task.robot.frame_position(np.radians([0.0, 6.0, 6.0]))  # near the task's goal
    grid = {"x": [target[0], 5.0], "z": [target[2]]}  # 5 m is far beyond the arm's reach
    table = sweep_goals(task, grid, SerialExecutor())
    assert table.parameters == ["x_m", "z_m"] and table.info[0] == "y_m"
    near, far = table.rows
    assert near["status"] == "converged" and near["ik_error_m"] < 1e-5
    goal = [near[f"goal_{j}_rad"] for j in task.robot.joint_names]
    np.testing.assert_allclose(task.robot.frame_position(goal), target, atol=1e-5)
    assert far["status"] == "unreachable" and far["iterations"] == 0
    assert "no closer than" in far["message"] and far["ik_error_m"] > 3
    assert math.isnan(far["goal_joint1_rad"])

    # a goal outside joint2's range [0, pi]: the task refuses it, the sweep keeps going
    bad = np.array(task.goal) - [0.0, 0.5, 0.0]
    listed = sweep_goals(task, [task.goal, bad], SerialExecutor())
    good, error = listed.rows
    assert good["status"] == "converged"
    assert error["status"] == "error" and "outside its range" in error["message"]


def test_a_bug_in_one_point_does_not_end_the_sweep(task, monkeypatch):
    from loadcap.sweeps import worker

    real = worker.solve

    def flaky(t, **kwargs):
        if math.isclose(t.duration, 0.7):
            raise ZeroDivisionError("boom")
        return real(t, **kwargs)

    monkeypatch.setattr(worker, "solve", flaky)
    table = sweep_duration(task, DURATIONS, SerialExecutor())
    statuses = {row["duration_s"]: row["status"] for row in table}
    assert statuses == {0.6: "converged", 0.7: "error", 0.8: "converged"}
    message = table.by_key()[(0.7,)]["message"]
    assert "internal error" in message and "ZeroDivisionError: boom" in message
    # the point after the failed one starts cold
    assert table.by_key()[(0.8,)]["warm_from"] is None


def test_shortest_duration_reads_the_curve_the_other_way(task, serial_table):
    low, high = (serial_table.by_key()[(d,)]["payload_kg"] for d in (0.6, 0.7))
    target = 0.5 * (low + high)
    found = shortest_duration(task, target, table=serial_table, refine=1)
    assert found.status == "found", found.message
    assert 0.6 < found.duration_s <= 0.7
    assert found.result.status == "converged" and found.result.payload_kg >= target
    assert 0.6 < found.estimate_s < 0.7
    assert 1 <= len(found.solves) <= 3
    assert shortest_duration(task, 1e4, table=serial_table).status == "beyond_range"
    assert shortest_duration(task, 1.0, table=serial_table).status == "below_range"


# --------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------


def test_csv_round_trip(serial_table, tmp_path):
    path = serial_table.to_csv(tmp_path / "curve.csv")
    assert path.read_text().splitlines()[0] == ",".join(serial_table.columns)
    assert [p.name for p in tmp_path.iterdir()] == ["curve.csv"]  # no temporary file left
    back = SweepTable.from_csv(path)
    assert (back.kind, back.parameters, back.info) == ("duration", ["duration_s"], [])
    assert back.rows == serial_table.rows  # floats written with repr: exact

    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="not a loadcap sweep table"):
        SweepTable.from_csv(tmp_path / "other.csv")


def test_resume_solves_only_the_missing_points(task, serial_table, tmp_path):
    out = tmp_path / "curve.csv"
    first = sweep_duration(task, DURATIONS, SerialExecutor(), out=out)
    assert_same_table(first, serial_table)
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:-1]) + "\n")  # as if stopped before the last point

    solved = []
    again = sweep_duration(
        task, DURATIONS, SerialExecutor(), out=out, resume=True, callback=solved.append
    )
    assert [row["duration_s"] for row in solved] == [0.8]
    # warm-started from the stored trajectory of 0.7 s, as in the uninterrupted run
    assert_same_table(again, serial_table)
    assert SweepTable.from_csv(out).rows == again.rows

    solved.clear()
    sweep_duration(task, DURATIONS, SerialExecutor(), out=out, resume=True, callback=solved.append)
    assert solved == []
    with pytest.raises(InputError, match=r"other settings \(differs in: solver.nodes\)"):
        sweep_duration(task, DURATIONS, SerialExecutor(), out=out, resume=True, nodes=31)
    with pytest.raises(InputError, match="columns of another sweep"):
        (tmp_path / "curve.trajectories" / "sweep.json").unlink()
        sweep_com_offset(task, "x", [0.0], SerialExecutor(), out=out, resume=True)


def test_ctrl_c_keeps_the_finished_points(task, serial_table, tmp_path):
    out = tmp_path / "curve.csv"

    def stop_after_first(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep_duration(task, DURATIONS, SerialExecutor(), out=out, callback=stop_after_first)
    assert [row["duration_s"] for row in SweepTable.from_csv(out)] == [0.6]
    table = sweep_duration(task, DURATIONS, SerialExecutor(), out=out, resume=True)
    assert_same_table(table, serial_table)


def test_heat_map_of_a_goal_grid(tmp_path):
    rows = []
    for i, (x, z) in enumerate([(0.5, -1.0), (0.6, -1.0), (0.5, -0.9), (0.6, -0.9)]):
        status = "unreachable" if i == 3 else "converged"
        rows.append(
            {"point": i, "x_m": x, "z_m": z, "payload_kg": 0.0 if i == 3 else 50.0 + i}
            | {"status": status, "iterations": 10, "warm_from": None, "message": ""}
        )
    table = SweepTable("goals", ["x_m", "z_m"], [], rows, "seed")
    for row in table:
        row.update(correction_max=math.nan, dense_use_max=math.nan, time_s=1.0)
    paths = table.plot(tmp_path / "maps")
    assert [p.name for p in paths] == ["payload_goals.png"] and paths[0].stat().st_size > 1000
    back = SweepTable.from_csv(table.to_csv(tmp_path / "map.csv"))
    assert back.kind == "goals" and back.parameters == ["x_m", "z_m"]


# --------------------------------------------------------------------------------------
# pieces
# --------------------------------------------------------------------------------------


def line(n: int) -> list[Point]:
    return [Point(i, (i,), {}) for i in range(n)]


def test_warm_start_plan():
    both = plan_parents(line(10), [Axis(10)], anchor_every=4)
    # anchors at 2 and 6; every other point one step toward the nearest (ties: the lower)
    assert both == {0: 1, 1: 2, 2: None, 3: 2, 4: 3, 5: 6, 6: None, 7: 6, 8: 7, 9: 8}
    up = plan_parents(line(10), [Axis(10, upward=True)], anchor_every=4)
    assert up == {0: None, 1: 0, 2: 1, 3: 2, 4: None, 5: 4, 6: 5, 7: 6, 8: None, 9: 8}
    grid = [Point(3 * i + j, (i, j), {}) for i in range(2) for j in range(3)]
    chart = plan_parents(grid, [Axis(2, chained=False), Axis(3)], anchor_every=8)
    assert chart == {0: 1, 1: None, 2: 1, 3: 4, 4: None, 5: 4}  # never across axes
    assert plan_parents(line(3), [Axis(3)], anchor_every=1) == {0: None, 1: None, 2: None}
    with pytest.raises(InputError, match="anchor_every"):
        plan_parents(line(3), [Axis(3)], anchor_every=0)


def test_inverse_kinematics_reaches_a_forward_kinematics_point(task):
    robot = task.robot
    theta = np.array([0.3, 0.6, -0.4])
    target = robot.frame_position(theta)
    ik = reach(robot, target, [task.goal])
    assert ik.reached and ik.error_m < 1e-5
    np.testing.assert_allclose(robot.frame_position(ik.theta), target, atol=1e-5)
    assert np.all(ik.theta >= robot.limits.lower) and np.all(ik.theta <= robot.limits.upper)
    far = reach(robot, target + [3.0, 0.0, 0.0], [task.goal], restarts=2)
    assert not far.reached and far.error_m > 2.0 and "no closer than" in far.message


def test_progress_line():
    stream = io.StringIO()
    progress = Progress(4, already=1, label="sweep duration", stream=stream, interval_s=1e9)
    progress.update(failed=True)
    first = stream.getvalue()
    assert first.startswith("sweep duration: 2/4 points done, 1 failed, 0:00 elapsed, ~")
    progress.update()
    assert stream.getvalue() == first  # not a terminal: quiet until the interval is over
    progress.update()  # ... or the last point is done
    last = stream.getvalue()[len(first) :]
    assert last == "sweep duration: 4/4 points done, 1 failed, 0:00 elapsed\n"
    assert clock_text(3725) == "1:02:05" and clock_text(75.3) == "1:15"
    assert clock_text(math.nan) == "?"


# --------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------


def test_cli_sweep_duration(tmp_path, capsys):
    out, figures = tmp_path / "curve.csv", tmp_path / "figures"
    argv = ["sweep", "duration", str(SEED), "--from", "0.6", "--to", "0.8", "--steps", "3"]
    argv += ["--nodes", str(NODES), "--out", str(out), "--plot", str(figures)]
    code = main(argv)
    stdout, stderr = capsys.readouterr()
    assert code == 0, stderr
    assert "duration_s" in stdout and "3 points: 3 converged" in stdout
    assert "sweep duration: 3/3 points done, 0 failed" in stderr
    table = SweepTable.from_csv(out)
    assert [row["status"] for row in table] == ["converged"] * 3
    assert (figures / "payload_duration.png").is_file()

    # the file exists: refuse without --resume; with it nothing is solved again
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("loadcap: error: --out: ")
    assert main([*argv, "--resume", "--quiet"]) == 0
    assert "3 points: 3 converged" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra,fragment",
    [
        (["duration", "--from", "0.6", "--to", "0.8", "--steps", "0"], "at least 1"),
        (["duration", "--from", "0.8", "--to", "0.6", "--steps", "3"], "must be below"),
        (["duration", "--from", "0", "--to", "0.6", "--steps", "3"], "not a motion time"),
        (["com-offset", "--axis", "w", "--max", "0.3", "--steps", "3"], "axis must be"),
        (["goals", "--grid", "x=0.1:0.2"], "FROM:TO:STEPS"),
        (["goals", "--grid", "elbow=0:10:3"], "neither x, y, z"),
        (["goals", "--grid", "x=0:1:2", "--grid", "joint1=0:10:2"], "not both"),
        (["duration", "--from", "0.6", "--to", "0.8", "--steps", "2", "--resume"], "--out"),
    ],
)
def test_cli_sweep_bad_input_is_one_line(extra, fragment, capsys):
    kind, *rest = extra
    code = main(["sweep", kind, str(SEED), *rest, "--workers", "1", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("loadcap: error: ")
    assert fragment in err
