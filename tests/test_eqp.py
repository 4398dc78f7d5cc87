"""The second-order step (loadcap.eqp): assembly, the KKT solution, the model's order.

References: the EQP system against build_lp's rows; the KKT conditions checked on the
returned step; the quadratic model of the Lagrangian against the nonlinear inverse dynamics
along the step (its error must fall as the cube of the step, the linear model's as the
square), on the seed arm and a UR5.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.dynamics.second_order import stencil_matrix
from loadcap.eqp import (
    ActiveSet,
    at_limit,
    build_eqp,
    find_active,
    lagrangian_hessian_columns,
    solve_eqp,
    torque_multipliers,
)
from loadcap.ilp import PayloadILP
from loadcap.lp import solve_lp
from loadcap.transcription import Boundary, Layout, TrustRegion, build_lp


def _setup(path: str, nodes: int, iterations: int, ends: str = "held"):
    task = loadcap.load_task(path).with_settings(nodes=nodes, ends=ends)
    result = loadcap.solve(
        task, max_iterations=iterations, simulate=False, cross_check=False, second_order=False
    )
    traj = loadcap.Trajectory(result.t, result.q, result.v, result.a, task.settings.scheme)
    dynamics = PinocchioDynamics(task.robot, task.payload)
    boundary = Boundary.of_task(task)
    ilp = PayloadILP(dynamics, task.actuators, boundary, task.settings)
    ilp.penalty = 1e4
    current = ilp.evaluate(traj)
    points = ilp.points_of(traj)
    lin = dynamics.linearise(*points.states(traj), current.payload_kg)
    return task, traj, dynamics, boundary, ilp, current, points, lin


@pytest.fixture(scope="module")
def seed_state():
    return _setup("robots/yang3dof.toml", 25, 8)


def test_eqp_system_has_the_lp_rows_without_the_trust_box(seed_state):
    task, traj, dyn, boundary, ilp, current, points, lin = seed_state
    m0 = current.payload_kg
    system, layout = build_eqp(traj, m0, lin, task.actuators, boundary, points, ilp.holding)
    reference = build_lp(
        Layout(traj.nodes, traj.n, checks=points.count),
        traj,
        m0,
        lin,
        task.actuators,
        boundary,
        TrustRegion(0.3, 1.0, 1.0, 1.0, 1.0),
        points=points,
        holding=ilp.holding,
    )
    assert (system.G != reference.G).nnz == 0
    np.testing.assert_array_equal(system.h, reference.h)
    assert (system.A != reference.A).nnz == 0
    # bounds: only m >= 0 and the joint ranges remain
    sl = layout.slices()
    assert system.lb[0] == pytest.approx(-m0)
    assert np.all(system.ub[sl["v"]] >= 1e8) and np.all(system.lb[sl["a"]] <= -1e8)
    q_hi = np.tile(boundary.upper, traj.nodes) - traj.q.reshape(-1)
    finite = np.isfinite(q_hi)
    np.testing.assert_allclose(system.ub[sl["q"]][finite], np.maximum(q_hi[finite], 0.0))


def test_kkt_step_satisfies_its_conditions(seed_state):
    task, traj, dyn, boundary, ilp, current, points, lin = seed_state
    m0 = current.payload_kg
    system, layout = build_eqp(traj, m0, lin, task.actuators, boundary, points, ilp.holding)
    T = traj.duration
    q_scale = float(np.max(np.abs(boundary.goal - boundary.start)))
    ilp.scales = (q_scale, q_scale / T, q_scale / T**2, 22.5)
    lp_problem = build_lp(
        Layout(traj.nodes, traj.n, checks=points.count, torques=True),
        traj,
        m0,
        lin,
        task.actuators,
        boundary,
        TrustRegion(1.0, q_scale, q_scale / T, q_scale / T**2, 22.5),
        points=points,
        holding=ilp.holding,
    )
    lp = solve_lp(lp_problem)
    assert lp.found and lp.z is not None
    active = find_active(system, lp.x).union(at_limit(system))
    c_tau, _, rhs = task.actuators.inequalities()
    ct = c_tau / rhs
    n_act = points.count * ct.size
    mine = active.rows[active.rows < n_act]
    lam = torque_multipliers(lp.z[:n_act][mine], mine, n_act, ct, points.count)
    H = lagrangian_hessian_columns(dyn, layout, points, points.states(traj), lam, m0)
    reg = np.full(system.q.size, 1e-6)
    step = solve_eqp(system, active, H, reg)
    assert step is not None
    d, kept = step.d, step.active
    # primal: the equalities and the kept rows on their limits
    np.testing.assert_allclose(system.A @ d, system.b, atol=1e-8)
    np.testing.assert_allclose(system.G[kept.rows] @ d, system.h[kept.rows], atol=1e-8)
    # dual: non-negative multipliers, and the fraction keeps every other row
    assert np.all(step.z_rows >= -1e-9 * max(1.0, np.abs(step.z_rows).max()))
    assert 0.0 <= step.fraction <= 1.0
    others = np.setdiff1d(np.arange(system.G.shape[0]), kept.rows)
    assert np.all(system.G[others] @ (step.fraction * d) <= np.maximum(system.h[others], 0) + 1e-8)
    assert step.predicted == pytest.approx(d[0])


def test_torque_multipliers_weight_rows_by_their_torque_coefficient():
    ct = np.array([[1.0, 0.5], [-1.0, -0.5]])  # (R=2, n=2)
    C = 3
    rows = np.array([0, 3, 7])  # (c, r, i) = (0, 0, 0), (0, 1, 1), (1, 1, 1)
    z = np.array([2.0, 4.0, 1.0])
    lam = torque_multipliers(z, rows, C * ct.size, ct, C)
    expected = np.zeros((C, 2))
    expected[0, 0] = 2.0 * 1.0
    expected[0, 1] = 4.0 * -0.5
    expected[1, 1] = 1.0 * -0.5
    np.testing.assert_allclose(lam, expected)


@pytest.mark.parametrize(
    "path, nodes", [("robots/yang3dof.toml", 15), ("robots/ur5.toml", 12)], ids=["seed", "ur5"]
)
def test_second_order_model_error_falls_as_the_cube_of_the_step(path, nodes):
    """Along a step d, lam . tau(x + t d) against its linear and quadratic models: the
    linear model's error is O(t^2), the quadratic (the EQP's Hessian, coupling included)
    O(t^3)."""
    task, traj, dyn, boundary, ilp, current, points, lin = _setup(path, nodes, 3, ends="free")
    rng = np.random.default_rng(7)
    m0 = current.payload_kg
    layout = Layout(traj.nodes, traj.n, checks=points.count)
    states = points.states(traj)
    lam = rng.normal(size=(points.count, traj.n))
    H = lagrangian_hessian_columns(dyn, layout, points, states, lam, m0)
    S = stencil_matrix(layout, points)
    x0 = layout.pack(traj, m0)
    direction = rng.normal(size=layout.size)
    direction[0] = 0.5

    def lagrangian(x):
        z = S @ x
        q, v, a = (z.reshape(points.count, 3, traj.n)[:, k] for k in range(3))
        return float(np.sum(lam * dyn.inverse_dynamics(q, v, a, x[0])))

    f0 = lagrangian(x0)
    grad = S.T @ np.concatenate(
        [
            np.einsum("ci,cij->cj", lam, lin.dtau_dq)[:, None, :],
            np.einsum("ci,cij->cj", lam, lin.dtau_dv)[:, None, :],
            np.einsum("ci,cij->cj", lam, lin.dtau_da)[:, None, :],
        ],
        axis=1,
    ).reshape(-1)
    grad[0] += float(np.sum(lam * lin.w))
    assert sp.issparse(H)
    errors = []
    for t in (1e-1, 5e-2, 2.5e-2):
        d = t * direction * np.concatenate([[1.0], np.full(layout.size - 1, 0.05)])
        actual = lagrangian(x0 + d)
        first = f0 + grad @ d
        second = first + 0.5 * d @ (H @ d)
        errors.append((abs(actual - first), abs(actual - second)))
    first_ratio = errors[0][0] / errors[2][0]
    second_ratio = errors[0][1] / errors[2][1]
    assert first_ratio == pytest.approx(16.0, rel=0.25)  # t halved twice: 2^4 for O(t^2)
    assert second_ratio > 40.0  # O(t^3): 64 (to rounding and fourth-order terms)
    assert errors[2][1] < 0.05 * errors[2][0]


def test_active_set_union_keeps_bounds_disjoint():
    a = ActiveSet(np.array([1, 4]), np.array([2]), np.array([3]))
    b = ActiveSet(np.array([4, 6]), np.array([3]), np.array([5]))
    u = a.union(b)
    np.testing.assert_array_equal(u.rows, [1, 4, 6])
    np.testing.assert_array_equal(u.upper, [2, 3])
    np.testing.assert_array_equal(u.lower, [5])
    assert u.size() == 6


def test_second_order_phase_runs_and_every_accepted_step_gains():
    """With the experimental phase on, the seed task still converges, verified, and each
    accepted second-order step raised the payload."""
    task = loadcap.load_task("robots/yang3dof.toml")
    result = loadcap.solve(task, nodes=30, second_order=True)
    assert result.status == "converged"
    steps = [h for h in result.history if h["phase"] == "second-order"]
    assert steps, "the phase took no step"
    for h in steps:
        if h["accepted"]:
            assert h["actual"] > 0
