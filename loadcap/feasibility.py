"""Is the motion possible at all?  Boundary states, zero-payload feasibility, shortest duration.

Three questions asked before, or after, the payload optimisation:

:func:`boundary_state_problems`
    The start and goal states on their own, before any optimisation.  A rest-to-rest
    motion begins and ends with the arm held still, so at each boundary state the drive
    must deliver the holding torques ``tau = RNEA(q, v, a = 0)`` of the bare arm (zero
    payload) at the boundary velocity ``v``; every actuator row is checked there, and the
    velocity against the speed limit.  A state that fails cannot be helped by any
    trajectory or duration.
:func:`is_feasible`
    Can the arm make the motion in a given time with zero payload (the goal reached
    exactly, whatever the task's terminal setting)?  The trust-region loop
    of :mod:`loadcap.ilp` runs from the quintic with ``stop_when_feasible=True``: it ends as
    soon as an iterate carries zero payload (every limit met at the nodes with the full
    nonlinear dynamics), usually after a few LPs.  When the restoration phase stalls
    (its violation falls by less than :data:`STALL_DECREASE` over :data:`STALL_WINDOW`
    LPs), reaches :data:`FEASIBILITY_ITERATIONS` LPs or the LP back-end fails, the answer
    is "not shown feasible".  A ``True`` is a proof (a trajectory exists); a ``False`` is
    not, which keeps the search below on the safe side.
:func:`shortest_feasible_duration`
    Bisection on the duration: the upper bracket grows geometrically from the task's
    duration until a feasible one is found, then the bracket is halved until its width is
    below ``rel_tol`` of the upper end, with at most ``max_tests`` feasibility tests in all.
    The bisection runs on a grid of at most :data:`COARSE_NODES` nodes (the restoration
    LPs near the threshold are what costs, and they grow with the grid) and its answer is
    then confirmed on the task's own grid.  The answer is always a duration shown feasible
    on the task's grid, about ``rel_tol`` above the shortest one the restoration phase can
    show feasible (seed task: 0.292 s at 25, 40 and 100 nodes alike, 8-10 tests).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .dynamics.pinocchio_ import PinocchioDynamics
from .ilp import IterationRecord, PayloadILP
from .limits.base import row_use
from .task import MAX_DURATION_S, Task
from .transcription import Boundary

#: LPs allowed to one feasibility test (a feasible motion is usually shown in < 10)
FEASIBILITY_ITERATIONS = 25
#: largest grid of the duration bisection (its answer is confirmed on the task's grid)
COARSE_NODES = 25
#: the restoration phase is judged stalled when, over this many LPs, ...
STALL_WINDOW = 5
#: ... its mean limit violation falls by less than this fraction
STALL_DECREASE = 0.02


def boundary_state_problems(task: Task) -> list[str]:
    """What the start and goal states violate on their own (empty when nothing).

    Parameters
    ----------
    task : Task

    Returns
    -------
    list of str
        One sentence per violated limit, naming the state (``start``/``goal``), the joint,
        what it needs and how much of the limit that uses; speed limits first (a joint
        beyond its speed limit is not also reported for its torque).
    """
    robot, act = task.robot, task.actuators
    dynamics = PinocchioDynamics(robot, task.payload)
    tolerance = task.settings.violation_tolerance
    c_tau, c_v, rhs = act.inequalities()
    names = act.row_names()
    speed_limits = act.speed_limits
    problems = []
    for state, q, v in (
        ("start", task.start, task.start_velocity),
        ("goal", task.goal, task.goal_velocity),
    ):
        tau = dynamics.inverse_dynamics(q, v, np.zeros(task.n), 0.0)
        use = row_use(c_tau, c_v, rhs, tau, v)  # (r, n)
        moving = bool(np.any(v != 0.0))
        for i, joint in enumerate(robot.joint_names):
            unit = "m/s" if robot.joint_kinds[i] == "prismatic" else "rad/s"
            torque_unit = "N" if robot.joint_kinds[i] == "prismatic" else "N m"
            speed_use = abs(v[i]) / speed_limits[i]
            if speed_use > 1 + tolerance:
                problems.append(
                    f"{state} state: joint {joint!r} moves at {v[i]:.4g} {unit}, beyond its "
                    f"speed limit {speed_limits[i]:.4g} {unit} (used at {speed_use:.3g}x)"
                )
                continue
            r = int(np.argmax(use[:, i]))
            if use[r, i] > 1 + tolerance:
                what = (
                    "to pass through it without acceleration"
                    if moving
                    else "to hold the arm still there"
                )
                problems.append(
                    f"{state} state: joint {joint!r} needs {tau[i]:.4g} {torque_unit} {what} "
                    f"with zero payload; its {names[r]} limit is used at {use[r, i]:.3g}x"
                )
    return problems


@dataclass
class FeasibilityTest:
    """One zero-payload feasibility test (see :func:`feasibility_test`).

    Attributes
    ----------
    duration_s : float
    feasible : bool
        A trajectory carrying zero payload was found (a proof).
    verdict : str
        ``feasible``, ``boundary state`` (a boundary state fails by itself), ``stalled``
        (the restoration stopped improving), ``infeasible`` (the loop's own verdict),
        ``iteration limit``, ``time limit``, ``lp failure`` or ``interrupted``.
    lps : int
        LPs solved.
    time_s : float
    detail : str
        The loop's message (e.g. the limit that blocks).
    nodes : int
        Grid of the test.
    """

    duration_s: float
    feasible: bool
    verdict: str
    lps: int
    time_s: float
    detail: str = ""
    nodes: int = 0

    def to_dict(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "nodes": self.nodes,
            "feasible": self.feasible,
            "verdict": self.verdict,
            "lps": self.lps,
            "time_s": self.time_s,
            "detail": self.detail,
        }


class _Stalled(Exception):
    """Raised from the loop's callback to end a restoration that no longer progresses."""


def _stall_watch(window: int, decrease: float):
    """A callback that raises :class:`_Stalled` when the restoration stops improving, and
    the list of the records it saw."""
    records: list[IterationRecord] = []

    def watch(record: IterationRecord) -> None:
        records.append(record)
        if record.phase != "restore":
            return
        seen = [r.violation for r in records if r.accepted and math.isfinite(r.violation)]
        if len(seen) > window:
            before, now = seen[-window - 1], seen[-1]
            if before > 0 and (before - now) < decrease * before:
                raise _Stalled

    return watch, records


def feasibility_test(
    task: Task,
    duration: float | None = None,
    max_iterations: int = FEASIBILITY_ITERATIONS,
    time_limit_s: float = math.inf,
    check_boundary: bool = True,
) -> FeasibilityTest:
    """Whether ``task`` can be done in ``duration`` (default: its own) with zero payload.

    Parameters
    ----------
    task : Task
    duration : float, s, optional
    max_iterations : int
        LPs allowed (capped by the task's own ``max_iterations``).
    time_limit_s : float, s
        Wall-clock budget of the test.
    check_boundary : bool
        Check the boundary states first (:func:`boundary_state_problems`).

    Returns
    -------
    FeasibilityTest
    """
    clock = time.perf_counter()
    duration = task.duration if duration is None else float(duration)
    nodes = task.settings.nodes

    def result(feasible: bool, verdict: str, lps: int = 0, detail: str = "") -> FeasibilityTest:
        return FeasibilityTest(
            duration, feasible, verdict, lps, time.perf_counter() - clock, detail, nodes
        )

    if check_boundary:
        problems = boundary_state_problems(task)
        if problems:
            return result(False, "boundary state", detail="; ".join(problems))
    iterations = max(1, min(int(max_iterations), task.settings.max_iterations))
    budget = min(task.settings.time_limit_s, time_limit_s)
    if not budget > 0:
        return result(False, "time limit")
    # the goal is reached exactly: with a soft goal, staying short of it is always feasible
    tk = task.with_settings(
        duration=duration, max_iterations=iterations, time_limit_s=budget, terminal="hard"
    )
    s = tk.settings
    dynamics = PinocchioDynamics(tk.robot, tk.payload)
    boundary = Boundary.of_task(tk)
    guess = tk.quintic()
    watch, records = _stall_watch(STALL_WINDOW, STALL_DECREASE)
    ilp = PayloadILP(dynamics, tk.actuators, boundary, s, watch)
    try:
        outcome = ilp.run(guess, stop_when_feasible=True)
    except _Stalled:
        return result(False, "stalled", len(records), "the restoration phase stopped improving")
    lps = len(outcome.history)
    if outcome.status == "converged" and outcome.iterate.carried.feasible:
        return result(True, "feasible", lps)
    if outcome.status == "interrupted":
        return result(False, "interrupted", lps)
    last = outcome.history[-1] if outcome.history else None
    if last is not None and not math.isfinite(last.predicted):
        return result(False, "lp failure", lps, last.lp_status)
    if outcome.timing_s.get("loop", 0.0) > budget:
        return result(False, "time limit", lps, outcome.message)
    if lps >= iterations:
        return result(False, "iteration limit", lps, outcome.message)
    return result(False, "infeasible", lps, outcome.message)


def is_feasible(
    task: Task, duration: float | None = None, max_iterations: int = FEASIBILITY_ITERATIONS
) -> bool:
    """True when a trajectory is found that makes the motion in ``duration`` (default: the
    task's) with zero payload, every limit met at the nodes; see :func:`feasibility_test`."""
    return feasibility_test(task, duration, max_iterations).feasible


@dataclass
class DurationSearch:
    """The bisection of :func:`search_shortest_duration`.

    Attributes
    ----------
    duration_s : float or None
        Shortest duration shown feasible with zero payload on the task's grid (s); None
        when none was found.
    tests : list of FeasibilityTest
        Every feasibility test, in order (their ``nodes`` say on which grid).
    time_s : float
    bracket : (float or None, float or None)
        Longest duration not shown feasible, shortest shown feasible (s), on the grid of
        the bisection.
    reason : str
        Why the search stopped: ``converged`` (bracket narrower than the tolerance),
        ``test limit``, ``time limit``, ``longest duration reached``, ``boundary state``,
        ``no infeasible duration found`` (every duration tried was feasible),
        ``not confirmed`` (the coarse answer failed on the task's grid) or ``interrupted``.
    """

    duration_s: float | None
    tests: list[FeasibilityTest] = field(default_factory=list)
    time_s: float = 0.0
    bracket: tuple[float | None, float | None] = (None, None)
    reason: str = ""

    @property
    def evaluations(self) -> int:
        """Feasibility tests run."""
        return len(self.tests)

    def to_dict(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "reason": self.reason,
            "bracket_s": list(self.bracket),
            "evaluations": self.evaluations,
            "tests": [t.to_dict() for t in self.tests],
            "time_s": self.time_s,
        }


class _Budget:
    """Tests and seconds left to a search; runs the tests and records them."""

    def __init__(self, search: DurationSearch, max_tests: int, seconds: float, iterations: int):
        self.search = search
        self.max_tests = max_tests
        self.deadline = time.perf_counter() + seconds
        self.iterations = iterations

    def remaining(self) -> float:
        return self.deadline - time.perf_counter()

    def exhausted(self) -> str:
        if len(self.search.tests) >= self.max_tests:
            return "test limit"
        if self.remaining() <= 0:
            return "time limit"
        return ""

    def test(self, task: Task, duration: float) -> bool:
        outcome = feasibility_test(
            task, duration, self.iterations, self.remaining(), check_boundary=False
        )
        self.search.tests.append(outcome)
        if outcome.verdict == "interrupted":
            raise KeyboardInterrupt
        return outcome.feasible


def _bisect(task, budget: _Budget, lo, hi, rel_tol, growth, max_duration):
    """Bracket then bisect; returns ``(reason, lo, hi)`` (``reason`` empty when converged)."""
    if lo is None and hi is None:
        if budget.exhausted():
            return budget.exhausted(), lo, hi
        if budget.test(task, task.duration):
            hi = task.duration
        else:
            lo = task.duration
    while hi is None:  # grow until feasible
        if budget.exhausted():
            return budget.exhausted(), lo, hi
        duration = min(lo * growth, max_duration)
        if duration <= lo:
            return "longest duration reached", lo, hi
        if budget.test(task, duration):
            hi = duration
        else:
            lo = duration
    while lo is None:  # shrink until not feasible
        if budget.exhausted():
            return "no infeasible duration found", lo, hi
        duration = hi / growth
        if budget.test(task, duration):
            hi = duration
        else:
            lo = duration
    while hi - lo > rel_tol * hi:
        if budget.exhausted():
            return budget.exhausted(), lo, hi
        duration = 0.5 * (lo + hi)
        if budget.test(task, duration):
            hi = duration
        else:
            lo = duration
    return "", lo, hi


def search_shortest_duration(
    task: Task,
    rel_tol: float = 0.01,
    max_tests: int = 12,
    growth: float = 2.0,
    max_duration: float = MAX_DURATION_S,
    known_infeasible: bool = False,
    time_budget_s: float = math.inf,
    max_iterations: int = FEASIBILITY_ITERATIONS,
    coarse_nodes: int = COARSE_NODES,
) -> DurationSearch:
    """Bisection on the duration for the shortest one feasible with zero payload.

    The bracket and the bisection run on a grid of at most ``coarse_nodes`` nodes (the
    restoration LPs near the threshold are the expensive part, and they grow with the
    grid); the answer is then confirmed on the task's own grid, stepping up by ``rel_tol``
    at most twice when it fails there.

    Parameters
    ----------
    task : Task
        Its duration starts the search; its settings (nodes, scheme, LP back-end) are used.
    rel_tol : float
        Stop when ``hi - lo <= rel_tol * hi``.
    max_tests : int
        Largest number of feasibility tests, confirmation included.
    growth : float
        Factor (> 1) by which the bracket grows (or shrinks, when the task's duration is
        feasible) until it holds the answer.
    max_duration : float, s
        Longest duration tried.
    known_infeasible : bool
        The task's own duration is already known not to be feasible (skip its test).
    time_budget_s : float, s
        Wall-clock budget of the whole search.
    max_iterations : int
        LPs allowed to each test.
    coarse_nodes : int
        Largest grid of the bisection.

    Returns
    -------
    DurationSearch
    """
    clock = time.perf_counter()
    search = DurationSearch(None)

    def done(reason: str, lo, hi, answer) -> DurationSearch:
        search.duration_s = answer
        search.bracket = (lo, hi)
        search.reason = reason
        search.time_s = time.perf_counter() - clock
        return search

    if boundary_state_problems(task):
        return done("boundary state", None, None, None)
    budget = _Budget(search, max_tests, time_budget_s, max_iterations)
    fine = task.settings.nodes
    coarse = min(fine, max(2, int(coarse_nodes)))
    grid = task if coarse == fine else task.with_settings(nodes=coarse)
    # not feasible on the task's grid: then the answer is longer, whatever the coarse grid says
    lo = task.duration if known_infeasible else None
    hi = None
    try:
        reason, lo, hi = _bisect(grid, budget, lo, hi, rel_tol, growth, max_duration)
        if hi is None or coarse == fine:
            return done(reason or "converged", lo, hi, hi)
        # confirm on the task's grid
        for step in range(3):
            duration = min(hi * (1 + rel_tol) ** step, max_duration)
            if budget.exhausted():
                return done(budget.exhausted(), lo, hi, None)
            if budget.test(task, duration):
                return done(reason or "converged", lo, hi, duration)
        return done("not confirmed", lo, hi, None)
    except KeyboardInterrupt:
        return done("interrupted", lo, hi, None)


def shortest_feasible_duration(
    task: Task,
    rel_tol: float = 0.01,
    max_tests: int = 12,
    growth: float = 2.0,
    max_duration: float = MAX_DURATION_S,
    known_infeasible: bool = False,
) -> float | None:
    """Shortest duration (s) in which the motion is shown feasible with zero payload, within
    about ``rel_tol`` above it; None when none is found within ``max_tests`` tests, or when a
    boundary state fails by itself.  See :func:`search_shortest_duration`."""
    return search_shortest_duration(
        task, rel_tol, max_tests, growth, max_duration, known_infeasible
    ).duration_s
