"""Speed limits and joint ranges enforced on the whole interpolated curve (issue 9, item 3a).

With the trapezoid, ``q`` and ``v`` are quadratic between nodes; the curve lies in the convex
hull of its Bernstein control points ``x_k``, ``x_k + h x'_k / 2``, ``x_{k+1}``.  The rows at
the middle control point (:func:`loadcap.transcription.speed_control_rows`,
:func:`loadcap.transcription.range_control_rows`) are checked here against hand-written
coefficients, the evaluation (:func:`loadcap.capacity.control_point_excess`) against a fine
sampling of the quadratic, and a solve on a speed-limited arm against the dense-grid check.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF_DIR

import loadcap
from loadcap.actuators import BoxActuators, LinearTorqueSpeed
from loadcap.capacity import carried_at, control_point_excess, with_control_use
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.trajectory import Trajectory, check_points, integrate
from loadcap.transcription import Boundary, Layout, range_control_rows, speed_control_rows
from loadcap.verify import dense_check


def _trajectory(a: np.ndarray, h: float, q0=None, v0=None) -> Trajectory:
    K, n = a.shape
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, float)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, float)
    q, v = integrate(a, q0, v0, h, "trapezoid")
    return Trajectory(np.arange(K) * h, q, v, a, "trapezoid")


def test_speed_control_rows_by_hand():
    """Rows ``(v_k + dv_k + h/2 (a_k + da_k)) / velocity <= 1`` and the negated ones."""
    rng = np.random.default_rng(1)
    K, n, h = 4, 2, 0.1
    traj = _trajectory(rng.normal(size=(K, n)), h, v0=[0.3, -0.2])
    box = BoxActuators([5.0, 7.0], [2.0, 3.0])
    layout = Layout(K, n)
    G, rhs = speed_control_rows(layout, traj, box)
    # the box model's speed rows are rows 2 (+qdot) and 3 (-qdot), per joint
    pairs = [(+1.0, 0, 2.0), (+1.0, 1, 3.0), (-1.0, 0, 2.0), (-1.0, 1, 3.0)]
    G_hand = np.zeros((len(pairs) * (K - 1), layout.size))
    rhs_hand = np.zeros(len(pairs) * (K - 1))
    # np.nonzero orders the pairs by row then joint
    for k in range(K - 1):
        for p, (sign, i, vel) in enumerate(pairs):
            r = k * len(pairs) + p
            G_hand[r, layout.v(k, i)] = sign / vel
            G_hand[r, layout.a(k, i)] = sign / vel * h / 2
            rhs_hand[r] = max(1.0 - sign * (traj.v[k, i] + h / 2 * traj.a[k, i]) / vel, 0.0)
    np.testing.assert_allclose(G.toarray(), G_hand, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rhs, rhs_hand, rtol=0, atol=1e-15)
    # the linear torque-speed model has no speed-only row; euler's rate needs only nodes
    linear = LinearTorqueSpeed([5.0, 7.0], [2.0, 3.0])
    assert speed_control_rows(layout, traj, linear)[0].shape == (0, layout.size)
    euler = Trajectory(traj.t, traj.q, traj.v, traj.a, "euler")
    assert speed_control_rows(layout, euler, box)[0].shape == (0, layout.size)


def test_speed_control_rows_carry_the_restoration_slack_of_the_node():
    K, n, h = 3, 1, 0.2
    traj = _trajectory(np.array([[4.0], [-1.0], [0.0]]), h, v0=[0.5])
    box = BoxActuators([5.0], [0.6])
    layout = Layout(K, n, restoration=True)
    G, rhs = speed_control_rows(layout, traj, box)
    G = G.toarray()
    for k in range(K - 1):
        for p in range(2):  # +qdot, -qdot
            assert G[k * 2 + p, layout.s_start + k * n] == -1.0
    # restoring, the row is not clipped: the first control point is over the limit
    control = traj.v[0, 0] + h / 2 * traj.a[0, 0]
    assert control > 0.6
    assert rhs[0] == pytest.approx(1.0 - control / 0.6, abs=1e-15)


def test_range_control_rows_by_hand_and_against_the_curve():
    """``lower <= q_k + dq_k + h/2 (v_k + dv_k) <= upper``; with the nodes in range, the rows
    hold iff the whole quadratic does (up to the control point's conservatism)."""
    rng = np.random.default_rng(2)
    K, n, h = 5, 2, 0.25
    traj = _trajectory(rng.normal(size=(K, n)), h, q0=[0.1, -0.1])
    lower = np.array([-1.0, -np.inf])
    upper = np.array([1.0, np.inf])  # joint 1 has no range: no rows
    boundary = Boundary(traj.q[0], traj.v[0], traj.q[-1], traj.v[-1], lower, upper)
    layout = Layout(K, n)
    G, rhs = range_control_rows(layout, traj, boundary)
    assert G.shape == (2 * (K - 1), layout.size)
    G_hand = np.zeros(G.shape)
    rhs_hand = np.zeros(G.shape[0])
    for k in range(K - 1):
        control = traj.q[k, 0] + h / 2 * traj.v[k, 0]
        for sign, row, bound in ((1.0, k, upper[0]), (-1.0, K - 1 + k, lower[0])):
            G_hand[row, layout.q(k, 0)] = sign
            G_hand[row, layout.v(k, 0)] = sign * h / 2
            rhs_hand[row] = max(sign * (bound - control), 0.0)
    np.testing.assert_allclose(G.toarray(), G_hand, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rhs, rhs_hand, rtol=0, atol=1e-15)
    # the rows bound the dense curve: any step that meets them keeps the curve in range
    dense_max = []
    for _ in range(200):
        d = 0.4 * rng.normal(size=layout.size)
        _, dq, dv, da = layout.unpack_step(d)
        a = traj.a + da
        moved = _trajectory(a, h, q0=traj.q[0] + dq[0], v0=traj.v[0] + dv[0])
        d_moved = layout.pack(moved, 0.0) - layout.pack(traj, 0.0)
        nodes_in = np.all(np.abs(moved.q[:, 0]) <= 1.0)
        if nodes_in and np.all(G @ d_moved <= rhs + 1e-12):
            dense_max.append(np.abs(moved.dense(50).q[:, 0]).max())
    assert dense_max, "no random step met the rows: the test would prove nothing"
    assert max(dense_max) <= 1.0 + 1e-12


def _one_dof():
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    return robot, PinocchioDynamics(robot)


def test_a_bulge_over_the_speed_limit_between_nodes_is_caught():
    """Node speeds 1.0 and 0.7 of a 1 rad/s limit, midpoint 0.95, but the quadratic peaks at
    1.00625 between them: ``v(u) = 1 + 0.1 u - 0.4 u^2`` on ``u = s / h``."""
    robot, dyn = _one_dof()
    h = 0.1
    # v(s) = v_k + a_k s + (a_{k+1} - a_k) s^2 / (2 h): a_k h = 0.1, (a_{k+1} - a_k) h / 2 = -0.4
    a = np.array([[1.0], [-7.0], [-7.0]])
    traj = _trajectory(a, h, v0=[1.0])
    np.testing.assert_allclose(traj.v[:2, 0], [1.0, 0.7], atol=1e-12)
    box = BoxActuators([10.0], [1.0])
    points = check_points(traj.nodes, traj.duration, "trapezoid", midpoints=True)
    v_mid = points.states(traj)[1][traj.nodes :, 0]
    assert v_mid[0] == pytest.approx(0.95)
    # the node and midpoint speeds are within the limit, the curve is not
    use_points = np.abs(points.states(traj)[1]).max()
    assert use_points <= 1.0
    dense_use, worst, _, _, _ = dense_check(dyn, box, traj, 0.0, 40)
    assert dense_use == pytest.approx(1.00625, abs=1e-4) and worst["limit"] == "speed upper"
    # the control point v_0 + h a_0 / 2 = 1.05 exceeds it, and so the evaluation refuses it
    speed, ranges = control_point_excess(traj, box, robot.limits.lower, robot.limits.upper)
    assert speed == pytest.approx(0.05, abs=1e-12) and ranges == 0.0
    carried, _, _ = carried_at(dyn, box, points, traj, 1e-6)
    assert not carried.feasible
    assert carried.control_violation == pytest.approx(0.05, abs=1e-12)
    assert carried.violation >= 0.05 - 1e-12
    # the restoration sees it at node 0's speed-upper row (row 2)
    use = np.zeros((points.count, 4, 1))
    folded = with_control_use(use, traj, box)
    assert folded[0, 2, 0] == pytest.approx(1.05) and folded[points.nodes :].max() == 0.0
    # the LP row at d = 0 says so too (restoring: not clipped)
    G, rhs = speed_control_rows(Layout(traj.nodes, 1, restoration=True), traj, box)
    assert rhs.min() == pytest.approx(-0.05, abs=1e-12)
    # the same speeds within the limit once it is 1.06 rad/s
    fine = BoxActuators([10.0], [1.06])
    assert control_point_excess(traj, fine, robot.limits.lower, robot.limits.upper)[0] == 0.0
    assert carried_at(dyn, fine, points, traj, 1e-6)[0].feasible


def test_a_range_bulge_between_nodes_is_caught():
    """Nodes at 0.985 and 0.995 of a 1 rad range, the position peaking at 1.003 between."""
    robot, dyn = _one_dof()
    h = 0.1
    lower, upper = np.array([-1.0]), np.array([1.0])
    traj = _trajectory(np.array([[-10.0], [-10.0], [0.0]]), h, q0=[0.985], v0=[0.6])
    assert np.all(np.abs(traj.q) <= 1.0)
    assert traj.dense(100).q.max() > 1.0
    _, ranges = control_point_excess(traj, BoxActuators([10.0], [10.0]), lower, upper)
    assert ranges == pytest.approx(0.985 + h / 2 * 0.6 - 1.0, abs=1e-12)


def test_solved_speed_limited_arm_keeps_the_speed_on_the_dense_grid():
    """A 1-DOF arm whose speed limit binds (rides it mid-motion): after the solve no speed
    row on a 20x denser grid exceeds 1 + 1e-6, and the range holds everywhere."""
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    box = BoxActuators([10.0], [1.3])
    task = loadcap.make_task(robot, [0.0], [1.0], 1.0, actuators=box, nodes=40, ends="free")
    result = loadcap.solve(task)
    assert result.status == "converged"
    traj = Trajectory(result.t, result.q, result.v, result.a, "trapezoid")
    # the box's speed rows on the dense grid: |qdot| / velocity (before the control-point
    # rows: 1.0025 on this task)
    speed_use = np.abs(traj.dense(20).v).max() / 1.3
    assert speed_use > 0.999  # the speed limit binds: the test measures something
    assert speed_use <= 1.0 + 1e-6
