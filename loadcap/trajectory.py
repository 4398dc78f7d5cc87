"""Trajectories on a time grid, the two transcription schemes, the starting guess.

A :class:`Trajectory` holds joint positions, rates and accelerations at ``K`` equally
spaced nodes ``t_k = k h``, ``h = T / (K - 1)``, and the scheme that ties them:

``trapezoid``
    ``q_{k+1} = q_k + h/2 (v_k + v_{k+1})``, ``v_{k+1} = v_k + h/2 (a_k + a_{k+1})``.
    Between nodes the scheme implies linear ``a`` and quadratic ``v`` (from linear ``a``)
    and quadratic ``q`` (from linear ``v``), each meeting the nodes exactly.
``euler``
    the seed's explicit Euler on the state ``Y = (q, v)``: ``q_{k+1} = q_k + h v_k``,
    ``v_{k+1} = v_k + h a_k`` (``a_k`` constant over ``[t_k, t_{k+1})``; the last node's
    acceleration is zero: the arm holds the goal).  Between nodes ``q`` and ``v`` are linear.

Each scheme is an object of :mod:`loadcap.schemes` (``Trajectory.scheme_object``); given
the accelerations and the start state, :func:`integrate` gives the positions and rates that
satisfy the scheme exactly.  The starting guess (:func:`quintic`) is the
smooth rest-to-rest quintic, projected so that its nodes satisfy the scheme and the goal
exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .schemes import Scheme, get_scheme


@dataclass
class Trajectory:
    """Joint trajectory at ``K`` nodes.

    Attributes
    ----------
    t : (K,) array, s
    q : (K, n) array, rad (m)
    v : (K, n) array, rad/s (m/s)
    a : (K, n) array, rad/s^2 (m/s^2)
    scheme : {"trapezoid", "euler"}
        The scheme's name (as the JSON files hold it); :attr:`scheme_object` is the
        :class:`~loadcap.schemes.Scheme`.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    scheme: str = "trapezoid"

    @property
    def scheme_object(self) -> Scheme:
        """The :class:`~loadcap.schemes.Scheme` named by :attr:`scheme`."""
        return get_scheme(self.scheme)

    @property
    def nodes(self) -> int:
        return int(self.t.size)

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def step(self) -> float:
        """Node spacing ``h`` (s)."""
        return self.duration / (self.nodes - 1)

    def copy(self) -> Trajectory:
        return Trajectory(self.t.copy(), self.q.copy(), self.v.copy(), self.a.copy(), self.scheme)

    def residual(self) -> float:
        """Largest violation of the scheme's equations (rad, rad/s)."""
        q, v = self.scheme_object.integrate(self.a, self.q[0], self.v[0], self.step)
        return float(max(np.abs(q - self.q).max(), np.abs(v - self.v).max()))

    def dense(self, factor: int) -> Trajectory:
        """The trajectory between the nodes, as the scheme implies, ``factor`` points per step.

        Returns a trajectory on ``(K - 1) * factor + 1`` points including every node.
        """
        factor = int(factor)
        h = self.step
        s = np.arange(factor) / factor * h  # offsets within an interval, (F,)
        q, v, a = self.scheme_object.interpolate(self.q, self.v, self.a, h, s)
        t = (self.t[:-1, None] + s[None, :]).reshape(-1)
        n = self.n

        def close(x, last):
            return np.vstack([x.reshape(-1, n), last[None, :]])

        return Trajectory(
            t=np.append(t, self.t[-1]),
            q=close(q, self.q[-1]),
            v=close(v, self.v[-1]),
            a=close(a, self.a[-1]),
            scheme=self.scheme,
        )

    def to_dict(self) -> dict:
        return {
            "t": self.t.tolist(),
            "q": self.q.tolist(),
            "v": self.v.tolist(),
            "a": self.a.tolist(),
            "scheme": self.scheme,
        }


