"""How the solver's time and memory grow with the grid and with the degrees of freedom.

1. The seed arm (``robots/yang3dof.toml``) at 25, 50, 100, 200, 400 and 800 nodes.
2. The seed arm (3 DOF), the UR5 (6) and the Panda (7) at 100 nodes, each on its task file.

Every run is :func:`loadcap.solve` with ``max_iterations`` capped (15) so that the sweep
stays within minutes; the number of LPs is reported with the status.  Time per iteration
is the loop's time (linearisation, assembly, LP, evaluation) over the number of LPs; the
split comes from ``result.timing_s`` (verification included).  Each point is first solved
in a fresh interpreter after a warm-up solve (:func:`memory_probe`), which also measures
the peak memory: the solve's peak resident set above the warm process's (the kernel's
high-water mark reset through ``/proc/self/clear_refs``; native allocations of Pinocchio
and the LP back-end included) and the :mod:`tracemalloc` peak of a second solve (Python and
numpy allocations only).  Where cheap (up to 5 s of solving a point) the solve is repeated
in this process and the fastest time kept (``time.perf_counter``).  The log-log slope of
time per iteration against nodes is a least-squares fit.  ``--quick`` does it all in this
process.

Run ``python benchmarks/scaling.py [--quick]`` from the repository root.
"""

from __future__ import annotations

import gc
import json
import resource
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (  # noqa: E402
    PANDA_TASK,
    SEED_TASK,
    UR5_TASK,
    Column,
    Report,
    command,
    log_log_slope,
)
from _common import parse_args as _parse_args  # noqa: E402

import loadcap  # noqa: E402

NODES = (25, 50, 100, 200, 400, 800)
QUICK_NODES = (25, 50)
DOF_ROBOTS = (("seed", SEED_TASK), ("UR5", UR5_TASK), ("Panda", PANDA_TASK))
DOF_NODES = 100
QUICK_DOF_NODES = 25
MAX_ITERATIONS = 15
QUICK_MAX_ITERATIONS = 3
REPEATS = 3
REPEAT_BUDGET_S = 5.0
SPLIT = ("linearisation", "assembly", "lp", "evaluation", "verification")


def _proc_status_mb(key: str) -> float | None:
    """``VmHWM`` / ``VmRSS`` of /proc/self/status in MB, or None off Linux."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _reset_peak_rss() -> bool:
    """Reset the kernel's resident-set high-water mark (Linux >= 4.0); False if impossible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return _proc_status_mb("VmHWM") is not None


def _peak_rss_mb() -> float:
    """Resident-set high-water mark, MB (since the last reset where that is possible)."""
    peak = _proc_status_mb("VmHWM")
    if peak is not None:
        return peak
    scale = 1 / 1024 if sys.platform != "darwin" else 1 / 2**20  # Linux kB, macOS bytes
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale


def timed_solve(task: loadcap.Task, overrides: dict) -> dict:
    """One :func:`loadcap.solve`, timed; its row of the table (times, LPs, split)."""
    gc.collect()
    clock, cpu = time.perf_counter(), time.process_time()
    result = loadcap.solve(task, **overrides)
    elapsed, cpu = time.perf_counter() - clock, time.process_time() - cpu
    timing = result.timing_s
    lps = max(result.iterations, 1)
    loop = timing.get("loop", sum(timing.get(k, 0.0) for k in SPLIT[:4]))
    row = {
        "n": task.n,
        "nodes": int(result.t.size),
        "lps": result.iterations,
        "status": result.status,
        "payload_kg": result.payload_kg,
        "per_iteration_ms": 1e3 * loop / lps,
        "lp_per_iteration_ms": 1e3 * timing.get("lp", 0.0) / lps,
        "total_s": elapsed,
        "cpu_s": cpu,
    }
    row.update({f"{k}_s": timing.get(k) for k in SPLIT})
    return row


def memory_probe(task_path: str, overrides: dict) -> dict:
    """A timed solve with its peak memory, in this process.

    After a warm-up solve (imports, the LP back-end's first call) the resident-set
    high-water mark is reset to the current resident set (``/proc/self/clear_refs``; where
    that is impossible the mark of the whole process is used, and earlier peaks may hide the
    solve's); the timed solve's peak above it is the memory the solve needed, native
    allocations of Pinocchio and the LP back-end included.  A second solve under
    :mod:`tracemalloc` gives the peak of the Python and numpy allocations.
    """
    task = loadcap.load_task(task_path)
    loadcap.solve(task, nodes=5, max_iterations=1)
    gc.collect()
    reset = _reset_peak_rss()
    rss0 = _proc_status_mb("VmRSS") if reset else _peak_rss_mb()
    row = timed_solve(task, overrides)
    rss_growth = _peak_rss_mb() - rss0
    gc.collect()
    tracemalloc.start()
    try:
        loadcap.solve(task, **overrides)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    row.update(
        tracemalloc_mb=peak / 2**20, rss_growth_mb=rss_growth, rss_base_mb=rss0, rss_reset=reset
    )
    return row


