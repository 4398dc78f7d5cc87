"""Several starts: solve a task from different starting trajectories, keep the best answer and
report the distinct local optima found.

The problem is nonconvex and the successive LP finds the local optimum its start leads
to: on the seed task different starts end at 86.47 kg or at 85.0-85.1 kg.  ``starts = N``
(:class:`~loadcap.settings.SolverSettings`, ``loadcap solve --starts N``) solves from
``N`` starting trajectories (:func:`starting_set`, in this order, the first ``N`` kept):

1. the default start (the quintic, or the trajectory passed as ``initial``);
2. for each joint (first those whose start and goal are the same), a *bump* of the start:
   ``q_j(t) += A b(t / T)`` with ``b(s) = 64 s^3 (1 - s)^3`` (zero value, rate and
   acceleration at both ends, peak 1 at mid-motion), the amplitude
   ``A = +-max(BUMP_MIN_RAD, BUMP_FRACTION |goal_j - start_j|)``
   shrunk to keep the joint within its range; ``+A`` then ``-A``, except that the ``-A``
   bump is skipped when it is the *mirror image* of the ``+A`` one, i.e. when it carries the
   same payload to round-off (a joint about which the task is symmetric, such as the seed's
   base joint: both answers are mirror images with the same payload);
3. random perturbations: a bump on every joint at once, amplitudes drawn uniformly in
   ``[-A, A]`` (seeded, the same draws on every run).

Each start is solved on a process pool (:func:`loadcap.sweeps.runner.backend_of`: spawned
worker processes, ``workers`` of them, default the cores); each solve is an ordinary
:func:`loadcap.solve` of the task with ``starts = 1`` and the start as ``initial``.

Screening (default on when ``N > 2``): every start is first solved on the coarse grid of
the task's continuation schedule only (26 nodes for 100), and only the best ``finish``
distinct coarse optima (default 2) are finished on the requested grid, from their coarse
answers moved onto it (:func:`loadcap.continuation.transfer`); the default start is always
finished, and as one solve runs it (from its own start, with its own continuation), so the
answer is never worse than one start's, and on a tie it is the same answer.  A coarse
solve of the seed task takes about an eighth of a full one (0.4-0.7 s against 4.4 s).

Why the default is one start: in ``benchmarks/design.py`` (``benchmarks/results/design.md``)
the best of 4 full solves beat the default start by more than 0.1 % on 1 of 11 tasks (the
seed task and 9 property-test tasks: random seed-arm motions and random chains), the seed
task under the experimental ``step_damping`` (85.15 -> 86.47 kg), at 2-3 times the wall time
on 2 cores; with the default settings every start of the seed task reaches 86.47 kg.

Inside a worker process of a pool (a sweep's point whose task asks for several starts) the
starts run one after the other in that process rather than on a pool of its own.

The answer is the best converged result (else the best feasible one); its
:attr:`~loadcap.result.PayloadResult.starts` holds ``count``, ``screened``, ``best`` (the
label of the start that found it), ``optima`` (distinct payloads within
:data:`OPTIMA_RTOL`, best first, each with the number of starts that reached it and their
labels; after screening only the finished starts), ``coarse_optima`` (the same over the
coarse answers of every start, when screened), ``runs`` (per start: label, payload, status,
time, and the coarse payload and status when screened) and ``time_s``.  The summary prints
one line of it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .trajectory import Trajectory, project_to_goal

#: smallest bump amplitude, rad (m for a prismatic joint)
BUMP_MIN_RAD = 0.2
#: bump amplitude as a fraction of the joint's travel from start to goal
BUMP_FRACTION = 0.5
#: two answers whose payloads differ by less than this (relative) are the same local optimum
OPTIMA_RTOL = 1e-3
#: seed of the random perturbations (the same starts on every run)
RANDOM_SEED = 20131012
#: starts finished on the requested grid after screening (the default start is one of them)
FINISH = 2
#: payloads this close (relative) are a tie, which the earlier start wins
TIE = 1e-6


@dataclass
class Start:
    """One starting trajectory: a label (``"default"``, ``"joint2 +"``, ``"random 3"``) and
    the trajectory on the task's nodes and scheme."""

    label: str
    trajectory: Trajectory


