r"""Per-joint sizing: the peak torques ``T_i`` that minimise ``sum_i w_i T_i`` over the motion.

With the payload ``P`` fixed, find the motion and the per-joint torque ratings ``T`` that

.. math::

    \min_{x, T} \sum_i w_i T_i \quad\text{s.t.}\quad |\tau_i(t_c)| \le T_i
    \;\text{at every check point } c, \qquad T_i \ge |\tau^{hold}_i|,

the motion meeting the scheme, the boundary states (goal reached exactly), the joint ranges
and the actuators' speed limits (``speed_limits``: the box velocity or the linear model's
no-load speed; the torque-speed coupling of a linear model is not part of this question:
the answer is a box model ``|tau_i| <= T_i``), with
``tau = ID(q, v, a, P)`` and ``tau^hold`` the torques that hold ``P`` at rest at the held
ends (``ends = "held"``).  The check points are those of the payload LPs (nodes, and the
interval midpoints when ``midpoint_limits``).

The successive LP (:func:`build_peak_lp`) is the payload LP's transcription with other
columns: the step ``d`` of the trajectory (the :class:`~loadcap.transcription.Layout` with
torque columns, tied to the state by the linearised inverse dynamics,
:func:`~loadcap.transcription.torque_rows`), the mass column held at 0, and ``n`` columns
``T`` (absolute values)::

    min  w^T T
    s.t. +-(tau^0_ci + dtau_ci) - T_i <= 0          every check point c, joint i
         dtau_c - D_c d(state_c) = 0                (linearised inverse dynamics)
         scheme rows, start, goal                   (exact)
         range and speed rows at the control points (exact, trapezoid)
         lower - q^0 <= dq <= upper - q^0,  |v^0 + dv| <= speed_limit   at the nodes
         T >= |tau^hold|,  |dq| <= r S_q, |dv| <= r S_q / T_f, |da| <= r S_q / T_f^2

(trust scales as :mod:`loadcap.ilp`'s).  A step is accepted when the true objective
``sum w_i max_c |tau_i|`` (RNEA on the new motion) falls, with the ratio of the actual to
the predicted decrease above ``ACCEPT``; the radius halves (to half the step) below
``SHRINK`` and doubles above ``GROW`` when the step reached the box.  The loop stops when
the predicted decrease is below ``tolerance`` of the objective (``converged``), or the
radius below ``MIN_RADIUS``, or at ``max_iterations``.  The final motion is verified as a
payload answer is (:func:`loadcap.verify.verify`: correction torques, dense grid, shooting
defects) against the box limits ``(T, speed_limits)``: between the check points the torque
may exceed ``T`` by ``O(h)``, which the dense grid measures (``dense_use_max``).  A joint
whose peak is below ``VERIFY_FLOOR`` (1 %) of the largest is checked against that 1 % (a
UR5 wrist that needs 0.03 N m next to a shoulder's 188 N m: relative to 0.03 N m the checks
measured round-off and failed at 25 %).

Started from the motion of :func:`~loadcap.sizing.size_uniform` (``loadcap size
--per-joint`` does), every accepted step lowers the objective, so
``sum w_i T_i <= sum w_i max_c |tau_i^{uniform}| <= sum w_i s rated_i`` for any weights
``w >= 0``: the per-joint answer never costs more than the uniform one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from qpsolvers import Problem

from ..actuators import BoxActuators
from ..errors import InputError
from ..trajectory import CheckPoints, Trajectory, check_points
from ..transcription import (
    Boundary,
    Layout,
    range_control_rows,
    scheme_rows,
    speed_control_rows,
    torque_rows,
)
from .uniform import check_payload

#: accept a step when actual / predicted decrease exceeds this (and the objective falls)
ACCEPT = 1e-3
#: below this ratio the radius shrinks; above GROW (with the step on the box) it grows
SHRINK, GROW = 0.25, 0.75
#: radii, dimensionless (times the trust scales)
INITIAL_RADIUS, MIN_RADIUS, MAX_RADIUS = 0.25, 1e-7, 4.0
#: the verification's torque limit of a joint is at least this fraction of the largest peak
VERIFY_FLOOR = 0.01
#: consecutive LP failures that end the loop
MAX_LP_FAILURES = 4


def check_weights(weights, n: int, joint_names) -> np.ndarray:
    """``weights`` as ``(n,)`` non-negative finite numbers, not all zero (default ones)."""
    if weights is None:
        return np.ones(n)
    try:
        w = np.asarray(weights, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"weights: {weights!r} is not a vector of numbers") from None
    if w.size != n:
        raise InputError(
            f"weights: expected {n} values, one per joint ({', '.join(joint_names)}), got {w.size}"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InputError(f"weights must be finite numbers >= 0, got {w.tolist()}")
    if not np.any(w > 0):
        raise InputError("weights: at least one must be positive (all zero minimise nothing)")
    return w


@dataclass
class JointSizing:
    """Per-joint minimal peak torques and the motion that needs them.

    Attributes
    ----------
    status : str
        ``converged`` (stationary and verified), ``unverified`` (stationary, verification
        failed), ``max_iterations``, ``stalled`` (the radius collapsed), ``lp_failure``.
    message : str
    payload_kg : float
    weights : (n,) array
    peak_torque : (n,) array, N m (N)
        ``T_i = max(max_c |tau_i(t_c)|, |tau^hold_i|)`` of the final motion (RNEA).
    lp_peak_torque : (n,) array
        The last accepted LP's ``T`` (its linear model).
    holding_torque : (n,) array
        ``|tau^hold_i|``, the torque holding the payload at rest at the held ends.
    objective, start_objective : float
        ``sum w_i T_i`` of the answer and of the start.
    t, q, v, a : arrays
        The final motion at the nodes, ``(K,)`` and ``(K, n)``.
    tau : (K, n) array
        RNEA torques at the nodes.
    verification : dict
        :class:`loadcap.verify.Verification` against ``BoxActuators(T, speed_limits)``.
    iterations : int
    history : list of dict
        Per LP: ``objective``, ``predicted``, ``actual``, ``ratio``, ``accepted``, ``radius``.
    time_s : float
    joint_names : list of str
    """

    status: str
    message: str
    payload_kg: float
    weights: np.ndarray
    peak_torque: np.ndarray
    lp_peak_torque: np.ndarray
    holding_torque: np.ndarray
    objective: float
    start_objective: float
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    verification: dict = field(default_factory=dict)
    iterations: int = 0
    history: list = field(default_factory=list)
    time_s: float = 0.0
    joint_names: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain data (arrays as lists, non-finite numbers as None)."""
        from ..verify import _clean

        return _clean(dict(self.__dict__))

    def summary(self) -> str:
        per = ", ".join(
            f"{name} {t:.4g}" + (" (holding)" if t <= h * (1 + 1e-9) and h > 0 else "")
            for name, t, h in zip(
                self.joint_names, self.peak_torque, self.holding_torque, strict=True
            )
        )
        v = self.verification or {}
        return "\n".join(
            [
                f"per joint:       {self.status}: {self.message}",
                f"peak torques:    {per} N m (weights {', '.join(f'{x:g}' for x in self.weights)})",
                f"objective:       sum w T = {self.objective:.5g} (start "
                f"{self.start_objective:.5g}), {self.iterations} LPs, {self.time_s:.1f} s",
                f"verification:    {'passed' if v.get('passed') else 'FAILED'} (dense-grid use "
                f"{v.get('dense_use_max', math.nan):.4f} of T)",
            ]
        )


