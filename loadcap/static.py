"""Static payload: the largest mass an arm holds still at a pose, over many poses at once.

At rest (``v = 0``, ``a = 0``) the joint torques are the holding torques

.. math::

    \\tau(q, m) = g(q) + m\\, w(q), \\qquad w(q) = -J_c(q)^T \\mathbf{g}

(``g(q)`` the arm's own gravity torque, ``J_c`` the ``3 x n`` translational Jacobian of the
payload's centre of mass in world-aligned axes, ``\\mathbf{g}`` the gravity vector, m/s^2),
affine in the payload mass ``m``.  Every actuator row ``c_tau tau <= rhs`` of joint ``i``
becomes ``g_ri + m s_ri <= 1``, so the static payload is a one-dimensional LP in closed
form (:mod:`loadcap.capacity`):

.. math::

    m^*(q) = \\min_{r, i:\\ s_{ri} > 0} \\frac{1 - g_{ri}}{s_{ri}},

and the row that attains the minimum names the *limiting joint*.  This is exact: no
bisection, no cap, and the mass sits where the task puts it (the payload frame, plus the
payload's centre-of-mass offset), not at the origin of the frame's parent joint.  The rows
are those of :func:`loadcap.holding.holding_coefficients` (the held ends of
:func:`loadcap.solve`), so :func:`static_payload` agrees with the "held at rest" values of
a solve's summary.

Poses are given as joint coordinates, or as Cartesian targets of the payload frame's
origin reached by the position inverse kinematics of the sweeps
(:func:`loadcap.sweeps.ik.reach`); a target the arm cannot reach keeps its row with status
``unreachable``.  The payload per pose is one RNEA and one torque regressor (the
round-off rule of :data:`loadcap.holding.ZERO_MOMENT_ARM` included); the minimum is taken
over all poses at once with numpy.

Statuses of a point
-------------------
``held``
    ``payload_kg`` is finite, capped by ``joint`` / ``limit``.
``unbounded``
    No actuator row depends on the payload (its weight passes through every axis).
``cannot_hold_itself``
    Even zero payload exceeds a row; ``joint`` / ``limit`` name the most used one and
    ``use_without_payload`` how far (1 = on the limit).  ``payload_kg`` is 0.
``out_of_range``
    The pose leaves the joint ranges (``payload_kg`` NaN).
``unreachable``
    The inverse kinematics did not reach the target (``payload_kg`` NaN; ``ik_error_m``
    says how close it came).
"""

from __future__ import annotations

import csv
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError

#: largest number of grid points or poses of one call (memory: ~r n floats a point)
MAX_POINTS = 1_000_000
CARTESIAN = ("x", "y", "z")
STATUSES = ("held", "unbounded", "cannot_hold_itself", "out_of_range", "unreachable")
#: row uses per kilogram below this are mass-independent (as in :mod:`loadcap.capacity`)
_TINY = 1e-14