def integrate(
    a: np.ndarray, q0: np.ndarray, v0: np.ndarray, h: float, scheme: str | Scheme
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and rates ``(K, n)`` that the scheme implies for accelerations ``a``
    (:meth:`loadcap.schemes.Scheme.integrate`)."""
    return get_scheme(scheme).integrate(a, q0, v0, h)


def terminal_map(nodes: int, h: float, scheme: str | Scheme) -> tuple[np.ndarray, np.ndarray]:
    """Weights ``(alpha, beta)`` ``(K,)`` with ``v_K = v_0 + alpha.a`` and
    ``q_K = q_0 + (K-1) h v_0 + beta.a`` (per joint) under the scheme."""
    eye = np.eye(nodes)
    q, v = get_scheme(scheme).integrate(eye, np.zeros(nodes), np.zeros(nodes), h)
    return v[-1].copy(), q[-1].copy()


def project_to_goal(
    a: np.ndarray,
    start: np.ndarray,
    start_velocity: np.ndarray,
    goal: np.ndarray,
    goal_velocity: np.ndarray,
    duration: float,
    scheme: str | Scheme,
) -> Trajectory:
    """The accelerations nearest to ``a`` (least squares) whose trajectory meets the goal.

    A scheme that pins the last acceleration (``euler``) keeps it at zero.
    """
    scheme = get_scheme(scheme)
    a = np.array(a, dtype=float)
    K, n = a.shape
    h = duration / (K - 1)
    alpha, beta = terminal_map(K, h, scheme)
    B = np.stack([alpha, beta], axis=1)  # (K, 2)
    if scheme.pins_last_acceleration:
        a[-1] = 0.0
        B[-1] = 0.0
    target_v = goal_velocity - start_velocity
    target_q = goal - start - (K - 1) * h * start_velocity
    gram = B.T @ B
    for i in range(n):
        residual = np.array([target_v[i], target_q[i]]) - B.T @ a[:, i]
        a[:, i] += B @ np.linalg.solve(gram, residual)
    q, v = scheme.integrate(a, start, start_velocity, h)
    return Trajectory(np.linspace(0.0, duration, K), q, v, a, scheme.name)


def quintic(
    start: np.ndarray,
    goal: np.ndarray,
    duration: float,
    nodes: int,
    scheme: str = "trapezoid",
    start_velocity: np.ndarray | None = None,
    goal_velocity: np.ndarray | None = None,
) -> Trajectory:
    """The smooth quintic from ``start`` to ``goal`` (zero boundary accelerations), on nodes.

    The quintic's accelerations at the nodes are projected (least squares) onto those whose
    scheme trajectory meets the goal state exactly, so the guess is feasible for the
    boundary conditions and the scheme; it stays within ``O(h^2)`` of the quintic.
    """
    if nodes < 2:
        raise InputError(f"nodes must be >= 2, got {nodes}")
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    n = start.size
    v0 = np.zeros(n) if start_velocity is None else np.asarray(start_velocity, dtype=float)
    v1 = np.zeros(n) if goal_velocity is None else np.asarray(goal_velocity, dtype=float)
    T = float(duration)
    t = np.linspace(0.0, T, nodes)
    # q(t) = c0 + c1 t + c2 t^2 + c3 t^3 + c4 t^4 + c5 t^5 with q, qdot given and qddot = 0
    # at both ends
    M = np.array(
        [
            [T**3, T**4, T**5],
            [3 * T**2, 4 * T**3, 5 * T**4],
            [6 * T, 12 * T**2, 20 * T**3],
        ]
    )
    rhs = np.stack([goal - start - v0 * T, v1 - v0, np.zeros(n)])
    c3, c4, c5 = np.linalg.solve(M, rhs)
    tt = t[:, None]
    a = 6 * c3 * tt + 12 * c4 * tt**2 + 20 * c5 * tt**3
    return project_to_goal(a, start, v0, goal, v1, T, scheme)


def resample(trajectory: Trajectory, nodes: int, scheme: str) -> Trajectory:
    """A user-given trajectory on another grid: its accelerations interpolated, re-integrated
    and projected onto the goal it reaches (the scheme then holds exactly)."""
    t_new = np.linspace(trajectory.t[0], trajectory.t[-1], nodes)
    a = np.stack(
        [np.interp(t_new, trajectory.t, trajectory.a[:, i]) for i in range(trajectory.n)], axis=1
    )
    return project_to_goal(
        a,
        trajectory.q[0],
        trajectory.v[0],
        trajectory.q[-1],
        trajectory.v[-1],
        trajectory.duration,
        scheme,
    )


@dataclass
class CheckPoints:
    """Where the limits are enforced: the nodes, and optionally the interval midpoints.

    Each check point's state is a fixed linear combination of node values (the scheme's
    interpolation), written as a stencil per kind: ``stencil["q"]`` lists terms
    ``(source kind, node index (C,), weight (C,))`` with
    ``q_c = sum weight * source[node index]``, and the same for ``"v"`` and ``"a"``.

    Midpoints (``t_k + h/2``), trapezoid: ``q = q_k + h (3 v_k + v_{k+1}) / 8``,
    ``v = v_k + h (3 a_k + a_{k+1}) / 8``, ``a = (a_k + a_{k+1}) / 2``; euler:
    ``q = q_k + h v_k / 2``, ``v = v_k + h a_k / 2``, ``a = a_k``.  The first ``K`` check
    points are the nodes.
    """

    t: np.ndarray
    nodes: int
    stencil: dict

    @property
    def count(self) -> int:
        return int(self.t.size)

    def states(self, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` at the check points, ``(C, n)`` each."""
        source = {"q": trajectory.q, "v": trajectory.v, "a": trajectory.a}
        out = []
        for kind in ("q", "v", "a"):
            x = np.zeros((self.count, trajectory.n))
            for src, idx, weight in self.stencil[kind]:
                x += weight[:, None] * source[src][idx]
            out.append(x)
        return out[0], out[1], out[2]


