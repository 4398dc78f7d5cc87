"""payload_along: the closed form against a brute-force search and scipy's linprog."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as so
from conftest import ROOT

import loadcap
from loadcap.capacity import carried_payload, payload_along, row_coefficients
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.trajectory import quintic


@pytest.fixture(scope="module")
def seed():
    return loadcap.load_task(ROOT / "robots" / "yang3dof.toml")


def max_use(task, traj, mass):
    tau = PinocchioDynamics(task.robot, task.payload).inverse_dynamics(traj.q, traj.v, traj.a, mass)
    return float(task.actuators.usage(tau, traj.v).max())


def test_closed_form_is_the_largest_feasible_mass(seed):
    traj = quintic(seed.start, seed.goal, seed.duration, 50)
    carried = payload_along(seed.robot, traj, seed.actuators)
    assert carried.feasible and carried.violation <= 1e-9
    m = carried.payload_kg
    assert 10 < m < 200
    # independent: bisection on the nonlinear limit use
    lo, hi = 0.0, 1000.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if max_use(seed, traj, mid) <= 1 else (lo, mid)
    assert m == pytest.approx(lo, rel=1e-9)
    assert max_use(seed, traj, m) == pytest.approx(1.0, abs=1e-9)
    assert max_use(seed, traj, 1.001 * m) > 1


def test_closed_form_matches_linprog(seed):
    traj = quintic(seed.start, seed.goal, seed.duration, 30)
    dyn = PinocchioDynamics(seed.robot, seed.payload)
    tau_robot, w = dyn.split(traj.q, traj.v, traj.a)
    g, s = row_coefficients(seed.actuators, tau_robot, w, traj.v)
    ref = so.linprog(
        [-1.0], A_ub=s.reshape(-1, 1), b_ub=1.0 - g.reshape(-1), bounds=[(0, None)], method="highs"
    )
    assert ref.status == 0
    assert carried_payload(g, s).payload_kg == pytest.approx(ref.x[0], rel=1e-9)


def test_lower_bound_rows_and_infeasibility():
    # rows: use = g + m s <= 1
    g = np.array([[[0.5, 1.2]]])  # (K=1, r=1, n=2)
    s = np.array([[[0.01, -0.01]]])
    c = carried_payload(g, s)
    # joint 1 caps at 50 kg, joint 2 needs >= 20 kg: feasible, answer 50
    assert c.payload_kg == pytest.approx(50.0) and c.lower_kg == pytest.approx(20.0) and c.feasible
    g2 = np.array([[[0.5, 1.8]]])  # joint 2 needs >= 80 kg > 50: no payload works
    c2 = carried_payload(g2, s)
    assert not c2.feasible and c2.violation == pytest.approx(0.3)
    g3 = np.array([[[1.1, 0.0]]])  # even zero payload exceeds joint 1's limit
    c3 = carried_payload(g3, s)
    assert not c3.feasible and c3.payload_kg == 0.0 and c3.binding == (0, 0, 0)
    # a row that does not depend on the mass and is violated
    c4 = carried_payload(np.array([[[1.5]]]), np.array([[[0.0]]]))
    assert not c4.feasible


def test_infeasible_trajectory(seed):
    fast = quintic(seed.start, seed.goal, 0.15, 30)
    carried = payload_along(seed.robot, fast, seed.actuators)
    assert not carried.feasible
    assert carried.max_use_without_payload > 1
