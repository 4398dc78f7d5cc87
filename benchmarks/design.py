"""Design questions (issue 12): a static workspace map of the UR5, and what several starts buy.

Static map
    The UR5 task's arm (``robots/ur5.toml``: URDF box limits, the 10 cm cube 5 cm out along
    the tool axis) over a grid of Cartesian targets of ``tool0`` in the plane ``y = 0.2 m``
    (x from -0.9 to 0.9 m, z from -0.3 to 1.0 m), each reached by the sweeps' position IK from
    the task's goal, then the last pose reached (:func:`loadcap.static_map`).  Timed apart:
    the IK, and the closed form on the poses reached (:func:`loadcap.static_payload`, best of
    5).  The peer's approach (pal-robotics/dynamic_payload_analysis as issue 12 describes it:
    a point mass at the origin of the payload frame's parent joint, ``wrist_3_joint``, found
    by bisection on the torque limits with a cap of 10 kg) is re-implemented here, not run
    (it is a ROS package): bisection to 1e-3 kg on ``|g(q) + m w(q)| <= effort``, one
    generalized-gravity evaluation per step, on the same poses, against loadcap's point
    mass at ``tool0`` (the same shape, so only where the mass sits and the cap differ).

Several starts
    ``solve_starts`` from N starts (:mod:`loadcap.multistart`) on the seed task (default
    settings and the experimental ``step_damping = 1``, whose LPs stay planar from the
    quintic), and on property-test tasks drawn as ``tests/test_properties.py`` draws them
    (random motions of the seed arm at 40 nodes; random 2-4 joint chains with box limits 1.5-3
    times the quintic's needs, at 40 nodes), with seeded numbers instead of hypothesis.  Each
    start is a full solve (no screening) so that "best of N beats one start" is measured on
    equal terms: it beats when the best converged payload exceeds the default start's by
    more than 0.1 %.  Then the screened variant (coarse grid first, two finished) on the
    same tasks: its payload and time against the full runs.

Second pass
    The seed task's duration sweep around its jump (points 32-42 of the 64-point sweep of
    ``benchmarks/sweep.py``, classic ends, 30 nodes, at most 150 LPs a point, anchors every 8
    points), then :func:`loadcap.sweeps.second_pass.second_pass` on it.

Actuator sizing
    :func:`loadcap.size_uniform` on the seed task (100 kg, above the 86.47 kg its rated motors
    carry, and 40 kg below) and on the UR5 task (10 kg and 30 kg; its rated motors carry
    23.01 kg, capped by holding at the goal), each warm-started (the default) and cold
    (``warm_start=False``) in the same run; then :func:`loadcap.size_joints` (unit
    weights) from each uniform answer's motion.  Reported: the scale, the solves, the
    time, the verification, the per-joint peaks against the uniform torques.
    ``python benchmarks/design.py --only sizing`` runs this section alone.

``--quick``: a 5 x 4 grid, the seed task at 20 nodes with 2 starts, one property task, three
durations at 15 nodes.
Run ``python benchmarks/design.py [--quick] [--out DIR]`` from the repository root.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import ROOT, SEED_TASK, UR5_TASK, Column, Report, command, parse_args

sys.path.insert(0, str(ROOT / "tests"))  # the property tests' random chains

#: bisection tolerance and cap of the peer's approach (kg)
PEER_TOLERANCE_KG = 1e-3
PEER_CAP_KG = 10.0
#: N of the full multistart runs
STARTS = 4
#: "beats a single start": the best payload exceeds the default start's by this (relative)
BEATS = 1e-3


# --------------------------------------------------------------------------------------
# static map
# --------------------------------------------------------------------------------------


def peer_payloads(robot, poses: np.ndarray) -> tuple[np.ndarray, float]:
    """The peer's approach (see the module docstring): payload per pose (kg) and seconds."""
    import pinocchio as pin

    model = pin.Model(robot.model)
    data = model.createData()
    joint = robot.payload_joint_id
    body = model.inertias[joint].copy()
    effort = robot.limits.effort
    clock = time.perf_counter()
    out = np.empty(poses.shape[0])

    def holds(q, m: float) -> bool:
        model.inertias[joint] = body + pin.Inertia(m, np.zeros(3), np.zeros((3, 3)))
        return bool(np.all(np.abs(pin.computeGeneralizedGravity(model, data, q)) <= effort))

    for p, theta in enumerate(poses):
        q = robot.configuration(theta)
        low, high = 0.0, PEER_CAP_KG
        if not holds(q, low):
            out[p] = 0.0
            continue
        while high - low > PEER_TOLERANCE_KG:
            mid = 0.5 * (low + high)
            low, high = (mid, high) if holds(q, mid) else (low, mid)
        out[p] = low
    model.inertias[joint] = body
    return out, time.perf_counter() - clock