def check_points(
    nodes: int,
    duration: float,
    scheme: str | Scheme,
    midpoints: bool,
    extra_times: np.ndarray | tuple = (),
) -> CheckPoints:
    """The nodes, plus the ``K - 1`` interval midpoints when ``midpoints``, plus the points
    at ``extra_times`` (s; those at a node or a midpoint are dropped), in that order; each
    point between the nodes is a :meth:`Scheme.stencil_at` of its interval."""
    scheme = get_scheme(scheme)
    K = int(nodes)
    t_nodes = np.linspace(0.0, duration, K)
    k = np.arange(K)
    points = CheckPoints(t_nodes, K, {kind: [(kind, k, np.ones(K))] for kind in ("q", "v", "a")})
    if K < 2:
        return points
    h = duration / (K - 1)
    if midpoints:
        t_mid = 0.5 * (t_nodes[:-1] + t_nodes[1:])
        points = _with_points(points, t_mid, np.arange(K - 1), np.full(K - 1, 0.5), h, scheme)
    extra = np.unique(np.asarray(extra_times, dtype=float))
    if extra.size == 0:
        return points
    interval = np.clip(np.floor(extra / h).astype(int), 0, K - 2)
    theta = extra / h - interval
    keep = (theta > 1e-9) & (theta < 1 - 1e-9)
    if midpoints:
        keep &= np.abs(theta - 0.5) > 1e-9
    interval, theta = interval[keep], theta[keep]
    if interval.size == 0:
        return points
    return _with_points(points, interval * h + theta * h, interval, theta, h, scheme)


def _with_points(
    points: CheckPoints,
    times: np.ndarray,
    interval: np.ndarray,
    theta: np.ndarray,
    h: float,
    scheme: Scheme,
) -> CheckPoints:
    """``points`` with check points at ``times`` (s), each at the fraction ``theta`` of its
    ``interval``, added after them (:meth:`Scheme.stencil_at`)."""
    C = points.count
    zeros_new = np.zeros(interval.size, dtype=int)
    stencil = {}
    for kind, terms in points.stencil.items():
        padded = [
            (src, np.concatenate([idx, zeros_new]), np.concatenate([w, np.zeros(interval.size)]))
            for src, idx, w in terms
        ]
        for src, offset, w in scheme.stencil_at(theta, h)[kind]:
            padded.append(
                (
                    src,
                    np.concatenate([np.zeros(C, dtype=int), interval + offset]),
                    np.concatenate([np.zeros(C), np.broadcast_to(w, interval.shape)]),
                )
            )
        stencil[kind] = padded
    return CheckPoints(np.concatenate([points.t, times]), points.nodes, stencil)
