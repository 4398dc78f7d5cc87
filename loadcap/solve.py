"""``solve``: task -> starting trajectory -> trust-region ILP -> verification -> result.

This module only orchestrates; each arrow lives in its own module
(:mod:`~loadcap.feasibility`, :mod:`~loadcap.trajectory`, :mod:`~loadcap.ilp`,
:mod:`~loadcap.verify`, :mod:`~loadcap.result`).

What can go wrong, and what :func:`solve` returns then (never a traceback for a hard
problem; malformed input raises a :class:`~loadcap.errors.LoadcapError` before any work):

- a start or goal state that violates the limits by itself (the arm cannot even be held
  there): status ``infeasible`` before any LP, the message naming state, joint and limit;
- a motion impossible with zero payload: ``infeasible``, the limit that blocks it, and the
  shortest duration that is feasible with zero payload (bisection,
  :func:`~loadcap.feasibility.search_shortest_duration`), also in
  ``shortest_feasible_duration_s``;
- the LP back-end failing, or the time limit reached, while no trajectory carrying zero
  payload is known yet: ``lp_failure`` or ``time_limit``, not ``infeasible`` (nothing was
  shown); :func:`honest_status` reads that off the loop's history;
- the LP back-end failing later: ``lp_failure`` with the last verified iterate (the LP
  layer first retries a failed LP with a second back-end, :mod:`loadcap.lp`);
- the iteration or time limit: ``max_iterations`` / ``time_limit`` with the best verified
  iterate;
- any other exception inside the loop (a numerical breakdown): ``numerical_failure`` with
  the starting trajectory as the answer when it carries a payload, the history kept;
- an exception inside the verification: ``unverified``, the answer kept.
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable

import numpy as np

from ._version import __version__
from .capacity import payload_along
from .continuation import (
    GridRun,
    Verdict,
    grid_schedule,
    range_tolerance,
    refine_until_verified,
    solve_on_grids,
)
from .dynamics.pinocchio_ import PinocchioDynamics
from .errors import LoadcapError
from .feasibility import boundary_state_problems, search_shortest_duration
from .holding import end_payloads, held_poses, holding_coefficients, limited_by
from .ilp import ILPOutcome, IterationRecord, PayloadILP
from .lp import check_solver
from .result import PayloadResult
from .status import Status, status_text
from .task import Task
from .trajectory import Trajectory, resample
from .transcription import Boundary
from .verify import dense_check, verify

#: a coarse grid's interior-point phase stops at this barrier parameter (relative to the
#: payload) instead of 1e-10: its answer only starts the next grid, ~1e-3 of the payload
#: below the coarse optimum at most
COARSE_MU_FLOOR = 1e-6


def hand_model_arguments(task: Task) -> dict:
    """``RodriguesLagrangeModel.from_urdf``'s arguments for the task's robot and payload."""
    robot = task.robot
    return {
        "path": robot.urdf_path,
        "payload_frame": robot.payload_frame,
        "payload_com": task.payload.com_offset,
        "payload_unit_inertia": task.payload.unit_inertia,
        "locked_joints": robot.locked_joints or None,
        "gravity": tuple(robot.model.gravity.linear),
    }


def hand_model(task: Task):
    """The Rodrigues-Lagrange model of the task's robot and payload shape, read from the
    URDF (independent of Pinocchio; raises a :class:`LoadcapError` when it cannot)."""
    from .dynamics.rodrigues_lagrange import RodriguesLagrangeModel

    return RodriguesLagrangeModel.from_urdf(**hand_model_arguments(task))


def _import_hand_model_in_background(arguments: dict) -> None:
    """Start importing what the Rodrigues-Lagrange model needs (yourdfpy) in a thread of
    this process, where no child process builds the model
    (:mod:`~loadcap.dynamics.hand_process`) and the cache does not hold it
    (:mod:`~loadcap.dynamics.hand_cache`): it then interleaves with the solve rather than
    starting at the verification.  The import lock makes the verification's own import wait
    for it."""
    import atexit
    import sys
    import threading

    from .dynamics import hand_cache

    if "yourdfpy" in sys.modules or hand_cache.has(arguments):
        return

    def load() -> None:
        try:
            importlib.import_module("yourdfpy")
        except Exception:  # the verification's own import reports it
            pass

    thread = threading.Thread(target=load, name="loadcap-import", daemon=True)
    thread.start()
    atexit.register(thread.join)  # never cut an import short at the interpreter's exit


def hand_model_for(task: Task, child=None):
    """The cross-check model and why it is missing: ``(model or None, reason)``.

    ``child`` (:func:`loadcap.dynamics.hand_process.start`) is a model being built in
    another process; if that process failed, the model is built here instead."""
    if child is not None:
        try:
            child.ready()
            return child, ""
        except LoadcapError as exc:
            return None, str(exc)
        except Exception:  # the child died (ChildGone) or broke down: build it here
            pass
    try:
        return hand_model(task), ""
    except LoadcapError as exc:
        return None, str(exc)


def starting_trajectory(task: Task, initial: Trajectory | None = None) -> Trajectory:
    """The quintic guess, or a user trajectory resampled onto the task's nodes and scheme."""
    s = task.settings
    if initial is None:
        return task.quintic()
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


