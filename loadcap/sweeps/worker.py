"""What a worker runs for one point: rebuild the task, apply the point's change, solve.

A :class:`Job` holds plain data only (the task as :meth:`~loadcap.task.Task.to_dict` gives
it, the point's change, the neighbour's trajectory as arrays), so it pickles to any process
or Dask worker; Pinocchio objects never travel.  Each worker process (each thread, for a
thread pool: a :class:`~loadcap.robot.Robot` holds Pinocchio data that is not thread-safe)
keeps the tasks it rebuilt, so a robot is loaded once per worker, not once per point.

:func:`solve_point` never raises for a point that fails: a :class:`~loadcap.errors.LoadcapError`
becomes status ``error`` with its message, and so does any other exception (its message then
says it is a bug), so that one point cannot end a sweep.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, LoadcapError
from ..payload import Payload
from ..solve import solve, starting_trajectory
from ..task import Task, task_from_dict
from ..trajectory import Trajectory

_CACHE = threading.local()
_CACHE_SIZE = 8


@dataclass
class Job:
    """One point to solve (picklable plain data).

    Attributes
    ----------
    index : int
    task : dict
        The base task, :meth:`~loadcap.task.Task.to_dict`.
    change : dict
        ``{"duration": s}``, ``{"com_offset": [3]}`` and/or ``{"goal": [n]}``.
    warm : dict or None
        Trajectory of the neighbour that warm-starts this point: ``t``, ``q``, ``v``, ``a``
        arrays and ``scheme``; ``None`` for a cold start.
    """

    index: int
    task: dict
    change: dict
    warm: dict | None = None


def base_task(description: dict) -> Task:
    """The task of ``description``, rebuilt once per worker (and thread)."""
    cache = getattr(_CACHE, "tasks", None)
    if cache is None:
        cache = _CACHE.tasks = {}
    key = json.dumps(description, sort_keys=True)
    task = cache.get(key)
    if task is None:
        if len(cache) >= _CACHE_SIZE:
            cache.clear()
        task = cache[key] = task_from_dict(description)
    return task


def point_task(base: Task, change: dict) -> Task:
    """``base`` with the point's duration, payload centre of mass or goal."""
    fields = {}
    if "duration" in change:
        fields["duration"] = float(change["duration"])
    if "com_offset" in change:
        fields["payload"] = Payload(
            com_offset=np.asarray(change["com_offset"], dtype=float),
            unit_inertia=np.array(base.payload.unit_inertia),
        )
    if "goal" in change:
        fields["goal"] = np.asarray(change["goal"], dtype=float)
    unknown = set(change) - {"duration", "com_offset", "goal"}
    if unknown:
        raise InputError(f"unknown change(s) of a sweep point: {', '.join(sorted(unknown))}")
    return dataclasses.replace(base, **fields) if fields else base


def warm_trajectory(warm: dict, task: Task) -> Trajectory:
    """The neighbour's trajectory as a start for ``task``.

    A neighbour of another duration ``T1`` is stretched to the task's ``T2``: ``t' = t T2/T1``,
    ``v' = v T1/T2``, ``a' = a (T1/T2)^2`` (the same path, traversed faster or slower); its
    start velocity is then reset to the task's.  A neighbour with another goal is projected
    onto the task's goal by :func:`~loadcap.solve.starting_trajectory`.
    """
    t = np.asarray(warm["t"], dtype=float)
    q = np.asarray(warm["q"], dtype=float)
    v = np.array(warm["v"], dtype=float)
    a = np.array(warm["a"], dtype=float)
    t1 = float(t[-1] - t[0])
    t2 = task.duration
    if not math.isclose(t1, t2, rel_tol=1e-12):
        ratio = t1 / t2
        t = t[0] + (t - t[0]) / ratio
        t[-1] = t[0] + t2
        v = v * ratio
        a = a * ratio**2
        v[0] = task.start_velocity
    return Trajectory(t, q, v, a, str(warm.get("scheme", task.settings.scheme)))


def solve_point(job: Job) -> dict:
    """Solve one point; a plain dict (row cells and the trajectory), never an exception.

    Returns
    -------
    dict
        ``index``, ``payload_kg``, ``status``, ``message``, ``iterations``,
        ``correction_max``, ``dense_use_max``, ``time_s``, ``warm`` (True when the
        neighbour's trajectory was used) and ``trajectory`` (arrays, or None).
    """
    clock = time.perf_counter()
    out = {
        "index": job.index,
        "payload_kg": 0.0,
        "status": "error",
        "message": "",
        "iterations": 0,
        "correction_max": math.nan,
        "dense_use_max": math.nan,
        "holding_kg": math.nan,
        "limited_by": "",
        "warm": False,
        "trajectory": None,
    }
    try:
        task = point_task(base_task(job.task), job.change)
        initial = None
        if job.warm is not None:
            try:
                initial = starting_trajectory(task, warm_trajectory(job.warm, task))
            except (LoadcapError, ValueError, np.linalg.LinAlgError):
                initial = None  # a neighbour that does not fit: start cold
        result = solve(task, initial=initial)
    except LoadcapError as exc:
        out["message"] = str(exc)
    except Exception as exc:  # a bug must not end the sweep; the message says it is one
        out["message"] = f"internal error (a bug in loadcap): {type(exc).__name__}: {exc}"
    else:
        verification = result.verification or {}
        out.update(
            payload_kg=float(result.payload_kg),
            status=result.status,
            message="" if result.status == "converged" else result.message,
            iterations=result.iterations,
            correction_max=_number(verification.get("correction_max")),
            dense_use_max=_number(verification.get("dense_use_max")),
            holding_kg=holding_kg(result.holding),
            limited_by=(result.holding or {}).get("limited_by", ""),
            warm=initial is not None,
            trajectory=None
            if result.status == "infeasible"
            else {
                "t": result.t,
                "q": result.q,
                "v": result.v,
                "a": result.a,
                "scheme": task.settings.scheme,
            },
        )
    out["time_s"] = time.perf_counter() - clock
    return out


def holding_kg(holding: dict) -> float:
    """Smallest static payload (kg) of the ends at rest in a result's ``holding`` entry."""
    values = [
        end.get("payload_kg")
        for end in (holding.get("start") or {}, holding.get("goal") or {})
        if end.get("at_rest", True) and end.get("payload_kg") is not None
    ]
    return float(min(values)) if values else math.nan


def _number(x) -> float:
    return math.nan if x is None else float(x)
