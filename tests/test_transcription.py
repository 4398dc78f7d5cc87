"""LP assembly without a solver: layout, scheme rows, linearised actuator rows against
finite differences of the nonlinear dynamics, bounds, and one LP against scipy's linprog."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as so
from conftest import ROOT

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.lp import solve_lp
from loadcap.trajectory import integrate, quintic
from loadcap.transcription import (
    Boundary,
    Layout,
    TrustRegion,
    actuator_rows,
    build_lp,
    scheme_rows,
)

K = 12


@pytest.fixture(scope="module")
def seed():
    task = loadcap.load_task(ROOT / "robots" / "yang3dof.toml")
    dyn = PinocchioDynamics(task.robot, loadcap.Payload.box([0.1, 0.2, 0.1], [0.02, 0.0, 0.05]))
    return task, dyn


def boundary_of(task):
    r = task.robot
    return Boundary(
        task.start,
        task.start_velocity,
        task.goal,
        task.goal_velocity,
        r.limits.lower,
        r.limits.upper,
    )


def trust_of(task, radius=0.5):
    span = float(np.max(np.abs(task.goal - task.start)))
    T = task.duration
    return TrustRegion(radius, span, span / T, span / T**2, 10.0)


def test_layout_pack_unpack_roundtrip():
    layout = Layout(5, 3, soft=True, restoration=True, damped=True)
    traj = quintic(np.zeros(3), np.ones(3), 1.0, 5)
    x = layout.pack(traj, 7.0)
    dm, dq, dv, da = layout.unpack_step(x)
    assert dm == 7.0
    np.testing.assert_array_equal(dq, traj.q)
    np.testing.assert_array_equal(dv, traj.v)
    np.testing.assert_array_equal(da, traj.a)
    sl = layout.slices()
    sizes = {k: s.stop - s.start for k, s in sl.items()}
    assert sizes == {"m": 1, "q": 15, "v": 15, "a": 15, "e": 6, "s": 15, "u": 15}
    assert layout.size == sum(sizes.values())
    assert layout.q(2, 1) == 1 + 2 * 3 + 1


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_scheme_rows_vanish_on_scheme_trajectories(scheme):
    rng = np.random.default_rng(1)
    n, h = 3, 0.05
    a = rng.normal(size=(K, n))
    if scheme == "euler":
        a[-1] = 0.0
    q, v = integrate(a, rng.normal(size=n), rng.normal(size=n), h, scheme)
    layout = Layout(K, n)
    E = scheme_rows(layout, h, scheme)
    traj = loadcap.Trajectory(np.arange(K) * h, q, v, a, scheme)
    x = layout.pack(traj, 0.0)
    assert np.abs(E @ x).max() < 1e-12
    x_bad = x.copy()
    x_bad[layout.a(3, 1)] += 1.0
    assert np.abs(E @ x_bad).max() > 1e-3


def use_of(task, dyn, q, v, a, m):
    """Nonlinear limit use of every row, (K, r, n), written independently of the LP code."""
    tau = dyn.inverse_dynamics(q, v, a, m)
    c_tau, c_v, rhs = task.actuators.inequalities()
    return (c_tau[None] * tau[:, None, :] + c_v[None] * v[:, None, :]) / rhs[None]


@pytest.mark.parametrize("block", ["q", "v", "a", "m", "all"])
def test_actuator_rows_match_finite_differences(seed, block):
    task, dyn = seed
    rng = np.random.default_rng(7)
    traj = quintic(task.start, task.goal, task.duration, K)
    traj.q += 0.05 * rng.normal(size=traj.q.shape)  # away from the symmetric guess
    m0 = 23.0
    lin = dyn.linearise(traj.q, traj.v, traj.a, m0)
    layout = Layout(K, 3)
    G, h, use0 = actuator_rows(layout, lin, traj.v, task.actuators)
    np.testing.assert_allclose(1.0 - h, use0.reshape(-1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(use0, use_of(task, dyn, traj.q, traj.v, traj.a, m0), atol=1e-12)

    d = np.zeros(layout.size)
    sl = layout.slices()
    keys = ["q", "v", "a", "m"] if block == "all" else [block]
    for key in keys:
        d[sl[key]] = rng.normal(size=sl[key].stop - sl[key].start)
    eps = 1e-6
    dm, dq, dv, da = layout.unpack_step(d)

    def use_at(s):
        return use_of(task, dyn, traj.q + s * dq, traj.v + s * dv, traj.a + s * da, m0 + s * dm)

    fd = (use_at(eps) - use_at(-eps)) / (2 * eps)
    predicted = (G @ d).reshape(fd.shape)
    scale = max(1.0, np.abs(fd).max())
    np.testing.assert_allclose(predicted, fd, rtol=0, atol=1e-6 * scale)


def test_build_lp_structure(seed):
    task, dyn = seed
    traj = quintic(task.start, task.goal, task.duration, K)
    m0 = 10.0
    lin = dyn.linearise(traj.q, traj.v, traj.a, m0)
    layout = Layout(K, 3)
    trust = trust_of(task, 0.5)
    problem = build_lp(layout, traj, m0, lin, task.actuators, boundary_of(task), trust)
    n = 3
    assert problem.P.nnz == 0 and problem.P.shape == (layout.size, layout.size)
    assert problem.q[0] == -1.0 and np.count_nonzero(problem.q) == 1
    # rows: 4 torque-speed rows per joint and node, and the ranges (upper, lower) at each
    # interval's middle control point; equalities: scheme + start + goal
    assert problem.G.shape == (K * 4 * n + 2 * (K - 1) * n, layout.size)
    assert problem.A.shape == (2 * n * (K - 1) + 4 * n, layout.size)
    # d = 0 is feasible: the guess meets the scheme, the boundary states and every limit
    assert np.abs(problem.b).max() < 1e-9
    assert np.all(problem.h >= -1e-12)
    assert np.all(problem.lb <= 0) and np.all(problem.ub >= 0)
    sl = layout.slices()
    a_half = 0.5 * trust.a_scale
    np.testing.assert_allclose(problem.ub[sl["a"]], a_half)
    # the payload moves within the trust region, and never below zero
    assert problem.lb[0] == -0.5 * max(m0, trust.m_scale)
    small = build_lp(layout, traj, 0.1, lin, task.actuators, boundary_of(task), trust)
    assert small.lb[0] == -0.1
    # joint ranges enter the q bounds: joint 2 may not go below 0 rad
    q_lb = problem.lb[sl["q"]].reshape(K, n)
    np.testing.assert_allclose(q_lb[:, 1], np.maximum(-traj.q[:, 1], -0.5 * trust.q_scale))


def test_soft_terminal_rows(seed):
    task, dyn = seed
    traj = quintic(task.start, task.goal, task.duration, K)
    traj.q[-1] += 0.01  # not at the goal
    lin = dyn.linearise(traj.q, traj.v, traj.a, 1.0)
    layout = Layout(K, 3, soft=True)
    w = (np.full(3, 100.0), np.full(3, 10.0))
    problem = build_lp(
        layout, traj, 1.0, lin, task.actuators, boundary_of(task), trust_of(task), weights=w
    )
    sl = layout.slices()
    np.testing.assert_allclose(problem.q[sl["e"]], [100, 100, 100, 10, 10, 10])
    # with d = 0 except e: the rows demand e >= |q_K - goal|
    d = np.zeros(layout.size)
    d[sl["e"]] = 0.0099
    assert np.any(problem.G @ d > problem.h + 1e-12)
    d[sl["e"]] = 0.0101
    assert np.all(problem.G[-4 * 3 :] @ d <= problem.h[-4 * 3 :] + 1e-12)


def test_lp_matches_scipy_linprog(seed):
    task, dyn = seed
    traj = quintic(task.start, task.goal, task.duration, K)
    lin = dyn.linearise(traj.q, traj.v, traj.a, 30.0)
    layout = Layout(K, 3)
    problem = build_lp(
        layout, traj, 30.0, lin, task.actuators, boundary_of(task), trust_of(task, 1.0)
    )
    ours = solve_lp(problem, "clarabel")
    ref = so.linprog(
        problem.q,
        A_ub=problem.G.toarray(),
        b_ub=problem.h,
        A_eq=problem.A.toarray(),
        b_eq=problem.b,
        bounds=list(zip(problem.lb, problem.ub, strict=True)),
        method="highs",
    )
    assert ours.found and ref.status == 0
    assert ours.objective == pytest.approx(ref.fun, rel=1e-6)


def test_restoration_lp_has_elastic_slacks(seed):
    task, dyn = seed
    traj = quintic(task.start, task.goal, 0.2, K)  # too fast: limits violated
    lin = dyn.linearise(traj.q, traj.v, traj.a, 0.0)
    layout = Layout(K, 3, restoration=True)
    problem = build_lp(
        layout,
        traj,
        0.0,
        lin,
        task.actuators,
        boundary_of(task),
        trust_of(task),
        fixed_payload=True,
    )
    sl = layout.slices()
    assert problem.lb[0] == problem.ub[0] == 0.0
    np.testing.assert_allclose(problem.q[sl["s"]], 1.0 / (K * 3))
    # d = 0 with slacks equal to the excess use is feasible
    _, _, use = actuator_rows(Layout(K, 3), lin, traj.v, task.actuators)
    excess = np.maximum(use.max(axis=1) - 1.0, 0.0)  # (K, n)
    assert excess.max() > 0.5
    d = np.zeros(layout.size)
    d[sl["s"]] = excess.reshape(-1)
    assert np.all(problem.G @ d <= problem.h + 1e-9)


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_midpoint_rows_match_finite_differences(seed, scheme):
    """Rows at the interval midpoints: the state there is the scheme's interpolation."""
    from loadcap.trajectory import check_points

    task, dyn = seed
    rng = np.random.default_rng(11)
    traj = quintic(task.start, task.goal, task.duration, K, scheme)
    points = check_points(K, task.duration, scheme, midpoints=True)
    assert points.count == 2 * K - 1
    # the midpoint states are those of the dense interpolation
    q_c, v_c, a_c = points.states(traj)
    dense = traj.dense(2)
    np.testing.assert_allclose(q_c[K:], dense.q[1::2], atol=1e-12)
    np.testing.assert_allclose(v_c[K:], dense.v[1::2], atol=1e-12)
    np.testing.assert_allclose(a_c[K:], dense.a[1::2], atol=1e-12)
    m0 = 15.0
    lin = dyn.linearise(q_c, v_c, a_c, m0)
    layout = Layout(K, 3, checks=points.count)
    G, _, _ = actuator_rows(layout, lin, v_c, task.actuators, points)
    d = rng.normal(size=layout.size)
    dm, dq, dv, da = layout.unpack_step(d)
    eps = 1e-6

    def use_at(s):
        moved = loadcap.Trajectory(
            traj.t, traj.q + s * dq, traj.v + s * dv, traj.a + s * da, scheme
        )
        return use_of(task, dyn, *points.states(moved), m0 + s * dm)

    fd = (use_at(eps) - use_at(-eps)) / (2 * eps)
    np.testing.assert_allclose(
        (G @ d).reshape(fd.shape), fd, atol=1e-6 * max(1.0, np.abs(fd).max())
    )


