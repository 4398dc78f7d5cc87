"""The scheme objects: each one's integration against its LP rows, its midpoint stencil
against its interpolation, its control points against the interpolated curve, and the
lookup by name."""

from __future__ import annotations

import numpy as np
import pytest

from loadcap.errors import InputError
from loadcap.schemes import BY_NAME, EULER, TRAPEZOID, Euler, Scheme, Trapezoid, get_scheme
from loadcap.settings import SCHEMES
from loadcap.trajectory import Trajectory, check_points
from loadcap.transcription import Layout, scheme_rows

K, N, H = 9, 3, 0.07
SCHEME_OBJECTS = [TRAPEZOID, EULER]


def random_motion(scheme: Scheme, seed: int = 3) -> Trajectory:
    """A trajectory that obeys ``scheme`` exactly, from random accelerations and start."""
    rng = np.random.default_rng(seed)
    a = scheme.pin_last(rng.normal(size=(K, N)))
    q, v = scheme.integrate(a, rng.normal(size=N), rng.normal(size=N), H)
    return Trajectory(np.arange(K) * H, q, v, a, scheme.name)


@pytest.mark.parametrize("scheme", SCHEME_OBJECTS, ids=lambda s: s.name)
def test_integrate_satisfies_the_rows(scheme):
    traj = random_motion(scheme)
    layout = Layout(K, N)
    E = scheme_rows(layout, H, scheme.name)
    x = layout.pack(traj, 0.0)
    assert np.abs(E @ x).max() < 1e-12
    # the rows see a change of any node's rate or acceleration (the test can fail)
    for column in (layout.v(4, 1), layout.a(2, 0)):
        bad = x.copy()
        bad[column] += 1e-3
        assert np.abs(E @ bad).max() > 1e-5


@pytest.mark.parametrize("scheme", SCHEME_OBJECTS, ids=lambda s: s.name)
def test_rows_are_the_rule_weights(scheme):
    layout = Layout(K, N)
    E = scheme_rows(layout, H, scheme.name).toarray()
    k, i = 3, 2
    row_q = k * N + i  # q_{k+1} - q_k - sum w v_{k+offset}
    row_v = (K - 1) * N + k * N + i
    expected_q = np.zeros(layout.size)
    expected_v = np.zeros(layout.size)
    expected_q[[layout.q(k + 1, i), layout.q(k, i)]] = [1.0, -1.0]
    expected_v[[layout.v(k + 1, i), layout.v(k, i)]] = [1.0, -1.0]
    for offset, w in scheme.rule_weights(H):
        expected_q[layout.v(k + offset, i)] -= w
        expected_v[layout.a(k + offset, i)] -= w
    np.testing.assert_array_equal(E[row_q], expected_q)
    np.testing.assert_array_equal(E[row_v], expected_v)
    pinned = E.shape[0] - 2 * (K - 1) * N
    assert pinned == (N if scheme.pins_last_acceleration else 0)


def test_the_rules_integrate_a_constant_acceleration_exactly():
    # a = 2, q = t^2: the trapezoid is exact for it; Euler's position rule (h v_k) lags
    # by h t
    a = np.full((K, 1), 2.0)
    q, v = TRAPEZOID.integrate(a, np.zeros(1), np.zeros(1), H)
    t = np.arange(K) * H
    np.testing.assert_allclose(v[:, 0], 2.0 * t, atol=1e-14)
    np.testing.assert_allclose(q[:, 0], t**2, atol=1e-14)
    q, v = EULER.integrate(a, np.zeros(1), np.zeros(1), H)
    np.testing.assert_allclose(v[:, 0], 2.0 * t, atol=1e-14)
    np.testing.assert_allclose(q[:, 0], t**2 - H * t, atol=1e-14)


@pytest.mark.parametrize("scheme", SCHEME_OBJECTS, ids=lambda s: s.name)
def test_interpolation_meets_both_nodes(scheme):
    traj = random_motion(scheme)
    for s, nodes in ((0.0, slice(None, -1)), (H, slice(1, None))):
        q, v, a = scheme.interpolate(traj.q, traj.v, traj.a, H, np.array([s]))
        np.testing.assert_allclose(q[:, 0], traj.q[nodes], atol=1e-12)
        np.testing.assert_allclose(v[:, 0], traj.v[nodes], atol=1e-12)
        if s == 0.0 or scheme is not EULER:  # euler holds a_k up to (not at) t_{k+1}
            np.testing.assert_allclose(a[:, 0], traj.a[nodes], atol=1e-12)


