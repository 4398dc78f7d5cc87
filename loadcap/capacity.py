"""The payload a fixed trajectory can carry, in closed form.

For a fixed motion the torques are affine in the payload mass, ``tau = tau_robot + m w``,
so every actuator row ``c_tau tau + c_v qdot <= rhs`` becomes ``g + m s <= 1`` with
``g = (c_tau tau_robot + c_v qdot) / rhs`` and ``s = c_tau w / rhs``.  The largest mass is
a one-dimensional LP: ``m* = min over rows with s > 0 of (1 - g) / s``, feasible when
``m* >= max(0, max over rows with s < 0 of (1 - g) / s)`` and every row with ``s = 0`` has
``g <= 1``; equivalently, when the largest use ``max(g + m* s)`` is at most 1.  The joint
ranges do not depend on the mass: they are checked separately.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .actuators import ActuatorModel
from .dynamics.pinocchio_ import PinocchioDynamics
from .payload import Payload
from .robot import Robot
from .trajectory import CheckPoints, Trajectory, check_points

#: rows whose mass coefficient is below this (use per kg) are treated as mass-independent
_TINY = 1e-14
#: round-off always allowed on the limit use and on the joint ranges (rad or m): an LP
#: step that ends exactly on a bound may land a hair beyond it
ROUND_OFF = 1e-9


@dataclass
class CarriedPayload:
    """What a fixed trajectory can carry.

    Attributes
    ----------
    payload_kg : float
        Largest payload (kg) that the rows whose use grows with the mass allow, clipped at
        0 from below (``inf`` when no limit depends on the payload).
    feasible : bool
        At ``payload_kg`` every limit at the nodes holds within the tolerance, joint ranges
        included.
    violation : float
        Largest limit use above 1 at ``payload_kg`` (0 when every row holds).  Rows whose
        use *falls* with the mass (the payload helps that joint, e.g. when it decelerates)
        set a lower bound; near an optimum both kinds are tight and round-off can leave
        them a hair apart, which shows here.
    excess : float
        Sum over rows of the use above 1 at ``payload_kg`` (merit penalty).
    lower_kg : float
        Smallest payload the rows whose use falls with the mass allow (0 when none does).
    binding : tuple (node, row, joint) or None
        The row that caps the payload, or, when infeasible, the most violated row.
    max_use_without_payload : float
        Largest limit use at zero payload (1 = on the limit).
    range_violation : float
        Largest excursion outside the joint ranges (rad, m); 0 when inside.
    """

    payload_kg: float
    feasible: bool
    violation: float
    excess: float
    lower_kg: float
    binding: tuple[int, int, int] | None
    max_use_without_payload: float
    range_violation: float


def row_coefficients(
    actuators: ActuatorModel, tau_robot: np.ndarray, w: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per node, row and joint: use without payload ``g`` and use per kg ``s``, ``(K, r, n)``."""
    c_tau, c_v, rhs = actuators.inequalities()
    g = (c_tau[None] * tau_robot[:, None, :] + c_v[None] * v[:, None, :]) / rhs[None]
    s = c_tau[None] * w[:, None, :] / rhs[None]
    return g, s


def carried_payload(
    g: np.ndarray, s: np.ndarray, range_violation: float = 0.0, tolerance: float = 0.0
) -> CarriedPayload:
    """Largest payload from the row coefficients ``g`` and ``s`` (``(K, r, n)``).

    ``tolerance`` is the limit use above 1 accepted as round-off (the result is feasible
    when the largest violation is within it); at least :data:`ROUND_OFF`.
    """
    tolerance = max(tolerance, ROUND_OFF)
    slack = 1.0 - g
    up = s > _TINY
    down = s < -_TINY
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = slack / s
    upper = np.where(up, bound, np.inf)
    lower = np.where(down, bound, -np.inf)
    m_hi = float(upper.min()) if upper.size else np.inf
    m_lo = max(0.0, float(lower.max()) if lower.size else 0.0)
    mass = max(m_hi, 0.0)
    use = g + (mass if np.isfinite(mass) else 0.0) * s
    over = np.maximum(use - 1.0, 0.0)
    violation = float(over.max()) if over.size else 0.0
    excess = float(over.sum())
    feasible = violation <= tolerance and range_violation <= tolerance and np.isfinite(mass)
    if violation > tolerance or not np.isfinite(m_hi):
        flat_index = np.argmax(use) if use.size else None
        binding = (
            None
            if flat_index is None
            else tuple(int(x) for x in np.unravel_index(flat_index, use.shape))
        )
    else:
        binding = tuple(int(x) for x in np.unravel_index(np.argmin(upper), upper.shape))
    return CarriedPayload(
        payload_kg=mass,
        feasible=bool(feasible),
        violation=violation,
        excess=excess,
        lower_kg=m_lo,
        binding=binding,
        max_use_without_payload=float(g.max()) if g.size else 0.0,
        range_violation=float(range_violation),
    )


def range_violation(robot: Robot, q: np.ndarray) -> float:
    """Largest excursion ``(K, n)`` of ``q`` outside the joint ranges (rad, m)."""
    lo, hi = robot.limits.lower, robot.limits.upper
    return float(max(0.0, np.max(lo - q), np.max(q - hi)))


def payload_along(
    robot: Robot | PinocchioDynamics,
    trajectory: Trajectory,
    actuators: ActuatorModel,
    payload: Payload | None = None,
    tolerance: float = 0.0,
    midpoints: bool = False,
) -> CarriedPayload:
    """Largest payload that the fixed ``trajectory`` can carry within ``actuators``' limits.

    Parameters
    ----------
    robot : Robot or PinocchioDynamics
        The arm (a dynamics object is reused as is; a robot gets one for ``payload``).
    trajectory : Trajectory
        Positions, rates and accelerations at the nodes; the limits are checked there.
    actuators : ActuatorModel
    payload : Payload, optional
        Shape of the payload (default: point mass at the payload frame).
    tolerance : float
        Limit use above 1 accepted (default 0: exact).
    midpoints : bool
        Check the limits at the interval midpoints too, on the state the trajectory's
        scheme interpolates there (what the solver does with ``midpoint_limits``).

    Returns
    -------
    CarriedPayload
    """
    dynamics = robot if isinstance(robot, PinocchioDynamics) else PinocchioDynamics(robot, payload)
    points = check_points(trajectory.nodes, trajectory.duration, trajectory.scheme, midpoints)
    return carried_at(dynamics, actuators, points, trajectory, tolerance)[0]


def carried_at(
    dynamics: PinocchioDynamics,
    actuators: ActuatorModel,
    points: CheckPoints,
    trajectory: Trajectory,
    tolerance: float = 0.0,
) -> tuple[CarriedPayload, np.ndarray, np.ndarray]:
    """What ``trajectory`` carries with its limits checked at ``points``, and the two torque
    parts there: ``(carried, tau_robot, w)``, the arrays ``(C, n)``."""
    q, v, a = points.states(trajectory)
    tau_robot, w = dynamics.split(q, v, a)
    g, s = row_coefficients(actuators, tau_robot, w, v)
    return carried_payload(g, s, range_violation(dynamics.robot, q), tolerance), tau_robot, w