def static_part(report: Report, quick: bool, figures: Path) -> None:
    import loadcap

    task = loadcap.load_task(UR5_TASK)
    xs = np.linspace(-0.9, 0.9, 5 if quick else 19)
    zs = np.linspace(-0.3, 1.0, 4 if quick else 14)
    found = loadcap.static_map(task, {"x": xs, "y": [0.2], "z": zs})
    reached = found.reached
    poses = found.poses[reached]
    times = []
    for _ in range(5):
        clock = time.perf_counter()
        again = loadcap.static_payload(task, poses)
        times.append(time.perf_counter() - clock)
    assert np.array_equal(again.payload_kg, found.payload_kg[reached], equal_nan=True)
    static_s = min(times)
    point = loadcap.static_payload(task.robot, poses)  # a point mass at tool0, box limits
    peer, peer_s = peer_payloads(task.robot, poses)
    held = np.array([s == "held" for s in point.status])
    rows = [
        {
            "what": "IK + static payload (static_map)",
            "points": len(found),
            "seconds": found.time_s["ik"] + found.time_s["static"],
            "per_s": len(found) / (found.time_s["ik"] + found.time_s["static"]),
        },
        {
            "what": "static payload alone, reached poses (best of 5)",
            "points": int(reached.sum()),
            "seconds": static_s,
            "per_s": reached.sum() / static_s,
        },
        {
            "what": "peer's approach re-implemented: bisection, mass at wrist_3_joint, 10 kg cap",
            "points": int(reached.sum()),
            "seconds": peer_s,
            "per_s": reached.sum() / peer_s,
        },
    ]
    report.add("## Static workspace map of the UR5 (y = 0.2 m)")
    report.add()
    report.table(
        [
            Column("what", "what"),
            Column("points", "points", "{}"),
            Column("time (s)", "seconds", "{:.3f}"),
            Column("points/s", "per_s", "{:.0f}"),
        ],
        rows,
        "static-speed",
    )
    report.add()
    summary = found.summary().split("; ik")[0]
    report.add(f"Map: {summary}.")
    report.add()
    # the peer's placement without its cap: the exact static payload of a point mass at the
    # parent joint's origin (that point written in tool0's frame)
    origin = task.robot.payload_placement.inverse().translation
    at_joint = loadcap.static_payload(
        task.robot, poses, payload=loadcap.Payload(com_offset=np.asarray(origin))
    ).payload_kg[held]
    exact = point.payload_kg[held]
    high = at_joint / exact
    capped = int(np.sum(peer[held] >= PEER_CAP_KG - 2 * PEER_TOLERANCE_KG))
    report.add(
        f"Point mass at `tool0`, the same {held.sum()} poses: loadcap {exact.min():.2f} to "
        f"{exact.max():.2f} kg (median {np.median(exact):.2f}).  The peer's approach returns its "
        f"cap ({PEER_CAP_KG:g} kg) at {capped} of them; without the cap, its placement of the "
        f"mass at the origin of `wrist_3_joint` ({np.linalg.norm(origin) * 100:.1f} cm short of "
        f"`tool0`) overestimates the payload at {int(np.sum(high > 1.01))} of them by more than "
        f"1 % (median ratio {np.median(high):.3f}, largest {high.max():.3f}): the unsafe side."
    )
    report.add()
    found.to_csv(report.out / f"{report.stem}-static-map.csv")
    try:
        paths = found.plot(figures)
        three = loadcap.static_map(
            task, {"x": np.linspace(-0.8, 0.8, 5 if quick else 13),
                   "z": np.linspace(-0.2, 0.9, 4 if quick else 10), "y": [-0.3, 0.2, 0.5]},
        )  # fmt: skip
        slices = three.plot(figures / "slices")
        report.add(
            f"Figures: `{paths[0].relative_to(report.out)}` (this map), "
            f"`{slices[0].relative_to(report.out)}` (three slices y = -0.3, 0.2, 0.5 m of a "
            f"{len(three)}-point 3-D grid, {three.summary().split('; ik')[0]})."
        )
    except ImportError as exc:
        report.add(f"(no figures: {exc})")
    report.add()


