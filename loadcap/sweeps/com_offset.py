"""Payload chart against the payload's centre-of-mass offset (an arm vendor's load chart).

The payload is a rigid body: its mass sits at ``offset * u`` in the payload frame (m), ``u``
the unit vector of the axis, and it keeps the task's rotational inertia per kg (the shape of
``[payload] box_m`` or ``unit_inertia_m2``).  Vendors chart the allowed payload against the
distance of the centre of gravity from the flange along the tool axis (``z`` of the tool
frame, usually) and across it (``x`` or ``y``); give several axes for both curves on one
chart.  Along an axis, neighbouring offsets warm-start each other; different axes do not.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..task import Task
from .duration import _split
from .plan import Axis, Point
from .runner import SweepSpec, as_values, run_sweep
from .table import SweepTable

_NAMED = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
}


def axis_vector(axis) -> tuple[str, np.ndarray]:
    """``"z"``, ``"-x"`` or a 3-vector -> (its name, its unit vector)."""
    if isinstance(axis, str):
        name = axis.strip().lower()
        sign = -1.0 if name.startswith("-") else 1.0
        base = name.lstrip("+-")
        if base not in _NAMED:
            raise InputError(f"axis must be x, y or z (or -x, ...) or a 3-vector, got {axis!r}")
        return name, sign * np.array(_NAMED[base])
    try:
        vec = np.asarray(axis, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        vec = np.array([])
    norm = float(np.linalg.norm(vec)) if vec.size == 3 and np.all(np.isfinite(vec)) else 0.0
    if norm == 0.0:
        raise InputError(f"axis must be x, y or z or a nonzero 3-vector, got {axis!r}")
    unit = vec / norm
    return ",".join(f"{x:.6g}" for x in unit), unit


def com_offset_spec(task: Task, axes, offsets: Sequence[float]) -> SweepSpec:
    axis_list = [axes] if isinstance(axes, str) or _is_vector(axes) else list(axes)
    if not axis_list:
        raise InputError("give at least one axis")
    named = [axis_vector(a) for a in axis_list]
    names = [n for n, _ in named]
    if len(set(names)) != len(names):
        raise InputError(f"an axis is given twice: {', '.join(names)}")
    values = np.unique(as_values(offsets, "offsets"))
    points = []
    for i, (name, unit) in enumerate(named):
        for j, offset in enumerate(values):
            com = offset * unit
            points.append(
                Point(
                    len(points),
                    (i, j),
                    {
                        "axis": name,
                        "offset_m": float(offset),
                        "com_x_m": float(com[0]),
                        "com_y_m": float(com[1]),
                        "com_z_m": float(com[2]),
                    },
                    {"com_offset": [float(x) for x in com]},
                )
            )
    axes_ = [Axis(len(named), chained=False), Axis(values.size)]
    return SweepSpec(
        "com_offset", task, ["axis", "offset_m"], ["com_x_m", "com_y_m", "com_z_m"], points, axes_
    )


def _is_vector(x) -> bool:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    return arr.ndim == 1 and arr.size == 3


def sweep_com_offset(
    task: Task,
    axis,
    offsets: Sequence[float],
    executor=None,
    **options,
) -> SweepTable:
    """The largest payload of ``task`` for each centre-of-mass offset along ``axis``.

    Parameters
    ----------
    task : Task
    axis : "x", "y", "z", "-x", ..., a 3-vector, or a sequence of those
        Direction(s) in the payload frame.
    offsets : sequence of float, m
        Distances of the payload's centre of mass from the payload frame's origin.
    executor, **options
        As for :func:`~loadcap.sweeps.duration.sweep_duration`.

    Returns
    -------
    SweepTable
        Columns ``axis``, ``offset_m``, ..., ``com_x_m``, ``com_y_m``, ``com_z_m``.
    """
    task, run = _split(task, options)
    return run_sweep(com_offset_spec(task, axis, offsets), executor, **run)