def test_actuator_rows_reuse_their_structure_safely(seed):
    """The rows' sparsity structure is built once per layout and check points and reused
    (only the values change between iterates): a second iterate's matrix is the one a
    fresh structure gives, even after a caller changed the first matrix in place."""
    from loadcap.trajectory import check_points

    task, dyn = seed
    traj = quintic(task.start, task.goal, task.duration, K, "trapezoid")
    points = check_points(K, task.duration, "trapezoid", midpoints=True)
    layout = Layout(K, 3, checks=points.count)
    states = points.states(traj)
    lin = dyn.linearise(*states, 5.0)
    first, _, _ = actuator_rows(layout, lin, states[1], task.actuators, points)
    first.data[:] = 0.0
    first.eliminate_zeros()  # changes indices and indptr in place
    moved = loadcap.Trajectory(traj.t, traj.q * 0.9, traj.v * 0.9, traj.a * 0.9, "trapezoid")
    states = points.states(moved)
    lin = dyn.linearise(*states, 7.0)
    reused, _, _ = actuator_rows(layout, lin, states[1], task.actuators, points)
    fresh_points = check_points(K, task.duration, "trapezoid", midpoints=True)  # a new key
    fresh, _, _ = actuator_rows(layout, lin, states[1], task.actuators, fresh_points)
    assert reused.nnz == fresh.nnz > 0
    assert abs(reused - fresh).max() == 0.0