def probe_in_subprocess(task_path: Path, overrides: dict) -> dict:
    """:func:`memory_probe` in a fresh interpreter, so earlier runs do not mask the peak."""
    out = subprocess.run(
        [sys.executable, __file__, "--memory-probe", str(task_path), json.dumps(overrides)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def measure(task_path: Path, repeats: int, fresh: bool = True, **overrides) -> dict:
    """The probe's timed solve (fresh process) and its memory; repeats keep the fastest."""
    probe = probe_in_subprocess if fresh else memory_probe
    row = probe(task_path, overrides)
    spent, runs = row["total_s"], 1
    task = loadcap.load_task(task_path) if repeats > 1 else None
    while runs < repeats and spent < REPEAT_BUDGET_S:
        again = timed_solve(task, overrides)
        runs += 1
        spent += again["total_s"]
        if again["total_s"] < row["total_s"]:
            row.update(again)
    row["runs"] = runs
    return row


def _columns(first: list[Column]) -> list[Column]:
    return [
        *first,
        Column("LPs", "lps"),
        Column("status", "status"),
        Column("payload (kg)", "payload_kg", "{:.3f}"),
        Column("time / iteration (ms)", "per_iteration_ms", "{:.1f}"),
        Column("total (s)", "total_s", "{:.2f}"),
        Column("CPU (s)", "cpu_s", "{:.2f}"),
        Column("linearisation (s)", "linearisation_s", "{:.3f}"),
        Column("assembly (s)", "assembly_s", "{:.3f}"),
        Column("LP (s)", "lp_s", "{:.3f}"),
        Column("evaluation (s)", "evaluation_s", "{:.3f}"),
        Column("verification (s)", "verification_s", "{:.3f}"),
        Column("tracemalloc peak (MB)", "tracemalloc_mb", "{:.1f}"),
        Column("peak RSS growth (MB)", "rss_growth_mb", "{:.1f}"),
    ]


NODE_COLUMNS = _columns([Column("nodes", "nodes")])
DOF_COLUMNS = _columns([Column("robot", "robot"), Column("DOF", "n")])


def main(argv: Sequence[str] | None = None) -> tuple[list[dict], list[dict]]:
    args = _parse_args(__doc__.splitlines()[0], argv)
    report = Report("scaling", args.out, args.quick)
    clock = time.perf_counter()
    grid = QUICK_NODES if args.quick else NODES
    cap = QUICK_MAX_ITERATIONS if args.quick else MAX_ITERATIONS
    repeats = 1 if args.quick else REPEATS
    dof_nodes = QUICK_DOF_NODES if args.quick else DOF_NODES
    fresh = not args.quick  # a fresh interpreter per point costs ~2 s: not in --quick

    seed = loadcap.load_task(SEED_TASK)
    loadcap.solve(seed, nodes=grid[0], max_iterations=1)  # warm-up: imports, first LP
    # one grid per run: the LP's cost against its size (continuation would solve a coarse
    # grid within the capped iterations)
    node_rows = [
        measure(SEED_TASK, repeats, fresh, nodes=k, max_iterations=cap, grid_continuation=False)
        for k in grid
    ]
    report.add(f"## Time and memory against nodes (seed arm, max_iterations={cap})")
    report.add()
    report.table(
        NODE_COLUMNS,
        node_rows,
        csv_name="nodes",
        csv_keys=[c.key for c in NODE_COLUMNS]
        + ["lp_per_iteration_ms", "runs", "rss_base_mb", "rss_reset"],
    )
    nodes = [r["nodes"] for r in node_rows]
    slope = log_log_slope(nodes, [r["per_iteration_ms"] for r in node_rows])
    slope_lp = log_log_slope(nodes, [r["lp_per_iteration_ms"] for r in node_rows])
    slope_lin = log_log_slope(nodes, [r["linearisation_s"] / max(r["lps"], 1) for r in node_rows])
    report.add()
    report.add(
        f"log-log slope of time per iteration against nodes: {slope:.2f} "
        f"(LP alone {slope_lp:.2f}, linearisation alone {slope_lin:.2f}; least squares over "
        f"{nodes[0]}..{nodes[-1]} nodes)"
    )

    dof_rows = []
    for label, path in DOF_ROBOTS:
        row = measure(
            path, repeats, fresh, nodes=dof_nodes, max_iterations=cap, grid_continuation=False
        )
        row["robot"] = label
        dof_rows.append(row)
    report.add()
    report.add(
        f"## Time and memory against degrees of freedom ({dof_nodes} nodes, max_iterations={cap})"
    )
    report.add()
    keys = [c.key for c in DOF_COLUMNS] + [
        "lp_per_iteration_ms",
        "runs",
        "rss_base_mb",
        "rss_reset",
    ]
    report.table(DOF_COLUMNS, dof_rows, csv_name="dof", csv_keys=keys)
    dof_slope = log_log_slope([r["n"] for r in dof_rows], [r["per_iteration_ms"] for r in dof_rows])
    report.add()
    report.add(f"log-log slope of time per iteration against DOF: {dof_slope:.2f}")
    where = "this process (--quick)" if args.quick else "a fresh process"
    report.add()
    report.add(
        f"Times: wall clock, fastest of up to {repeats} run(s) (up to {REPEAT_BUDGET_S:g} s "
        "per point); CPU: the process's CPU time of that run (less sensitive to other load "
        "on the machine). "
        f"Memory, each point in {where}: tracemalloc peak of one solve (Python and numpy "
        "allocations only), and the peak resident set of one solve above that of the warm "
        f"process (~{node_rows[0]['rss_base_mb']:.0f} MB after imports and a warm-up solve), "
        "native allocations of Pinocchio and the LP back-end included"
        + (
            ""
            if all(r["rss_reset"] for r in node_rows + dof_rows)
            else " (high-water mark not resettable here: earlier peaks may hide a solve's)"
        )
        + "."
    )
    report.add()
    report.add(f"total run time {time.perf_counter() - clock:.1f} s")
    report.finish(command("scaling.py", argv))
    return node_rows, dof_rows


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--memory-probe":
        print(json.dumps(memory_probe(sys.argv[2], json.loads(sys.argv[3]))))
    else:
        main()
