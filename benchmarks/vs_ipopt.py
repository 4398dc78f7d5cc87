"""loadcap against an independent CasADi + IPOPT transcription of the same problem.

For each task (the shipped seed, UR5 and Panda tasks and further example-robot-data arms and
motions: 6 and 7 DOF, continuous joints, a pose held with start == goal), in one run:

* loadcap as a user runs it: ``loadcap solve TASK.toml --out result.json`` in a fresh
  process (the task written to a temporary file), timed from the outside (whole process:
  interpreter start, imports, robot loading, solve, verification, JSON); from the JSON its
  in-process time (``timing_s["total"]``), the number of subproblems, the payload, the
  status and the final grid (nodes).
* IPOPT on the same nodes, limits at the nodes and the midpoints (what loadcap enforces):
  payload, iterations, wall time (building the CasADi expressions and the solver, and
  solving; in this process, CasADi already imported); and IPOPT with the limits at the
  nodes only (what an expert would write first): time and payload.  See
  ``benchmarks/_ipopt.py`` for the NLP and the options (tol 1e-8, MUMPS, exact Hessian).
* when loadcap's final grid is not the requested one (it refines the grid until the
  dense-grid check passes), IPOPT (nodes and midpoints) on that final grid too;
* the ratios loadcap payload / IPOPT payload (nodes and midpoints, on loadcap's final
  grid: the same problem) and
  loadcap whole process / IPOPT nodes-only wall time.

Two formulations: *held ends* (loadcap's default ``ends = "held"``: the payload also held at
rest at the start and the goal) for every task, and the *classic* one (``ends = "free"``)
as a second table for the tasks where IPOPT's optima of the two differ (elsewhere the static
checks do not bind and the answers coincide).  When the installed loadcap has no ``ends``
setting it solves the classic problem only, and the table says so.

The machine is shared: times are wall-clock times of single runs under whatever load there
was (the load average is printed), ratios are measured in the same run.

Run ``python benchmarks/vs_ipopt.py [--quick]`` from the repository root (needs the
``bench`` extra: ``pip install -e .[bench]``).
"""

from __future__ import annotations

import compileall
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (  # noqa: E402
    PANDA_TASK,
    ROOT,
    SEED_TASK,
    UR5_TASK,
    Column,
    Report,
    command,
    fmt_g,
)
from _common import parse_args as _parse_args  # noqa: E402
from _ipopt import Formulation, IpoptResult, solve_ipopt, static_payload  # noqa: E402

import loadcap  # noqa: E402

#: the command a user runs (the venv's entry point when there is one)
LOADCAP = ROOT / ".venv" / "bin" / "loadcap"
#: relative payload difference below which the two formulations count as the same answer
SAME_ANSWER = 1e-6
#: IPOPT on loadcap's refined grid only up to this many nodes (a 7-DOF NLP on 397 nodes
#: with midpoints did not finish within 12 minutes here: the symbolic exact Hessian)
FINAL_GRID_MAX_NODES = 200
#: a loadcap run longer than this is stopped (SIGTERM: it writes its best iterate), s
LOADCAP_TIMEOUT_S = 600.0
PANDA_LOCKED = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}


@dataclass
class Case:
    """One row: a label and how to build its task (``nodes`` overrides the task's)."""

    label: str
    build: Callable[[], loadcap.Task]
    nodes: int | None = None

    def task(self) -> loadcap.Task:
        task = self.build()
        return task if self.nodes is None else task.with_settings(nodes=self.nodes)


def _from_file(path: Path) -> Callable[[], loadcap.Task]:
    return lambda: loadcap.load_task(path)


def _from_dict(data: dict) -> Callable[[], loadcap.Task]:
    return lambda: loadcap.task_from_dict(data, base_dir=ROOT)


