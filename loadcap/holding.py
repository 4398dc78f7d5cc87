"""Holding the payload at rest: the static payload of a pose, and the held ends of a motion.

A payload is picked up at the start pose and put down at the goal pose, so the arm must be
able to hold it still there: with ``v = 0`` and ``a = 0`` the torques are the holding torques
``tau = g(q) + m g_1(q)`` (``g_1`` the gravity torque of one kilogram of payload), and every
actuator row ``c_tau tau + c_v 0 <= rhs`` must hold.  These rows depend on the payload mass
alone (the poses are fixed), so each end gives a closed-form bound on ``m``: its *static
payload*.

By default (:attr:`~loadcap.settings.SolverSettings.ends` ``"held"``) every end at rest adds
its holding rows to the problem, in addition to the motion between the ends (where the
torque may step away from the holding torque at ``t = 0``, as bang-bang motors do).  The
classic formulation of Wang & Ravani and the seed paper (``ends = "free"``) fixes the
positions and rates of the ends only; its answer may exceed what the arm can hold at rest
at either end.  The static payloads are reported for both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .actuators import ActuatorModel
from .capacity import carried_payload, row_coefficients

#: A payload whose weight passes this close to a joint's axis, relative to the arm's size at
#: the pose (the largest distance of the payload's centre of mass from the base or a joint),
#: puts no holding torque on that joint: its torque per kilogram is round-off and is taken as
#: zero.  An upright arm (Kinova at 0, 180, 180, 0, 180, 0 deg) carries its payload on every
#: axis; RNEA's round-off there, ~1e-13 of the arm's size, gave static payloads of 1e13 kg.
ZERO_MOMENT_ARM = 1e-9


@dataclass
class StaticPayload:
    """The payload an arm can hold at rest at one pose.

    Attributes
    ----------
    pose : str
        ``"start"``, ``"goal"`` or a caller's label.
    payload_kg : float
        Largest payload held still within every actuator row (kg; ``inf`` when no row
        depends on the payload, 0 when even zero payload cannot be held).
    holds_itself : bool
        The arm holds its own weight there (zero payload within every row).
    joint : str
        Joint whose row caps the payload (or, when the arm cannot hold itself, the most
        violated one).
    limit : str
        Name of that actuator row (e.g. ``"torque upper"``).
    use_without_payload : float
        Largest limit use holding zero payload (1 = on the limit).
    """

    pose: str
    payload_kg: float
    holds_itself: bool
    joint: str
    limit: str
    use_without_payload: float

    def describe(self) -> str:
        """One phrase: ``'23.01 kg (joint 'shoulder_lift_joint' torque lower)'``."""
        if not self.holds_itself:
            return (
                f"cannot hold even zero payload (joint {self.joint!r} {self.limit} used at "
                f"{self.use_without_payload:.3g}x)"
            )
        if not np.isfinite(self.payload_kg):
            return "unbounded (no limit depends on the payload)"
        return f"{self.payload_kg:.4g} kg (joint {self.joint!r} {self.limit})"

    def to_dict(self) -> dict:
        return {
            "pose": self.pose,
            "payload_kg": float(self.payload_kg) if np.isfinite(self.payload_kg) else None,
            "holds_itself": bool(self.holds_itself),
            "joint": self.joint,
            "limit": self.limit,
            "use_without_payload": float(self.use_without_payload),
        }


def holding_coefficients(
    dynamics, actuators: ActuatorModel, poses: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Use without payload ``g`` and use per kilogram ``s`` of every row at rest.

    Parameters
    ----------
    dynamics : PinocchioDynamics
    actuators : ActuatorModel
    poses : (P, n) array
        Joint coordinates of the poses held (rad, m).

    Returns
    -------
    g, s : (P, r, n) arrays
        Row ``r`` of joint ``i`` at pose ``p`` holds when ``g + m s <= 1``.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    zero = np.zeros_like(poses)
    tau_robot, w = dynamics.split(poses, zero, zero)
    w = np.where(np.abs(w) <= round_off_holding_torque(dynamics, poses)[:, None], 0.0, w)
    return row_coefficients(actuators, tau_robot, w, zero)


def round_off_holding_torque(dynamics, poses: np.ndarray) -> np.ndarray:
    """The holding torque per kilogram (N m / kg) below which a joint carries none, per pose.

    At rest one kilogram of payload loads joint ``i`` with ``|w_i| = |g| d_i``, ``d_i`` the
    distance of its line of weight from the joint's axis.  A moment arm below
    :data:`ZERO_MOMENT_ARM` times the arm's size at the pose (the largest distance of the
    payload's centre of mass from the base or a joint's origin) is round-off.

    Parameters
    ----------
    dynamics : PinocchioDynamics
        The arm with its payload shape.
    poses : (P, n) array
        Joint coordinates (rad, m).

    Returns
    -------
    (P,) array
        ``ZERO_MOMENT_ARM |g| L`` (N m / kg), ``L`` the arm's size at each pose (m).
    """
    import pinocchio as pin

    robot = dynamics.robot
    model = robot.model
    data = model.createData()
    payload = getattr(dynamics, "payload", None)  # a model without one: the frame's origin
    offset = np.zeros(3) if payload is None else np.asarray(payload.com_offset, dtype=float)
    com = robot.payload_placement.act(offset)
    gravity = float(np.linalg.norm(model.gravity.linear))
    sizes = np.empty(poses.shape[0])
    for p, q in enumerate(poses):
        pin.forwardKinematics(model, data, robot.configuration(q))
        at = data.oMi[robot.payload_joint_id].act(com)
        origins = np.array(
            [np.zeros(3)] + [data.oMi[j].translation for j in range(1, model.njoints)]
        )
        sizes[p] = float(np.max(np.linalg.norm(at[None, :] - origins, axis=1)))
    return ZERO_MOMENT_ARM * gravity * sizes


def static_payload(
    dynamics, actuators: ActuatorModel, q: np.ndarray, pose: str = "pose"
) -> StaticPayload:
    """Largest payload the arm holds still at ``q`` ``(n,)`` (closed form, exact).

    Parameters
    ----------
    dynamics : PinocchioDynamics
        The arm with its payload shape.
    actuators : ActuatorModel
    q : (n,) array
        Joint coordinates (rad, m).
    pose : str
        Label carried into the result.

    Returns
    -------
    StaticPayload
    """
    g, s = holding_coefficients(dynamics, actuators, np.asarray(q, dtype=float)[None, :])
    carried = carried_payload(g, s)
    _, r, i = carried.binding if carried.binding is not None else (0, 0, 0)
    holds = bool(g.max() <= 1.0 + 1e-9) if g.size else True
    return StaticPayload(
        pose=pose,
        payload_kg=float(carried.payload_kg) if holds else 0.0,
        holds_itself=holds,
        joint=dynamics.robot.joint_names[i],
        limit=actuators.row_names()[r],
        use_without_payload=float(g.max()) if g.size else 0.0,
    )


def held_poses(boundary) -> np.ndarray:
    """The ends of a motion that are at rest, ``(P, n)`` (P = 0, 1 or 2): those are held."""
    ends = ((boundary.start, boundary.start_velocity), (boundary.goal, boundary.goal_velocity))
    poses = [q for q, v in ends if not np.any(np.asarray(v) != 0.0)]
    n = np.asarray(boundary.start).size
    return np.array(poses, dtype=float).reshape(len(poses), n)


def end_payloads(dynamics, actuators: ActuatorModel, boundary) -> dict[str, StaticPayload]:
    """The static payload at the start and at the goal pose (whatever the end rates)."""
    return {
        "start": static_payload(dynamics, actuators, boundary.start, "start"),
        "goal": static_payload(dynamics, actuators, boundary.goal, "goal"),
    }


def limited_by(payload_kg: float, ends: dict[str, StaticPayload], held: bool, rtol=1e-6) -> str:
    """What caps the answer: ``"holding at the start"``, ``"holding at the goal"``,
    ``"holding at the start and the goal"`` or ``"the motion"``.

    With ``held`` False (the classic formulation) the answer is never capped by holding;
    this says ``"the motion"`` then even when the answer exceeds a static payload.
    """
    if held:
        at = [
            name
            for name, end in ends.items()
            if end.holds_itself
            and np.isfinite(end.payload_kg)
            and payload_kg >= end.payload_kg * (1 - rtol) - 1e-9
        ]
        if at:
            return "holding at the " + " and the ".join(at)
    return "the motion"
