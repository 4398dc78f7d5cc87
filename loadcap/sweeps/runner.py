"""Running the points of a sweep: where (executors), in which order (warm starts), resume.

Executors
---------
``executor=None``
    A :class:`concurrent.futures.ProcessPoolExecutor` over the cores (``workers`` of them;
    ``workers=1`` solves in this process, without a pool), shut down at the end.
a :class:`concurrent.futures.Executor`
    Used as it is (:class:`SerialExecutor` solves in this process).
a ``dask.distributed.Client``
    The points go to its cluster (see :mod:`loadcap.sweeps.dask_`).

The points are submitted as their warm-start neighbour finishes (:mod:`loadcap.sweeps.plan`)
and collected as they finish, whatever their order (``wait(..., FIRST_COMPLETED)``, the
``as_completed`` that accepts new futures); each finished point updates the table, the
progress line and, every couple of seconds and at the end, the CSV.

Resume
------
With ``out`` (a CSV path) the table is written as the points finish, and next to it the
directory ``<stem>.trajectories/`` keeps ``sweep.json`` (the task the sweep was made for)
and one ``.npz`` trajectory per solved point.  ``resume=True`` reads the CSV back, keeps
its rows (matched on the parameter values; rows with status ``error`` are solved again,
their cause may have been a lost worker), and solves only the others, warm-started from the
stored trajectories as an uninterrupted run would have been.  A CSV made for another task
or other settings is refused.  Without the trajectories directory the resumed points whose
neighbour was finished before start cold.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import InputError
from ..task import Task
from ..trajectory import Trajectory
from .plan import Axis, Point, children_of, plan_parents
from .progress import Progress
from .table import SweepTable, atomic_write, key_of
from .worker import Job, solve_point

#: least time between two writes of the CSV while a sweep runs, s
WRITE_INTERVAL_S = 2.0


class SerialExecutor(cf.Executor):
    """An executor that runs each call in this process when it is submitted."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future


class _FuturesBackend:
    def __init__(self, executor: cf.Executor, owned: bool, workers: int) -> None:
        self.executor = executor
        self.owned = owned
        self.workers = workers

    def submit(self, fn, job):
        return self.executor.submit(fn, job)

    def wait_any(self, futures):
        done, _ = cf.wait(list(futures), return_when=cf.FIRST_COMPLETED)
        return done

    def cancel(self, futures) -> None:
        for f in futures:
            f.cancel()

    def close(self) -> None:
        if self.owned:
            self.executor.shutdown(wait=True, cancel_futures=True)


def backend_of(executor, workers: int | None, points: int):
    """The back-end of ``executor`` (see the module docstring)."""
    from . import dask_

    if executor is not None and workers is not None:
        raise InputError("give either an executor or a number of workers, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)):
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    if workers is not None and workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers}")
    if executor is None:
        count = workers if workers is not None else (os.cpu_count() or 1)
        count = max(1, min(count, points))
        if count == 1:
            return _FuturesBackend(SerialExecutor(), owned=False, workers=1)
        # spawn: a fork of a process holding Pinocchio, BLAS or Dask threads is not safe
        pool = cf.ProcessPoolExecutor(count, mp_context=multiprocessing.get_context("spawn"))
        return _FuturesBackend(pool, owned=True, workers=count)
    if dask_.is_client(executor):
        return dask_.DaskBackend(executor)
    if isinstance(executor, cf.Executor):
        count = getattr(executor, "_max_workers", 1)
        return _FuturesBackend(executor, owned=False, workers=count)
    raise InputError(
        "executor must be a concurrent.futures.Executor or a dask.distributed.Client, got "
        f"{type(executor).__name__}"
    )


@dataclass
class SweepSpec:
    """What a sweep solves: the base task, its points, the grid they lie on."""

    kind: str
    task: Task
    parameters: list[str]
    info: list[str]
    points: list[Point]
    axes: list[Axis]


# --------------------------------------------------------------------------------------
# files next to the CSV
# --------------------------------------------------------------------------------------


def trajectory_dir(out: Path) -> Path:
    return out.with_name(f"{out.stem}.trajectories")


def _point_file(directory: Path, key: tuple) -> Path:
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:16]
    return directory / f"point-{digest}.npz"


def _save_trajectory(directory: Path, key: tuple, traj: dict) -> None:
    path = _point_file(directory, key)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, t=traj["t"], q=traj["q"], v=traj["v"], a=traj["a"], scheme=traj["scheme"])
    os.replace(tmp, path)


