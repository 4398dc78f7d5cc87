"""The seed paper's study on the seed arm: payload against the grid, both schemes.

For nodes 25, 50, 100, 200, 400 and the ``euler`` and ``trapezoid`` schemes, the seed task
(``robots/yang3dof.toml``) is solved with :func:`loadcap.solve` and the table gives the
payload after and before optimisation, the number of LPs, the status, the wall time, the
largest ``|tau_LP - tau_correction|`` relative to the torque limit (the seed's claim that
the two approach each other as the grid is refined), the largest limit use on the
verification's dense grid and the largest shooting defects (each interval integrated from its
node under the LP torques, against the next node: position relative to the motion's travel,
rate relative to its peak; :func:`loadcap.verify.shooting_defects`).  Under the table a few
sentences say, from the numbers, what converged and at what rate.

Also the figures of the 100-node trapezoid run (``loadcap.plots.plot_result``), under
``benchmarks/results/seed_figures``, and that run's result file ``seed_trapezoid_100.json``.

Run ``python benchmarks/seed_paper.py [--quick]`` from the repository root.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import SEED_TASK, Column, Report, command, fmt_e, log_log_slope, relative  # noqa: E402
from _common import parse_args as _parse_args  # noqa: E402

import loadcap  # noqa: E402

NODES = (25, 50, 100, 200, 400)
QUICK_NODES = (25, 50)
SCHEMES = ("euler", "trapezoid")
FIGURE_RUN = (100, "trapezoid")
#: the stopping-rule check: the trapezoid runs again with a much tighter improvement tolerance
TIGHT = {"improvement_tolerance": 1e-7, "max_iterations": 300}
TIGHT_NODES = (50, 100, 200, 400)
QUICK_TIGHT_NODES = (25,)

COLUMNS = [
    Column("nodes", "nodes"),
    Column("scheme", "scheme"),
    Column("payload (kg)", "payload_kg", "{:.3f}"),
    Column("before (kg)", "payload_before_kg", "{:.3f}"),
    Column("LPs", "lps"),
    Column("status", "status"),
    Column("time (s)", "time_s", "{:.2f}"),
    Column("max abs(tau_LP - tau_corr) / limit", "correction_max", fmt_e(1)),
    Column("dense-grid limit use", "dense_use_max", "{:.4f}"),
    Column("shooting defect, position (of travel)", "position_defect_max", fmt_e(1)),
    Column("shooting defect, rate (of peak)", "velocity_defect_max", fmt_e(1)),
]
TIGHT_COLUMNS = [
    Column("nodes", "nodes"),
    Column("payload, default stop (kg)", "payload_kg", "{:.3f}"),
    Column("payload, tight stop (kg)", "tight_payload_kg", "{:.3f}"),
    Column("gain (kg)", "gain_kg", "{:+.3f}"),
    Column("LPs", "tight_lps"),
    Column("status", "tight_status"),
    Column("time (s)", "tight_time_s", "{:.2f}"),
]
CSV_KEYS = [c.key for c in COLUMNS] + [
    "node_use_max",
    "correction_rl_max",
    "model_discrepancy",
    "message",
]


def run_one(task: loadcap.Task, nodes: int, scheme: str) -> tuple[dict, loadcap.PayloadResult]:
    """Solve the task on one grid; the table row and the result."""
    clock = time.perf_counter()
    result = loadcap.solve(task, nodes=nodes, scheme=scheme)
    elapsed = time.perf_counter() - clock
    v = result.verification or {}
    sim = v.get("simulation") or {}
    row = {
        "nodes": nodes,
        "scheme": scheme,
        "payload_kg": result.payload_kg,
        "payload_before_kg": result.payload_before_kg,
        "lps": result.iterations,
        "status": result.status,
        "time_s": elapsed,
        "correction_max": v.get("correction_max"),
        "dense_use_max": v.get("dense_use_max"),
        "position_defect_max": sim.get("position_defect_max"),
        "velocity_defect_max": sim.get("velocity_defect_max"),
        "node_use_max": v.get("node_use_max"),
        "correction_rl_max": v.get("correction_rl_max"),
        "model_discrepancy": v.get("model_discrepancy"),
        "message": result.message,
    }
    return row, result


def _list(values: Sequence[float], fmt: str) -> str:
    return ", ".join(fmt.format(x) for x in values)


def _order(nodes: Sequence[int], errors: Sequence[float | None]) -> float:
    """Observed order p of ``error ~ nodes^-p`` (least squares; nan if undefined)."""
    pairs = [(k, e) for k, e in zip(nodes, errors, strict=True) if e is not None and e > 0]
    if len(pairs) < 2:
        return math.nan
    return -log_log_slope([k for k, _ in pairs], [e for _, e in pairs])


def findings(rows: Sequence[dict]) -> list[str]:
    """Plain sentences computed from the table's numbers."""
    out: list[str] = []
    for scheme in SCHEMES:
        rs = sorted((r for r in rows if r["scheme"] == scheme), key=lambda r: r["nodes"])
        if not rs:
            continue
        nodes = [r["nodes"] for r in rs]
        ok = [r["nodes"] for r in rs if r["status"] == "converged"]
        bad = [r for r in rs if r["status"] != "converged"]
        if ok:
            text = f"{scheme}: converged and verified at {_list(ok, '{}')} nodes"
        else:
            text = f"{scheme}: converged and verified on no grid"
        if bad:
            why = "; ".join(
                f"{r['nodes']} nodes {r['status']}"
                + (
                    f" (dense-grid use {r['dense_use_max']:.3f})"
                    if r["status"] == "unverified" and r["dense_use_max"] is not None
                    else ""
                )
                for r in bad
            )
            text += f"; not at {why}"
        out.append(text + ".")

        payloads = [r["payload_kg"] for r in rs]
        if len(rs) >= 2:
            deltas = [b - a for a, b in zip(payloads[:-1], payloads[1:], strict=True)]
            steps = zip(nodes[:-1], nodes[1:], deltas, strict=True)
            pairs = [f"{a}->{b}: {d:+.3f} kg" for a, b, d in steps]
            sentence = (
                f"{scheme}: payload {payloads[0]:.3f} kg at {nodes[0]} nodes to "
                f"{payloads[-1]:.3f} kg at {nodes[-1]} nodes; change between successive grids "
                f"{'; '.join(pairs)}"
            )
            monotone = all(d <= 0 for d in deltas) or all(d >= 0 for d in deltas)
            if len(deltas) >= 2:
                p = _order(nodes[1:], [abs(d) for d in deltas])
                sentence += f" (observed rate |change| ~ nodes^-{p:.2f}"
                sentence += ")" if monotone else ", but the sequence is not monotone)"
            out.append(sentence + ".")

        dense = [None if r["dense_use_max"] is None else r["dense_use_max"] - 1 for r in rs]
        sim = [r["position_defect_max"] for r in rs]
        if len(rs) >= 2:
            out.append(
                f"{scheme}: the limit excess between the nodes (dense grid) falls as "
                f"nodes^-{_order(nodes, dense):.2f} and the largest shooting defect (position, "
                f"of the travel) as nodes^-{_order(nodes, sim):.2f}."
            )

        corr = [r["correction_max"] for r in rs]
        if len(rs) >= 2 and all(c is not None for c in corr):
            p = _order(nodes, corr)
            lo, hi = min(corr), max(corr)
            if hi < 1e-3:
                out.append(
                    f"{scheme}: tau_LP and the correction torques agree to {lo:.1e}..{hi:.1e} "
                    f"of the limit on every grid (log-log slope {-p:+.2f}), far below the "
                    "verification's tolerance: both torques are taken at the same nodes of the "
                    "same trajectory, so their difference is the LP model's linearisation error "
                    "over the last accepted step, not a discretisation error, and the grid does "
                    "not enter it; the grid's error shows between the nodes (dense grid) and in "
                    "the shooting defects instead."
                )
            elif p >= 0.5 and corr[-1] < corr[0] / 3:
                out.append(
                    f"{scheme}: tau_LP and the correction torques approach each other as the "
                    f"grid is refined ({corr[0]:.1e} -> {corr[-1]:.1e} of the limit, "
                    f"~ nodes^-{p:.2f}), as the seed claims."
                )
            else:
                out.append(
                    f"{scheme}: tau_LP and the correction torques do not approach each other "
                    f"as the grid is refined ({corr[0]:.1e} -> {corr[-1]:.1e} of the limit, "
                    f"log-log slope {-p:+.2f})."
                )
    return out


