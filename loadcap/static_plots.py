"""Figures of static payloads (:class:`~loadcap.static.StaticPayloads`); matplotlib is imported
when a figure is drawn, not before.

``static_map``
    A Cartesian grid: the static payload in colour over the reachable targets; unreachable
    targets grey ``x``, poses that cannot hold even zero payload red ``x``, unbounded ones
    ``+``.  Two axes give one map; three axes one panel (a slice) per value of the last
    axis (at most :data:`MAX_SLICES`, evenly spread); one axis a curve.  The letter in a
    cell names the limiting joint (its number, 1 = nearest the base).
``static_poses``
    A list of poses: the payload of each, a bar coloured by its limiting joint.

The figures use matplotlib's object interface (``Figure``), no global state.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._figures import figure_class, save_figure

#: most slices drawn of a three-axis grid
MAX_SLICES = 9


def _finite_range(result) -> tuple[float, float]:
    kg = result.payload_kg[np.array([s == "held" for s in result.status])]
    if kg.size == 0:
        return 0.0, 1.0
    low, high = float(kg.min()), float(kg.max())
    return (low, high) if high > low else (low - 0.5, high + 0.5)


def _panel(ax, result, points: np.ndarray, xa: str, ya: str, norm, cmap, label_joints: bool):
    """One slice: the points ``points`` (indices) on axes ``xa`` (columns), ``ya`` (rows)."""
    grid = result.grid
    xs, ys = np.asarray(grid[xa]), np.asarray(grid[ya])
    image = np.full((ys.size, xs.size), np.nan)
    cols = {float(v): k for k, v in enumerate(xs)}
    rows = {float(v): k for k, v in enumerate(ys)}
    kx, ky = "xyz".index(xa), "xyz".index(ya)
    marks = {"unreachable": ([], [], "grey"), "cannot_hold_itself": ([], [], "red")}
    unbounded: tuple[list, list] = ([], [])
    for p in points:
        x, y = float(result.target_m[p, kx]), float(result.target_m[p, ky])
        status = result.status[p]
        if status == "held":
            image[rows[y], cols[x]] = result.payload_kg[p]
            if label_joints:
                j = result.joint_names.index(result.joint[p]) + 1
                dark = float(norm(result.payload_kg[p])) < 0.45  # viridis is dark below
                colour = "w" if dark else "k"
                ax.text(x, y, str(j), ha="center", va="center", fontsize=6, color=colour)
        elif status in marks:
            marks[status][0].append(x)
            marks[status][1].append(y)
        elif status == "unbounded":
            unbounded[0].append(x)
            unbounded[1].append(y)

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.05, v[0] + 0.05])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

    mesh = ax.pcolormesh(edges(xs), edges(ys), np.ma.masked_invalid(image), cmap=cmap, norm=norm)
    for status, (mx, my, colour) in marks.items():
        if mx:
            label = "unreachable" if status == "unreachable" else "cannot hold itself"
            ax.scatter(mx, my, marker="x", s=18, color=colour, label=label)
    if unbounded[0]:
        ax.scatter(*unbounded, marker="+", s=30, color="k", label="unbounded")
    ax.set_xlabel(f"{xa} (m)")
    ax.set_ylabel(f"{ya} (m)")
    ax.set_aspect("equal", adjustable="box")
    return mesh


def _map(result, Figure):
    axes = [a for a, values in result.grid.items() if len(values) > 1]  # a single value: fixed
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize

    low, high = _finite_range(result)
    # a pose near the base's axis holds many times the rest: a log scale keeps the others apart
    wide = low > 0 and high / low > 5
    norm = LogNorm(low, high) if wide else Normalize(low, high)
    cmap = colormaps["viridis"]
    if len(axes) == 1:
        fig = Figure(figsize=(6.4, 4.0))
        ax = fig.add_subplot()
        k = "xyz".index(axes[0])
        held = np.array([s == "held" for s in result.status])
        ax.plot(result.target_m[held, k], result.payload_kg[held], "o-", label="static payload")
        other = ~held
        if other.any():
            ax.plot(
                result.target_m[other, k],
                np.zeros(other.sum()),
                "x",
                color="grey",
                label="not held (unreachable, ...)",
            )
        ax.set_xlabel(f"{axes[0]} (m)")
        ax.set_ylabel("static payload (kg)")
        ax.legend(fontsize=8)
        ax.set_title(f"{result.robot}: static payload at {result.frame!r}", fontsize=10)
        return fig
    xa, ya = axes[0], axes[1]
    count = len(result)
    if len(axes) == 2:
        slices = [(None, np.arange(count))]
    else:
        za = axes[2]
        values = np.asarray(result.grid[za])
        pick = np.unique(np.linspace(0, values.size - 1, min(MAX_SLICES, values.size)).round())
        kz = "xyz".index(za)
        slices = [
            (values[int(i)], np.flatnonzero(result.target_m[:, kz] == values[int(i)])) for i in pick
        ]
    cols = min(3, len(slices))
    rows = math.ceil(len(slices) / cols)
    fig = Figure(figsize=(4.2 * cols + 1.2, 3.8 * rows), layout="constrained")
    label_joints = len(result.grid[xa]) * len(result.grid[ya]) <= 400
    mesh = None
    for k, (value, points) in enumerate(slices):
        ax = fig.add_subplot(rows, cols, k + 1)
        mesh = _panel(ax, result, points, xa, ya, norm, cmap, label_joints)
        if value is not None:
            ax.set_title(f"{axes[2]} = {round(float(value), 9) + 0.0:.3g} m", fontsize=9)
        if k == 0:
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                ax.legend(fontsize=7, loc="upper right")
    fig.colorbar(mesh, ax=fig.axes, label="static payload (kg)", shrink=0.9)
    title = f"{result.robot}: static payload at {result.frame!r}"
    if label_joints:
        numbers = ", ".join(f"{i + 1} {j}" for i, j in enumerate(result.joint_names))
        title += "\nnumber in a cell: the limiting joint (" + numbers + ")"
    fig.suptitle(title, fontsize=9)
    return fig


def _poses(result, Figure):
    from matplotlib import colormaps

    fig = Figure(figsize=(max(5.0, 0.35 * len(result) + 2), 4.0))
    ax = fig.add_subplot()
    colours = colormaps["tab10"]
    seen = set()
    for p in range(len(result)):
        kg = result.payload_kg[p]
        status = result.status[p]
        if status == "held":
            j = result.joint_names.index(result.joint[p])
            label = None if j in seen else result.joint[p]
            seen.add(j)
            ax.bar(p, kg, color=colours(j % 10), label=label)
        else:
            ax.text(
                p,
                0,
                {"unbounded": "inf", "cannot_hold_itself": "0!"}.get(status, "-"),
                ha="center",
                va="bottom",
                fontsize=8,
            )
    ax.set_xlabel("pose")
    ax.set_ylabel("static payload (kg)")
    if seen:
        ax.legend(title="limiting joint", fontsize=7)
    ax.set_title(f"{result.robot}: static payload at {result.frame!r}", fontsize=10)
    return fig


def plot_static(
    result, out_dir: str | os.PathLike, formats: Sequence[str] = ("png",)
) -> list[Path]:
    """Write the figure of ``result`` into ``out_dir``; the paths written.

    ``static_map.<fmt>`` for a Cartesian grid, ``static_poses.<fmt>`` for a list of poses.
    """
    Figure = figure_class()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if any(len(values) > 1 for values in result.grid.values()):
        return save_figure(_map(result, Figure), out, "static_map", formats)
    return save_figure(_poses(result, Figure), out, "static_poses", formats)
