"""Several starts (loadcap.multistart): the starting set, the grouping of local optima, the
seed task's two optima, the setting, the CLI option and the result's record."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT

import loadcap
from loadcap.cli import main
from loadcap.continuation import grid_schedule
from loadcap.multistart import (
    OPTIMA_RTOL,
    bump,
    bumped,
    distinct_optima,
    solve_starts,
    starting_set,
)

SEED = ROOT / "robots" / "yang3dof.toml"
#: the seed task's optimum (independent IPOPT solve, README) and its planar local optimum
SEED_OPTIMUM_KG = 86.4728
PLANAR_OPTIMUM_KG = 85.15


@pytest.fixture(scope="module")
def seed():
    return loadcap.load_task(SEED)


def test_bump_is_zero_to_second_order_at_the_ends_and_one_in_the_middle():
    s = np.linspace(0.0, 1.0, 2001)
    value, second = bump(s)
    assert value[0] == 0.0 and value[-1] == 0.0
    assert value[1000] == pytest.approx(1.0, abs=1e-15) and value.max() == pytest.approx(1.0)
    h = s[1] - s[0]
    fd = (value[2:] - 2 * value[1:-1] + value[:-2]) / h**2
    np.testing.assert_allclose(second[1:-1], fd, atol=1e-4)
    assert second[0] == 0.0 and second[-1] == pytest.approx(0.0, abs=1e-12)
    slope = np.gradient(value, h)
    assert abs(slope[0]) < 1e-4 and abs(slope[-1]) < 1e-4  # one-sided: 64 h^2


def test_starting_set_keeps_the_boundary_states_the_scheme_and_the_ranges(seed):
    starts = starting_set(seed, 8)
    assert len(starts) == 8
    labels = [st.label for st in starts]
    assert labels[0] == "default"
    np.testing.assert_array_equal(starts[0].trajectory.q, seed.quintic().q)
    assert len(set(labels)) == 8
    lo, hi = seed.robot.limits.lower, seed.robot.limits.upper
    for st in starts:
        t = st.trajectory
        np.testing.assert_allclose(t.q[0], seed.start, atol=1e-12)
        np.testing.assert_allclose(t.q[-1], seed.goal, atol=1e-9)
        np.testing.assert_allclose(t.v[[0, -1]], 0.0, atol=1e-9)
        assert t.residual() < 1e-9  # the scheme holds exactly
        # 1e-6 rad: the quintic's projection onto the scheme already leaves joint2's range
        # [0, 180] deg by 3e-8 rad just before its goal at 0
        assert np.all(t.q >= lo - 1e-6) and np.all(t.q <= hi + 1e-6)
        if st.label != "default":
            assert np.max(np.abs(t.q - starts[0].trajectory.q)) > 0.01  # a different start
    assert starting_set(seed, 8)[5].trajectory.q.tolist() == starts[5].trajectory.q.tolist()


def test_the_mirror_image_of_a_symmetric_joint_is_not_a_second_start(seed):
    """The seed task is symmetric about its base joint (start and goal at 0): the bump
    ``joint1 -`` is the mirror image of ``joint1 +`` (same payload), so it is skipped; the
    other joints get both signs.  The still joint comes first."""
    labels = [st.label for st in starting_set(seed, 6)]
    assert labels == ["default", "joint1 +", "joint2 +", "joint2 -", "joint3 +", "joint3 -"]
    base = seed.quintic()
    plus = np.array([0.3, 0.0, 0.0])
    up, down = bumped(seed, base, plus), bumped(seed, base, -plus)
    np.testing.assert_allclose(down.q[:, 0], -up.q[:, 0], atol=1e-12)  # a mirror image
    kg = [loadcap.payload_along(seed.robot, t, seed.actuators).payload_kg for t in (up, down)]
    assert kg[0] == pytest.approx(kg[1], rel=1e-12)


def test_a_bump_is_shrunk_to_stay_in_range(seed):
    # joint2's range is [0, 180] deg and the motion ends at 0: a downward bump must shrink
    base = seed.quintic()
    down = bumped(seed, base, np.array([0.0, -1.0, 0.0]))
    assert down.q[:, 1].min() >= min(base.q[:, 1].min(), 0.0) - 1e-12
    assert np.max(base.q[:, 1] - down.q[:, 1]) > 1e-3  # still a bump


def test_distinct_optima_groups_payloads_within_the_tolerance():
    runs = [
        {"label": "a", "payload_kg": 85.15, "status": "converged"},
        {"label": "b", "payload_kg": 86.47, "status": "converged"},
        {"label": "c", "payload_kg": 86.47 * (1 - OPTIMA_RTOL / 2), "status": "converged"},
        {"label": "d", "payload_kg": 90.0, "status": "max_iterations"},  # not an optimum
        {"label": "e", "payload_kg": 85.151, "status": "converged"},
    ]
    groups = distinct_optima(runs)
    assert [g["starts"] for g in groups] == [2, 2]
    assert groups[0]["payload_kg"] == 86.47 and groups[0]["labels"] == ["b", "c"]
    assert groups[1]["labels"] == ["e", "a"]


def test_damped_settings_stay_planar_from_one_start_and_two_starts_leave_the_plane(seed):
    """With the experimental step damping the LPs from the quintic (base joint still) never
    move the base joint and end at the planar optimum; the second start bumps the base
    joint and finds the seed's optimum."""
    damped = seed.with_settings(step_damping=1.0)
    one = loadcap.solve(damped)
    assert one.status == "converged"
    assert one.payload_kg == pytest.approx(PLANAR_OPTIMUM_KG, abs=0.02)
    assert np.max(np.abs(one.q[:, 0])) < 1e-6  # planar
    two = solve_starts(damped, 2, workers=1)
    assert two.status == "converged"
    assert two.payload_kg == pytest.approx(SEED_OPTIMUM_KG, rel=1e-4)
    assert two.starts["best"] == "joint1 +"
    assert np.max(np.abs(np.degrees(two.q[:, 0]))) > 5  # the base swings out
    optima = two.starts["optima"]
    assert [o["starts"] for o in optima] == [1, 1]
    assert optima[1]["payload_kg"] == pytest.approx(one.payload_kg, rel=1e-6)
    assert f"distinct optima: {optima[0]['payload_kg']:.4f} kg" in two.summary()
    assert optima[0]["payload_kg"] == pytest.approx(SEED_OPTIMUM_KG, rel=1e-4)


