"""A second pass over a duration sweep, in the other direction: remove the jumps of the curve
where a point above found a better local optimum than the warm chain below it.

The first pass warm-starts each duration from the next shorter one, and every
``anchor_every`` points starts cold; the problem is nonconvex, so a chain can stay on a
worse optimum that a cold anchor above it does not share (the seed task's 64-point sweep
jumps from 124.2 kg at 1.429 s to 139.4 kg at 1.452 s).  The second pass solves every point
again from the answer of the next *longer* duration (stretched to the point's duration,
:func:`~loadcap.sweeps.worker.warm_trajectory`) and keeps the new answer when it converged
and carries more (or when the first one had not converged); each point that gained more
than ``min_gain`` (relative) is then used to start the point below it again, round after
round, so a better optimum travels down the curve as far as it stays better.  The points
of a round run in parallel on the sweep's executor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..task import Task
from ..trajectory import Trajectory
from .runner import backend_of
from .table import SweepTable
from .worker import Job, solve_point

#: relative gain of a point above which the point below it is solved again from it
MIN_GAIN = 1e-3


@dataclass
class SecondPass:
    """What the second pass did: ``solved`` points, ``improved`` (kept the new answer),
    ``rounds``, and the largest relative gain."""

    solved: int = 0
    improved: int = 0
    rounds: int = 0
    largest_gain: float = 0.0

    def summary(self) -> str:
        return (
            f"second pass (from longer durations): {self.solved} solves in {self.rounds} rounds, "
            f"{self.improved} points improved (largest gain {100 * self.largest_gain:.2f} %)"
        )


def _trajectory_dict(traj: Trajectory) -> dict:
    return {"t": traj.t, "q": traj.q, "v": traj.v, "a": traj.a, "scheme": traj.scheme}


def _better(new: dict, row: dict) -> bool:
    if new.get("status") != "converged":
        return False
    if row["status"] != "converged":
        return True
    return float(new["payload_kg"]) > float(row["payload_kg"]) * (1 + 1e-9)


def second_pass(
    table: SweepTable,
    task: Task,
    executor=None,
    workers: int | None = None,
    min_gain: float = MIN_GAIN,
) -> SecondPass:
    """Improve ``table`` (a duration sweep of ``task``, solved in this run) in place.

    Parameters
    ----------
    table : SweepTable
        With the trajectories of its points (``table.trajectories``: a sweep of this run).
    task : Task
        The sweep's base task (with its settings).
    executor, workers
        As for :func:`~loadcap.sweeps.duration.sweep_duration`.
    min_gain : float
        Relative gain of a point that makes the point below it be solved again.

    Returns
    -------
    SecondPass
    """
    if table.kind != "duration":
        raise InputError(f"the second pass is for duration sweeps, got a {table.kind} sweep")
    rows = sorted(table.rows, key=lambda r: r["duration_s"])
    description = task.to_dict()
    done = SecondPass()
    todo = set(range(len(rows) - 1))
    backend = backend_of(executor, workers, max(1, len(todo))) if todo else None
    try:
        while todo:
            done.rounds += 1
            pending = {}
            for k in sorted(todo, reverse=True):
                above = table.trajectories.get(rows[k + 1]["point"])
                if above is None:
                    continue
                job = Job(
                    rows[k]["point"],
                    description,
                    {"duration": float(rows[k]["duration_s"])},
                    _trajectory_dict(above),
                )
                pending[backend.submit(solve_point, job)] = k
            todo = set()
            while pending:
                for future in backend.wait_any(pending):
                    k = pending.pop(future)
                    try:
                        new = future.result()
                    except Exception:  # a lost worker: the first pass's answer stays
                        continue
                    done.solved += 1
                    row = rows[k]
                    if not _better(new, row):
                        continue
                    old = float(row["payload_kg"]) if row["status"] == "converged" else 0.0
                    gain = float(new["payload_kg"]) / old - 1 if old > 0 else math.inf
                    _update(row, new, rows[k + 1]["point"])
                    traj = new.get("trajectory")
                    if traj is not None:
                        table.trajectories[row["point"]] = Trajectory(
                            np.asarray(traj["t"]),
                            np.asarray(traj["q"]),
                            np.asarray(traj["v"]),
                            np.asarray(traj["a"]),
                            str(traj["scheme"]),
                        )
                    done.improved += 1
                    if math.isfinite(gain):
                        done.largest_gain = max(done.largest_gain, gain)
                    if gain > min_gain and k > 0:
                        todo.add(k - 1)
    finally:
        if backend is not None:
            backend.close()
    return done


def _update(row: dict, new: dict, above: int) -> None:
    row.update(
        payload_kg=float(new["payload_kg"]),
        status=str(new["status"]),
        iterations=int(new.get("iterations", 0)),
        correction_max=float(new.get("correction_max", math.nan)),
        dense_use_max=float(new.get("dense_use_max", math.nan)),
        time_s=float(row.get("time_s") or 0.0) + float(new.get("time_s", 0.0)),
        warm_from=above,
        holding_kg=float(new.get("holding_kg", math.nan)),
        limited_by=str(new.get("limited_by", "")),
        message="second pass: warm-started from the next longer duration",
    )
