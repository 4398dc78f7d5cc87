"""Held ends: the payload held at rest at the start and goal (issue 9, item 1).

References: the static payload against the J^T F closed form (the frame Jacobian carries
the payload's weight); the solver's held answer against the static payload where holding
caps it, and against the classic (free) answer where the motion does.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.holding import holding_coefficients, limited_by, static_payload
from loadcap.sweeps.table import SweepTable
from loadcap.trajectory import check_points
from loadcap.transcription import Boundary, Layout, TrustRegion, build_lp

ROBOTS = "robots"


@pytest.fixture(scope="module")
def ur5_task():
    return loadcap.load_task(f"{ROBOTS}/ur5.toml")


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(f"{ROBOTS}/yang3dof.toml")


def _jtf_static_payload(robot, actuators, q) -> float:
    """Largest point payload held at ``q``: tau = g(q) + m J_v^T (0, 0, g0) within the box
    (independent of the regressor route: the frame Jacobian and the gravity vector)."""
    model, data = robot.model, robot.model.createData()
    cfg = robot.configuration(q)
    g_arm = pin.computeGeneralizedGravity(model, data, cfg).copy()
    frame = model.getFrameId(robot.payload_frame)
    pin.computeJointJacobians(model, data, cfg)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    per_kg = J.T @ -model.gravity.linear  # holding 1 kg against gravity
    effort = actuators.effort
    bounds = []
    for gi, si, ei in zip(g_arm, per_kg, effort, strict=True):
        if si > 1e-14:
            bounds.append((ei - gi) / si)
        elif si < -1e-14:
            bounds.append((-ei - gi) / si)
    return min(bounds)


def test_static_payload_matches_jacobian_closed_form():
    robot = loadcap.load_robot("ur5", payload_frame="tool0")
    actuators = loadcap.BoxActuators.from_robot(robot)
    dynamics = PinocchioDynamics(robot)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, robot.nv)
        got = static_payload(dynamics, actuators, q, "pose")
        want = _jtf_static_payload(robot, actuators, q)
        if got.holds_itself:
            assert got.payload_kg == pytest.approx(max(want, 0.0), rel=1e-9, abs=1e-9)


def test_ur5_task_static_payloads_and_binding_joint(ur5_task):
    dynamics = PinocchioDynamics(ur5_task.robot, ur5_task.payload)
    goal = static_payload(dynamics, ur5_task.actuators, ur5_task.goal, "goal")
    # the goal pose of robots/ur5.toml: the shoulder's torque caps it
    assert goal.joint == "shoulder_lift_joint"
    assert 20.0 < goal.payload_kg < 26.0
    # holding exactly that payload uses the limit exactly (the payload's shape included)
    tau = dynamics.gravity_torque(ur5_task.goal, goal.payload_kg)
    assert np.max(np.abs(tau) / ur5_task.actuators.effort) == pytest.approx(1.0, abs=1e-9)


def test_holding_rows_on_the_mass_column(seed_task):
    """The LP's holding rows: s dm <= 1 - g - s m0 on column 0 only."""
    dyn = PinocchioDynamics(seed_task.robot, seed_task.payload)
    boundary = Boundary.of_task(seed_task)
    holding = holding_coefficients(dyn, seed_task.actuators, np.stack([boundary.start]))
    traj = seed_task.quintic()
    K, n = traj.nodes, traj.n
    layout = Layout(K, n)
    points = check_points(K, traj.duration, traj.scheme, midpoints=False)
    lin = dyn.linearise(*points.states(traj), 10.0)
    trust = TrustRegion(0.5, 1.0, 1.0, 1.0, 10.0)
    with_rows = build_lp(
        layout, traj, 10.0, lin, seed_task.actuators, boundary, trust, holding=holding
    )
    without = build_lp(layout, traj, 10.0, lin, seed_task.actuators, boundary, trust)
    extra = with_rows.G.shape[0] - without.G.shape[0]
    g, s = holding[0].reshape(-1), holding[1].reshape(-1)
    keep = np.abs(s) > 1e-14
    assert extra == int(keep.sum())
    # find the holding rows by their single nonzero column, the mass
    rows = with_rows.G.tocsr()
    hold_rows = [r for r in range(rows.shape[0]) if set(rows[r].indices) == {0}]
    assert len(hold_rows) == extra
    np.testing.assert_allclose(rows[hold_rows][:, 0].toarray().ravel(), s[keep], rtol=1e-15)
    np.testing.assert_allclose(
        with_rows.h[hold_rows], np.maximum(1 - g[keep] - s[keep] * 10.0, 0.0), rtol=1e-12
    )