def _failed_lp(record: IterationRecord | None) -> bool:
    """The record is of an LP that the back-end failed (the loop stores no prediction)."""
    return record is not None and not math.isfinite(record.predicted)


def honest_status(outcome: ILPOutcome, settings) -> tuple[str, str]:
    """The loop's status and message, except that ``infeasible`` is kept only when the loop
    stopped for lack of progress or at its iteration limit: when the restoration phase
    ended on LP failures or at the time limit, nothing was shown infeasible."""
    status, message = outcome.status, outcome.message
    if status != "infeasible":
        return status, message
    last = outcome.history[-1] if outcome.history else None
    blocking = (
        f" (most violated at the last iterate: {outcome.blocking})" if outcome.blocking else ""
    )
    if _failed_lp(last):
        return "lp_failure", (
            f"the LP back-end failed before a trajectory carrying zero payload was found "
            f"({last.lp_status}); whether the motion is feasible is unknown{blocking}"
        )
    stationary_stop = (
        last is not None
        and not last.accepted
        and math.isfinite(last.predicted)
        and last.predicted <= settings.violation_tolerance * 1e-3
    )
    if outcome.timing_s.get("loop", 0.0) > settings.time_limit_s and not stationary_stop:
        return "time_limit", (
            "stopped at the time limit before a trajectory carrying zero payload was found; "
            f"whether the motion is feasible is unknown{blocking}"
        )
    if len(outcome.history) >= settings.max_iterations and not stationary_stop:
        message += f" (within the iteration limit of {settings.max_iterations} LPs)"
    return status, message


def _duration_clause(search) -> str:
    """The shortest-duration part of an ``infeasible`` message."""
    if search is None:
        return ""
    if search.duration_s is not None:
        return (
            f"; the shortest duration feasible with zero payload is {search.duration_s:.4g} s "
            f"(bisection, {search.evaluations} feasibility tests)"
        )
    return (
        f"; no duration feasible with zero payload was found ({search.reason} after "
        f"{search.evaluations} feasibility tests, bracket {search.bracket})"
    )


def _boundary_result(task, guess, dynamics, problems, clock) -> PayloadResult:
    """The answer when a boundary state fails by itself: no LP is worth solving."""
    tau = dynamics.inverse_dynamics(guess.q, guess.v, guess.a, 0.0)
    message = (
        "the start or goal state violates the limits by itself, before any motion: "
        + "; ".join(problems)
        + "; no trajectory or duration can help (change the state, the payload frame or "
        "the actuators)"
    )
    return PayloadResult(
        status="infeasible",
        message=message,
        payload_kg=0.0,
        payload_before_kg=0.0,
        t=guess.t.copy(),
        q=guess.q.copy(),
        v=guess.v.copy(),
        a=guess.a.copy(),
        tau=tau,
        tau_check=tau.copy(),
        initial={**guess.to_dict(), "tau": tau.tolist()},
        timing_s={"total": time.perf_counter() - clock},
        task=task.to_dict(),
        joint_names=list(task.robot.joint_names),
        version=__version__,
        shortest_feasible_duration_s=None,
    )


