r"""Transcription and linearisation: one LP of the iterative linear programme.

Variables
---------
The unknowns are the payload mass ``m`` (kg) and, at ``K`` nodes ``t_k = k h``, the joint
positions ``q_k``, rates ``v_k`` and accelerations ``a_k`` (``n`` each).  The torques are
not separate columns: ``tau_k = ID(q_k, v_k, a_k, m)`` (inverse dynamics with the payload)
is substituted into the actuator rows, which is the same LP with fewer columns.  The LP is
written in the *step* ``d = x - x^0`` from the current iterate ``x^0``; the column layout is
:class:`Layout` (``[m | q_0..q_{K-1} | v_0.. | a_0.. | e_q, e_v (soft) | s (restoration)]``).

Linearised torque (``D_q, D_v, D_a`` from ``computeRNEADerivatives`` at ``(x^0, m^0)``,
``w`` the torque per kg of payload)::

    tau_k ~ tau^0_k + D_q,k dq_k + D_v,k dv_k + D_a,k da_k + w_k dm

The LP
------
.. math::

    \min_d\;  -dm \;[+\; W_q^T e_q + W_v^T e_v]\;[\text{or, restoring: } \textstyle\sum s / (Kn)]

subject to, for every node k, joint i and actuator row r (rows normalised by their
right-hand side, so "1" is the limit)::

    (c_tau/rhs) (tau^0_ki + D_ki . (dq_k, dv_k, da_k) + w_ki dm)
        + (c_v/rhs) (v^0_ki + dv_ki)  <=  1  [+ s_ki when restoring]

the scheme (linear, so exact) for k = 0..K-2::

    trapezoid:  q_{k+1} - q_k - h/2 (v_k + v_{k+1}) = 0,   v_{k+1} - v_k - h/2 (a_k + a_{k+1}) = 0
    euler:      q_{k+1} - q_k - h v_k = 0,                v_{k+1} - v_k - h a_k = 0,  a_{K-1} = 0

the boundary states::

    q_0 = q_start, v_0 = v_start
    hard goal:  q_{K-1} = q_goal, v_{K-1} = v_goal
    soft goal:  -e_q <= q_{K-1} - q_goal <= e_q,  -e_v <= v_{K-1} - v_goal <= e_v

with the trapezoid, the middle Bernstein control points of the quadratic ``q`` and ``v`` of
each interval (:func:`range_control_rows`, :func:`speed_control_rows`; exact rows)::

    lower <= q_k + h/2 v_k <= upper,   (c_v/rhs) (v_k + h/2 a_k) <= 1  [speed-only rows]

and the bounds: joint ranges ``lower <= q_k <= upper``, ``m >= 0``, ``e, s >= 0`` and the
trust region ``|dq| <= r S_q``, ``|dv| <= r S_q/T``, ``|da| <= r S_q/T^2``,
``|dm| <= r max(m^0, S_m)`` (see :mod:`loadcap.ilp` for the scales).

:func:`build_lp` assembles it as sparse matrices and returns a :class:`qpsolvers.Problem`
(``P`` a zero sparse matrix), so that assembly is testable without any solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from qpsolvers import Problem

from .actuators import ActuatorModel
from .capacity import speed_only_rows
from .dynamics.pinocchio_ import Linearisation
from .limits.base import LPContext, drive_torque_map, row_use
from .schemes import Scheme, get_scheme
from .trajectory import CheckPoints, Trajectory, check_points


@dataclass(frozen=True)
class Layout:
    """Column layout of the LP.

    Attributes
    ----------
    nodes : int
        K.
    n : int
        Degrees of freedom.
    soft : bool
        Terminal slacks ``e_q, e_v`` (2n columns) present.
    restoration : bool
        Elastic slacks ``s`` (K n columns, one per node and joint) present.
    damped : bool
        Columns ``u >= |da| / S_a`` (K n) present, priced by the step penalty.
    checks : int
        Number of check points C (nodes and midpoints) when more than the nodes; the
        restoration slacks are one per check point and joint.
    torques : bool
        Torque columns ``tau_c`` (C n), tied to the state by the linearised inverse
        dynamics as equality rows; the actuator rows then hold two entries each.
    exact_rhs : bool
        The linear rows (ranges between nodes, control points, holding) keep their true
        right-hand sides, negative where the iterate exceeds them, instead of clipped at 0
        (the interior-point phase's infeasible start takes such an excess back).
    """

    nodes: int
    n: int
    soft: bool = False
    restoration: bool = False
    damped: bool = False
    checks: int = 0
    torques: bool = False
    exact_rhs: bool = False

    def clipped(self, h: np.ndarray) -> np.ndarray:
        """``h`` clipped at 0 (an iterate a hair outside, round-off, keeps ``d = 0``
        feasible), unless :attr:`exact_rhs`."""
        return h if self.exact_rhs else np.maximum(h, 0.0)

    @property
    def block(self) -> int:
        return self.nodes * self.n

    @property
    def m(self) -> int:
        return 0

    def q(self, k, i=None):
        return self._index(1, k, i)

    def v(self, k, i=None):
        return self._index(1 + self.block, k, i)

    def a(self, k, i=None):
        return self._index(1 + 2 * self.block, k, i)

    def _index(self, offset, k, i):
        k = np.asarray(k)
        if i is None:
            return offset + k[..., None] * self.n + np.arange(self.n)
        return offset + k * self.n + np.asarray(i)

    @property
    def e_start(self) -> int:
        return 1 + 3 * self.block

    @property
    def s_start(self) -> int:
        return self.e_start + (2 * self.n if self.soft else 0)

    @property
    def slack_block(self) -> int:
        return max(self.checks, self.nodes) * self.n

    @property
    def u_start(self) -> int:
        return self.s_start + (self.slack_block if self.restoration else 0)

    @property
    def tau_start(self) -> int:
        return self.u_start + (self.block if self.damped else 0)

    @property
    def size(self) -> int:
        return self.tau_start + (self.slack_block if self.torques else 0)

    def tau(self, c, i):
        """Column of the torque of joint ``i`` at check point ``c``."""
        return self.tau_start + np.asarray(c) * self.n + np.asarray(i)

    def slices(self) -> dict[str, slice]:
        b = self.block
        out = {
            "m": slice(0, 1),
            "q": slice(1, 1 + b),
            "v": slice(1 + b, 1 + 2 * b),
            "a": slice(1 + 2 * b, 1 + 3 * b),
        }
        if self.soft:
            out["e"] = slice(self.e_start, self.e_start + 2 * self.n)
        if self.restoration:
            out["s"] = slice(self.s_start, self.s_start + self.slack_block)
        if self.damped:
            out["u"] = slice(self.u_start, self.u_start + b)
        if self.torques:
            out["tau"] = slice(self.tau_start, self.tau_start + self.slack_block)
        return out

    def pack(self, trajectory: Trajectory, payload_kg: float) -> np.ndarray:
        """Current iterate as a vector (slacks zero)."""
        x = np.zeros(self.size)
        x[0] = payload_kg
        sl = self.slices()
        x[sl["q"]] = trajectory.q.reshape(-1)
        x[sl["v"]] = trajectory.v.reshape(-1)
        x[sl["a"]] = trajectory.a.reshape(-1)
        return x

    def unpack_step(self, d: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """``(dm, dq, dv, da)`` with ``(K, n)`` arrays."""
        sl = self.slices()
        shape = (self.nodes, self.n)
        return (
            float(d[0]),
            d[sl["q"]].reshape(shape),
            d[sl["v"]].reshape(shape),
            d[sl["a"]].reshape(shape),
        )


@dataclass
class Boundary:
    """Boundary states and joint ranges (``(n,)`` arrays)."""

    start: np.ndarray
    start_velocity: np.ndarray
    goal: np.ndarray
    goal_velocity: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def of_task(cls, task) -> Boundary:
        """The boundary states of a :class:`~loadcap.task.Task` and its robot's ranges."""
        limits = task.robot.limits
        return cls(
            task.start,
            task.start_velocity,
            task.goal,
            task.goal_velocity,
            limits.lower,
            limits.upper,
        )


@dataclass
class TrustRegion:
    """Half-widths of the step box: ``radius`` times the scale of each kind of variable.

    Scales are numbers or per-joint ``(n,)`` arrays (rad, rad/s, rad/s^2; kg).
    """

    radius: float
    q_scale: float
    v_scale: float
    a_scale: float
    m_scale: float


def _per_node(scale, nodes: int, n: int) -> np.ndarray:
    """A scale given per joint ``(n,)`` (or one number) repeated over the nodes ``(K n,)``."""
    return np.tile(np.broadcast_to(np.asarray(scale, dtype=float), (n,)), nodes)


def scheme_rows(layout: Layout, h: float, scheme: str | Scheme) -> sp.csr_matrix:
    """Scheme equations ``E x = 0`` (``2 n (K-1)`` rows, plus ``n`` for euler's a_{K-1} = 0):
    ``x_{k+1} - x_k - sum_j w_j xdot_{k+j} = 0`` for ``(q, v)`` and ``(v, a)``, the weights
    :meth:`~loadcap.schemes.Scheme.rule_weights`."""
    scheme = get_scheme(scheme)
    K, n = layout.nodes, layout.n
    k = np.repeat(np.arange(K - 1), n)
    i = np.tile(np.arange(n), K - 1)
    r_q = np.arange((K - 1) * n)
    r_v = r_q + (K - 1) * n
    rows, cols, vals = [], [], []

    def put(r, c, val):
        rows.append(r)
        cols.append(c)
        vals.append(np.broadcast_to(val, r.shape))

    put(r_q, layout.q(k + 1, i), 1.0)
    put(r_q, layout.q(k, i), -1.0)
    put(r_v, layout.v(k + 1, i), 1.0)
    put(r_v, layout.v(k, i), -1.0)
    weights = scheme.rule_weights(h)
    for offset, w in weights:
        put(r_q, layout.v(k + offset, i), -w)
    for offset, w in weights:
        put(r_v, layout.a(k + offset, i), -w)
    m_rows = 2 * (K - 1) * n
    if scheme.pins_last_acceleration:
        last = np.arange(n)
        put(m_rows + last, layout.a(K - 1, last), 1.0)
        m_rows += n
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(m_rows, layout.size),
    )


