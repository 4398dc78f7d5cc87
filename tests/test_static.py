"""Static payload (loadcap.static): the closed form against J^T F computed here, against the
solver's held-at-rest and "before" values, per-point statuses, the CLI's errors.

The reference in this file is built from Pinocchio's generalized gravity and frame Jacobian
directly (not from loadcap's dynamics or actuator rows): holding a payload of mass ``m``
whose centre of mass is at ``c`` needs ``tau = g(q) - J_c(q)^T (m g_vec)``, and joint ``i``
holds while ``|tau_i| <= L_i`` (the effort limit of the box model, the stall torque of the
linear torque-speed model at rest), so ``m* = min_i (L_i - sign(w_i) g_i) / |w_i|`` over
the joints with ``w_i = -J_c,i^T g_vec != 0``.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT

import loadcap
from loadcap.cli import main
from loadcap.holding import static_payload as held_one
from loadcap.static import static_map, static_payload

SEED = ROOT / "robots" / "yang3dof.toml"
UR5 = ROOT / "robots" / "ur5.toml"
needs_matplotlib = pytest.mark.skipif(
    importlib.util.find_spec("matplotlib") is None, reason="matplotlib is not installed"
)


def reference(robot, limits, com_offset, q):
    """Static payload (kg) and limiting joint index at ``q`` by J^T F (see the docstring);
    ``(0, most used joint)`` when the arm cannot hold itself, ``(inf, -1)`` when unbounded."""
    model = robot.model
    data = model.createData()
    cfg = robot.configuration(q)
    gravity_torque = pin.computeGeneralizedGravity(model, data, cfg)
    fid = robot.payload_frame_id
    jac = pin.computeFrameJacobian(model, data, cfg, fid, pin.LOCAL_WORLD_ALIGNED)
    pin.updateFramePlacements(model, data)
    arm = data.oMf[fid].rotation @ np.asarray(com_offset, dtype=float)  # frame origin -> com
    j_com = jac[:3] - pin.skew(arm) @ jac[3:]  # velocity of the com point: v + w x r
    w = -j_com.T @ model.gravity.linear  # N m per kg of payload
    if np.any(np.abs(gravity_torque) > np.asarray(limits)):
        return 0.0, int(np.argmax(np.abs(gravity_torque) / np.asarray(limits)))
    best, joint = math.inf, -1
    for i in range(robot.nv):
        if abs(w[i]) < 1e-9:
            continue
        m = (limits[i] - math.copysign(1.0, w[i]) * gravity_torque[i]) / abs(w[i])
        if m < best:
            best, joint = m, i
    return best, joint


def random_poses(robot, count, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    return rng.uniform(lo, hi, size=(count, robot.nv))


@pytest.mark.parametrize("path", [SEED, UR5], ids=["seed-linear-motors", "ur5-box-com-offset"])
def test_closed_form_matches_jacobian_transpose_reference(path):
    task = loadcap.load_task(path)
    robot = task.robot
    # at rest the linear model's four rows reduce to |tau| <= stall torque
    limits = getattr(task.actuators, "stall_torque", None)
    limits = robot.limits.effort if limits is None else limits
    poses = random_poses(robot, 40, seed=12)
    found = static_payload(task, poses)
    checked = 0
    for p, q in enumerate(poses):
        kg, joint = reference(robot, limits, task.payload.com_offset, q)
        assert found.status[p] == ("held" if kg > 0 else "cannot_hold_itself")
        assert found.payload_kg[p] == pytest.approx(kg, rel=1e-9, abs=1e-9)
        assert found.joint[p] == robot.joint_names[joint]
        checked += 1
    assert checked >= 30  # the random poses mostly hold something


def test_com_offset_changes_the_answer_as_the_reference_says():
    """The mass sits at the tool frame plus its offset: moving it 0.2 m along the tool
    frame's y axis (towards the base here) changes the payload of a UR5 pose, by the
    reference's amount."""
    robot = loadcap.load_robot("ur5", "tool0")
    q = np.radians([0, -30, 30, -90, -90, 0])
    at_origin = static_payload(robot, q)
    out = static_payload(robot, q, payload=loadcap.Payload(com_offset=np.array([0, 0.2, 0])))
    ref0, _ = reference(robot, robot.limits.effort, [0, 0, 0], q)
    ref1, _ = reference(robot, robot.limits.effort, [0, 0.2, 0], q)
    assert at_origin.payload_kg[0] == pytest.approx(ref0, rel=1e-9)
    assert out.payload_kg[0] == pytest.approx(ref1, rel=1e-9)
    assert abs(ref1 - ref0) > 0.01 * ref0  # the offset matters here