def _numerical_failure(ilp, guess, records, exc) -> ILPOutcome:
    """An outcome for a loop that raised: the best iterate it had, the history so far."""
    start = ilp.evaluate(guess)
    best = getattr(ilp, "best", None)
    if best is None or not best.carried.feasible:
        best, what = start, "the starting trajectory"
    else:
        what = "the best iterate found before"
    message = (
        f"the iteration broke down after {len(records)} LPs ({type(exc).__name__}: {exc}); "
        f"the answer is {what}"
    )
    return ILPOutcome("numerical_failure", message, best, start, list(records), dict(ilp.timing))


def holding_report(ends_setting: str, ends: dict, payload_kg: float, boundary) -> dict:
    """The result's ``holding`` entry: static payloads at the ends, what caps the answer,
    and (classic formulation) the ends whose static payload the answer exceeds."""
    held = ends_setting == "held"
    at_rest = {
        "start": not np.any(boundary.start_velocity != 0.0),
        "goal": not np.any(boundary.goal_velocity != 0.0),
    }
    report = {"ends": ends_setting, **{name: end.to_dict() for name, end in ends.items()}}
    for name in ends:
        report[name]["at_rest"] = bool(at_rest[name])
    considered = {name: end for name, end in ends.items() if at_rest[name]}
    report["limited_by"] = limited_by(payload_kg, considered, held)
    report["exceeds_holding_at"] = [
        name
        for name, end in ends.items()
        if np.isfinite(end.payload_kg) and payload_kg > end.payload_kg * (1 + 1e-6) + 1e-9
    ]
    return report


#: accepted iterates whose torques a result keeps (evenly spread, first and last included):
#: the figures draw five of them; every accepted iterate keeps its iteration and payload
ITERATE_TORQUES = 20


def iterate_records(accepted, keep: int = ITERATE_TORQUES) -> list[dict]:
    """The result's ``iterates``: ``iteration`` and ``payload_kg`` of every accepted iterate,
    ``tau`` ``(K, n)`` of at most ``keep`` of them spread evenly over the run, the first and
    the last included (one torque array per LP made 1000-LP result files reach 13 MB)."""
    count = len(accepted)
    spread = np.linspace(0, count - 1, min(keep, count)).round().astype(int) if count else []
    with_tau = {int(i) for i in spread}
    records = []
    for index, (k, it) in enumerate(accepted):
        record = {"iteration": k, "payload_kg": float(it.payload_kg)}
        if index in with_tau:
            record["tau"] = np.asarray(it.tau).tolist()
        records.append(record)
    return records