@pytest.fixture(scope="module")
def ur5_pose(ur5_task):
    """robots/ur5.toml's start held for 1 s (start == goal, 20 nodes) and the static payload
    there (closed form)."""
    task = loadcap.make_task(
        ur5_task.robot,
        start=ur5_task.start,
        goal=ur5_task.start,
        duration=1.0,
        actuators=ur5_task.actuators,
        payload=ur5_task.payload,
        nodes=20,
    )
    dynamics = PinocchioDynamics(task.robot, task.payload)
    return task, static_payload(dynamics, task.actuators, task.start).payload_kg


def test_ur5_holding_a_pose_returns_the_static_payload(ur5_pose):
    """start == goal: held, the answer is what the arm holds there; free, it is more."""
    task, static = ur5_pose
    held = loadcap.solve(task)
    assert held.payload_kg == pytest.approx(static, rel=1e-6)
    assert held.payload_kg <= static * (1 + 1e-9)
    assert held.holding["limited_by"] == "holding at the start and the goal"
    free = loadcap.solve(task, ends="free", max_iterations=20)
    assert free.payload_kg > 1.2 * static  # the classic answer lets the payload fall
    assert free.holding["exceeds_holding_at"] == ["start", "goal"]


def test_start_carrying_the_holding_bound_needs_no_subproblem(ur5_pose):
    """start == goal: the rest trajectory carries the static payload, which no trajectory
    can exceed with held ends; the solve stops there (0 subproblems) and still verifies."""
    task, static = ur5_pose
    result = loadcap.solve(task)
    assert result.status == "converged"
    assert result.iterations == 0 and result.history == []
    assert result.payload_kg == pytest.approx(static, rel=1e-9)
    assert result.verification["passed"]
    assert "hold at rest" in result.message


def test_loop_stops_when_an_iterate_reaches_the_holding_bound(ur5_task):
    """robots/ur5.toml: capped by holding at its goal; the LP reaches the cap and the loop
    stops on it instead of confirming with more LPs (at most one LP a grid)."""
    dynamics = PinocchioDynamics(ur5_task.robot, ur5_task.payload)
    goal = static_payload(dynamics, ur5_task.actuators, ur5_task.goal).payload_kg
    result = loadcap.solve(ur5_task, nodes=30)
    assert result.status == "converged"
    assert result.payload_kg == pytest.approx(goal, rel=1e-9)
    assert result.payload_before_kg < goal  # the quintic alone does not carry it
    per_grid = [g["subproblems"] for g in result.grids]
    assert max(per_grid) <= 1, per_grid
    assert "hold at rest" in result.message


def test_a_warm_grid_at_the_holding_bound_needs_no_subproblem(ur5_task):
    """robots/ur5.toml at its 100 nodes: the coarse grid's LP reaches the holding cap; the
    requested grid starts from that answer, which already carries it: no subproblem there
    (no interior-point phase either: nothing to gain)."""
    result = loadcap.solve(ur5_task)
    assert result.status == "converged", result.message
    assert [g["nodes"] for g in result.grids] == [26, 100]
    assert [g["subproblems"] for g in result.grids] == [1, 0]
    assert all(h["nodes"] == 26 for h in result.history)
    assert "hold at rest" in result.message


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_held_answer_is_capped_identically_for_both_schemes(ur5_task, scheme):
    """robots/ur5.toml is capped by holding at its goal, whatever the scheme."""
    dynamics = PinocchioDynamics(ur5_task.robot, ur5_task.payload)
    goal = static_payload(dynamics, ur5_task.actuators, ur5_task.goal).payload_kg
    result = loadcap.solve(ur5_task, nodes=30, scheme=scheme)
    assert result.status == "converged"
    assert result.payload_kg == pytest.approx(goal, rel=1e-6)
    assert result.holding["limited_by"] == "holding at the goal"


def test_seed_answer_unchanged_by_holding(seed_task):
    """The seed's static payloads (182 and 114 kg) exceed its dynamic one: same answer."""
    held = loadcap.solve(seed_task)
    assert held.status == "converged"
    assert held.payload_kg >= 86.4
    assert held.holding["start"]["payload_kg"] == pytest.approx(181.99, abs=0.01)
    assert held.holding["goal"]["payload_kg"] == pytest.approx(114.36, abs=0.01)
    assert held.holding["limited_by"] == "the motion"
    free = loadcap.solve(seed_task, ends="free")
    # the holding rows do not bind, but they change the back-end's path through this
    # nonconvex problem slightly: the two local optima agree to 0.2 %
    assert free.payload_kg == pytest.approx(held.payload_kg, rel=2e-3)
    assert free.holding["limited_by"] == "the motion" and not free.holding["exceeds_holding_at"]
    text = held.summary()
    assert "held at rest:" in text and "limited by:      the motion" in text