def test_torque_columns_give_the_same_lp(seed):
    """Torques as columns tied by equality rows, or substituted: one LP, one optimum."""
    from loadcap.trajectory import check_points

    task, dyn = seed
    traj = quintic(task.start, task.goal, task.duration, K)
    points = check_points(K, task.duration, "trapezoid", midpoints=True)
    lin = dyn.linearise(*points.states(traj), 30.0)
    objectives = []
    for torques in (False, True):
        layout = Layout(K, 3, checks=points.count, torques=torques)
        problem = build_lp(
            layout,
            traj,
            30.0,
            lin,
            task.actuators,
            boundary_of(task),
            trust_of(task, 1.0),
            points=points,
        )
        if torques:
            # at most 4 nonzeros per actuator row: the torque and the rate's stencil
            assert problem.G.nnz <= 4 * problem.G.shape[0]
        outcome = solve_lp(problem, "clarabel")
        assert outcome.found
        objectives.append(outcome.objective)
    assert objectives[0] == pytest.approx(objectives[1], rel=1e-7)


def test_midpoint_range_rows_are_the_interpolated_ranges(seed):
    """The ranges at the midpoints: linear in the step, exact against the interpolation."""
    from loadcap.trajectory import check_points
    from loadcap.transcription import midpoint_range_rows

    task, _ = seed
    traj = quintic(task.start, task.goal, task.duration, K)
    points = check_points(K, task.duration, "trapezoid", midpoints=True)
    layout = Layout(K, 3, checks=points.count)
    G, h = midpoint_range_rows(layout, traj, points, boundary_of(task))
    assert G.shape == (2 * (K - 1) * 3, layout.size)  # every joint of the seed arm has a range
    rng = np.random.default_rng(5)
    lo, hi = task.robot.limits.lower, task.robot.limits.upper
    for _ in range(20):
        d = 0.3 * rng.normal(size=layout.size)
        _, dq, dv, da = layout.unpack_step(d)
        moved = loadcap.Trajectory(traj.t, traj.q + dq, traj.v + dv, traj.a + da)
        q_mid = points.states(moved)[0][K:]
        inside = bool(np.all(q_mid >= lo - 1e-12) and np.all(q_mid <= hi + 1e-12))
        assert inside == bool(np.all(G @ d <= h + 1e-12))


