"""Actuator sizing (loadcap.sizing): closed forms read the other way, scale 1 at the solved
payload, per-joint peaks against RNEA and against the uniform answer, and bad input.

References: the bang-bang 1-DOF arm of tests/test_solver.py, rest to rest through D in T
under |tau| <= T_max carries J_arm + m L^2 = T_max T^2 / (4 D); read for the torque, a
payload m needs T_min = 4 D (J_arm + m L^2) / T^2.  The trapezoid's rates, rest to rest
under |v| <= v_max: the distance is h (v_1 + ... + v_{K-2}), so the least speed use is
D / (v_max (T - h)).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import ROOT, URDF_DIR

import loadcap
from loadcap.cli import main
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.errors import InputError
from loadcap.sizing import scaled_task, size_joints, size_uniform, speed_only_use
from loadcap.trajectory import Trajectory, check_points

TAU_MAX = 10.0  # N m, the URDF's effort
J_ARM = 0.01 + 1.0 * 0.5**2  # kg m^2
L = 1.0  # m


def one_dof_task(distance=1.0, duration=1.0, velocity=None, **settings):
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    actuators = None if velocity is None else loadcap.BoxActuators([TAU_MAX], [velocity])
    return loadcap.make_task(robot, [0.0], [distance], duration, actuators, **settings)


def bang_bang_torque(payload_kg: float, distance: float, duration: float) -> float:
    """The least torque limit that moves ``payload_kg`` rest to rest through D in T."""
    return 4.0 * distance * (J_ARM + payload_kg * L**2) / duration**2


@pytest.mark.parametrize("distance,duration,payload", [(1.0, 1.0, 1.0), (0.5, 0.8, 2.5)])
def test_uniform_one_dof_bang_bang_read_for_the_torque(distance, duration, payload):
    task = one_dof_task(distance, duration, nodes=100)
    sized = size_uniform(task, payload)
    expected = bang_bang_torque(payload, distance, duration)
    assert sized.status == "converged", sized.message
    assert sized.result.verification["passed"]
    # the discretised optimum carries less than the continuous one: it needs more torque,
    # O(h) more (1 % at 100 nodes), and the search stops within rtol = 1e-3 of the payload
    assert sized.torque[0] >= expected * (1 - 1e-6)
    assert sized.torque[0] == pytest.approx(expected, rel=0.01)
    assert sized.torque[0] == pytest.approx(sized.scale * TAU_MAX, rel=1e-12)
    assert sized.holding_scale == 0.0  # a horizontal arm holds anything at rest
    assert payload <= sized.result.payload_kg <= payload * (1 + 1e-3)


def test_per_joint_one_dof_bang_bang_read_for_the_torque():
    task = one_dof_task(1.0, 1.0, nodes=100)
    sized = size_joints(task, 1.0)
    expected = bang_bang_torque(1.0, 1.0, 1.0)
    assert sized.status == "converged", sized.message
    assert sized.peak_torque[0] >= expected * (1 - 1e-6)
    assert sized.peak_torque[0] == pytest.approx(expected, rel=0.01)


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(ROOT / "robots" / "yang3dof.toml").with_settings(nodes=25)


@pytest.fixture(scope="module")
def seed_solved(seed_task):
    return loadcap.solve(seed_task)


def test_sizing_at_the_solved_payload_gives_scale_one(seed_task, seed_solved):
    assert seed_solved.status == "converged"
    sized = size_uniform(seed_task, seed_solved.payload_kg)
    assert sized.status == "converged", sized.message
    assert sized.scale == pytest.approx(1.0, abs=1e-3)
    assert sized.result.verification["passed"]
    np.testing.assert_allclose(sized.torque, [500.0, 1000.0, 400.0], rtol=1e-3)


def test_sizing_a_lighter_payload_scales_down_and_the_scale_carries_it(seed_task, seed_solved):
    payload = 0.5 * seed_solved.payload_kg
    sized = size_uniform(seed_task, payload)
    assert sized.status == "converged", sized.message
    assert sized.holding_scale <= sized.lower_scale < sized.scale < 1.0
    # an independent cold solve of the scaled task carries the payload
    cold = loadcap.solve(scaled_task(seed_task, sized.scale))
    assert cold.status == "converged"
    assert cold.payload_kg == pytest.approx(payload, rel=1e-2)
    # the holding bound, by hand: joint 3 holds the payload at the goal (arm stretched)
    dyn = PinocchioDynamics(seed_task.robot, seed_task.payload)
    hold = dyn.inverse_dynamics(seed_task.goal, np.zeros(3), np.zeros(3), payload)
    assert sized.holding_scale == pytest.approx(np.max(np.abs(hold) / [500, 1000, 400]), rel=1e-9)


@pytest.fixture(scope="module")
def seed_uniform(seed_task):
    return size_uniform(seed_task, 100.0)


@pytest.mark.parametrize("weights", [None, [1.0, 2.0, 0.5]])
def test_per_joint_peaks_are_the_motions_own_and_below_the_uniform_answer(
    seed_task, seed_uniform, weights
):
    u = seed_uniform.result
    start = Trajectory(u.t, u.q, u.v, u.a, "trapezoid")
    sized = size_joints(seed_task, 100.0, weights, initial=start)
    assert sized.status == "converged", sized.message
    w = np.ones(3) if weights is None else np.asarray(weights)
    # T_i = max |tau_i| of the answer's own motion (RNEA at the check points, by hand)
    dyn = PinocchioDynamics(seed_task.robot, seed_task.payload)
    traj = Trajectory(sized.t, sized.q, sized.v, sized.a, "trapezoid")
    points = check_points(traj.nodes, traj.duration, "trapezoid", midpoints=True)
    tau = dyn.inverse_dynamics(*points.states(traj), 100.0)
    ends, rest = np.stack([seed_task.start, seed_task.goal]), np.zeros((2, 3))
    hold = np.abs(dyn.inverse_dynamics(ends, rest, rest, 100.0)).max(axis=0)
    np.testing.assert_allclose(sized.peak_torque, np.maximum(np.abs(tau).max(axis=0), hold),
                               rtol=1e-12, atol=1e-9)  # fmt: skip
    # the LP's T agrees with the true peaks to its linearisation error
    np.testing.assert_allclose(sized.lp_peak_torque, sized.peak_torque, rtol=1e-3, atol=1e-3)
    # started from the uniform motion, it never costs more (any w >= 0), and it gains here
    tau_u = dyn.inverse_dynamics(*points.states(start), 100.0)
    start_cost = float(w @ np.maximum(np.abs(tau_u).max(axis=0), hold))
    assert sized.start_objective == pytest.approx(start_cost, rel=1e-12)
    assert sized.objective <= start_cost <= float(w @ seed_uniform.torque) * (1 + 1e-9)
    assert sized.objective < 0.9 * float(w @ seed_uniform.torque)
    # the base joint does not move in the plane of the motion: it needs no torque
    assert sized.peak_torque[0] < 1e-6
    assert sized.verification["passed"]
    # every speed within the limits
    assert np.all(np.abs(sized.v) <= np.array([3.0, 3.0, 4.0]) * (1 + 1e-7))


def test_speed_only_use_closed_form():
    nodes, duration, vmax = 21, 1.0, 0.5
    task = one_dof_task(1.0, duration, velocity=vmax, nodes=nodes)
    h = duration / (nodes - 1)
    check = speed_only_use(task)
    assert check.use == pytest.approx(1.0 / (vmax * (duration - h)), rel=1e-6)
    assert not check.feasible


def test_a_motion_too_fast_for_the_speed_limits_is_refused_at_any_scale():
    task = one_dof_task(1.0, 1.0, velocity=0.5, nodes=21)
    with pytest.raises(InputError, match="speed limits alone.*no torque scale"):
        size_uniform(task, 1.0)


@pytest.mark.parametrize("payload", [0.0, -1.0, float("nan"), float("inf"), "ten", True])
def test_bad_payload(payload):
    with pytest.raises(InputError, match="payload"):
        size_uniform(one_dof_task(nodes=20), payload)
    with pytest.raises(InputError, match="payload"):
        size_joints(one_dof_task(nodes=20), payload)


@pytest.mark.parametrize("weights", [[1.0, 1.0], [-1.0], [0.0], [float("nan")]])
def test_bad_weights(weights):
    with pytest.raises(InputError, match="weights"):
        size_joints(one_dof_task(nodes=20), 1.0, weights)


def test_a_drive_train_is_not_scaled():
    task = one_dof_task(nodes=20)
    base = task.actuators
    drive = loadcap.DriveTrain.build(base, task.robot, viscous_friction=[0.1])
    with pytest.raises(InputError, match="DriveTrain"):
        size_uniform(dataclasses.replace(task, actuators=drive), 1.0)


def test_cli_size(capsys, tmp_path):
    out = tmp_path / "size.json"
    status = main(["size", str(ROOT / "robots" / "yang3dof.toml"), "--payload", "60",
                   "--nodes", "20", "--per-joint", "--quiet", "--out", str(out)])  # fmt: skip
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "scale:" in captured.out and "peak torques:" in captured.out
    data = json.loads(out.read_text())
    assert data["uniform"]["status"] == "converged"
    assert data["per_joint"]["objective"] <= sum(data["uniform"]["torque"])


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--payload", "0"], "positive"),
        (["--payload", "10", "--per-joint", "--weights", "1,2"], "weights"),
        (["--payload", "10", "--weights", "1,2,3"], "--per-joint"),
    ],
)
def test_cli_size_bad_input(capsys, argv, words):
    status = main(["size", str(ROOT / "robots" / "yang3dof.toml"), *argv])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("loadcap: error:") and words in err


def test_cli_size_refuses_a_motion_too_fast_for_the_speed_limits(capsys, tmp_path):
    task = tmp_path / "fast.toml"
    task.write_text(
        f"""[robot]
