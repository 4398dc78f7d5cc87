"""loadcap: dynamic load carrying capacity of robot arms.

The largest payload a serial arm can carry from a start to a goal state in a given time,
the trajectory and torques that do it, verified against the full nonlinear dynamics.

>>> import loadcap
>>> task = loadcap.load_task("robots/yang3dof.toml")      # doctest: +SKIP
>>> result = loadcap.solve(task)                           # doctest: +SKIP
>>> result.status, round(result.payload_kg, 1)             # doctest: +SKIP
('converged', 86.4)
"""

from ._version import __version__
from .actuators import ActuatorModel, BoxActuators, LinearTorqueSpeed, actuators_from_dict
from .capacity import CarriedPayload, payload_along
from .errors import FrameNotFound, InputError, LimitError, LoadcapError, ModelError, SolverError
from .feasibility import boundary_state_problems, is_feasible, shortest_feasible_duration
from .payload import Payload
from .result import PayloadResult
from .robot import JointLimits, Robot, load_robot
from .settings import SolverSettings
from .solve import solve
from .sweeps import SweepTable, shortest_duration, sweep_com_offset, sweep_duration, sweep_goals
from .task import Task, load_task, make_task, task_from_dict
from .trajectory import Trajectory, quintic

__all__ = [
    "ActuatorModel",
    "BoxActuators",
    "CarriedPayload",
    "FrameNotFound",
    "InputError",
    "JointLimits",
    "LimitError",
    "LinearTorqueSpeed",
    "LoadcapError",
    "ModelError",
    "Payload",
    "PayloadResult",
    "Robot",
    "SolverError",
    "SolverSettings",
    "SweepTable",
    "Task",
    "Trajectory",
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
    "solve",
    "sweep_com_offset",
    "sweep_duration",
    "sweep_goals",
    "task_from_dict",
]
