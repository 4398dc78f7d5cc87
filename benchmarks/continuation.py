"""Grid continuation against a direct solve: subproblems, time, payload, status.

Run: ``.venv/bin/python benchmarks/continuation.py [--second-order on] [--tasks seed,ur5]``;
writes ``benchmarks/results/continuation.md`` (or the path of ``--out``).  Each task is
solved with the default settings and three grid plans: ``direct`` (no continuation),
``two-level`` (``coarse_nodes`` 25, ``grid_ratio`` 4: 26 -> 100 nodes) and ``ladder``
(``coarse_nodes`` 13, ``grid_ratio`` 2: 14 -> 26 -> 51 -> 100 nodes), one after another in
the same process (times are in-process wall times of :func:`loadcap.solve`).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

import loadcap

ROOT = Path(__file__).resolve().parent.parent

PLANS = {
    "direct": {"grid_continuation": False},
    "two-level": {"grid_continuation": True, "coarse_nodes": 25, "grid_ratio": 4.0},
    "ladder": {"grid_continuation": True, "coarse_nodes": 13, "grid_ratio": 2.0},
}


def tasks() -> dict:
    """The benchmark tasks: name -> (task, overrides)."""
    seed = loadcap.load_task(ROOT / "robots" / "yang3dof.toml")
    ur5 = loadcap.load_task(ROOT / "robots" / "ur5.toml")
    panda = loadcap.load_task(ROOT / "robots" / "panda.toml")
    ur10 = loadcap.make_task(
        "ur10",
        np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0]),
        np.radians([90.0, -60.0, 60.0, -90.0, -90.0, 0.0]),
        1.0,
        payload_frame="tool0",
    )
    ur10.name = "ur10 (quick form, box limits of the URDF)"
    return {
        "seed": (seed, {}),
        "ur5": (ur5, {}),
        "ur5-free": (ur5, {"ends": "free"}),
        "panda": (panda, {}),
        "ur10": (ur10, {}),
        "ur10-free": (ur10, {"ends": "free"}),
    }


def run(task, overrides: dict) -> dict:
    t0 = time.perf_counter()
    result = loadcap.solve(task, **overrides)
    wall = time.perf_counter() - t0
    return {
        "status": result.status,
        "payload_kg": result.payload_kg,
        "subproblems": result.iterations,
        "lps": sum(h.get("phase") != "second-order" for h in result.history),
        "time_s": wall,
        "grids": " -> ".join(f"{g['nodes']}:{g['subproblems']}" for g in result.grids),
        "dense": (result.verification or {}).get("dense_use_max", math.nan),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--second-order", choices=("on", "off", "default"), default="default")
    parser.add_argument("--tasks", default="seed,ur5,ur5-free,panda,ur10,ur10-free")
    parser.add_argument("--plans", default=",".join(PLANS))
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "continuation.md"))
    args = parser.parse_args(argv)
    available = tasks()
    so = {} if args.second_order == "default" else {"second_order": args.second_order == "on"}
    rows = []
    header = (
        "| task | plan | status | payload (kg) | subproblems (LPs) | time (s) | grids "
        "(nodes:subproblems) | dense use |"
    )
    lines = [header, "|---|---|---|---:|---:|---:|---|---:|"]
    print(header, flush=True)
    for name in args.tasks.split(","):
        task, overrides = available[name]
        for plan in args.plans.split(","):
            row = run(task, {**overrides, **so, **PLANS[plan]})
            rows.append((name, plan, row))
            line = (
                f"| {name} | {plan} | {row['status']} | {row['payload_kg']:.4f} | "
                f"{row['subproblems']} ({row['lps']}) | {row['time_s']:.2f} | {row['grids']} | "
                f"{row['dense']:.4f} |"
            )
            lines.append(line)
            print(line, flush=True)
    text = (
        f"# Grid continuation against a direct solve\n\n"
        f"`{' '.join([Path(sys.executable).name, 'benchmarks/continuation.py', *sys.argv[1:]])}`"
        f" (second-order phase {args.second_order}; loadcap {loadcap.__version__}); in-process "
        "wall time of `loadcap.solve` (verification included), on a shared 2-core machine.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