def build_peak_lp(
    layout: Layout,
    trajectory: Trajectory,
    lin,
    points: CheckPoints,
    speed: BoxActuators,
    boundary: Boundary,
    radius: float,
    scales: tuple[float, float, float],
    weights: np.ndarray,
    floor: np.ndarray,
) -> Problem:
    """The LP of the module docstring about ``trajectory``; columns ``layout.size + n``.

    Parameters
    ----------
    layout : Layout
        With ``torques=True`` (and ``checks`` = the check points beyond the nodes).
    trajectory : Trajectory
    lin : Linearisation
        At the check points, with the payload.
    points : CheckPoints
    speed : BoxActuators
        Its velocity rows are the speed limits (its effort is not used).
    boundary : Boundary
    radius : float
    scales : (S_q, S_v, S_a)
    weights, floor : (n,) arrays
        ``w`` and the lower bounds of ``T`` (N m).
    """
    K, n = layout.nodes, layout.n
    N = layout.size + n
    T_cols = layout.size + np.arange(n)
    x0 = layout.pack(trajectory, 0.0)

    def widen(G):
        return sp.hstack([G, sp.csr_matrix((G.shape[0], n))], format="csr")

    C = points.count
    c3 = np.repeat(np.arange(C), n)
    i3 = np.tile(np.arange(n), C)
    rows = np.arange(C * n)
    tau0 = lin.tau.reshape(-1)
    G_parts, h_parts = [], []
    for sign in (1.0, -1.0):
        G_parts.append(
            sp.csr_matrix(
                (
                    np.concatenate([np.full(C * n, sign), -np.ones(C * n)]),
                    (
                        np.concatenate([rows, rows]),
                        np.concatenate([layout.tau(c3, i3), T_cols[i3]]),
                    ),
                ),
                shape=(C * n, N),
            )
        )
        h_parts.append(-sign * tau0)
    for G, h in (
        range_control_rows(layout, trajectory, boundary),
        speed_control_rows(layout, trajectory, speed),
    ):
        G_parts.append(widen(G))
        h_parts.append(h)
    E = scheme_rows(layout, trajectory.step, trajectory.scheme)
    A_parts = [widen(E), widen(torque_rows(layout, lin, points))]
    b_parts = [-(E @ x0), np.zeros(C * n)]
    idx = np.arange(n)
    for cols, rhs in (
        (layout.q(0, idx), boundary.start - trajectory.q[0]),
        (layout.v(0, idx), boundary.start_velocity - trajectory.v[0]),
        (layout.q(K - 1, idx), boundary.goal - trajectory.q[-1]),
        (layout.v(K - 1, idx), boundary.goal_velocity - trajectory.v[-1]),
    ):
        A_parts.append(sp.csr_matrix((np.ones(n), (idx, cols)), shape=(n, N)))
        b_parts.append(rhs)
    sl = layout.slices()
    big = 1e9
    lb, ub = np.zeros(N), np.zeros(N)
    q_scale, v_scale, a_scale = scales
    q_box = radius * q_scale
    v_box = radius * v_scale
    a_box = radius * a_scale
    q0, v0 = trajectory.q.reshape(-1), trajectory.v.reshape(-1)
    lb[sl["q"]] = np.maximum(np.tile(boundary.lower, K) - q0, -q_box)
    ub[sl["q"]] = np.minimum(np.tile(boundary.upper, K) - q0, q_box)
    vmax = np.tile(speed.velocity, K)
    lb[sl["v"]] = np.maximum(-vmax - v0, -v_box)
    ub[sl["v"]] = np.minimum(vmax - v0, v_box)
    # an iterate a hair outside a bound (round-off) keeps d = 0 inside its box
    for key in ("q", "v"):
        lb[sl[key]] = np.minimum(lb[sl[key]], 0.0)
        ub[sl[key]] = np.maximum(ub[sl[key]], 0.0)
    lb[sl["a"]], ub[sl["a"]] = -a_box, a_box
    lb[sl["tau"]], ub[sl["tau"]] = -big, big
    lb[T_cols], ub[T_cols] = floor, big
    c = np.zeros(N)
    c[T_cols] = weights
    return Problem(
        P=sp.csc_matrix((N, N)),
        q=c,
        G=sp.vstack(G_parts, format="csc"),
        h=np.concatenate(h_parts),
        A=sp.vstack(A_parts, format="csc"),
        b=np.concatenate(b_parts),
        lb=lb,
        ub=ub,
    )