# --------------------------------------------------------------------------------------
# several starts
# --------------------------------------------------------------------------------------


def seed_arm_tasks(count: int, rng: np.random.Generator):
    """Random motions of the seed arm as tests/test_properties.py draws them."""
    import loadcap

    base = loadcap.load_task(SEED_TASK)
    lower, upper = base.robot.limits.lower, base.robot.limits.upper
    out = []
    while len(out) < count:
        start = lower + rng.uniform(0, 1, 3) * (upper - lower)
        goal = np.clip(start + np.radians(rng.uniform(-40, 40, 3)), lower, upper)
        out.append(
            loadcap.Task(
                robot=base.robot, actuators=base.actuators, start=start, goal=goal,
                duration=float(rng.uniform(0.25, 1.0)), payload=base.payload,
                settings=base.settings.replace(nodes=40), name=f"seed arm {len(out) + 1}",
            )
        )  # fmt: skip
    return out


def chain_tasks(count: int, rng: np.random.Generator, directory: Path):
    """Random chains with box limits ``margin`` times the quintic's needs (as the tests)."""
    import pinocchio as pin
    from random_chain import random_chain_urdf

    import loadcap

    out = []
    while len(out) < count:
        seed = int(rng.integers(0, 2**32 - 1))
        chain = np.random.default_rng(seed)
        path = directory / f"chain{seed}.urdf"
        path.write_text(random_chain_urdf(chain, int(rng.integers(2, 5))))
        robot = loadcap.load_robot(path, "tool")
        lower = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
        upper = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
        prismatic = np.array([k == "prismatic" for k in robot.joint_kinds])
        start = chain.uniform(0.7 * lower, 0.7 * upper)
        goal = np.clip(
            start + np.where(prismatic, 0.3, 1.0) * chain.uniform(-1, 1, robot.nv),
            0.9 * lower,
            0.9 * upper,
        )
        T = float(rng.uniform(0.8, 2.0))
        guess = loadcap.quintic(start, goal, T, 40)
        data = robot.model.createData()
        tau = np.array(
            [pin.rnea(robot.model, data, robot.configuration(q), v, a)
             for q, v, a in zip(guess.q, guess.v, guess.a, strict=True)]
        )  # fmt: skip
        margin = float(rng.uniform(1.5, 3.0))
        actuators = loadcap.BoxActuators(
            margin * np.maximum(np.abs(tau).max(axis=0), 0.5),
            margin * np.maximum(np.abs(guess.v).max(axis=0), 0.1),
        )
        out.append(
            loadcap.Task(
                robot=robot, actuators=actuators, start=start, goal=goal, duration=T,
                settings=loadcap.SolverSettings(nodes=40, improvement_tolerance=1e-3),
                name=f"chain {seed} ({robot.nv} joints)",
            )
        )  # fmt: skip
    return out