def figures(result: loadcap.PayloadResult, out: Path) -> str:
    """Plot ``result`` under ``out/seed_figures`` if :mod:`loadcap.plots` exists."""
    try:
        from loadcap.plots import plot_result
    except ImportError as exc:
        return f"figures: skipped, loadcap.plots is not available ({exc})"
    target = out / "seed_figures"
    target.mkdir(parents=True, exist_ok=True)
    written = plot_result(result, str(target))
    count = len(written) if isinstance(written, (list, tuple, dict)) else None
    what = f"{count} files" if count is not None else "figures"
    return f"figures: {what} of the {FIGURE_RUN[0]}-node {FIGURE_RUN[1]} run in {relative(target)}"


def main(argv: Sequence[str] | None = None) -> list[dict]:
    args = _parse_args(__doc__.splitlines()[0], argv)
    report = Report("seed_paper", args.out, args.quick)
    clock = time.perf_counter()
    task = loadcap.load_task(SEED_TASK)
    grid = QUICK_NODES if args.quick else NODES
    rows, kept = [], None
    for scheme in SCHEMES:
        for nodes in grid:
            row, result = run_one(task, nodes, scheme)
            rows.append(row)
            if (nodes, scheme) == FIGURE_RUN:
                kept = result

    report.add(
        f"## Seed task ({SEED_TASK.name}): payload against the grid, {', '.join(SCHEMES)} schemes"
    )
    report.add()
    report.add(
        f"loadcap {loadcap.__version__}, default settings otherwise (terminal "
        f"{task.settings.terminal!r}, LP back-end {task.settings.lp_solver!r}, dense grid "
        f"{task.settings.dense_factor}x, dense tolerance {task.settings.dense_tolerance:g})."
    )
    report.add()
    report.table(COLUMNS, rows, csv_keys=CSV_KEYS)
    report.add()
    for sentence in findings(rows):
        report.add(f"- {sentence}")

    tight_rows = []
    solves = len(rows)
    for nodes in QUICK_TIGHT_NODES if args.quick else TIGHT_NODES:
        default = next(
            (r for r in rows if r["nodes"] == nodes and r["scheme"] == "trapezoid"), None
        )
        if default is None:
            default, _ = run_one(task, nodes, "trapezoid")
            solves += 1
        tight, _ = run_one(task.with_settings(**TIGHT), nodes, "trapezoid")
        solves += 1
        tight_rows.append(
            {
                "nodes": nodes,
                "payload_kg": default["payload_kg"],
                "tight_payload_kg": tight["payload_kg"],
                "gain_kg": tight["payload_kg"] - default["payload_kg"],
                "tight_lps": tight["lps"],
                "tight_status": tight["status"],
                "tight_time_s": tight["time_s"],
                "tight_message": tight["message"],
            }
        )
    report.add()
    report.add(
        "### Stopping rule: trapezoid again with improvement_tolerance "
        f"{TIGHT['improvement_tolerance']:g} (default "
        f"{task.settings.improvement_tolerance:g}), max_iterations {TIGHT['max_iterations']}"
    )
    report.add()
    report.table(
        TIGHT_COLUMNS,
        tight_rows,
        csv_name="tight",
        csv_keys=[c.key for c in TIGHT_COLUMNS] + ["tight_message"],
    )
    report.add()
    gains = [r["gain_kg"] for r in tight_rows]
    sentence = (
        f"- More LPs add {min(gains):+.3f}..{max(gains):+.3f} kg to the default stop's payload"
    )
    if max(abs(g) for g in gains) > 1e-3:
        sentence += (
            "; differences between grids smaller than that are the stopping rule's, not the grid's"
        )
    report.add(sentence + ".")
    if len(tight_rows) >= 2:
        ks = [r["nodes"] for r in tight_rows]
        ps = [r["tight_payload_kg"] for r in tight_rows]
        deltas = [b - a for a, b in zip(ps[:-1], ps[1:], strict=True)]
        steps = zip(ks[:-1], ks[1:], deltas, strict=True)
        text = "; ".join(f"{a}->{b}: {d:+.3f} kg" for a, b, d in steps)
        monotone = all(d >= 0 for d in deltas) or all(d <= 0 for d in deltas)
        rate = _order(ks[1:], [abs(d) for d in deltas]) if len(deltas) >= 2 else math.nan
        report.add(
            f"- With the tight stop the payload changes between successive grids by {text}"
            + (f" (|change| ~ nodes^-{rate:.2f})" if math.isfinite(rate) else "")
            + ("" if monotone else ", not monotone")
            + "."
        )
    failed = [r for r in tight_rows if r["tight_status"] != "converged"]
    for r in failed:
        report.add(f"- tight stop, {r['nodes']} nodes: {r['tight_status']}: {r['tight_message']}")

    if kept is not None:
        report.add()
        json_path = args.out / f"seed_{FIGURE_RUN[1]}_{FIGURE_RUN[0]}.json"
        args.out.mkdir(parents=True, exist_ok=True)
        kept.to_json(json_path, indent=None)
        report.add(
            f"result file of the {FIGURE_RUN[0]}-node {FIGURE_RUN[1]} run: {relative(json_path)}"
        )
        report.add(figures(kept, args.out))
    elif args.quick:
        report.add()
        report.add("figures: skipped in --quick")
    report.add()
    report.add(f"total run time {time.perf_counter() - clock:.1f} s ({solves} solves)")
    report.finish(command("seed_paper.py", argv))
    return rows


if __name__ == "__main__":
    main()