class _Peaks:
    """The true objective of a motion: RNEA at the check points."""

    def __init__(self, dynamics, points, payload_kg, weights, floor) -> None:
        self.dynamics, self.points, self.payload = dynamics, points, payload_kg
        self.weights, self.floor = weights, floor

    def __call__(self, traj: Trajectory) -> tuple[float, np.ndarray]:
        q, v, a = self.points.states(traj)
        tau = self.dynamics.inverse_dynamics(q, v, a, self.payload)
        peak = np.maximum(np.max(np.abs(tau), axis=0), self.floor)
        return float(self.weights @ peak), peak


def _check_start(task, traj: Trajectory, speed_limits: np.ndarray) -> None:
    """The start must meet the speed limits and the ranges (the loop keeps them, it does
    not restore them)."""
    names = task.robot.joint_names
    use = np.max(np.abs(traj.v), axis=0) / speed_limits
    if np.any(use > 1 + 1e-6):
        i = int(np.argmax(use))
        raise InputError(
            f"the starting motion moves joint {names[i]!r} at {use[i]:.4g} times its speed "
            "limit; per-joint sizing keeps the speed limits from a start that meets them: "
            "start from the uniform sizing's motion (loadcap size --per-joint does)"
        )
    lo, hi = task.robot.limits.lower, task.robot.limits.upper
    out = np.maximum(lo - traj.q, traj.q - hi).max(axis=0)
    if np.any(out > 1e-9):
        i = int(np.argmax(out))
        raise InputError(
            f"the starting motion leaves the range of joint {names[i]!r} by {out[i]:.3g}; "
            "start from a motion within the ranges"
        )


