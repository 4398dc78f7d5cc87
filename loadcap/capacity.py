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
from .limits.base import at_rest
from .limits.base import row_coefficients as limit_rows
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
        Largest excursion outside the joint ranges (rad, m); 0 when inside.  With the
        trapezoid it includes the middle Bernstein control points of each interval
        (:func:`control_point_excess`), so that the whole interpolated curve is in range.
    control_violation : float
        Largest use above 1 of the speed-only rows at the middle Bernstein control points
        (trapezoid; :func:`control_point_excess`): payload-independent, and counted in
        ``violation`` and ``feasible``.
    """

    payload_kg: float
    feasible: bool
    violation: float
    excess: float
    lower_kg: float
    binding: tuple[int, int, int] | None
    max_use_without_payload: float
    range_violation: float
    control_violation: float = 0.0


def row_coefficients(
    actuators: ActuatorModel, tau_robot: np.ndarray, w: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per node, row and joint: use without payload ``g`` and use per kg ``s``, ``(K, r, n)``."""
    return limit_rows(*actuators.inequalities(), tau_robot, w, v)


def carried_payload(
    g: np.ndarray,
    s: np.ndarray,
    range_violation: float = 0.0,
    tolerance: float = 0.0,
    control_violation: float = 0.0,
) -> CarriedPayload:
    """Largest payload from the row coefficients ``g`` and ``s`` (``(K, r, n)``).

    ``tolerance`` is the limit use above 1 accepted as round-off (the result is feasible
    when the largest violation is within it); at least :data:`ROUND_OFF`.
    ``control_violation`` is a payload-independent use above 1 found elsewhere (the speed
    at the Bernstein control points), folded into ``violation``.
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
    control_violation = max(float(control_violation), 0.0)
    violation = max(violation, control_violation)
    excess = float(over.sum()) + control_violation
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
        control_violation=control_violation,
    )


def range_violation(robot: Robot, q: np.ndarray) -> float:
    """Largest excursion ``(K, n)`` of ``q`` outside the joint ranges (rad, m)."""
    lo, hi = robot.limits.lower, robot.limits.upper
    return float(max(0.0, np.max(lo - q), np.max(q - hi)))


def speed_only_rows(actuators: ActuatorModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (row, joint) pairs whose row involves the speed alone (``c_tau = 0 != c_v``):
    row indices ``(P,)``, joint indices ``(P,)``, coefficients ``c_v / rhs`` ``(P,)``."""
    c_tau, c_v, rhs = actuators.inequalities()
    r_idx, i_idx = np.nonzero((c_tau == 0.0) & (c_v != 0.0))
    return r_idx, i_idx, c_v[r_idx, i_idx] / rhs[r_idx, i_idx]


def control_speed_use(trajectory: Trajectory, actuators: ActuatorModel) -> np.ndarray:
    """Use ``(K-1, r, n)`` of the speed-only rows at the middle Bernstein control point
    ``v_k + h a_k / 2`` of every interval (trapezoid; see
    :func:`loadcap.transcription.speed_control_rows`); ``-inf`` for the other rows, and an
    empty array for euler (its rate is linear between nodes)."""
    r_idx, i_idx, coef = speed_only_rows(actuators)
    R = actuators.inequalities()[0].shape[0]
    t = trajectory
    control = None if t.nodes < 2 else t.scheme_object.control_points(t.q, t.v, t.a, t.step)
    if control is None:
        return np.zeros((0, R, trajectory.n))
    control = control[1]  # the rate's
    use = np.full((trajectory.nodes - 1, R, trajectory.n), -np.inf)
    use[:, r_idx, i_idx] = coef[None, :] * control[:, i_idx]
    return use


def with_control_use(
    use: np.ndarray, trajectory: Trajectory, actuators: ActuatorModel
) -> np.ndarray:
    """The limit use ``(C, r, n)`` at check points whose first ``K`` are the nodes, with the
    speed-only rows of node ``k`` raised to their use at the control point of interval
    ``k`` (the speed's bulge after the node): what the restoration phase must remove."""
    control = control_speed_use(trajectory, actuators)
    if control.size == 0:
        return use
    out = np.array(use, dtype=float, copy=True)
    K1 = control.shape[0]
    out[:K1] = np.maximum(out[:K1], control)
    return out


