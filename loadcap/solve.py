"""``solve``: task -> starting trajectory -> trust-region ILP -> verification -> result.

This module only orchestrates; each arrow lives in its own module
(:mod:`~loadcap.trajectory`, :mod:`~loadcap.ilp`, :mod:`~loadcap.verify`,
:mod:`~loadcap.result`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ._version import __version__
from .capacity import payload_along
from .dynamics.pinocchio_ import PinocchioDynamics
from .errors import LoadcapError
from .ilp import IterationRecord, PayloadILP
from .lp import check_solver
from .result import STATUS_TEXT, PayloadResult
from .task import Task
from .trajectory import Trajectory, quintic, resample
from .transcription import Boundary
from .verify import verify


def hand_model_for(task: Task):
    """The Rodrigues-Lagrange model of the task's robot and payload, or None (with why)."""
    from .dynamics.rodrigues_lagrange import RodriguesLagrangeModel

    robot = task.robot
    try:
        return RodriguesLagrangeModel.from_urdf(
            robot.urdf_path,
            payload_frame=robot.payload_frame,
            payload_com=task.payload.com_offset,
            payload_unit_inertia=task.payload.unit_inertia,
            locked_joints=robot.locked_joints or None,
            gravity=tuple(robot.model.gravity.linear),
        ), ""
    except LoadcapError as exc:
        return None, str(exc)


def starting_trajectory(task: Task, initial: Trajectory | None = None) -> Trajectory:
    """The quintic guess, or a user trajectory resampled onto the task's nodes and scheme."""
    s = task.settings
    if initial is None:
        return quintic(
            task.start,
            task.goal,
            task.duration,
            s.nodes,
            s.scheme,
            task.start_velocity,
            task.goal_velocity,
        )
    from .errors import InputError

    if initial.n != task.n:
        raise InputError(f"initial trajectory has {initial.n} joints, the robot {task.n}")
    if not math.isclose(initial.duration, task.duration, rel_tol=1e-9):
        raise InputError(
            f"initial trajectory lasts {initial.duration:g} s, the task {task.duration:g} s"
        )
    for what, got, want in (
        ("start", initial.q[0], task.start),
        ("start velocity", initial.v[0], task.start_velocity),
    ):
        if np.max(np.abs(got - want)) > 1e-9:
            raise InputError(
                f"initial trajectory's {what} {got.tolist()} is not the task's {want.tolist()}"
            )
    guess = resample(initial, s.nodes, s.scheme)
    if s.terminal == "hard":
        from .trajectory import project_to_goal

        guess = project_to_goal(
            guess.a,
            task.start,
            task.start_velocity,
            task.goal,
            task.goal_velocity,
            task.duration,
            s.scheme,
        )
    return guess


def solve(
    task: Task,
    initial: Trajectory | None = None,
    callback: Callable[[IterationRecord], None] | None = None,
    **overrides,
) -> PayloadResult:
    """Largest payload the task's arm can carry from start to goal in the task's duration.

    Parameters
    ----------
    task : Task
    initial : Trajectory, optional
        Starting trajectory (default: the rest-to-rest quintic).
    callback : callable(IterationRecord), optional
        Called after every LP (progress).
    **overrides
        Fields of :class:`~loadcap.settings.SolverSettings` (``nodes=200``,
        ``scheme="euler"``, ``lp_solver="highs"``, ...) or ``duration``.

    Returns
    -------
    PayloadResult
        ``status == "converged"`` only when the iteration converged *and* the answer passed
        verification; every other status says why, and the payload is then that of the
        best iterate found (which meets every limit at the nodes).
    """
    clock = time.perf_counter()
    if overrides:
        task = task.with_settings(**overrides)
    settings = task.settings
    check_solver(settings.lp_solver)
    robot = task.robot
    dynamics = PinocchioDynamics(robot, task.payload)
    boundary = Boundary(
        task.start,
        task.start_velocity,
        task.goal,
        task.goal_velocity,
        robot.limits.lower,
        robot.limits.upper,
    )
    guess = starting_trajectory(task, initial)
    before = payload_along(dynamics, guess, task.actuators, tolerance=settings.violation_tolerance)

    ilp = PayloadILP(dynamics, task.actuators, boundary, settings, callback)
    outcome = ilp.run(guess)
    best = outcome.iterate
    status, message = outcome.status, outcome.message
    timing = dict(outcome.timing_s)

    t_verify = time.perf_counter()
    tau_lp = best.tau_lp if best.tau_lp is not None else best.tau
    verification = {}
    tau_check = best.tau
    if best.carried.feasible:
        try:
            hand, why = hand_model_for(task) if settings.cross_check else (None, "")
            check, tau_check = verify(
                dynamics, task.actuators, best.trajectory, best.payload_kg, tau_lp, settings, hand
            )
        except KeyboardInterrupt:
            # the answer is kept, unverified: a Ctrl-C must not lose the result
            status, message = "interrupted", "interrupted during the verification; not verified"
        else:
            verification = check.to_dict()
            if why:
                verification["cross_check_unavailable"] = why
            if status == "converged" and not check.passed:
                status = "unverified"
                message = "the iteration converged but the verification failed: " + "; ".join(
                    check.reasons
                )
    timing["verification"] = time.perf_counter() - t_verify
    timing["total"] = time.perf_counter() - clock
    if status != "converged" and not message:
        message = STATUS_TEXT.get(status, status)

    traj = best.trajectory
    initial_tau = outcome.initial.tau if outcome.initial.tau is not None else np.zeros_like(guess.q)
    return PayloadResult(
        status=status,
        message=message,
        payload_kg=float(best.payload_kg) if best.carried.feasible else 0.0,
        payload_before_kg=float(before.payload_kg) if before.feasible else 0.0,
        t=traj.t.copy(),
        q=traj.q.copy(),
        v=traj.v.copy(),
        a=traj.a.copy(),
        tau=np.asarray(tau_lp, dtype=float),
        tau_check=np.asarray(tau_check, dtype=float),
        initial={**guess.to_dict(), "tau": np.asarray(initial_tau).tolist()},
        history=[r.to_dict() for r in outcome.history],
        iterates=[
            {"iteration": k, "payload_kg": float(it.payload_kg), "tau": np.asarray(it.tau).tolist()}
            for k, it in outcome.accepted
        ],
        verification=verification,
        timing_s=timing,
        task=task.to_dict(),
        joint_names=list(robot.joint_names),
        version=__version__,
    )