def _load_trajectory(directory: Path, key: tuple) -> dict | None:
    path = _point_file(directory, key)
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            return {k: data[k] for k in ("t", "q", "v", "a")} | {"scheme": str(data["scheme"])}
    except (OSError, KeyError, ValueError):
        return None  # a damaged file: the point that needs it starts cold


def _differences(a, b, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def _check_meta(directory: Path, kind: str, description: dict, out: Path) -> None:
    path = directory / "sweep.json"
    if not path.is_file():
        return
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return
    if meta.get("kind") != kind:
        raise InputError(
            f"{out} holds a {meta.get('kind')} sweep, not a {kind} sweep; use another file"
        )
    old = meta.get("task", {})
    # the base duration is not a setting of a duration sweep
    if kind == "duration":
        old = {**old, "motion": {**old.get("motion", {}), "duration_s": None}}
        description = {
            **description,
            "motion": {**description["motion"], "duration_s": None},
        }
    diff = _differences(json.loads(json.dumps(old)), json.loads(json.dumps(description)))
    if diff:
        raise InputError(
            f"{out} was made for another task or other settings (differs in: "
            f"{', '.join(diff[:6])}); resume needs the same ones, or write another file"
        )


def _write_meta(directory: Path, kind: str, description: dict) -> None:
    text = json.dumps({"kind": kind, "task": description, "version": __version__}, indent=1)
    atomic_write(directory / "sweep.json", text)


def _read_finished(out: Path, spec: SweepSpec, retry_errors: bool) -> dict[tuple, dict]:
    table = SweepTable.from_csv(out)
    if table.parameters != spec.parameters or table.info != spec.info:
        raise InputError(
            f"{out} has the columns of another sweep ({', '.join(table.parameters)}); "
            f"this one has {', '.join(spec.parameters)}; use another file"
        )
    return {
        table.key(row): row
        for row in table.rows
        if not (retry_errors and row["status"] == "error") and row["status"] != "interrupted"
    }


# --------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------


def run_sweep(
    spec: SweepSpec,
    executor=None,
    *,
    workers: int | None = None,
    warm_start: bool = True,
    anchor_every: int | None = None,
    out: str | os.PathLike | None = None,
    resume: bool = False,
    retry_errors: bool = True,
    progress: bool | Callable[[Progress], None] = False,
    callback: Callable[[dict], None] | None = None,
) -> SweepTable:
    """Solve the points of ``spec``; the table of all of them (see the module docstring).

    ``callback(row)`` is called in this process for every point finished in this run.
    ``progress``: True prints the progress line on stderr; a callable receives the
    :class:`~loadcap.sweeps.progress.Progress` after every point instead.
    Ctrl-C stops the sweep: the CSV holds the finished points, and ``KeyboardInterrupt``
    propagates.
    """
    clock = time.perf_counter()
    description = spec.task.to_dict()
    table = SweepTable(spec.kind, list(spec.parameters), list(spec.info), [], spec.task.name)
    points = {p.index: p for p in spec.points}
    keys = {p.index: key_of(p.values, spec.parameters) for p in spec.points}
    if len(set(keys.values())) != len(keys):
        raise InputError("the sweep has two points with the same parameter values")

    out_path = Path(out) if out is not None else None
    traj_dir = None
    finished_rows: dict[tuple, dict] = {}
    if out_path is not None:
        if out_path.is_dir():
            raise InputError(f"--out: {str(out_path)!r} is a directory; give a file name (.csv)")
        parent = out_path.parent if str(out_path.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"--out: directory {str(parent)!r} does not exist")
        traj_dir = trajectory_dir(out_path)
        if resume and out_path.is_file():
            _check_meta(traj_dir, spec.kind, description, out_path)
            finished_rows = _read_finished(out_path, spec, retry_errors)
        traj_dir.mkdir(exist_ok=True)
        if not resume:
            for stale in traj_dir.glob("point-*.npz"):  # of an earlier sweep into this file
                stale.unlink()
        if not (resume and (traj_dir / "sweep.json").is_file()):
            _write_meta(traj_dir, spec.kind, description)
    elif resume:
        raise InputError("resume needs the CSV of the earlier run (out=FILE.csv)")

    trajectories: dict[int, dict | None] = {}
    finished: dict[int, dict] = {}
    for index, key in keys.items():
        if key in finished_rows:
            row = dict(finished_rows[key])
            row["point"] = index
            finished[index] = row
            if traj_dir is not None and warm_start:
                trajectories[index] = _load_trajectory(traj_dir, key)
    for p in spec.points:  # points decided before solving (unreachable goals)
        if p.index not in finished and p.preset is not None:
            finished[p.index] = _row(p, spec, {"status": p.preset[0], "message": p.preset[1]})
    already = len(finished)

    parents = (
        plan_parents(spec.points, spec.axes, anchor_every)
        if warm_start
        else {p.index: None for p in spec.points}
    )
    children = children_of(parents)
    todo = [i for i in points if i not in finished]
    ready = [i for i in todo if parents[i] is None or parents[i] in finished]

    show = None
    if progress:
        show = Progress(len(points), already, f"sweep {spec.kind.replace('_', '-')}")
        show.failed = sum(1 for row in finished.values() if row["status"] != "converged")

    def report_progress(failed: bool) -> None:
        if callable(progress):
            show.count(failed)
            progress(show)
        else:
            show.update(failed)

    backend = backend_of(executor, workers, max(1, len(todo))) if todo else None
    pending: dict = {}
    last_write = -math.inf

    def submit(index: int) -> None:
        try:
            future = backend.submit(solve_point, job_of(index))
        except Exception as exc:  # a broken pool, a closed client: the point fails alone
            future = Future()
            future.set_exception(exc)
        pending[future] = index

    def job_of(index: int) -> Job:
        parent = parents[index]
        warm = trajectories.get(parent) if parent is not None else None
        return Job(index, description, points[index].change, warm)

    def write(force: bool = False) -> None:
        nonlocal last_write
        if out_path is None or not (force or time.perf_counter() - last_write > WRITE_INTERVAL_S):
            return
        table.rows = sorted(finished.values(), key=lambda r: r["point"])
        table.to_csv(out_path)
        last_write = time.perf_counter()

    try:
        for index in sorted(ready):
            submit(index)
        while pending:
            for future in sorted(backend.wait_any(pending), key=lambda f: pending[f]):
                index = pending.pop(future)
                try:
                    outcome = future.result()
                except Exception as exc:  # the worker itself failed (lost, killed, ...)
                    outcome = {
                        "status": "error",
                        "message": f"the worker failed: {type(exc).__name__}: {exc}",
                    }
                if outcome.get("status") == "interrupted":
                    raise KeyboardInterrupt  # Ctrl-C reached the solver: stop the sweep
                parent = parents[index]
                used_warm = bool(outcome.get("warm"))
                row = _row(points[index], spec, outcome, parent if used_warm else None)
                finished[index] = row
                traj = outcome.get("trajectory")
                if warm_start:
                    trajectories[index] = traj
                if traj is not None:
                    table.trajectories[index] = Trajectory(
                        np.asarray(traj["t"]),
                        np.asarray(traj["q"]),
                        np.asarray(traj["v"]),
                        np.asarray(traj["a"]),
                        str(traj["scheme"]),
                    )
                    if traj_dir is not None:
                        _save_trajectory(traj_dir, keys[index], traj)
                if show is not None:
                    report_progress(row["status"] != "converged")
                if callback is not None:
                    callback(row)
                for child in children[index]:
                    if child not in finished:
                        submit(child)
                write()
    except BaseException:
        if backend is not None:
            backend.cancel(list(pending))
        raise
    finally:
        if backend is not None:
            backend.close()
        if show is not None and not callable(progress):
            show.close()
        write(force=True)
        table.rows = sorted(finished.values(), key=lambda r: r["point"])
        table.wall_time_s = time.perf_counter() - clock
    return table


def _row(point: Point, spec: SweepSpec, outcome: dict, warm_from: int | None = None) -> dict:
    row = {"point": point.index}
    for name in (*spec.parameters, *spec.info):
        row[name] = point.values.get(name, math.nan)
    row.update(
        payload_kg=float(outcome.get("payload_kg", 0.0)),
        status=str(outcome.get("status", "error")),
        iterations=int(outcome.get("iterations", 0)),
        correction_max=float(outcome.get("correction_max", math.nan)),
        dense_use_max=float(outcome.get("dense_use_max", math.nan)),
        time_s=float(outcome.get("time_s", math.nan)),
        warm_from=warm_from,
        holding_kg=float(outcome.get("holding_kg", math.nan)),
        limited_by=str(outcome.get("limited_by", "")),
        message=" ".join(str(outcome.get("message", "")).split()),
    )
    return row


def as_values(values: Sequence[float], what: str) -> np.ndarray:
    """Finite numbers, as a 1-D array; InputError naming ``what`` otherwise."""
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {values!r} is not a list of numbers") from None
    if arr.size == 0:
        raise InputError(f"{what}: no values")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what}: values must be finite, got {arr.tolist()}")
    return arr
