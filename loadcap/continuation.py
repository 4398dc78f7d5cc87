"""The grids a solve runs on: coarse-to-fine continuation and refinement until verified.

Continuation (``grid_continuation``)
    The successive LP costs, per subproblem, about linearly in the number of nodes ``K``,
    and most of its subproblems are spent far from the answer.  So the task is first solved
    on coarser grids, each answer interpolated onto the next grid as its start, and the
    requested grid only finishes the job from a near-optimal start.  The schedule
    (:func:`grid_schedule`) divides the number of intervals by ``grid_ratio`` per level,
    down to no fewer than ``coarse_nodes`` nodes: 100 nodes with the defaults (ratio 4, 25
    nodes) gives ``26 -> 100``, ratio 2 and 13 nodes ``14 -> 26 -> 51 -> 100``; a level is
    added only when it has at most two thirds of the intervals of the next.  A coarse grid
    only has to give a good start, so it stops at the looser
    ``coarse_improvement_tolerance``.

Refinement (``max_refinements``, ``max_nodes``)
    The verification's mesh-dependent checks (the dense-grid limit check and the joint
    ranges between the check points, :mod:`loadcap.verify`) fail when the grid is too coarse
    for the answer's switching structure, not because the answer is wrong.  When a
    converged answer fails the verification *only* on such checks, the whole grid is refined
    (:func:`refined_nodes`: ``K -> 2 K - 1``, every old node stays a node, capped by
    ``max_nodes``), the answer interpolated onto it and solved again from there, and
    verified again; up to ``max_refinements`` times.  ``unverified`` is then reported only
    when the cap is reached (or when a check that a finer grid cannot fix fails: the
    correction torques, the limits at the nodes).  Before a whole grid is refined, up to
    :data:`POINT_ROUNDS` rounds add check points where the dense grid found the excess, on
    the same grid (``point_refinement``).  Either way the re-solve starts from the last
    answer (interpolated onto a finer grid) and is *warm*, as the requested grid started
    from a coarse answer is: its active set is known, so it opens with the interior-point
    phase instead of LPs (:attr:`loadcap.ilp.PayloadILP.warm`).

Interpolation (:func:`transfer`)
    The accelerations are sampled as the scheme implies them between the nodes (linear for
    ``trapezoid``, held for ``euler``), re-integrated through the scheme on the new grid and
    projected (least squares) onto the end state the answer reaches, so the new start
    satisfies the scheme and the goal exactly; its payload is then computed on the new
    grid's own check points (:mod:`loadcap.capacity`).

Budgets: the iteration and time limits are shared by all the grids.  A grid that stops on
a budget or a failure (``max_iterations``, ``time_limit``, ``lp_failure``,
``numerical_failure``, ``interrupted``) ends the solve with its own answer, on its own grid;
a coarse grid that finds the motion ``infeasible`` hands over to the requested grid, which
starts afresh from its own starting trajectory (a coarse grid proves nothing about a finer
one); ``stalled`` still hands over its best iterate.  Every grid is reported in
:attr:`loadcap.result.PayloadResult.grids`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .ilp import ILPOutcome
from .settings import SolverSettings
from .status import Status
from .trajectory import Trajectory, project_to_goal
from .verify import RANGE_TOLERANCE, Verification

#: statuses after which no further grid is worth solving: a budget is spent or something broke
STOPS = ("max_iterations", "time_limit", "lp_failure", "numerical_failure", "interrupted")


@dataclass
class GridRun:
    """One grid's solve.

    Attributes
    ----------
    nodes : int
        Nodes K of the grid.
    purpose : {"coarse", "requested", "refined"}
        A continuation level, the grid the settings ask for, or a refinement of it.
    outcome : ILPOutcome
        What the trust-region loop returned on this grid.
    status, message : str
        The loop's status and message (after :func:`loadcap.solve.honest_status`).
    time_s : float, s
        Wall time of this grid's loop.
    verification : dict
        Set when the grid's answer was verified: ``verified``, ``dense_use_max``.
    first_record : int
        Subproblems the solve had recorded before this grid's first.
    """

    nodes: int
    purpose: str
    outcome: ILPOutcome
    status: str
    message: str
    time_s: float
    verification: dict = field(default_factory=dict)
    #: how many subproblems the solve had recorded before this grid's first
    first_record: int = 0
    #: check points inside the intervals, added where a dense check found an excess
    check_points_added: int = 0

    @property
    def subproblems(self) -> int:
        """Subproblems (LPs and second-order steps) solved on this grid."""
        return len(self.outcome.history)

    @property
    def payload_kg(self) -> float:
        best = self.outcome.iterate
        return float(best.payload_kg) if best.carried.feasible else 0.0

    def to_dict(self) -> dict:
        """The result's ``grids`` entry."""
        data = {
            "nodes": self.nodes,
            "purpose": self.purpose,
            "subproblems": self.subproblems,
            "payload_kg": self.payload_kg,
            "status": self.status,
            "time_s": self.time_s,
        }
        if self.check_points_added:
            data["check_points_added"] = self.check_points_added
        data.update(self.verification)
        return data