def bump(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``b(s) = 64 s^3 (1 - s)^3`` and ``b''(s)``, ``s`` in ``[0, 1]`` (peak 1 at ``s = 1/2``)."""
    s = np.asarray(s, dtype=float)
    value = 64.0 * s**3 * (1.0 - s) ** 3
    second = 64.0 * (6.0 * s - 36.0 * s**2 + 60.0 * s**3 - 30.0 * s**4)
    return value, second


def bumped(task, base: Trajectory, amplitudes: np.ndarray) -> Trajectory:
    """``base`` with joint ``j`` moved by ``amplitudes[j] b(t / T)`` (rad, m), each amplitude
    shrunk so that the joint stays within its range; the scheme kept exact."""
    T = base.duration
    s = (base.t - base.t[0]) / T
    value, second = bump(s)
    lo, hi = task.robot.limits.lower, task.robot.limits.upper
    amplitudes = np.array(amplitudes, dtype=float)
    inside = value > 1e-12
    for j, amp in enumerate(amplitudes):
        if amp == 0.0:
            continue
        room = (hi[j] - base.q[:, j]) if amp > 0 else (base.q[:, j] - lo[j])
        room = np.maximum(room, 0.0)
        fit = float(np.min(room[inside] / value[inside])) if np.isfinite(room).any() else math.inf
        amplitudes[j] = math.copysign(min(abs(amp), 0.95 * fit), amp)
    # the projection onto the scheme moves the nodes by O(h^2): halve until in range again
    below = np.minimum(base.q, lo) - 1e-12  # no worse than the base trajectory itself
    above = np.maximum(base.q, hi) + 1e-12
    for _ in range(30):
        a = base.a + second[:, None] * amplitudes[None, :] / T**2
        out = project_to_goal(
            a, base.q[0], base.v[0], base.q[-1], base.v[-1], T, task.settings.scheme
        )
        if np.all(out.q >= below) and np.all(out.q <= above):
            return out
        amplitudes = 0.5 * amplitudes
    return base


def _amplitude(task) -> np.ndarray:
    return np.maximum(BUMP_MIN_RAD, BUMP_FRACTION * np.abs(task.goal - task.start))


def starting_set(task, count: int, initial: Trajectory | None = None) -> list[Start]:
    """The first ``count`` starts of the order in the module docstring.

    Parameters
    ----------
    task : Task
    count : int
        Number of starts (>= 1).
    initial : Trajectory, optional
        The default start (default: the task's quintic); resampled onto the task's nodes.

    Returns
    -------
    list of Start
        At most ``count`` (fewer only when the joints leave no room for a bump).
    """
    from .capacity import payload_along
    from .dynamics.pinocchio_ import PinocchioDynamics
    from .solve import starting_trajectory

    base = starting_trajectory(task, initial)
    starts = [Start("default", base)]
    if count <= 1:
        return starts
    dynamics = PinocchioDynamics(task.robot, task.payload)

    def carried(traj: Trajectory) -> float:
        return float(payload_along(dynamics, traj, task.actuators).payload_kg)

    amplitude = _amplitude(task)
    # joints that end where they start first: at a start that keeps such a joint still, a
    # task symmetric about it gives the LPs no gradient to leave the plane (the seed's base
    # joint: damped settings stay planar at 85.15 kg, a bump of it finds 86.47 kg)
    still = np.isclose(task.start, task.goal, rtol=0.0, atol=1e-12)
    order = [j for j in range(task.n) if still[j]] + [j for j in range(task.n) if not still[j]]
    for j in order:
        name = task.robot.joint_names[j]
        plus = np.zeros(task.n)
        plus[j] = amplitude[j]
        up, down = bumped(task, base, plus), bumped(task, base, -plus)
        moved_up = np.max(np.abs(up.q[:, j] - base.q[:, j])) > 1e-6
        moved_down = np.max(np.abs(down.q[:, j] - base.q[:, j])) > 1e-6
        mirror = False
        if moved_up and moved_down:
            kg_up, kg_down = carried(up), carried(down)
            mirror = math.isclose(kg_up, kg_down, rel_tol=1e-9, abs_tol=1e-9)
        if moved_up:
            starts.append(Start(f"{name} +", up))
        if moved_down and not mirror:
            starts.append(Start(f"{name} -", down))
        if len(starts) >= count:
            return starts[:count]
    rng = np.random.default_rng(RANDOM_SEED)
    k = 0
    while len(starts) < count:
        k += 1
        draw = rng.uniform(-1.0, 1.0, task.n) * amplitude
        starts.append(Start(f"random {k}", bumped(task, base, draw)))
    return starts[:count]


# --------------------------------------------------------------------------------------
# the workers
# --------------------------------------------------------------------------------------


def _trajectory_dict(traj: Trajectory) -> dict:
    return {"t": traj.t, "q": traj.q, "v": traj.v, "a": traj.a, "scheme": traj.scheme}


def solve_start(job: dict) -> dict:
    """What a worker runs: the task of ``job["task"]`` (a :meth:`Task.to_dict`) with the
    settings ``job["settings"]``, solved from ``job["start"]``; the result as a dict (plain
    data, so that it pickles), never an exception."""
    from .errors import LoadcapError
    from .solve import solve
    from .sweeps.worker import base_task

    clock = time.perf_counter()
    out = {"label": job["label"], "result": None, "message": ""}
    try:
        task = base_task(job["task"])
        start = job["start"]  # None: the task's own quintic, as one solve starts
        initial = None
        if start is not None:
            initial = Trajectory(
                np.asarray(start["t"]),
                np.asarray(start["q"]),
                np.asarray(start["v"]),
                np.asarray(start["a"]),
                str(start["scheme"]),
            )
        result = solve(task, initial=initial, starts=1, **job.get("settings", {}))
        out["result"] = result.to_dict()
    except LoadcapError as exc:
        out["message"] = str(exc)
    except Exception as exc:  # one start must not end the others; the message says it is a bug
        out["message"] = f"internal error (a bug in loadcap): {type(exc).__name__}: {exc}"
    out["time_s"] = time.perf_counter() - clock
    return out


def _run_all(jobs: list[dict], workers: int | None, executor=None) -> list[dict]:
    """Run ``jobs`` on the pool; the outcomes in the order of ``jobs``."""
    import multiprocessing

    from .sweeps.runner import backend_of

    if executor is None and workers is None and multiprocessing.parent_process() is not None:
        workers = 1  # already a pool's worker: no pool inside a pool
    backend = backend_of(executor, workers, len(jobs))
    futures: dict = {}
    try:
        futures = {backend.submit(solve_start, job): k for k, job in enumerate(jobs)}
        outcomes: list[dict | None] = [None] * len(jobs)
        pending = set(futures)
        while pending:
            for future in backend.wait_any(pending):
                pending.discard(future)
                k = futures[future]
                try:
                    outcomes[k] = future.result()
                except Exception as exc:  # a lost worker
                    outcomes[k] = {
                        "label": jobs[k]["label"],
                        "result": None,
                        "message": f"the worker failed: {type(exc).__name__}: {exc}",
                        "time_s": math.nan,
                    }
    except BaseException:
        backend.cancel(list(futures))
        raise
    finally:
        backend.close()
    return outcomes  # type: ignore[return-value]


# --------------------------------------------------------------------------------------
# distinct optima
# --------------------------------------------------------------------------------------


def distinct_optima(runs: list[dict], rtol: float = OPTIMA_RTOL) -> list[dict]:
    """Group the converged runs by payload: ``[{"payload_kg", "starts", "labels"}]``, best
    first; a group holds the payloads within ``rtol`` of its best one."""
    converged = sorted(
        (r for r in runs if r.get("status") == "converged"), key=lambda r: -r["payload_kg"]
    )
    groups: list[dict] = []
    for run in converged:
        if groups and run["payload_kg"] >= groups[-1]["payload_kg"] * (1 - rtol):
            groups[-1]["starts"] += 1
            groups[-1]["labels"].append(run["label"])
            groups[-1]["lowest_kg"] = run["payload_kg"]
        else:
            groups.append(
                {
                    "payload_kg": run["payload_kg"],
                    "lowest_kg": run["payload_kg"],
                    "starts": 1,
                    "labels": [run["label"]],
                }
            )
    return groups


def _run_record(outcome: dict) -> dict:
    data = outcome.get("result")
    if data is None:
        return {
            "label": outcome["label"],
            "payload_kg": 0.0,
            "status": "error",
            "message": outcome.get("message", ""),
            "time_s": outcome.get("time_s", math.nan),
        }
    return {
        "label": outcome["label"],
        "payload_kg": float(data["payload_kg"] or 0.0),
        "status": data["status"],
        "time_s": outcome.get("time_s", math.nan),
    }


def _best(outcomes: list[dict]) -> dict | None:
    """The outcome with the best converged payload, else the best feasible one."""
    usable = [o for o in outcomes if o.get("result") is not None]
    for accept in (("converged",), None):
        pool = [o for o in usable if accept is None or o["result"]["status"] in accept]
        pool = [o for o in pool if o["result"]["status"] != "infeasible"] or pool
        if pool:
            best = max(pool, key=lambda o: o["result"]["payload_kg"] or 0.0)
            top = best["result"]["payload_kg"] or 0.0
            # the first start (the default) on a tie: the answer one start would give
            return next(o for o in pool if (o["result"]["payload_kg"] or 0.0) >= top * (1 - TIE))
    return None


# --------------------------------------------------------------------------------------
# the orchestrator
# --------------------------------------------------------------------------------------


def solve_starts(
    task,
    count: int | None = None,
    initial: Trajectory | None = None,
    *,
    workers: int | None = None,
    executor=None,
    screen: bool | None = None,
    finish: int = FINISH,
    progress: Callable[[str], None] | None = None,
):
    """The best answer of ``count`` starts (default: the task's ``starts`` setting).

    Parameters
    ----------
    task : Task
    count : int, optional
        Number of starts (>= 1; default ``task.settings.starts``).
    initial : Trajectory, optional
        The default start (default: the quintic).
    workers : int, optional
        Processes of the pool (default: the cores; 1 solves in this process).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Used instead of a pool of our own.
    screen : bool, optional
        Screen the starts on the coarse grid first (default: when ``count > 2`` and the task
        has a coarser continuation grid).
    finish : int
        Distinct coarse optima finished on the requested grid after screening (>= 1).
    progress : callable(str), optional
        Called with one line per finished start.

    Returns
    -------
    PayloadResult
        The best answer, with :attr:`~loadcap.result.PayloadResult.starts` filled in.
    """
    from .continuation import grid_schedule
    from .result import PayloadResult
    from .solve import solve

    clock = time.perf_counter()
    count = task.settings.starts if count is None else count
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise InputError(f"starts must be a positive integer, got {count!r}")
    if isinstance(finish, bool) or not isinstance(finish, int) or finish < 1:
        raise InputError(f"finish must be a positive integer, got {finish!r}")
    single = task.with_settings(starts=1)
    if count == 1:
        return solve(single, initial=initial)
    starts = starting_set(single, count, initial)
    given = None if initial is None else _trajectory_dict(initial)  # the default start, as is
    description = single.to_dict()
    schedule = grid_schedule(single.settings.nodes, single.settings)
    if screen is None:
        screen = len(starts) > 2 and len(schedule) > 1
    say = progress or (lambda line: None)
    runs: list[dict] = []
    if screen:
        s = single.settings
        coarse = {
            "nodes": schedule[0],
            "grid_continuation": False,
            "max_refinements": 0,
            "cross_check": False,
            "simulate": False,
            "improvement_tolerance": max(s.improvement_tolerance, s.coarse_improvement_tolerance),
        }
        jobs = [
            {"label": st.label, "task": description, "settings": coarse,
             "start": _trajectory_dict(st.trajectory)}
            for st in starts
        ]  # fmt: skip
        screened = _run_all(jobs, workers, executor)
        runs = []
        for outcome in screened:
            record = _run_record(outcome)
            runs.append(
                record | {"coarse_kg": record["payload_kg"], "coarse_status": record["status"]}
            )
        for run in runs:
            say(f"start {run['label']!r} (coarse, {schedule[0]} nodes): "
                f"{run['payload_kg']:.4f} kg, {run['status']}")  # fmt: skip
        picked = _pick(screened, runs, finish)
        # the default start is finished as one solve would run it (the same answer, so
        # never worse than one start); the others from their coarse answers, moved onto
        # the requested grid as the continuation moves them, without coarse grids again
        finals = [
            {
                "label": starts[0].label,
                "task": description,
                "settings": {},
                "start": given,
            }
        ]
        for k in picked[1:]:
            answer = _coarse_answer(screened[k], s.nodes)
            finals.append(
                {"label": starts[k].label, "task": description,
                 "settings": {} if answer is None else {"grid_continuation": False},
                 "start": answer or _trajectory_dict(starts[k].trajectory)}
            )  # fmt: skip
        finished = _run_all(finals, workers, executor)
        for k, outcome in zip(picked, finished, strict=True):
            record = _run_record(outcome)
            runs[k].update(payload_kg=record["payload_kg"], status=record["status"],
                           time_s=runs[k]["time_s"] + record["time_s"], finished=True)  # fmt: skip
            say(f"start {record['label']!r} (finished): {record['payload_kg']:.4f} kg, "
                f"{record['status']}")  # fmt: skip
        for k, run in enumerate(runs):
            if k not in picked:
                run["status"] = f"screened out ({run['status']} on the coarse grid)"
        outcomes = finished
    else:
        jobs = [
            {"label": st.label, "task": description, "settings": {},
             "start": _trajectory_dict(st.trajectory) if k else given}
            for k, st in enumerate(starts)
        ]  # fmt: skip
        outcomes = _run_all(jobs, workers, executor)
        runs = [_run_record(o) for o in outcomes]
        for run in runs:
            say(f"start {run['label']!r}: {run['payload_kg']:.4f} kg, {run['status']}")
    best = _best(outcomes)
    if best is None:  # every start failed to run: say why, as one solve would
        return solve(single, initial=initial)
    result = PayloadResult.from_dict(best["result"])
    result.starts = {
        "count": len(starts),
        "screened": bool(screen),
        "coarse_nodes": schedule[0] if screen else None,
        "best": best["label"],
        "optima": distinct_optima(runs),
        "coarse_optima": distinct_optima(
            [{**r, "payload_kg": r["coarse_kg"], "status": r.get("coarse_status")} for r in runs]
        )
        if screen
        else [],
        "runs": runs,
        "time_s": time.perf_counter() - clock,
    }
    result.timing_s = {**result.timing_s, "starts": result.starts["time_s"]}
    return result


def _coarse_answer(outcome: dict, nodes: int) -> dict | None:
    """A screened start's coarse answer on ``nodes`` nodes (:func:`loadcap.continuation.transfer`,
    the scheme exact), or None when it has none worth starting from."""
    from .continuation import transfer

    data = outcome.get("result")
    if data is None or data["status"] != "converged":
        return None
    coarse = Trajectory(
        *(np.asarray(data[k], dtype=float) for k in ("t", "q", "v", "a")),
        str(data["task"]["solver"]["scheme"]),
    )
    return _trajectory_dict(transfer(coarse, nodes))


def _pick(screened: list[dict], runs: list[dict], finish: int) -> list[int]:
    """Indices of the starts to finish: the default start (index 0), then the best start of
    each distinct coarse optimum, best first, up to ``finish`` in all (at least the default)."""
    order = sorted(
        (k for k, r in enumerate(runs) if screened[k].get("result") is not None),
        key=lambda k: -runs[k]["payload_kg"],
    )
    picked = [0]
    seen = [runs[0]["payload_kg"]]
    for k in order:
        if len(picked) >= max(finish, 1):
            break
        kg = runs[k]["payload_kg"]
        if k in picked or any(math.isclose(kg, s, rel_tol=OPTIMA_RTOL) for s in seen):
            continue
        picked.append(k)
        seen.append(kg)
    return picked


def starts_line(starts: dict) -> str:
    """The summary's line: ``'starts:          8, screened on 26 nodes; best from ...'``."""
    if not starts:
        return ""

    def groups(optima) -> str:
        return "; ".join(
            f"{o['payload_kg']:.4f} kg ({o['starts']} start{'s' if o['starts'] > 1 else ''})"
            for o in optima
        )

    screened = f", screened on {starts['coarse_nodes']} nodes" if starts.get("screened") else ""
    coarse = (
        f"; on the coarse grid: {groups(starts['coarse_optima'])}"
        if starts.get("coarse_optima")
        else ""
    )
    return (
        f"starts:          {starts.get('count')}{screened}; best from {starts.get('best')!r}; "
        f"distinct optima: {groups(starts.get('optima', [])) or 'none converged'}{coarse} "
        f"({starts.get('time_s', 0.0):.1f} s)"
    )
