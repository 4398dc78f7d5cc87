"""The maximum-payload solver end to end: closed forms, the seed task, back-ends, failure.

References: the bang-bang closed form of a horizontal 1-DOF arm; grid refinement of the
seed task; a second LP back-end (HiGHS) on the same LPs; a task no payload can do.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT, URDF_DIR

import loadcap
from loadcap.capacity import payload_along
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.lp import solve_lp
from loadcap.trajectory import Trajectory, quintic
from loadcap.transcription import Boundary, Layout, TrustRegion, build_lp

SEED_TASK = ROOT / "robots" / "yang3dof.toml"

# horizontal 1-DOF arm (tests/urdf/horizontal1dof.urdf)
TAU_MAX = 10.0  # N m
J_ARM = 0.01 + 1.0 * 0.5**2  # kg m^2
L = 1.0  # m


def one_dof_task(distance: float, duration: float, **settings) -> loadcap.Task:
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    return loadcap.make_task(robot, [0.0], [distance], duration, **settings)


def bang_bang_payload(distance: float, duration: float) -> float:
    """Rest to rest through D in T under |tau| <= tau_max: J_total = tau_max T^2 / (4 D)."""
    return (TAU_MAX * duration**2 / (4 * distance) - J_ARM) / L**2


@pytest.mark.parametrize("distance,duration", [(1.0, 1.0), (0.5, 0.8)])
def test_one_dof_bang_bang_closed_form(distance, duration):
    expected = bang_bang_payload(distance, duration)
    result = loadcap.solve(one_dof_task(distance, duration), nodes=200)
    assert result.status == "converged", result.message
    # the discretised optimum approaches the continuous one from below, O(h)
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    assert result.payload_kg <= expected * (1 + 1e-6)
    # and the torque is bang-bang: on the limit almost everywhere
    use = np.abs(result.tau_check[:, 0]) / TAU_MAX
    assert np.mean(use > 0.999) > 0.9


def test_one_dof_error_shrinks_with_the_grid():
    expected = bang_bang_payload(1.0, 1.0)
    errors = [
        abs(loadcap.solve(one_dof_task(1.0, 1.0), nodes=k).payload_kg - expected) / expected
        for k in (25, 100)
    ]
    assert errors[1] < errors[0]


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(SEED_TASK)


@pytest.fixture(scope="module")
def seed_results(seed_task):
    return {
        (scheme, nodes): loadcap.solve(seed_task, scheme=scheme, nodes=nodes)
        for scheme, nodes in (("trapezoid", 100), ("trapezoid", 200), ("euler", 200))
    }


@pytest.mark.parametrize("key", [("trapezoid", 100), ("trapezoid", 200), ("euler", 200)])
def test_seed_task_converges_and_verifies(seed_results, key):
    result = seed_results[key]
    assert result.status == "converged", result.message
    v = result.verification
    assert v["passed"]
    assert v["correction_max"] <= v["tolerances"]["correction"]
    assert v["dense_use_max"] <= 1 + v["tolerances"]["dense"]
    assert v["node_use_max"] <= 1 + 1e-6
    # the two dynamics models agree on the final torques
    assert v["model_discrepancy"] < 1e-9
    # optimisation beats the starting quintic by far
    assert result.payload_kg > 1.5 * result.payload_before_kg > 0


def test_seed_task_independent_check_of_the_answer(seed_task, seed_results):
    """Re-derive the limit use from the returned trajectory with the hand model."""
    from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel

    result = seed_results[("trapezoid", 100)]
    model = RodriguesLagrangeModel.from_urdf(
        ROOT / "robots" / "yang3dof.urdf", payload_frame="tool"
    )
    tau = np.array(
        [
            model.inverse_dynamics(result.q[k], result.v[k], result.a[k], result.payload_kg)
            for k in range(len(result.t))
        ]
    )
    k1 = np.array([500.0, 1000.0, 400.0])
    k2 = k1 / np.array([3.0, 3.0, 4.0])
    use = (np.abs(tau) + k2 * np.abs(result.v)) / k1
    assert use.max() <= 1 + 1e-6
    assert use.max() >= 1 - 1e-6  # the payload is the largest: some limit is reached
    # boundary states
    np.testing.assert_allclose(result.q[0], np.radians([0, 30, 30]), atol=1e-12)
    np.testing.assert_allclose(result.q[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(result.v[[0, -1]], 0.0, atol=1e-9)


def test_seed_payload_settles_under_refinement(seed_task, seed_results):
    coarse = seed_results[("trapezoid", 200)].payload_kg
    fine = loadcap.solve(seed_task, nodes=400).payload_kg
    assert abs(fine - coarse) / fine < 0.01


def test_seed_soft_terminal_matches_hard(seed_task, seed_results):
    soft = loadcap.solve(seed_task, terminal="soft")
    hard = seed_results[("trapezoid", 100)]
    assert soft.status == "converged", soft.message
    assert soft.payload_kg == pytest.approx(hard.payload_kg, rel=0.01)
    # with W > 1 the goal is (nearly) reached
    assert np.max(np.abs(soft.q[-1] - seed_task.goal)) < 1e-3


def _seed_lp(seed_task):
    robot = seed_task.robot
    dyn = PinocchioDynamics(robot, seed_task.payload)
    guess = quintic(seed_task.start, seed_task.goal, seed_task.duration, 60)
    mass = payload_along(dyn, guess, seed_task.actuators).payload_kg
    lin = dyn.linearise(guess.q, guess.v, guess.a, mass)
    b = Boundary(
        seed_task.start,
        np.zeros(3),
        seed_task.goal,
        np.zeros(3),
        robot.limits.lower,
        robot.limits.upper,
    )
    span = 0.5236
    trust = TrustRegion(1.0, span, span / 0.65, span / 0.65**2, 22.5)
    return build_lp(Layout(60, 3), guess, mass, lin, seed_task.actuators, b, trust)


def test_clarabel_and_highs_agree_on_one_lp(seed_task):
    problem = _seed_lp(seed_task)
    clarabel = solve_lp(problem, "clarabel")
    highs = solve_lp(problem, "highs")
    assert clarabel.found and highs.found
    assert clarabel.objective == pytest.approx(highs.objective, rel=1e-6)


def test_clarabel_and_highs_agree_on_the_payload(seed_task, seed_results):
    highs = loadcap.solve(seed_task, lp_solver="highs")
    clarabel = seed_results[("trapezoid", 100)]
    assert highs.status == "converged", highs.message
    assert highs.payload_kg == pytest.approx(clarabel.payload_kg, rel=0.005)


def test_too_short_a_motion_is_infeasible(seed_task):
    result = loadcap.solve(seed_task, duration=0.2, max_iterations=40)
    assert result.status == "infeasible"
    assert "joint" in result.message
    assert result.payload_kg == 0.0
    assert not result.success


def test_user_trajectory_as_start(seed_task):
    guess = quintic(seed_task.start, seed_task.goal, seed_task.duration, 40)
    initial = Trajectory(guess.t, guess.q, guess.v, guess.a)
    result = loadcap.solve(seed_task, initial=initial, nodes=100)
    assert result.status == "converged"
    assert result.payload_before_kg == pytest.approx(
        loadcap.solve(seed_task, nodes=100, max_iterations=1).payload_before_kg, rel=0.02
    )


def test_iteration_limit_reports_best_iterate(seed_task):
    result = loadcap.solve(seed_task, max_iterations=3)
    assert result.status == "max_iterations"
    assert not result.success
    assert result.iterations == 3
    payloads = [h["payload_kg"] for h in result.history]
    assert result.payload_kg == pytest.approx(max(payloads))
    # the payload reported still meets every limit at the nodes
    assert result.verification["node_use_max"] <= 1 + 1e-6


def test_history_is_monotone_in_accepted_payload(seed_results):
    """Within each grid the loop accepts only gains (a finer grid is another problem: its
    first iterate is the coarse answer judged on its own check points)."""
    history = seed_results[("trapezoid", 100)].history
    grids = sorted({h["nodes"] for h in history})
    assert len(grids) >= 2  # the coarse grid and the requested one
    for nodes in grids:
        accepted = [h["payload_kg"] for h in history if h["accepted"] and h["nodes"] == nodes]
        assert all(b >= a - 1e-6 * a for a, b in zip(accepted, accepted[1:], strict=False))
        assert math.isfinite(accepted[-1])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_shipped_tasks_converge_from_the_default_start(name):
    """Held ends (the default): both tasks are capped by holding the payload still at an
    end, which the answer reaches exactly; classic ends: the motion caps them, at more than
    twice the starting trajectory's payload (~100-170 subproblems: behind the slow marker)."""
    task = loadcap.load_task(ROOT / "robots" / f"{name}.toml")
    result = loadcap.solve(task)
    assert result.status == "converged", result.message
    held = result.holding
    static = min(held["start"]["payload_kg"], held["goal"]["payload_kg"])
    assert held["limited_by"].startswith("holding")
    assert result.payload_kg == pytest.approx(static, rel=1e-6)
    assert result.verification["node_use_max"] <= 1 + 1e-6
    classic = loadcap.solve(task, ends="free")
    assert classic.status == "converged", classic.message
    assert classic.payload_kg > 2 * classic.payload_before_kg > 0
    assert classic.verification["node_use_max"] <= 1 + 1e-6