def test_vectorised_equals_one_pose_at_a_time():
    task = loadcap.load_task(UR5)
    poses = random_poses(task.robot, 25, seed=3)
    found = static_payload(task, poses)
    dynamics = loadcap.dynamics.pinocchio_.PinocchioDynamics(task.robot, task.payload)
    for p, q in enumerate(poses):
        one = held_one(dynamics, task.actuators, q)
        assert found.payload_kg[p] == pytest.approx(one.payload_kg, rel=1e-12, abs=0)
        assert (found.joint[p], found.limit[p]) == (one.joint, one.limit)


def test_agrees_with_the_solvers_held_ends_and_before_value():
    task = loadcap.load_task(SEED)
    settings = dict(nodes=10, max_iterations=1, grid_continuation=False, cross_check=False)
    result = loadcap.solve(task, **settings)
    found = static_payload(task)  # the task's start and goal
    for p, end in enumerate(("start", "goal")):
        assert found.payload_kg[p] == pytest.approx(result.holding[end]["payload_kg"], rel=1e-12)
        assert found.joint[p] == result.holding[end]["joint"]
    # start == goal: the quintic stays at rest, so "before" is the static payload there
    pose = np.radians([0.0, 60.0, -30.0])
    still = loadcap.Task(
        robot=task.robot, actuators=task.actuators, start=pose, goal=pose, duration=0.65,
        payload=task.payload, settings=task.settings.replace(**settings),
    )  # fmt: skip
    before = loadcap.solve(still).payload_before_kg
    assert before == pytest.approx(static_payload(still).payload_kg[0], rel=1e-9)
    assert before == pytest.approx(reference(task.robot, [500, 1000, 400], [0, 0, 0], pose)[0])


def test_unreachable_targets_are_reported_per_point():
    task = loadcap.load_task(UR5)
    grid = {"x": [0.3, 0.5, 2.0], "y": [0.2], "z": [0.3, 3.0]}
    found = static_map(task, grid)
    assert len(found) == 6
    far = (found.target_m[:, 0] == 2.0) | (found.target_m[:, 2] == 3.0)
    assert [s == "unreachable" for s in found.status] == far.tolist()
    assert np.all(np.isnan(found.payload_kg[far])) and np.all(found.ik_error_m[far] > 0.5)
    near = ~far
    assert all(found.status[p] == "held" for p in np.flatnonzero(near))
    np.testing.assert_allclose(found.position_m[near], found.target_m[near], atol=1e-5)
    again = static_payload(task, found.poses[near])  # the poses reached, as a list
    np.testing.assert_allclose(again.payload_kg, found.payload_kg[near], rtol=1e-12)
    assert "unreachable" in found.describe(int(np.flatnonzero(far)[0]))


def test_a_pose_out_of_range_keeps_its_row():
    task = loadcap.load_task(SEED)
    found = static_payload(task, np.radians([[0, 30, 30], [0, -10, 0]]))  # joint2 >= 0
    assert found.status == ["held", "out_of_range"]
    assert math.isnan(found.payload_kg[1])