def _start_row(name: str, full, screened) -> dict:
    runs = full.starts["runs"]
    single = runs[0]
    best = max((r["payload_kg"] for r in runs if r["status"] == "converged"), default=math.nan)
    one_kg = single["payload_kg"] if single["status"] == "converged" else math.nan
    beats = (
        bool(best > one_kg * (1 + BEATS))
        if math.isfinite(one_kg) and math.isfinite(best)
        else (math.isfinite(best) and not math.isfinite(one_kg))
    )
    return {
        "task": name,
        "single_kg": single["payload_kg"],
        "single_status": single["status"],
        "best_kg": best,
        "best_start": full.starts["best"],
        "optima": len(full.starts["optima"]),
        "optima_text": ", ".join(
            f"{o['payload_kg']:.4g} ({o['starts']})" for o in full.starts["optima"]
        ),
        "beats": "yes" if beats else "no",
        "gain_pct": 100 * (best / one_kg - 1) if one_kg and math.isfinite(one_kg) else math.nan,
        "single_s": single["time_s"],
        "full_s": full.starts["time_s"],
        "screened_kg": screened.payload_kg if screened is not None else math.nan,
        "screened_s": screened.starts["time_s"] if screened is not None else math.nan,
    }


def starts_part(report: Report, quick: bool, figures: Path) -> list[dict]:
    import loadcap
    from loadcap.multistart import solve_starts

    seed = loadcap.load_task(SEED_TASK)
    n = 2 if quick else STARTS
    if quick:
        seed = seed.with_settings(nodes=20)
    rng = np.random.default_rng(12)
    cases = [
        ("seed task", seed),
        ("seed task, step_damping 1", seed.with_settings(step_damping=1.0)),
    ]
    with tempfile.TemporaryDirectory() as directory:
        cases += [(t.name, t) for t in seed_arm_tasks(1 if quick else 6, rng)]
        if not quick:
            cases += [(t.name, t) for t in chain_tasks(3, rng, Path(directory))]
        rows = []
        for name, task in cases:
            full = solve_starts(task, n, screen=False, workers=2)
            screened = None if quick else solve_starts(task, 2 * n, screen=True, workers=2)
            rows.append(_start_row(name, full, screened))
            print(f"  {name}: {rows[-1]['optima_text']}", flush=True)
    report.add(f"## Several starts: best of {n} full solves against the default start")
    report.add()
    report.table(
        [
            Column("task", "task"),
            Column("one start (kg)", "single_kg", "{:.4f}"),
            Column("status", "single_status"),
            Column(f"best of {n} (kg)", "best_kg", "{:.4f}"),
            Column("from", "best_start"),
            Column("distinct optima: kg (starts)", "optima_text"),
            Column("beats one start", "beats"),
            Column("gain (%)", "gain_pct", "{:.2f}"),
            Column("one start (s)", "single_s", "{:.1f}"),
            Column(f"{n} starts (s)", "full_s", "{:.1f}"),
            Column(f"screened {2 * n} (kg)", "screened_kg", "{:.4f}"),
            Column(f"screened {2 * n} (s)", "screened_s", "{:.1f}"),
        ],
        rows,
        "starts",
    )
    report.add()
    beats = sum(r["beats"] == "yes" for r in rows)
    report.add(
        f"Best of {n} beats the default start (by more than {100 * BEATS:g} %) on {beats} of "
        f"{len(rows)} tasks; the {n} starts run on 2 worker processes, so their wall time is "
        f"about {n / 2:g} solves on an idle machine."
    )
    report.add()
    _figure(rows, figures)
    return rows


def _figure(rows: list[dict], figures: Path) -> None:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return
    fig = Figure(figsize=(7.5, 3.6))
    ax = fig.add_subplot()
    names = [r["task"] for r in rows]
    ratio = [(r["best_kg"] / r["single_kg"]) if r["single_kg"] else math.nan for r in rows]
    ax.bar(range(len(rows)), ratio, color=["C1" if r["beats"] == "yes" else "C0" for r in rows])
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(range(len(rows)), names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("best of N / one start")
    ax.set_title("payload of the best start over the default start's (orange: beats)", fontsize=9)
    low = np.nanmin(ratio) if np.isfinite(ratio).any() else 1.0
    ax.set_ylim(min(0.99, low - 0.005), max(np.nanmax(ratio) + 0.005, 1.01))
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "multistart.png", dpi=120, bbox_inches="tight")