class _Grids:
    """Runs the loop on one grid after another (:class:`~loadcap.continuation.GridSolver`),
    sharing the task's iteration and time budgets, the record of every subproblem (numbered
    across the grids) and the verification of each grid's answer."""

    def __init__(self, task: Task, dynamics, boundary, callback, clock: float) -> None:
        self.task = task
        self.settings = task.settings
        self.dynamics = dynamics
        self.boundary = boundary
        self.callback = callback
        self.clock = clock
        self.records: list[IterationRecord] = []
        self.user_errors: list[BaseException] = []
        self.offset = 0
        self.verification_s = 0.0
        self._hand = None
        #: the cross-check model being built in another process (hand_process), or None
        self.child = None
        self._judge: PayloadILP | None = None  # evaluates warm starts (no loop run)
        #: check points added inside the intervals, per grid (nodes -> times, s)
        self.extra_times: dict[int, np.ndarray] = {}

    def record(self, rec: IterationRecord) -> None:
        rec.iteration += self.offset
        self.records.append(rec)
        if self.callback is not None:
            try:
                self.callback(rec)
            except BaseException as exc:  # the caller's own error is theirs: re-raised
                self.user_errors.append(exc)
                raise

    def spent(self) -> str:
        s = self.settings
        if len(self.records) >= s.max_iterations:
            return "max_iterations"
        if time.perf_counter() - self.clock > s.time_limit_s:
            return "time_limit"
        return ""

    def merit(self, trajectory: Trajectory) -> tuple[bool, float]:
        if self._judge is None:
            self._judge = PayloadILP(
                self.dynamics, self.task.actuators, self.boundary, self.settings
            )
        carried = self._judge.evaluate(trajectory).carried
        if carried.range_violation > self.settings.violation_tolerance:
            # the ranges are the LP's hard bounds: a start outside them (an interpolated
            # answer dipping past a range it rides) can make even the restoration LP
            # infeasible (a seed-arm motion starting on two range limits: lp_failure)
            return False, -math.inf
        if carried.feasible:
            return True, float(carried.payload_kg)
        return False, self._judge.restoration_merit(trajectory)

    def __call__(self, nodes, start, purpose, settings, warm=False) -> GridRun:
        s = self.settings
        settings = settings.replace(
            max_iterations=max(1, s.max_iterations - len(self.records)),
            time_limit_s=max(s.time_limit_s - (time.perf_counter() - self.clock), 1e-12),
        )
        self.offset = len(self.records)
        t0 = time.perf_counter()
        ilp = PayloadILP(self.dynamics, self.task.actuators, self.boundary, settings, self.record)
        ilp.extra_check_times = self._check_times(int(nodes))
        if purpose == "coarse":
            ilp.interior_mu_floor = COARSE_MU_FLOOR
            ilp.coarse = True
        ilp.warm = bool(warm)
        try:
            outcome = ilp.run(start)
        except Exception as exc:
            if self.user_errors and exc is self.user_errors[-1]:
                raise
            outcome = _numerical_failure(ilp, start, self.records[self.offset :], exc)
        for k, it in enumerate(outcome.accepted):
            outcome.accepted[k] = (it[0] + self.offset, it[1])
        status, message = honest_status(outcome, settings)
        run = GridRun(nodes, purpose, outcome, status, message, time.perf_counter() - t0)
        run.first_record = self.offset
        return run

    def excess_times(self, run: GridRun, tolerance_range: float) -> np.ndarray:
        best = run.outcome.iterate
        factor = self.settings.dense_factor
        _, _, _, dense, use = dense_check(
            self.dynamics, self.task.actuators, best.trajectory, best.payload_kg, factor
        )
        limits = self.dynamics.robot.limits
        excursion = np.maximum(limits.lower - dense.q, dense.q - limits.upper).max(axis=1)
        over = np.maximum(
            (use.max(axis=1) - 1.0) / self.settings.dense_tolerance,
            excursion / max(tolerance_range, 1e-300),
        )
        inside = np.arange(dense.t.size) % factor != 0  # not at a node (the last is one)
        worst: dict[int, int] = {}
        for j in np.flatnonzero(inside & (over > 0.5)):
            k = j // factor
            if k not in worst or over[j] > over[worst[k]]:
                worst[k] = j
        return dense.t[sorted(worst.values())]

    def add_check_points(self, nodes: int, times: np.ndarray) -> int:
        nodes = int(nodes)
        self.extra_times[nodes] = np.unique(np.concatenate([self._check_times(nodes), times]))
        return int(self.extra_times[nodes].size)

    def _check_times(self, nodes: int) -> np.ndarray:
        """The added check points of a grid of ``nodes`` nodes (s): those added on it, or
        on the finest coarser grid it refines."""
        below = [k for k in self.extra_times if k <= nodes]
        return self.extra_times[max(below)] if below else np.zeros(0)

    def hand(self):
        """The Rodrigues-Lagrange model (built once) and why it is missing."""
        if self._hand is None:
            self._hand = (
                hand_model_for(self.task, self.child) if self.settings.cross_check else (None, "")
            )
        return self._hand

    def verify(self, run: GridRun) -> Verdict:
        """The verification of ``run``'s answer and the status it gives."""
        t0 = time.perf_counter()
        try:
            return self._verdict(run)
        finally:
            self.verification_s += time.perf_counter() - t0

    def _checks(self, best, tau_lp):
        """:func:`~loadcap.verify.verify` of ``best`` with the cross-check model; if the
        process building that model died, it is built here and the checks run again."""
        from .dynamics.hand_process import ChildGone

        hand, why = self.hand()
        args = (self.dynamics, self.task.actuators, best.trajectory, best.payload_kg, tau_lp)
        try:
            return (*verify(*args, self.settings, hand), why)
        except ChildGone:
            self.child, self._hand = None, None
            hand, why = self.hand()
            return (*verify(*args, self.settings, hand), why)

    def _verdict(self, run: GridRun) -> Verdict:
        best = run.outcome.iterate
        status, message = run.status, run.message
        if not best.carried.feasible:
            return Verdict(status, message, None, best.tau)
        tau_lp = best.tau_lp if best.tau_lp is not None else best.tau
        try:
            check, tau_check, why = self._checks(best, tau_lp)
        except KeyboardInterrupt:
            # the answer is kept, unverified: a Ctrl-C must not lose the result
            msg = "interrupted during the verification; not verified"
            return Verdict("interrupted", msg, None, best.tau)
        except Exception as exc:  # a breakdown of the checks must not lose the answer either
            if status == "converged":
                status = "unverified"
            message = f"{message}; the verification failed to run ({type(exc).__name__}: {exc})"
            return Verdict(status, message, None, best.tau)
        verification = check.to_dict()
        if why:
            verification["cross_check_unavailable"] = why
        run.verification = {"verified": bool(check.passed), "dense_use_max": check.dense_use_max}
        if status == "converged" and not check.passed:
            status = "unverified"
            message = "the iteration converged but the verification failed: " + "; ".join(
                check.reasons
            )
        return Verdict(status, message, check, tau_check, verification)


