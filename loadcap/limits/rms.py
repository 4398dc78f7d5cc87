r"""RMS (thermal) torque over the cycle per joint: ``sqrt(mean tau_m^2) <= T_rms`` (N m).

A drive's continuous rating bounds the root-mean-square torque over a repeated cycle: the
motion of ``t_f`` seconds and a dwell of ``t_d`` seconds at rest between repetitions, half
of it held at the start pose and half at the goal pose (a back-and-forth cell)::

    RMS_i^2 = ( int_0^{t_f} tau_m,i^2 dt + t_d/2 (tau_hold,start^2 + tau_hold,goal^2) )
              / (t_f + t_d)  <=  T_rms,i^2

with the drive torque ``tau_m = tau + b qdot + c sign(qdot)`` (at rest the sign that makes
``|tau_m|`` largest), the integral by the trapezoid rule on the samples (the nodes in the
LP and the closed-form payload, the dense grid in the verification).  The peak rating
stays in the actuator's rows: a peak and a continuous rating in the same actuator, the
RMS at most the peak (checked).

``RMS^2`` is convex in the torques; for a fixed motion it is a convex function of the
payload mass, so its feasible masses are an interval, found per joint by Brent's method and
written as the two tangent rows at its ends (exact: ``g + m s <= 1`` holds exactly on that
interval).  In the LP it is the gradient row about the iterate (a convex function's
linearisation: the exact check judges the step).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .base import (
    DriveState,
    LPContext,
    TrajectoryLimit,
    positive_rating,
    trapezoid_weights,
)


class RMSTorque(TrajectoryLimit):
    """``RMS(tau_m) <= rms_torque`` per joint over the motion and a dwell at rest.

    Parameters
    ----------
    rms_torque : (n,) array or number, N m
    n : int
    dwell_s : float, s
        Time at rest between repetitions (``>= 0``).
    joint_names : list of str, optional
    """

    name = "rms_torque"
    unit = "N m"

    def __init__(self, rms_torque, n: int, dwell_s: float = 0.0, joint_names=None) -> None:
        from ..errors import InputError

        self.rms = positive_rating(rms_torque, n, "rms_torque", joint_names)
        try:
            dwell = float(dwell_s)
        except (TypeError, ValueError):
            raise InputError(f"rms_dwell_s: {dwell_s!r} is not a number of seconds") from None
        if not (np.isfinite(dwell) and 0 <= dwell < 1e7):
            raise InputError(f"rms_dwell_s is {dwell!r}; it must be a finite number >= 0 (s)")
        self.dwell_s = dwell

    @property
    def limit(self) -> np.ndarray:
        return self.rms

    def to_dict(self) -> dict:
        d = {"rms_torque": self.rms.tolist()}
        if self.dwell_s:
            d["rms_dwell_s"] = self.dwell_s
        return d

    def check_at_rest(self, holds, duration: float, coulomb, joint_names=None) -> None:
        """Refuse a rating that holding still during the dwell alone exceeds, whatever the
        payload: ``min over m >= 0`` of the dwell's share of ``RMS^2`` above ``rms^2``.

        Parameters
        ----------
        holds : ((n,), (n,)) pairs
            ``(tau_robot, w)`` of holding still at the start and at the goal.
        duration : float, s
            The motion's ``t_f``.
        coulomb : (n,) array, N m

        Raises
        ------
        InputError
            Naming the joint, its rating and the RMS that holding needs.
        """
        from ..errors import InputError

        if self.dwell_s <= 0:
            return
        share = self.dwell_s / 2 / (duration + self.dwell_s)
        for i, rating in enumerate(self.rms):

            def f(m, i=i):
                return share * sum((abs(tau[i] + m * w[i]) + coulomb[i]) ** 2 for tau, w in holds)

            from scipy.optimize import minimize_scalar  # 0.6 s to import: only when used

            best = minimize_scalar(f, bounds=(0.0, 1e6), method="bounded")
            least = min(float(best.fun), f(0.0))
            if least > rating**2 * (1 + 1e-9):
                name = joint_names[i] if joint_names else f"{i + 1}"
                raise InputError(
                    f"rms_torque of joint {name!r} ({rating:.4g} N m) is below what holding the "
                    f"arm still during the {self.dwell_s:g} s dwell needs alone "
                    f"({np.sqrt(least):.4g} N m RMS over the cycle, with any payload); raise "
                    "it or shorten rms_dwell_s"
                )

    # ---------------------------------------------------------------- the mean square
    def _parts(self, state: DriveState):
        """Samples of the mean square: weights ``(S,)`` (s over the cycle time), smooth torque
        without payload and per kg ``(S, n)``, rates ``(S, n)`` (zero at the dwell)."""
        K = state.nodes
        t = state.t[:K]
        weights = [trapezoid_weights(t)]
        x_r = [state.tau_robot[:K] + state.viscous * state.v[:K]]
        x_w = [state.w[:K]]
        v = [state.v[:K]]
        if self.dwell_s > 0:
            for hold in (state.hold_start, state.hold_goal):
                if hold is None:
                    continue
                weights.append(np.array([self.dwell_s / 2]))
                x_r.append(hold[0][None])
                x_w.append(hold[1][None])
                v.append(np.zeros((1, state.v.shape[1])))
        cycle = (t[-1] - t[0]) + self.dwell_s
        return (
            np.concatenate(weights) / cycle,
            np.concatenate(x_r),
            np.concatenate(x_w),
            np.concatenate(v),
        )

    @staticmethod
    def _drive(x, v, c):
        sign = np.sign(v)
        worst = np.where(x == 0, 1.0, np.sign(x))
        return x + c * np.where(sign == 0, worst, sign)

    def mean_square(self, state: DriveState, payload_kg: float) -> np.ndarray:
        """``RMS^2`` per joint ``(n,)``, N^2 m^2."""
        wt, x_r, x_w, v = self._parts(state)
        tau_m = self._drive(x_r + payload_kg * x_w, v, state.coulomb)
        return wt @ tau_m**2

    def use(self, state: DriveState, payload_kg: float) -> np.ndarray:
        """``RMS / rms_torque`` per joint."""
        return np.sqrt(self.mean_square(state, payload_kg)) / self.rms

    def payload_rows(self, state: DriveState):
        wt, x_r, x_w, v = self._parts(state)
        n = x_r.shape[1]
        g = np.zeros((2, n))
        s = np.zeros((2, n))
        for i in range(n):
            cap = self.rms[i] ** 2
            c = state.coulomb[i]

            def f(m, i=i, c=c):
                return float(wt @ self._drive(x_r[:, i] + m * x_w[:, i], v[:, i], c) ** 2)

            def df(m, i=i, c=c):
                tau_m = self._drive(x_r[:, i] + m * x_w[:, i], v[:, i], c)
                return float(2 * wt @ (tau_m * x_w[:, i]))

            if not np.any(x_w[:, i] != 0):
                g[:, i] = f(0.0) / cap
                continue
            from scipy.optimize import brentq, minimize_scalar  # only when used

            best = minimize_scalar(f)
            m_best, f_best = float(best.x), float(best.fun)
            if f_best > cap:
                g[:, i] = f_best / cap  # no mass meets it
                continue
            for row, direction in ((0, 1.0), (1, -1.0)):
                span = max(1.0, abs(m_best))
                while f(m_best + direction * span) <= cap and span < 1e12:
                    span *= 2
                if span >= 1e12:
                    g[row, i] = -np.inf  # no bound on this side
                    continue
                ends = sorted((m_best, m_best + direction * span))
                root = brentq(lambda m, cap=cap: f(m) - cap, *ends, xtol=1e-12, rtol=1e-13)
                s[row, i] = df(root) / cap
                g[row, i] = 1.0 - s[row, i] * root
        return g, s

    def lp_rows(self, lp: LPContext):
        layout, state = lp.layout, lp.state
        n, K = layout.n, layout.nodes
        m0 = lp.payload_kg
        t = state.t[:K]
        cycle = (t[-1] - t[0]) + self.dwell_s
        wt = trapezoid_weights(t) / cycle
        tau_m = self._drive(state.smooth_torque(m0)[:K], state.v[:K], state.coulomb)  # (K, n)
        ms = wt @ tau_m**2
        # d RMS^2 = sum_k 2 wt_k tau_m,k d tau_s,k  (+ the dwell's, on the mass column)
        coef = (2 * wt[:, None] * tau_m / self.rms**2).reshape(-1)  # (K n,)
        T = lp.tau_map[: K * n]
        rows = (
            sp.csr_matrix((coef, (np.tile(np.arange(n), K), np.arange(K * n))), shape=(n, K * n))
            @ T
        )
        rows = rows.tolil()
        if self.dwell_s > 0 and lp.lin is not None and lp.a_nodes is not None:
            for node in (0, K - 1):
                hold = lp.lin.tau[node] - lp.lin.dtau_da[node] @ lp.a_nodes[node]
                hold_m = self._drive(hold, np.zeros(n), state.coulomb)
                ms = ms + (self.dwell_s / 2 / cycle) * hold_m**2
                dm = 2 * (self.dwell_s / 2 / cycle) * hold_m * lp.lin.w[node] / self.rms**2
                for i in range(n):
                    rows[i, 0] = rows[i, 0] + dm[i]
        use0 = ms / self.rms**2
        return rows.tocsr(), np.maximum(1.0 - use0, 0.0)