class GridSolver(Protocol):
    """What runs one grid (:func:`loadcap.solve.solve` gives it): the loop on that grid,
    with the budgets that are left."""

    def spent(self) -> str:
        """``""`` while iterations and time are left, else the status the spent budget gives
        (``max_iterations`` or ``time_limit``)."""
        ...

    def merit(self, trajectory: Trajectory) -> tuple[bool, float]:
        """How the loop rates ``trajectory`` as a start on its grid: whether some payload
        (zero included) meets every limit along it, and then the payload it carries (kg),
        else minus its mean limit excess at zero payload (the restoration phase's merit)."""
        ...

    def __call__(
        self,
        nodes: int,
        start: Trajectory,
        purpose: str,
        settings: SolverSettings,
        warm: bool = False,
    ) -> GridRun:
        """The loop on a grid of ``nodes`` nodes from ``start``, with ``settings``; with
        the check points :meth:`add_check_points` added on that grid.  ``warm``: ``start``
        is the coarser grid's answer interpolated (or a blend at least :data:`WARM_WEIGHT`
        of it), so its active set is known (:attr:`loadcap.ilp.PayloadILP.warm`)."""
        ...

    def excess_times(self, run: GridRun, tolerance_range: float) -> np.ndarray:
        """Times (s) inside ``run``'s intervals where its answer exceeds a limit on the dense
        grid by more than half the dense tolerance, or a range by half ``tolerance_range``:
        per such interval, its dense point of largest excess."""
        ...

    def add_check_points(self, nodes: int, times: np.ndarray) -> int:
        """Enforce the limits at ``times`` (s) too on grids of ``nodes`` nodes and finer;
        returns how many such points the grid of ``nodes`` nodes now has."""
        ...


def grid_schedule(nodes: int, settings: SolverSettings) -> list[int]:
    """The grids of a solve, coarsest first, ending with the requested ``nodes``.

    Each coarser level has ``ceil((K - 1) / grid_ratio) + 1`` nodes, but no fewer than
    ``coarse_nodes``, and is kept only when it has at most two thirds of the intervals of the
    level above it.  Without ``grid_continuation`` the schedule is ``[nodes]``.
    """
    schedule = [int(nodes)]
    if not settings.grid_continuation:
        return schedule
    while True:
        last = schedule[-1]
        coarser = max(settings.coarse_nodes, math.ceil((last - 1) / settings.grid_ratio) + 1)
        if 3 * (coarser - 1) > 2 * (last - 1):
            break
        schedule.append(coarser)
        if coarser == settings.coarse_nodes:
            break
    return schedule[::-1]