@pytest.mark.parametrize("scheme", SCHEME_OBJECTS, ids=lambda s: s.name)
def test_midpoint_stencil_is_the_interpolation_at_half_a_step(scheme):
    traj = random_motion(scheme)
    q, v, a = scheme.interpolate(traj.q, traj.v, traj.a, H, np.array([H / 2]))
    points = check_points(K, traj.duration, scheme.name, midpoints=True)
    qc, vc, ac = points.states(traj)
    for dense, at_points in ((q, qc), (v, vc), (a, ac)):
        np.testing.assert_allclose(at_points[K:], dense[:, 0], rtol=0, atol=1e-12)
    # and the dense trajectory, whose points at s = h/2 are every other one with factor 2
    dense = traj.dense(2)
    np.testing.assert_allclose(qc[K:], dense.q[1::2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(vc[K:], dense.v[1::2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ac[K:], dense.a[1::2], rtol=0, atol=1e-12)


def test_the_two_midpoints_differ():
    # the stencils are not the same numbers under another name (the test above can fail)
    traj = random_motion(TRAPEZOID)
    mid = [
        check_points(K, traj.duration, s, midpoints=True).states(traj)[1][K:]
        for s in ("trapezoid", "euler")
    ]
    assert np.abs(mid[0] - mid[1]).max() > 1e-4


def test_trapezoid_control_points_are_the_bernstein_points_and_bound_the_curve():
    traj = random_motion(TRAPEZOID)
    q_ctl, v_ctl = TRAPEZOID.control_points(traj.q, traj.v, traj.a, H)
    s = np.linspace(0.0, H, 41)[:-1]
    q, v, _ = TRAPEZOID.interpolate(traj.q, traj.v, traj.a, H, s)
    u = (s / H)[None, :, None]
    for x, ctl, curve in ((traj.q, q_ctl, q), (traj.v, v_ctl, v)):
        bernstein = (
            (1 - u) ** 2 * x[:-1, None, :] + 2 * u * (1 - u) * ctl[:, None, :] + u**2 * x[1:, None]
        )
        np.testing.assert_allclose(curve, bernstein, rtol=0, atol=1e-12)
        hull = np.stack([x[:-1], ctl, x[1:]])  # (3, K-1, n)
        assert np.all(curve >= hull.min(axis=0)[:, None, :] - 1e-12)
        assert np.all(curve <= hull.max(axis=0)[:, None, :] + 1e-12)
    # the nodes alone do not bound the trapezoid's curve (the control point is needed)
    nodes_max = np.maximum(traj.v[:-1], traj.v[1:])[:, None, :]
    assert np.any(v > nodes_max + 1e-6)


def test_euler_has_no_control_points_its_nodes_bound_the_curve():
    traj = random_motion(EULER)
    assert EULER.control_weight(H) is None
    assert EULER.control_points(traj.q, traj.v, traj.a, H) is None
    s = np.linspace(0.0, H, 41)[:-1]
    q, v, _ = EULER.interpolate(traj.q, traj.v, traj.a, H, s)
    for x, curve in ((traj.q, q), (traj.v, v)):
        lo = np.minimum(x[:-1], x[1:])[:, None, :]
        hi = np.maximum(x[:-1], x[1:])[:, None, :]
        assert np.all(curve >= lo - 1e-12) and np.all(curve <= hi + 1e-12)


@pytest.mark.parametrize("scheme", SCHEME_OBJECTS, ids=lambda s: s.name)
def test_acceleration_at_any_time_is_the_interpolation(scheme):
    traj = random_motion(scheme)
    s = np.array([0.0, 0.3 * H, H / 2, 0.9 * H])
    _, _, a = scheme.interpolate(traj.q, traj.v, traj.a, H, s)
    times = (traj.t[:-1, None] + s[None, :]).reshape(-1)
    at = scheme.acceleration_at(traj.t, traj.a, times)
    np.testing.assert_allclose(at, a.reshape(-1, N), rtol=0, atol=1e-12)
    last = scheme.acceleration_at(traj.t, traj.a, traj.t[-1:])
    expected = traj.a[-2] if scheme is EULER else traj.a[-1]  # euler: the held a_{K-2}
    np.testing.assert_allclose(last[0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("scheme", SCHEME_OBJECTS, ids=lambda s: s.name)
def test_torque_interpolation(scheme):
    tau = np.random.default_rng(5).normal(size=(K, N))
    slope = scheme.torque_slope(tau, H)
    assert slope.shape == (K - 1, N)
    end = tau[:-1] + slope * H
    if scheme.holds_torque:
        np.testing.assert_array_equal(slope, 0.0)
    else:
        np.testing.assert_allclose(end, tau[1:], atol=1e-12)


def test_pin_last():
    a = np.ones((K, N))
    assert np.all(TRAPEZOID.pin_last(a.copy())[-1] == 1.0)
    pinned = EULER.pin_last(a.copy())
    assert np.all(pinned[-1] == 0.0) and np.all(pinned[:-1] == 1.0)


def test_lookup():
    assert tuple(BY_NAME) == SCHEMES
    assert isinstance(get_scheme("trapezoid"), Trapezoid)
    assert isinstance(get_scheme("euler"), Euler)
    assert get_scheme(EULER) is EULER
    for bad in ("rk4", "Trapezoid", "", None):
        with pytest.raises(InputError, match="scheme must be one of trapezoid, euler"):
            get_scheme(bad)
    traj = random_motion(EULER)
    assert traj.scheme == "euler" and traj.scheme_object is EULER
    assert traj.to_dict()["scheme"] == "euler"  # the JSON keeps the name
    with pytest.raises(InputError, match="'rk4'"):
        Trajectory(traj.t, traj.q, traj.v, traj.a, "rk4").residual()
