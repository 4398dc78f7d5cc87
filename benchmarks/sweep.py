"""Sweeps: wall time serially, on the local process pool and on a Dask cluster; warm starts.

For each sweep (a 64-point payload-duration curve and a 64-point centre-of-mass chart, of the
seed task and of the UR5 task) the same points are solved four ways:

``serial``      in this process (:class:`loadcap.sweeps.SerialExecutor`), warm starts on;
``pool``        the default local process pool (``workers`` = the cores), warm starts on,
                pool start-up included in the wall time;
``dask``        a ``LocalCluster`` of 2 worker processes, warm starts on (the cluster is
                started beforehand, as an existing cluster would be; its start-up time is
                printed apart);
``pool, cold``  the pool again with every point solved from the quintic (``warm_start=False``).

Speed-up is the serial wall time over the run's, measured in the same run of the script.
The tables of ``pool`` and ``dask`` must equal the serial one (the warm-start plan depends on
the points only): the largest payload difference is printed.  Warm starts are judged against
the cold run: LPs saved, and how the payloads compare (the problem is not convex: a warm
start can land on another local optimum).

Settings: the seed task at 30 nodes, at most 150 LPs a point.  The UR5 needs 200-400 LPs from
a cold start, so it runs at 20 nodes (instead of its task file's 100) with at most 120 LPs a
point, so that the script finishes in about half an hour on two cores: cold UR5 points then
often stop at the LP cap (``max_iterations``; "at LP cap" counts them), which makes the LPs
saved by warm starts a lower bound.  At 20 nodes the UR5's dense-grid verification mostly
fails (status ``unverified``: limits exceeded between nodes), so "converged" counts few UR5
points; the timings and LP counts are what this benchmark is about.
``--quick``: the seed task only, 4 points a sweep at 20 nodes, an anchor every 2 points.

Run ``python benchmarks/sweep.py [--quick] [--out DIR]`` from the repository root.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import loadcap
from loadcap.sweeps import SerialExecutor, SweepTable, sweep_com_offset, sweep_duration

BENCHMARKS = Path(__file__).resolve().parent
ROOT = BENCHMARKS.parent
RESULTS = BENCHMARKS / "results"


@dataclass
class Case:
    """One sweep of the benchmark."""

    name: str
    task_file: str
    kind: str  # "duration" or "com_offset"
    values: np.ndarray
    nodes: int
    max_iterations: int
    axis: str = "z"
    anchor_every: int | None = None

    def run(self, task, executor=None, **options) -> SweepTable:
        settings = {"nodes": self.nodes, "max_iterations": self.max_iterations}
        settings["anchor_every"] = self.anchor_every
        if self.kind == "duration":
            return sweep_duration(task, self.values, executor, **settings, **options)
        return sweep_com_offset(task, self.axis, self.values, executor, **settings, **options)

    @property
    def label(self) -> str:
        what = "duration" if self.kind == "duration" else f"CoM offset along {self.axis}"
        lo, hi = self.values[0], self.values[-1]
        unit = "s" if self.kind == "duration" else "m"
        return f"{self.name} {what} {lo:g}-{hi:g} {unit}"


def cases(quick: bool) -> list[Case]:
    seed = str(ROOT / "robots" / "yang3dof.toml")
    ur5 = str(ROOT / "robots" / "ur5.toml")
    if quick:
        return [
            Case("seed", seed, "duration", np.linspace(0.7, 1.0, 4), 20, 60, anchor_every=2),
            Case("seed", seed, "com_offset", np.linspace(0.0, 0.3, 4), 20, 60, "x", 2),
        ]
    n = 64
    return [
        Case("seed", seed, "duration", np.linspace(0.5, 2.0, n), 30, 150),
        Case("seed", seed, "com_offset", np.linspace(0.0, 0.4, n), 30, 150, axis="x"),
        Case("UR5", ur5, "duration", np.linspace(0.9, 1.8, n), 20, 120),
        Case("UR5", ur5, "com_offset", np.linspace(0.0, 0.3, n), 20, 120, axis="z"),
    ]


def _max_difference(a: SweepTable, b: SweepTable) -> float:
    ka, kb = a.by_key(), b.by_key()
    if set(ka) != set(kb):
        return math.inf
    return max(abs(ka[k]["payload_kg"] - kb[k]["payload_kg"]) for k in ka)


def _lps(table: SweepTable) -> int:
    return int(sum(row["iterations"] for row in table))


def _converged(table: SweepTable) -> int:
    return sum(1 for row in table if row["status"] == "converged")


def _capped(table: SweepTable) -> int:
    return sum(1 for row in table if row["status"] == "max_iterations")


def _timed(fn):
    """The table, its wall time (s) and the 1-minute load average at its end (other
    programs on the machine slow the parallel runs down: the load says how busy it was)."""
    clock = time.perf_counter()
    table = fn()
    return table, time.perf_counter() - clock, os.getloadavg()[0]


def _point_seconds(table: SweepTable) -> float:
    return float(sum(row["time_s"] for row in table if math.isfinite(row["time_s"])))


def source() -> str:
    """Which code the numbers came from: ``LOADCAP_BENCH_SOURCE``, or the commit and the
    loadcap files with uncommitted changes."""
    if os.environ.get("LOADCAP_BENCH_SOURCE"):
        return os.environ["LOADCAP_BENCH_SOURCE"]
    try:
        commit = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "--no-optional-locks", "-C", str(ROOT), "status", "--porcelain", "loadcap"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    files = [line[3:] for line in changed if line.strip()]
    return f"commit {commit}" + (f", uncommitted: {', '.join(files)}" if files else "")


def markdown(headers: Sequence[str], rows: Sequence[Sequence]) -> str:
    def cell(x) -> str:
        if isinstance(x, float):
            return "-" if math.isnan(x) else f"{x:.3g}"
        return str(x)

    lines = ["| " + " | ".join(headers) + " |"]
    lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(headers))) + "|")
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="seed task only, 4 points a sweep")
    parser.add_argument("--out", type=Path, default=RESULTS, help="directory (%(default)s)")
    args = parser.parse_args(list(argv) if argv is not None else None)
    import distributed

    stem = "sweep-quick" if args.quick else "sweep"
    args.out.mkdir(parents=True, exist_ok=True)
    figures = args.out / f"{stem}_figures"
    parts: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        parts.append(text)

    cores = os.cpu_count() or 1
    say(f"# Sweeps: serial, local process pool ({cores} cores), Dask LocalCluster (2 workers)")
    say()
    say(f"Code: {source()}.")
    say()
    clock = time.perf_counter()
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = distributed.Client(cluster)
    startup = time.perf_counter() - clock
    timing_rows, warm_rows, csv_rows = [], [], []
    try:
        for case in cases(args.quick):
            task = loadcap.load_task(case.task_file)
            serial, t_serial, l_serial = _timed(lambda c=case, t=task: c.run(t, SerialExecutor()))
            pool, t_pool, l_pool = _timed(lambda c=case, t=task: c.run(t))
            dask, t_dask, l_dask = _timed(lambda c=case, t=task: c.run(t, client))
            cold, t_cold, l_cold = _timed(lambda c=case, t=task: c.run(t, warm_start=False))
            runs = (
                ("serial", 1, serial, t_serial, l_serial),
                ("pool", min(cores, len(case.values)), pool, t_pool, l_pool),
                ("dask", 2, dask, t_dask, l_dask),
                ("pool, cold", min(cores, len(case.values)), cold, t_cold, l_cold),
            )
            for run, workers, table, wall, load in runs:
                row = {
                    "sweep": case.label,
                    "points": len(table),
                    "nodes": case.nodes,
                    "max_lps": case.max_iterations,
                    "run": run,
                    "workers": workers,
                    "wall_s": wall,
                    "point_s": _point_seconds(table),
                    "speed_up": t_serial / wall,
                    "load": load,
                    "lps": _lps(table),
                    "converged": _converged(table),
                    "at_lp_cap": _capped(table),
                    "max_payload_difference_kg": _max_difference(table, serial)
                    if run != "pool, cold"
                    else math.nan,
                }
                timing_rows.append(row)
                csv_rows.append(row)
            diff = np.array(
                [
                    serial.by_key()[k]["payload_kg"] - row["payload_kg"]
                    for k, row in cold.by_key().items()
                ]
            )
            saved = _lps(cold) - _lps(serial)
            warm_rows.append(
                [
                    case.label,
                    _lps(cold),
                    _lps(serial),
                    saved,
                    100.0 * saved / max(1, _lps(cold)),
                    _converged(cold),
                    _converged(serial),
                    _capped(cold),
                    _capped(serial),
                    float(np.mean(diff)),
                    int(np.sum(diff > 1e-3)),
                    int(np.sum(diff < -1e-3)),
                ]
            )
            tag = f"{case.name.lower()}-{case.kind}"
            serial.to_csv(args.out / f"{stem}-{tag}.csv")
            serial.plot(figures / tag)
            print(f"  done: {case.label}", file=sys.stderr, flush=True)
    finally:
        client.close()
        cluster.close()

    say("## Wall time and speed-up (warm starts on unless 'cold')")
    say()
    headers = [
        "sweep",
        "points",
        "nodes",
        "max LPs",
        "run",
        "workers",
        "wall (s)",
        "sum of point times (s)",
        "speed-up",
        "load avg",
        "LPs",
        "converged",
        "at LP cap",
        "max |payload - serial| (kg)",
    ]
    keys = [
        "sweep",
        "points",
        "nodes",
        "max_lps",
        "run",
        "workers",
        "wall_s",
        "point_s",
        "speed_up",
        "load",
        "lps",
        "converged",
        "at_lp_cap",
        "max_payload_difference_kg",
    ]
    say(markdown(headers, [[r[k] for k in keys] for r in timing_rows]))
    say()
    say(f"Dask LocalCluster start-up (not in the wall times): {startup:.1f} s.")
    say(
        "Sum of point times: the seconds each point took in its worker, added up (the "
        "compute the run needed).  Load avg: the machine's 1-minute load average when the run "
        f"ended; above {cores} other programs took cores from the parallel runs."
    )
    say()
    say("## Warm starts against cold starts (same points)")
    say()
    say(
        markdown(
            [
                "sweep",
                "LPs cold",
                "LPs warm",
                "LPs saved",
                "saved (%)",
                "converged cold",
                "converged warm",
                "at LP cap cold",
                "at LP cap warm",
                "mean payload warm - cold (kg)",
                "points warm higher",
                "points warm lower",
            ],
            warm_rows,
        )
    )
    say()
    say(
        "Warm starts: an anchor every 8 points (every 2 with --quick) solved cold; durations "
        "chain upward (a shorter motion's solution, stretched in time, starts the next longer "
        "one), offsets chain both ways from the anchor (loadcap.sweeps.plan)."
    )
    given = sys.argv[1:] if argv is None else list(argv)
    command = " ".join(["python", "benchmarks/sweep.py", *given])
    say()
    say(f"Regenerate with: `{command}`")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for row in csv_rows:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    _atomic_write(args.out / f"{stem}.csv", buffer.getvalue())
    _atomic_write(args.out / f"{stem}.md", "\n".join(parts) + "\n")
    print(f"written: {args.out / (stem + '.md')}, {args.out / (stem + '.csv')}, {figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
