"""The iterative linear programme (successive LP) under a trust region.

Design
------
Every *accepted* iterate is a trajectory that satisfies the scheme, the start and (hard
terminal) the goal exactly and whose payload is the largest that trajectory can carry,
computed in closed form (:func:`loadcap.capacity.payload_along`).  So every accepted
iterate meets every limit at the nodes with the full nonlinear dynamics, and the merit of
the trust-region test is the true objective::

    phase "payload":  merit(X) = payload_along(X)              [- W.|Y(t_f) - Y_goal| soft]
    phase "restore":  merit(X) = - mean_{k,i} max(0, use_ki(X, m=0) - 1)

One iteration: linearise the inverse dynamics at the iterate (Pinocchio's analytic
derivatives), solve the LP of :mod:`loadcap.transcription` in the step ``d`` inside the
trust box, form the trial trajectory from the new accelerations (re-integrated through the
scheme and projected onto the goal, so the linear constraints hold to round-off), evaluate
its merit, and compare the actual improvement with the LP's prediction::

    rho = (merit(trial) - merit(X)) / predicted
    rho >= accept_ratio : take the step;  rho > grow_ratio (step on the boundary): radius x2
    rho <  shrink_ratio : radius = max(||d||, ...) / 2

Why this merit and not a penalty: the payload multiplies the accelerations in the torques
(``m * w(q, v, a)``), so the LP's model of a large step is wrong in its second-order
``dm * dw`` term; a penalty merit then rejects most large steps and crawls.  Taking the
payload of each trial in closed form removes ``dm`` from the test altogether: only the
trajectory's own nonlinearity is judged.

Trust region scales (per kind of variable): ``S_q = max_i |goal_i - start_i|`` (1 rad when
nothing moves, metres for prismatic joints alike), ``S_v = S_q / T``, ``S_a = S_q / T^2``,
``S_m = max(1 kg, 10 % of the arm's mass)``.

Restoration: when even zero payload cannot be carried along the starting trajectory, an
elastic LP (one slack per node and joint on the actuator rows, zero payload) minimises the
mean violation under the same trust region until the violation is zero; if the LP can no
longer reduce a positive violation, the task is ``infeasible`` and the most violated limit
is named.

Stopping (:class:`~loadcap.settings.SolverSettings`): ``converged`` when the LP predicts an
improvement below ``improvement_tolerance * max(1 kg, m)`` or the accepted scaled step is
below ``step_tolerance``; otherwise ``max_iterations``, ``time_limit``, ``stalled`` (trust
radius below its minimum), ``lp_failure`` (the back-end failed twice in a row),
``interrupted`` (Ctrl-C), ``infeasible``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from .actuators import ActuatorModel
from .capacity import CarriedPayload, carried_at, carried_payload, with_control_use
from .dynamics.pinocchio_ import Linearisation, PinocchioDynamics
from .eqp import (
    at_limit,
    build_eqp,
    find_active,
    lagrangian_hessian_columns,
    solve_eqp,
    torque_multipliers,
)
from .holding import held_poses, holding_coefficients
from .interior import InteriorPoint
from .limits.base import row_use
from .lp import LPOutcome, solve_lp
from .schemes import get_scheme
from .settings import SolverSettings
from .status import Status
from .trajectory import CheckPoints, Trajectory, check_points, integrate, project_to_goal
from .transcription import Boundary, Layout, TrustRegion, build_lp

#: the interior-point phase also starts after this many accepted payload LPs, whatever
#: their gain (measured: a UR10 transfer whose LPs gain ~1 % each reached the phase after 100
#: LPs, which then finished in 30 Newton steps)
INTERIOR_AFTER_LPS = 10
#: a start whose mean limit excess at zero payload is at most this goes to the
#: interior-point phase (infeasible start) before any restoration LP
INTERIOR_RESTORATION = 0.01


#: a coarse grid's restoration stops when RESTORE_WINDOW accepted LPs cut its mean violation
#: by less than RESTORE_CREEP together (UR10 fast transfer at 26 nodes: 21 LPs at 0.5 % each)
RESTORE_WINDOW = 3
RESTORE_CREEP = 0.05
#: ... or by less than RESTORE_CREEP_UNLOADED once the restoration carries no payload: the
#: excess left is the motion's own, which a coarse grid's few nodes may not be able to remove
#: (the UR10 fast transfer at 26 nodes: at zero payload from its 8th LP, then 10 LPs at ~7 %
#: each, 19 -> 11 subproblems, the same answer; a UR3 transfer's restoration, which keeps a
#: payload, is not cut: its finer grid, started from a worse iterate, took longer)
RESTORE_CREEP_UNLOADED = 0.5
#: a restoration LP's payload below this (kg) carries none (the LPs leave ~1e-7 kg)
UNLOADED_KG = 1e-6
#: an iterate within this relative distance of the holding bound carries it
HOLDING_BOUND_RTOL = 1e-9
INTERIOR_CONVERGED = (
    "converged: the interior-point phase met the KKT conditions of the transcribed problem "
    "and every limit holds at the check points"
)
AT_HOLDING_BOUND = (
    "converged: the trajectory carries the most the arm can hold at rest at a held end (no "
    "trajectory carries more) and every limit holds at the check points"
)

@dataclass
class Iterate:
    """An accepted point of the iteration.

    Attributes
    ----------
    trajectory : Trajectory
    carried : CarriedPayload
        What it carries (its ``payload_kg`` is the iterate's payload).
    terminal_error : (2n,) array
        ``|q(t_f) - q_goal|`` then ``|v(t_f) - v_goal|`` (rad, rad/s).
    tau_lp : (K, n) array or None
        Torques of the LP that produced it (its linear model), N m.
    payload_lp_kg : float
        Payload of that LP (kg).
    tau : (K, n) array
        Torques of the trajectory with its payload (nonlinear dynamics), N m.
    """

    trajectory: Trajectory
    carried: CarriedPayload
    terminal_error: np.ndarray
    tau_lp: np.ndarray | None = None
    payload_lp_kg: float = math.nan
    tau: np.ndarray | None = None

    @property
    def payload_kg(self) -> float:
        return self.carried.payload_kg


@dataclass
class IterationRecord:
    """One LP of the iteration (history entry).

    Attributes
    ----------
    iteration : int
        LP number, from 1.
    phase : {"payload", "restore"}
        The phase the LP belonged to.
    payload_kg : float
        Payload of the current iterate *after* the decision on this LP's step (kg).
    predicted, actual : float
        Gain of the merit the LP model predicted and the trial achieved (kg in the payload
        phase; mean limit excess in restoration); NaN for a failed LP.
    ratio : float
        ``actual / predicted``.
    accepted : bool
        Whether the trial became the current iterate.
    trust_radius : float
        The radius *after* its update on this LP (for a failed LP: the radius it used).
    step : float
        Scaled size (inf-norm) of the LP's step.
    violation : float
        Largest limit excess of the trial (payload phase) or its mean excess (restoration).
    lp_status : str
        The back-end's words.
    lp_time_s : float
        Back-end time, s.
    """

    iteration: int
    phase: str
    payload_kg: float
    predicted: float
    actual: float
    ratio: float
    accepted: bool
    trust_radius: float
    step: float
    violation: float
    lp_status: str
    lp_time_s: float

    def to_dict(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


@dataclass
class ILPOutcome:
    """What the loop ends with: the best accepted iterate and how it got there."""

    status: str
    message: str
    iterate: Iterate
    initial: Iterate
    history: list[IterationRecord] = field(default_factory=list)
    timing_s: dict[str, float] = field(default_factory=dict)
    blocking: str = ""
    accepted: list[tuple[int, Iterate]] = field(default_factory=list)


@dataclass
class TrustRegionState:
    """The trust radius and its update rule (see the module docstring).

    Attributes
    ----------
    radius : float
        Current radius, dimensionless (times each variable's scale).
    failed_radius : float
        The last radius whose step was refused: growth does not jump straight back to it.
    """

    radius: float
    failed_radius: float = math.inf

    def update(self, accepted: bool, ratio: float, scaled: float, s: SolverSettings) -> None:
        """After a step of scaled size ``scaled`` with ``ratio`` = actual / predicted."""
        if accepted:
            if ratio > s.grow_ratio and scaled >= 0.9 * self.radius:
                # grow, but not straight back to a radius that just failed
                ceiling = max(self.radius, 0.8 * self.failed_radius)
                self.radius = min(2.0 * self.radius, s.max_trust_radius, ceiling)
                self.failed_radius *= 1.5
            elif ratio < s.shrink_ratio:
                self.radius = max(0.5 * scaled, 0.25 * self.radius)
        else:
            self.failed_radius = min(scaled, self.radius)
            shrunk = max(0.5 * self.failed_radius, 0.1 * self.radius)
            self.radius = shrunk if scaled > 0 else 0.5 * self.radius


@dataclass
class _Loop:
    """The driver's state between subproblems."""

    current: Iterate
    best: Iterate
    initial: Iterate
    phase: str
    restore_merit: float
    trust: TrustRegionState
    damping_factor: float
    sigma: float
    history: list[IterationRecord] = field(default_factory=list)
    accepted: list[tuple[int, Iterate]] = field(default_factory=list)
    lp_failures: int = 0
    last_lp_status: str = ""
    next_second_order: int = 1
    second_order_wait: int = 1
    payload_lps: int = 0
    interior: str = ""
    interior_runs: int = 0
    next_interior: int = 0


@dataclass
class _Step:
    """One LP's step, judged: its trial iterate and the ratio test's numbers."""

    iteration: int
    lp: LPOutcome
    lin: Linearisation
    previous: Trajectory
    previous_kg: float
    candidate: Iterate
    predicted: float
    actual: float
    ratio: float
    accepted: bool
    scaled: float
    violation: float
    stationary: bool
    new_restore: float


def _violation(use_at_zero: np.ndarray) -> float:
    """Mean over nodes and joints of the excess limit use (restoration merit)."""
    per = np.maximum(use_at_zero.max(axis=1) - 1.0, 0.0)  # (K, n)
    return float(per.mean())


class PayloadILP:
    """The loop for one task; :meth:`run` does it.

    Parameters
    ----------
    dynamics : PinocchioDynamics
    actuators : ActuatorModel
    boundary : Boundary
    settings : SolverSettings
    callback : callable(IterationRecord), optional
        Called after every LP (progress display).
    """

    def __init__(
        self,
        dynamics: PinocchioDynamics,
        actuators: ActuatorModel,
        boundary: Boundary,
        settings: SolverSettings,
        callback: Callable[[IterationRecord], None] | None = None,
    ) -> None:
        self.dynamics = dynamics
        self.actuators = actuators
        self.boundary = boundary
        self.settings = settings
        self.callback = callback
        self.soft = settings.terminal == "soft"
        n = dynamics.n
        self.weights = (np.full(n, settings.position_weight), np.full(n, settings.velocity_weight))
        self.timing = {"linearisation": 0.0, "assembly": 0.0, "lp": 0.0, "evaluation": 0.0}
        self._points_key: tuple | None = None
        #: check points inside the intervals added where a dense check found an excess (s)
        self.extra_check_times: np.ndarray | tuple = ()
        #: the interior-point phase's last barrier parameter, relative to the payload (a
        #: coarse grid's answer is only a start: it stops earlier)
        self.interior_mu_floor = 1e-10
        #: a coarse grid of a continuation (its answer only starts the next grid): its
        #: restoration gives up once it creeps (:meth:`_restoration_creeps`)
        self.coarse = False
        #: the start is another grid's answer (the continuation's next grid, a refined grid)
        #: interpolated, or a blend at least continuation.WARM_WEIGHT of it, or the answer
        #: itself with check points added: its active set is known, so the interior-point
        #: phase starts at once when the start holds its limits (:meth:`_starts_by_interior`),
        #: else after the first LP of the payload phase, accepted or not.  Measured (session
        #: 5): the seed task's 100-node grid spent 4 rejected LPs (1.65 s, the trust radius
        #: shrinking from its initial 0.5) and the classic Panda transfer 6 accepted LPs (5.8
        #: s, 30.2 -> 31.5 kg) before the phase.  Refined grids were left out then (their LPs
        #: finished in 2-3 steps, a phase from mu0 took 30-80); since the phase runs on them
        #: after 3-10 LPs anyway (the loop ends on a converged phase), they are warm too: see
        #: :func:`loadcap.continuation.refine_until_verified` for the measurements
        self.warm = False
        self._points: CheckPoints | None = None
        #: rows of the ends where the payload is held at rest (none in the classic form)
        self.holding = (
            holding_coefficients(dynamics, actuators, held_poses(boundary))
            if settings.ends == "held"
            else None
        )
        #: the most the arm holds at rest at the held ends (kg; inf in the classic form):
        #: no trajectory carries more, so an iterate that carries it is optimal
        self.holding_bound_kg = (
            carried_payload(*self.holding).payload_kg
            if self.holding is not None and self.holding[0].size
            else math.inf
        )

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, trajectory: Trajectory, tau_lp=None, payload_lp=math.nan) -> Iterate:
        """The iterate of ``trajectory``: its payload in closed form (payload_along)."""
        t0 = time.perf_counter()
        carried, tau_robot, w = carried_at(
            self.dynamics,
            self.actuators,
            self.points_of(trajectory),
            trajectory,
            self.settings.violation_tolerance,
            self.holding,
        )
        mass = carried.payload_kg if np.isfinite(carried.payload_kg) else 0.0
        b = self.boundary
        err = np.concatenate(
            [np.abs(trajectory.q[-1] - b.goal), np.abs(trajectory.v[-1] - b.goal_velocity)]
        )
        self.timing["evaluation"] += time.perf_counter() - t0
        K = trajectory.nodes  # the first K check points are the nodes
        tau_nodes = tau_robot[:K] + mass * w[:K]
        return Iterate(trajectory, carried, err, tau_lp, payload_lp, tau_nodes)

    def points_of(self, trajectory: Trajectory) -> CheckPoints:
        """Check points of ``trajectory``'s grid (nodes, midpoints if set, and the points
        :attr:`extra_check_times` a refinement added, s)."""
        key = (trajectory.nodes, trajectory.duration, trajectory.scheme)
        if self._points_key != key:
            self._points = check_points(
                *key, midpoints=self.settings.midpoint_limits, extra_times=self.extra_check_times
            )
            self._points_key = key
        return self._points

    def use_without_payload(self, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Limit use ``(C, r, n)`` at zero payload and the check-point times ``(C,)``."""
        points = self.points_of(trajectory)
        q, v, a = points.states(trajectory)
        tau = self.dynamics.inverse_dynamics(q, v, a, 0.0)
        use = row_use(*self.actuators.inequalities(), tau, v)
        return with_control_use(use, trajectory, self.actuators), points.t

    def terminal_cost(self, error: np.ndarray) -> float:
        """``W.e`` of the soft terminal for errors ``(2n,)``."""
        n = self.dynamics.n
        return float(self.weights[0] @ error[:n] + self.weights[1] @ error[n:])

    def merit(self, it: Iterate) -> float:
        c = it.carried
        if not np.isfinite(c.payload_kg) or c.range_violation > 1e-6:
            return -math.inf
        # violations within the tolerance are round-off of the verified answer, not a loss
        m = c.payload_kg - self.penalty * max(0.0, c.violation - self.settings.violation_tolerance)
        if self.soft:
            m -= self.terminal_cost(it.terminal_error)
        return m

    def restoration_merit(self, trajectory: Trajectory) -> float:
        t0 = time.perf_counter()
        use, _ = self.use_without_payload(trajectory)
        self.timing["evaluation"] += time.perf_counter() - t0
        return -_violation(use)

    def trial(self, trajectory: Trajectory, da: np.ndarray) -> Trajectory:
        b = self.boundary
        a = trajectory.a + da
        if self.soft:
            q, v = integrate(a, b.start, b.start_velocity, trajectory.step, trajectory.scheme)
            if trajectory.scheme_object.pins_last_acceleration:
                a[-1] = 0.0
            return Trajectory(trajectory.t.copy(), q, v, a, trajectory.scheme)
        return project_to_goal(
            a,
            b.start,
            b.start_velocity,
            b.goal,
            b.goal_velocity,
            trajectory.duration,
            trajectory.scheme,
        )

    # ------------------------------------------------------------------ loop
    def run(self, initial: Trajectory, stop_when_feasible: bool = False) -> ILPOutcome:
        """Iterate from ``initial``: the trust-region driver.

        Each iteration is one subproblem (an LP of the restoration or the payload phase,
        then, if enabled, second-order steps), judged by the ratio test; the loop ends with
        one stop reason (:meth:`_stop_reason`).  With ``stop_when_feasible`` it ends
        (status ``converged``) at the first iterate that carries zero payload: a cheap
        feasibility test of the motion.
        """
        s = self.settings
        self.scales = self._scales(initial)
        self.penalty = 1e3 * self.scales[3]
        start_clock = time.perf_counter()
        loop = self._start(initial)
        status, message = Status.MAX_ITERATIONS.value, ""
        if loop.phase == "restore" and self._restores_by_interior(loop, stop_when_feasible):
            self._interior_phase(loop, None, s.time_limit_s, infeasible_start=True)
        elif self._starts_by_interior(loop, stop_when_feasible):
            self._interior_phase(loop, None, s.time_limit_s)
            loop.next_interior = 1  # not converged: again after the first LP
        if not stop_when_feasible and self._at_holding_bound(loop.current):
            # nothing can carry more: no (further) subproblem to solve
            return self._finish(loop, "converged", AT_HOLDING_BOUND, False, start_clock)
        if not stop_when_feasible and self._interior_converged(loop):
            return self._finish(loop, "converged", INTERIOR_CONVERGED, False, start_clock)
        try:
            for iteration in range(1, s.max_iterations + 1):
                if stop_when_feasible and loop.phase == "payload":
                    status = "converged"
                    break
                if time.perf_counter() - start_clock > s.time_limit_s:
                    status = "time_limit"
                    break
                step = self._lp_step(loop, iteration)
                if step is None:  # the back-end failed
                    if loop.lp_failures >= 2:
                        status, message = "lp_failure", loop.last_lp_status
                        break
                    continue
                self._decide(loop, step)
                if self._wants_second_order(loop, step, iteration):
                    self._second_order_phase(loop, step, iteration)
                if self._wants_interior(loop, step):
                    remaining = s.time_limit_s - (time.perf_counter() - start_clock)
                    self._interior_phase(loop, step, remaining)
                reason = self._stop_reason(loop, step)
                if reason is not None:
                    status, message = reason
                    break
        except KeyboardInterrupt:
            status = "interrupted"
        return self._finish(loop, status, message, stop_when_feasible, start_clock)

    def _scales(self, initial: Trajectory) -> tuple[float, float, float, float]:
        """Trust scales ``(S_q, S_v, S_a, S_m)`` (see the module docstring)."""
        b = self.boundary
        T = initial.duration
        span = float(np.max(np.abs(b.goal - b.start))) if initial.n else 0.0
        q_scale = span if span > 1e-6 else 1.0
        model = self.dynamics.robot.model
        robot_mass = sum(float(model.inertias[j].mass) for j in range(1, model.njoints))
        return q_scale, q_scale / T, q_scale / T**2, max(1.0, 0.1 * robot_mass)

    def _start(self, initial: Trajectory) -> _Loop:
        s = self.settings
        current = self.evaluate(initial)
        #: the best feasible iterate so far, readable if the loop is broken off by an error
        self.best = current
        phase = "payload" if current.carried.feasible else "restore"
        return _Loop(
            current=current,
            best=current,
            initial=current,
            phase=phase,
            restore_merit=self.restoration_merit(initial) if phase == "restore" else 0.0,
            trust=TrustRegionState(s.initial_trust_radius),
            damping_factor=s.step_damping,
            sigma=s.proximal_weight,
            accepted=[(0, current)],
        )

    def _lp_step(self, loop: _Loop, iteration: int) -> _Step | None:
        """Build and solve the LP about the current iterate and judge its trial; None (and
        a record) when the back-end fails."""
        s = self.settings
        traj = loop.current.trajectory
        payload_phase = loop.phase == "payload"
        m0 = loop.current.carried.payload_kg if payload_phase else 0.0
        K, n = traj.nodes, traj.n
        t0 = time.perf_counter()
        points = self.points_of(traj)
        lin = self.dynamics.linearise(*points.states(traj), m0)
        t1 = time.perf_counter()
        damping = loop.damping_factor * max(1.0, m0) / (K * n) if payload_phase else 0.0
        layout = Layout(
            K,
            n,
            soft=self.soft,
            restoration=not payload_phase,
            damped=damping > 0,
            checks=points.count,
            torques=s.torque_columns,
        )
        q_scale, v_scale, a_scale, m_scale = self.scales
        problem = build_lp(
            layout,
            traj,
            m0,
            lin,
            self.actuators,
            self.boundary,
            TrustRegion(loop.trust.radius, q_scale, v_scale, a_scale, m_scale),
            weights=self.weights if self.soft else None,
            fixed_payload=not payload_phase,
            step_penalty=damping,
            points=points,
            proximal=loop.sigma * max(1.0, m0) if payload_phase else 0.0,
            holding=self.holding if payload_phase else None,
        )
        t2 = time.perf_counter()
        lp = solve_lp(problem, s.lp_solver)
        self.timing["linearisation"] += t1 - t0
        self.timing["assembly"] += t2 - t1
        self.timing["lp"] += lp.solve_time_s
        if not lp.found:
            loop.lp_failures += 1
            loop.last_lp_status = lp.status
            self._record(
                loop,
                IterationRecord(
                    iteration, loop.phase, loop.best.payload_kg, math.nan, math.nan, math.nan,
                    False, loop.trust.radius, math.nan, math.nan, lp.status, lp.solve_time_s,
                ),
            )
            loop.trust.radius *= 0.25
            return None
        loop.lp_failures = 0
        return self._judge(loop, iteration, traj, m0, lin, layout, lp)

    def _judge(self, loop: _Loop, iteration, traj, m0, lin, layout, lp: LPOutcome) -> _Step:
        """The trial of an LP's step, its actual gain against the LP's prediction."""
        s = self.settings
        dm, dq, dv, da = layout.unpack_step(lp.x)
        q_scale, v_scale, a_scale, _ = self.scales
        scaled = max(
            float(np.max(np.abs(dq) / q_scale)),
            float(np.max(np.abs(dv) / v_scale)),
            float(np.max(np.abs(da) / a_scale)),
        )
        trial = self.trial(traj, da)
        lp_tau = linearised_torque(lin, dq, dv, da, dm, traj.nodes)
        new_restore = math.nan
        if loop.phase == "payload":
            predicted = dm  # the model's gain in the merit (the damping price is not a gain)
            if self.soft:
                e1 = lp.x[layout.slices()["e"]]
                predicted -= self.terminal_cost(e1) - self.terminal_cost(
                    loop.current.terminal_error
                )
            candidate = self.evaluate(trial, lp_tau, m0 + dm)
            actual = self.merit(candidate) - self.merit(loop.current)
            violation = candidate.carried.violation
            tolerance = s.improvement_tolerance * max(1.0, m0)
        else:
            predicted = -loop.restore_merit - lp.objective
            new_restore = self.restoration_merit(trial)
            actual = new_restore - loop.restore_merit
            candidate = self.evaluate(trial, lp_tau, 0.0)
            violation = -new_restore
            # stationary when the LP can shave off < 0.1 % of the violation (unit radius)
            tolerance = max(1e-3 * -loop.restore_merit, 1e-12)
        ratio = actual / predicted if predicted > 0 else (1.0 if actual >= 0 else -math.inf)
        # criticality: the LP model's gain over a unit trust region is at most
        # predicted / min(radius, 1) (the gain is concave in the radius)
        criticality = predicted / min(loop.trust.radius, 1.0)
        return _Step(
            iteration=iteration,
            lp=lp,
            lin=lin,
            previous=traj,
            previous_kg=m0,
            candidate=candidate,
            predicted=predicted,
            actual=actual,
            ratio=ratio,
            accepted=bool(ratio >= s.accept_ratio and np.isfinite(actual)),
            scaled=scaled,
            violation=violation,
            stationary=criticality <= tolerance,
            new_restore=new_restore,
        )

    def _decide(self, loop: _Loop, step: _Step) -> None:
        """Take or refuse the step; update the trust region, the proximal weight, the best
        iterate, and record the subproblem."""
        s = self.settings
        phase = loop.phase
        if loop.sigma > 0:
            if not step.accepted or step.ratio < s.shrink_ratio:
                loop.sigma *= 4.0
            elif step.ratio > s.grow_ratio:
                loop.sigma = max(0.25 * loop.sigma, 1e-6 * s.proximal_weight)
        if step.accepted:
            loop.current = step.candidate
            loop.accepted.append((step.iteration, step.candidate))
            if phase == "restore":
                loop.restore_merit = step.new_restore
                if step.candidate.carried.feasible:
                    loop.phase = "payload"
        loop.trust.update(step.accepted, step.ratio, step.scaled, s)
        self._keep_best(loop)
        self._record(
            loop,
            IterationRecord(
                step.iteration, phase, loop.current.payload_kg, step.predicted, step.actual,
                step.ratio, step.accepted, loop.trust.radius, step.scaled, step.violation,
                step.lp.status, step.lp.solve_time_s,
            ),
        )

    def _keep_best(self, loop: _Loop) -> None:
        current, best = loop.current, loop.best
        if current.carried.feasible and (
            not best.carried.feasible or self.merit(current) >= self.merit(best)
        ):
            loop.best = current
            self.best = current

    def _record(self, loop: _Loop, record: IterationRecord) -> None:
        loop.history.append(record)
        if self.callback:
            self.callback(record)

    def _wants_second_order(self, loop: _Loop, step: _Step, iteration: int) -> bool:
        return bool(
            self.settings.second_order
            and step.accepted
            and loop.phase == "payload"
            and not self.soft
            and not step.stationary
            and iteration >= loop.next_second_order
        )

    def _second_order_phase(self, loop: _Loop, step: _Step, iteration: int) -> None:
        """Second-order steps after an accepted LP (:meth:`second_order`); backs off (waits
        twice as many LPs) each time none is accepted."""
        loop.current, taken = self.second_order(
            step.previous, step.previous_kg, step.lin, step.lp, loop.current, loop.history,
            loop.trust.radius,
        )
        if taken:
            loop.accepted.append((len(loop.history), loop.current))
            self._keep_best(loop)
            loop.trust.radius = max(loop.trust.radius, self.settings.initial_trust_radius)
            loop.second_order_wait = 1
        else:
            loop.second_order_wait *= 2
        loop.next_second_order = iteration + loop.second_order_wait

    def _interior_available(self) -> bool:
        """The interior-point phase is on, the terminal state hard and the scheme second
        order: explicit Euler's exact discrete optimum rides the limits where the
        interpolation between nodes misses them (measured: 2.7 % over on the dense grid at
        200 nodes on the seed task, not falling with refinement)."""
        s = self.settings
        if not s.interior_point or self.soft:
            return False
        return not get_scheme(s.scheme).pins_last_acceleration

    def _wants_interior(self, loop: _Loop, step: _Step) -> bool:
        s = self.settings
        if step.accepted and loop.phase == "payload" and step.lp.x is not None:
            loop.payload_lps += 1
        if loop.phase != "payload" or not self._interior_available():
            return False
        # once converged, never again; after a phase that did not converge, again after
        # ten more LPs, at most three phases a grid
        if loop.interior == "converged" or loop.interior_runs >= 3:
            return False
        if step.iteration < loop.next_interior:
            return False
        if not loop.current.carried.feasible or step.lp.z is None:
            return False
        if self.warm:
            return True
        small = step.accepted and step.actual < s.interior_trigger * max(
            1.0, loop.current.payload_kg
        )
        # LPs that keep gaining a few per cent each, trust-limited, on a curved ridge (a
        # near-critical UR10 transfer: 100 LPs at ~1 % each) are as much a cue as one small gain
        slow = loop.payload_lps >= INTERIOR_AFTER_LPS
        return loop.payload_lps >= 3 and (small or step.stationary or slow)

    def _interior_converged(self, loop: _Loop) -> bool:
        """The interior-point phase converged and its answer, the current iterate, holds
        every limit at the check points (in the payload phase)."""
        return (
            loop.phase == "payload"
            and loop.interior == "converged"
            and loop.current.carried.feasible
        )

    def _starts_by_interior(self, loop: _Loop, stop_when_feasible: bool) -> bool:
        """Whether a warm start (:attr:`warm`: the coarser grid's answer interpolated) that
        holds its limits goes to the interior-point phase before any LP.

        Its active set is known; the first LP (0.5-0.8 s on a 6- or 7-DOF arm at 100 nodes)
        only centred the phase with its duals.  Measured (the classic UR5, Panda, Panda lift
        and xArm7 transfers of benchmarks/vs_ipopt.py, a Z1 outside robots/): one LP fewer
        and the same or fewer Newton steps (xArm7 49 -> 43, Panda lift 42 -> 35, Z1 54 ->
        46), payloads the same or higher (Panda 32.0482 -> 32.0494 kg, Panda lift 17.1515
        -> 17.1561).  Session 7 had tried it without the smoothing term: mixed (Panda 52 ->
        58 steps)."""
        return (
            self.warm
            and not stop_when_feasible
            and loop.phase == "payload"
            and loop.interior_runs == 0
            and self._interior_available()
            and not self._at_holding_bound(loop.current)  # nothing to gain: no phase
        )

    def _restores_by_interior(self, loop: _Loop, stop_when_feasible: bool) -> bool:
        """Whether a start that exceeds its limits by a little (a warm start on a grid with
        more check points, or interpolated from a coarse grid) goes to the interior-point
        phase, which takes the excess back while it optimises, instead of the restoration
        LPs (which drop the payload to zero first, then climb back: measured 25 LPs a
        re-solve on a Panda lift)."""
        if stop_when_feasible or not self._interior_available():
            return False
        # the phase sees the linear rows' excess (control points: their true right-hand
        # sides, Layout.exact_rhs); a start outside a joint range stays with the LPs
        if loop.current.carried.range_violation > 1e-9:
            return False
        return -loop.restore_merit <= INTERIOR_RESTORATION

    def _interior_phase(
        self, loop: _Loop, step: _Step | None, time_left_s: float, infeasible_start=False
    ) -> None:
        """The interior-point phase from the current iterate (:mod:`loadcap.interior`);
        its answer replaces the current iterate when its closed-form payload is larger (from
        an infeasible start: when it carries a payload at all, the loop then in its payload
        phase)."""
        t0 = time.perf_counter()
        current = loop.current
        phase = InteriorPoint(
            self.dynamics,
            self.actuators,
            self.boundary,
            self.points_of(current.trajectory),
            self.holding,
            self.scales,
            smoothing=self.settings.interior_smoothing,
        )
        out = phase.run(
            current.trajectory,
            current.payload_kg,
            max_steps=self.settings.interior_steps,
            time_limit_s=max(time_left_s, 0.0),
            duals=None if step is None else step.lp.z,
            infeasible_start=infeasible_start,
            mu_floor=self.interior_mu_floor,
            payload_bound_kg=self.holding_bound_kg,
            carries_bound=self._carries_holding_bound,
        )
        # the scheme and the boundary states exactly (the KKT solve holds them to 1e-12)
        candidate = self.evaluate(
            self.trial(out.trajectory, np.zeros_like(out.trajectory.a)), None, out.payload_kg
        )
        actual = self.merit(candidate) - self.merit(current)
        # judged by the merit like any step: an answer a hair over a limit (the rows the
        # start exceeded within the tolerance keep that room) is taken, and the LPs polish it
        accepted = bool(np.isfinite(actual) and actual > 0)
        if infeasible_start:
            # from a start that exceeds its limits: taken when it exceeds them less (the
            # restoration's merit), in the payload phase once it carries a payload
            new_restore = self.restoration_merit(candidate.trajectory)
            accepted = candidate.carried.feasible or new_restore > loop.restore_merit
            actual = candidate.payload_kg if accepted else -math.inf
            if accepted:
                loop.restore_merit = new_restore
                if candidate.carried.feasible:
                    loop.phase = "payload"
        predicted = out.payload_kg - current.payload_kg
        elapsed = time.perf_counter() - t0
        self.timing["interior"] = self.timing.get("interior", 0.0) + elapsed
        if accepted:
            loop.current = candidate
            loop.accepted.append((len(loop.history) + 1, candidate))
            self._keep_best(loop)
        if not accepted:
            loop.interior = f"{out.ending}, not taken"
        elif candidate.carried.feasible:
            loop.interior = out.ending
        else:
            loop.interior = f"{out.ending}, polished by the LPs"
        loop.interior_runs += 1
        loop.next_interior = (0 if step is None else step.iteration) + 10
        self._record(
            loop,
            IterationRecord(
                len(loop.history) + 1, "interior", loop.current.payload_kg, predicted, actual,
                actual / predicted if predicted > 0 else math.nan, accepted, loop.trust.radius,
                math.nan, candidate.carried.violation,
                f"interior point: {out.iterations} Newton steps, {out.ending}", elapsed,
            ),
        )

    def _stop_reason(self, loop: _Loop, step: _Step) -> tuple[str, str] | None:
        """``(status, message)`` when the loop must stop after ``step``, else None; relaxes
        the experimental damping and proximal terms before convergence is declared."""
        s = self.settings
        payload_phase = loop.phase == "payload"
        if loop.phase == "restore" and step.stationary:
            return "infeasible", ""
        if loop.phase == "restore" and self.coarse and self._restoration_creeps(loop):
            return "infeasible", ""
        if payload_phase and step.stationary and loop.sigma > 0:
            loop.sigma = 0.0  # the proximal QP's gain understates the LP's: confirm with LPs
            return None
        if payload_phase and step.stationary and loop.damping_factor > 0:
            # the damped LP stalls before the undamped one: relax the damping, and declare
            # convergence only on the undamped LP
            loop.damping_factor *= 0.1
            if loop.damping_factor < 1e-3 * s.step_damping:
                loop.damping_factor = 0.0
            return None
        if self._interior_converged(loop):
            return "converged", INTERIOR_CONVERGED
        if self.coarse and payload_phase and loop.interior_runs and loop.current.carried.feasible:
            # a coarse grid's answer only starts the next grid: once its interior-point phase
            # has run, converged or not, the finer grid is better placed to go on (measured:
            # the classic Talos arm and Z1 transfers outside robots/, whose coarse phases ran
            # out of steps, 29 -> 19 and 22 -> 18 subproblems, 33 -> 24 s and 21 -> 16 s, the
            # same payloads; no benchmark row's path moved)
            return "converged", (
                f"coarse grid: its interior-point phase ended ({loop.interior}) and its "
                "iterate holds every limit; the answer starts the next grid"
            )
        if payload_phase and self._at_holding_bound(loop.current):
            return "converged", AT_HOLDING_BOUND
        small_step = step.accepted and step.scaled <= s.step_tolerance
        if payload_phase and (step.stationary or small_step) and loop.current.carried.feasible:
            return "converged", ""
        if payload_phase and loop.current.carried.feasible and self._no_progress(loop):
            return "converged", Status.CONVERGED.text + (
                f" (progress rule: the payload gained less than "
                f"{100 * s.progress_tolerance:.3g} % over the last {s.progress_window} "
                "subproblems)"
            )
        if loop.trust.radius < s.min_trust_radius:
            return "stalled", ""
        return None

    def _restoration_creeps(self, loop: _Loop) -> bool:
        """The last :data:`RESTORE_WINDOW` restoration LPs, all accepted, cut the mean
        violation by less than :data:`RESTORE_CREEP` (relative) together, or by less than
        :data:`RESTORE_CREEP_UNLOADED` while carrying no payload: on a coarse grid the finer
        one is better placed to finish (a coarse grid proves nothing about it)."""
        recent = loop.history[-RESTORE_WINDOW - 1 :]
        if len(recent) <= RESTORE_WINDOW or any(
            r.phase != "restore" or not r.accepted for r in recent
        ):
            return False
        unloaded = all(r.payload_kg <= UNLOADED_KG for r in recent)
        creep = RESTORE_CREEP_UNLOADED if unloaded else RESTORE_CREEP
        first, last = recent[0].violation, recent[-1].violation
        return first - last < creep * first

    def _at_holding_bound(self, it: Iterate) -> bool:
        """``it`` carries the holding bound (relative 1e-9) with every limit held and the
        goal reached (hard terminal): an optimum, whatever a subproblem would say."""
        c = it.carried
        return (
            not self.soft
            and c.feasible
            and math.isfinite(self.holding_bound_kg)
            and c.payload_kg >= self.holding_bound_kg * (1.0 - HOLDING_BOUND_RTOL)
        )

    def _carries_holding_bound(self, trajectory: Trajectory) -> bool:
        """Whether ``trajectory`` (made exact in the scheme and the boundary states, as the
        interior-point phase's answer is) carries the holding bound: :meth:`_at_holding_bound`
        of its iterate."""
        exact = self.trial(trajectory, np.zeros_like(trajectory.a))
        return self._at_holding_bound(self.evaluate(exact))

    def _no_progress(self, loop: _Loop) -> bool:
        """The payload gained less than ``progress_tolerance`` (relative) over the last
        ``progress_window`` subproblems, all of the payload phase."""
        s = self.settings
        window = s.progress_window
        if window <= 0 or len(loop.history) <= window:
            return False
        recent = loop.history[-window - 1 :]
        if any(r.phase == "restore" for r in recent):
            return False
        gained = recent[-1].payload_kg - recent[0].payload_kg
        return gained < s.progress_tolerance * max(1.0, recent[-1].payload_kg)

    def _finish(self, loop: _Loop, status, message, stop_when_feasible, start_clock):
        """The outcome: the best feasible iterate (or the least violating one) and words."""
        best = loop.best
        if stop_when_feasible and best.carried.feasible:
            status = "converged"
        if not best.carried.feasible:
            # nothing carries zero payload: report the least violating trajectory found
            best = loop.current
            if status != "interrupted":
                status = "infeasible"
        blocking = ""
        if status == "infeasible":
            blocking = self.describe_blocking(loop.current.trajectory)
            message = f"{Status.INFEASIBLE.text}: {blocking}"
        elif not message:
            message = Status(status).text
        timing = dict(self.timing)
        timing["loop"] = time.perf_counter() - start_clock
        return ILPOutcome(
            status, message, best, loop.initial, loop.history, timing, blocking, loop.accepted
        )

    def second_order(
        self,
        previous: Trajectory,
        previous_kg: float,
        lin: Linearisation,
        lp: LPOutcome,
        current: Iterate,
        history: list[IterationRecord],
        radius: float,
    ) -> tuple[Iterate, int]:
        """Newton steps on the active set of the LP solved at ``previous`` (:mod:`loadcap.eqp`),
        from the iterate ``current`` that LP's step produced.

        The first Hessian takes the LP's multipliers, the next ones the previous step's.
        Each step is shortened to the first linearised limit it would cross and to the trust
        radius, then judged like an LP's: by the payload its trial carries (closed form)
        against its predicted gain.  Returns the last accepted iterate and the number of
        steps accepted; a record per step goes to ``history`` (phase ``"second-order"``).
        """
        s = self.settings
        if lp.z is None:
            return current, 0
        points = self.points_of(previous)
        system, _ = build_eqp(
            previous, previous_kg, lin, self.actuators, self.boundary, points, self.holding
        )
        active = find_active(system, lp.x)
        c_tau, _, rhs = self.actuators.inequalities()
        ct = c_tau / rhs
        n_act = points.count * ct.size
        mine = active.rows[active.rows < n_act]
        lam = torque_multipliers(lp.z[:n_act][mine], mine, n_act, ct, points.count)
        q_scale, v_scale, a_scale, m_scale = self.scales
        K, n = previous.nodes, previous.n
        inv_scale = np.concatenate(
            [
                [1.0 / m_scale**2],
                np.full(K * n, 1.0 / q_scale**2),
                np.full(K * n, 1.0 / v_scale**2),
                np.full(K * n, 1.0 / a_scale**2),
            ]
        )
        taken = 0
        for _ in range(s.second_order_steps):
            traj = current.trajectory
            m0 = current.payload_kg
            t0 = time.perf_counter()
            states = points.states(traj)
            lin = self.dynamics.linearise(*states, m0)
            system, layout = build_eqp(
                traj, m0, lin, self.actuators, self.boundary, points, self.holding
            )
            # the limits on which the iterate sits belong to the working set too
            active = active.union(at_limit(system))
            H = lagrangian_hessian_columns(self.dynamics, layout, points, states, lam, m0)
            reg = s.second_order_regularisation * max(1.0, m0) * inv_scale
            step = solve_eqp(system, active, H, reg)
            t1 = time.perf_counter()
            self.timing["second_order"] = self.timing.get("second_order", 0.0) + t1 - t0
            if step is None:
                break
            dm, dq, dv, da = layout.unpack_step(step.d)
            full = max(
                float(np.max(np.abs(dq) / q_scale)),
                float(np.max(np.abs(dv) / v_scale)),
                float(np.max(np.abs(da) / a_scale)),
            )
            alpha = min(step.fraction, radius / full if full > 0 else 1.0)
            dm, dq, dv, da = alpha * dm, alpha * dq, alpha * dv, alpha * da
            tau_model = linearised_torque(lin, dq, dv, da, dm, K)
            candidate = self.evaluate(self.trial(traj, da), tau_model, m0 + dm)
            predicted = dm
            actual = self.merit(candidate) - self.merit(current)
            ratio = actual / predicted if predicted > 0 else (1.0 if actual >= 0 else -math.inf)
            accepted = bool(np.isfinite(actual) and actual > 0 and ratio >= s.accept_ratio)
            record = IterationRecord(
                len(history) + 1,
                "second-order",
                candidate.payload_kg if accepted else current.payload_kg,
                predicted,
                actual,
                ratio,
                accepted,
                radius,
                alpha * full,
                candidate.carried.violation,
                f"KKT of {step.active.size()} active limits, {step.dropped} dropped, "
                f"step fraction {alpha:.3g}",
                t1 - t0,
            )
            history.append(record)
            if self.callback:
                self.callback(record)
            if not accepted:
                break
            current = candidate
            taken += 1
            active = step.active
            kept = active.rows < n_act
            lam = torque_multipliers(
                step.z_rows[kept], active.rows[kept], n_act, ct, points.count
            )
            if predicted <= 1e-2 * s.improvement_tolerance * max(1.0, m0):
                break
        return current, taken

    def describe_blocking(self, trajectory: Trajectory) -> str:
        """Name the most violated limit of ``trajectory`` at zero payload."""
        use, times = self.use_without_payload(trajectory)
        k, r, i = np.unravel_index(np.argmax(use), use.shape)
        names = self.actuators.row_names()
        joint = self.dynamics.robot.joint_names[i]
        return (
            f"joint {joint!r} {names[r]} limit used at {use[k, r, i]:.3g}x "
            f"at t = {times[k]:.4g} s "
            f"even with zero payload"
        )


def linearised_torque(lin: Linearisation, dq, dv, da, dm, nodes: int | None = None) -> np.ndarray:
    """The LP's torque model ``tau + D_q dq + D_v dv + D_a da + w dm`` at the nodes ``(K, n)``.

    ``lin`` may cover more check points than the nodes; its first ``nodes`` are the nodes.
    """
    K = dq.shape[0] if nodes is None else nodes
    return (
        lin.tau[:K]
        + np.einsum("kij,kj->ki", lin.dtau_dq[:K], dq)
        + np.einsum("kij,kj->ki", lin.dtau_dv[:K], dv)
        + np.einsum("kij,kj->ki", lin.dtau_da[:K], da)
        + lin.w[:K] * dm
    )
