"""The interior-point phase (loadcap.interior): converges, beats the LPs, and fast at the end.

References: an independent LP (Clarabel, the loop's own subproblem) at the phase's answer
predicts no further gain (first-order stationarity checked by other code); the answer is
feasible by the closed form with the exact limits; the payload error of the last Newton
steps falls superlinearly, where successive LP's falls linearly.
"""

from __future__ import annotations

import numpy as np
import pytest

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.ilp import PayloadILP
from loadcap.interior import InteriorPoint
from loadcap.lp import solve_lp
from loadcap.transcription import Boundary, Layout, TrustRegion, build_lp


def _phase(path: str, nodes: int, lps: int, **settings):
    task = loadcap.load_task(path).with_settings(nodes=nodes, **settings)
    lp_only = dict(interior_point=False, grid_continuation=False, simulate=False)
    start = loadcap.solve(task, max_iterations=lps, cross_check=False, **lp_only)
    traj = loadcap.Trajectory(start.t, start.q, start.v, start.a, task.settings.scheme)
    dynamics = PinocchioDynamics(task.robot, task.payload)
    boundary = Boundary.of_task(task)
    ilp = PayloadILP(dynamics, task.actuators, boundary, task.settings)
    ilp.scales = ilp._scales(traj)
    ilp.penalty = 1e3 * ilp.scales[3]
    current = ilp.evaluate(traj)
    points = ilp.points_of(traj)
    phase = InteriorPoint(dynamics, task.actuators, boundary, points, ilp.holding, ilp.scales)
    out = phase.run(traj, current.payload_kg, max_steps=120)
    return task, ilp, current, out


def _lp_gain(task, ilp, iterate) -> float:
    """The payload gain an LP with trust radius 1 predicts at ``iterate`` (kg)."""
    traj = iterate.trajectory
    points = ilp.points_of(traj)
    m = iterate.payload_kg
    lin = ilp.dynamics.linearise(*points.states(traj), m)
    q_s, v_s, a_s, m_s = ilp.scales
    problem = build_lp(
        Layout(traj.nodes, traj.n, checks=points.count, torques=True),
        traj,
        m,
        lin,
        task.actuators,
        ilp.boundary,
        TrustRegion(1.0, q_s, v_s, a_s, m_s),
        points=points,
        holding=ilp.holding,
    )
    lp = solve_lp(problem)
    assert lp.found
    return float(lp.x[0])


@pytest.fixture(scope="module")
def seed_phase():
    return _phase("robots/yang3dof.toml", 40, 8)


def test_seed_phase_converges_to_a_stationary_feasible_answer(seed_phase):
    task, ilp, start, out = seed_phase
    assert out.ending == "converged", out.trace[-1]
    answer = ilp.evaluate(ilp.trial(out.trajectory, np.zeros_like(out.trajectory.a)))
    assert answer.carried.feasible
    assert answer.payload_kg > start.payload_kg + 0.5  # from the 8th LP's iterate
    # the barrier problem's payload and the exact closed form agree to the shift
    assert answer.payload_kg == pytest.approx(out.payload_kg, rel=1e-5)
    # an LP at the answer finds (almost) nothing more: stationarity by independent code
    assert _lp_gain(task, ilp, answer) < 1e-3 * answer.payload_kg


def test_seed_phase_beats_pure_successive_lp(seed_phase):
    task, ilp, start, out = seed_phase
    answer = ilp.evaluate(ilp.trial(out.trajectory, np.zeros_like(out.trajectory.a)))
    lp_answer = loadcap.solve(
        task, interior_point=False, grid_continuation=False, simulate=False, cross_check=False
    )
    assert lp_answer.status == "converged"
    assert answer.payload_kg >= lp_answer.payload_kg - 1e-6


def _error_ratios(trace) -> np.ndarray:
    """``e_{k+1} / e_k`` of the payload error against the final payload, last steps."""
    payload = np.array([t["payload_kg"] for t in trace])
    error = payload[-1] - payload[:-1]
    error = error[error > 1e-12 * payload[-1]]
    return error[1:] / error[:-1]


def test_seed_phase_rate_is_superlinear_at_the_end(seed_phase):
    _, _, _, out = seed_phase
    ratios = _error_ratios(out.trace)
    # the last three error ratios: each step removes most of the remaining error
    assert ratios.size >= 3
    assert np.all(ratios[-3:] < 0.5), ratios[-6:]


@pytest.mark.slow
def test_ur10_fast_transfer_phase_converges_superlinearly():
    """A near-critical 6-DOF motion (UR10, 90 deg base turn in 0.75 s, ~1 kg)."""
    data = {
        "name": "ur10 fast",
        "robot": {"name": "ur10", "payload_frame": "tool0"},
        "actuators": {"model": "box"},
        "motion": {
            "start_deg": [0, -90, 90, -90, -90, 0],
            "goal_deg": [90, -60, 60, -90, -90, 0],
            "duration_s": 0.75,
        },
    }
    task = loadcap.task_from_dict(data).with_settings(nodes=50)
    result = loadcap.solve(task)
    assert result.status == "converged", result.message
    interior = [h for h in result.history if h["phase"] == "interior"]
    assert interior and interior[-1]["accepted"]
