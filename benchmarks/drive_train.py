"""Drive-train realism: the payload with each limit family switched on alone, and all together.

Run: ``.venv/bin/python benchmarks/drive_train.py [--quick]``; writes
``benchmarks/results/drive_train.md`` and ``drive_train.csv``.  The seed task
(``robots/yang3dof.toml``) and the UR5 task (``robots/ur5.toml``), each solved with its own
settings and actuators, then with one family of :mod:`loadcap.limits` added to them
(friction, armature, torque rate, power, RMS torque), then with all of them.  The family
values are illustrative drive data chosen for each arm (below), not a datasheet's.  Times
are in-process wall times of :func:`loadcap.solve`; "verified" is the verification's verdict
(correction torques and the dense grid, every family included; an answer that fails it is
solved again on a finer grid, up to the default ``max_refinements``).  Each solve has at
most 240 s (``time_limit_s``), so that the run takes minutes.  ``--quick``: the seed task
at 30 nodes, off and all families.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import loadcap
from loadcap.limits import PowerLimit, RMSTorque, TorqueRate
from loadcap.limits.drive_train import DriveTrain

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import SEED_TASK, UR5_TASK, Column, Report, command, fmt_g, parse_args  # noqa: E402

#: per task: the drive-train values of each family (units in the keys' names)
FAMILIES = {
    "seed": {
        # 4 % (viscous at the no-load speed) and 5 % (Coulomb) of the stall torques
        "friction": {"viscous_friction": [6.7, 13.3, 4.0], "coulomb_friction": [25, 50, 20]},
        # gear ratio 100, rotor inertias 2e-4, 4e-4, 1e-4 kg m^2
        "armature": {"armature": [2.0, 4.0, 1.0]},
        # the stall torque reached in 50 ms (the seed's optimum flips it within one 6.5 ms step)
        "torque rate": {"max_torque_rate": [10000, 20000, 8000]},
        # 70 % of the linear curve's largest power K1 w0 / 4
        "power": {"max_power": [260, 520, 280]},
        # a continuous rating of 60 % of the stall torque, 0.5 s at rest between repetitions
        "rms": {"rms_torque": [300, 600, 240], "rms_dwell_s": 0.5},
    },
    "ur5": {
        "friction": {
            "viscous_friction": [5, 5, 5, 1, 1, 1],
            "coulomb_friction": [7.5, 7.5, 7.5, 1.4, 1.4, 1.4],
        },
        "armature": {"armature": [0.3, 0.3, 0.3, 0.05, 0.05, 0.05]},
        "torque rate": {"max_torque_rate": [1500, 1500, 1500, 280, 280, 280]},
        "power": {"max_power": [150, 150, 150, 30, 30, 30]},
        "rms": {"rms_torque": [90, 90, 90, 17, 17, 17], "rms_dwell_s": 0.5},
    },
}


def with_drive(task: loadcap.Task, keys: dict) -> loadcap.Task:
    """``task`` with its actuators wrapped in a drive train of ``keys`` (task-file keys)."""
    if not keys:
        return task
    n = task.n
    names = task.robot.joint_names
    families = []
    if "max_torque_rate" in keys:
        families.append(TorqueRate(keys["max_torque_rate"], n, names))
    if "max_power" in keys:
        families.append(PowerLimit(keys["max_power"], n, names))
    if "rms_torque" in keys:
        families.append(RMSTorque(keys["rms_torque"], n, keys.get("rms_dwell_s", 0.0), names))
    act = DriveTrain(
        task.actuators,
        keys.get("viscous_friction"),
        keys.get("coulomb_friction"),
        keys.get("armature"),
        families,
        names,
    )
    return loadcap.Task(
        robot=task.robot,
        actuators=act,
        start=task.start,
        goal=task.goal,
        duration=task.duration,
        start_velocity=task.start_velocity,
        goal_velocity=task.goal_velocity,
        payload=task.payload,
        settings=task.settings,
        name=task.name,
    )


def run(name: str, task: loadcap.Task, label: str, keys: dict, overrides: dict) -> dict:
    t0 = time.perf_counter()
    result = loadcap.solve(with_drive(task, keys), **overrides)
    elapsed = time.perf_counter() - t0
    v = result.verification or {}
    worst = v.get("dense_worst") or {}
    return {
        "task": name,
        "families": label,
        "payload_kg": float(result.payload_kg),
        "status": result.status,
        "verified": bool(v.get("passed")),
        "dense_use": v.get("dense_use_max"),
        "limit": worst.get("limit"),
        "subproblems": result.iterations,
        "nodes": len(result.t),
        "time_s": elapsed,
    }


def main(argv=None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv)
    report = Report("drive_train", args.out, args.quick)
    report.add("# Drive-train realism: payload with each limit family")
    report.add()
    report.add(
        "Each task solved with its own actuators (`off`), with one family of `loadcap.limits` "
        "added, and with all of them; the values are in `benchmarks/drive_train.py` "
        "(illustrative drive data). With a torque-rate, power or RMS family the "
        "interior-point phase is off (it knows the point rows only), so those rows are pure "
        "LPs; friction and armature keep it. `ratio` is the payload over the `off` row's; "
        "`nodes` the final grid (refined when the dense check failed); at most 240 s a "
        "solve (`time_limit_s`)."
    )
    report.add()
    tasks = {"seed": loadcap.load_task(SEED_TASK), "ur5": loadcap.load_task(UR5_TASK)}
    rows = []
    for name, task in tasks.items():
        if args.quick and name != "seed":
            continue
        # a time cap per solve keeps the run to minutes
        overrides = {"time_limit_s": 240.0}
        if args.quick:
            overrides["nodes"] = 30
        cases = [("off", {})]
        if not args.quick:
            cases += list(FAMILIES[name].items())
        every = {k: v for part in FAMILIES[name].values() for k, v in part.items()}
        cases.append(("all", every))
        base = None
        for label, keys in cases:
            row = run(name, task, label, keys, overrides)
            base = row["payload_kg"] if base is None else base
            row["ratio"] = row["payload_kg"] / base if base else float("nan")
            rows.append(row)
            print(f"  {name:5s} {label:12s} {row['payload_kg']:.4f} kg", file=sys.stderr)
    report.table(
        [
            Column("task", "task"),
            Column("families", "families"),
            Column("payload (kg)", "payload_kg", "{:.4f}"),
            Column("ratio", "ratio", "{:.3f}"),
            Column("status", "status"),
            Column("verified", "verified", lambda b: "yes" if b else "no"),
            Column("dense use", "dense_use", "{:.4f}"),
            Column("worst limit", "limit"),
            Column("subproblems", "subproblems"),
            Column("nodes", "nodes"),
            Column("time (s)", "time_s", fmt_g(3)),
        ],
        rows,
    )
    report.finish(command("drive_train.py", argv))
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    raise SystemExit(main())
