"""loadcap: dynamic load carrying capacity of robot arms.

The largest payload a serial arm can carry from a start to a goal state in a given time,
the trajectory and torques that do it, verified against the full nonlinear dynamics.

>>> import loadcap
>>> task = loadcap.load_task("robots/yang3dof.toml")      # doctest: +SKIP
>>> result = loadcap.solve(task)                           # doctest: +SKIP
>>> result.status, round(result.payload_kg, 1)             # doctest: +SKIP
('converged', 86.4)

The public names are imported on first use (``loadcap.solve``, ``from loadcap import
Task``), so ``import loadcap`` itself does not load Pinocchio, SciPy or the LP back-ends
(``loadcap --help`` answers in a fraction of a second). The submodules (``loadcap.robot``,
``loadcap.lp``, ...) are reachable as attributes in the same way.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING

from ._version import __version__

if TYPE_CHECKING:  # the names for type checkers and editors; at run time __getattr__
    from .actuators import ActuatorModel, BoxActuators, LinearTorqueSpeed, actuators_from_dict
    from .capacity import CarriedPayload, payload_along
    from .errors import (
        FrameNotFound,
        InputError,
        LimitError,
        LoadcapError,
        ModelError,
        SolverError,
    )
    from .feasibility import boundary_state_problems, is_feasible, shortest_feasible_duration
    from .limits import DriveTrain, PowerLimit, RMSTorque, TorqueRate
    from .payload import Payload
    from .result import PayloadResult
    from .robot import JointLimits, Robot, load_robot
    from .settings import SolverSettings
    from .sizing import JointSizing, UniformSizing, size_joints, size_uniform
    from .solve import solve
    from .static import StaticPayloads, static_map, static_payload
    from .sweeps import (
        SweepTable,
        shortest_duration,
        sweep_com_offset,
        sweep_duration,
        sweep_goals,
    )
    from .task import Task, load_task, make_task, task_from_dict
    from .trajectory import Trajectory, quintic


#: public name -> the submodule (relative to this package) that defines it
_EXPORTS: dict[str, str] = {
    "ActuatorModel": "actuators",
    "BoxActuators": "actuators",
    "LinearTorqueSpeed": "actuators",
    "actuators_from_dict": "actuators",
    "CarriedPayload": "capacity",
    "payload_along": "capacity",
    "FrameNotFound": "errors",
    "InputError": "errors",
    "LimitError": "errors",
    "LoadcapError": "errors",
    "ModelError": "errors",
    "SolverError": "errors",
    "boundary_state_problems": "feasibility",
    "is_feasible": "feasibility",
    "shortest_feasible_duration": "feasibility",
    "DriveTrain": "limits",
    "PowerLimit": "limits",
    "RMSTorque": "limits",
    "TorqueRate": "limits",
    "Payload": "payload",
    "PayloadResult": "result",
    "JointLimits": "robot",
    "Robot": "robot",
    "load_robot": "robot",
    "SolverSettings": "settings",
    "JointSizing": "sizing",
    "UniformSizing": "sizing",
    "size_joints": "sizing",
    "size_uniform": "sizing",
    "solve": "solve",
    "StaticPayloads": "static",
    "static_map": "static",
    "static_payload": "static",
    "SweepTable": "sweeps",
    "shortest_duration": "sweeps",
    "sweep_com_offset": "sweeps",
    "sweep_duration": "sweeps",
    "sweep_goals": "sweeps",
    "Task": "task",
    "load_task": "task",
    "make_task": "task",
    "task_from_dict": "task",
    "Trajectory": "trajectory",
    "quintic": "trajectory",
}

#: submodules reachable as ``loadcap.<name>`` without importing them first (those the
#: eager ``__init__`` of earlier versions loaded)
_SUBMODULES = frozenset(
    {
        "actuators",
        "capacity",
        "dynamics",
        "errors",
        "feasibility",
        "ilp",
        "limits",
        "lp",
        "payload",
        "result",
        "robot",
        "settings",
        "sizing",
        "solve",
        "static",
        "sweeps",
        "task",
        "trajectory",
        "transcription",
        "verify",
    }
)

#: the public names (the keys of _EXPORTS and __version__; a test checks they agree)
__all__ = [
    "ActuatorModel",
    "BoxActuators",
    "CarriedPayload",
    "DriveTrain",
    "FrameNotFound",
    "InputError",
    "JointLimits",
    "JointSizing",
    "LimitError",
    "LinearTorqueSpeed",
    "LoadcapError",
    "ModelError",
    "Payload",
    "PayloadResult",
    "PowerLimit",
    "RMSTorque",
    "Robot",
    "SolverError",
    "SolverSettings",
    "StaticPayloads",
    "SweepTable",
    "Task",
    "TorqueRate",
    "Trajectory",
    "UniformSizing",
    "__version__",
    "actuators_from_dict",
    "boundary_state_problems",
    "is_feasible",
    "load_robot",
    "load_task",
    "make_task",
    "payload_along",
    "quintic",
    "shortest_duration",
    "shortest_feasible_duration",
    "size_joints",
    "size_uniform",
    "solve",
    "static_map",
    "static_payload",
    "sweep_com_offset",
    "sweep_duration",
    "sweep_goals",
    "task_from_dict",
]


def __getattr__(name: str) -> object:
    """Import the public name or submodule ``name`` on first use (PEP 562)."""
    if name in _EXPORTS:
        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        value = getattr(module, name)
        globals()[name] = value  # later look-ups skip this function
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS, *_SUBMODULES})


class _Package(types.ModuleType):
    """This package's module type: a submodule never hides the public name it shares.

    Importing a submodule binds it as an attribute of its package; for ``loadcap.solve``
    that would replace the function :func:`loadcap.solve` by the module ``loadcap.solve``
    once the module is first imported (the eager ``__init__`` of earlier versions bound
    the function after the import, so ``loadcap.solve`` was always the function).
    """

    def __setattr__(self, name: str, value: object) -> None:
        if (
            isinstance(value, types.ModuleType)
            and _EXPORTS.get(name) == name
            and value.__name__ == f"{__name__}.{name}"
        ):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
