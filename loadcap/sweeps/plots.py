"""Figures of a sweep table; matplotlib is imported when a figure is drawn, not before.

``payload_duration``
    Payload against motion time: the curve through the converged points; points with
    another status drawn with their own marker (and named in the legend), at their payload.
``payload_com_offset``
    The load chart: payload against the centre-of-mass offset, one curve per axis.
``payload_goals``
    Workspace map.  On a 2-D grid a heat map of the payload (converged points in colour;
    others grey with a letter for their status: ``u`` unreachable, ``e`` error,
    ``i`` infeasible, ``n`` another non-converged status, its payload still in colour when
    it has one); a 3-D grid gives one map per value of its last axis
    (``payload_goals_<axis>=<value>``).  One axis: a curve; a list of goals: payload
    against the point number.

The figures use matplotlib's object interface (``Figure``), no global state.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._figures import figure_class, save_figure

_MARKERS = {
    "converged": "o",
    "unverified": "s",
    "max_iterations": "^",
    "time_limit": "v",
    "stalled": "D",
    "lp_failure": "P",
    "infeasible": "X",
    "unreachable": "x",
    "error": "*",
}
_LETTERS = {"unreachable": "u", "error": "e", "infeasible": "i"}
_LABELS = {
    "duration_s": "motion time (s)",
    "offset_m": "centre-of-mass offset (m)",
    "x_m": "x (m)",
    "y_m": "y (m)",
    "z_m": "z (m)",
}


def _label(column: str) -> str:
    if column in _LABELS:
        return _LABELS[column]
    if column.startswith("goal_") and column.endswith("_rad"):
        return f"goal of {column[5:-4]} (rad)"
    return column


def _curve(ax, rows: list[dict], x: str, label: str | None = None, color=None) -> None:
    rows = sorted(rows, key=lambda r: r[x])
    good = [r for r in rows if r["status"] == "converged"]
    line = ax.plot(
        [r[x] for r in good],
        [r["payload_kg"] for r in good],
        "-o",
        color=color,
        ms=4,
        label=label or "converged",
    )[0]
    color = line.get_color()
    by_status: dict[str, list[dict]] = {}
    for r in rows:
        if r["status"] != "converged":
            by_status.setdefault(r["status"], []).append(r)
    for status, group in sorted(by_status.items()):
        ax.plot(
            [r[x] for r in group],
            [r["payload_kg"] for r in group],
            linestyle="none",
            marker=_MARKERS.get(status, "."),
            mfc="none",
            mec=color,
            ms=7,
            label=f"{status}" if label is None else f"{label}: {status}",
        )


def _title(table, text: str) -> str:
    return f"{table.task_name}: {text}" if table.task_name else text


def _plot_duration(table, Figure, out_dir, formats) -> list[Path]:
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot()
    _curve(ax, table.rows, "duration_s")
    ax.set_xlabel(_label("duration_s"))
    ax.set_ylabel("largest payload (kg)")
    ax.set_title(_title(table, "payload against motion time"))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir, "payload_duration", formats)


def _plot_com(table, Figure, out_dir, formats) -> list[Path]:
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot()
    axes = list(dict.fromkeys(r["axis"] for r in table.rows))
    for axis in axes:
        _curve(ax, [r for r in table.rows if r["axis"] == axis], "offset_m", label=f"axis {axis}")
    ax.set_xlabel(_label("offset_m") + " from the payload frame")
    ax.set_ylabel("largest payload (kg)")
    ax.set_title(_title(table, "payload against centre-of-mass offset"))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir, "payload_com_offset", formats)


def _grid_values(rows, columns) -> list[np.ndarray] | None:
    values = [np.unique([r[c] for r in rows]) for c in columns]
    if math.prod(v.size for v in values) != len(rows):
        return None
    return values


def _heat_map(table, rows, xs, ys, cx, cy, Figure, title):
    grid = np.full((ys.size, xs.size), np.nan)
    status = np.full((ys.size, xs.size), "", dtype=object)
    for r in rows:
        i, j = int(np.searchsorted(ys, r[cy])), int(np.searchsorted(xs, r[cx]))
        solved = r["status"] not in ("unreachable", "error", "infeasible")
        grid[i, j] = r["payload_kg"] if solved else np.nan
        status[i, j] = r["status"]
    fig = Figure(figsize=(6.4, 5.0))
    ax = fig.add_subplot()

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

    ex, ey = edges(xs), edges(ys)
    ax.set_facecolor("0.85")  # cells without a payload show the background
    mesh = ax.pcolormesh(ex, ey, np.ma.masked_invalid(grid), cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=ax, label="largest payload (kg)")
    for i in range(ys.size):
        for j in range(xs.size):
            s = status[i, j]
            if s and s != "converged":
                ax.text(xs[j], ys[i], _LETTERS.get(s, "n"), ha="center", va="center", fontsize=8)
    ax.set_xlabel(_label(cx))
    ax.set_ylabel(_label(cy))
    ax.set_title(title, fontsize=10)
    return fig


def _plot_goals(table, Figure, out_dir, formats) -> list[Path]:
    params = table.parameters
    rows = table.rows
    values = _grid_values(rows, params) if len(params) <= 3 else None
    subtitle = "payload over the goals (u unreachable, e error, i infeasible, n not converged)"
    if values is not None and len(params) == 1:
        fig = Figure(figsize=(6.4, 4.2))
        ax = fig.add_subplot()
        _curve(ax, rows, params[0])
        ax.set_xlabel(_label(params[0]))
        ax.set_ylabel("largest payload (kg)")
        ax.set_title(_title(table, "payload against the goal"))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        return save_figure(fig, out_dir, "payload_goals", formats)
    if values is not None and len(params) == 2:
        fig = _heat_map(
            table,
            rows,
            values[0],
            values[1],
            params[0],
            params[1],
            Figure,
            _title(table, subtitle),
        )
        return save_figure(fig, out_dir, "payload_goals", formats)
    if values is not None and len(params) == 3:
        paths = []
        for v in values[2]:
            part = [r for r in rows if r[params[2]] == v]
            fig = _heat_map(
                table,
                part,
                values[0],
                values[1],
                params[0],
                params[1],
                Figure,
                _title(table, f"{subtitle}\nat {params[2]} = {v:g}"),
            )
            paths += save_figure(fig, out_dir, f"payload_goals_{params[2]}={v:g}", formats)
        return paths
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot()
    _curve(ax, rows, "point")
    ax.set_xlabel("goal (point number)")
    ax.set_ylabel("largest payload (kg)")
    ax.set_title(_title(table, "payload for each goal"))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir, "payload_goals", formats)


def plot_table(table, out_dir: str | os.PathLike, formats: Sequence[str] = ("png",)) -> list[Path]:
    """Write the table's figure(s) into ``out_dir`` (created); the paths written."""
    Figure = figure_class()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not table.rows:
        return []
    if table.kind == "duration":
        return _plot_duration(table, Figure, out, formats)
    if table.kind == "com_offset":
        return _plot_com(table, Figure, out, formats)
    return _plot_goals(table, Figure, out, formats)
