r"""The second-order phase: primal-dual interior-point Newton steps with the exact Hessian.

Successive LP converges linearly at an optimum that is not a vertex, and on near-critical
motions (a fast UR10 transfer whose payload is ~1 kg) each LP moves the active set a little
along a curved ridge of the feasible set.  Once the LP phase has found a feasible
trajectory, this phase finishes with Newton steps on the perturbed KKT conditions of

.. math::

    \min_d\; -d_m - \mu \sum_r \log s_r(d), \qquad s_r(d) = 1 + \epsilon - g_r(x^0 + d),
    \qquad A d = b

where ``g_r`` are all limit rows (actuator rows at the check points, with the nonlinear
inverse dynamics; the linear rows: joint ranges, control points, holding rows, ``m >= 0``),
``A d = b`` the scheme and the boundary equations (linear: they hold exactly on every
iterate), and ``epsilon`` a shift of :data:`SHIFT` that makes the LP's iterate (which sits
*on* its active limits) strictly interior.  With slacks kept primal-feasible
(``s = 1 + eps - g`` exactly) and multipliers ``z``, one Newton step solves

.. math::

    \begin{pmatrix} H_L + J^T \Sigma J + \delta D & A^T \\ A & -\varepsilon I \end{pmatrix}
    \begin{pmatrix} \Delta \\ y \end{pmatrix} =
    \begin{pmatrix} e_m - J^T (\mu / s) \\ b - A d \end{pmatrix},
    \qquad z^+ = \mu / s + \Sigma J \Delta

with ``Sigma = diag(z / s)`` and ``H_L = sum_c lam_c nabla^2 tau_c`` the Hessian of the
Lagrangian (:mod:`loadcap.dynamics.second_order`, the payload-state coupling included;
``lam_{c,i} = sum_r z_{c,r,i} c_tau / rhs``).  ``delta`` grows until the step descends the
barrier merit ``-m - mu sum log s``; a backtracking line search keeps every ``s`` positive
(fraction to the boundary 0.995) and asks for Armijo decrease; ``mu`` falls superlinearly
(``mu <- min(mu / 5, mu^1.5)``) once the barrier problem is solved to ``10 mu``
(Nocedal & Wright, ch. 19; IPOPT's update).  Every iterate is strictly feasible, so the
answer is the closed-form payload of the last trajectory with the exact limits
(:func:`loadcap.capacity.carried_at`), judged by the loop like any other step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .eqp import BIG, build_eqp, lagrangian_hessian_columns, torque_multipliers
from .trajectory import CheckPoints, Trajectory
from .transcription import actuator_rows

#: shift of every actuator limit (limit use) that makes the LP's iterate strictly interior;
#: below the loop's violation tolerance (1e-6), so that the last trajectory carries its
#: payload within the tolerance (rows whose use falls with the payload forbid taking the
#: shift back by lowering the payload)
SHIFT = 1e-8
#: shift of the linear rows (joint ranges, control points: rad, rad/s; holding rows), within
#: the loop's violation tolerance so that the last trajectory is feasible as it stands
LINEAR_SHIFT = 1e-7
#: initial barrier parameter, kg (the objective's unit): measured, 1e-3 kg solves both the
#: seed task (86 kg) and a near-critical UR10 transfer (1 kg), where 1e-6 relative to the
#: payload stalls the second and 1e-3 relative the first
MU0 = 1e-3
#: the barrier parameter falls tenfold each time its problem is solved (a larger cut, as
#: IPOPT's mu^1.5, stalled a UR5 transfer: the next barrier problem was too far away)
MU_FACTOR = 0.1
#: fraction to the boundary
TAU = 0.995


@dataclass
class InteriorOutcome:
    """What the phase ends with.

    Attributes
    ----------
    trajectory : Trajectory
        The last iterate.
    payload_kg : float
        Its payload in the barrier problem (before the exact closed form).
    iterations : int
        Newton steps taken.
    ending : str
        How the phase ended: ``"converged"`` (``mu`` at its floor and the KKT error within
        it), ``"out of steps"``, ``"out of time"``, ``"no acceptable step"``, ``"singular"``
        or ``"start not interior"``.
    trace : list of dict
        Per step: ``mu``, ``payload_kg``, ``alpha``, ``delta``, ``kkt``, ``time_s``.
    """

    trajectory: Trajectory
    payload_kg: float
    iterations: int
    ending: str
    trace: list = field(default_factory=list)


class InteriorPoint:
    """The phase for one grid: see the module docstring.

    Parameters
    ----------
    dynamics : PinocchioDynamics
    actuators : ActuatorModel
    boundary : Boundary
    points : CheckPoints
        Where the actuator rows apply (nodes and midpoints).
    holding : ((P, r, n), (P, r, n)) arrays or None
        Rows of holding the payload at rest (:mod:`loadcap.holding`).
    scales : (S_q, S_v, S_a, S_m)
        The loop's trust scales (rad, rad/s, rad/s^2, kg): ``D`` of the regularisation.
    """

    def __init__(self, dynamics, actuators, boundary, points: CheckPoints, holding, scales):
        self.dynamics = dynamics
        self.actuators = actuators
        self.boundary = boundary
        self.points = points
        self.holding = holding
        self.scales = scales
        c_tau, c_v, rhs = actuators.inequalities()
        self.ct = c_tau / rhs
        self.cv = c_v / rhs

    # ------------------------------------------------------------------ set-up
    def _setup(self, trajectory: Trajectory, payload_kg: float) -> None:
        """Fix the linear parts (equalities, linear rows, bounds) about the start."""
        points = self.points
        lin = self.dynamics.linearise(*points.states(trajectory), payload_kg)
        system, layout = build_eqp(
            trajectory, payload_kg, lin, self.actuators, self.boundary, points, self.holding
        )
        self.layout = layout
        self.x0 = layout.pack(trajectory, payload_kg)
        self.t = trajectory.t.copy()
        self.scheme = trajectory.scheme
        self.n_act = points.count * self.ct.size
        N = layout.size
        eye = sp.identity(N, format="csr")
        finite_up = np.flatnonzero(system.ub < 0.5 * BIG)
        finite_lo = np.flatnonzero(system.lb > -0.5 * BIG)
        self.G_lin = sp.vstack(
            [system.G[self.n_act :], eye[finite_up], -eye[finite_lo]], format="csr"
        )
        self.h_lin = np.concatenate(
            [system.h[self.n_act :], system.ub[finite_up], -system.lb[finite_lo]]
        )
        self.A = system.A.tocsr()
        self.b = system.b.copy()
        q_scale, v_scale, a_scale, m_scale = self.scales
        K, n = layout.nodes, layout.n
        self.inv_scale2 = np.concatenate(
            [
                [1.0 / m_scale**2],
                np.full(K * n, 1.0 / q_scale**2),
                np.full(K * n, 1.0 / v_scale**2),
                np.full(K * n, 1.0 / a_scale**2),
            ]
        )

    def trajectory_of(self, d: np.ndarray) -> tuple[Trajectory, float]:
        """The iterate ``x^0 + d`` as a trajectory and its payload (kg)."""
        layout = self.layout
        x = self.x0 + d
        sl = layout.slices()
        shape = (layout.nodes, layout.n)
        traj = Trajectory(
            self.t.copy(),
            x[sl["q"]].reshape(shape),
            x[sl["v"]].reshape(shape),
            x[sl["a"]].reshape(shape),
            self.scheme,
        )
        return traj, float(x[0])

    def slacks(self, d: np.ndarray) -> np.ndarray:
        """``s = 1 + eps - g`` of every row at ``x^0 + d`` (actuator rows first)."""
        traj, m = self.trajectory_of(d)
        q, v, a = self.points.states(traj)
        tau = self.dynamics.inverse_dynamics(q, v, a, m)
        use = self.ct[None] * tau[:, None, :] + self.cv[None] * v[:, None, :]
        s_act = 1.0 - use.reshape(-1)
        s_lin = self.h_lin - self.G_lin @ d
        return np.concatenate([s_act, s_lin]) + self.shift

    def jacobian(self, d: np.ndarray):
        """``(J, lin, states)``: rows' derivatives ``dg/dd`` at ``x^0 + d`` and the
        linearisation there."""
        traj, m = self.trajectory_of(d)
        states = self.points.states(traj)
        lin = self.dynamics.linearise(*states, m)
        G_act, _, _ = actuator_rows(self.layout, lin, states[1], self.actuators, self.points)
        return sp.vstack([G_act, self.G_lin], format="csr"), lin, states, m

    # ------------------------------------------------------------------ the phase
    def run(
        self,
        trajectory: Trajectory,
        payload_kg: float,
        max_steps: int = 60,
        time_limit_s: float = math.inf,
        mu_floor: float = 1e-10,
        duals: np.ndarray | None = None,
        mu_start: float = MU0,
    ) -> InteriorOutcome:
        """Newton steps from ``(trajectory, payload_kg)`` (feasible, e.g. an LP iterate).

        Parameters
        ----------
        trajectory : Trajectory
        payload_kg : float
        max_steps : int
        time_limit_s : float, s
        mu_floor : float
            Smallest barrier parameter, relative to ``max(1 kg, m)``.
        mu_start : float
            First barrier parameter, kg.
        duals : (C r n,) array, optional
            Multipliers of the actuator rows (an LP's duals about the same trajectory):
            the first Hessian's estimate (else ``mu / s``).
        """
        clock = time.perf_counter()
        self._setup(trajectory, payload_kg)
        N = self.layout.size
        d = np.zeros(N)
        self.shift = 0.0
        s0 = self.slacks(d)
        # each row shifted just enough to make the start strictly interior
        base = np.concatenate(
            [np.full(self.n_act, SHIFT), np.full(s0.size - self.n_act, LINEAR_SHIFT)]
        )
        self.shift = base + np.maximum(-s0, 0.0)
        s = self.slacks(d)
        if np.any(s <= 0):
            return InteriorOutcome(trajectory, payload_kg, 0, "start not interior")
        scale_m = max(1.0, payload_kg)
        mu = mu_start
        floor = mu_floor * scale_m
        z = mu / s
        if duals is not None:
            z[: self.n_act] = np.maximum(z[: self.n_act], duals[: self.n_act])
        y = np.zeros(self.A.shape[0])
        delta = 1e-8
        trace = []
        ending = "out of steps"
        grad_f = np.zeros(N)
        grad_f[0] = -1.0
        for _ in range(max_steps):
            if time.perf_counter() - clock > time_limit_s:
                ending = "out of time"
                break
            J, lin, states, m = self.jacobian(d)
            lam = torque_multipliers(
                z[: self.n_act], np.arange(self.n_act), self.n_act, self.ct, self.points.count
            )
            H = lagrangian_hessian_columns(
                self.dynamics, self.layout, self.points, states, lam, m
            )
            sigma = z / s
            W = (H + J.T @ sp.diags(sigma) @ J).tocsc()
            rhs_x = -grad_f - J.T @ (mu / s)
            rhs_y = self.b - self.A @ d
            solved = self._newton(W, rhs_x, rhs_y, delta, grad_f, J, s, mu, scale_m)
            if solved is None:
                ending = "singular"
                break
            dx, y_new, delta, lu = solved
            alpha, fraction, d_new, s_new = self._line_search(d, dx, s, mu, J, grad_f, sigma, lu)
            if alpha == 0.0:
                ending = "no acceptable step"
                break
            z_plus = mu / s + sigma * (J @ dx)
            alpha_z = _fraction_to_boundary(z, z_plus - z)
            z = np.maximum(z + alpha_z * (z_plus - z), 1e-20)
            d, s, y = d_new, s_new, y_new
            # KKT error of the barrier problem, and the mu update
            dual = grad_f + self.A.T @ y + J.T @ z  # J of the step's start: an estimate
            kkt = max(
                float(np.max(np.abs(dual) * np.sqrt(1.0 / self.inv_scale2))) / scale_m,
                float(np.max(np.abs(z * s - mu))) / scale_m,
            )
            trace.append(
                {
                    "mu": mu,
                    "payload_kg": float(self.x0[0] + d[0]),
                    "alpha": alpha,
                    "delta": delta,
                    "kkt": kkt,
                    "fraction": fraction,
                    "time_s": time.perf_counter() - clock,
                }
            )
            if kkt <= 10.0 * mu / scale_m:
                if mu <= floor:
                    ending = "converged"
                    break
                mu = max(floor, MU_FACTOR * mu)
            delta = max(1e-8, delta / 3.0)
        traj, m = self.trajectory_of(d)
        return InteriorOutcome(traj, m, len(trace), ending, trace)

    def _newton(self, W, rhs_x, rhs_y, delta, grad_f, J, s, mu, scale_m):
        """Solve the reduced KKT system; grow ``delta`` until the step descends the barrier
        merit.  Returns ``(dx, y, delta, factorisation)`` or None."""
        N = W.shape[0]
        n_eq = self.A.shape[0]
        grad_phi = grad_f + J.T @ (mu / s)
        for _ in range(12):
            reg = sp.diags(delta * scale_m * self.inv_scale2)
            K = sp.bmat(
                [[W + reg, self.A.T], [self.A, -1e-12 * sp.identity(n_eq)]], format="csc"
            )
            try:
                lu = spla.splu(K, permc_spec="COLAMD")
                sol = lu.solve(np.concatenate([rhs_x, rhs_y]))
            except RuntimeError:
                delta = max(10.0 * delta, 1e-6)
                continue
            if not np.all(np.isfinite(sol)):
                delta = max(10.0 * delta, 1e-6)
                continue
            dx = sol[:N]
            if grad_phi @ dx < 0 or np.max(np.abs(dx)) == 0.0:
                return dx, sol[N:], delta, lu
            delta = max(10.0 * delta, 1e-6)
        return None

    def _line_search(self, d, dx, s, mu, J, grad_f, sigma, lu):
        """Backtracking on the barrier merit with every slack kept positive; when the
        first trial fails, one second-order correction (the slacks' curvature error at the
        trial, fed back through the same factorisation ``lu``) is tried first.  Returns
        ``(alpha, linearised fraction to the boundary, d, s)`` (``alpha = 0``: no step)."""
        Jdx = J @ dx
        # linearised fraction to the boundary, then check the true slacks
        alpha = fraction = _fraction_to_boundary(s, -Jdx)
        phi0 = float(grad_f @ d - mu * np.sum(np.log(s)))
        slope = float(grad_f @ dx + mu * np.sum(Jdx / s))
        corrected = self._second_order_correction(d, dx, s, mu, J, grad_f, sigma, alpha, lu)
        if corrected is not None:
            d_new, s_new, phi = corrected
            if phi <= phi0 + 1e-4 * alpha * slope:
                return alpha, fraction, d_new, s_new
        for _ in range(20):
            d_new = d + alpha * dx
            s_new = self.slacks(d_new)
            if np.all(s_new > 1e-3 * (1.0 - TAU) * s):
                phi = float(grad_f @ d_new - mu * np.sum(np.log(s_new)))
                if phi <= phi0 + 1e-4 * alpha * slope:
                    return alpha, fraction, d_new, s_new
            alpha *= 0.5
        return 0.0, fraction, d, s

    def _second_order_correction(self, d, dx, s, mu, J, grad_f, sigma, alpha, lu):
        """``alpha dx`` plus the correction that brings the true slacks at the trial back to
        their linear prediction: ``(H + J^T Sigma J) c = -J^T Sigma e``, ``A c = 0``, with
        ``e`` the prediction minus the true slacks; None when it does not apply."""
        trial = d + alpha * dx
        s_trial = self.slacks(trial)
        predicted = s - alpha * (J @ dx)
        if np.all(s_trial > 1e-3 * (1.0 - TAU) * s):
            return None  # the plain step keeps the slacks: no correction needed
        e = predicted - s_trial
        rhs = np.concatenate([-(J.T @ (sigma * e)), np.zeros(self.A.shape[0])])
        correction = lu.solve(rhs)[: d.size]
        d_new = trial + correction
        s_new = self.slacks(d_new)
        if not np.all(s_new > 1e-3 * (1.0 - TAU) * s):
            return None
        return d_new, s_new, float(grad_f @ d_new - mu * np.sum(np.log(s_new)))


def _fraction_to_boundary(x: np.ndarray, dx: np.ndarray) -> float:
    """Largest ``alpha <= 1`` with ``x + alpha dx >= (1 - TAU) x`` (``x > 0``)."""
    falling = dx < 0
    if not falling.any():
        return 1.0
    return float(min(1.0, np.min(-TAU * x[falling] / dx[falling])))