def _total_timing(runs: list[GridRun]) -> dict[str, float]:
    """The loop's timings summed over the grids, s."""
    timing: dict[str, float] = {}
    for run in runs:
        for key, value in run.outcome.timing_s.items():
            timing[key] = timing.get(key, 0.0) + value
    return timing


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
        ``scheme="euler"``, ``lp_solver="highs"``, ...) or ``duration``.  With
        ``starts > 1`` the task is solved from several starts
        (:func:`loadcap.multistart.solve_starts`; ``callback`` is then not called, the
        starts run in other processes).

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
    child = None
    if settings.cross_check and settings.starts <= 1:
        # the cross-check model is built in another process meanwhile (hand_process)
        from .dynamics import hand_process

        arguments = hand_model_arguments(task)
        child = hand_process.start(arguments)
        if child is None:
            _import_hand_model_in_background(arguments)
    try:
        return _solve(task, initial, callback, clock, child)
    finally:
        if child is not None:
            child.close()


def _solve(task, initial, callback, clock, child) -> PayloadResult:
    """:func:`solve` after the overrides, with the cross-check's ``child`` (or None)."""
    settings = task.settings
    if settings.starts > 1:  # several starting trajectories, on a process pool
        from .multistart import solve_starts

        return solve_starts(task, initial=initial)
    robot = task.robot
    dynamics = PinocchioDynamics(robot, task.payload)
    boundary = Boundary.of_task(task)
    guess = starting_trajectory(task, initial)
    problems = boundary_state_problems(task)
    if problems:
        return _boundary_result(task, guess, dynamics, problems, clock)
    ends = end_payloads(dynamics, task.actuators, boundary)
    held = settings.ends == "held"
    before = payload_along(
        dynamics,
        guess,
        task.actuators,
        tolerance=settings.violation_tolerance,
        midpoints=settings.midpoint_limits,
        holding=holding_coefficients(dynamics, task.actuators, held_poses(boundary))
        if held
        else None,
    )

    grids = _Grids(task, dynamics, boundary, callback, clock)
    grids.child = child

    def start_on(nodes: int) -> Trajectory:
        return guess if nodes == settings.nodes else starting_on_grid(task, nodes, initial)

    runs = solve_on_grids(grid_schedule(settings.nodes, settings), start_on, grids, settings)
    status = runs[-1].status
    search = None
    if status == "infeasible":
        t_search = time.perf_counter()
        remaining = settings.time_limit_s - (t_search - clock)
        search = search_shortest_duration(
            task, known_infeasible=True, time_budget_s=max(remaining, 0.0)
        )
        runs[-1].message += _duration_clause(search)
        duration_search_s = time.perf_counter() - t_search
    verdict = grids.verify(runs[-1])
    limits = robot.limits
    verdict = refine_until_verified(
        runs,
        verdict,
        grids.verify,
        grids,
        start_on,
        settings,
        range_tolerance(limits.lower, limits.upper),
    )
    status, message = verdict.status, verdict.message
    if status == "stalled":  # the loop's one-line reason, with what to try next
        message = Status.STALLED.text
    timing = _total_timing(runs)
    if search is not None:
        timing["duration_search"] = duration_search_s
    timing["verification"] = grids.verification_s
    timing["total"] = time.perf_counter() - clock
    if status != "converged" and not message:
        message = status_text(status)
    return _result(grids, runs, verdict, status, message, guess, before, ends, search, timing)


