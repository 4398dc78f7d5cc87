"""Sweeps: families of maximum-payload questions, solved in parallel, as tables.

``sweep_duration(task, durations)``
    payload against motion time (:mod:`~loadcap.sweeps.duration`); read the other way,
    ``shortest_duration(task, payload_kg)`` gives the shortest time for a payload.
``sweep_com_offset(task, axis, offsets)``
    a load chart: payload against the payload's centre-of-mass offset
    (:mod:`~loadcap.sweeps.com_offset`).
``sweep_goals(task, goals)``
    a workspace map over goal configurations or Cartesian goals reached by inverse
    kinematics (:mod:`~loadcap.sweeps.goals`, :mod:`~loadcap.sweeps.ik`).

Each returns a :class:`SweepTable` (``to_csv``, ``from_csv``, ``plot``).  Where the points
run and how they are collected: :mod:`~loadcap.sweeps.runner` (a process pool by default, any
``concurrent.futures.Executor``, or a ``dask.distributed.Client``); which point warm-starts
which: :mod:`~loadcap.sweeps.plan`; what a worker does: :mod:`~loadcap.sweeps.worker`.
A point that fails keeps its row with its status; a sweep never stops because one did.

>>> import loadcap
>>> from loadcap.sweeps import sweep_duration
>>> task = loadcap.load_task("robots/yang3dof.toml")                  # doctest: +SKIP
>>> table = sweep_duration(task, [0.5, 0.65, 0.8, 1.0], nodes=40)    # doctest: +SKIP
>>> table.to_csv("curve.csv"); table.plot("figures")                 # doctest: +SKIP
"""

from .com_offset import sweep_com_offset
from .duration import ShortestDuration, shortest_duration, sweep_duration
from .goals import sweep_goals
from .ik import IKResult, position_ik, reach
from .progress import Progress
from .runner import SerialExecutor
from .table import SweepTable

__all__ = [
    "IKResult",
    "Progress",
    "SerialExecutor",
    "ShortestDuration",
    "SweepTable",
    "position_ik",
    "reach",
    "shortest_duration",
    "sweep_com_offset",
    "sweep_duration",
    "sweep_goals",
]