def _quick_form(robot: str, frame: str | None, start_deg, goal_deg, duration: float, **kw):
    """A task as the quick form builds it: box limits from the URDF, point payload."""
    robot_t: dict = {"name": robot}
    if frame is not None:
        robot_t["payload_frame"] = frame
    if kw.get("locked"):
        robot_t["locked_joints"] = kw["locked"]
    return _from_dict(
        {
            "name": kw.get("name", robot),
            "robot": robot_t,
            "actuators": {"model": "box"},
            "motion": {
                "start_deg": list(start_deg),
                "goal_deg": list(goal_deg),
                "duration_s": duration,
            },
        }
    )


UR5_POSE = (0.0, -100.0, 100.0, -90.0, -90.0, 0.0)

CASES = (
    Case("seed (3, linear motors)", _from_file(SEED_TASK)),
    Case("UR5 pick-and-place (6)", _from_file(UR5_TASK)),
    Case("Panda transfer (7)", _from_file(PANDA_TASK)),
    Case(
        "UR10 fast transfer (6)",
        _quick_form("ur10", "tool0", (0, -90, 90, -90, -90, 0), (90, -60, 60, -90, -90, 0), 0.75),
    ),
    Case(
        "Kinova, 3 continuous joints (6)",
        _quick_form(
            "kinova",
            "j2s6s200_end_effector",
            (0, 180, 90, 0, 180, 0),
            (90, 150, 60, 45, 150, 90),
            4.0,
        ),
    ),
    Case(
        "xArm7 transfer (7)",
        _quick_form("xarm7", "link_eef", (0, 0, 0, 90, 0, 90, 0), (90, 30, 0, 60, 0, 60, 0), 1.2),
    ),
    Case(
        "Panda lift (7)",
        _quick_form(
            "panda",
            "panda_hand_tcp",
            (0, -20, 0, -130, 0, 110, 45),
            (0, 20, 0, -90, 0, 110, 45),
            1.0,
            locked=PANDA_LOCKED,
        ),
    ),
    Case("UR5 holding a pose, 1 s (6)", _quick_form("ur5", "tool0", UR5_POSE, UR5_POSE, 1.0), 20),
)
QUICK_CASES = (
    dataclasses.replace(CASES[0], nodes=20),
    dataclasses.replace(CASES[-1], nodes=10),
)
FORMULATIONS = {"held": True, "classic": False}


# ---------------------------------------------------------------------- loadcap
def loadcap_has_ends() -> bool:
    """Whether the installed loadcap has the ``ends`` setting (held / free ends)."""
    return "ends" in {f.name for f in dataclasses.fields(loadcap.SolverSettings)}


def toml_text(data: dict) -> str:
    """A task dict as TOML (tables of numbers, strings, booleans and nested lists)."""

    def value(x) -> str:
        if isinstance(x, bool):
            return "true" if x else "false"
        if isinstance(x, (int, np.integer)):
            return str(int(x))
        if isinstance(x, (float, np.floating)):
            return "inf" if x == math.inf else "-inf" if x == -math.inf else repr(float(x))
        if isinstance(x, str):
            return json.dumps(x)
        if isinstance(x, dict):
            return "{ " + ", ".join(f"{json.dumps(k)} = {value(v)}" for k, v in x.items()) + " }"
        return "[" + ", ".join(value(v) for v in x) + "]"

    lines = []
    for key, item in data.items():
        if not isinstance(item, dict) and item is not None:
            lines.append(f"{key} = {value(item)}")
    for key, item in data.items():
        if isinstance(item, dict):
            lines.append(f"\n[{key}]")
            lines += [f"{k} = {value(v)}" for k, v in item.items() if v is not None]
    return "\n".join(lines) + "\n"


def compile_loadcap() -> str:
    """Byte-compile the loadcap package the processes import, as ``pip install`` of a wheel
    does: an editable install under ``PYTHONDONTWRITEBYTECODE`` would otherwise compile its
    sources again at every start (measured ~0.3 s of a UR5 run).  Returns what was done."""
    package = Path(loadcap.__file__).parent
    done = compileall.compile_dir(str(package), quiet=1)
    return f"compileall {'done' if done else 'failed (timings include compiling)'}"