def second_pass_part(report: Report, quick: bool, figures: Path) -> None:
    """The seed task's duration sweep around its jump, with and without the second pass."""
    import loadcap
    from loadcap.sweeps import sweep_duration
    from loadcap.sweeps.second_pass import second_pass

    # points 32-42 of the 64-point sweep of benchmarks/sweep.py (0.5-2.0 s): anchors at 32
    # and 40 as there; the classic ends, whose sweep jumps (held ends cap it at 114.4 kg)
    durations = np.linspace(0.5, 2.0, 64)[32:43]
    settings = {"nodes": 30, "max_iterations": 150, "ends": "free"}
    if quick:
        durations, settings = durations[6:9], {**settings, "nodes": 15}
    task = loadcap.load_task(SEED_TASK).with_settings(**settings)
    clock = time.perf_counter()
    table = sweep_duration(task, durations, workers=2, anchor_every=8)
    first_s = time.perf_counter() - clock
    before = {r["point"]: (r["payload_kg"], r["status"]) for r in table.rows}
    clock = time.perf_counter()
    done = second_pass(table, task, workers=2)
    second_s = time.perf_counter() - clock
    rows = [
        {
            "duration_s": r["duration_s"],
            "first_kg": before[r["point"]][0],
            "first_status": before[r["point"]][1],
            "second_kg": r["payload_kg"],
            "status": r["status"],
            "gain_pct": 100 * (r["payload_kg"] / before[r["point"]][0] - 1),
            "warm_from": r["warm_from"],
        }
        for r in sorted(table.rows, key=lambda r: r["duration_s"])
    ]
    report.add("## Second pass over a duration sweep (seed task, classic ends, 30 nodes)")
    report.add()
    report.table(
        [
            Column("duration (s)", "duration_s", "{:.4f}"),
            Column("first pass (kg)", "first_kg", "{:.3f}"),
            Column("status", "first_status"),
            Column("after the second pass (kg)", "second_kg", "{:.3f}"),
            Column("status", "status"),
            Column("gain (%)", "gain_pct", "{:.2f}"),
            Column("warm from", "warm_from"),
        ],
        rows,
        "second-pass",
    )
    report.add()
    report.add(
        f"First pass {first_s:.1f} s (anchors every 8 points), {done.summary()} in "
        f"{second_s:.1f} s."
    )
    report.add()
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return
    fig = Figure(figsize=(6.0, 3.4))
    ax = fig.add_subplot()
    d = [r["duration_s"] for r in rows]
    ax.plot(d, [r["first_kg"] for r in rows], "o-", label="first pass (warm chains upward)")
    ax.plot(d, [r["second_kg"] for r in rows], "s--", label="after the second pass (downward)")
    ax.set_xlabel("motion time (s)")
    ax.set_ylabel("payload (kg)")
    ax.legend(fontsize=8)
    ax.set_title("seed task, classic ends: the jump removed by a second pass", fontsize=9)
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "second_pass.png", dpi=120, bbox_inches="tight")