def test_motors_that_cannot_hold_the_empty_arm_are_named():
    robot = loadcap.load_robot("ur5", "tool0", effort_limits=[150, 5, 150, 28, 28, 28])
    q = np.radians([0, 0, 0, -90, -90, 0])  # arm stretched out horizontally
    found = static_payload(robot, q)
    assert found.status == ["cannot_hold_itself"]
    assert found.payload_kg[0] == 0.0
    assert found.joint[0] == "shoulder_lift_joint"
    assert found.use_without_payload[0] > 1
    assert "cannot hold even zero payload (joint 'shoulder_lift_joint'" in found.describe(0)


def test_an_upright_arm_carries_its_payload_on_the_axes():
    robot = loadcap.load_robot("ur5", "tool0")
    found = static_payload(robot, np.radians([0, -90, 0, -90, 0, 0]))
    assert found.status == ["unbounded"] and math.isinf(found.payload_kg[0])
    assert (
        reference(robot, robot.limits.effort, [0, 0, 0], np.radians([0, -90, 0, -90, 0, 0]))[1]
        == -1
    )


@pytest.mark.parametrize(
    "poses",
    [np.zeros((2, 5)), [[0.0, "a", 0.0]], np.full((1, 3), np.nan), np.zeros((0, 3))],
    ids=["wrong-width", "not-numbers", "nan", "empty"],
)
def test_malformed_poses_raise_input_error(poses):
    task = loadcap.load_task(SEED)
    with pytest.raises(loadcap.InputError, match="pose"):
        static_payload(task, poses)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "grid",
    [
        ["x=0.3:0.6"],
        ["x=0.3:0.6:zero"],
        ["x=0.6:0.3:4"],
        ["x=0.3:0.6:0"],
        ["q=0:1:3"],
        ["x=0:1:3", "x=0:1:2"],
        ["x:0.3:0.6:4"],
        ["x=0:1:1000", "y=0:1:1000", "z=0:1:1000"],
    ],
    ids=["two-parts", "steps-text", "reversed", "no-steps", "axis", "twice", "no-equals", "huge"],
)
def test_malformed_grids_exit_2_with_one_line(capsys, grid):
    argv = ["static", UR5] + [f"--grid={g}" for g in grid]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("loadcap: error: ")


def test_cli_task_file_poses_csv_and_figure(capsys, tmp_path):
    code, out, err = run(capsys, "static", SEED)
    assert code == 0, err
    assert "182 kg (joint 'joint2'" in out and "114.4 kg (joint 'joint3'" in out
    poses = tmp_path / "poses.txt"
    poses.write_text("joint1 joint2 joint3\n0, 30, 30\n0 45 -20  # a comment\n")
    code, out, err = run(capsys, "static", SEED, "--poses-deg", poses, "--out", tmp_path / "a.csv")
    assert code == 0, err
    rows = (tmp_path / "a.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("point,joint1_rad")
    kg = static_payload(loadcap.load_task(SEED), np.radians([0, 45, -20])).payload_kg[0]
    assert f"{kg:.10g}" in rows[2]


def test_cli_grid_exits_1_when_a_target_is_unreachable(capsys, tmp_path):
    code, out, err = run(
        capsys, "static", UR5, "--grid", "x=0.4:2.0:2", "--grid", "z=0.3:0.3:1", "--quiet"
    )
    assert code == 1
    assert "1 held, 1 unreachable" in out


@needs_matplotlib
def test_workspace_map_figure_is_written(tmp_path):
    found = static_map(loadcap.load_task(UR5), {"x": [-0.4, 0.4, 1.5], "z": [0.1, 0.5], "y": [0.2]})
    paths = found.plot(tmp_path)
    assert [p.name for p in paths] == ["static_map.png"] and paths[0].stat().st_size > 1000
    sliced = static_map(loadcap.load_task(UR5), {"x": [-0.4, 0.4], "y": [0.1, 0.3], "z": [0, 0.4]})
    assert sliced.plot(tmp_path / "3d")[0].is_file()
    listed = static_payload(loadcap.load_task(UR5))
    assert [p.name for p in listed.plot(tmp_path)] == ["static_poses.png"]
