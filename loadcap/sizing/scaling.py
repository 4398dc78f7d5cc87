"""What a torque scale changes, and what no torque scale can change.

A *torque scale* ``s > 0`` multiplies the torque terms of an actuator model and leaves its
speed limits as they are (:func:`scaled_actuators`):

``box``
    ``|tau_i| <= s effort_i``; ``|qdot_i| <= velocity_i`` unchanged.
``linear``
    ``|tau_i| <= s K1_i - s K2_i |qdot_i|``: the stall torque ``K1`` and the slope ``K2``
    both scaled, so the no-load speed ``K1 / K2`` is unchanged (a motor with the same speed
    constant and ``s`` times the torque, e.g. a longer stack or a larger gear's torque
    rating at the same output speed); ``peak_torque`` scaled too.

A drive train (friction, armature, torque rate, power, RMS) is refused: which of its
ratings move with the motor's torque is a design choice loadcap does not make for you.

Holding the payload at rest needs no speed, so it bounds the scale from below in closed
form (:func:`holding_scale`).  The speed limits and the joint ranges do not move with ``s``:
when they alone forbid the motion in the task's duration, no scale helps
(:func:`speed_only_use`, an exact LP on the grid).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from qpsolvers import Problem

from ..actuators import ActuatorModel, BoxActuators, LinearTorqueSpeed
from ..errors import InputError
from ..trajectory import Trajectory
from ..transcription import Boundary, Layout, range_control_rows, scheme_rows, speed_control_rows

#: the words of what each model's scale multiplies (the report and the summary say it)
SCALED_TERMS = {
    "box": "effort (the torque limit); velocity limits unchanged",
    "linear": "stall torque and torque-speed slope (no-load speed unchanged), peak torque",
}


def check_scalable(actuators: ActuatorModel) -> None:
    """Raise :class:`InputError` unless ``actuators`` is a plain box or linear model."""
    if type(actuators) not in (BoxActuators, LinearTorqueSpeed):
        raise InputError(
            f"actuator sizing scales the box and linear models; this task's actuators are a "
            f"{type(actuators).__name__} (friction, armature or limits over the motion): "
            "size the plain model (remove the drive-train keys) and check the drive train "
            "with 'loadcap solve'"
        )


def scaled_actuators(actuators: ActuatorModel, scale: float) -> ActuatorModel:
    """``actuators`` with its torque terms times ``scale`` (see the module docstring).

    Parameters
    ----------
    actuators : BoxActuators or LinearTorqueSpeed
    scale : float
        ``s > 0``, dimensionless.
    """
    check_scalable(actuators)
    if not (math.isfinite(scale) and scale > 0):
        raise InputError(f"a torque scale must be a positive finite number, got {scale!r}")
    if isinstance(actuators, BoxActuators):
        return BoxActuators(actuators.effort * scale, actuators.velocity)
    peak = None if actuators.peak_torque is None else actuators.peak_torque * scale
    return LinearTorqueSpeed(actuators.stall_torque * scale, actuators.no_load_speed, peak)


def scaled_task(task, scale: float):
    """The task with :func:`scaled_actuators` (everything else the same)."""
    return dataclasses.replace(task, actuators=scaled_actuators(task.actuators, scale))


def rated_torques(actuators: ActuatorModel) -> np.ndarray:
    """The torque each joint's rows allow at rest, ``(n,)``, N m (N): the box effort, or
    the linear model's stall torque capped by its peak torque.  ``s`` times it is the
    sized motor's torque."""
    from ..verify import torque_scale

    return torque_scale(actuators)


def holding_scale(dynamics, actuators: ActuatorModel, poses: np.ndarray, payload_kg: float):
    """The smallest scale that holds ``payload_kg`` still at every pose (closed form).

    At rest a row's use is ``c_tau tau / rhs`` (no speed term), and scaling the torque
    terms by ``s`` divides it by ``s``: the arm holds the payload at scale ``s`` iff
    ``s >= max_rows (g + m s_1)`` (:func:`loadcap.holding.holding_coefficients`).

    Parameters
    ----------
    dynamics : PinocchioDynamics
    actuators : BoxActuators or LinearTorqueSpeed
    poses : (P, n) array
        The held poses (rad, m); none gives 0.
    payload_kg : float

    Returns
    -------
    scale : float
        0 when nothing is held or no row carries torque at the poses.
    where : tuple of (int, int) or None
        ``(pose index, joint)`` of the binding row.
    """
    from ..holding import holding_coefficients

    poses = np.asarray(poses, dtype=float)
    if poses.size == 0:
        return 0.0, None
    g, s = holding_coefficients(dynamics, actuators, poses)
    use = g + payload_kg * s  # (P, r, n)
    p, _, i = np.unravel_index(int(np.argmax(use)), use.shape)
    top = float(use[p, _, i])
    return (top, (int(p), int(i))) if top > 0 else (0.0, None)


@dataclass
class SpeedCheck:
    """The least speed use any motion on the grid needs, whatever the torques.

    Attributes
    ----------
    use : float
        ``min over motions of max_k,i |v_ki| / speed_limit_i`` (and the box model's
        control-point speeds): above 1, no torque scale makes the motion feasible.
    joint : int
        The joint that needs it.
    status : str
        The LP back-end's status.
    """

    use: float
    joint: int
    status: str

    @property
    def feasible(self) -> bool:
        return self.use <= 1.0 + 1e-9