def test_torque_rows_match_finite_differences(seed):
    """The equality rows tying the torque columns to the state: dtau = D d + w dm."""
    from loadcap.trajectory import check_points
    from loadcap.transcription import torque_rows

    task, dyn = seed
    traj = quintic(task.start, task.goal, task.duration, K)
    points = check_points(K, task.duration, "trapezoid", midpoints=True)
    m0 = 12.0
    lin = dyn.linearise(*points.states(traj), m0)
    layout = Layout(K, 3, checks=points.count, torques=True)
    A = torque_rows(layout, lin, points)
    rng = np.random.default_rng(21)
    d = rng.normal(size=layout.size)
    sl = layout.slices()
    dm, dq, dv, da = layout.unpack_step(d)
    eps = 1e-6

    def tau_at(s):
        moved = loadcap.Trajectory(traj.t, traj.q + s * dq, traj.v + s * dv, traj.a + s * da)
        return dyn.inverse_dynamics(*points.states(moved), m0 + s * dm)

    fd = ((tau_at(eps) - tau_at(-eps)) / (2 * eps)).reshape(-1)
    # A d = dtau - (D d + w dm): with dtau set to the finite difference the rows vanish
    d[sl["tau"]] = fd
    scale = max(1.0, np.abs(fd).max())
    assert np.abs(A @ d).max() < 1e-6 * scale
    d[sl["tau"]] = 0.0
    assert np.abs(A @ d).max() > 1e-3 * scale


def test_exact_rhs_keeps_the_linear_rows_excess():
    """A UR5 trajectory over its speed limits at the control points: the LP's rows clip
    the excess at 0 (d = 0 feasible); with exact_rhs they keep 1 - use, negative there."""
    from loadcap.capacity import control_speed_use
    from loadcap.transcription import speed_control_rows

    task = loadcap.load_task(ROOT / "robots" / "ur5.toml")
    traj = quintic(task.start, task.goal, 0.05 * task.duration, K, "trapezoid")  # too fast
    _, h_clipped = speed_control_rows(Layout(K, 6), traj, task.actuators)
    _, h_exact = speed_control_rows(Layout(K, 6, exact_rhs=True), traj, task.actuators)
    assert h_exact.min() < -0.5  # well over the limit somewhere
    np.testing.assert_array_equal(h_clipped, np.maximum(h_exact, 0.0))
    # the exact rows are 1 - use at the control points (capacity's own computation)
    use = control_speed_use(traj, task.actuators)
    use = use[np.isfinite(use)]
    np.testing.assert_allclose(np.sort(h_exact), np.sort(1.0 - use), atol=1e-12)