def run_loadcap(
    task: loadcap.Task, held: bool | None, workdir: Path, timeout_s: float | None = None
) -> dict:
    """Solve ``task`` with the ``loadcap`` command in a fresh process; what the row needs.

    ``held`` sets ``ends`` (None: leave loadcap's default, for a loadcap without it).  A run
    longer than ``timeout_s`` gets SIGTERM (loadcap then writes its best iterate) and its
    status is marked as stopped by the benchmark.
    """
    data = task.to_dict()
    if held is not None:
        data["solver"]["ends"] = "held" if held else "free"
    tag = "held" if held else "classic"
    path = workdir / f"{task.name}-{tag}.toml"
    out = workdir / f"{task.name}-{tag}.json"
    path.write_text(toml_text(data))
    exe = str(LOADCAP) if LOADCAP.exists() else "loadcap"
    clock = time.perf_counter()
    proc = subprocess.Popen(
        [exe, "solve", str(path), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=workdir,
    )
    stopped = False
    try:
        _, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        stopped = True
        proc.terminate()
        _, stderr = proc.communicate()
    wall = time.perf_counter() - clock
    if not out.exists():
        last = (stderr.strip().splitlines() or ["no output"])[-1]
        why = f"stopped at {timeout_s:g} s" if stopped else f"error (exit {proc.returncode})"
        return {"lc_status": f"{why}: {last}", "lc_wall": wall}
    result = json.loads(out.read_text())
    # grid continuation and refinement: one entry per grid solved, coarse to final
    grids = [g["nodes"] if isinstance(g, dict) else g for g in result.get("grids") or []]
    nodes = len(result["t"])
    return {
        "lc_status": result["status"] + (f" (stopped at {timeout_s:g} s)" if stopped else ""),
        "lc_payload": result["payload_kg"],
        "lc_subproblems": result.get("iterations", len(result.get("history", []))),
        "lc_wall": wall,
        "lc_inproc": result.get("timing_s", {}).get("total"),
        "lc_grid": "->".join(str(g) for g in grids) if grids else str(nodes),
        "lc_nodes": nodes,
    }


# ---------------------------------------------------------------------- one row
def _ipopt_fields(prefix: str, res: IpoptResult) -> dict:
    return {
        f"{prefix}_payload": res.payload_kg if res.found else math.nan,
        f"{prefix}_raw_payload": res.payload_kg,
        f"{prefix}_status": res.status,
        f"{prefix}_iterations": res.iterations,
        f"{prefix}_wall": res.wall_s,
        f"{prefix}_build": res.build_s,
        f"{prefix}_solve": res.solve_s,
        f"{prefix}_violation": res.violation,
    }


def fastest(runs: int, run: Callable[[], dict], wall_key: str) -> dict:
    """The fields of the fastest of ``runs`` calls of ``run`` (by ``row[wall_key]``), with
    every call's wall time under ``wall_key + "s"``: on a shared machine the least time is
    the least disturbed one."""
    results = [run() for _ in range(max(1, int(runs)))]
    best = min(results, key=lambda r: r.get(wall_key, math.inf))
    return dict(best, **{wall_key + "s": [r.get(wall_key, math.nan) for r in results]})


def ipopt_row(task: loadcap.Task, held: bool, repeat: int = 1) -> dict:
    """IPOPT with the limits at nodes and midpoints (once), and at the nodes only (the
    fastest of ``repeat`` runs: the time ratio's denominator)."""
    row = _ipopt_fields("mid", solve_ipopt(task, Formulation(held_ends=held)))
    nodes_only = Formulation.nodes_only(held_ends=held)
    row.update(
        fastest(repeat, lambda: _ipopt_fields("nodes", solve_ipopt(task, nodes_only)), "nodes_wall")
    )
    return row


def final_grid_row(task: loadcap.Task, held: bool, row: dict) -> dict:
    """IPOPT (nodes and midpoints) on loadcap's final grid, when refinement changed it: the
    payload ratio compares the same discretisation."""
    nodes = row.get("lc_nodes")
    if nodes is None or nodes == task.settings.nodes:
        return {}
    if nodes > FINAL_GRID_MAX_NODES:
        return {"final_skipped": nodes}
    res = solve_ipopt(task, Formulation(held_ends=held), nodes=nodes)
    return _ipopt_fields("final", res)


def ratios(row: dict) -> dict:
    def div(a, b):
        if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
            return math.nan
        return a / b

    reference = row["final_payload"] if "final_payload" in row else row.get("mid_payload")
    if "final_skipped" in row:
        reference = math.nan  # no IPOPT answer on loadcap's grid: no like-for-like ratio
    return {
        "payload_ratio": div(row.get("lc_payload"), reference),
        "time_ratio": div(row.get("lc_wall"), row.get("nodes_wall")),
    }


def warm_cross_check_cache(task: loadcap.Task) -> None:
    """Build the task's Rodrigues-Lagrange model once, untimed, so that the loadcap process
    finds it in the cache (``loadcap.dynamics.hand_cache``), as on a machine that solved
    for that arm before (a loadcap without the cache: nothing to warm)."""
    try:
        from loadcap.dynamics import hand_cache  # noqa: F401
    except ImportError:
        return
    from loadcap.solve import hand_model

    try:
        hand_model(task)
    except loadcap.LoadcapError:
        pass  # the loadcap run reports it


def run_case(
    case: Case, workdir: Path, has_ends: bool, timeout_s: float | None = None, repeat: int = 1
) -> dict[str, dict]:
    """The row of each formulation (``classic`` only where its optimum differs); loadcap's
    process and IPOPT's nodes-only solve are the fastest of ``repeat`` runs each."""
    task = case.task()
    warm_cross_check_cache(task)
    static = min(static_payload(task, task.start), static_payload(task, task.goal))
    base = {"task": case.label, "dof": task.n, "nodes": task.settings.nodes, "static": static}
    rows = {}
    for name, held in FORMULATIONS.items():
        row = dict(base, formulation=name)
        row.update(ipopt_row(task, held, repeat))
        if held:
            # the held optimum is capped by the static payload; equal means holding binds
            binds = row["mid_raw_payload"] >= static * (1 - SAME_ANSWER)
            row["limited_by"] = "holding" if binds else "motion"
        if name == "classic":
            held_mid = rows["held"]["mid_raw_payload"]
            if abs(row["mid_raw_payload"] - held_mid) <= SAME_ANSWER * max(1.0, abs(held_mid)):
                break  # the static checks do not bind: the same problem's answer
        if has_ends or not held:
            ends = held if has_ends else None
            row.update(
                fastest(repeat, lambda e=ends: run_loadcap(task, e, workdir, timeout_s), "lc_wall")
            )
            row.update(final_grid_row(task, held, row))
        else:
            row["lc_status"] = "n/a (no ends setting)"
        row.update(ratios(row))
        rows[name] = row
        print(
            f"  {case.label} [{name}]: loadcap {row.get('lc_status')} "
            f"{row.get('lc_payload', math.nan):.4g} kg in {row.get('lc_wall', math.nan):.1f} s; "
            f"IPOPT {row['mid_payload']:.4g} kg in {row['mid_wall']:.1f} s "
            f"(nodes only {row['nodes_wall']:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
    return rows


# ---------------------------------------------------------------------- tables
def _ipopt_payload(prefix: str) -> Callable[[dict], str]:
    """The payload, or the raw one with IPOPT's status when it did not succeed."""

    def fmt(row: dict) -> str:
        if math.isfinite(row.get(f"{prefix}_payload", math.nan)):
            return f"{row[f'{prefix}_payload']:.4f}"
        return f"{row[f'{prefix}_raw_payload']:.4f} ({row[f'{prefix}_status']})"

    return fmt


def _wall(prefix: str) -> Callable[[dict], str]:
    """``total (build + solve)`` seconds."""

    def fmt(row: dict) -> str:
        total, build, solve = (row[f"{prefix}_{k}"] for k in ("wall", "build", "solve"))
        return f"{total:.1f} ({build:.1f}+{solve:.1f})"

    return fmt


def _final_payload(row: dict) -> str:
    if "final_skipped" in row:
        return f"not solved ({row['final_skipped']} nodes > {FINAL_GRID_MAX_NODES})"
    if "final_raw_payload" not in row:
        return "-"
    return _ipopt_payload("final")(row) + f" ({row['lc_nodes']} nodes)"


class RowColumn(Column):
    """A column printed from the whole row."""

    def __init__(self, header: str, key: str, fn: Callable[[dict], str]) -> None:
        super().__init__(header, key)
        self.fn = fn

    def text(self, row: dict) -> str:
        return self.fn(row)


COLUMNS = [
    Column("task", "task"),
    Column("DOF", "dof"),
    Column("nodes", "nodes"),
    Column("static payload (kg)", "static", "{:.4f}"),
    Column("limited by", "limited_by"),
    Column("loadcap status", "lc_status"),
    Column("subproblems", "lc_subproblems"),
    Column("loadcap payload (kg)", "lc_payload", "{:.4f}"),
    Column("loadcap process (s)", "lc_wall", "{:.1f}"),
    Column("loadcap in-process (s)", "lc_inproc", "{:.1f}"),
    Column("final grid", "lc_grid"),
    RowColumn("IPOPT payload (kg)", "mid_payload", _ipopt_payload("mid")),
    Column("IPOPT iterations", "mid_iterations"),
    RowColumn("IPOPT wall (s) (build+solve)", "mid_wall", _wall("mid")),
    RowColumn("IPOPT nodes-only payload (kg)", "nodes_payload", _ipopt_payload("nodes")),
    RowColumn("nodes-only wall (s) (build+solve)", "nodes_wall", _wall("nodes")),
    RowColumn("IPOPT on the final grid (kg)", "final_payload", _final_payload),
    Column("payload loadcap/IPOPT", "payload_ratio", "{:.3%}"),
    Column("time loadcap/nodes-only", "time_ratio", fmt_g(3)),
]
CSV_KEYS = [
    "task",
    "formulation",
    "dof",
    "nodes",
    "static",
    "limited_by",
    "lc_status",
    "lc_subproblems",
    "lc_payload",
    "lc_wall",
    "lc_inproc",
    "lc_grid",
    *(
        f"{p}_{k}"
        for p in ("mid", "nodes")
        for k in ("payload", "raw_payload", "status", "iterations", "wall", "build", "solve")
    ),
    "lc_nodes",
    *(f"final_{k}" for k in ("payload", "raw_payload", "status", "iterations", "wall")),
    "mid_violation",
    "nodes_violation",
    "payload_ratio",
    "time_ratio",
]


def _summary(rows: Sequence[dict]) -> str:
    """Where the done-criteria of issue 10 stand on these rows."""
    n = len(rows)
    converged = sum(r.get("lc_status") == "converged" for r in rows)
    payload_ok = sum(r.get("payload_ratio", math.nan) >= 0.995 for r in rows)
    time_ok = sum(r.get("time_ratio", math.nan) <= 1 / 3 for r in rows)
    return (
        f"{converged} of {n} rows converged and verified; {payload_ok} of {n} with a payload "
        f">= 99.5 % of IPOPT's; {time_ok} of {n} with loadcap's whole process <= 1/3 of the "
        "nodes-only IPOPT wall time."
    )


def _repeat_option(parser) -> None:
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="run loadcap's process and IPOPT's nodes-only solve this many times each and "
        "keep the fastest (default %(default)s: single runs)",
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse_args(__doc__.splitlines()[0], argv, _repeat_option)
    if args.repeat < 1:
        raise SystemExit("vs_ipopt: --repeat must be a positive integer")
    cases = QUICK_CASES if args.quick else CASES
    report = Report("vs_ipopt", args.out, args.quick)
    has_ends = loadcap_has_ends()
    import casadi

    report.add("# loadcap against CasADi + IPOPT on the same problem")
    report.add()
    report.add(
        "Each row in one run: loadcap (`loadcap solve TASK.toml --out result.json`, default "
        "settings, whole process timed from outside; in-process = `timing_s['total']`) and an "
        "independent CasADi + IPOPT transcription of the same problem (`benchmarks/_ipopt.py`: "
        "same nodes, trapezoid, the same actuator rows and ranges at the nodes and the "
        "interval midpoints, speed-only rows at each interval's Bernstein control point "
        "`v_k + h a_k / 2` and ranges at `q_k + h v_k / 2`; IPOPT tol 1e-8, MUMPS, exact "
        "Hessian, started from loadcap's quintic with m = 0). IPOPT wall = building the "
        "CasADi expressions and solver (`expand`, symbolic exact Hessian) + solving, in this "
        "process. *Nodes-only*: every limit at the nodes only (no midpoints, no control "
        "points). loadcap refines its grid when the dense-grid check fails (final grid = the "
        "grids it solved, coarse to final); where its final grid is not the requested one, "
        "IPOPT also solves that grid. payload ratio = loadcap / IPOPT (nodes and midpoints, "
        "on loadcap's final grid: the same problem); "
        "time ratio = loadcap whole process / IPOPT nodes-only wall. *Static payload*: the "
        "least of what the arm holds still at the start and at the goal (closed form); "
        "*limited by holding* when IPOPT's held-ends optimum equals it. An IPOPT payload is "
        "shown with its status when IPOPT did not succeed or its answer violates a "
        "constraint by more than 1e-6. The machine is shared (2 cores, other jobs running): "
        + (
            "times are single runs under the load printed at the end."
            if args.repeat == 1
            else f"loadcap's process and IPOPT's nodes-only times are the fastest of "
            f"{args.repeat} runs each (IPOPT with midpoints: one run), under the load "
            "printed at the end."
        )
    )
    report.add()
    report.add(
        f"CasADi {casadi.__version__}; loadcap {'has' if has_ends else 'has no'} `ends` setting; "
        "loadcap's cross-check model cache (`loadcap/dynamics/hand_cache.py`) warm, as after a "
        "first solve for that arm (each row's model built once, untimed, before its run); "
        "loadcap's modules byte-compiled beforehand, as a wheel install (or `make`) leaves them "
        f"({compile_loadcap()})."
    )
    report.add()
    held_rows, classic_rows = [], []
    with tempfile.TemporaryDirectory(prefix="vs_ipopt.") as tmp:
        # the cross-check model's cache, fresh for this run, shared with the loadcap processes
        os.environ["LOADCAP_CACHE_DIR"] = str(Path(tmp) / "hand-models")
        for case in cases:
            rows = run_case(case, Path(tmp), has_ends, LOADCAP_TIMEOUT_S, args.repeat)
            held_rows.append(rows["held"])
            if "classic" in rows:
                classic_rows.append(rows["classic"])
    report.add("## Held ends (loadcap's default: the payload held at rest at start and goal)")
    report.add()
    report.table(COLUMNS, held_rows, csv_name="held", csv_keys=CSV_KEYS)
    report.add()
    report.add(_summary(held_rows))
    report.add()
    report.add("## Classic formulation (free ends), where its optimum differs")
    report.add()
    if classic_rows:
        report.table(COLUMNS, classic_rows, csv_name="classic", csv_keys=CSV_KEYS)
    else:
        report.add("None of these tasks: the static checks at the ends do not bind.")
    same = [r["task"] for r in held_rows if r["task"] not in {c["task"] for c in classic_rows}]
    if same:
        report.add()
        report.add(f"Same optimum in both formulations: {', '.join(same)}.")
    report.finish(command("vs_ipopt.py", argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
