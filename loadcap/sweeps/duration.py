"""Payload against motion time, and read the other way: the shortest time for a payload."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..result import PayloadResult
from ..task import MAX_DURATION_S, Task
from .plan import Axis, Point
from .runner import SweepSpec, as_values, run_sweep
from .table import SweepTable


def duration_spec(task: Task, durations: Sequence[float]) -> SweepSpec:
    values = np.unique(as_values(durations, "durations"))
    bad = values[(values <= 0) | (values > MAX_DURATION_S)]
    if bad.size:
        raise InputError(
            f"durations must be positive numbers of seconds (at most {MAX_DURATION_S:g} s), "
            f"got {bad[0]:g}"
        )
    points = [
        Point(i, (i,), {"duration_s": float(d)}, {"duration": float(d)})
        for i, d in enumerate(values)
    ]
    return SweepSpec("duration", task, ["duration_s"], [], points, [Axis(len(points), upward=True)])


def sweep_duration(
    task: Task,
    durations: Sequence[float],
    executor=None,
    second_pass: bool = False,
    **options,
) -> SweepTable:
    """The largest payload of ``task`` for each motion time in ``durations``.

    Parameters
    ----------
    task : Task
    durations : sequence of float, s
        Motion times (sorted and made unique; neighbours in time warm-start each other,
        stretched to the new duration).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Default: a process pool over the cores.
    second_pass : bool
        Then solve every point again from the next longer duration's answer and keep the
        better (:mod:`loadcap.sweeps.second_pass`; the table's ``second_pass`` says what it
        did); the CSV of ``out`` is rewritten.
    **options
        ``workers``, ``warm_start``, ``anchor_every``, ``out``, ``resume``, ``retry_errors``,
        ``progress``, ``callback`` (see :func:`loadcap.sweeps.runner.run_sweep`), and any
        field of :class:`~loadcap.settings.SolverSettings` (``nodes=40``, ...).

    Returns
    -------
    SweepTable
        Columns ``duration_s``, ``payload_kg``, ``status``, ... one row per duration.
    """
    task, run = _split(task, options)
    table = run_sweep(duration_spec(task, durations), executor, **run)
    if second_pass:
        from .second_pass import second_pass as reverse

        table.second_pass = reverse(table, task, executor, run.get("workers"))
        if run.get("out") is not None:
            table.to_csv(run["out"])
    return table


_RUN_OPTIONS = {
    "workers",
    "warm_start",
    "anchor_every",
    "out",
    "resume",
    "retry_errors",
    "progress",
    "callback",
}


def _split(task: Task, options: dict) -> tuple[Task, dict]:
    """The task with the solver settings of ``options`` applied, and the run options."""
    if not isinstance(task, Task):
        raise InputError(f"a sweep needs a loadcap Task, got {type(task).__name__}")
    run = {k: v for k, v in options.items() if k in _RUN_OPTIONS}
    settings = {k: v for k, v in options.items() if k not in _RUN_OPTIONS}
    if "duration" in settings and not isinstance(settings["duration"], (int, float)):
        raise InputError(f"duration must be a number of seconds, got {settings['duration']!r}")
    return (task.with_settings(**settings) if settings else task), run


# --------------------------------------------------------------------------------------
# the shortest time for a payload
# --------------------------------------------------------------------------------------


@dataclass
class ShortestDuration:
    """Outcome of :func:`shortest_duration`.

    Attributes
    ----------
    payload_kg : float
        The payload asked for (kg).
    status : str
        ``found``: ``duration_s`` carries the payload (a solve with status in ``accept``);
        ``below_range``: the shortest duration of the curve already carries it (sweep
        shorter ones); ``beyond_range``: even the longest does not; ``no_data``: no point
        of the curve has an accepted status.
    message : str
    duration_s : float, s
        Shortest duration found that carries the payload (NaN unless ``found``).
    estimate_s : float, s
        Where the curve, linearly interpolated, reaches the payload.
    bracket : (float, float), s
        Last durations known to carry less / at least the payload.
    result : PayloadResult or None
        The solve at ``duration_s``.
    solves : list of (duration_s, payload_kg, status)
        The solves made after the sweep.
    table : SweepTable
        The curve.
    """

    payload_kg: float
    status: str
    message: str
    duration_s: float = math.nan
    estimate_s: float = math.nan
    bracket: tuple[float, float] = (math.nan, math.nan)
    result: PayloadResult | None = None
    solves: list = field(default_factory=list)
    table: SweepTable | None = None

    def summary(self) -> str:
        if self.status != "found":
            return f"shortest duration for {self.payload_kg:g} kg: {self.message}"
        return (
            f"shortest duration for {self.payload_kg:g} kg: {self.duration_s:.4f} s "
            f"(carries {self.result.payload_kg:.4f} kg, {self.result.status}; the curve "
            f"interpolated gives {self.estimate_s:.4f} s; {len(self.solves)} solves after the "
            "sweep)"
        )


def shortest_duration(
    task: Task,
    payload_kg: float,
    durations: Sequence[float] | None = None,
    table: SweepTable | None = None,
    executor=None,
    refine: int = 3,
    tolerance_s: float = 1e-3,
    accept: Sequence[str] = ("converged",),
    **options,
) -> ShortestDuration:
    """The shortest motion time in which ``task``'s arm carries ``payload_kg``.

    The payload-duration curve (``table``, or a :func:`sweep_duration` over ``durations``,
    default 9 durations from half to twice the task's) is read the other way: the first
    interval of durations over which the payload rises through ``payload_kg`` is
    interpolated linearly, and the estimate is solved (warm-started from the nearer end of
    the interval when the table holds its trajectory).  The interval is then narrowed
    (regula falsi) by up to ``refine`` more solves, until it is shorter than
    ``tolerance_s`` or a solve lands within 0.1 % of the payload.  The answer is the
    shortest duration *solved* with an accepted status and at least the payload.

    Parameters
    ----------
    payload_kg : float, kg
    accept : statuses that count as carrying the payload (default: converged only)
    **options
        Solver settings (as for :func:`sweep_duration`; also used by the final solves) and
        run options of the sweep.
    """
    from ..solve import solve

    try:
        target = float(payload_kg)
    except (TypeError, ValueError):
        target = math.nan
    if not (math.isfinite(target) and target >= 0):
        raise InputError(f"payload must be a number of kg >= 0, got {payload_kg!r}")
    task, run = _split(task, options)
    if table is None:
        if durations is None:
            durations = np.geomspace(task.duration / 2, task.duration * 2, 9)
        table = run_sweep(duration_spec(task, durations), executor, **run)
    elif table.kind != "duration":
        raise InputError(f"shortest_duration needs a duration sweep, got a {table.kind} sweep")
    usable = sorted(
        (row for row in table.rows if row["status"] in accept), key=lambda r: r["duration_s"]
    )
    found = ShortestDuration(target, "no_data", "", table=table)
    if not usable:
        found.message = f"no point of the curve has status {' or '.join(accept)}"
        return found
    if usable[0]["payload_kg"] >= target:
        found.status = "below_range"
        found.message = (
            f"the shortest duration of the curve, {usable[0]['duration_s']:g} s, already carries "
            f"{usable[0]['payload_kg']:.4g} kg; sweep shorter durations"
        )
        return found
    pairs = list(zip(usable[:-1], usable[1:], strict=True))
    interval = next(((a, b) for a, b in pairs if b["payload_kg"] >= target), None)
    if interval is None:
        best = max(usable, key=lambda r: r["payload_kg"])
        found.status = "beyond_range"
        found.message = (
            f"no duration of the curve carries it (at most {best['payload_kg']:.4g} kg, at "
            f"{best['duration_s']:g} s); sweep longer durations"
        )
        return found

    from ..trajectory import Trajectory
    from .worker import warm_trajectory

    # (duration, payload, trajectory or None) at the ends of the interval
    lo = (*_pair(interval[0]), table.trajectories.get(interval[0]["point"]))
    hi = (*_pair(interval[1]), table.trajectories.get(interval[1]["point"]))
    hi_result: PayloadResult | None = None
    estimate = _interpolate(lo, hi, target)
    found.estimate_s = estimate
    duration = estimate
    for _ in range(refine + 1):
        stretched = task.with_settings(duration=duration)
        ends = sorted((e for e in (lo, hi) if e[2] is not None), key=lambda e: abs(e[0] - duration))
        initial = None
        if ends:
            warm = ends[0][2]
            initial = warm_trajectory(
                {"t": warm.t, "q": warm.q, "v": warm.v, "a": warm.a, "scheme": warm.scheme},
                stretched,
            )
        result = solve(stretched, initial=initial)
        payload = float(result.payload_kg)
        found.solves.append((duration, payload, result.status))
        solved = Trajectory(result.t, result.q, result.v, result.a, stretched.settings.scheme)
        carries = result.status in accept and payload >= target
        if carries:
            hi, hi_result = (duration, payload, solved), result
        else:
            lo = (duration, payload, solved if result.status != "infeasible" else None)
        close = abs(payload - target) <= 1e-3 * max(target, 1e-9)
        if (carries and close) or hi[0] - lo[0] <= tolerance_s:
            break
        duration = _interpolate(lo, hi, target)
    if hi_result is None:  # no solve carried it: confirm the curve's point
        result = solve(task.with_settings(duration=hi[0]))
        found.solves.append((hi[0], float(result.payload_kg), result.status))
        if result.status in accept and result.payload_kg >= target:
            hi_result = result
    found.bracket = (lo[0], hi[0])
    if hi_result is None:
        found.status = "no_data"
        found.message = (
            f"the solve at {hi[0]:g} s did not confirm the curve ({found.solves[-1][2]}, "
            f"{found.solves[-1][1]:.4g} kg)"
        )
        return found
    found.status = "found"
    found.duration_s = hi[0]
    found.result = hi_result
    return found


def _pair(row: dict) -> tuple[float, float]:
    return float(row["duration_s"]), float(row["payload_kg"])


def _interpolate(lo: tuple, hi: tuple, target: float) -> float:
    (d0, p0), (d1, p1) = lo[:2], hi[:2]
    if p1 <= p0:
        return 0.5 * (d0 + d1)
    d = d0 + (target - p0) * (d1 - d0) / (p1 - p0)
    # keep strictly inside, so that every solve narrows the interval
    margin = 0.02 * (d1 - d0)
    return float(min(max(d, d0 + margin), d1 - margin))
