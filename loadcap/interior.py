r"""The second-order phase: primal-dual interior-point Newton steps with the exact Hessian.

Successive LP converges linearly at an optimum that is not a vertex, and on near-critical
motions (a fast UR10 transfer whose payload is ~1 kg) each LP moves the active set a little
along a curved ridge of the feasible set.  Once the LP phase has found a feasible
trajectory, this phase finishes with Newton steps on the perturbed KKT conditions of

.. math::

    \min_{d, s}\; -d_m + \frac{\rho}{2} \max(1, m) \|d / S\|^2
    + \frac{w}{2} \max(1, m) \|\Delta d_a / S_a\|^2 - \mu \sum_r \log s_r
    \quad\text{s.t.}\quad
    c_r = g_r(x^0 + d) + s_r - 1 - \epsilon_r = 0, \qquad A d = b

where ``g_r`` are all limit rows (actuator rows at the check points, with the nonlinear
inverse dynamics; the linear rows: joint ranges, control points, holding rows, ``m >= 0``),
``A d = b`` the scheme and the boundary equations (linear: they hold exactly on every
iterate), ``rho`` (:data:`PROXIMAL`) a proximal weight on the step from the start in the trust
scales ``S``, ``w`` (the ``interior_smoothing`` setting) a second one on the step's changes of
the accelerations between consecutive nodes (``Delta d_a``, :func:`acceleration_differences`;
see :class:`InteriorPoint` for why), and ``epsilon`` a shift of :data:`SHIFT` that makes the
LP's iterate (which sits *on* its active limits) strictly interior.  The slacks ``s`` are
variables of their own (Nocedal & Wright, ch. 19; IPOPT): the first ones are centred on the
LP's duals (``s = max(true slack, mu / z)``), so the start may exceed a row by ``mu / z`` and
the steps take it back, instead of creeping away from the boundary.  With multipliers ``z``
one Newton step solves

.. math::

    \begin{pmatrix} H_L + (\rho + \delta) D + W + J^T \Sigma J & A^T \\ A & -\varepsilon I
    \end{pmatrix}
    \begin{pmatrix} \Delta \\ y \end{pmatrix} =
    \begin{pmatrix} e_m - (\rho D + W) d - J^T (\mu / s + \Sigma c) \\ b - A d \end{pmatrix},
    \qquad \Delta s = -c - J \Delta, \qquad \Delta z = \mu / s - z - \Sigma \Delta s

with ``Sigma = diag(z / s)``, ``D = max(1, m) diag(1 / S^2)``,
``W = w max(1, m) Delta^T Delta / S_a^2`` and
``H_L = sum_c lam_c nabla^2 tau_c`` the Hessian of the Lagrangian
(:mod:`loadcap.dynamics.second_order`, the payload-state coupling included;
``lam_{c,i} = sum_r z_{c,r,i} c_tau / rhs``), the matrix assembled on one pattern for the
whole phase (:mod:`loadcap.newton_matrix`).  ``delta`` grows until the step has positive
curvature.  The step length comes from IPOPT's filter line search (Waechter & Biegler 2006:
a trial is taken when it lowers the infeasibility ``||c||_1`` or the barrier objective
enough and no earlier pair dominates it; Armijo on the objective once nearly feasible),
from the fraction to the boundary (0.995) of ``s`` and ``z``, with one second-order
correction of the rows' curvature; before it, the step is corrected once by Mehrotra's term
(the predicted ``ds dz`` kept in the complementarity, :data:`CORRECTOR`); a slack below
its row's true slack is reset up to it.  ``mu`` falls tenfold once its barrier problem is
solved to ``10 mu`` (a hundredfold near its end, :data:`MU_LATE`).  The answer is the
closed-form payload of the last trajectory with the exact limits
(:func:`loadcap.capacity.carried_at`), judged by the loop like any other step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .dynamics.second_order import lagrangian_hessian, payload_gradient
from .eqp import BIG, build_eqp, torque_multipliers
from .kkt import time_order
from .newton_matrix import (
    NewtonPattern,
    RowJacobian,
    actuator_blocks,
    extended_stencil,
    lagrangian_blocks,
)
from .trajectory import CheckPoints, Trajectory, integrate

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
#: ... and a hundredfold once it is at most MU_LATE of the payload scale: there the active
#: set has settled and each stage took 2-4 full Newton steps, so two decades a stage cost
#: little more than one (a superlinear decrease, as IPOPT's mu^1.5 near its end).  Measured,
#: 14 cases (benchmark rows, arms outside robots/), final-phase Newton steps: the same or
#: fewer on all but one phase (xArm7 39 -> 40): classic UR5 38 -> 34, Panda 42 -> 40, Panda
#: lift 30 -> 28, UR10 fast 42 -> 40, Talos arm 53 + 54 + 43 -> 50 + 48 + 40; payloads equal
#: to 1e-4 kg
MU_LATE = 1e-6
MU_FACTOR_LATE = 0.01
#: smallest regularisation (relative to the payload and the trust scales)
DELTA_FLOOR = 1e-10
#: weight of the proximal term (relative to the payload and the trust scales) in the phase's
#: objective.  Directions that no row near its limit restrains (a light wrist's accelerations)
#: have almost no curvature; the regularisation alone (in the Newton matrix, not in the
#: gradient) makes the step an inexact Newton step there, converging linearly (a UR5 transfer's
#: last barrier stages crept for 20-40 steps each, with steps of 20-270 trust scales).  In the
#: objective as well, the step is Newton's for a (slightly) different problem: measured UR5
#: transfer 80 steps (out of steps) -> 69 (converged), Panda transfer 64 -> 53, at a payload
#: cost of ``rho/2 |d/S|^2`` relative at most (measured 4e-6 and 2e-5 of the payload; 1e-9 cost
#: 8e-5 and 1e-8 4e-4)
PROXIMAL = 1e-10
#: a step whose fraction to the boundary is below this grows the regularisation tenfold
#: (from at least 1e-8, at most DELTA_MAX)
SHORT_STEP = 0.1
DELTA_MAX = 1e-2
#: fraction to the boundary
TAU = 0.995
#: largest first slack of a row the LP holds active with a negligible dual (limit use): the
#: start may exceed such a row by this much, the steps take it back
PUSH = 1e-2
#: a barrier problem is solved when its KKT error is within this factor of mu
KKT_FACTOR = 10.0
#: rows' excess over their limits (limit use) that a barrier stage tolerates: a flat direction
#: (a light wrist) drifts under the regularisation and leaves a curvature residual of this order
PRIMAL_TOL = 1e-7
#: the phase stops ("stalled") when STALL_STEPS steps raised the payload by less than
#: STALL_GAIN of the payload scale (measured: a UR5 transfer whose last wrist is free drifts
#: for 30 steps at 1e-7 of the payload a step)
STALL_STEPS = 10
STALL_GAIN = 1e-6
#: multipliers are kept within this factor of the primal-dual centre ``mu / s``
KAPPA_SIGMA = 1e10
#: the phase asks whether its trajectory carries the payload bound (``carries_bound``, a
#: closed-form evaluation) once its own payload is within this fraction of the bound
BOUND_GATE = 1e-3
#: the Hessian's position sweep takes forward differences at every step
#: (:func:`~loadcap.dynamics.second_order.lagrangian_hessian`: ``n`` RNEA-derivative calls a
#: check point, the linearisation being their base point, instead of ``2 n``; ~1e-7 of the
#: block's scale instead of ~1e-10).  The KKT error is measured with exact first derivatives,
#: so the Hessian's error changes only the step, by ~1e-7 of it: a contraction far below the
#: barrier stages' (``mu / 10``, ``mu / 100``).  The phase used to keep the central differences once
#: ``mu`` fell below 1e-7 of the payload scale; measured against that, 14 cases (the
#: benchmark's 8 motion-limited rows, 6 tasks on arms outside robots/): the same Newton steps
#: on every phase, payloads equal to 1e-4 kg; on the classic xArm7 transfer its 22 late
#: Hessians took 35 ms each against 12.5 ms forward (0.5 s of its 6.9 s in the phase)
FORWARD_HESSIAN = True
#: sufficient decrease of the barrier objective (Armijo)
ARMIJO = 1e-4
#: the filter's margins (IPOPT's gamma_theta = gamma_phi)
GAMMA = 1e-5
#: each Newton step is corrected once for its complementarity's second-order term
#: (Mehrotra's corrector, at the monotone rule's mu: :meth:`InteriorPoint._corrected`), one
#: more back-substitution a step.  Measured, 14 cases (the benchmark's 8 motion-limited rows,
#: 6 tasks on arms outside robots/), final-phase Newton steps without -> with: seed 20 -> 15,
#: UR10 fast 45 -> 40, classic UR5 45 -> 38, Kinova 29 -> 23, xArm7 43 + 43 -> 39 + 38,
#: Panda lift 35 -> 30, UR3 held 49 -> 38, UR3 free 80 (out of steps) -> 75 (converged);
#: the classic Talos arm 19 -> 23 subproblems.  Correcting only when the step is cut by the
#: boundary, or twice, did no better; IPOPT's default has no corrector
CORRECTOR = True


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
        it), ``"stalled"`` (see :func:`_stalled`), ``"out of steps"``, ``"out of time"``,
        ``"no acceptable step"``, ``"singular"``, ``"start not interior"`` or ``"at the
        bound"`` (its trajectory carries the payload bound: see :meth:`InteriorPoint.run`).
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
    smoothing : float, dimensionless
        ``w`` of the module docstring (the ``interior_smoothing`` setting; 0: off).  Applied
        only under a scheme that leaves the ringing below free (:func:`ringing_is_free`:
        the trapezoid, not explicit Euler, whose answers it would only bias).

    Notes
    -----
    Why the second proximal term.  Under the trapezoid, accelerations alternating from node
    to node, ``a_k = (-1)^k c``, leave the positions and rates at the nodes and the
    midpoints' accelerations unchanged (``v_{k+1} - v_k = h (a_k + a_{k+1}) / 2``): only
    the nodes' torques and the midpoints' rates see them.  Where no such row is near its
    limit (a light joint), the barrier problem is almost flat along that mode and the
    Newton steps run along it: measured on a classic xArm7 transfer (100 nodes), at
    ``mu = 1e-6`` steps of 5-200 trust scales ``S_a``, all in the accelerations, with
    consecutive nodes' changes ~1.3 times the largest (a ringing), each near-solved iterate
    followed by one that undid it; the phase ran out of its 80 steps there (39 at that
    ``mu``).  The term costs nothing for a smooth change (its differences are ``h`` times
    its jerk) and holds the ringing to what the payload pays for.  Measured, default
    ``w = 1e-8`` against 0 (same code, in-process): xArm7 classic 80 (out of steps) + 7
    polishing LPs + 2 refinements -> 49 + 42 steps, 21.6302 -> 21.6326 kg; classic Panda
    lift 80 + 38 + 37 steps (two refinements) -> 42, 17.1962 -> 17.1515 kg (-0.26 %);
    classic UR5 transfer 69 -> 45 steps, 47.9510 -> 47.9390 kg (-0.025 %); the seed task
    86.4728 -> 86.4694 kg.  ``w = 1e-9`` left the ringing (xArm7 out of steps), ``1e-7``
    cost up to 2 % (xArm7 21.475 kg); re-centring the term at each barrier stage kept the
    payloads but took the steps back (UR5 65, Panda lift 80 + 80 + 58).  The payload's
    cost is the price of the ringing the exact optimum of the transcription rides; ``0``
    solves that exactly (slower).
    """

    def __init__(
        self,
        dynamics,
        actuators,
        boundary,
        points: CheckPoints,
        holding,
        scales,
        smoothing: float = 0.0,
    ):
        self.dynamics = dynamics
        self.actuators = actuators
        self.boundary = boundary
        self.points = points
        self.holding = holding
        self.scales = scales
        self.smoothing = float(smoothing)
        c_tau, c_v, rhs = actuators.inequalities()
        self.ct = c_tau / rhs
        self.cv = c_v / rhs

    # ------------------------------------------------------------------ set-up
    def _setup(self, trajectory: Trajectory, payload_kg: float, exact_rhs: bool) -> None:
        """Fix the linear parts (equalities, linear rows, bounds) about the start; with
        ``exact_rhs`` the linear rows' excess at the start is kept (an infeasible start)."""
        points = self.points
        lin = self.dynamics.linearise(*points.states(trajectory), payload_kg)
        system, layout = build_eqp(
            trajectory, payload_kg, lin, self.actuators, self.boundary, points, self.holding,
            exact_rhs=exact_rhs,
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
        if N != 1 + 3 * layout.nodes * layout.n:
            raise ValueError("the interior-point phase takes the columns (m, q, v, a) only")
        self.stencil = extended_stencil(layout, points)
        # the smoothing term's rows join the linear rows in the matrix, at a fixed weight
        self.differences = acceleration_differences(layout)
        self.newton = NewtonPattern(
            layout,
            points,
            sp.vstack([self.G_lin, self.differences], format="csr"),
            self.A,
            time_order(layout.nodes, layout.n, self.A),
            stencil=self.stencil,
        )
        self.grad_f = np.zeros(N)
        self.grad_f[0] = -1.0
        q_scale, v_scale, a_scale, m_scale = self.scales
        free = ringing_is_free(self.scheme, layout.nodes)  # else no ringing to hold back
        self.smoothing_weight = self.smoothing * max(1.0, payload_kg) / a_scale**2 * free
        self.sigma_smoothing = np.full(self.differences.shape[0], self.smoothing_weight)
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
        """``(J, lin, states, m)``: the rows' derivatives ``dg/dd`` at ``x^0 + d`` (a
        :class:`~loadcap.newton_matrix.RowJacobian`), the linearisation there, the check
        points' states and the payload."""
        traj, m = self.trajectory_of(d)
        states = self.points.states(traj)
        lin = self.dynamics.linearise(*states, m)
        return RowJacobian(self.stencil, lin, self.ct, self.cv, self.G_lin), lin, states, m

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
        infeasible_start: bool = False,
        payload_bound_kg: float = math.inf,
        carries_bound: Callable[[Trajectory], bool] | None = None,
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
            they centre the first slacks (``s z = mu``) and start the Hessian.
        infeasible_start : bool
            The start may exceed limits (a warm start on a grid with more check points): the
            rows are not shifted to make it interior, its slacks start at
            ``max(true slack, mu / z)`` and the filter takes the excess back.
        payload_bound_kg : float, kg
            A payload no trajectory carries (the held ends' holding bound; inf: none).
        carries_bound : callable(Trajectory) -> bool, optional
            Whether a trajectory carries ``payload_bound_kg`` with every limit held (the
            loop's own judgement, closed form).  Asked once the phase's payload is within
            :data:`BOUND_GATE` of the bound: the phase then ends ("at the bound"), an optimum
            whatever its KKT error (measured: a UR3 transfer with held ends, from an
            infeasible start, 74 -> 49 steps, the same 47.5748 kg).
        """
        clock = time.perf_counter()
        self._setup(trajectory, payload_kg, exact_rhs=infeasible_start)
        it = self._start(payload_kg, mu_start, duals, infeasible_start)
        if it is None:
            return InteriorOutcome(trajectory, payload_kg, 0, "start not interior")
        floor = mu_floor * it.scale_m
        trace = []
        ending = "out of steps"
        for _ in range(max_steps):
            if time.perf_counter() - clock > time_limit_s:
                ending = "out of time"
                break
            J, lin, states, m = self.jacobian(it.d)
            if self._at_bound(it, m, payload_bound_kg, carries_bound):
                ending = "at the bound"
                break
            kkt = self._kkt_error(it, J)
            solved = kkt <= KKT_FACTOR * it.mu / it.scale_m
            if solved and it.mu <= floor:
                ending = "converged"
                break
            record = {"mu": it.mu, "kkt": kkt, "payload_kg": float(self.x0[0] + it.d[0])}
            if solved:
                late = it.mu <= MU_LATE * it.scale_m
                it.mu = max(floor, (MU_FACTOR_LATE if late else MU_FACTOR) * it.mu)
                it.filter = []  # a new barrier problem: IPOPT resets the filter
            if not self._step(it, J, states, m, lin):
                ending = "singular" if it.alpha is None else "no acceptable step"
                break
            record.update(
                alpha=it.alpha,
                delta=it.delta,
                fraction=it.fraction,
                infeasibility=float(np.max(it.s - it.s_true, initial=0.0)),
                time_s=time.perf_counter() - clock,
            )
            trace.append(record)
            if it.mu < mu_start and _stalled(trace, it.scale_m):
                ending = "stalled"
                break
            if it.fraction < SHORT_STEP:
                # the slacks' boundary cut the step short: a direction the Hessian holds
                # almost flat (a light wrist's rate) runs away; damp it, as a trust region
                it.delta = min(DELTA_MAX, max(10.0 * it.delta, 1e-8))
            else:
                it.delta = max(DELTA_FLOOR, it.delta / 3.0)
        traj, m = self.trajectory_of(it.d)
        return InteriorOutcome(traj, m, len(trace), ending, trace)

    def _at_bound(self, it: _Iterate, m: float, bound_kg: float, carries) -> bool:
        """The iterate's trajectory carries ``bound_kg`` (asked of ``carries`` once the
        phase's payload ``m`` is within :data:`BOUND_GATE` of it)."""
        if carries is None or not math.isfinite(bound_kg) or m < bound_kg * (1.0 - BOUND_GATE):
            return False
        return bool(carries(self.trajectory_of(it.d)[0]))

    def _start(
        self, payload_kg: float, mu: float, duals, infeasible: bool = False
    ) -> _Iterate | None:
        """The first iterate: rows shifted to make the trajectory strictly interior, slacks
        centred on the duals (``s = max(true slack, mu / z)``), None when not interior."""
        N = self.layout.size
        d = np.zeros(N)
        self.shift = 0.0
        s0 = self.slacks(d)
        # each row shifted just enough to make the start strictly interior
        base = np.concatenate(
            [np.full(self.n_act, SHIFT), np.full(s0.size - self.n_act, LINEAR_SHIFT)]
        )
        self.shift = base if infeasible else base + np.maximum(-s0, 0.0)
        s_true = self.slacks(d)
        if not infeasible and np.any(s_true <= 0):
            return None
        z = np.full(s_true.size, mu / PUSH)
        if duals is not None:
            lp = np.asarray(duals[: self.n_act], dtype=float)
            z[: self.n_act] = np.where(lp > mu / PUSH, lp, mu / PUSH)
        s = np.maximum(s_true, mu / z)
        z = mu / s
        if duals is not None:
            z[: self.n_act] = np.maximum(z[: self.n_act], duals[: self.n_act])
        scale_m = max(1.0, payload_kg)
        it = _Iterate(d, s, s_true, z, np.zeros(self.A.shape[0]), mu, scale_m)
        theta0 = float(np.sum(s - s_true))
        it.theta_max = 1e4 * max(1.0, theta0)
        it.theta_min = 1e-4 * max(1.0, theta0)
        return it

    def _kkt_error(self, it: _Iterate, J) -> float:
        """The KKT error at ``it`` (``J``: the rows' Jacobian there) of the barrier problem
        with the slacks eliminated (``s`` replaced by the rows' true slacks): the largest of
        the scaled dual residual, the complementarity ``z * s_true - mu`` (both relative to
        the payload scale) and the rows' excess over their (shifted) limits (limit use) above
        :data:`PRIMAL_TOL`.

        Measured on the true slacks, a row far from its limit whose slack variable lags its
        true slack (``s != s_true`` by the curvature of the last step) does not hold a
        barrier stage back: its multiplier is ~mu / s, so the gap costs ``z |s - s_true|``
        of complementarity and nothing in payload.  Measured on ``s`` (as before), a UR5
        transfer's last stage crept 30 Newton steps while only such rows, at 1e-1 of their
        limits, kept its error at 2.3e-7 > 10 mu.
        """
        dual = self._gradient(it, it.d) + self.A.T @ it.y + J.T @ it.z
        excess = float(np.max(-it.s_true, initial=0.0))
        return max(
            float(np.max(np.abs(dual) * np.sqrt(1.0 / self.inv_scale2))) / it.scale_m,
            float(np.max(np.abs(it.z * np.maximum(it.s_true, 0.0) - it.mu))) / it.scale_m,
            # a row exceeded by PRIMAL_TOL of its limit costs that fraction of the payload
            # in the closed form: below it, the excess does not hold a barrier stage back
            excess if excess > PRIMAL_TOL else 0.0,
        )

    def _step(self, it: _Iterate, J, states, m: float, lin) -> bool:
        """One Newton step on the barrier problem from ``it`` (updated in place; ``J``,
        ``states``, ``m``, ``lin``: the rows' Jacobian (a RowJacobian), the check-point
        states, the payload and the linearisation there); False when no step was taken."""
        values, gradient, rhs_x, rhs_y, sigma, c = self._newton_system(it, J, states, m, lin)
        it.alpha = None
        solved = self._newton(values, rhs_x, rhs_y, it)
        if solved is None:
            return False
        dx, y_new, lu = solved
        dx, ds, dz, y_new = self._corrected(it, J, lu, rhs_x, rhs_y, sigma, c, dx, y_new)
        slope = float(gradient @ dx - it.mu * np.sum(ds / it.s))
        if not self._line_search(it, dx, ds, slope, J, sigma, lu):
            it.alpha = 0.0
            return False
        alpha_z = _fraction_to_boundary(it.z, dz)
        z = it.z + alpha_z * dz
        # keep z within a factor KAPPA_SIGMA of the primal-dual centre (IPOPT's safeguard)
        centre = it.mu / it.s
        it.z = np.clip(z, centre / KAPPA_SIGMA, centre * KAPPA_SIGMA)
        it.y = y_new
        return True

    def _newton_system(self, it: _Iterate, J, states, m: float, lin):
        """The reduced Newton system at ``it`` (arguments as :meth:`_step`): ``(values,
        gradient, rhs_x, rhs_y, sigma, c)``, the matrix's entries on the phase's pattern
        (without the regularisation), the objective's gradient, both right-hand sides,
        ``Sigma = z / s`` and the rows' residuals ``c = s - s_true``."""
        sigma = it.z / it.s
        c = it.s - it.s_true
        values = self.newton.values(
            self._blocks(it, J.U, states, m, sigma, lin),
            np.concatenate([sigma[self.n_act :], self.sigma_smoothing]),
            self._proximal_weights(it),
        )
        gradient = self._gradient(it, it.d)
        rhs_x = -gradient - J.T @ (it.mu / it.s + sigma * c)
        rhs_y = self.b - self.A @ it.d
        return values, gradient, rhs_x, rhs_y, sigma, c

    def _corrected(self, it: _Iterate, J, lu, rhs_x, rhs_y, sigma, c, dx, y):
        """The Newton step ``(dx, y)`` (of ``rhs_x, rhs_y``, factorisation ``lu``) completed
        with ``(ds, dz)``; when :data:`CORRECTOR`, replaced by its correction
        (:meth:`_correction`) if that goes at least as far before the boundary of ``s`` and
        ``z``.  Returns ``(dx, ds, dz, y)``."""
        ds, dz = _completed(it, J, sigma, c, dx, it.mu)
        if not CORRECTOR:
            return dx, ds, dz, y
        corrected = self._correction(it, J, lu, rhs_x, rhs_y, sigma, c, ds, dz)
        if corrected is None or _reach(it, *corrected[1:3]) < _reach(it, ds, dz):
            return dx, ds, dz, y
        return corrected

    def _correction(self, it: _Iterate, J, lu, rhs_x, rhs_y, sigma, c, ds, dz):
        """Mehrotra's corrector of the predicted step ``(ds, dz)``: ``(dx, ds, dz, y)`` or
        None (not finite).

        The step linearises ``(s + ds)(z + dz) = mu``, dropping ``ds dz``; the corrector
        solves again with the predicted ``ds dz`` kept, ``z ds + s dz = mu - s z - ds dz``:
        in the reduced system ``mu`` becomes the vector ``mu - ds dz``."""
        target = it.mu - ds * dz
        solution = lu.solve(np.concatenate([rhs_x + J.T @ (ds * dz / it.s), rhs_y]))
        if not np.all(np.isfinite(solution)):
            return None
        dx_c = solution[: rhs_x.size]
        ds_c, dz_c = _completed(it, J, sigma, c, dx_c, target)
        return dx_c, ds_c, dz_c, solution[rhs_x.size :]

    def _blocks(self, it: _Iterate, U, states, m: float, sigma: np.ndarray, lin) -> np.ndarray:
        """Per check point blocks ``(C, L, L)`` of ``H_L + J_act^T Sigma J_act`` in the
        extended state (:mod:`loadcap.newton_matrix`; ``U``: the torques' gradients there,
        ``lin``: the linearisation there, the forward sweep's base point)."""
        C = self.points.count
        lam = torque_multipliers(it.z[: self.n_act], np.arange(self.n_act), self.n_act, self.ct, C)
        q, v, a = states
        H = lagrangian_hessian(self.dynamics, q, v, a, lam, m, forward=FORWARD_HESSIAN, at=lin)
        Hm = payload_gradient(self.dynamics, q, v, a, lam)
        sigma_act = sigma[: self.n_act].reshape(C, *self.ct.shape)
        return lagrangian_blocks(H, Hm) + actuator_blocks(U, sigma_act, self.ct, self.cv)

    def _newton(self, values: np.ndarray, rhs_x, rhs_y, it: _Iterate):
        """Solve the reduced KKT system (entries ``values`` on the phase's pattern, without
        the regularisation); grow ``delta`` until the step has positive curvature.  Returns
        ``(dx, y, factorisation)`` or None."""
        N = rhs_x.size
        rhs = np.concatenate([rhs_x, rhs_y])
        delta = it.delta
        for _ in range(12):
            regularised = self.newton.with_diagonal(values, delta * it.scale_m * self.inv_scale2)
            try:
                lu = self.newton.factor(regularised)
                sol = lu.solve(rhs)
            except RuntimeError:
                delta = max(10.0 * delta, 1e-6)
                continue
            if not np.all(np.isfinite(sol)):
                delta = max(10.0 * delta, 1e-6)
                continue
            dx = sol[:N]
            step = np.concatenate([dx, np.zeros(rhs_y.size)])
            curvature = float(dx @ (self.newton.matrix(regularised) @ step)[:N])
            if curvature > 0 or np.max(np.abs(dx)) == 0.0:
                it.delta = delta
                return dx, sol[N:], lu
            delta = max(10.0 * delta, 1e-6)
        return None

    def _measures(self, it: _Iterate, d, s, s_true) -> tuple[float, float]:
        """``(theta, phi)``: the rows' infeasibility ``||s - s_true||_1`` (limit use) and the
        barrier objective ``-m + rho/2 max(1, m) |d/S|^2 + w/2 max(1, m) |Delta d_a/S_a|^2
        - mu sum log s`` (kg)."""
        theta = float(np.sum(np.abs(s - s_true)))
        changes = self.differences @ d
        proximal = 0.5 * float(np.sum(self._proximal_weights(it) * d * d))
        proximal += 0.5 * self.smoothing_weight * float(changes @ changes)
        return theta, float(self.grad_f @ d + proximal - it.mu * np.sum(np.log(s)))

    def _proximal_weights(self, it: _Iterate) -> np.ndarray:
        """``rho max(1, m) / S^2`` per column: the proximal term's Hessian diagonal."""
        return PROXIMAL * it.scale_m * self.inv_scale2

    def _gradient(self, it: _Iterate, d: np.ndarray) -> np.ndarray:
        """Gradient of the phase's objective (:meth:`_measures` without the barrier) at
        ``d``."""
        smoothing = self.smoothing_weight * (self.differences.T @ (self.differences @ d))
        return self.grad_f + self._proximal_weights(it) * d + smoothing

    def _trial(self, d, s):
        """The true slacks at ``d`` and ``s`` reset up to them (a slack below its row's
        true slack is raised to it: less infeasible, lower barrier objective)."""
        s_true = self.slacks(d)
        return np.maximum(s, s_true), s_true

    def _acceptable(self, it: _Iterate, trial, current, alpha: float, slope: float):
        """IPOPT's filter test (Waechter & Biegler 2006) of ``trial = (theta, phi)`` from
        ``current``: ``"armijo"`` (an objective step), ``"filter"`` (a step that the filter
        takes and remembers) or None (rejected)."""
        theta, phi = trial
        theta0, phi0 = current
        if theta > it.theta_max:
            return None
        for theta_j, phi_j in it.filter:
            if theta >= theta_j and phi >= phi_j:
                return None
        switching = slope < 0 and alpha * (-slope) ** 2.3 > theta0**1.1
        if switching and theta0 <= it.theta_min:
            return "armijo" if phi <= phi0 + ARMIJO * alpha * slope else None
        if theta <= (1.0 - GAMMA) * theta0 or phi <= phi0 - GAMMA * theta0:
            return "filter"
        return None

    def _line_search(self, it: _Iterate, dx, ds, slope, J, sigma, lu) -> bool:
        """Backtracking filter line search from the fraction to the boundary of the slacks;
        when the first trial fails, one second-order correction of the rows' curvature
        (fed back through the same factorisation ``lu``).  Updates ``it``; False when no
        step is acceptable."""
        alpha = it.fraction = _fraction_to_boundary(it.s, ds)
        current = self._measures(it, it.d, it.s, it.s_true)
        kind = None
        for trial in range(20):
            d_new = it.d + alpha * dx
            s_new, s_true = self._trial(d_new, it.s + alpha * ds)
            measures = self._measures(it, d_new, s_new, s_true)
            kind = self._acceptable(it, measures, current, alpha, slope)
            if kind is None and trial == 0 and measures[0] >= current[0]:
                corrected = self._second_order_correction(it, d_new, s_new, s_true, lu, J, sigma)
                if corrected is not None:
                    kind = self._acceptable(it, corrected[0], current, alpha, slope)
                    if kind is not None:
                        measures, d_new, s_new, s_true = corrected
            if kind is not None:
                break
            alpha *= 0.5
        else:
            return False
        if kind == "filter":
            theta0, phi0 = current
            it.filter.append(((1.0 - GAMMA) * theta0, phi0 - GAMMA * theta0))
        it.alpha = alpha
        it.d, it.s, it.s_true = d_new, s_new, s_true
        return True

    def _second_order_correction(self, it: _Iterate, d, s, s_true, lu, J, sigma):
        """From the trial ``(d, s)``: the step that removes its rows' residual
        ``c = s - s_true`` to first order, ``(H + J^T Sigma J) e = -J^T Sigma c``, ``A e = 0``;
        ``((theta, phi), d, s, s_true)`` or None when it leaves the interior."""
        c = s - s_true
        if not np.any(c > 0):
            return None
        rhs = np.concatenate([-(J.T @ (sigma * c)), np.zeros(self.A.shape[0])])
        e = lu.solve(rhs)[: d.size]
        ds = -c - J @ e
        if np.any(s + ds <= (1.0 - TAU) * s):
            return None
        d_new = d + e
        s_new, s_true_new = self._trial(d_new, s + ds)
        return self._measures(it, d_new, s_new, s_true_new), d_new, s_new, s_true_new


def ringing_is_free(scheme, nodes: int) -> bool:
    """Whether accelerations alternating from node to node leave every node's position and
    rate unchanged under ``scheme`` (the trapezoid: yes; explicit Euler: no), i.e. whether
    the smoothing term has a mode to hold back."""
    ringing = (-1.0) ** np.arange(int(nodes))[:, None]
    q, v = integrate(ringing, np.zeros(1), np.zeros(1), 1.0, scheme)
    return bool(max(np.max(np.abs(q)), np.max(np.abs(v))) <= 1e-12)


def acceleration_differences(layout) -> sp.csr_matrix:
    """``Delta`` ``((K - 1) n, N)``: row ``(k, i)`` is ``a_{k+1,i} - a_{k,i}`` of the
    columns ``(m, q, v, a)`` of ``layout`` (accelerations node-major, as
    :meth:`~loadcap.transcription.Layout.slices` orders them)."""
    K, n = layout.nodes, layout.n
    first = layout.slices()["a"].start
    rows = np.arange((K - 1) * n)
    return sp.csr_matrix(
        (
            np.concatenate([-np.ones(rows.size), np.ones(rows.size)]),
            (np.concatenate([rows, rows]), np.concatenate([first + rows, first + rows + n])),
        ),
        shape=((K - 1) * n, layout.size),
    )


@dataclass
class _Iterate:
    """The phase's state: ``d`` (N,), slacks ``s`` and the rows' true slacks ``s_true``
    (R,), multipliers ``z`` (R,) and ``y`` (equalities), barrier parameter ``mu`` (kg),
    the payload scale (kg), the filter's pairs ``(theta, phi)`` and bounds on ``theta``,
    the regularisation ``delta``, the last step's ``alpha`` (None: no step) and fraction
    to the boundary."""

    d: np.ndarray
    s: np.ndarray
    s_true: np.ndarray
    z: np.ndarray
    y: np.ndarray
    mu: float
    scale_m: float
    filter: list = field(default_factory=list)
    theta_max: float = math.inf
    theta_min: float = 0.0
    delta: float = DELTA_FLOOR
    alpha: float | None = 0.0
    fraction: float = 1.0


def _stalled(trace: list, scale_m: float) -> bool:
    """Whether the last :data:`STALL_STEPS` steps, all on one barrier problem (not the
    first: it centres the start, lowering the payload), neither halved the rows' excess nor cut
    its KKT error tenfold nor raised the payload by :data:`STALL_GAIN` of ``scale_m`` (kg):
    a flat direction drifting under the regularisation, or a jammed active set; the LPs
    take over from there."""
    if len(trace) <= STALL_STEPS:
        return False
    first, last = trace[-1 - STALL_STEPS], trace[-1]
    if first["mu"] != last["mu"] or last["kkt"] < 0.1 * first["kkt"]:
        return False
    if last["infeasibility"] < 0.5 * first["infeasibility"]:
        return False  # still taking an excess back (an infeasible start)
    return last["payload_kg"] - first["payload_kg"] < STALL_GAIN * scale_m


def _completed(it: _Iterate, J, sigma: np.ndarray, c: np.ndarray, dx: np.ndarray, target):
    """``(ds, dz)`` of a Newton step ``dx``: the rows' linearisation ``ds = -c - J dx`` and
    the complementarity ``z ds + s dz = target - s z`` (``target``: ``mu``, or the
    corrector's vector ``mu - ds_p dz_p``)."""
    ds = -c - J @ dx
    return ds, target / it.s - it.z - sigma * ds


def _reach(it: _Iterate, ds: np.ndarray, dz: np.ndarray) -> float:
    """How far a step ``(ds, dz)`` goes before the boundary of ``it.s`` and ``it.z``."""
    return min(_fraction_to_boundary(it.s, ds), _fraction_to_boundary(it.z, dz))


def _fraction_to_boundary(x: np.ndarray, dx: np.ndarray) -> float:
    """Largest ``alpha <= 1`` with ``x + alpha dx >= (1 - TAU) x`` (``x > 0``)."""
    falling = dx < 0
    if not falling.any():
        return 1.0
    return float(min(1.0, np.min(-TAU * x[falling] / dx[falling])))