def speed_only_use(task) -> SpeedCheck:
    """The LP of the motion under the speed limits and joint ranges alone (exact rows).

    Columns: the layout's ``[m | q | v | a]`` (absolute values: the rows are written about
    a zero trajectory) and ``u``; minimise ``u`` subject to the scheme, the boundary states
    (the goal reached exactly), the joint ranges at the nodes and control points,
    ``|v_ki| <= u speed_limit_i`` at the nodes and the box model's speed rows at the
    control points (``<= u``).  A soft terminal gives no such bound (``use = 0``).
    """
    from ..lp import solve_lp

    s = task.settings
    n, K = task.n, s.nodes
    if s.terminal != "hard":
        return SpeedCheck(0.0, 0, "soft terminal: not checked")
    layout = Layout(nodes=K, n=n)
    N = layout.size + 1
    u = layout.size
    t = np.linspace(0.0, task.duration, K)
    zero = Trajectory(t, np.zeros((K, n)), np.zeros((K, n)), np.zeros((K, n)), s.scheme)
    boundary = Boundary.of_task(task)

    def widen(G):
        return sp.hstack([G, sp.csr_matrix((G.shape[0], 1))], format="csr")

    G_parts, h_parts = [], []
    G_rng, _ = range_control_rows(layout, zero, boundary)  # its rhs is clipped at 0: redone
    if G_rng.shape[0]:
        finite = np.isfinite(boundary.lower) & np.isfinite(boundary.upper)
        G_parts.append(widen(G_rng))
        h_parts.append(
            np.concatenate(
                [np.tile(boundary.upper[finite], K - 1), np.tile(-boundary.lower[finite], K - 1)]
            )
        )
    G_spd, h_spd = speed_control_rows(layout, zero, task.actuators)  # coef (v + w a) <= 1
    if G_spd.shape[0]:
        G_spd = widen(G_spd).tolil()
        G_spd[:, u] = -1.0
        G_parts.append(G_spd.tocsr())
        h_parts.append(np.zeros(G_spd.shape[0]))
    limit = task.actuators.speed_limits
    v_cols = layout.v(np.arange(K)).reshape(-1)
    inv = np.tile(1.0 / limit, K)
    rows = np.arange(K * n)
    for sign in (1.0, -1.0):
        G_parts.append(
            sp.csr_matrix(
                (
                    np.concatenate([sign * inv, -np.ones(K * n)]),
                    (np.concatenate([rows, rows]), np.concatenate([v_cols, np.full(K * n, u)])),
                ),
                shape=(K * n, N),
            )
        )
        h_parts.append(np.zeros(K * n))
    E = widen(scheme_rows(layout, zero.step, s.scheme))
    idx = np.arange(n)
    A_parts, b_parts = [E], [np.zeros(E.shape[0])]
    for cols, rhs in (
        (layout.q(0, idx), boundary.start),
        (layout.v(0, idx), boundary.start_velocity),
        (layout.q(K - 1, idx), boundary.goal),
        (layout.v(K - 1, idx), boundary.goal_velocity),
    ):
        A_parts.append(sp.csr_matrix((np.ones(n), (idx, cols)), shape=(n, N)))
        b_parts.append(rhs)
    big = 1e6
    lb, ub = np.full(N, -big), np.full(N, big)
    lb[0] = ub[0] = 0.0
    q_cols = layout.q(np.arange(K)).reshape(-1)
    lb[q_cols] = np.maximum(np.tile(boundary.lower, K), -big)
    ub[q_cols] = np.minimum(np.tile(boundary.upper, K), big)
    lb[u] = 0.0
    c = np.zeros(N)
    c[u] = 1.0
    problem = Problem(
        P=sp.csc_matrix((N, N)),
        q=c,
        G=sp.vstack(G_parts, format="csc"),
        h=np.concatenate(h_parts),
        A=sp.vstack(A_parts, format="csc"),
        b=np.concatenate(b_parts),
        lb=lb,
        ub=ub,
    )
    out = solve_lp(problem, s.lp_solver)
    if not out.found or out.x is None:  # the ranges alone forbid it, or the LP failed
        return SpeedCheck(math.inf, 0, out.status)
    v = out.x[layout.v(np.arange(K))]  # (K, n)
    joint = int(np.argmax(np.max(np.abs(v), axis=0) / limit))
    return SpeedCheck(float(out.x[u]), joint, out.status)


def require_speed_feasible(task) -> SpeedCheck:
    """:func:`speed_only_use`, raising :class:`InputError` when no torque scale can help."""
    check = speed_only_use(task)
    if check.feasible:
        return check
    name = task.robot.joint_names[check.joint]
    if not math.isfinite(check.use):
        raise InputError(
            f"no motion from start to goal in {task.duration:g} s meets the joint ranges and "
            f"speed limits on {task.settings.nodes} nodes ({check.status}), whatever the torque: "
            "no torque scale helps (check the ranges, the speed limits and the duration)"
        )
    rest = not (np.any(task.start_velocity) or np.any(task.goal_velocity))
    longer = (
        f"; a rest-to-rest motion needs about {check.use * task.duration:.4g} s" if rest else ""
    )
    raise InputError(
        f"the motion is infeasible for the speed limits alone: joint {name!r} must reach "
        f"{check.use:.4g} times its speed limit ({task.actuators.speed_limits[check.joint]:.4g}) "
        f"to move from start to goal in {task.duration:g} s, and no torque scale changes a "
        f"speed limit (lengthen the duration{longer}, or raise the speed limit)"
    )