def test_holding_entry_round_trips_through_json(tmp_path, seed_task):
    result = loadcap.solve(seed_task, nodes=15, max_iterations=3)
    path = tmp_path / "r.json"
    result.to_json(path)
    back = loadcap.PayloadResult.from_json(path)
    assert back.holding == result.holding
    assert back.holding["ends"] == "held"


def test_bad_ends_setting_is_refused(seed_task):
    with pytest.raises(loadcap.InputError, match="ends must be one of held, free"):
        seed_task.with_settings(ends="hold")


def test_knee_of_a_duration_table():
    rows = [
        {"point": 0, "duration_s": 0.5, "payload_kg": 10.0, "status": "converged", "iterations": 3,
         "limited_by": "the motion"},
        {"point": 1, "duration_s": 0.8, "payload_kg": 20.0, "status": "converged", "iterations": 3,
         "limited_by": "the motion"},
        {"point": 2, "duration_s": 1.1, "payload_kg": 23.0, "status": "converged", "iterations": 3,
         "limited_by": "holding at the goal"},
        {"point": 3, "duration_s": 1.4, "payload_kg": 23.0, "status": "converged", "iterations": 3,
         "limited_by": "holding at the goal"},
    ]
    table = SweepTable("duration", ["duration_s"], rows=rows)
    assert table.knee() == (1.1, 23.0)
    assert "knee: 1.1 s" in table.summary() and "0.8 s does not" in table.summary()
    table.rows = rows[:2]
    assert np.isnan(table.knee()[0])
    assert "no swept duration" in table.summary()


#: Kinova Gen2 (j2s6s200) standing upright: every joint axis passes through the payload's
#: line of weight (the bug report's "2.5e13 kg at the start")
KINOVA_UPRIGHT_DEG = (0.0, 180.0, 180.0, 0.0, 180.0, 0.0)


@pytest.fixture(scope="module")
def kinova():
    robot = loadcap.load_robot("kinova", payload_frame="j2s6s200_end_effector")
    return robot, loadcap.BoxActuators.from_robot(robot), PinocchioDynamics(robot)


def _moment_arms(robot, q) -> np.ndarray:
    """Distance (m) of the payload's line of weight from each joint's axis, projected on
    the horizontal: ``|J_v^T g| / |g|`` of the payload frame (independent of the regressor)."""
    model, data = robot.model, robot.model.createData()
    cfg = robot.configuration(q)
    pin.computeJointJacobians(model, data, cfg)
    pin.updateFramePlacements(model, data)
    frame = model.getFrameId(robot.payload_frame)
    J = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    g0 = model.gravity.linear
    return np.abs(J.T @ g0) / np.linalg.norm(g0)


def test_upright_arm_holds_an_unbounded_payload_not_a_round_off_one(kinova):
    """The weight of a payload on every joint's axis loads no joint: unbounded, not the
    1e13 kg that the holding torque's round-off (1e-12 N m/kg) gave before."""
    robot, actuators, dynamics = kinova
    q = np.radians(KINOVA_UPRIGHT_DEG)
    assert _moment_arms(robot, q).max() < 1e-11  # on every axis, to round-off (arm 1.3 m)
    start = static_payload(dynamics, actuators, q, "start")
    assert start.holds_itself
    assert start.payload_kg == np.inf
    assert start.to_dict()["payload_kg"] is None
    assert start.describe() == "unbounded (no limit depends on the payload)"
    g, s = holding_coefficients(dynamics, actuators, q[None, :])
    assert not np.any(s)  # the LP's holding rows at this pose are free of the mass too
    # the answer of a motion from there is capped by the goal, never by the upright start
    goal_q = np.radians([90.0, 150.0, 60.0, 45.0, 150.0, 90.0])
    goal = static_payload(dynamics, actuators, goal_q, "goal")
    assert limited_by(goal.payload_kg, {"start": start, "goal": goal}, held=True) == (
        "holding at the goal"
    )


@pytest.mark.parametrize("tilt", [1e-3, 1e-6])
def test_nearly_upright_arm_keeps_its_real_static_payload(kinova, tilt):
    """A real moment arm, down to a micrometre, is not taken for round-off: the static
    payload of the tilted arm matches the J^T F closed form."""
    robot, actuators, dynamics = kinova
    q = np.radians(KINOVA_UPRIGHT_DEG)
    q[1] += tilt  # the shoulder leans the arm by ``tilt`` rad
    arm = _moment_arms(robot, q).max()
    assert tilt * 0.5 < arm < tilt * 2.0  # about tilt x the 1.1 m above the shoulder
    got = static_payload(dynamics, actuators, q, "pose")
    want = _jtf_static_payload(robot, actuators, q)
    assert np.isfinite(got.payload_kg)
    # w ~ 10 tilt N m/kg against its round-off ~1e-12: relative agreement ~1e-12 / (10 tilt)
    assert got.payload_kg == pytest.approx(want, rel=1e-9 / tilt)
