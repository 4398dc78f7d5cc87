"""Verification of an answer against the full nonlinear dynamics.

Three checks, all reported (:class:`Verification`):

1. **Correction torques** (the seed's): the inverse dynamics with the payload, by
   Pinocchio's RNEA, on the final ``(q, v, a)``, compared with the torques of the LP that
   produced them (its linear model); largest difference relative to the torque limit.  The
   same with the Rodrigues-Lagrange model (independent code, read from the URDF by yourdfpy),
   and the two models against each other.
2. **Dense grid**: every limit (actuator rows and joint ranges) on a grid ``dense_factor``
   times finer than the nodes, on the trajectory interpolated as the scheme implies
   (:meth:`loadcap.trajectory.Trajectory.dense`).  Between nodes a discretised optimum
   meets the limits only to first order in the step, hence ``dense_tolerance``.
3. **Shooting defects**: each interval integrated from its node state ``(q_k, v_k)`` with
   the nonlinear dynamics (ABA, with the payload) under the torque the transcription
   implies (the LP torques, linear between nodes for ``trapezoid``, held for ``euler``),
   and compared with the next node's ``(q, v)`` (:func:`shooting_defects`).  This measures
   the transcription itself, interval by interval (its local error, ``O(h^3)`` for the
   trapezoid and ``O(h^2)`` for euler on a smooth motion), and a node that does not follow
   the dynamics shows where it is.  (An open-loop simulation of the whole motion instead
   measures how unstable the motion is: on limit-riding answers it drifted by 6-387 rad.)
   Reported relative to the motion (largest joint travel, largest rate), not gated: where
   a limit-riding answer switches, the acceleration jumps and the defect falls only as
   ``h^2``, with a size set by the motion rather than by a fault of the answer.  Measured:
   seed task, position 2.5e-3 / 5.7e-4 / 1.1e-4 of the travel and rate 3.4e-4 / 7.9e-5 /
   1.7e-5 of the peak at 50 / 100 / 200 nodes; UR5 task (100 nodes) 9.4e-6 and 1.0e-3
   (held ends), 7.8e-4 and 4.0e-3 (free ends).  Cost: ``4 substeps (K - 1)`` ABA calls,
   8 ms at 100 nodes where the open-loop simulation took 0.1-0.3 s.

The status ``converged`` needs checks 1 and 2 within tolerance.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .actuators import ActuatorModel
from .capacity import drive_state
from .dynamics.pinocchio_ import PinocchioDynamics
from .limits.base import row_use
from .settings import SolverSettings
from .trajectory import Trajectory

#: largest excursion outside a joint range between the check points, as a fraction of the
#: narrowest joint range.  The ranges hold at the nodes and at the middle Bernstein control
#: points (trapezoid; euler's position is linear between nodes), whose convex hull holds the
#: curve, so the dense grid sees the LP's feasibility error only (measured <= 1e-9 rad on the
#: seed task with a binding 4 deg range); 1e-5 of a range of 0.1 rad or more still admits
#: the violation_tolerance (1e-6) that an accepted iterate may have.  1e-4 before the
#: control-point rows, when the curve could bulge out between the check points.
RANGE_TOLERANCE = 1e-5


def torque_scale(actuators: ActuatorModel) -> np.ndarray:
    """Torque limit per joint ``(n,)`` (the largest ``|tau|`` any row allows at rest)."""
    c_tau, _, rhs = actuators.inequalities()
    with np.errstate(divide="ignore"):
        bound = np.where(np.abs(c_tau) > 0, rhs / np.abs(c_tau), np.inf)
    return bound.min(axis=0)


@dataclass
class Verification:
    """The three checks of an answer (see the module docstring).

    Attributes
    ----------
    correction_max : float
        ``max |tau_LP - tau_RNEA| / torque limit`` over nodes and joints.
    correction_rl_max : float or None
        The same with the Rodrigues-Lagrange model (None when not computed).
    model_discrepancy : float or None
        ``max |tau_RNEA - tau_RL| / torque limit``.
    node_use_max : float
        Largest limit use at the nodes (1 = on the limit).
    dense_use_max : float
        Largest limit use on the dense grid.
    dense_factor : int
    dense_worst : dict
        Where the dense-grid maximum is: ``t_s``, ``joint``, ``limit``.
    range_violation : float
        Largest excursion outside the joint ranges on the dense grid (rad, m).
    simulation : dict
        The shooting defects (check 3; empty when ``settings.simulate`` is off): the keys
        of :func:`shooting_defects`, ``position_defect_max`` and ``velocity_defect_max``
        relative to the motion, per-joint absolute defects, where the largest are,
        ``success``, ``message``, ``time_s``.  (Results written before it held the
        open-loop ``terminal_position_error`` and ``terminal_velocity_error`` instead.)
    passed : bool
        Checks 1 and 2 within tolerance.
    reasons : list of str
        What failed, in words.
    tolerances : dict
    """

    correction_max: float
    correction_rl_max: float | None
    model_discrepancy: float | None
    node_use_max: float
    dense_use_max: float
    dense_factor: int
    dense_worst: dict
    range_violation: float
    simulation: dict
    passed: bool
    reasons: list[str] = field(default_factory=list)
    tolerances: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return _clean(asdict(self))

    @classmethod
    def from_dict(cls, data: dict) -> Verification:
        return cls(**data)


def _clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.floating):
        return _clean(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def dense_check(
    dynamics: PinocchioDynamics,
    actuators: ActuatorModel,
    trajectory: Trajectory,
    payload_kg: float,
    factor: int,
) -> tuple[float, dict, float, Trajectory, np.ndarray]:
    """Largest limit use on the dense grid, where it is, the range excursion, the grid and
    the use ``(M, n)`` there."""
    dense = trajectory.dense(factor)
    tau = dynamics.inverse_dynamics(dense.q, dense.v, dense.a, payload_kg)
    use_rows = row_use(*actuators.inequalities(), tau, dense.v)
    k, r, i = np.unravel_index(np.argmax(use_rows), use_rows.shape)
    names = actuators.row_names()
    worst = {
        "t_s": float(dense.t[k]),
        "joint": dynamics.robot.joint_names[i],
        "limit": names[r],
    }
    top = float(use_rows[k, r, i])
    families = getattr(actuators, "trajectory_limits", None)
    if families:
        tau_r, w = dynamics.split(dense.q, dense.v, dense.a)
        state = drive_state(
            dynamics, actuators, trajectory, dense.t, tau_r, w, dense.v, nodes=dense.t.size
        )
        for fam in families:
            use = fam.use(state, payload_kg)
            j = int(np.argmax(use))
            worst.setdefault("families", {})[fam.name] = {
                "use": float(use[j]),
                "joint": dynamics.robot.joint_names[j],
            }
            if use[j] > top:
                top = float(use[j])
                worst.update(joint=dynamics.robot.joint_names[j], limit=fam.name)
                worst.pop("t_s")  # a family's use is over the motion
    lo, hi = dynamics.robot.limits.lower, dynamics.robot.limits.upper
    excursion = float(max(0.0, np.max(lo - dense.q), np.max(dense.q - hi)))
    return top, worst, excursion, dense, use_rows.max(axis=1)


def _accelerations(dynamics: PinocchioDynamics, q, v, tau, payload_kg: float) -> np.ndarray:
    """Forward dynamics (ABA) row by row: accelerations ``(M, n)`` for states ``(M, n)``."""
    return np.array(
        [dynamics.forward_dynamics(q[j], v[j], tau[j], payload_kg) for j in range(q.shape[0])]
    ).reshape(q.shape)


def shooting_defects(
    dynamics: PinocchioDynamics,
    trajectory: Trajectory,
    tau: np.ndarray,
    payload_kg: float,
    substeps: int = 4,
) -> dict:
    """Per-interval shooting defects of ``trajectory`` under node torques ``tau``.

    Every interval ``[t_k, t_{k+1}]`` is integrated from the node state ``(q_k, v_k)`` with
    the nonlinear forward dynamics under the interpolated torque (linear between ``tau_k``
    and ``tau_{k+1}`` for ``trapezoid``, ``tau_k`` held for ``euler``), by the classic
    fixed-step Runge-Kutta method (RK4) with ``substeps`` steps per interval, all intervals
    at once (``4 substeps (K-1)`` ABA calls: cheap on long motions, and its own error,
    ``O(h^5 / substeps^4)`` per interval, is far below the transcription's).  The defects
    ``q(t_{k+1}) - q_{k+1}`` and ``v(t_{k+1}) - v_{k+1}`` are reported relative to the
    motion: the position defect over the largest joint travel of the motion
    (``max_i (max_k q_ki - min_k q_ki)``, 1 rad when nothing moves) and the rate defect over
    the largest ``|v|`` of the motion (1 rad/s when at rest).

    Nodes sampled from an exact solution show only the torque's interpolation error:
    ``O(h^3)`` in the rate and ``O(h^4)`` in the position (trapezoid, linear torque), one
    order less with euler's held torque.  A trajectory that obeys the scheme (an answer)
    shows the scheme's local error as well: ``O(h^3)`` with the trapezoid (its position rule
    integrates a linear rate, ``h^2 (a_{k+1} - a_k) / 12`` off the quadratic one), ``O(h^2)``
    with euler; ``O(h^2)`` in position where the acceleration jumps (the switching points
    of a limit-riding answer).  Reported, not gated (see the module docstring).

    Parameters
    ----------
    dynamics : PinocchioDynamics
    trajectory : Trajectory
        Node states ``(K, n)``.
    tau : (K, n) array, N m
        Node torques (the LP's).
    payload_kg : float
    substeps : int
        RK4 steps per interval.

    Returns
    -------
    dict
        ``method`` ("shooting"), ``substeps``;
        ``position_defect_max``, ``velocity_defect_max``: largest relative defects;
        ``position_defect``, ``velocity_defect``: largest absolute defect per joint
        (lists of n; rad or m, rad/s or m/s);
        ``position_worst``, ``velocity_worst``: where the largest relative defect is
        (``interval`` k, ``t_s`` = t_k, ``joint`` name);
        ``position_scale``, ``velocity_scale``: the motion's travel and peak rate used;
        ``success``, ``message``, ``time_s``.
    """
    start = time.perf_counter()
    K, n, h = trajectory.nodes, trajectory.n, trajectory.step
    tau = np.asarray(tau, dtype=float).reshape(K, n)
    tau0 = tau[:-1]
    slope = trajectory.scheme_object.torque_slope(tau, h)  # linear (trapezoid) or held (euler)
    substeps = max(int(substeps), 1)
    dt = h / substeps
    q, v = trajectory.q[:-1].copy(), trajectory.v[:-1].copy()

    def acc(qq, vv, s):
        return _accelerations(dynamics, qq, vv, tau0 + slope * s, payload_kg)

    try:
        with np.errstate(over="raise", invalid="raise"):
            for step in range(substeps):
                s = step * dt
                a1 = acc(q, v, s)
                q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
                a2 = acc(q2, v2, s + 0.5 * dt)
                q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
                a3 = acc(q3, v3, s + 0.5 * dt)
                q4, v4 = q + dt * v3, v + dt * a3
                a4 = acc(q4, v4, s + dt)
                q = q + dt / 6 * (v + 2 * v2 + 2 * v3 + v4)
                v = v + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise FloatingPointError("the state left the finite numbers")
    except (ValueError, FloatingPointError, np.linalg.LinAlgError, RuntimeError) as exc:
        return {
            "method": "shooting",
            "substeps": substeps,
            "success": False,
            "message": f"integration failed: {exc}",
            "time_s": time.perf_counter() - start,
        }
    e_q = np.abs(q - trajectory.q[1:])  # (K-1, n)
    e_v = np.abs(v - trajectory.v[1:])
    travel = float(np.max(trajectory.q.max(axis=0) - trajectory.q.min(axis=0)))
    peak = float(np.max(np.abs(trajectory.v)))
    q_scale = travel if travel > 1e-12 else 1.0
    v_scale = peak if peak > 1e-12 else 1.0
    names = dynamics.robot.joint_names

    def worst(e):
        k, i = np.unravel_index(np.argmax(e), e.shape)
        return {"interval": int(k), "t_s": float(trajectory.t[k]), "joint": names[i]}

    return {
        "method": "shooting",
        "substeps": substeps,
        "position_defect_max": float(e_q.max()) / q_scale,
        "velocity_defect_max": float(e_v.max()) / v_scale,
        "position_defect": e_q.max(axis=0).tolist(),
        "velocity_defect": e_v.max(axis=0).tolist(),
        "position_worst": worst(e_q),
        "velocity_worst": worst(e_v),
        "position_scale": q_scale,
        "velocity_scale": v_scale,
        "success": True,
        "message": "ok",
        "time_s": time.perf_counter() - start,
    }


def verify(
    dynamics: PinocchioDynamics,
    actuators: ActuatorModel,
    trajectory: Trajectory,
    payload_kg: float,
    tau_lp: np.ndarray,
    settings: SolverSettings,
    hand_model=None,
) -> tuple[Verification, np.ndarray]:
    """Run the three checks; returns the verification and the correction torques ``(K, n)``.

    Parameters
    ----------
    dynamics : PinocchioDynamics
    actuators : ActuatorModel
    trajectory : Trajectory
        Final trajectory.
    payload_kg : float
    tau_lp : (K, n) array
        Torques of the LP that produced the trajectory (its linear model), N m.
    settings : SolverSettings
    hand_model : RodriguesLagrangeModel, optional
        For the independent correction torques; skipped when None.  It is given the
        dynamics' armature (the task's rotor inertia, which the URDF does not hold).
    """
    scale = torque_scale(actuators)
    tau_check = dynamics.inverse_dynamics(trajectory.q, trajectory.v, trajectory.a, payload_kg)
    correction = float(np.max(np.abs(tau_lp - tau_check) / scale))
    correction_rl = discrepancy = None
    armature = getattr(dynamics, "armature", None)
    if hand_model is not None and armature is not None and np.any(armature):
        # the URDF has no rotor inertia: the hand model takes the one the task gave
        hand_model = hand_model.with_armature(armature)
    if hand_model is not None:
        # every node in one call: the model computes over the (K, n) arrays at once
        tau_rl = hand_model.inverse_dynamics(trajectory.q, trajectory.v, trajectory.a, payload_kg)
        correction_rl = float(np.max(np.abs(tau_lp - tau_rl) / scale))
        discrepancy = float(np.max(np.abs(tau_check - tau_rl) / scale))
    node_use = float(np.max(actuators.usage(tau_check, trajectory.v)))
    dense_use, worst, excursion, _, _ = dense_check(
        dynamics, actuators, trajectory, payload_kg, settings.dense_factor
    )
    sim = shooting_defects(dynamics, trajectory, tau_lp, payload_kg) if settings.simulate else {}

    reasons = []
    if correction > settings.correction_tolerance:
        reasons.append(
            f"LP torques differ from the nonlinear dynamics by {100 * correction:.3g} % "
            "of the limit "
            f"(tolerance {100 * settings.correction_tolerance:.3g} %)"
        )
    if correction_rl is not None and discrepancy is not None and discrepancy > 1e-6:
        reasons.append(
            f"Pinocchio and the Rodrigues-Lagrange model disagree by {discrepancy:.3g} of the limit"
        )
    if node_use > 1 + settings.violation_tolerance:
        reasons.append(f"a limit is exceeded at the nodes (use {node_use:.6g})")
    if dense_use > 1 + settings.dense_tolerance:
        reasons.append(
            f"between the nodes the limits are exceeded by {100 * (dense_use - 1):.3g} % "
            f"({worst['joint']}, {worst['limit']}, t = {worst.get('t_s', math.nan):.4g} s; "
            f"tolerance {100 * settings.dense_tolerance:.3g} %): use more nodes"
        )
    # the ranges hold at the nodes and the position's control points, whose hull holds the
    # curve: between them only the LP's feasibility error remains (see RANGE_TOLERANCE)
    span = dynamics.robot.limits.upper - dynamics.robot.limits.lower
    finite_span = span[np.isfinite(span)]
    range_tolerance = RANGE_TOLERANCE * (float(finite_span.min()) if finite_span.size else 1.0)
    if excursion > range_tolerance:
        reasons.append(
            f"a joint leaves its range between nodes by {excursion:.3g} (tolerance "
            f"{range_tolerance:.3g}, {100 * RANGE_TOLERANCE:.2g} % of the narrowest range)"
        )
    verification = Verification(
        correction_max=correction,
        correction_rl_max=correction_rl,
        model_discrepancy=discrepancy,
        node_use_max=node_use,
        dense_use_max=dense_use,
        dense_factor=settings.dense_factor,
        dense_worst=worst,
        range_violation=excursion,
        simulation=sim,
        passed=not reasons,
        reasons=reasons,
        tolerances={
            "correction": settings.correction_tolerance,
            "dense": settings.dense_tolerance,
            "violation": settings.violation_tolerance,
        },
    )
    return verification, tau_check