def starting_on_grid(task: Task, nodes: int, initial: Trajectory | None) -> Trajectory:
    """:func:`starting_trajectory` on a grid of ``nodes`` nodes (a continuation level)."""
    return starting_trajectory(task.with_settings(nodes=nodes), initial)


def _result(grids, runs, verdict, status, message, guess, before, ends, search, timing):
    """The :class:`PayloadResult` of the last grid's answer.

    The starting trajectory and its payload are those of the requested grid, except when the
    solve ended on a coarse grid (a budget or failure stop): then those of that grid, so that
    the answer and its "before" are on the same grid.
    """
    task = grids.task
    final = runs[-1]
    outcome = final.outcome
    best = outcome.iterate
    if final.purpose == "coarse":
        start = outcome.initial
        before_kg = float(start.payload_kg) if start.carried.feasible else 0.0
        initial_traj, initial_tau = start.trajectory, start.tau
    else:
        before_kg = float(before.payload_kg) if before.feasible else 0.0
        initial_traj = guess
        first = runs[0].outcome.initial
        initial_tau = first.tau if runs[0].nodes == guess.nodes else None
        if initial_tau is None:
            initial_tau = grids.dynamics.inverse_dynamics(guess.q, guess.v, guess.a, before_kg)
    payload_kg = float(best.payload_kg) if best.carried.feasible else 0.0
    boundary = Boundary.of_task(task)
    holding = holding_report(task.settings.ends, ends, payload_kg, boundary)
    traj = best.trajectory
    tau_lp = best.tau_lp if best.tau_lp is not None else best.tau
    history = [{**rec.to_dict(), "nodes": run.nodes} for run in runs for rec in run.outcome.history]
    return PayloadResult(
        status=status,
        message=message,
        payload_kg=payload_kg,
        payload_before_kg=before_kg,
        t=traj.t.copy(),
        q=traj.q.copy(),
        v=traj.v.copy(),
        a=traj.a.copy(),
        tau=np.asarray(tau_lp, dtype=float),
        tau_check=np.asarray(verdict.tau_check, dtype=float),
        initial={**initial_traj.to_dict(), "tau": np.asarray(initial_tau).tolist()},
        history=history,
        iterates=iterate_records(outcome.accepted),
        verification=verdict.verification,
        timing_s=timing,
        task=task.to_dict(),
        joint_names=list(task.robot.joint_names),
        version=__version__,
        shortest_feasible_duration_s=None if search is None else search.duration_s,
        holding=holding,
        grids=[run.to_dict() for run in runs],
    )