def grid_settings(settings: SolverSettings, nodes: int, purpose: str) -> SolverSettings:
    """The settings of one grid: its nodes, and on a coarse grid the looser stopping rule."""
    changes: dict = {"nodes": int(nodes)}
    if purpose == "coarse":
        changes["improvement_tolerance"] = max(
            settings.improvement_tolerance, settings.coarse_improvement_tolerance
        )
    return settings.replace(**changes)


def transfer(trajectory: Trajectory, nodes: int) -> Trajectory:
    """``trajectory`` on a uniform grid of ``nodes`` nodes, the scheme exact on it.

    The accelerations are sampled as the scheme implies them between the old nodes (linear
    for ``trapezoid``, held over ``[t_k, t_{k+1})`` for ``euler``), re-integrated from the
    start state and projected (least squares) onto the end state the trajectory reaches.

    Parameters
    ----------
    trajectory : Trajectory
        ``K`` nodes.
    nodes : int
        Nodes of the new grid (>= 2).

    Returns
    -------
    Trajectory
        ``nodes`` nodes, same duration, scheme, start and end state.
    """
    t_new = np.linspace(trajectory.t[0], trajectory.t[-1], int(nodes))
    a = trajectory.scheme_object.acceleration_at(trajectory.t, trajectory.a, t_new)
    return project_to_goal(
        a,
        trajectory.q[0],
        trajectory.v[0],
        trajectory.q[-1],
        trajectory.v[-1],
        trajectory.duration,
        trajectory.scheme,
    )


#: weights of the interpolated answer tried, in turn, in a blend with the grid's own start
BLENDS = (0.99, 0.97, 0.9, 0.75, 0.5)
#: a start that is at least this much the coarser grid's answer (the answer itself or a blend)
#: is warm: its active set is known (:attr:`loadcap.ilp.PayloadILP.warm`)
WARM_WEIGHT = 0.9


def blend(first: Trajectory, second: Trajectory, weight: float) -> Trajectory:
    """``weight * first + (1 - weight) * second`` on their common grid: the scheme's
    equations are linear, so the blend of two trajectories that satisfy them (and reach the
    same boundary states) does too."""
    w = float(weight)
    return Trajectory(
        first.t.copy(),
        w * first.q + (1 - w) * second.q,
        w * first.v + (1 - w) * second.v,
        w * first.a + (1 - w) * second.a,
        first.scheme,
    )


def warm_start(
    run: GridRun, nodes: int, solver: GridSolver, start_on: Callable[[int], Trajectory]
) -> tuple[Trajectory, float] | None:
    """The start on a grid of ``nodes`` nodes from ``run``'s answer and the answer's weight
    in it (1 for the answer interpolated, a blend's weight, 0 for the grid's own start), or
    None.

    Candidates: the answer interpolated (:func:`transfer`), its blends (:func:`blend`) with
    the grid's own start ``start_on(nodes)`` at the weights :data:`BLENDS`, and that start
    itself; the one the loop rates best (:meth:`GridSolver.merit`: a trajectory that carries
    a payload before one that does not, then the larger payload, or the smaller excess at
    zero payload) is returned, the interpolated answer at a tie.  None when ``run`` has no
    answer that carries a payload.

    Why: an answer rides its limits at its own check points, and between them its speed can
    bulge over a speed limit (a row no payload relieves) or its payload interval can be
    empty (a row whose use falls with the mass bounds it from below, tight as well).  Such a
    start sends the loop into the restoration phase, at zero payload, which from a start
    that violates the limits at zero payload far more than the grid's own start can fail.
    A blend stays close to the answer and usually carries almost its payload; when neither
    carries any (UR10 and UR5 with free ends: the quintic exceeds the speed limits, the
    interpolated answer by ~1 % at a few control points) the interpolated answer is the
    better start for the restoration (UR10: 1 restoration LP, 40 LPs in all, against 68
    from the quintic).
    """
    best = run.outcome.iterate
    if not best.carried.feasible:
        return None
    moved = transfer(best.trajectory, nodes)
    first = solver.merit(moved)
    if first[0]:
        return moved, 1.0
    anchor = start_on(nodes)
    candidates = [(first, 0, moved)]
    if solver.merit(anchor)[0]:
        for rank, weight in enumerate(BLENDS, start=1):
            mixed = blend(moved, anchor, weight)
            candidates.append((solver.merit(mixed), rank, mixed))
            if candidates[-1][0][0]:
                break  # the largest weight that carries a payload
    candidates.append((solver.merit(anchor), len(BLENDS) + 1, anchor))
    _, rank, chosen = max(candidates, key=lambda c: (c[0], -c[1]))
    weights = (1.0, *BLENDS, 0.0)
    return chosen, weights[rank]