def actuator_rows(
    layout: Layout,
    lin: Linearisation,
    v: np.ndarray,
    actuators: ActuatorModel,
    points: CheckPoints | None = None,
) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """Linearised actuator rows ``G d <= h`` at every check point (normalised: 1 is the limit).

    Parameters
    ----------
    layout : Layout
    lin : Linearisation
        Torques and derivatives at the ``C`` check points.
    v : (C, n) array
        Joint rates at the check points.
    actuators : ActuatorModel
    points : CheckPoints, optional
        Default: the nodes.  A check point's state is a stencil of node values, so its
        rows reach the columns of the nodes around it.

    Returns
    -------
    G : sparse (C r n, size)
    h : (C r n,) array
        ``1 - use`` at the current iterate.
    use : (C, r, n) array
        Current limit use of each row.
    """
    K, n = layout.nodes, layout.n
    if points is None:
        points = check_points(K, 1.0, "trapezoid", midpoints=False)
    C = points.count
    c_tau, c_v, rhs = actuators.inequalities()
    R = c_tau.shape[0]
    ct = c_tau / rhs  # (R, n)
    cv = c_v / rhs
    use = row_use(c_tau, c_v, rhs, lin.tau, v)  # (C, R, n)
    pattern = _row_pattern(layout, points, R)
    values = np.concatenate(_actuator_values(layout, lin, ct, cv, points))
    data = np.bincount(pattern.slot, weights=values, minlength=pattern.indices.size)
    # copies: eliminate_zeros (and the callers) may change the structure in place
    structure = (data, pattern.indices.copy(), pattern.indptr.copy())
    G = sp.csr_matrix(structure, shape=(C * R * n, layout.size))
    G.eliminate_zeros()
    return G, (1.0 - use).reshape(-1), use