def control_point_excess(
    trajectory: Trajectory, actuators: ActuatorModel, lower: np.ndarray, upper: np.ndarray
) -> tuple[float, float]:
    """What the middle Bernstein control points of the trapezoid's quadratic ``v`` and ``q``
    exceed: ``(speed, range)``, the largest use above 1 of the speed-only rows at
    ``v_k + h a_k / 2`` and the largest excursion (rad, m) of ``q_k + h v_k / 2`` outside
    ``[lower, upper]``.  With the nodes within the limits, zeros here mean the whole
    interpolated curve is (convex hull of the control points).  ``(0, 0)`` for euler."""
    t = trajectory
    control = None if t.nodes < 2 else t.scheme_object.control_points(t.q, t.v, t.a, t.step)
    if control is None:
        return 0.0, 0.0
    control_use = control_speed_use(trajectory, actuators)
    speed = float(max(0.0, np.max(control_use) - 1.0)) if control_use.size else 0.0
    q_ctl = control[0]
    with np.errstate(invalid="ignore"):
        out = np.maximum(lower - q_ctl, q_ctl - upper)
    out = out[np.isfinite(out)]
    rng = float(max(0.0, out.max())) if out.size else 0.0
    return speed, rng


def payload_along(
    robot: Robot | PinocchioDynamics,
    trajectory: Trajectory,
    actuators: ActuatorModel,
    payload: Payload | None = None,
    tolerance: float = 0.0,
    midpoints: bool = False,
    holding: tuple[np.ndarray, np.ndarray] | None = None,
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
    holding : ((P, r, n), (P, r, n)) arrays, optional
        Rows of the poses where the payload is held at rest
        (:func:`loadcap.holding.holding_coefficients`), checked in addition to the motion.

    Returns
    -------
    CarriedPayload
    """
    dynamics = robot if isinstance(robot, PinocchioDynamics) else PinocchioDynamics(robot, payload)
    points = check_points(trajectory.nodes, trajectory.duration, trajectory.scheme, midpoints)
    return carried_at(dynamics, actuators, points, trajectory, tolerance, holding)[0]


def carried_at(
    dynamics: PinocchioDynamics,
    actuators: ActuatorModel,
    points: CheckPoints,
    trajectory: Trajectory,
    tolerance: float = 0.0,
    holding: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[CarriedPayload, np.ndarray, np.ndarray]:
    """What ``trajectory`` carries with its limits checked at ``points``, and the two torque
    parts there: ``(carried, tau_robot, w)``, the arrays ``(C, n)``.

    ``holding`` (``g, s`` of the held poses, ``(P, r, n)`` each) adds the rows of holding the
    payload at rest; a ``binding`` node index ``>= C`` then names held pose ``index - C``.
    """
    q, v, a = points.states(trajectory)
    tau_robot, w = dynamics.split(q, v, a)
    g, s = row_coefficients(actuators, tau_robot, w, v)
    if holding is not None and holding[0].size:
        g = np.concatenate([g, holding[0]])
        s = np.concatenate([s, holding[1]])
    families = getattr(actuators, "trajectory_limits", None)
    if families:
        state = drive_state(dynamics, actuators, trajectory, points.t, tau_robot, w, v)
        g, s = stack_family_rows(g, s, [fam.payload_rows(state) for fam in families])
    limits = dynamics.robot.limits
    speed_excess, range_excess = control_point_excess(
        trajectory, actuators, limits.lower, limits.upper
    )
    ranges = max(range_violation(dynamics.robot, q), range_excess)
    return carried_payload(g, s, ranges, tolerance, speed_excess), tau_robot, w


def holding_torques(dynamics: PinocchioDynamics, trajectory: Trajectory):
    """``((tau_robot, w), (tau_robot, w))`` of holding still at the first and the last node's
    pose, each ``(n,)``; None for an end that is not at rest."""
    out = []
    for k in (0, -1):
        if not at_rest(trajectory.v[k]):
            out.append(None)
            continue
        zero = np.zeros(trajectory.n)
        tau_r, w = dynamics.split(trajectory.q[k], zero, zero)
        out.append((tau_r[0], w[0]))
    return tuple(out)


def drive_state(dynamics, actuators, trajectory, t, tau_robot, w, v, nodes=None):
    """The :class:`~loadcap.limits.DriveState` of samples ``t`` whose first ``nodes`` (default:
    the trajectory's) are its nodes, with the holding torques at its ends."""
    return actuators.state(
        t,
        tau_robot,
        w,
        v,
        trajectory.nodes if nodes is None else nodes,
        holding_torques(dynamics, trajectory),
    )


def stack_family_rows(g: np.ndarray, s: np.ndarray, rows) -> tuple[np.ndarray, np.ndarray]:
    """The rows ``(X, n)`` of trajectory families appended to ``g, s`` ``(P, r, n)`` as extra
    "nodes" (row 0 of each; the other rows unused)."""
    R, n = g.shape[1], g.shape[2]
    for gf, sf in rows:
        pad_g = np.full((gf.shape[0], R, n), -np.inf)
        pad_s = np.zeros((gf.shape[0], R, n))
        pad_g[:, 0] = gf
        pad_s[:, 0] = sf
        g = np.concatenate([g, pad_g])
        s = np.concatenate([s, pad_s])
    return g, s