def is_warm(chosen: tuple[Trajectory, float] | None) -> bool:
    """Whether a :func:`warm_start` choice ``(start, weight)`` (or None) is warm: at least
    :data:`WARM_WEIGHT` of the answer, so its active set is known."""
    return chosen is not None and chosen[1] >= WARM_WEIGHT


def closer_start(
    run: GridRun, nodes: int, solver: GridSolver, start_on: Callable[[int], Trajectory]
) -> Trajectory:
    """The start of the requested grid after a coarse grid ended without an answer that
    carries a payload: the coarse grid's last iterate interpolated (:func:`transfer`) when
    the loop rates it above the grid's own start ``start_on(nodes)`` (a smaller excess at
    zero payload), else that start.

    Measured on a UR10 transfer in 0.75 s whose 26-node grid is infeasible (its restoration
    ends at a 0.27 % excess): the requested grid's restoration starts from that excess instead
    of the quintic's 4 %.
    """
    anchor = start_on(nodes)
    iterate = run.outcome.iterate
    if iterate is None:
        return anchor
    moved = transfer(iterate.trajectory, nodes)
    return moved if solver.merit(moved) > solver.merit(anchor) else anchor


def solve_on_grids(
    schedule: list[int],
    start_on: Callable[[int], Trajectory],
    run: GridSolver,
    settings: SolverSettings,
) -> list[GridRun]:
    """Solve on each grid of ``schedule`` in turn, each from the previous grid's answer.

    Parameters
    ----------
    schedule : list of int
        Nodes of the grids, coarsest first (:func:`grid_schedule`).
    start_on : callable(nodes) -> Trajectory
        The starting trajectory of the first grid (and of the requested grid after a
        coarse grid found the motion infeasible).
    run : GridSolver
    settings : SolverSettings
        The task's settings.

    Returns
    -------
    list of GridRun
        One per grid solved; the last one's answer is the answer (see the module docstring
        for when the schedule ends early).
    """
    runs: list[GridRun] = []
    start = start_on(schedule[0])
    warm = False
    for j, nodes in enumerate(schedule):
        purpose = "requested" if j == len(schedule) - 1 else "coarse"
        spent = run.spent()
        if runs and spent:  # the budget went on the coarse grids: their answer is the answer
            last = runs[-1]
            last.status = spent
            last.message = (
                f"the {'iteration' if spent == 'max_iterations' else 'time'} limit was reached "
                f"on the coarse grid of {last.nodes} nodes, before the requested {schedule[-1]}"
            )
            break
        current = run(nodes, start, purpose, grid_settings(settings, nodes, purpose), warm)
        runs.append(current)
        if current.status in STOPS or purpose == "requested":
            break
        last = schedule[-1]
        fresh = None
        try:  # between two grids a Ctrl-C leaves this grid's answer as the answer
            start = None
            if current.status != "infeasible":
                chosen = warm_start(current, schedule[j + 1], run, start_on)
                start = chosen[0] if chosen is not None else None
                warm = is_warm(chosen)
            if start is None and not run.spent():
                # a coarse grid proves nothing about a finer one: the requested grid starts
                # afresh, or from the coarse grid's least violating iterate when that
                # violates the limits less (its restoration is then not repeated)
                fresh = closer_start(current, last, run, start_on)
        except KeyboardInterrupt:
            current.status, current.message = "interrupted", Status.INTERRUPTED.text
            break
        if start is None:
            if fresh is not None:
                requested = grid_settings(settings, last, "requested")
                runs.append(run(last, fresh, "requested", requested))
            break
    return runs


