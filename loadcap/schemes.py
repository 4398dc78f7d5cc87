"""The two transcription schemes as objects: :class:`Trapezoid` and :class:`Euler`.

A scheme ties the positions ``q``, rates ``v`` and accelerations ``a`` at ``K`` nodes
``t_k = k h`` and says what happens between them.  Each scheme answers the same questions,
so that the modules that use one (trajectory, transcription, capacity, verification,
figures) ask it instead of branching on its name:

- :meth:`Scheme.integrate`: ``q, v`` from ``a`` and the start state (the scheme exactly);
- :meth:`Scheme.rule_weights`: the coefficients of its equations, the rows
  ``x_{k+1} - x_k - sum_j w_j xdot_{k+j} = 0`` (:func:`loadcap.transcription.scheme_rows`);
- :attr:`Scheme.pins_last_acceleration`: ``a_{K-1} = 0`` is one of its equations;
- :meth:`Scheme.interpolate`: the state between the nodes, as the scheme implies it;
- :meth:`Scheme.stencil_at`: the state at ``t_k + theta h`` as weights of node values
  (the midpoints and added check points of :func:`loadcap.trajectory.check_points`);
- :meth:`Scheme.control_points`: the middle Bernstein control points of ``q`` and ``v``
  on each interval, when they are quadratic there (the curve lies in the convex hull of
  the nodes and these points);
- :meth:`Scheme.acceleration_at`: the acceleration at any times (grid transfer,
  :func:`loadcap.continuation.transfer`);
- :meth:`Scheme.torque_slope`: how the node torques are interpolated when the verification
  integrates each interval under them (:func:`loadcap.verify.shooting_defects`);
  :attr:`Scheme.holds_torque` says they are held (piecewise constant).

``trapezoid``
    ``q_{k+1} = q_k + h/2 (v_k + v_{k+1})``, ``v_{k+1} = v_k + h/2 (a_k + a_{k+1})``.
    Between nodes ``a`` is linear, ``v`` quadratic (from linear ``a``) and ``q`` quadratic
    (from linear ``v``), each meeting the nodes.  The torque is interpolated linearly.
``euler``
    the seed's explicit Euler on ``(q, v)``: ``q_{k+1} = q_k + h v_k``,
    ``v_{k+1} = v_k + h a_k``, ``a_{K-1} = 0`` (the arm holds the goal).  Between nodes
    ``a`` is held (``a_k`` on ``[t_k, t_{k+1})``), ``q`` and ``v`` are linear, and so the
    nodes bound them; the torque is held too.

Shapes: node arrays are ``(K, n)``; per-interval arrays ``(K-1, n)``; dense arrays
``(K-1, F, n)`` for ``F`` offsets ``s`` (s) within each interval.
"""

from __future__ import annotations

import abc

import numpy as np

from .errors import InputError
from .settings import SCHEMES

#: a term of a stencil: (kind "q" | "v" | "a", node offset 0 (left) or 1 (right), weight)
StencilTerm = tuple[str, int, float]