def sizing_part(report: Report, quick: bool) -> None:
    """Uniform sizing warm and cold, then per-joint peaks from its motion."""
    import loadcap
    from loadcap.sizing import size_joints, size_uniform
    from loadcap.trajectory import Trajectory

    cases = [(SEED_TASK, "seed task", 100.0, {}), (SEED_TASK, "seed task", 40.0, {}),
             (UR5_TASK, "UR5 task", 10.0, {}), (UR5_TASK, "UR5 task", 30.0, {})]  # fmt: skip
    if quick:
        cases = [(SEED_TASK, "seed task", 100.0, {"nodes": 20})]
    rows = []
    for path, name, payload, settings in cases:
        task = loadcap.load_task(path).with_settings(**settings)
        for warm in (True, False):
            clock = time.perf_counter()
            u = size_uniform(task, payload, warm_start=warm)
            wall = time.perf_counter() - clock
            row = {
                "task": f"{name} ({task.settings.nodes} nodes)",
                "payload_kg": payload,
                "start": "warm" if warm else "cold",
                "status": u.status,
                "scale": u.scale,
                "holding_scale": u.holding_scale,
                "solves": u.solves,
                "time_s": wall,
                "carried_kg": u.result.payload_kg if u.result is not None else math.nan,
                "verified": "yes" if u.verification.get("passed") else "no",
                "torques": ", ".join(f"{t:.4g}" for t in u.torque),
                "per_joint": "",
            }
            if warm and u.result is not None and u.status != "not_found":
                r = u.result
                start = Trajectory(r.t, r.q, r.v, r.a, task.settings.scheme)
                clock = time.perf_counter()
                j = size_joints(task, payload, initial=start)
                row["per_joint"] = ", ".join(f"{t:.4g}" for t in j.peak_torque)
                row["per_joint_sum"] = j.objective
                row["uniform_sum"] = float(np.sum(u.torque))
                row["per_joint_status"] = (
                    f"{j.status}, {j.iterations} LPs, {time.perf_counter() - clock:.1f} s, "
                    f"dense {j.verification.get('dense_use_max', math.nan):.4f}"
                )
            rows.append(row)
            print(f"  {row['task']} {payload:g} kg {row['start']}: scale {u.scale:.5g}, "
                  f"{u.solves} solves, {wall:.1f} s", flush=True)  # fmt: skip
    report.add("## Actuator sizing: the smallest scale of the rated torques, per-joint peaks")
    report.add()
    report.table(
        [
            Column("task", "task"),
            Column("payload (kg)", "payload_kg", "{:g}"),
            Column("start", "start"),
            Column("status", "status"),
            Column("scale", "scale", "{:.5f}"),
            Column("holding bound", "holding_scale", "{:.5f}"),
            Column("solves", "solves"),
            Column("time (s)", "time_s", "{:.1f}"),
            Column("carried (kg)", "carried_kg", "{:.4f}"),
            Column("verified", "verified"),
            Column("torques s x rated (N m)", "torques"),
        ],
        rows,
        "sizing",
        csv_keys=[
            "task",
            "payload_kg",
            "start",
            "status",
            "scale",
            "holding_scale",
            "solves",
            "time_s",
            "carried_kg",
            "verified",
            "torques",
        ],  # fmt: skip
    )
    report.add()
    per = [r for r in rows if r["per_joint"]]
    report.table(
        [
            Column("task", "task"),
            Column("payload (kg)", "payload_kg", "{:g}"),
            Column("per-joint peaks (N m)", "per_joint"),
            Column("sum (N m)", "per_joint_sum", "{:.1f}"),
            Column("uniform sum (N m)", "uniform_sum", "{:.1f}"),
            Column("run", "per_joint_status"),
        ],
        per,
        "sizing-per-joint",
    )
    report.add()


def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    only = None
    if "--only" in argv:  # one section alone: --only sizing
        k = argv.index("--only")
        only = argv[k + 1] if k + 1 < len(argv) else ""
        if only != "sizing":
            raise SystemExit("--only: the section that runs alone is 'sizing'")
        del argv[k : k + 2]
    args = parse_args(__doc__.splitlines()[0], argv)
    if only == "sizing":
        report = Report("design-sizing", args.out, args.quick)
        sizing_part(report, args.quick)
        report.finish(command("design.py", [*argv, "--only", "sizing"]))
        return
    report = Report("design", args.out, args.quick)
    figures = Path(args.out) / ("design-quick_figures" if args.quick else "design_figures")
    report.add("# Design questions: static workspace map, several starts (issue 12)")
    report.add()
    static_part(report, args.quick, figures)
    starts_part(report, args.quick, figures)
    second_pass_part(report, args.quick, figures)
    sizing_part(report, args.quick)
    report.finish(command("design.py", argv))


if __name__ == "__main__":
    main()
