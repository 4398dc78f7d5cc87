"""Per-interval shooting defects (issue 9, item 3b): :func:`loadcap.verify.shooting_defects`.

The reference motion follows the nonlinear dynamics exactly: a torque known as a function of
time (the computed torque of a smooth motion, so the arm stays near it) integrated by scipy's
DOP853 at tight tolerances, independent of the RK4 under test, and sampled at the nodes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SEED_URDF
from scipy.integrate import solve_ivp

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.settings import SolverSettings
from loadcap.trajectory import Trajectory
from loadcap.verify import Verification, shooting_defects, verify

T = 0.8  # s
PAYLOAD = 5.0  # kg


@pytest.fixture(scope="module")
def exact():
    """``nodes -> (trajectory, torques)`` of a motion that solves the dynamics exactly."""
    robot = loadcap.load_robot(SEED_URDF, "tool")
    dyn = PinocchioDynamics(robot)
    q0 = np.radians([0.0, 30.0, 30.0])
    amp = np.radians([40.0, -30.0, -30.0])

    def desired(t):
        c = np.pi / T
        return (
            q0 + amp * (1 - np.cos(c * t)) / 2,
            amp * c * np.sin(c * t) / 2,
            amp * c**2 * np.cos(c * t) / 2,
        )

    def torque(t):
        return dyn.inverse_dynamics(*desired(t), PAYLOAD)

    def rhs(t, y):
        return np.concatenate([y[3:], dyn.forward_dynamics(y[:3], y[3:], torque(t), PAYLOAD)])

    sol = solve_ivp(
        rhs,
        (0.0, T),
        np.concatenate(desired(0.0)[:2]),
        "DOP853",
        rtol=1e-12,
        atol=1e-13,
        dense_output=True,
    )
    assert sol.success

    def sample(nodes: int, scheme: str = "trapezoid"):
        t = np.linspace(0.0, T, nodes)
        y = sol.sol(t).T
        q, v = y[:, :3], y[:, 3:]
        tau = np.array([torque(tk) for tk in t])
        a = np.array([dyn.forward_dynamics(q[k], v[k], tau[k], PAYLOAD) for k in range(nodes)])
        return Trajectory(t, q, v, a, scheme), tau

    return dyn, sample


def _order(coarse: float, fine: float) -> float:
    return float(np.log2(coarse / fine))


@pytest.mark.parametrize("scheme,orders", [("trapezoid", (4.0, 3.0)), ("euler", (3.0, 2.0))])
def test_defects_of_an_exact_motion_vanish_at_the_scheme_order(exact, scheme, orders):
    """Doubling the intervals divides the per-interval defects by 2^order (within 0.35).

    The nodes are exact samples, so only the torque's interpolation errs: linear
    (trapezoid) ``O(h^2)`` in the acceleration, hence ``h^3`` in the rate and ``h^4`` in the
    position; held (euler) one order less."""
    dyn, sample = exact
    out = {}
    for nodes in (21, 41, 81):
        traj, tau = sample(nodes, scheme)
        out[nodes] = shooting_defects(dyn, traj, tau, PAYLOAD, substeps=4)
        assert out[nodes]["success"]
    for key, order in zip(("position_defect_max", "velocity_defect_max"), orders, strict=True):
        p1 = _order(out[21][key], out[41][key])
        p2 = _order(out[41][key], out[81][key])
        assert abs(p1 - order) < 0.35 and abs(p2 - order) < 0.35, (key, p1, p2)
    # and small: the 81-node trapezoid's defects are below 1e-5 of the motion
    if scheme == "trapezoid":
        assert out[81]["position_defect_max"] < 1e-5
        assert out[81]["velocity_defect_max"] < 1e-5


def test_a_perturbed_node_shows_its_defect(exact):
    """A rate error delta at node j of joint i: the interval into j misses it by delta, the
    interval out of j drifts by h delta in position."""
    dyn, sample = exact
    nodes, j, i, delta = 41, 17, 1, 0.05
    traj, tau = sample(nodes)
    base = shooting_defects(dyn, traj, tau, PAYLOAD)
    bad = traj.copy()
    bad.v[j, i] += delta
    out = shooting_defects(dyn, bad, tau, PAYLOAD)
    assert base["velocity_defect"][i] < 0.01 * delta  # the unperturbed defect is small
    assert out["velocity_defect"][i] == pytest.approx(delta, rel=0.05)
    assert out["velocity_worst"]["joint"] == dyn.robot.joint_names[i]
    assert out["velocity_worst"]["interval"] in (j - 1, j)
    assert out["velocity_defect_max"] == pytest.approx(
        max(out["velocity_defect"]) / out["velocity_scale"]
    )
    assert out["position_defect"][i] == pytest.approx(traj.step * delta, rel=0.1)
    assert out["position_worst"] == {
        "interval": j,
        "t_s": pytest.approx(traj.t[j]),
        "joint": dyn.robot.joint_names[i],
    }
    # relative to the motion: the largest joint travel and the largest rate
    travel = np.max(bad.q.max(axis=0) - bad.q.min(axis=0))
    assert out["position_scale"] == pytest.approx(travel)
    assert out["velocity_scale"] == pytest.approx(np.abs(bad.v).max())


def test_cost_is_four_substeps_aba_calls_per_interval(exact, monkeypatch):
    dyn, sample = exact
    traj, tau = sample(31)
    calls = []
    original = PinocchioDynamics.forward_dynamics

    def counting(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PinocchioDynamics, "forward_dynamics", counting)
    shooting_defects(dyn, traj, tau, PAYLOAD, substeps=3)
    assert len(calls) == 4 * 3 * 30


def test_a_diverging_interval_is_reported_not_raised(exact):
    dyn, sample = exact
    traj, tau = sample(11)
    out = shooting_defects(dyn, traj, np.full_like(tau, 1e200), PAYLOAD)
    assert out["success"] is False and out["message"].startswith("integration failed")


def test_verification_keeps_the_defects_through_json(exact):
    dyn, sample = exact
    traj, tau = sample(21)
    actuators = loadcap.BoxActuators([1e4] * 3, [100.0] * 3)
    check, _ = verify(dyn, actuators, traj, PAYLOAD, tau, SolverSettings())
    sim = check.simulation
    assert sim["method"] == "shooting" and sim["success"]
    data = json.loads(json.dumps(check.to_dict()))
    again = Verification.from_dict(data)
    assert again.simulation["position_defect_max"] == pytest.approx(sim["position_defect_max"])
    assert again.simulation["velocity_worst"] == sim["velocity_worst"]
    assert again.to_dict() == data


def test_summary_prints_the_defects():
    from conftest import URDF_DIR

    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    result = loadcap.solve(loadcap.make_task(robot, [0.0], [1.0], 1.0), nodes=20)
    text = result.summary()
    sim = result.verification["simulation"]
    assert "shooting defects" in text
    assert f"position {sim['position_defect_max']:.2e} of the motion's travel" in text
    assert "terminal error" not in text
