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
from .capacity import CarriedPayload, carried_at, with_control_use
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
from .lp import LPOutcome, solve_lp
from .settings import SolverSettings
from .status import Status
from .trajectory import CheckPoints, Trajectory, check_points, integrate, project_to_goal
from .transcription import Boundary, Layout, TrustRegion, build_lp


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
        self._points: CheckPoints | None = None
        #: rows of the ends where the payload is held at rest (none in the classic form)
        self.holding = (
            holding_coefficients(dynamics, actuators, held_poses(boundary))
            if settings.ends == "held"
            else None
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
        """Check points of ``trajectory``'s grid (nodes, and midpoints if set)."""
        key = (trajectory.nodes, trajectory.duration, trajectory.scheme)
        if self._points_key != key:
            self._points = check_points(*key, midpoints=self.settings.midpoint_limits)
            self._points_key = key
        return self._points

    def use_without_payload(self, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Limit use ``(C, r, n)`` at zero payload and the check-point times ``(C,)``."""
        points = self.points_of(trajectory)
        q, v, a = points.states(trajectory)
        tau = self.dynamics.inverse_dynamics(q, v, a, 0.0)
        c_tau, c_v, rhs = self.actuators.inequalities()
        use = (c_tau[None] * tau[:, None, :] + c_v[None] * v[:, None, :]) / rhs[None]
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
        """Iterate from ``initial``.

        With ``stop_when_feasible`` the loop ends (status ``converged``) at the first
        iterate that carries zero payload: a cheap feasibility test of the motion.
        """
        s = self.settings
        b = self.boundary
        K, n = initial.nodes, initial.n
        T = initial.duration
        span = float(np.max(np.abs(b.goal - b.start))) if n else 0.0
        q_scale = span if span > 1e-6 else 1.0
        robot_mass = sum(
            float(self.dynamics.robot.model.inertias[j].mass)
            for j in range(1, self.dynamics.robot.model.njoints)
        )
        m_scale = max(1.0, 0.1 * robot_mass)
        self.scales = (q_scale, q_scale / T, q_scale / T**2, m_scale)
        self.penalty = 1e3 * m_scale
        radius = s.initial_trust_radius
        failed_radius = math.inf
        damping_factor = s.step_damping
        sigma = s.proximal_weight
        start_clock = time.perf_counter()

        current = self.evaluate(initial)
        initial_it = current
        best = current
        #: the best feasible iterate so far, readable if the loop is broken off by an error
        self.best = current
        history: list[IterationRecord] = []
        phase = "payload" if current.carried.feasible else "restore"
        restore_merit = self.restoration_merit(initial) if phase == "restore" else 0.0
        status, message = "max_iterations", ""
        lp_failures = 0
        lp_tau: np.ndarray | None = None
        accepted_list: list[tuple[int, Iterate]] = [(0, current)]
        next_second_order, second_order_wait = 1, 1

        try:
            for iteration in range(1, s.max_iterations + 1):
                if stop_when_feasible and phase == "payload":
                    status = "converged"
                    break
                if time.perf_counter() - start_clock > s.time_limit_s:
                    status = "time_limit"
                    break
                traj = current.trajectory
                m0 = current.carried.payload_kg if phase == "payload" else 0.0
                t0 = time.perf_counter()
                points = self.points_of(traj)
                lin = self.dynamics.linearise(*points.states(traj), m0)
                t1 = time.perf_counter()
                damping = damping_factor * max(1.0, m0) / (K * n) if phase == "payload" else 0.0
                layout = Layout(
                    K,
                    n,
                    soft=self.soft,
                    restoration=phase == "restore",
                    damped=damping > 0,
                    checks=points.count,
                    torques=s.torque_columns,
                )
                trust = TrustRegion(radius, q_scale, q_scale / T, q_scale / T**2, m_scale)
                problem = build_lp(
                    layout,
                    traj,
                    m0,
                    lin,
                    self.actuators,
                    b,
                    trust,
                    weights=self.weights if self.soft else None,
                    fixed_payload=phase == "restore",
                    step_penalty=damping,
                    points=points,
                    proximal=sigma * max(1.0, m0) if phase == "payload" else 0.0,
                    holding=self.holding if phase == "payload" else None,
                )
                t2 = time.perf_counter()
                lp = solve_lp(problem, s.lp_solver)
                self.timing["linearisation"] += t1 - t0
                self.timing["assembly"] += t2 - t1
                self.timing["lp"] += lp.solve_time_s
                if not lp.found:
                    lp_failures += 1
                    record = IterationRecord(
                        iteration,
                        phase,
                        best.payload_kg,
                        math.nan,
                        math.nan,
                        math.nan,
                        False,
                        radius,
                        math.nan,
                        math.nan,
                        lp.status,
                        lp.solve_time_s,
                    )
                    history.append(record)
                    if self.callback:
                        self.callback(record)
                    if lp_failures >= 2:
                        status, message = "lp_failure", lp.status
                        break
                    radius *= 0.25
                    continue
                lp_failures = 0
                d = lp.x
                dm, dq, dv, da = layout.unpack_step(d)
                scaled = max(
                    float(np.max(np.abs(dq) / q_scale)),
                    float(np.max(np.abs(dv) / (q_scale / T))),
                    float(np.max(np.abs(da) / (q_scale / T**2))),
                )
                trial_traj = self.trial(traj, da)
                lp_tau = linearised_torque(lin, dq, dv, da, dm, K)
                if phase == "payload":
                    merit0 = self.merit(current)
                    # the model's gain in the merit (the damping price is not a gain)
                    predicted = dm
                    if self.soft:
                        e1 = d[layout.slices()["e"]]
                        e0 = current.terminal_error
                        predicted -= self.terminal_cost(e1) - self.terminal_cost(e0)
                    candidate = self.evaluate(trial_traj, lp_tau, m0 + dm)
                    actual = self.merit(candidate) - merit0
                    violation = candidate.carried.violation
                else:
                    predicted = -restore_merit - lp.objective
                    new_restore = self.restoration_merit(trial_traj)
                    actual = new_restore - restore_merit
                    candidate = self.evaluate(trial_traj, lp_tau, 0.0)
                    violation = -new_restore
                ratio = actual / predicted if predicted > 0 else (1.0 if actual >= 0 else -math.inf)
                accepted = ratio >= s.accept_ratio and np.isfinite(actual)
                # criticality: the LP model's gain over a unit trust region is at most
                # predicted / min(radius, 1) (the gain is concave in the radius)
                criticality = predicted / min(radius, 1.0)
                # restoring: stationary when the LP can shave off less than 0.1 % of the
                # violation over a unit trust region
                tolerance = (
                    s.improvement_tolerance * max(1.0, m0)
                    if phase == "payload"
                    else max(1e-3 * -restore_merit, 1e-12)
                )
                stationary = criticality <= tolerance

                if sigma > 0:
                    if not accepted or ratio < s.shrink_ratio:
                        sigma *= 4.0
                    elif ratio > s.grow_ratio:
                        sigma = max(0.25 * sigma, 1e-6 * s.proximal_weight)
                if accepted:
                    current = candidate
                    accepted_list.append((iteration, candidate))
                    if phase == "restore":
                        restore_merit = new_restore
                        if candidate.carried.feasible:
                            phase = "payload"
                    if ratio > s.grow_ratio and scaled >= 0.9 * radius:
                        # grow, but not straight back to a radius that just failed
                        radius = min(
                            2.0 * radius, s.max_trust_radius, max(radius, 0.8 * failed_radius)
                        )
                        failed_radius *= 1.5
                    elif ratio < s.shrink_ratio:
                        radius = max(0.5 * scaled, 0.25 * radius)
                else:
                    failed_radius = min(scaled, radius)
                    radius = max(0.5 * failed_radius, 0.1 * radius) if scaled > 0 else 0.5 * radius
                if current.carried.feasible and (
                    not best.carried.feasible or self.merit(current) >= self.merit(best)
                ):
                    best = current
                    self.best = best
                record = IterationRecord(
                    iteration,
                    phase if accepted else ("payload" if phase == "payload" else "restore"),
                    current.payload_kg,
                    predicted,
                    actual,
                    ratio,
                    bool(accepted),
                    radius,
                    scaled,
                    violation,
                    lp.status,
                    lp.solve_time_s,
                )
                history.append(record)
                if self.callback:
                    self.callback(record)
                if (
                    s.second_order
                    and accepted
                    and phase == "payload"
                    and not self.soft
                    and not stationary
                    and iteration >= next_second_order
                ):
                    current, taken = self.second_order(
                        traj, m0, lin, lp, current, history, radius
                    )
                    if taken:
                        accepted_list.append((len(history), current))
                        if self.merit(current) >= self.merit(best):
                            best = current
                            self.best = best
                        radius = max(radius, s.initial_trust_radius)
                        second_order_wait = 1
                    else:
                        second_order_wait *= 2
                    next_second_order = iteration + second_order_wait
                if phase == "restore" and stationary:
                    status = "infeasible"
                    break
                if phase == "payload" and sigma > 0 and stationary:
                    # the proximal QP's gain understates the LP's: confirm with pure LPs
                    sigma = 0.0
                    continue
                if phase == "payload" and damping_factor > 0 and stationary:
                    # the damped LP stalls before the undamped one: relax the damping, and
                    # declare convergence only on the undamped LP
                    damping_factor *= 0.1
                    if damping_factor < 1e-3 * s.step_damping:
                        damping_factor = 0.0
                    continue
                if phase == "payload" and (stationary or (accepted and scaled <= s.step_tolerance)):
                    if current.carried.feasible:
                        status = "converged"
                        break
                if radius < s.min_trust_radius:
                    status = "stalled"
                    break
            else:
                status = "max_iterations"
        except KeyboardInterrupt:
            status = "interrupted"

        if stop_when_feasible and best.carried.feasible:
            status = "converged"
        if not best.carried.feasible:
            # nothing carries zero payload: report the least violating trajectory found
            best = current
            if status != "interrupted":
                status = "infeasible"
        blocking = ""
        if status == "infeasible":
            blocking = self.describe_blocking(current.trajectory)
            message = f"{Status.INFEASIBLE.text}: {blocking}"
        elif not message:
            message = Status(status).text
        timing = dict(self.timing)
        timing["loop"] = time.perf_counter() - start_clock
        return ILPOutcome(
            status, message, best, initial_it, history, timing, blocking, accepted_list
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
