"""Check points added inside the intervals (loadcap.trajectory.check_points extra_times).

Reference: the scheme's own interpolation between the nodes (``Trajectory.dense``, the
curves the dense-grid verification evaluates), and the midpoint stencils.
"""

from __future__ import annotations

import numpy as np
import pytest

from loadcap.schemes import get_scheme
from loadcap.trajectory import Trajectory, check_points


def _random(scheme: str, nodes: int = 9, n: int = 3, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.2, nodes)
    q, v, a = (rng.normal(size=(nodes, n)) for _ in range(3))
    return Trajectory(t, q, v, a, scheme)


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
@pytest.mark.parametrize("midpoints", [True, False])
def test_extra_points_sit_on_the_schemes_curves(scheme, midpoints):
    traj = _random(scheme)
    factor = 8
    dense = traj.dense(factor)
    # every dense point that is not a node (nor a midpoint when those are there)
    inside = [j for j in range(dense.t.size - 1) if j % factor]
    times = dense.t[inside]
    points = check_points(traj.nodes, traj.duration, scheme, midpoints, extra_times=times)
    base = check_points(traj.nodes, traj.duration, scheme, midpoints)
    added = points.count - base.count
    expected = [j for j in inside if not (midpoints and j % factor == factor // 2)]
    assert added == len(expected)
    q, v, a = points.states(traj)
    np.testing.assert_allclose(points.t[base.count :], dense.t[expected], atol=1e-12)
    np.testing.assert_allclose(q[base.count :], dense.q[expected], atol=1e-12)
    np.testing.assert_allclose(v[base.count :], dense.v[expected], atol=1e-12)
    np.testing.assert_allclose(a[base.count :], dense.a[expected], atol=1e-12)
    # the nodes and midpoints keep their states, first
    q0, v0, a0 = base.states(traj)
    np.testing.assert_array_equal(q[: base.count], q0)
    np.testing.assert_array_equal(v[: base.count], v0)


#: the midpoint formulas written out (trapezoid: the quadratics of v and q at h/2)
MIDPOINTS = {
    "trapezoid": lambda h: {
        "q": {("q", 0): 1.0, ("v", 0): 3 * h / 8, ("v", 1): h / 8},
        "v": {("v", 0): 1.0, ("a", 0): 3 * h / 8, ("a", 1): h / 8},
        "a": {("a", 0): 0.5, ("a", 1): 0.5},
    },
    "euler": lambda h: {
        "q": {("q", 0): 1.0, ("v", 0): h / 2},
        "v": {("v", 0): 1.0, ("a", 0): h / 2},
        "a": {("a", 0): 1.0},
    },
}


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_midpoint_stencil_is_the_written_out_midpoint(scheme):
    h = 0.037
    mid = get_scheme(scheme).midpoint_stencil(h)
    want = MIDPOINTS[scheme](h)
    for kind in ("q", "v", "a"):
        got = {(src, off): w for src, off, w in mid[kind]}
        assert got.keys() == want[kind].keys()
        for key, w in want[kind].items():
            assert got[key] == w  # exactly: 0.375 h and 3 h / 8 are the same double


def test_points_at_nodes_are_dropped():
    traj = _random("trapezoid")
    points = check_points(traj.nodes, traj.duration, "trapezoid", True, extra_times=traj.t)
    assert points.count == 2 * traj.nodes - 1