def test_default_settings_find_the_optimum_from_the_default_and_a_planar_start(seed):
    """``starts = 2`` through ``solve`` (the setting), from the quintic and from another
    planar start (joint 2 bumped, the base joint still), on the process pool."""
    planar = bumped(seed, seed.quintic(), np.array([0.0, 0.3, 0.0]))
    assert np.all(planar.q[:, 0] == 0.0)
    for initial in (None, planar):
        result = loadcap.solve(seed, initial=initial, starts=2)
        assert result.status == "converged", result.message
        assert result.payload_kg == pytest.approx(SEED_OPTIMUM_KG, rel=1e-4)
        assert result.starts["count"] == 2 and len(result.starts["runs"]) == 2


def test_screening_finishes_the_default_start_and_records_the_coarse_optima(seed):
    task = seed.with_settings(nodes=40)  # continuation: 25 -> 40 nodes
    result = solve_starts(task, 4, workers=1, finish=2)
    starts = result.starts
    assert starts["screened"] and starts["coarse_nodes"] == grid_schedule(40, task.settings)[0]
    assert starts["coarse_nodes"] < 40
    finished = [r for r in starts["runs"] if r.get("finished")]
    assert finished[0]["label"] == "default" and 1 <= len(finished) <= 2
    assert all(
        r["status"].startswith("screened out") for r in starts["runs"] if not r.get("finished")
    )
    assert sum(o["starts"] for o in starts["coarse_optima"]) == 4
    single = loadcap.solve(task)
    # the default start is finished as one solve runs it: never worse, the same on a tie
    assert result.payload_kg >= single.payload_kg
    if result.starts["best"] == "default":
        assert result.payload_kg == single.payload_kg


