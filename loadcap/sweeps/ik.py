"""Inverse kinematics of the payload frame's position: damped least squares (Pinocchio).

A Cartesian goal is a world position of the payload frame's origin (m).  From a seed
configuration (the task's goal) the iteration

.. math::

    \\Delta\\theta = J^T (J J^T + \\lambda^2 I)^{-1} (p^* - p(\\theta)),
    \\qquad \\theta \\leftarrow \\Pi(\\theta + \\Delta\\theta)

with ``J`` the 3 x n position rows of the frame Jacobian (world-aligned axes), the step
shortened to at most ``max_step`` rad, and ``Pi`` the clip onto the joint ranges, runs until
the position error is below ``tolerance``.  Only the position is asked for: on an arm with
more than three joints the orientation follows from the minimum-norm steps from the seed
(the seed's orientation is kept as far as the position allows).  A target that the
iteration cannot reach (beyond the arm's reach, or only outside the joint ranges) is
reported as unreachable with the closest approach found.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..robot import Robot


@dataclass
class IKResult:
    """Outcome of :func:`position_ik`.

    Attributes
    ----------
    theta : (n,) array
        Joint coordinates reached (rad, m).
    error_m : float
        Distance left between the frame and the target, m.
    reached : bool
        ``error_m <= tolerance``.
    iterations : int
    """

    theta: np.ndarray
    error_m: float
    reached: bool
    iterations: int

    @property
    def message(self) -> str:
        if self.reached:
            return ""
        return (
            f"inverse kinematics: the payload frame gets no closer than {self.error_m:.3g} m to "
            "the target (out of reach within the joint ranges)"
        )


def position_ik(
    robot: Robot,
    target: np.ndarray,
    seed: np.ndarray,
    tolerance: float = 1e-5,
    damping: float = 1e-2,
    max_step: float = 0.2,
    max_iterations: int = 500,
) -> IKResult:
    """Joint coordinates that put the payload frame's origin at ``target`` (m, world).

    Parameters
    ----------
    robot : Robot
    target : (3,) array, m
    seed : (n,) array
        Starting configuration (rad, m).
    tolerance : float, m
    damping : float, m
        ``lambda`` of the damped least squares.
    max_step : float, rad (m)
        Largest joint change of one step (inf-norm).
    max_iterations : int
    """
    target = np.asarray(target, dtype=float).reshape(3)
    theta = np.clip(np.asarray(seed, dtype=float).copy(), robot.limits.lower, robot.limits.upper)
    model, data, fid = robot.model, robot.data, robot.payload_frame_id
    best_theta, best_error = theta.copy(), np.inf
    stalled = 0
    for iteration in range(1, max_iterations + 1):
        q = robot.configuration(theta)
        jacobian = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        # computeFrameJacobian leaves the joint placements current; the frame's follows
        pin.updateFramePlacement(model, data, fid)
        error = target - data.oMf[fid].translation
        norm = float(np.linalg.norm(error))
        if norm < best_error - 1e-12:
            best_theta, best_error = theta.copy(), norm
            stalled = 0
        else:
            stalled += 1
        if norm <= tolerance:
            return IKResult(theta, norm, True, iteration)
        if stalled >= 25:
            break
        gram = jacobian @ jacobian.T + damping**2 * np.eye(3)
        step = jacobian.T @ np.linalg.solve(gram, error)
        largest = float(np.max(np.abs(step))) if step.size else 0.0
        if largest > max_step:
            step *= max_step / largest
        theta = np.clip(theta + step, robot.limits.lower, robot.limits.upper)
    return IKResult(best_theta, best_error, best_error <= tolerance, max_iterations)


def reach(
    robot: Robot,
    target: np.ndarray,
    seeds: list[np.ndarray],
    tolerance: float = 1e-5,
    restarts: int = 8,
    rng_seed: int = 20130101,
) -> IKResult:
    """:func:`position_ik` from each of ``seeds`` in turn, then from ``restarts``
    configurations drawn uniformly within the joint ranges (``[-pi, pi]`` where a range is
    unbounded; the same draws for every target); the first that reaches the target, or the
    closest approach of all.

    Restarts matter at a singular seed (an arm stretched out: the Jacobian loses the
    direction to the target, and damped least squares cannot leave it) and at a joint range
    that blocks the branch the seed is on.
    """
    rng = np.random.default_rng(rng_seed)
    lower = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    upper = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    starts = [np.asarray(s, dtype=float) for s in seeds]
    starts += [rng.uniform(lower, upper) for _ in range(restarts)]
    best: IKResult | None = None
    for start in starts:
        result = position_ik(robot, target, start, tolerance=tolerance)
        if result.reached:
            return result
        if best is None or result.error_m < best.error_m:
            best = result
    return best
