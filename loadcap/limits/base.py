r"""What every limit family answers: its rows for the LP and its own use.

Two kinds of family, as in pink's ``limits/`` and toppra's ``constraint/``:

:class:`PointLimit`
    Linear rows that hold at every check point, in the torque and the rate of one joint::

        c_tau[r, i] tau_i + c_v[r, i] qdot_i <= rhs[r, i]          (r rows, n joints)

    (:meth:`PointLimit.inequalities`).  Their *use* is :func:`row_use`,
    ``(c_tau tau + c_v qdot) / rhs``: 1 on the limit, above 1 beyond it.  This is the one
    place that formula is written; :func:`row_coefficients` is the same use split into the
    part without payload and the part per kilogram (the torques are affine in the mass).
    The actuator models (:mod:`loadcap.actuators`: box, linear torque-speed) are point limits;
    friction (:mod:`loadcap.limits.friction`) transforms their rows.

:class:`TrajectoryLimit`
    Rows that couple check points or the whole motion (a torque rate, a power, an RMS
    torque).  A family gives

    - :meth:`~TrajectoryLimit.lp_rows`: linearised rows ``G d <= h`` in the LP's step ``d``
      (normalised: 1 is the limit), from the linear map of the drive torque
      (:func:`drive_torque_map`);
    - :meth:`~TrajectoryLimit.payload_rows`: for a *fixed* motion, rows ``g + m s <= 1``
      in the payload mass ``m`` (exact), which :mod:`loadcap.capacity` stacks with the
      actuator rows to find the payload a trajectory carries in closed form;
    - :meth:`~TrajectoryLimit.use`: its use per joint on any sampled motion (the check
      points, the dense grid of the verification, the figures).

The *drive torque* is what the drive must supply: the rigid-body torque (with armature)
plus friction, ``tau_m = tau + b qdot + c sign(qdot)`` (:class:`DriveState`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

#: rates below this (rad/s, m/s) count as rest at an end of the motion (round-off of a goal
#: reached at rest)
AT_REST = 1e-9


def at_rest(v) -> bool:
    """The rates ``(n,)`` of an end are zero (within :data:`AT_REST`)."""
    return bool(np.all(np.abs(np.asarray(v, dtype=float)) <= AT_REST))


def row_use(c_tau, c_v, rhs, tau, v) -> np.ndarray:
    """Use ``(c_tau tau + c_v qdot) / rhs`` of every row, the one formula of it.

    Parameters
    ----------
    c_tau, c_v, rhs : (r, n) arrays
    tau : (..., n) array, N m
    v : (..., n) array, rad/s

    Returns
    -------
    (..., r, n) array
        1 on the limit, above 1 beyond it.
    """
    tau = np.asarray(tau, dtype=float)[..., None, :]
    v = np.asarray(v, dtype=float)[..., None, :]
    return (c_tau * tau + c_v * v) / rhs


def row_coefficients(c_tau, c_v, rhs, tau_robot, w, v) -> tuple[np.ndarray, np.ndarray]:
    """:func:`row_use` of ``tau = tau_robot + m w`` as ``g + m s``: ``(g, s)``, ``(..., r, n)``.

    ``tau_robot, w, v`` are ``(..., n)``: torques without payload (N m), torque per kg of
    payload (N m/kg), rates (rad/s).
    """
    g = row_use(c_tau, c_v, rhs, tau_robot, v)
    s = row_use(c_tau, np.zeros_like(c_v), rhs, w, np.zeros_like(w))
    return g, s


class PointLimit(ABC):
    """Linear rows in ``(tau_i, qdot_i)`` that hold at every check point."""

    @abstractmethod
    def inequalities(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``c_tau, c_v, rhs``, ``(r, n)`` arrays; row ``r`` of joint ``i`` involves only
        ``tau_i`` and ``qdot_i``; ``rhs > 0``."""

    def usage(self, tau: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Largest row use per joint, shape of ``tau``: 1 on the limit, > 1 beyond it."""
        return row_use(*self.inequalities(), tau, qdot).max(axis=-2)

    def row_names(self) -> list[str]:
        """A short name per row (same order as :meth:`inequalities`)."""
        return [f"row {r}" for r in range(self.inequalities()[0].shape[0])]


@dataclass
class DriveState:
    """A sampled motion as the trajectory families see it.

    Attributes
    ----------
    t : (M,) array, s
        Sample times, increasing (the nodes, or a dense grid).
    tau_robot, w : (M, n) arrays
        Rigid-body torque without payload (armature included), N m, and per kg of payload,
        N m/kg: ``tau = tau_robot + m w``.
    v : (M, n) array, rad/s
    viscous, coulomb : (n,) arrays
        ``b`` (N m s/rad) and ``c`` (N m): the drive supplies ``tau + b v + c sign(v)``.
    nodes : int
        How many of the samples, first, are the time-ordered nodes (the rest: midpoints).
    hold_start, hold_goal : ((n,), (n,)) pairs or None
        ``(tau_robot, w)`` of holding still at the start and at the goal, when the motion
        starts or ends at rest (the torque before and after the motion).
    """

    t: np.ndarray
    tau_robot: np.ndarray
    w: np.ndarray
    v: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    nodes: int = 0
    hold_start: tuple[np.ndarray, np.ndarray] | None = None
    hold_goal: tuple[np.ndarray, np.ndarray] | None = None

    def smooth_torque(self, payload_kg: float) -> np.ndarray:
        """``tau + b v`` ``(M, n)``, N m: the drive torque without Coulomb friction."""
        return self.tau_robot + payload_kg * self.w + self.viscous * self.v

    def coulomb_sign(self, payload_kg: float) -> np.ndarray:
        """``sign(v)`` ``(M, n)``; at rest the sign that makes ``|tau_m|`` largest (static
        friction may oppose the drive: the conservative side)."""
        sign = np.sign(self.v)
        rest = sign == 0
        if np.any(rest):
            worst = np.sign(self.smooth_torque(payload_kg))
            sign = np.where(rest, np.where(worst == 0, 1.0, worst), sign)
        return sign

    def drive_torque(self, payload_kg: float) -> np.ndarray:
        """``tau + b v + c sign(v)`` ``(M, n)``, N m (worst sign at rest)."""
        return self.smooth_torque(payload_kg) + self.coulomb * self.coulomb_sign(payload_kg)


def per_joint(values, n: int, what: str) -> np.ndarray:
    """``values`` as an ``(n,)`` float array (one number: every joint); InputError when it
    is not a vector of numbers or has the wrong length.  The ratings' checks of sign and
    size come after (:func:`positive_rating`,
    :func:`loadcap.limits.friction.nonnegative_vector`)."""
    from ..errors import InputError

    try:
        arr = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {values!r} is not a vector of numbers") from None
    if arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise InputError(f"{what}: expected {n} values (one per joint), got {arr.size}")
    return arr


def positive_rating(values, n: int, what: str, joint_names=None) -> np.ndarray:
    """``values`` as an ``(n,)`` array of positive finite numbers (one number: every joint).

    Raises
    ------
    InputError
        Naming the joint and its value when one is not positive and finite.
    """
    from ..errors import InputError

    arr = per_joint(values, n, what)
    for i, x in enumerate(arr):
        if not (np.isfinite(x) and 0 < x < 1e12):
            name = joint_names[i] if joint_names else f"{i + 1}"
            raise InputError(
                f"{what} of joint {name!r} is {float(x)!r}; it must be a positive finite number"
            )
    return arr


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Weights ``(M,)`` of the trapezoid rule on the samples ``t`` ``(M,)``, s."""
    t = np.asarray(t, dtype=float)
    w = np.zeros(t.size)
    if t.size >= 2:
        dt = np.diff(t)
        w[:-1] += dt / 2
        w[1:] += dt / 2
    return w


class TrajectoryLimit(ABC):
    """A limit over several check points or the whole motion, per joint."""

    #: short name, as in the task file and the reports
    name: str = ""
    #: unit of :attr:`limit`
    unit: str = ""

    @property
    @abstractmethod
    def limit(self) -> np.ndarray:
        """The rating per joint ``(n,)`` (in :attr:`unit`)."""

    @abstractmethod
    def use(self, state: DriveState, payload_kg: float) -> np.ndarray:
        """Largest use per joint ``(n,)`` on the sampled motion (1 = on the limit)."""

    @abstractmethod
    def payload_rows(self, state: DriveState) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``g + m s <= 1`` of the fixed motion, exact in the mass: ``(g, s)``, ``(X, n)``."""

    @abstractmethod
    def lp_rows(self, lp: LPContext) -> tuple[sp.csr_matrix, np.ndarray]:
        """Linearised rows ``G d <= h`` in the LP's step (normalised: 1 is the limit)."""

    def to_dict(self) -> dict:
        """Task-file keys of this family."""
        return {self.name: self.limit.tolist()}


@dataclass
class LPContext:
    """What a family needs to write its LP rows.

    Attributes
    ----------
    layout : loadcap.transcription.Layout
    points : loadcap.trajectory.CheckPoints
        The LP's check points; their first ``K`` are the nodes.
    state : DriveState
        The iterate sampled at the check points, with its payload ``payload_kg``.
    payload_kg : float
    tau_map : sparse (C n, size)
        The step's change of ``tau + b v`` at every check point (row ``c n + i``).
    v_map : sparse (C n, size)
        The step's change of the rate at every check point.
    restoration : bool
        The LP restores feasibility at zero payload.
    lin : loadcap.dynamics.pinocchio_.Linearisation, optional
        The torques and derivatives at the check points.
    a_nodes : (K, n) array, optional
        The iterate's accelerations at the nodes, rad/s^2.
    """

    layout: object
    points: object
    state: DriveState
    payload_kg: float
    tau_map: sp.csr_matrix
    v_map: sp.csr_matrix
    restoration: bool = False
    lin: object = None
    a_nodes: np.ndarray | None = None


def drive_torque_map(layout, lin, points, viscous) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Linear maps of the step ``d`` onto ``tau + b v`` and ``v`` at the check points.

    ``tau ~ tau^0 + D_q dq + D_v dv + D_a da + w dm`` (or the torque columns, when the
    layout has them) and ``v`` through the rate stencil; ``b`` is the viscous friction
    ``(n,)``, N m s/rad.

    Returns
    -------
    tau_map, v_map : sparse (C n, layout.size)
    """
    n = layout.n
    C = points.count
    row = np.arange(C * n).reshape(C, n)
    jj = np.arange(n)[None, None, :]
    row3 = np.broadcast_to(row[..., None], (C, n, n))
    column_of = {"q": layout.q, "v": layout.v, "a": layout.a}
    tau_blocks = []
    if layout.torques:
        cols = layout.tau(np.arange(C)[:, None], np.arange(n)[None, :])
        tau_blocks.append((row.reshape(-1), cols.reshape(-1), np.ones(C * n)))
    else:
        for kind, D in (("q", lin.dtau_dq), ("v", lin.dtau_dv), ("a", lin.dtau_da)):
            for src, idx, weight in points.stencil[kind]:
                cols = np.broadcast_to(column_of[src](idx[:, None, None], jj), (C, n, n))
                vals = D * weight[:, None, None]
                tau_blocks.append((row3.reshape(-1), cols.reshape(-1), vals.reshape(-1)))
        tau_blocks.append((row.reshape(-1), np.zeros(C * n, dtype=int), lin.w.reshape(-1)))
    v_blocks = []
    for src, idx, weight in points.stencil["v"]:
        cols = column_of[src](idx[:, None], np.arange(n)[None, :])
        vals = np.broadcast_to(weight[:, None], (C, n))
        v_blocks.append((row.reshape(-1), cols.reshape(-1), vals.reshape(-1)))
        tau_blocks.append(
            (row.reshape(-1), cols.reshape(-1), (vals * np.asarray(viscous)[None, :]).reshape(-1))
        )

    def assemble(blocks):
        r = np.concatenate([b[0] for b in blocks])
        c = np.concatenate([b[1] for b in blocks])
        v = np.concatenate([b[2] for b in blocks])
        keep = v != 0.0
        return sp.csr_matrix((v[keep], (r[keep], c[keep])), shape=(C * n, layout.size))

    return assemble(tau_blocks), assemble(v_blocks)


def stack_rows(parts: list[tuple[sp.csr_matrix, np.ndarray]], size: int):
    """``(G, h)`` of several row blocks, one sparse matrix and one vector."""
    parts = [p for p in parts if p[0].shape[0]]
    if not parts:
        return sp.csr_matrix((0, size)), np.zeros(0)
    return sp.vstack([p[0] for p in parts], format="csr"), np.concatenate([p[1] for p in parts])


def two_sided(G: sp.csr_matrix, use0: np.ndarray, bound, clip: bool = True):
    """Rows ``-bound <= use0 + G d <= bound`` as ``G d <= h`` (``h`` clipped at 0, so that an
    iterate a hair over a limit keeps ``d = 0`` feasible)."""
    bound = np.broadcast_to(np.asarray(bound, dtype=float), use0.shape)
    h = np.concatenate([bound - use0, bound + use0])
    if clip:
        h = np.maximum(h, 0.0)
    return sp.vstack([G, -G], format="csr"), h