def test_result_json_keeps_the_starts(seed, tmp_path):
    result = solve_starts(seed.with_settings(nodes=20, grid_continuation=False), 2, workers=1)
    path = tmp_path / "r.json"
    result.to_json(path)
    again = loadcap.PayloadResult.from_json(path)
    assert again.starts["optima"] == json_round(result.starts["optima"])
    assert again.summary() == result.summary()


def json_round(value):
    import json

    return json.loads(json.dumps(value))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, 65, "2"])
def test_the_setting_is_checked(bad):
    with pytest.raises(loadcap.InputError, match="starts"):
        loadcap.SolverSettings(starts=bad)


def test_task_file_solver_table_takes_starts(tmp_path):
    text = SEED.read_text().replace("[solver]\n", "[solver]\nstarts = 3\n")
    path = tmp_path / "seed.toml"
    path.write_text(
        text.replace('urdf = "yang3dof.urdf"', f'urdf = "{ROOT / "robots" / "yang3dof.urdf"}"')
    )
    assert loadcap.load_task(path).settings.starts == 3


def test_cli_bad_starts_exit_2_with_one_line(capsys):
    code = main(["solve", str(SEED), "--starts", "0"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "starts must be a positive integer" in err


def test_cli_starts_prints_one_line_per_start_and_the_optima(capsys):
    code = main(["solve", str(SEED), "--starts", "2", "--nodes", "30"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert err.count("start 'default'") == 1 and err.count("start 'joint1 +'") == 1
    line = next(x for x in out.splitlines() if x.startswith("starts:"))
    assert "2;" in line and "distinct optima:" in line
    assert not math.isnan(float(line.split("distinct optima: ")[1].split(" kg")[0]))


def test_second_pass_lifts_a_point_below_a_better_neighbour(seed):
    """A duration sweep whose shortest point is made to hold a worse answer (as a warm chain
    on a worse local optimum would): the second pass solves it again from the next longer
    duration's answer, keeps the better one and says where it came from."""
    from loadcap.sweeps import sweep_duration
    from loadcap.sweeps.second_pass import second_pass

    task = seed.with_settings(nodes=20, grid_continuation=False)
    table = sweep_duration(task, [0.6, 0.65, 0.7], workers=1)
    assert [r["status"] for r in table.rows] == ["converged"] * 3
    first = [r["payload_kg"] for r in table.rows]
    assert first[0] < first[1] < first[2]
    table.rows[0]["payload_kg"] = 0.5 * first[0]  # a worse optimum, pretend
    done = second_pass(table, task, workers=1)
    assert done.solved >= 2 and done.improved >= 1 and done.rounds >= 1
    row = table.rows[0]
    # its own optimum again, or a neighbouring local optimum: the seed task's differ by
    # ~1.5 % (85.15 and 86.47 kg at 0.65 s, the multistart table); measured here 78.08 kg
    # cold, 78.08 warm by restoration LPs and 77.03 warm by the interior-point phase from
    # the infeasible start, with Mehrotra's corrector
    assert row["payload_kg"] >= first[0] * (1 - 2e-2)
    assert row["warm_from"] == table.rows[1]["point"] and "second pass" in row["message"]
    assert table.rows[2]["payload_kg"] == first[2]  # the longest has no neighbour above
    assert f"{done.improved} points improved" in done.summary()


def test_sweep_duration_second_pass_option(seed, capsys):
    code = main(
        ["sweep", "duration", str(SEED), "--from", "0.6", "--to", "0.65", "--steps", "2",
         "--nodes", "15", "--workers", "1", "--second-pass", "--quiet"]
    )  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "second pass (from longer durations): 1 solves in 1 rounds" in out