def size_joints(
    task,
    payload_kg: float,
    weights=None,
    initial: Trajectory | None = None,
    *,
    max_iterations: int = 200,
    tolerance: float = 1e-5,
    progress: Callable[[str], None] | None = None,
) -> JointSizing:
    """Per-joint peak torques minimising ``sum w_i T_i`` (module docstring).

    Parameters
    ----------
    task : Task
        Its speed limits, ranges, ends, nodes, scheme and check points are used; its torque
        limits are not (the answer replaces them).
    payload_kg : float
        ``P > 0``, kg.
    weights : (n,) array, optional
        ``w_i >= 0``, not all zero (default ones: the sum of the peak torques, N m).
    initial : Trajectory, optional
        The start (default the quintic); it must meet the speed limits and ranges.
    max_iterations : int
        Largest number of LPs.
    tolerance : float
        Stop when the predicted decrease is below ``tolerance`` times the objective.
    progress : callable(str), optional
        One line per LP.

    Returns
    -------
    JointSizing

    Raises
    ------
    InputError
        Bad payload or weights, a start outside the speed limits or ranges.
    """
    from ..dynamics.pinocchio_ import PinocchioDynamics
    from ..holding import held_poses
    from ..lp import solve_lp
    from ..solve import starting_trajectory
    from ..verify import verify

    clock = time.perf_counter()
    P = check_payload(payload_kg)
    n, names = task.n, list(task.robot.joint_names)
    w = check_weights(weights, n, names)
    s = task.settings
    if s.terminal != "hard":
        task = task.with_settings(terminal="hard")  # the goal is reached exactly
    say = progress or (lambda line: None)
    dynamics = PinocchioDynamics(task.robot, task.payload)
    boundary = Boundary.of_task(task)
    speed_limits = task.actuators.speed_limits
    speed = BoxActuators(np.ones(n), speed_limits)
    traj = starting_trajectory(task, initial)
    _check_start(task, traj, speed_limits)
    K = traj.nodes
    points = check_points(K, traj.duration, s.scheme, midpoints=s.midpoint_limits)
    layout = Layout(nodes=K, n=n, checks=points.count if points.count > K else 0, torques=True)
    poses = held_poses(boundary) if s.ends == "held" else np.zeros((0, n))
    zero = np.zeros_like(poses)
    floor = (
        np.max(np.abs(dynamics.inverse_dynamics(poses, zero, zero, P)), axis=0)
        if poses.size
        else np.zeros(n)
    )
    peaks = _Peaks(dynamics, points, P, w, floor)
    span = float(np.max(np.abs(task.goal - task.start)))
    q_scale = span if span > 1e-6 else 1.0
    scales = (q_scale, q_scale / traj.duration, q_scale / traj.duration**2)
    J, peak = peaks(traj)
    J_start = J
    lp_peak = peak.copy()
    tau_lp = dynamics.inverse_dynamics(traj.q, traj.v, traj.a, P)
    radius = INITIAL_RADIUS
    history: list[dict] = []
    status, message = "max_iterations", f"stopped at the iteration limit ({max_iterations} LPs)"
    failures = 0
    for k in range(max_iterations):
        lin = dynamics.linearise(*points.states(traj), P)
        problem = build_peak_lp(
            layout, traj, lin, points, speed, boundary, radius, scales, w, floor
        )
        out = solve_lp(problem, s.lp_solver)
        if not out.found or out.x is None:
            failures += 1
            history.append({"objective": J, "lp_status": out.status, "accepted": False,
                            "radius": radius})  # fmt: skip
            if failures >= MAX_LP_FAILURES:
                status, message = "lp_failure", f"the LP back-end failed ({out.status})"
                break
            radius *= 0.25
            continue
        failures = 0
        x = out.x
        T_lp = x[layout.size :]
        predicted = J - float(w @ T_lp)
        if predicted <= tolerance * J:
            status = "converged"
            message = f"stationary after {k} LPs (predicted decrease {predicted:.3g} N m)"
            history.append({"objective": J, "predicted": predicted, "accepted": False,
                            "radius": radius})  # fmt: skip
            break
        _, dq, dv, da = layout.unpack_step(x[: layout.size])
        trial = Trajectory(traj.t, traj.q + dq, traj.v + dv, traj.a + da, traj.scheme)
        J_new, peak_new = peaks(trial)
        actual = J - J_new
        ratio = actual / predicted
        accepted = actual > 0 and ratio > ACCEPT
        scaled = max(
            float(np.max(np.abs(dq)) / q_scale),
            float(np.max(np.abs(dv)) / scales[1]),
            float(np.max(np.abs(da)) / scales[2]),
        )
        history.append({"objective": J_new if accepted else J, "predicted": predicted,
                        "actual": actual, "ratio": ratio, "accepted": accepted,
                        "radius": radius, "step": scaled})  # fmt: skip
        say(f"LP {k + 1}: sum w T {J_new:.6g} ({'accepted' if accepted else 'rejected'}, "
            f"ratio {ratio:.3g}, radius {radius:.3g})")  # fmt: skip
        if accepted:
            traj, J, peak = trial, J_new, peak_new
            lp_peak = T_lp.copy()
            dtau = x[layout.slices()["tau"]].reshape(points.count, n)
            tau_lp = (lin.tau + dtau)[:K]
        if ratio < SHRINK:
            radius = 0.5 * min(radius, scaled) if scaled > 0 else 0.5 * radius
        elif ratio > GROW and scaled >= 0.9 * radius:
            radius = min(2.0 * radius, MAX_RADIUS)
        if radius < MIN_RADIUS:
            status, message = "stalled", f"the trust region collapsed after {k + 1} LPs"
            break
    # a joint that needs almost no torque is checked against VERIFY_FLOOR of the largest
    # peak: relative checks of a near-zero rating measure round-off, not the answer
    effort = np.maximum(peak, VERIFY_FLOOR * max(float(peak.max()), 1e-9))
    check, tau_check = verify(dynamics, BoxActuators(effort, speed_limits), traj, P, tau_lp, s)
    verification = check.to_dict()
    if status == "converged" and not check.passed:
        status = "unverified"
        message += "; the verification failed: " + "; ".join(check.reasons)
    return JointSizing(
        status=status,
        message=message,
        payload_kg=P,
        weights=w,
        peak_torque=peak,
        lp_peak_torque=lp_peak,
        holding_torque=floor,
        objective=J,
        start_objective=J_start,
        t=traj.t.copy(),
        q=traj.q.copy(),
        v=traj.v.copy(),
        a=traj.a.copy(),
        tau=tau_check,
        verification=verification,
        iterations=len(history),
        history=history,
        time_s=time.perf_counter() - clock,
        joint_names=names,
    )
