"""Trajectories: the quintic guess, the schemes, and the interpolation between nodes."""

from __future__ import annotations

import numpy as np
import pytest

from loadcap.trajectory import Trajectory, integrate, project_to_goal, quintic, resample


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_quintic_meets_scheme_and_goal_exactly(scheme):
    start, goal = np.array([0.0, 0.5, -1.0]), np.array([1.0, 0.0, 0.5])
    traj = quintic(start, goal, 0.8, 40, scheme)
    assert traj.residual() < 1e-12
    np.testing.assert_allclose(traj.q[0], start, atol=1e-15)
    np.testing.assert_allclose(traj.q[-1], goal, atol=1e-12)
    np.testing.assert_allclose(traj.v[[0, -1]], 0.0, atol=1e-12)
    # close to the continuous quintic (10 s^3 - 15 s^4 + 6 s^5) at the nodes
    s = traj.t / 0.8
    exact = start + (goal - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    # O(h^2) for the trapezoid, O(h) for explicit Euler (span 1.5 rad, 40 nodes)
    assert np.abs(traj.q - exact).max() < (0.01 if scheme == "trapezoid" else 0.1)


def test_integrate_against_a_loop():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(7, 2))
    q0, v0, h = rng.normal(size=2), rng.normal(size=2), 0.1
    q, v = integrate(a, q0, v0, h, "trapezoid")
    qq, vv = [q0], [v0]
    for k in range(6):
        vv.append(vv[-1] + h / 2 * (a[k] + a[k + 1]))
        qq.append(qq[-1] + h / 2 * (vv[-2] + vv[-1]))
    np.testing.assert_allclose(q, qq, atol=1e-14)
    np.testing.assert_allclose(v, vv, atol=1e-14)
    q, v = integrate(a, q0, v0, h, "euler")
    np.testing.assert_allclose(v[3], v0 + h * a[:3].sum(axis=0), atol=1e-14)


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_dense_passes_through_the_nodes(scheme):
    traj = quintic(np.zeros(2), np.ones(2), 1.0, 11, scheme)
    dense = traj.dense(10)
    assert dense.nodes == 101
    np.testing.assert_allclose(dense.t[::10], traj.t, atol=1e-15)
    np.testing.assert_allclose(dense.q[::10], traj.q, atol=1e-13)
    np.testing.assert_allclose(dense.v[::10], traj.v, atol=1e-13)


def test_trapezoid_dense_is_what_the_scheme_implies():
    traj = quintic(np.zeros(1), np.ones(1), 1.0, 6)
    dense = traj.dense(50)
    h = traj.step
    # a linear between nodes, and v its exact integral
    k, j = 2, 17
    s = j / 50 * h
    a = traj.a[k] + (traj.a[k + 1] - traj.a[k]) * s / h
    np.testing.assert_allclose(dense.a[k * 50 + j], a, atol=1e-13)
    v = traj.v[k] + traj.a[k] * s + (traj.a[k + 1] - traj.a[k]) * s**2 / (2 * h)
    np.testing.assert_allclose(dense.v[k * 50 + j], v, atol=1e-13)


def test_project_and_resample():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(20, 2))
    traj = project_to_goal(a, np.zeros(2), np.zeros(2), np.ones(2), np.zeros(2), 1.0, "trapezoid")
    np.testing.assert_allclose(traj.q[-1], 1.0, atol=1e-12)
    np.testing.assert_allclose(traj.v[-1], 0.0, atol=1e-12)
    coarse = resample(traj, 9, "trapezoid")
    assert coarse.nodes == 9 and coarse.residual() < 1e-12
    np.testing.assert_allclose(coarse.q[-1], 1.0, atol=1e-12)
    assert isinstance(coarse, Trajectory)