@dataclass
class Verdict:
    """The status of an answer after its verification.

    Attributes
    ----------
    status, message : str
    check : Verification or None
        None when the verification did not run (or failed to).
    tau_check : (K, n) array, N m
        Correction torques of the answer.
    verification : dict
        The result's ``verification`` entry.
    """

    status: str
    message: str
    check: Verification | None
    tau_check: np.ndarray
    verification: dict = field(default_factory=dict)


def refine_until_verified(
    runs: list[GridRun],
    verdict: Verdict,
    verify_run: Callable[[GridRun], Verdict],
    run: GridSolver,
    start_on: Callable[[int], Trajectory],
    settings: SolverSettings,
    tolerance_range: float,
) -> Verdict:
    """Refine the grid while the answer fails only the mesh checks (module docstring).

    ``runs`` gets one :class:`GridRun` per refinement, started from the last answer
    (:func:`warm_start`, or ``start_on(nodes)`` when nothing transfers); returns the verdict
    on the last.

    Each re-solve is warm (opens with the interior-point phase) when its start is the answer
    or at least :data:`WARM_WEIGHT` of it.  Measured against re-solves that opened with LPs
    (these take 3-10 LPs before the phase, whose duals then centre it; the phase's steps
    were about the same either way), 14 solves with refinements (benchmark tasks at 10-100
    nodes, Z1 and Talos arms outside robots/ at 50 and 100): subproblems 23 -> 13 (the
    classic UR5 held pose, 20 nodes), 36 -> 16 (the same at 10), 21 -> 13 (classic UR5, 25),
    22 -> 13 (xArm7, 25), 16 -> 13 (xArm7, 100), 20 -> 16 (Z1, 100), 23 -> 16 (Talos, 100),
    29 -> 18 (Talos, 50), 27 -> 13 (Z1, 50), 20 -> 15 (Panda lift, 25: 2e-4 higher);
    payloads within 3e-5 relative but the Z1 at 50 nodes: 0.61 % lower (the LPs had
    climbed to a better local optimum); the Panda transfer at 25 nodes 32 -> 33
    subproblems (15 s against 24 s), verified on 49 nodes with check points added instead
    of 97 nodes, 1.0 % lower; at 50 nodes the Panda and xArm7 transfers 0.03 % lower (one
    more round of check points).
    """
    refinements = 0
    point_rounds = 0
    first_reasons = list(verdict.check.reasons) if verdict.check is not None else []
    while (
        verdict.status == "unverified"
        and verdict.check is not None
        and refinable(verdict.check, tolerance_range, settings)
    ):
        spent = run.spent()
        pointwise = settings.point_refinement and settings.max_refinements >= 1
        if pointwise and point_rounds < POINT_ROUNDS and not spent:
            # first where the excess is: check points there, on the same grid, warm
            times = run.excess_times(runs[-1], tolerance_range)
            if 0 < times.size <= POINT_FRACTION * (runs[-1].nodes - 1):
                point_rounds += 1
                nodes = runs[-1].nodes
                added = run.add_check_points(nodes, times)
                start = runs[-1].outcome.iterate.trajectory
                # the answer itself, a few rows added: warm (see the docstring)
                runs.append(
                    run(nodes, start, "refined", grid_settings(settings, nodes, "refined"), True)
                )
                runs[-1].check_points_added = added
                verdict = verify_run(runs[-1])
                continue
        finer = refined_nodes(runs[-1].nodes, settings)
        if refinements >= settings.max_refinements or finer is None or spent:
            verdict.message += refinement_stop_clause(runs, settings, spent)
            break
        point_rounds = 0
        chosen = warm_start(runs[-1], finer, run, start_on)
        # nothing transfers: the refined grid starts afresh
        start = chosen[0] if chosen is not None else start_on(finer)
        runs.append(
            run(finer, start, "refined", grid_settings(settings, finer, "refined"), is_warm(chosen))
        )
        refinements += 1
        verdict = verify_run(runs[-1])
    added = runs[-1].check_points_added
    if (refinements or added) and verdict.status == "converged":
        requested = next(r.nodes for r in runs if r.purpose == "requested")
        grid = f"{runs[-1].nodes} nodes" + (f" and {added} added check points" if added else "")
        verdict.message += (
            f"; verified on a grid refined to {grid} (on the requested "
            f"{requested}: {'; '.join(first_reasons)})"
        )
    return verdict


