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
3. **Forward simulation**: the nonlinear dynamics (ABA, with the payload) integrated
   with an adaptive Runge-Kutta method (scipy's DOP853) under the LP torques (linear between
   nodes for ``trapezoid``, held for ``euler``), and the terminal error it reaches.  Open-loop
   simulation of a motion that rides the limits amplifies any error, so this check is
   reported but does not decide the status.

The status ``converged`` needs checks 1 and 2 within tolerance.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .actuators import ActuatorModel
from .dynamics.pinocchio_ import PinocchioDynamics
from .settings import SolverSettings
from .trajectory import Trajectory

#: largest excursion outside a joint range between the check points, as a fraction of the
#: narrowest joint range
RANGE_TOLERANCE = 1e-4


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
        ``terminal_position_error`` (rad), ``terminal_velocity_error`` (rad/s), both the
        largest over joints, ``success``, ``message``, ``time_s``.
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
    c_tau, c_v, rhs = actuators.inequalities()
    use_rows = (c_tau[None] * tau[:, None, :] + c_v[None] * dense.v[:, None, :]) / rhs[None]
    k, r, i = np.unravel_index(np.argmax(use_rows), use_rows.shape)
    names = actuators.row_names()
    worst = {
        "t_s": float(dense.t[k]),
        "joint": dynamics.robot.joint_names[i],
        "limit": names[r],
    }
    lo, hi = dynamics.robot.limits.lower, dynamics.robot.limits.upper
    excursion = float(max(0.0, np.max(lo - dense.q), np.max(dense.q - hi)))
    return float(use_rows[k, r, i]), worst, excursion, dense, use_rows.max(axis=1)


def simulate(
    dynamics: PinocchioDynamics,
    trajectory: Trajectory,
    tau: np.ndarray,
    payload_kg: float,
    rtol: float = 1e-8,
    atol: float = 1e-10,
) -> dict:
    """Integrate the nonlinear dynamics under ``tau`` ``(K, n)`` from the start state."""
    from scipy.integrate import solve_ivp  # imported here: slow to import, used only here
    t_nodes = trajectory.t
    n = trajectory.n
    h = trajectory.step
    if trajectory.scheme == "trapezoid":
        slopes = np.diff(tau, axis=0) / h  # (K-1, n)

        def torque(t):
            k = min(max(int(t / h), 0), len(t_nodes) - 2)
            return tau[k] + slopes[k] * (t - t_nodes[k])

    else:

        def torque(t):
            k = min(int(t / h + 1e-12), len(t_nodes) - 1)
            return tau[k]

    def rhs(t, y):
        q, v = y[:n], y[n:]
        return np.concatenate([v, dynamics.forward_dynamics(q, v, torque(t), payload_kg)])

    start = time.perf_counter()
    y0 = np.concatenate([trajectory.q[0], trajectory.v[0]])
    # the held torques of euler jump at the nodes: let the integrator restart there
    try:
        if trajectory.scheme == "euler":
            y = y0
            ok, message = True, "ok"
            for k in range(len(t_nodes) - 1):
                sol = solve_ivp(
                    rhs, (t_nodes[k], t_nodes[k + 1]), y, method="DOP853", rtol=rtol, atol=atol
                )
                ok = ok and sol.success
                y = sol.y[:, -1]
            message = "ok" if ok else "integration failed"
        else:
            sol = solve_ivp(
                rhs, (t_nodes[0], t_nodes[-1]), y0, method="DOP853", rtol=rtol, atol=atol
            )
            y = sol.y[:, -1]
            ok = bool(sol.success)
            message = "ok" if ok else str(sol.message)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        return {
            "success": False,
            "message": f"integration failed: {exc}",
            "time_s": time.perf_counter() - start,
        }
    q_end, v_end = y[:n], y[n:]
    return {
        "terminal_position_error": float(np.max(np.abs(q_end - trajectory.q[-1]))),
        "terminal_velocity_error": float(np.max(np.abs(v_end - trajectory.v[-1]))),
        "terminal_position": q_end.tolist(),
        "terminal_velocity": v_end.tolist(),
        "success": ok,
        "message": message,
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
        For the independent correction torques; skipped when None.
    """
    scale = torque_scale(actuators)
    tau_check = dynamics.inverse_dynamics(trajectory.q, trajectory.v, trajectory.a, payload_kg)
    correction = float(np.max(np.abs(tau_lp - tau_check) / scale))
    correction_rl = discrepancy = None
    if hand_model is not None:
        tau_rl = np.array(
            [
                hand_model.inverse_dynamics(
                    trajectory.q[k], trajectory.v[k], trajectory.a[k], payload_kg
                )
                for k in range(trajectory.nodes)
            ]
        )
        correction_rl = float(np.max(np.abs(tau_lp - tau_rl) / scale))
        discrepancy = float(np.max(np.abs(tau_check - tau_rl) / scale))
    node_use = float(np.max(actuators.usage(tau_check, trajectory.v)))
    dense_use, worst, excursion, _, _ = dense_check(
        dynamics, actuators, trajectory, payload_kg, settings.dense_factor
    )
    sim = simulate(dynamics, trajectory, tau_lp, payload_kg) if settings.simulate else {}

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
            f"({worst['joint']}, {worst['limit']}, t = {worst['t_s']:.4g} s; tolerance "
            f"{100 * settings.dense_tolerance:.3g} %): use more nodes"
        )
    # the ranges hold exactly at the nodes and midpoints; between them the interpolated
    # position may bulge out by a second-order amount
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
