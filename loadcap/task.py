"""Task: a robot, its actuators, a payload shape, two boundary states, a duration, settings.

A task is read from a TOML file (:func:`load_task`) or built in Python (:class:`Task`,
:func:`make_task`).  Every key of the file is checked: an unknown key is an error, so that a
typo is never silently ignored.  Angles carry their unit in the key name.

Task file
---------
.. code-block:: toml

    name = "yang3dof"                  # optional, default: the file's stem
    description = "..."                # optional, free text

    [robot]
    urdf = "yang3dof.urdf"             # relative to this file; or: name = "ur5"
    payload_frame = "tool"
    locked_joints = { }                # joint name -> value (rad or m)
    # lower_rad = [...], upper_rad = [...]: replace the URDF's joint ranges (rad, m if
    # prismatic; both or neither; written by the quick form's --lower-*/--upper-*)

    [payload]                          # optional; default: a point mass at the frame
    com_offset_m = [0.0, 0.0, 0.0]
    unit_inertia_m2 = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]   # or: box_m = [a, b, c]

    [actuators]
    model = "linear"                   # or "box" (default: the URDF's limits)
    stall_torque = [500, 1000, 400]    # N m
    no_load_speed = [3, 3, 4]          # rad/s
    # drive train (loadcap.limits.drive_train), each optional, one value per joint:
    # viscous_friction = [..]  N m s/rad (or "urdf": <dynamics damping>)
    # coulomb_friction = [..]  N m (or "urdf": <dynamics friction>)
    # armature = [..]          kg m^2; or gear_ratio = [..] with rotor_inertia = [..] kg m^2
    # max_torque_rate = [..]   N m/s;  max_power = [..] W
    # rms_torque = [..]        N m, with rms_dwell_s = 0.5 (s at rest between repetitions)

    [motion]
    start_deg = [0, 30, 30]            # or start_rad
    goal_deg = [0, 0, 0]               # or goal_rad
    # start_velocity_deg_s / start_velocity_rad_s, goal_velocity_...: default rest
    duration_s = 0.65

    [solver]                           # any field of loadcap.settings.SolverSettings
    nodes = 100

Prismatic joints take metres in ``*_rad`` vectors and metres in ``*_deg`` vectors alike
(only revolute and continuous coordinates are converted from degrees).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .actuators import ActuatorModel, BoxActuators, actuators_from_dict
from .errors import InputError
from .payload import Payload
from .robot import Robot, load_robot
from .settings import SolverSettings
from .trajectory import Trajectory, quintic

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: longest motion accepted, s (a DLCC question is about one point-to-point move)
MAX_DURATION_S = 3600.0

_TOP_KEYS = {"name", "description", "robot", "payload", "actuators", "motion", "solver"}
_ROBOT_KEYS = {"urdf", "name", "payload_frame", "locked_joints", "lower_rad", "upper_rad"}
_PAYLOAD_KEYS = {"com_offset_m", "unit_inertia_m2", "box_m"}
_MOTION_KEYS = {
    "start_deg",
    "start_rad",
    "goal_deg",
    "goal_rad",
    "start_velocity_deg_s",
    "start_velocity_rad_s",
    "goal_velocity_deg_s",
    "goal_velocity_rad_s",
    "duration_s",
}


@dataclass
class Task:
    """A maximum-payload question.

    Attributes
    ----------
    robot : Robot
        With an actuator armature (a :class:`~loadcap.limits.DriveTrain`), a copy of the
        robot given whose Pinocchio model carries it (``model.armature``).
    actuators : ActuatorModel
    start, goal : (n,) arrays
        Joint coordinates (rad, m) at the start and the goal.
    duration : float, s
        Motion time ``t_f - t_i``.
    start_velocity, goal_velocity : (n,) arrays, rad/s (m/s)
        Default: rest.
    payload : Payload
        Shape of the payload (default: a point mass at the payload frame).
    settings : SolverSettings
        With trajectory-wide limit families (torque rate, power, RMS) in the actuators, the
        interior-point and second-order phases are turned off (they know the point rows
        only); the LPs, the closed-form payload and the verification know the families.
    name : str
    description : str
    source : dict
        A plain description from which the task can be rebuilt (what ``to_dict`` returns),
        with the robot given by its URDF path or example-robot-data name.
    """

    robot: Robot
    actuators: ActuatorModel
    start: np.ndarray
    goal: np.ndarray
    duration: float
    start_velocity: np.ndarray | None = None
    goal_velocity: np.ndarray | None = None
    payload: Payload = field(default_factory=Payload)
    settings: SolverSettings = field(default_factory=SolverSettings)
    name: str = "task"
    description: str = ""

    def __post_init__(self) -> None:
        n = self.robot.nv
        if self.actuators.n != n:
            raise InputError(f"actuators describe {self.actuators.n} joints, the robot has {n}")
        armature = getattr(self.actuators, "armature", None)
        if armature is not None and np.any(armature > 0):
            if not np.array_equal(armature, self.robot.model.armature):
                self.robot = _with_armature(self.robot, armature)
        if getattr(self.actuators, "trajectory_limits", None) and (
            self.settings.interior_point or self.settings.second_order
        ):
            # the interior-point and second-order phases know the actuator rows only
            self.settings = self.settings.replace(interior_point=False, second_order=False)
        self.start = _vector(self.start, n, "start", self.robot)
        self.goal = _vector(self.goal, n, "goal", self.robot)
        zero = np.zeros(n)
        self.start_velocity = (
            zero
            if self.start_velocity is None
            else _vector(self.start_velocity, n, "start velocity", self.robot)
        )
        self.goal_velocity = (
            zero.copy()
            if self.goal_velocity is None
            else _vector(self.goal_velocity, n, "goal velocity", self.robot)
        )
        self.duration = _duration(self.duration)
        self.robot.check_within_range(self.start, "start")
        self.robot.check_within_range(self.goal, "goal")
        for what, vel in (
            ("start velocity", self.start_velocity),
            ("goal velocity", self.goal_velocity),
        ):
            use = self.actuators.usage(np.zeros(n), vel)
            if np.any(use > 1 + 1e-12):
                i = int(np.argmax(use))
                raise InputError(
                    f"{what} of joint {self.robot.joint_names[i]!r} ({vel[i]:.4g}) exceeds the "
                    "actuators' speed limit"
                )
        self._check_rms_at_rest()

    def _check_rms_at_rest(self) -> None:
        """An RMS rating with a dwell at rest must allow holding still at the two ends."""
        from .limits.rms import RMSTorque

        families = getattr(self.actuators, "trajectory_limits", None) or []
        rms = [f for f in families if isinstance(f, RMSTorque) and f.dwell_s > 0]
        if not rms or np.any(self.start_velocity) or np.any(self.goal_velocity):
            return
        from .dynamics.pinocchio_ import PinocchioDynamics

        zero = np.zeros((2, self.n))
        tau_r, w = PinocchioDynamics(self.robot, self.payload).split(
            np.stack([self.start, self.goal]), zero, zero
        )
        holds = ((tau_r[0], w[0]), (tau_r[1], w[1]))
        for fam in rms:
            fam.check_at_rest(holds, self.duration, self.actuators.coulomb, self.robot.joint_names)

    @property
    def n(self) -> int:
        return self.robot.nv

    def quintic(self) -> Trajectory:
        """The default starting guess: the smooth quintic from start to goal on the task's
        nodes and scheme (see :func:`loadcap.trajectory.quintic`)."""
        s = self.settings
        return quintic(
            self.start,
            self.goal,
            self.duration,
            s.nodes,
            s.scheme,
            self.start_velocity,
            self.goal_velocity,
        )

    def with_settings(self, **overrides) -> Task:
        """A copy whose settings have some fields replaced."""
        return Task(
            robot=self.robot,
            actuators=self.actuators,
            start=self.start,
            goal=self.goal,
            duration=overrides.pop("duration", self.duration),
            start_velocity=self.start_velocity,
            goal_velocity=self.goal_velocity,
            payload=self.payload,
            settings=self.settings.replace(**overrides),
            name=self.name,
            description=self.description,
        )

    def to_dict(self) -> dict:
        """Plain description (SI units, radians) that :func:`task_from_dict` rebuilds."""
        robot: dict = {"payload_frame": self.robot.payload_frame}
        if self.robot.urdf_path and Path(self.robot.source).suffix.lower() == ".urdf":
            robot["urdf"] = str(self.robot.urdf_path)
        else:
            robot["name"] = self.robot.source
        if self.robot.locked_joints:
            robot["locked_joints"] = dict(self.robot.locked_joints)
        if self.robot.ranges_given:  # replaced ranges (None: unbounded)
            for key, values in (
                ("lower_rad", self.robot.limits.lower),
                ("upper_rad", self.robot.limits.upper),
            ):
                robot[key] = [float(x) if math.isfinite(x) else None for x in values]
        return {
            "name": self.name,
            "description": self.description,
            "robot": robot,
            "payload": self.payload.to_dict(),
            "actuators": self.actuators.to_dict(),
            "motion": {
                "start_rad": self.start.tolist(),
                "goal_rad": self.goal.tolist(),
                "start_velocity_rad_s": self.start_velocity.tolist(),
                "goal_velocity_rad_s": self.goal_velocity.tolist(),
                "duration_s": self.duration,
            },
            "solver": self.settings.to_dict(),
        }


def _with_armature(robot: Robot, armature: np.ndarray) -> Robot:
    """A copy of ``robot`` whose Pinocchio model carries ``armature`` (kg m^2 per joint);
    the robot given is left as it was."""
    import dataclasses

    import pinocchio as pin

    model = pin.Model(robot.model)
    model.armature[:] = armature
    return dataclasses.replace(robot, model=model)


def _vector(values, n: int, what: str, robot: Robot) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {values!r} is not a vector of numbers") from None
    if arr.size != n:
        raise InputError(
            f"{what}: expected {n} values, one per joint "
            f"({', '.join(robot.joint_names)}), got {arr.size}"
        )
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what}: values must be finite, got {arr.tolist()}")
    return arr


def _duration(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise InputError(f"duration_s must be a number of seconds, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"duration_s must be a positive finite number of seconds, got {value!r}")
    if value > MAX_DURATION_S:
        raise InputError(
            f"duration_s {value:g} s is absurd for one motion (at most {MAX_DURATION_S:g} s)"
        )
    return value


def _check_keys(table, allowed: set[str], where: str) -> dict:
    if not isinstance(table, Mapping):
        raise InputError(f"{where} must be a table, got {table!r}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(
            f"{where}: unknown key(s) {', '.join(repr(k) for k in unknown)}; allowed: "
            f"{', '.join(sorted(allowed))}"
        )
    return dict(table)


def _angles(motion: dict, base: str, robot: Robot, per_second: bool = False) -> np.ndarray | None:
    suffix = "_s" if per_second else ""
    deg_key, rad_key = f"{base}_deg{suffix}", f"{base}_rad{suffix}"
    if deg_key in motion and rad_key in motion:
        raise InputError(f"[motion] gives both {deg_key!r} and {rad_key!r}; keep one")
    if rad_key in motion:
        return _vector(motion[rad_key], robot.nv, f"[motion] {rad_key}", robot)
    if deg_key in motion:
        values = _vector(motion[deg_key], robot.nv, f"[motion] {deg_key}", robot)
        rotary = np.array([k != "prismatic" for k in robot.joint_kinds])
        return np.where(rotary, np.radians(values), values)
    return None


def _payload_from_table(table: dict) -> Payload:
    table = _check_keys(table, _PAYLOAD_KEYS, "[payload]")
    if "box_m" in table and "unit_inertia_m2" in table:
        raise InputError("[payload] gives both 'box_m' and 'unit_inertia_m2'; keep one")
    com = table.get("com_offset_m", (0.0, 0.0, 0.0))
    if "box_m" in table:
        box = table["box_m"]
        if not isinstance(box, Sequence) or len(box) != 3:
            raise InputError(f"[payload] box_m must be three edge lengths in m, got {box!r}")
        return Payload.box(box, com)
    return Payload(
        com_offset=np.asarray(com, dtype=float) if _is_numbers(com) else _bad("com_offset_m", com),
        unit_inertia=np.asarray(table.get("unit_inertia_m2", np.zeros((3, 3))), dtype=float),
    )


def _is_numbers(x) -> bool:
    try:
        np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _bad(key, value):
    raise InputError(f"[payload] {key} must be numbers, got {value!r}")


def task_from_dict(data: Mapping, base_dir: str | os.PathLike = ".", name: str = "task") -> Task:
    """Build a :class:`Task` from a task file's tables (see the module docstring)."""
    data = _check_keys(data, _TOP_KEYS, "task file")
    for key in ("robot", "motion"):
        if key not in data:
            raise InputError(f"task file: missing table [{key}]")
    robot_t = _check_keys(data["robot"], _ROBOT_KEYS, "[robot]")
    if ("urdf" in robot_t) == ("name" in robot_t):
        raise InputError(
            "[robot] needs exactly one of 'urdf' (a file) or 'name' (example-robot-data)"
        )
    if "urdf" in robot_t:
        source = Path(robot_t["urdf"])
        if not source.is_absolute():
            source = Path(base_dir) / source
        if not source.is_file():
            raise InputError(f"[robot] urdf: file {str(source)!r} does not exist")
        source = str(source)
    else:
        source = str(robot_t["name"])
    locked = robot_t.get("locked_joints")
    if locked is not None and not isinstance(locked, (Mapping, list)):
        raise InputError("[robot] locked_joints must be a table name = value (or a list of names)")
    ranges = None
    if "lower_rad" in robot_t or "upper_rad" in robot_t:  # replaced ranges (rad or m)
        if not ("lower_rad" in robot_t and "upper_rad" in robot_t):
            raise InputError("[robot] lower_rad and upper_rad go together (rad, m if prismatic)")
        ranges = []
        for key, unbounded in (("lower_rad", -math.inf), ("upper_rad", math.inf)):
            values = robot_t[key]  # None (JSON's null) for an unbounded end
            ranges.append(
                [unbounded if x is None else x for x in values]
                if isinstance(values, list)
                else values
            )
    robot = load_robot(source, robot_t.get("payload_frame"), locked, position_limits=ranges)

    payload = _payload_from_table(data.get("payload", {}))
    act_t = data.get("actuators")
    if act_t is None:
        actuators: ActuatorModel = BoxActuators.from_robot(robot)
    else:
        if not isinstance(act_t, Mapping):
            raise InputError("[actuators] must be a table")
        actuators = actuators_from_dict(act_t, robot)

    motion = _check_keys(data["motion"], _MOTION_KEYS, "[motion]")
    start = _angles(motion, "start", robot)
    goal = _angles(motion, "goal", robot)
    if start is None or goal is None:
        raise InputError(
            "[motion] needs start_deg or start_rad, and goal_deg or goal_rad (angles need a unit)"
        )
    if "duration_s" not in motion:
        raise InputError("[motion] needs duration_s (seconds)")
    settings_t = data.get("solver", {})
    if not isinstance(settings_t, Mapping):
        raise InputError("[solver] must be a table")
    settings = SolverSettings.from_dict(dict(settings_t))
    return Task(
        robot=robot,
        actuators=actuators,
        start=start,
        goal=goal,
        duration=motion["duration_s"],
        start_velocity=_angles(motion, "start_velocity", robot, per_second=True),
        goal_velocity=_angles(motion, "goal_velocity", robot, per_second=True),
        payload=payload,
        settings=settings,
        name=str(data.get("name", name)),
        description=str(data.get("description", "")),
    )


def load_task(path: str | os.PathLike) -> Task:
    """Read a task file (TOML); relative URDF paths are relative to the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"task file {str(path)!r} does not exist")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not a valid TOML file ({exc})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text (TOML) file") from None
    try:
        return task_from_dict(data, base_dir=path.parent, name=path.stem)
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None


def make_task(
    robot: Robot | str,
    start: Sequence[float],
    goal: Sequence[float],
    duration: float,
    actuators: ActuatorModel | None = None,
    payload: Payload | None = None,
    payload_frame: str | None = None,
    **settings,
) -> Task:
    """A task from Python values (angles in rad); actuators default to the URDF's box limits."""
    if not isinstance(robot, Robot):
        robot = load_robot(robot, payload_frame)
    return Task(
        robot=robot,
        actuators=actuators if actuators is not None else BoxActuators.from_robot(robot),
        start=start,
        goal=goal,
        duration=duration,
        payload=payload if payload is not None else Payload(),
        settings=SolverSettings().replace(**settings),
    )