@dataclass
class StaticPayloads:
    """Static payloads of ``P`` poses (see the module docstring).

    Attributes
    ----------
    robot : str
        Robot name.
    frame : str
        Payload frame.
    joint_names : list of str
    poses : (P, n) array
        Joint coordinates (rad, m); NaN for unreachable targets.
    payload_kg : (P,) array
        Static payload (kg): ``inf`` when unbounded, 0 when the arm cannot hold itself,
        NaN when unreachable or out of range.
    status : list of str
        One of :data:`STATUSES` per pose.
    joint : list of str
        Limiting joint ("" when none).
    limit : list of str
        Name of the limiting actuator row (e.g. ``"torque upper"``).
    use_without_payload : (P,) array
        Largest row use holding zero payload (1 = on the limit).
    position_m : (P, 3) array
        World position of the payload frame's origin (m).
    target_m : (P, 3) array or None
        Cartesian targets (grid maps only).
    ik_error_m : (P,) array or None
        Distance left between frame and target (grid maps only), m.
    grid : dict
        Axis name -> values of a Cartesian grid (empty for a list of poses); the points
        are the product of the axes in this order, last axis fastest.
    time_s : dict
        ``ik`` and ``static`` seconds.
    """

    robot: str
    frame: str
    joint_names: list[str]
    poses: np.ndarray
    payload_kg: np.ndarray
    status: list[str]
    joint: list[str]
    limit: list[str]
    use_without_payload: np.ndarray
    position_m: np.ndarray
    target_m: np.ndarray | None = None
    ik_error_m: np.ndarray | None = None
    grid: dict = field(default_factory=dict)
    time_s: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.payload_kg.size)

    @property
    def reached(self) -> np.ndarray:
        """``(P,)`` bool: the pose exists (not unreachable, within the ranges)."""
        return np.array([s not in ("unreachable", "out_of_range") for s in self.status])

    def describe(self, p: int) -> str:
        """One phrase for pose ``p``: ``'23.01 kg (joint 'shoulder_lift_joint' torque lower)'``."""
        status = self.status[p]
        if status == "held":
            return f"{self.payload_kg[p]:.4g} kg (joint {self.joint[p]!r} {self.limit[p]})"
        if status == "unbounded":
            return "unbounded (no limit depends on the payload)"
        if status == "cannot_hold_itself":
            return (
                f"cannot hold even zero payload (joint {self.joint[p]!r} {self.limit[p]} used "
                f"at {self.use_without_payload[p]:.3g}x)"
            )
        if status == "unreachable":
            return f"unreachable (the frame gets no closer than {self.ik_error_m[p]:.3g} m)"
        return "outside the joint ranges"

    def rows(self) -> list[dict]:
        """One dict per pose: the CSV's columns."""
        out = []
        for p in range(len(self)):
            row: dict = {"point": p}
            if self.target_m is not None:
                row.update({f"{a}_m": float(self.target_m[p, k]) for k, a in enumerate(CARTESIAN)})
            row.update(
                {f"{j}_rad": float(self.poses[p, i]) for i, j in enumerate(self.joint_names)}
            )
            row.update(
                payload_kg=float(self.payload_kg[p]),
                status=self.status[p],
                joint=self.joint[p],
                limit=self.limit[p],
                use_without_payload=float(self.use_without_payload[p]),
                frame_x_m=float(self.position_m[p, 0]),
                frame_y_m=float(self.position_m[p, 1]),
                frame_z_m=float(self.position_m[p, 2]),
            )
            if self.ik_error_m is not None:
                row["ik_error_m"] = float(self.ik_error_m[p])
            out.append(row)
        return out

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write :meth:`rows` as CSV (NaN and inf written as ``nan`` / ``inf``)."""
        path = Path(path)
        rows = self.rows()
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["point"])
            writer.writeheader()
            for row in rows:
                writer.writerow(
                    {k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()}
                )
        return path

    def to_text(self) -> str:
        """The table printed by ``loadcap static``: one line per pose."""
        lines = []
        for p in range(len(self)):
            if self.target_m is not None:
                where = "target (" + ", ".join(f"{x:.4g}" for x in self.target_m[p]) + ") m"
            else:
                where = "pose [" + ", ".join(f"{math.degrees(x):.4g}" for x in self.poses[p])
                where += "] deg"
            lines.append(f"{p:5d}  {where}: {self.describe(p)}")
        return "\n".join(lines)

    def summary(self) -> str:
        """Counts per status, the payload range and the joint that limits most often."""
        counts = {s: self.status.count(s) for s in STATUSES if s in self.status}
        held = np.array([s == "held" for s in self.status])
        text = f"{len(self)} poses: " + ", ".join(f"{v} {k}" for k, v in counts.items())
        if held.any():
            kg = self.payload_kg[held]
            joints = [j for j, h in zip(self.joint, held, strict=True) if h]
            most = max(joints, key=joints.count)  # the first of a tie
            text += (
                f"; static payload {kg.min():.4g} to {kg.max():.4g} kg (median "
                f"{np.median(kg):.4g}); limited most often by joint {most!r} "
                f"({joints.count(most)} of {held.sum()})"
            )
        if self.time_s:
            text += "; " + ", ".join(f"{k} {v:.3f} s" for k, v in self.time_s.items())
        return text

    def plot(self, out_dir: str | os.PathLike, formats: Sequence[str] = ("png",)) -> list[Path]:
        """The workspace map figure(s) (:func:`loadcap.static_plots.plot_static`)."""
        from .static_plots import plot_static

        return plot_static(self, out_dir, formats)


# --------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------


def _parts(robot, frame, actuators, payload):
    """``(robot, actuators, payload)`` of a Robot, a Task or a robot source (name, URDF)."""
    from .actuators import BoxActuators
    from .payload import Payload
    from .robot import Robot, load_robot
    from .task import Task

    task = robot if isinstance(robot, Task) else None
    if task is not None:
        robot = task.robot
    elif isinstance(robot, (str, os.PathLike)):
        robot = load_robot(robot, frame)
    elif not isinstance(robot, Robot):
        raise InputError(
            f"static_payload needs a Robot, a Task or a robot name / URDF path, got "
            f"{type(robot).__name__}"
        )
    if frame is not None and frame != robot.payload_frame:
        # the same source and locks; replaced ranges kept (limits replaced in Python are not)
        ranges = (robot.limits.lower, robot.limits.upper) if robot.ranges_given else None
        robot = load_robot(
            robot.source or robot.urdf_path,
            frame,
            robot.locked_joints or None,
            position_limits=ranges,
        )
    if actuators is None:
        actuators = task.actuators if task is not None else BoxActuators.from_robot(robot)
    if actuators.n != robot.nv:
        raise InputError(f"actuators describe {actuators.n} joints, the robot has {robot.nv}")
    if payload is None:
        payload = task.payload if task is not None else Payload()
    return robot, actuators, payload


def _poses(poses, n: int, joint_names: Sequence[str]) -> np.ndarray:
    try:
        array = np.asarray(poses, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"poses must be numbers: one pose ({n} joint values, rad) or an (P, {n}) array"
        ) from None
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != n or array.shape[0] == 0:
        raise InputError(
            f"poses: expected {n} joint values a pose ({', '.join(joint_names)}), got shape "
            f"{np.shape(poses)}"
        )
    if array.shape[0] > MAX_POINTS:
        raise InputError(f"poses: {array.shape[0]} poses; at most {MAX_POINTS} a call")
    if not np.all(np.isfinite(array)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(array), axis=1))[0])
        raise InputError(f"poses: pose {bad} has a value that is not a finite number")
    return array


def cartesian_grid(grid: Mapping[str, Sequence[float]]) -> tuple[dict, np.ndarray]:
    """Check a Cartesian grid and return ``(axes, targets)``: the axes as arrays (m, in the
    order given) and the ``(P, 3)`` targets of their product (the last axis fastest); an
    axis left out is NaN in ``targets`` (filled by the caller)."""
    if not isinstance(grid, Mapping) or not grid:
        raise InputError("grid: give at least one axis, e.g. {'x': [0.3, 0.4], 'z': [0.2]}")
    axes: dict[str, np.ndarray] = {}
    for name, values in grid.items():
        if name not in CARTESIAN:
            raise InputError(f"grid: axis {name!r} is not one of x, y, z (m, world frame)")
        try:
            arr = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"grid {name}: {values!r} is not a list of numbers (m)") from None
        if arr.size == 0:
            raise InputError(f"grid {name}: no values")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"grid {name}: values must be finite numbers (m)")
        axes[name] = arr
    count = math.prod(a.size for a in axes.values())
    if count > MAX_POINTS:
        raise InputError(f"grid: {count} points; at most {MAX_POINTS} a call (use fewer steps)")
    targets = np.full((count, 3), np.nan)
    for p, combo in enumerate(itertools.product(*axes.values())):
        for name, value in zip(axes, combo, strict=True):
            targets[p, CARTESIAN.index(name)] = value
    return axes, targets


# --------------------------------------------------------------------------------------
# the closed form, vectorised
# --------------------------------------------------------------------------------------


def holding_rows(g: np.ndarray, s: np.ndarray) -> dict:
    """The static payload of each pose from its holding rows ``g + m s <= 1``.

    Parameters
    ----------
    g, s : (P, r, n) arrays
        Use without payload and use per kilogram of every row (dimensionless, 1/kg).

    Returns
    -------
    dict of (P,) arrays
        ``payload_kg`` (``inf`` when no row grows with the mass, 0 when zero payload
        already exceeds a row), ``holds_itself``, ``row`` and ``joint`` indices of the
        limiting row (the most used one when the arm cannot hold itself), and
        ``use_without_payload``.
    """
    P, r, n = g.shape
    gf, sf = g.reshape(P, r * n), s.reshape(P, r * n)
    up = sf > _TINY
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(up, (1.0 - gf) / np.where(up, sf, 1.0), np.inf)
    cap = np.argmin(bound, axis=1) if r * n else np.zeros(P, dtype=int)
    m_hi = bound[np.arange(P), cap] if r * n else np.full(P, np.inf)
    use0 = gf.max(axis=1) if r * n else np.zeros(P)
    holds = use0 <= 1.0 + 1e-9
    worst = np.argmax(gf, axis=1) if r * n else np.zeros(P, dtype=int)
    which = np.where(holds, cap, worst)
    return {
        "payload_kg": np.where(holds, np.maximum(m_hi, 0.0), 0.0),
        "holds_itself": holds,
        "row": which // n,
        "joint": which % n,
        "use_without_payload": use0,
    }


def _frame_positions(robot, poses: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    out = np.empty((poses.shape[0], 3))
    model, data, fid = robot.model, robot.data, robot.payload_frame_id
    for p, q in enumerate(poses):
        pin.forwardKinematics(model, data, robot.configuration(q))
        out[p] = pin.updateFramePlacement(model, data, fid).translation
    return out


def _evaluate(robot, actuators, payload, poses: np.ndarray, valid: np.ndarray) -> dict:
    """The static payload of the ``valid`` poses; the others get NaN."""
    from .dynamics.pinocchio_ import PinocchioDynamics
    from .holding import holding_coefficients

    P = poses.shape[0]
    out = {
        "payload_kg": np.full(P, np.nan),
        "use_without_payload": np.full(P, np.nan),
        "status": ["unreachable"] * P,
        "joint": [""] * P,
        "limit": [""] * P,
        "position_m": np.full((P, 3), np.nan),
    }
    index = np.flatnonzero(valid)
    if index.size == 0:
        return out
    dynamics = PinocchioDynamics(robot, payload)
    g, s = holding_coefficients(dynamics, actuators, poses[index])
    cap = holding_rows(g, s)
    names = actuators.row_names()
    out["payload_kg"][index] = cap["payload_kg"]
    out["use_without_payload"][index] = cap["use_without_payload"]
    out["position_m"][index] = _frame_positions(robot, poses[index])
    for k, p in enumerate(index):
        if not cap["holds_itself"][k]:
            status = "cannot_hold_itself"
        elif np.isinf(cap["payload_kg"][k]):
            status = "unbounded"
        else:
            status = "held"
        out["status"][p] = status
        if status != "unbounded":
            out["joint"][p] = robot.joint_names[int(cap["joint"][k])]
            out["limit"][p] = names[int(cap["row"][k])]
    return out


def _in_range(robot, poses: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    lo, hi = robot.limits.lower, robot.limits.upper
    return np.all((poses >= lo - tolerance) & (poses <= hi + tolerance), axis=1)


# --------------------------------------------------------------------------------------
# the public functions
# --------------------------------------------------------------------------------------


def static_payload(
    robot,
    poses=None,
    *,
    frame: str | None = None,
    actuators=None,
    payload=None,
) -> StaticPayloads:
    """The largest payload held still at each pose, with the joint that limits it.

    Parameters
    ----------
    robot : Robot, Task, or str
        The arm; a :class:`~loadcap.task.Task` also gives the actuators and the payload
        shape (and, without ``poses``, the poses: its start and goal); a name or URDF path
        is loaded with :func:`~loadcap.robot.load_robot`.
    poses : (n,) or (P, n) array, optional
        Joint coordinates (rad, m).  A pose outside the joint ranges keeps its row, status
        ``out_of_range``.
    frame : str, optional
        Payload frame (default: the robot's / the task's).
    actuators : ActuatorModel, optional
        Default: the task's, or the URDF's box limits (:class:`~loadcap.actuators.BoxActuators`).
    payload : Payload, optional
        Shape of the payload (default: the task's, or a point mass at the frame's origin).

    Returns
    -------
    StaticPayloads

    Examples
    --------
    >>> import loadcap
    >>> held = loadcap.static_payload("ur5", [0, -1.57, 1.57, -1.57, -1.57, 0])  # doctest: +SKIP
    >>> held.payload_kg[0], held.joint[0]                                        # doctest: +SKIP
    """
    import time

    from .task import Task

    clock = time.perf_counter()
    task = robot if isinstance(robot, Task) else None
    robot, actuators, payload = _parts(robot, frame, actuators, payload)
    if poses is None:
        if task is None:
            raise InputError("static_payload: give the poses (rad), or a Task (its start and goal)")
        poses = np.stack([task.start, task.goal])
    poses = _poses(poses, robot.nv, robot.joint_names)
    valid = _in_range(robot, poses)
    out = _evaluate(robot, actuators, payload, poses, valid)
    out["status"] = [s if v else "out_of_range" for s, v in zip(out["status"], valid, strict=True)]
    return StaticPayloads(
        robot=robot.name,
        frame=robot.payload_frame,
        joint_names=list(robot.joint_names),
        poses=poses,
        time_s={"static": time.perf_counter() - clock},
        **out,
    )


def static_map(
    robot,
    grid: Mapping[str, Sequence[float]],
    *,
    frame: str | None = None,
    actuators=None,
    payload=None,
    seed=None,
    ik_tolerance: float = 1e-5,
    restarts: int = 8,
) -> StaticPayloads:
    """The static payload over a grid of Cartesian targets of the payload frame's origin.

    Each target is reached by :func:`loadcap.sweeps.ik.reach` (position only: damped least
    squares from ``seed``, then from the last pose reached, then from ``restarts`` fixed
    random configurations); the static payload depends on the pose the IK finds, not only
    on the position (an elbow-up and an elbow-down pose hold different masses).

    Parameters
    ----------
    robot, frame, actuators, payload
        As for :func:`static_payload`.
    grid : mapping of "x", "y", "z" to values, m (world frame)
        The axes of the grid; an axis left out stays at the seed pose's frame position.
    seed : (n,) array, optional
        First IK seed (rad, m): default the task's goal, or the middle of the joint ranges
        (0 where a range is unbounded).
    ik_tolerance : float, m
    restarts : int
        Random restarts of the IK per target that the seeds did not reach.

    Returns
    -------
    StaticPayloads
        With ``target_m``, ``ik_error_m`` and ``grid``; unreachable targets have status
        ``unreachable`` and NaN poses.
    """
    import time

    from .sweeps.ik import reach
    from .task import Task

    task = robot if isinstance(robot, Task) else None
    robot, actuators, payload = _parts(robot, frame, actuators, payload)
    axes, targets = cartesian_grid(grid)
    if seed is None:
        if task is not None:
            seed = task.goal
        else:
            lo, hi = robot.limits.lower, robot.limits.upper
            seed = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    seed = _poses(seed, robot.nv, robot.joint_names)[0]
    if not (isinstance(ik_tolerance, (int, float)) and ik_tolerance > 0):
        raise InputError(f"ik_tolerance must be a positive number of m, got {ik_tolerance!r}")
    home = robot.frame_position(seed)
    targets = np.where(np.isnan(targets), home[None, :], targets)
    clock = time.perf_counter()
    poses = np.full((targets.shape[0], robot.nv), np.nan)
    errors = np.empty(targets.shape[0])
    previous = None
    for p, target in enumerate(targets):
        seeds = [seed] if previous is None else [previous, seed]
        ik = reach(robot, target, seeds, tolerance=ik_tolerance, restarts=restarts)
        errors[p] = ik.error_m
        if ik.reached:
            poses[p] = previous = ik.theta
    ik_s = time.perf_counter() - clock
    reached = ~np.isnan(poses[:, 0])
    out = _evaluate(robot, actuators, payload, np.where(reached[:, None], poses, seed), reached)
    return StaticPayloads(
        robot=robot.name,
        frame=robot.payload_frame,
        joint_names=list(robot.joint_names),
        poses=poses,
        target_m=targets,
        ik_error_m=errors,
        grid={k: v.tolist() for k, v in axes.items()},
        time_s={"ik": ik_s, "static": time.perf_counter() - clock - ik_s},
        **out,
    )