class Scheme(abc.ABC):
    """A transcription scheme: its equations, its interpolation, what bounds its curves."""

    #: the name (``Trajectory.scheme``, the task's ``scheme`` setting, the JSON files)
    name: str = ""
    #: ``a_{K-1} = 0`` is one of the scheme's equations
    pins_last_acceleration: bool = False
    #: the torque is held over each interval (else linear between the node torques)
    holds_torque: bool = False

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    # ------------------------------------------------------------------ equations
    @abc.abstractmethod
    def integrate(
        self, a: np.ndarray, q0: np.ndarray, v0: np.ndarray, h: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions and rates ``(K, n)`` that the scheme gives for accelerations ``a``.

        Parameters
        ----------
        a : (K, n) array, rad/s^2
        q0, v0 : (n,) arrays, rad and rad/s
            The start state.
        h : float, s
            Node spacing.
        """

    @abc.abstractmethod
    def rule_weights(self, h: float) -> tuple[tuple[int, float], ...]:
        """``((offset, w), ...)`` of the rule ``x_{k+1} - x_k = sum w xdot_{k+offset}``, the
        same for ``(q, v)`` and for ``(v, a)``; weights in s."""

    def pin_last(self, a: np.ndarray) -> np.ndarray:
        """``a`` with the last node's acceleration zeroed in place when the scheme pins it."""
        if self.pins_last_acceleration:
            a[-1] = 0.0
        return a

    # ------------------------------------------------------------------ between nodes
    @abc.abstractmethod
    def interpolate(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, h: float, s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` at ``t_k + s`` for every interval ``k`` and offset ``s``.

        Parameters
        ----------
        q, v, a : (K, n) arrays
            Node values.
        h : float, s
        s : (F,) array, s
            Offsets in ``[0, h)``.

        Returns
        -------
        q, v, a : (K-1, F, n) arrays
        """

    @abc.abstractmethod
    def stencil_at(self, theta: np.ndarray, h: float) -> dict[str, list[StencilTerm]]:
        """The state at ``t_k + theta h`` (``0 < theta < 1``, shape ``(P,)``) as node values:
        ``{kind: [(source, offset, w), ...]}`` with ``kind = sum w * source_{k + offset}``
        for kinds ``"q"``, ``"v"``, ``"a"``, weights of shape ``(P,)``: the interval
        midpoints, and the check points that a refinement adds where the dense grid found an
        excess."""

    def midpoint_stencil(self, h: float) -> dict[str, list[StencilTerm]]:
        """:meth:`stencil_at` ``theta = 1/2``, with scalar weights."""
        return {
            kind: [(src, offset, float(np.asarray(w))) for src, offset, w in terms]
            for kind, terms in self.stencil_at(np.asarray(0.5), h).items()
        }

    def control_weight(self, h: float) -> float | None:
        """``w`` of the middle Bernstein control points ``q_k + w v_k`` and ``v_k + w a_k``
        of each interval; None when ``q`` and ``v`` are linear there (the nodes are their
        control points, and bound them)."""
        return None

    def control_points(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, h: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The middle Bernstein control points ``(q_ctl, v_ctl)``, ``(K-1, n)`` each, of the
        interval curves (with the two nodes, their convex hull holds the curve); None when
        the scheme has none (see :meth:`control_weight`)."""
        w = self.control_weight(h)
        if w is None:
            return None
        return q[:-1] + w * v[:-1], v[:-1] + w * a[:-1]

    @abc.abstractmethod
    def acceleration_at(self, t: np.ndarray, a: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The accelerations ``(M, n)`` the scheme implies at ``times`` ``(M,)`` (s, within
        ``[t_0, t_{K-1}]``) from the node values ``a`` ``(K, n)`` at the uniform nodes ``t``
        ``(K,)``."""

    # ------------------------------------------------------------------ verification
    @abc.abstractmethod
    def torque_slope(self, tau: np.ndarray, h: float) -> np.ndarray:
        """``d tau / dt`` ``(K-1, n)`` (N m/s) of the interpolated torque on each interval,
        ``tau(t_k + s) = tau_k + slope_k s``, from the node torques ``tau`` ``(K, n)``."""


class Trapezoid(Scheme):
    """The trapezoidal rule on ``(q, v)`` and ``(v, a)``: quadratic ``q`` and ``v``, linear
    ``a`` and torque between nodes."""

    name = "trapezoid"

    def integrate(self, a, q0, v0, h):
        a = np.asarray(a, dtype=float)
        dv = 0.5 * h * (a[:-1] + a[1:])
        v = np.vstack([v0[None, :], v0[None, :] + np.cumsum(dv, axis=0)])
        dq = 0.5 * h * (v[:-1] + v[1:])
        q = np.vstack([q0[None, :], q0[None, :] + np.cumsum(dq, axis=0)])
        return q, v

    def rule_weights(self, h):
        return ((0, h / 2), (1, h / 2))

    def interpolate(self, q, v, a, h, s):
        q0, v0, a0 = q[:-1, None, :], v[:-1, None, :], a[:-1, None, :]
        v1, a1 = v[1:, None, :], a[1:, None, :]
        ss = np.asarray(s, dtype=float)[None, :, None]
        a_s = a0 + (a1 - a0) * ss / h
        v_s = v0 + a0 * ss + (a1 - a0) * ss**2 / (2 * h)
        q_s = q0 + v0 * ss + (v1 - v0) * ss**2 / (2 * h)
        return q_s, v_s, a_s

    def stencil_at(self, theta, h):
        # the quadratics at s = theta h: x_k + h ((theta - theta^2/2) xdot_k
        # + theta^2/2 xdot_{k+1})
        th = np.asarray(theta, dtype=float)
        first, second = h * (th - th**2 / 2), h * th**2 / 2
        one = np.ones_like(th)
        return {
            "q": [("q", 0, one), ("v", 0, first), ("v", 1, second)],
            "v": [("v", 0, one), ("a", 0, first), ("a", 1, second)],
            "a": [("a", 0, 1.0 - th), ("a", 1, th)],
        }

    def control_weight(self, h):
        # x(s) = x_k + xdot_k s + c s^2 on [0, h]: Bernstein points x_k, x_k + h xdot_k / 2,
        # x_{k+1}
        return 0.5 * h

    def acceleration_at(self, t, a, times):
        return np.stack([np.interp(times, t, a[:, i]) for i in range(a.shape[1])], axis=1)

    def torque_slope(self, tau, h):
        return np.diff(tau, axis=0) / h


class Euler(Scheme):
    """Explicit Euler on ``(q, v)``: held ``a`` and torque, linear ``q`` and ``v`` between
    nodes, the last acceleration zero."""

    name = "euler"
    pins_last_acceleration = True
    holds_torque = True

    def integrate(self, a, q0, v0, h):
        a = np.asarray(a, dtype=float)
        dv = h * a[:-1]
        v = np.vstack([v0[None, :], v0[None, :] + np.cumsum(dv, axis=0)])
        dq = h * v[:-1]
        q = np.vstack([q0[None, :], q0[None, :] + np.cumsum(dq, axis=0)])
        return q, v

    def rule_weights(self, h):
        return ((0, h),)

    def interpolate(self, q, v, a, h, s):
        q0, v0, a0 = q[:-1, None, :], v[:-1, None, :], a[:-1, None, :]
        ss = np.asarray(s, dtype=float)[None, :, None]
        a_s = np.broadcast_to(a0, (a0.shape[0], ss.shape[1], a0.shape[2]))
        return q0 + v0 * ss, v0 + a0 * ss, a_s

    def stencil_at(self, theta, h):
        th = np.asarray(theta, dtype=float)
        one = np.ones_like(th)
        return {
            "q": [("q", 0, one), ("v", 0, h * th)],
            "v": [("v", 0, one), ("a", 0, h * th)],
            "a": [("a", 0, one)],
        }

    def acceleration_at(self, t, a, times):
        # a_k on [t_k, t_{k+1}); the last interval's value at t_{K-1} (a_{K-1} is pinned)
        h = (t[-1] - t[0]) / (t.size - 1)
        k = np.clip(np.floor((times - t[0]) / h + 1e-9).astype(int), 0, None)
        return a[np.minimum(k, t.size - 2)]

    def torque_slope(self, tau, h):
        return np.zeros_like(tau[:-1])


TRAPEZOID = Trapezoid()
EULER = Euler()
#: every scheme by name, in the order of :data:`loadcap.settings.SCHEMES`
BY_NAME: dict[str, Scheme] = {scheme.name: scheme for scheme in (TRAPEZOID, EULER)}


def get_scheme(scheme: str | Scheme) -> Scheme:
    """The :class:`Scheme` of a name (``"trapezoid"``, ``"euler"``); a scheme is returned
    as is.  Raises :class:`~loadcap.errors.InputError` for another name."""
    if isinstance(scheme, Scheme):
        return scheme
    try:
        return BY_NAME[scheme]
    except (KeyError, TypeError):
        raise InputError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}") from None
