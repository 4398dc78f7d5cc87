r"""Torque-rate limit per joint: ``|d tau_m / dt| <= R`` (N m/s).

A drive cannot change its torque instantly (current rise time, gearbox compliance).  The
rate is the difference quotient of the drive torque without its Coulomb term,
``tau_s = tau + b qdot`` (the Coulomb term's flip at a speed reversal is left out: it is the
friction's, not the motor's), between consecutive check points in time order (the nodes,
and the interval midpoints when the limits are checked there, ``midpoint_limits``)::

    -1 <= (tau_s,j+1 - tau_s,j) / (R (t_j+1 - t_j)) <= 1

Between the check points the torque is not linear (``M(q)`` and the velocity terms vary
along the interval): the dense grid of the verification measures the slope there, and may
find it above the limit where the check points' quotients hold (an ``O(h)`` gap; on a UR5
wrist 24 % at 117 nodes with nodes only), which it then reports.

*From rest*: before a motion that starts at rest the drive holds the arm, with the
holding torque ``tau_hold = tau(q_0, 0, 0)``; so the torque at ``t = 0`` must start from it.
The LP keeps the jump ``tau_s,0 - tau_hold`` at zero (at rest it is ``M(q_0) a_0``, so the
motion starts with zero acceleration), and the same at a goal reached at rest; the
closed-form payload and the dense check count a jump of at most ``R h`` (the rate over one
step ``h`` of their grid) as within the limit.

The rows are linear in the torques, so in the payload mass they are exact; in the LP they
are the linearised torques' differences.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .base import (
    DriveState,
    LPContext,
    TrajectoryLimit,
    at_rest,
    positive_rating,
    stack_rows,
    two_sided,
)


class TorqueRate(TrajectoryLimit):
    """``|d tau_m / dt| <= max_torque_rate`` per joint.

    Parameters
    ----------
    max_torque_rate : (n,) array or number, N m/s
    n : int
    joint_names : list of str, optional
    """

    name = "max_torque_rate"
    unit = "N m/s"

    def __init__(self, max_torque_rate, n: int, joint_names=None) -> None:
        self.rate = positive_rating(max_torque_rate, n, "max_torque_rate", joint_names)

    @property
    def limit(self) -> np.ndarray:
        return self.rate

    def _rows(self, state: DriveState):
        """``(g, s)`` per step between time-ordered samples and per held end, unsigned,
        ``(X, n)``."""
        order = np.argsort(state.t, kind="stable")
        t = state.t[order]
        dt = np.diff(t)[:, None]
        smooth_r = (state.tau_robot + state.viscous * state.v)[order]
        w = state.w[order]
        g = [np.diff(smooth_r, axis=0) / (self.rate * dt)]
        s = [np.diff(w, axis=0) / (self.rate * dt)]
        M = t.size
        for hold, j, step in (
            (state.hold_start, 0, dt[0] if M > 1 else None),
            (state.hold_goal, M - 1, dt[-1] if M > 1 else None),
        ):
            if hold is None or step is None:
                continue
            g.append(((smooth_r[j] - hold[0]) / (self.rate * step))[None])
            s.append(((w[j] - hold[1]) / (self.rate * step))[None])
        return np.concatenate(g), np.concatenate(s)

    def payload_rows(self, state: DriveState):
        g, s = self._rows(state)
        return np.concatenate([g, -g]), np.concatenate([s, -s])

    def use(self, state: DriveState, payload_kg: float) -> np.ndarray:
        g, s = self._rows(state)
        return np.abs(g + payload_kg * s).max(axis=0)

    def lp_rows(self, lp: LPContext):
        layout, state = lp.layout, lp.state
        n, K = layout.n, layout.nodes
        C = state.t.size
        if K < 2:
            return sp.csr_matrix((0, layout.size)), np.zeros(0)
        # every check point in time order (nodes and midpoints)
        order = np.argsort(state.t, kind="stable")
        dt = np.diff(state.t[order])
        scale = 1.0 / (self.rate[None, :] * dt[:, None])  # (C-1, n)
        i = np.arange(n)
        rows = np.repeat(np.arange(C - 1), n) * n + np.tile(i, C - 1)
        later = (order[1:, None] * n + i[None, :]).reshape(-1)
        earlier = (order[:-1, None] * n + i[None, :]).reshape(-1)
        diff = sp.csr_matrix(
            (
                np.concatenate([np.ones(rows.size), -np.ones(rows.size)]),
                (np.concatenate([rows, rows]), np.concatenate([later, earlier])),
            ),
            shape=((C - 1) * n, C * n),
        )
        G = sp.diags(scale.reshape(-1)) @ diff @ lp.tau_map
        smooth = state.smooth_torque(lp.payload_kg)[order]
        use0 = (np.diff(smooth, axis=0) * scale).reshape(-1)
        parts = [two_sided(G.tocsr(), use0, 1.0)]
        # a held end: the torque at t = 0 (t_f) is the holding torque, M a = 0 there
        for node, step in ((0, dt[0]), (K - 1, dt[-1])):
            if not at_rest(state.v[node]) or lp.lin is None:
                continue
            idx = np.arange(node * n, node * n + n)
            # the holding torque moves with the mass as the node's does: no mass column
            w0 = sp.csr_matrix(
                (lp.lin.w[node], (np.arange(n), np.zeros(n, dtype=int))), shape=(n, layout.size)
            )
            row = lp.tau_map[idx] - w0
            scale_end = 1.0 / (self.rate * step)
            jump = lp.lin.dtau_da[node] @ lp.a_nodes[node]
            parts.append(
                two_sided((sp.diags(scale_end) @ row).tocsr(), jump * scale_end, 0.0, clip=False)
            )
        return stack_rows(parts, layout.size)