urdf = "{URDF_DIR / "horizontal1dof.urdf"}"
payload_frame = "tool"
[actuators]
model = "box"
effort = [10.0]
velocity = [0.5]
[motion]
start_rad = [0.0]
goal_rad = [1.0]
duration_s = 1.0
[solver]
nodes = 21
"""
    )
    status = main(["size", str(task), "--payload", "1"])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and "speed limits alone" in err and "'turn'" in err


def test_a_solve_starts_warm_only_from_a_nearby_scale(seed_task, seed_solved):
    """The nearest solved scale's motion is the start within WARM_SCALE_RATIO of it, the
    quintic (None) beyond: from scale 1 to 0.5 the warm start was the worse one (measured
    42.61 against 43.08 kg cold, see the constant)."""
    from loadcap.sizing import uniform

    search = uniform._Search(seed_task, 40.0, True, None)
    search.evaluations.append(
        uniform.Evaluation(1.0, seed_solved.payload_kg, "converged", True, 1.0, False)
    )
    search.results.append(seed_solved)
    near = search._nearest(1.0 / (0.99 * uniform.WARM_SCALE_RATIO))
    assert near is not None
    np.testing.assert_array_equal(near.q, seed_solved.q)
    assert search._nearest(1.0 / (1.01 * uniform.WARM_SCALE_RATIO)) is None
    assert search._nearest(0.5) is None