def range_tolerance(lower: np.ndarray, upper: np.ndarray) -> float:
    """The verification's tolerance on a joint range excursion between the check points
    (rad or m): :data:`loadcap.verify.RANGE_TOLERANCE` of the narrowest finite range."""
    span = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    finite = span[np.isfinite(span)]
    return RANGE_TOLERANCE * (float(finite.min()) if finite.size else 1.0)


def mesh_failures(check: Verification, tolerance_range: float, settings: SolverSettings) -> list:
    """The failed checks of ``check`` that a finer grid can fix: ``"dense"`` (limits
    exceeded between the nodes beyond ``dense_tolerance``) and ``"range"`` (a joint leaves
    its range between the check points)."""
    failed = []
    if check.dense_use_max > 1 + settings.dense_tolerance:
        failed.append("dense")
    if check.range_violation > tolerance_range:
        failed.append("range")
    return failed


def refinable(check: Verification, tolerance_range: float, settings: SolverSettings) -> bool:
    """Refining the grid can make ``check`` pass: it failed, and only on mesh checks (each
    failed check gives one reason, :func:`loadcap.verify.verify`)."""
    failed = mesh_failures(check, tolerance_range, settings)
    return bool(failed) and len(failed) == len(check.reasons)


#: rounds of check points added where the excess is (each a warm re-solve on the same
#: grid) before the grid is halved; measured: a classic xArm7 transfer whose start (a 10 %
#: torque excess in the first interval) took two halvings to 397 nodes
POINT_ROUNDS = 3
#: check points go where the excess is while it is in at most this fraction of the
#: intervals; beyond, the grid is too coarse for the motion and is halved (a UR5 holding a
#: pose on 20 nodes: 97.7 % of the 20-node optimum with points, against 60.9 kg verified
#: on the halved grids)
POINT_FRACTION = 0.25


def refined_nodes(nodes: int, settings: SolverSettings) -> int | None:
    """The next grid of a refinement: ``2 K - 1`` nodes (each interval halved), at most
    ``max_nodes``; None when the grid is already at the cap."""
    finer = min(2 * int(nodes) - 1, settings.max_nodes)
    return finer if finer > nodes else None


def refinement_stop_clause(runs: list[GridRun], settings: SolverSettings, spent: str) -> str:
    """Why refinement stopped, for the ``unverified`` message."""
    refined = sum(r.purpose == "refined" for r in runs)
    grids = " -> ".join(str(r.nodes) for r in runs if r.purpose != "coarse")
    if spent:
        why = f"the {'iteration' if spent == 'max_iterations' else 'time'} limit is reached"
    else:
        why = (
            f"the cap (max_refinements = {settings.max_refinements}, max_nodes = "
            f"{settings.max_nodes}) is reached: raise it, or ask for more nodes"
        )
    return f"; the grid was refined {refined} time(s) ({grids} nodes) and {why}"
