"""Workspace map: the payload over a grid of goals, from the task's start.

Goals are given one of three ways:

* a mapping ``{"x": xs, "y": ys}`` of Cartesian coordinates (m, world frame) of the payload
  frame's origin: the grid is their product, an axis not given stays at the task goal's
  position, and each target is reached by inverse kinematics
  (:func:`~loadcap.sweeps.ik.reach`: damped least squares seeded with the task's goal, then
  with the last goal reached, then from a few fixed random configurations); a target the
  arm cannot reach keeps its row with status ``unreachable``;
* a mapping ``{"joint1": values, ...}`` of joint coordinates (rad, m): the product grid,
  the other joints at the task's goal;
* an ``(N, n)`` array of goal configurations (a list; neighbours in the list warm-start).

On a grid, neighbouring goals warm-start each other (the neighbour's trajectory projected
onto the new goal).  Goals are solved from the task's start, at the task's duration.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np

from ..errors import InputError
from ..task import Task
from .duration import _split
from .ik import reach
from .plan import Axis, Point
from .runner import SweepSpec, as_values, run_sweep
from .table import SweepTable

CARTESIAN = ("x", "y", "z")


def goal_column(joint: str) -> str:
    return f"goal_{joint}_rad"


def goals_spec(task: Task, goals, ik_tolerance: float = 1e-5) -> SweepSpec:
    robot = task.robot
    joint_columns = [goal_column(j) for j in robot.joint_names]
    if isinstance(goals, Mapping):
        if not goals:
            raise InputError("goals: give at least one axis of the grid")
        names = [str(k) for k in goals]
        grids = [np.unique(as_values(v, f"goals[{k!r}]")) for k, v in goals.items()]
        if set(names) <= set(CARTESIAN):
            return _cartesian(task, names, grids, joint_columns, ik_tolerance)
        unknown = [n for n in names if n not in robot.joint_names]
        if unknown:
            raise InputError(
                f"goals: {', '.join(map(repr, unknown))} is neither x, y, z (a Cartesian grid) "
                f"nor a joint of {robot.name!r} ({', '.join(robot.joint_names)})"
            )
        return _joint_grid(task, names, grids, joint_columns)
    try:
        array = np.asarray(goals, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            "goals must be a mapping of grid axes (x/y/z or joint names) to values, or an "
            "(N, n) array of goal configurations"
        ) from None
    if array.ndim != 2 or array.shape[1] != robot.nv or array.shape[0] == 0:
        raise InputError(
            f"goals: expected an (N, {robot.nv}) array of configurations, got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise InputError("goals: configurations must be finite")
    points = [
        Point(i, (i,), dict(zip(joint_columns, map(float, g), strict=True)), {"goal": g.tolist()})
        for i, g in enumerate(array)
    ]
    return SweepSpec("goals", task, joint_columns, [], points, [Axis(len(points))])


def _joint_grid(task, names, grids, joint_columns) -> SweepSpec:
    robot = task.robot
    swept = [goal_column(n) for n in names]
    info = [c for c in joint_columns if c not in swept]
    positions = [robot.joint_names.index(n) for n in names]
    points = []
    for grid in itertools.product(*(range(g.size) for g in grids)):
        goal = np.array(task.goal, dtype=float)
        for axis, i in enumerate(grid):
            goal[positions[axis]] = grids[axis][i]
        values = dict(zip(joint_columns, map(float, goal), strict=True))
        points.append(Point(len(points), tuple(grid), values, {"goal": goal.tolist()}))
    axes = [Axis(g.size) for g in grids]
    return SweepSpec("goals", task, swept, info, points, axes)


def _cartesian(task, names, grids, joint_columns, ik_tolerance) -> SweepSpec:
    robot = task.robot
    home = robot.frame_position(task.goal)
    swept = [f"{n}_m" for n in names]
    info = [f"{n}_m" for n in CARTESIAN if n not in names] + joint_columns + ["ik_error_m"]
    points = []
    previous = None  # the last solution: the seed after the task's goal, for one branch
    for grid in itertools.product(*(range(g.size) for g in grids)):
        target = home.copy()
        for axis, i in enumerate(grid):
            target[CARTESIAN.index(names[axis])] = grids[axis][i]
        seeds = [task.goal] if previous is None else [task.goal, previous]
        ik = reach(robot, target, seeds, tolerance=ik_tolerance)
        if ik.reached:
            previous = ik.theta
        values = {f"{n}_m": float(target[k]) for k, n in enumerate(CARTESIAN)}
        values["ik_error_m"] = float(ik.error_m)
        if ik.reached:
            values.update(zip(joint_columns, map(float, ik.theta), strict=True))
            points.append(Point(len(points), tuple(grid), values, {"goal": ik.theta.tolist()}))
        else:
            values.update(dict.fromkeys(joint_columns, float("nan")))
            points.append(
                Point(len(points), tuple(grid), values, preset=("unreachable", ik.message))
            )
    axes = [Axis(g.size) for g in grids]
    return SweepSpec("goals", task, swept, info, points, axes)


def sweep_goals(
    task: Task,
    goals,
    executor=None,
    ik_tolerance: float = 1e-5,
    **options,
) -> SweepTable:
    """The largest payload of ``task`` for each goal of ``goals`` (see the module docstring).

    Parameters
    ----------
    task : Task
    goals : mapping of "x"/"y"/"z" (m) or joint names (rad, m) to values, or (N, n) array
    executor, **options
        As for :func:`~loadcap.sweeps.duration.sweep_duration`.
    ik_tolerance : float, m
        Position error accepted from the inverse kinematics.

    Returns
    -------
    SweepTable
        Parameters ``x_m``/``y_m``/``z_m`` (those swept) or ``goal_<joint>_rad``; info: the
        other Cartesian coordinates, every ``goal_<joint>_rad`` and ``ik_error_m`` (Cartesian),
        or the joints not swept.
    """
    task, run = _split(task, options)
    return run_sweep(goals_spec(task, goals, ik_tolerance), executor, **run)