def _actuator_values(layout: Layout, lin: Linearisation, ct, cv, points: CheckPoints) -> list:
    """The entries of the actuator rows, in :func:`_actuator_entries`' order."""
    C, (R, n) = points.count, ct.shape
    out = []
    if layout.torques:
        out.append(np.broadcast_to(ct[None], (C, R, n)).reshape(-1))
    else:
        coef = ct[None, :, :, None]  # (1, R, n, 1)
        for kind, D in (("q", lin.dtau_dq), ("v", lin.dtau_dv), ("a", lin.dtau_da)):
            base = coef * D[:, None, :, :]  # (C, R, n, n)
            for _, _, weight in points.stencil[kind]:
                out.append((base * weight[:, None, None, None]).reshape(-1))
        out.append((ct[None] * lin.w[:, None, :]).reshape(-1))  # mass column
    for _, _, weight in points.stencil["v"]:  # speed term c_v dv_ci, through the stencil
        out.append((cv[None] * weight[:, None, None]).reshape(-1))
    if layout.restoration:
        out.append(-np.ones(C * R * n))
    return out


def _actuator_entries(layout: Layout, points: CheckPoints, R: int) -> tuple[list, list]:
    """Rows and columns of the actuator rows' entries, block by block (the values come
    from :func:`_actuator_values`, in the same order)."""
    C, n = points.count, layout.n
    row = np.arange(C * R * n).reshape(C, R, n)
    jj = np.arange(n)[None, None, None, :]
    row4 = np.broadcast_to(row[..., None], (C, R, n, n)).reshape(-1)
    column_of = {"q": layout.q, "v": layout.v, "a": layout.a}
    i3 = np.broadcast_to(np.arange(n)[None, None, :], (C, R, n))
    c3 = np.broadcast_to(np.arange(C)[:, None, None], (C, R, n))
    rows, cols = [], []
    if layout.torques:
        # c_tau dtau_ci on the torque column; the dynamics are in torque_rows
        rows.append(row.reshape(-1))
        cols.append(layout.tau(c3, i3).reshape(-1))
    else:
        for kind in ("q", "v", "a"):
            for src, idx, _ in points.stencil[kind]:
                node = np.broadcast_to(idx[:, None, None, None], (C, R, n, 1))
                rows.append(row4)
                cols.append(np.broadcast_to(column_of[src](node, jj), (C, R, n, n)).reshape(-1))
        rows.append(row.reshape(-1))
        cols.append(np.zeros(row.size, dtype=int))  # mass column
    for src, idx, _ in points.stencil["v"]:
        rows.append(row.reshape(-1))
        cols.append(column_of[src](np.broadcast_to(idx[:, None, None], (C, R, n)), i3).reshape(-1))
    if layout.restoration:
        rows.append(row.reshape(-1))
        cols.append((layout.s_start + c3 * n + i3).reshape(-1))
    return rows, cols


@dataclass
class _RowPattern:
    """CSR structure of the actuator rows of one layout and set of check points:
    ``slot[e]`` is entry ``e``'s place in ``indices`` (duplicates share one)."""

    points: CheckPoints
    slot: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray


_PATTERNS: dict[tuple, _RowPattern] = {}


def _row_pattern(layout: Layout, points: CheckPoints, R: int) -> _RowPattern:
    """The structure of :func:`actuator_rows`' matrix, built once per layout, check
    points and row count (the loop and the interior-point phase rebuild the rows about
    every iterate: only the values change)."""
    key = (layout, id(points), R)
    cached = _PATTERNS.get(key)
    if cached is not None and cached.points is points:
        return cached
    rows, cols = _actuator_entries(layout, points, R)
    flat = np.concatenate(rows).astype(np.int64) * layout.size + np.concatenate(cols)
    unique, slot = np.unique(flat, return_inverse=True)
    count = points.count * R * layout.n
    indptr = np.searchsorted(unique // layout.size, np.arange(count + 1)).astype(np.int32)
    pattern = _RowPattern(points, slot.reshape(-1), (unique % layout.size).astype(np.int32), indptr)
    if len(_PATTERNS) >= 16:
        _PATTERNS.pop(next(iter(_PATTERNS)))
    _PATTERNS[key] = pattern
    return pattern


def midpoint_range_rows(
    layout: Layout, trajectory: Trajectory, points: CheckPoints, boundary: Boundary
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Joint ranges at the check points beyond the nodes (the nodes' ranges are bounds):
    ``lower <= q_c + dq_c <= upper`` with ``dq_c`` the position stencil, for the joints
    whose range is finite."""
    K = layout.nodes
    q_c = points.states(trajectory)[0][K:]  # (C - K, n)
    finite = np.flatnonzero(np.isfinite(boundary.lower) & np.isfinite(boundary.upper))
    M = points.count - K
    if finite.size == 0 or M == 0:
        return sp.csr_matrix((0, layout.size)), np.zeros(0)
    column_of = {"q": layout.q, "v": layout.v, "a": layout.a}
    row = np.arange(M * finite.size).reshape(M, finite.size)
    rows, cols, vals = [], [], []
    for src, idx, weight in points.stencil["q"]:
        node = idx[K:]
        w = weight[K:]
        rows.append(row.reshape(-1))
        cols.append(column_of[src](node[:, None], finite[None, :]).reshape(-1))
        vals.append(np.broadcast_to(w[:, None], (M, finite.size)).reshape(-1))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    keep = v != 0.0
    upper_rows = sp.csr_matrix((v[keep], (r[keep], c[keep])), shape=(row.size, layout.size))
    h_upper = (boundary.upper[finite][None, :] - q_c[:, finite]).reshape(-1)
    h_lower = (q_c[:, finite] - boundary.lower[finite][None, :]).reshape(-1)
    # an iterate a hair outside (round-off) must keep d = 0 feasible
    return sp.vstack([upper_rows, -upper_rows], format="csr"), layout.clipped(
        np.concatenate([h_upper, h_lower])
    )


def holding_rows(
    layout: Layout, payload_kg: float, g: np.ndarray, s: np.ndarray
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rows of holding the payload at rest, ``s dm <= 1 - g - s m^0``, on the mass column.

    ``g, s`` are ``(P, r, n)``; rows whose use does not depend on the payload are left out
    (a pose the arm cannot hold even empty is refused before the loop starts).
    """
    g, s = g.reshape(-1), s.reshape(-1)
    keep = np.abs(s) > 1e-14
    count = int(keep.sum())
    G = sp.csr_matrix(
        (s[keep], (np.arange(count), np.zeros(count, dtype=int))), shape=(count, layout.size)
    )
    # an iterate a hair over a holding row (round-off) must keep d = 0 feasible
    return G, layout.clipped(1.0 - g[keep] - s[keep] * payload_kg)


def _empty_rows(layout: Layout) -> tuple[sp.csr_matrix, np.ndarray]:
    return sp.csr_matrix((0, layout.size)), np.zeros(0)


def speed_control_rows(
    layout: Layout, trajectory: Trajectory, actuators: ActuatorModel
) -> tuple[sp.csr_matrix, np.ndarray]:
    """The speed-only actuator rows at the middle Bernstein control point of every interval.

    With the trapezoid the rate between nodes ``k`` and ``k+1`` is the quadratic
    ``v(s) = v_k + a_k s + (a_{k+1} - a_k) s^2 / (2 h)``, ``s`` in ``[0, h]``, whose Bernstein
    control points are ``v_k``, ``b_k = v_k + h a_k / 2`` and ``v_{k+1}``; the curve lies in
    their convex hull.  A row that involves the speed alone (``c_tau = 0``, e.g. the box
    model's ``|qdot| <= velocity``) then holds on the whole interval when it holds at the
    nodes and at ``b_k``, which is linear in the variables: the rows

        (c_v / rhs) (b_k + dv_k + h/2 da_k) <= 1    [+ s_k,i of node k when restoring]

    are exact, no linearisation.  Rows that mix torque and speed keep the check points.
    Euler's rate is linear between nodes (the nodes suffice): no rows.

    Returns
    -------
    G : sparse ((K-1) P, size), P the (row, joint) pairs with ``c_tau = 0 != c_v``
    h : ((K-1) P,) array
        ``1 - use`` at ``b_k``; outside restoration clipped at 0, so that an iterate a
        hair over (round-off) keeps ``d = 0`` feasible.
    """
    K, n = layout.nodes, layout.n
    _, i_idx, coef = speed_only_rows(actuators)  # (P,) each
    if K < 2 or i_idx.size == 0:
        return _empty_rows(layout)
    step = trajectory.step
    w = trajectory.scheme_object.control_weight(step)  # b_k = v_k + w a_k
    if w is None:
        return _empty_rows(layout)
    P = i_idx.size
    control = trajectory.v[:-1] + w * trajectory.a[:-1]  # (K-1, n)
    use = coef[None, :] * control[:, i_idx]  # (K-1, P)
    row = np.arange((K - 1) * P).reshape(K - 1, P)
    k2 = np.broadcast_to(np.arange(K - 1)[:, None], (K - 1, P))
    i2 = np.broadcast_to(i_idx[None, :], (K - 1, P))
    c2 = np.broadcast_to(coef[None, :], (K - 1, P))
    rows = [row, row]
    cols = [layout.v(k2, i2), layout.a(k2, i2)]
    vals = [c2, w * c2]
    if layout.restoration:
        rows.append(row)
        cols.append(layout.s_start + k2 * n + i2)  # node k's slack (check point k)
        vals.append(-np.ones((K - 1, P)))
    G = sp.csr_matrix(
        (
            np.concatenate([x.reshape(-1) for x in vals]),
            (
                np.concatenate([x.reshape(-1) for x in rows]),
                np.concatenate([x.reshape(-1) for x in cols]),
            ),
        ),
        shape=(row.size, layout.size),
    )
    h = (1.0 - use).reshape(-1)
    return G, (h if layout.restoration else layout.clipped(h))


def range_control_rows(
    layout: Layout, trajectory: Trajectory, boundary: Boundary
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Joint ranges at the middle Bernstein control point of every interval (trapezoid).

    The trapezoid's position between nodes is the quadratic
    ``q(s) = q_k + v_k s + (v_{k+1} - v_k) s^2 / (2 h)`` with control points ``q_k``,
    ``q_k + h v_k / 2``, ``q_{k+1}``: with the nodes' ranges (bounds of the LP), the rows
    ``lower <= q_k + dq_k + h/2 (v_k + dv_k) <= upper`` keep the whole curve in range.
    They subsume the midpoint ranges (the midpoint is a convex combination of the three
    control points).  Euler's position is linear between nodes: no rows.  Only joints
    with a finite range.

    Returns
    -------
    G : sparse (2 (K-1) F, size), upper rows then lower rows, F the joints with a range
    h : (2 (K-1) F,) array, rad (m), clipped at 0 (an iterate a hair outside keeps d = 0)
    """
    K = layout.nodes
    finite = np.flatnonzero(np.isfinite(boundary.lower) & np.isfinite(boundary.upper))
    if K < 2 or finite.size == 0:
        return _empty_rows(layout)
    w = trajectory.scheme_object.control_weight(trajectory.step)  # q_k + w v_k
    if w is None:
        return _empty_rows(layout)
    F = finite.size
    control = (trajectory.q[:-1] + w * trajectory.v[:-1])[:, finite]  # (K-1, F)
    row = np.arange((K - 1) * F).reshape(K - 1, F)
    k2 = np.broadcast_to(np.arange(K - 1)[:, None], (K - 1, F))
    i2 = np.broadcast_to(finite[None, :], (K - 1, F))
    upper_rows = sp.csr_matrix(
        (
            np.concatenate([np.ones(row.size), np.full(row.size, w)]),
            (
                np.concatenate([row.reshape(-1), row.reshape(-1)]),
                np.concatenate([layout.q(k2, i2).reshape(-1), layout.v(k2, i2).reshape(-1)]),
            ),
        ),
        shape=(row.size, layout.size),
    )
    h_upper = (boundary.upper[finite][None, :] - control).reshape(-1)
    h_lower = (control - boundary.lower[finite][None, :]).reshape(-1)
    return sp.vstack([upper_rows, -upper_rows], format="csr"), layout.clipped(
        np.concatenate([h_upper, h_lower])
    )


def torque_rows(layout: Layout, lin: Linearisation, points: CheckPoints) -> sp.csr_matrix:
    """Equality rows ``dtau_c - D_c . d(state_c) - w_c dm = 0`` tying the torque columns to
    the linearised inverse dynamics at every check point (C n rows)."""
    n = layout.n
    C = points.count
    row = np.arange(C * n).reshape(C, n)
    jj = np.arange(n)[None, None, :]
    row3 = np.broadcast_to(row[..., None], (C, n, n))
    column_of = {"q": layout.q, "v": layout.v, "a": layout.a}
    blocks = [
        (
            row.reshape(-1),
            layout.tau(np.arange(C)[:, None], np.arange(n)[None, :]).reshape(-1),
            np.ones(C * n),
        )
    ]
    for kind, D in (("q", lin.dtau_dq), ("v", lin.dtau_dv), ("a", lin.dtau_da)):
        for src, idx, weight in points.stencil[kind]:
            cols = np.broadcast_to(column_of[src](idx[:, None, None], jj), (C, n, n))
            vals = -D * weight[:, None, None]
            blocks.append((row3.reshape(-1), cols.reshape(-1), vals.reshape(-1)))
    blocks.append((row.reshape(-1), np.zeros(C * n, dtype=int), -lin.w.reshape(-1)))
    r_all = np.concatenate([b[0] for b in blocks])
    c_all = np.concatenate([b[1] for b in blocks])
    v_all = np.concatenate([b[2] for b in blocks])
    keep = v_all != 0.0
    return sp.csr_matrix((v_all[keep], (r_all[keep], c_all[keep])), shape=(C * n, layout.size))


def family_rows(
    layout: Layout,
    trajectory: Trajectory,
    payload_kg: float,
    lin: Linearisation,
    actuators: ActuatorModel,
    points: CheckPoints,
) -> list[tuple[sp.csr_matrix, np.ndarray]]:
    """The linearised rows of the actuators' trajectory families (torque rate, power, RMS;
    :class:`loadcap.limits.TrajectoryLimit`), one ``(G, h)`` per family; none for a plain
    actuator model."""
    families = getattr(actuators, "trajectory_limits", None)
    if not families:
        return []
    v = points.states(trajectory)[1]
    tau_map, v_map = drive_torque_map(layout, lin, points, actuators.viscous)
    state = actuators.state(points.t, lin.tau - payload_kg * lin.w, lin.w, v, nodes=layout.nodes)
    lp = LPContext(
        layout, points, state, payload_kg, tau_map, v_map, layout.restoration, lin, trajectory.a
    )
    return [fam.lp_rows(lp) for fam in families]


def build_lp(
    layout: Layout,
    trajectory: Trajectory,
    payload_kg: float,
    lin: Linearisation,
    actuators: ActuatorModel,
    boundary: Boundary,
    trust: TrustRegion,
    weights: tuple[np.ndarray, np.ndarray] | None = None,
    fixed_payload: bool = False,
    step_penalty: float = 0.0,
    points: CheckPoints | None = None,
    proximal: float = 0.0,
    holding: tuple[np.ndarray, np.ndarray] | None = None,
) -> Problem:
    """Assemble the LP in the step ``d`` about ``(trajectory, payload_kg)``.

    Parameters
    ----------
    layout : Layout
    trajectory : Trajectory
        Current iterate (its scheme is the LP's).
    payload_kg : float
        Current payload ``m^0``.
    lin : Linearisation
        Torques and derivatives at the nodes with ``m^0``.
    actuators : ActuatorModel
    boundary : Boundary
    trust : TrustRegion
    weights : ((n,), (n,)) arrays, optional
        ``W_q, W_v`` of the soft terminal (``layout.soft``).
    fixed_payload : bool
        Keep ``dm = 0`` (restoration at zero payload).
    step_penalty : float
        Price (objective units) of each ``u_j >= |da_j| / S_a`` (``layout.damped``): an
        l1 damping of the step that keeps the LP from throwing every acceleration to a
        corner of the trust box for a negligible gain.
    points : CheckPoints, optional
        Where the actuator rows apply (default: the nodes); ``lin`` is evaluated there.
    proximal : float
        Weight ``sigma`` of a proximal term ``sigma/2 sum (d_j / S_j)^2`` on the scaled
        step of the positions, rates and accelerations (0, the default: a pure LP with
        ``P = 0``).  It makes the subproblem a QP that prefers short steps along
        directions of little gain; at a stationary point the step and the term vanish.
    holding : ((P, r, n), (P, r, n)) arrays, optional
        ``g, s`` of the poses where the payload is held at rest
        (:func:`loadcap.holding.holding_coefficients`): rows ``s dm <= 1 - g - s m^0`` on
        the mass column alone (exact: the poses are fixed).

    The trajectory families of a :class:`~loadcap.limits.DriveTrain` (torque rate, power,
    RMS torque) add their linearised rows (:func:`family_rows`).

    Returns
    -------
    qpsolvers.Problem
        ``min q^T d`` s.t. ``G d <= h``, ``A d = b``, ``lb <= d <= ub`` with ``P = 0``.
    """
    K, n = layout.nodes, layout.n
    x0 = layout.pack(trajectory, payload_kg)
    h_step = trajectory.step

    # objective
    c = np.zeros(layout.size)
    if layout.restoration:
        c[layout.s_start : layout.s_start + layout.slack_block] = 1.0 / layout.slack_block
    else:
        c[0] = -1.0
    if layout.soft:
        assert weights is not None
        c[layout.e_start : layout.e_start + n] = weights[0]
        c[layout.e_start + n : layout.e_start + 2 * n] = weights[1]

    # inequalities: actuators (+ soft terminal)
    if points is None:
        points = check_points(K, trajectory.duration, trajectory.scheme, midpoints=False)
    v_points = points.states(trajectory)[1]
    G_act, h_act, _ = actuator_rows(layout, lin, v_points, actuators, points)
    G_parts, h_parts = [G_act], [h_act]
    if layout.soft:
        idx = np.arange(n)
        for sign in (1.0, -1.0):
            for col_fn, value, target, e_off in (
                (layout.q, trajectory.q[-1], boundary.goal, 0),
                (layout.v, trajectory.v[-1], boundary.goal_velocity, n),
            ):
                rows = np.concatenate([idx, idx])
                cols = np.concatenate([col_fn(K - 1, idx), layout.e_start + e_off + idx])
                vals = np.concatenate([np.full(n, sign), -np.ones(n)])
                G_parts.append(sp.csr_matrix((vals, (rows, cols)), shape=(n, layout.size)))
                h_parts.append(-sign * (value - target))
    # q and v are quadratic between the trapezoid's nodes: the middle Bernstein control
    # points bound the ranges and the speed-only rows on the whole interval (exact rows;
    # they subsume the midpoint ranges, and euler's linear q needs only the nodes)
    for G_ctl, h_ctl in (
        range_control_rows(layout, trajectory, boundary),
        speed_control_rows(layout, trajectory, actuators),
    ):
        G_parts.append(G_ctl)
        h_parts.append(h_ctl)
    if holding is not None and holding[0].size:
        G_hold, h_hold = holding_rows(layout, payload_kg, *holding)
        G_parts.append(G_hold)
        h_parts.append(h_hold)
    for G_fam, h_fam in family_rows(layout, trajectory, payload_kg, lin, actuators, points):
        G_parts.append(G_fam)
        h_parts.append(h_fam)
    if layout.damped:
        j = np.arange(layout.block)
        a_cols = 1 + 2 * layout.block + j
        u_cols = layout.u_start + j
        for sign in (1.0, -1.0):
            rows = np.concatenate([j, j])
            cols = np.concatenate([a_cols, u_cols])
            vals = np.concatenate([np.full(j.size, sign), -_per_node(trust.a_scale, K, n)])
            G_parts.append(sp.csr_matrix((vals, (rows, cols)), shape=(j.size, layout.size)))
            h_parts.append(np.zeros(j.size))
        c[layout.u_start : layout.u_start + layout.block] = step_penalty
    G = sp.vstack(G_parts, format="csc")
    h = np.concatenate(h_parts)

    # equalities: scheme, start, hard goal
    E = scheme_rows(layout, h_step, trajectory.scheme)
    A_parts = [E]
    b_parts = [-(E @ x0)]
    if layout.torques:
        A_parts.append(torque_rows(layout, lin, points))
        b_parts.append(np.zeros(points.count * n))
    idx = np.arange(n)
    fixed = [
        (layout.q(0, idx), boundary.start - trajectory.q[0]),
        (layout.v(0, idx), boundary.start_velocity - trajectory.v[0]),
    ]
    if not layout.soft:
        fixed += [
            (layout.q(K - 1, idx), boundary.goal - trajectory.q[-1]),
            (layout.v(K - 1, idx), boundary.goal_velocity - trajectory.v[-1]),
        ]
    for cols, rhs in fixed:
        A_parts.append(sp.csr_matrix((np.ones(n), (idx, cols)), shape=(n, layout.size)))
        b_parts.append(rhs)
    A = sp.vstack(A_parts, format="csc")
    b = np.concatenate(b_parts)

    # bounds: trust region, ranges, signs
    lb = np.empty(layout.size)
    ub = np.empty(layout.size)
    sl = layout.slices()
    r = trust.radius
    dm_max = r * max(payload_kg, trust.m_scale)
    lb[0], ub[0] = (0.0, 0.0) if fixed_payload else (max(-payload_kg, -dm_max), dm_max)
    q_lo = np.tile(boundary.lower, K) - x0[sl["q"]]
    q_hi = np.tile(boundary.upper, K) - x0[sl["q"]]
    scales = (trust.q_scale, trust.v_scale, trust.a_scale)
    q_box, v_box, a_box = (r * _per_node(x, K, n) for x in scales)
    lb[sl["q"]] = np.maximum(q_lo, -q_box)
    ub[sl["q"]] = np.minimum(q_hi, q_box)
    # an iterate a hair outside a range (round-off) must still have a non-empty box
    ub[sl["q"]] = np.maximum(ub[sl["q"]], lb[sl["q"]])
    lb[sl["v"]], ub[sl["v"]] = -v_box, v_box
    lb[sl["a"]], ub[sl["a"]] = -a_box, a_box
    big = 1e6
    if layout.soft:
        lb[sl["e"]], ub[sl["e"]] = 0.0, big
    if layout.restoration:
        lb[sl["s"]], ub[sl["s"]] = 0.0, big
    if layout.damped:
        lb[sl["u"]], ub[sl["u"]] = 0.0, r
    if layout.torques:
        # torques follow from the state; a wide box only keeps every bound finite
        lb[sl["tau"]], ub[sl["tau"]] = -big, big
    if proximal > 0:
        diag = np.zeros(layout.size)
        for key, scale in (("q", trust.q_scale), ("v", trust.v_scale), ("a", trust.a_scale)):
            diag[sl[key]] = proximal / _per_node(scale, K, n) ** 2
        P = sp.diags(diag, format="csc")
    else:
        P = sp.csc_matrix((layout.size, layout.size))
    return Problem(P=P, q=c, G=G, h=h, A=A, b=b, lb=lb, ub=ub)
