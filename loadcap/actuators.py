"""Actuator models: which (torque, speed) pairs a joint's drive can deliver.

Every model expresses itself as the same linear rows, per joint ``i`` and row ``r``::

    c_tau[r, i] * tau_i + c_v[r, i] * qdot_i <= rhs[r, i]

(:meth:`ActuatorModel.inequalities`), which is what the LP needs at every node.  A row's
*use* is ``(c_tau tau + c_v qdot) / rhs``: 1 on the limit, above 1 beyond it
(:meth:`ActuatorModel.usage`, :func:`loadcap.limits.row_use`).  The models are the
point-wise limit families (:class:`loadcap.limits.PointLimit`); friction, armature and the
limits over the whole motion wrap them in a :class:`loadcap.limits.DriveTrain`.

``box``
    ``|tau_i| <= effort_i`` and ``|qdot_i| <= velocity_i`` (the URDF's limits).
``linear``
    the seed's motor characteristic, a linear torque-speed curve:
    ``|tau_i| <= K1_i - K2_i |qdot_i|`` with stall torque ``K1`` and
    ``K2 = K1 / no_load_speed``; optionally ``|tau_i| <= peak_torque_i`` too.  Four rows
    ``+-tau +- K2 qdot <= K1`` describe the diamond; the speed limit ``|qdot| <= K1/K2``
    follows from them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence

import numpy as np

from .errors import InputError
from .limits.base import PointLimit, row_use
from .robot import Robot, require_limits


def _positive_vector(values, n: int | None, what: str) -> np.ndarray:
    """``values`` as an ``(n,)`` array of positive finite numbers (``n=None``: any length >= 1)."""
    try:
        arr = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {values!r} is not a vector of numbers") from None
    if n is None:
        n = arr.size
    if arr.size != n or n == 0:
        expected = n if n else "at least 1"
        raise InputError(f"{what}: expected {expected} values (one per joint), got {arr.size}")
    bad = [i for i, x in enumerate(arr) if not (np.isfinite(x) and 0 < x < 1e9)]
    if bad:
        raise InputError(
            f"{what}: entry {bad[0]} (joint {bad[0] + 1}) is {float(arr[bad[0]])!r}; "
            "each must be a positive finite number"
        )
    return arr


class ActuatorModel(PointLimit, ABC):
    """Abstract actuator model of an ``n``-joint arm."""

    kind: str = ""

    @property
    @abstractmethod
    def n(self) -> int:
        """Number of joints."""

    @abstractmethod
    def inequalities(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear rows ``c_tau * tau + c_v * qdot <= rhs``.

        Returns
        -------
        c_tau, c_v, rhs : (r, n) arrays
            Row ``r`` of joint ``i`` involves only ``tau_i`` and ``qdot_i``; ``rhs > 0``.
        """

    @abstractmethod
    def torque_bounds(self, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque envelope at speeds ``qdot`` ``(..., n)``: ``(lower, upper)``, N m.

        Where the speed itself is beyond the limit, ``lower > upper``.
        """

    @abstractmethod
    def to_dict(self) -> dict:
        """Plain description, to rebuild the model with :func:`actuators_from_dict`."""

    @property
    def speed_limits(self) -> np.ndarray:
        """Largest ``|qdot_i|`` the rows allow (at zero torque), ``(n,)``, rad/s (m/s).

        Read off the rows here; the subclasses give it in closed form.
        """
        _, c_v, rhs = self.inequalities()
        ratio = np.full(rhs.shape, np.inf)
        np.divide(rhs, np.abs(c_v), out=ratio, where=c_v != 0)
        return ratio.min(axis=0)

    def usage(self, tau: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Largest row use per joint: ``max_r (c_tau tau + c_v qdot) / rhs``, shape of ``tau``.

        1 means on the limit; > 1 beyond it.
        """
        return row_use(*self.inequalities(), tau, qdot).max(axis=-2)

    def row_names(self) -> list[str]:
        """A short name per row (same order as :meth:`inequalities`)."""
        return [f"row {r}" for r in range(self.inequalities()[0].shape[0])]


class BoxActuators(ActuatorModel):
    """``|tau_i| <= effort_i`` and ``|qdot_i| <= velocity_i``.

    Parameters
    ----------
    effort : (n,) array, N m (N for prismatic joints)
    velocity : (n,) array, rad/s (m/s)
    """

    kind = "box"

    def __init__(self, effort: Sequence[float], velocity: Sequence[float]) -> None:
        self.effort = _positive_vector(effort, None, "box effort")
        self.velocity = _positive_vector(velocity, self.effort.size, "box velocity")

    @classmethod
    def from_robot(cls, robot: Robot) -> BoxActuators:
        """The URDF's effort and velocity limits (refused when missing or absurd).

        Raises
        ------
        LimitError
            Naming each joint whose effort or velocity limit is missing or absurd.
        """
        require_limits(robot, ("effort", "velocity"))
        return cls(robot.limits.effort, robot.limits.velocity)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.effort.size

    @property
    def speed_limits(self) -> np.ndarray:
        """``velocity``, rad/s (m/s)."""
        return self.velocity.copy()

    def inequalities(self):
        """Rows ``+-tau <= effort`` and ``+-qdot <= velocity``."""
        one, zero = np.ones(self.n), np.zeros(self.n)
        c_tau = np.stack([one, -one, zero, zero])
        c_v = np.stack([zero, zero, one, -one])
        rhs = np.stack([self.effort, self.effort, self.velocity, self.velocity])
        return c_tau, c_v, rhs

    def row_names(self):
        """Names of the four rows of :meth:`inequalities`."""
        return ["torque upper", "torque lower", "speed upper", "speed lower"]

    def torque_bounds(self, qdot):
        """``(-effort, effort)`` where ``|qdot| <= velocity``; an empty interval elsewhere."""
        qdot = np.asarray(qdot, dtype=float)
        ok = np.abs(qdot) <= self.velocity
        return np.where(ok, -self.effort, np.inf), np.where(ok, self.effort, -np.inf)

    def to_dict(self):
        """``{"model": "box", "effort": [...], "velocity": [...]}``."""
        return {"model": "box", "effort": self.effort.tolist(), "velocity": self.velocity.tolist()}


class LinearTorqueSpeed(ActuatorModel):
    """Linear torque-speed curve ``|tau_i| <= K1_i - K2_i |qdot_i|`` (the seed's motors).

    Parameters
    ----------
    stall_torque : (n,) array, N m
        ``K1``: the torque at zero speed.
    no_load_speed : (n,) array, rad/s
        The speed at zero torque; ``K2 = K1 / no_load_speed`` (N m s/rad).
    peak_torque : (n,) array, N m, optional
        A further cap ``|tau_i| <= peak_torque_i`` (e.g. a gearbox rating).
    """

    kind = "linear"

    def __init__(
        self,
        stall_torque: Sequence[float],
        no_load_speed: Sequence[float],
        peak_torque: Sequence[float] | None = None,
    ) -> None:
        self.stall_torque = _positive_vector(stall_torque, None, "stall_torque")
        n = self.stall_torque.size
        self.no_load_speed = _positive_vector(no_load_speed, n, "no_load_speed")
        self.peak_torque = (
            None if peak_torque is None else _positive_vector(peak_torque, n, "peak_torque")
        )

    @classmethod
    def from_robot(cls, robot: Robot, peak_torque=None) -> LinearTorqueSpeed:
        """Stall torque = the URDF's effort, no-load speed = the URDF's velocity.

        Raises
        ------
        LimitError
            Naming each joint whose effort or velocity limit is missing or absurd.
        """
        require_limits(robot, ("effort", "velocity"))
        return cls(robot.limits.effort, robot.limits.velocity, peak_torque)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.stall_torque.size

    @property
    def torque_speed_slope(self) -> np.ndarray:
        """``K2`` (N m s/rad)."""
        return self.stall_torque / self.no_load_speed

    @property
    def speed_limits(self) -> np.ndarray:
        """``no_load_speed`` (= ``K1 / K2``), rad/s: the rows allow no faster motion."""
        return self.no_load_speed.copy()

    def inequalities(self):
        """Rows ``+-tau +- K2 qdot <= K1``, then ``+-tau <= peak_torque`` when given."""
        one = np.ones(self.n)
        k1, k2 = self.stall_torque, self.torque_speed_slope
        c_tau = [one, one, -one, -one]
        c_v = [k2, -k2, k2, -k2]
        rhs = [k1, k1, k1, k1]
        if self.peak_torque is not None:
            zero = np.zeros(self.n)
            c_tau += [one, -one]
            c_v += [zero, zero]
            rhs += [self.peak_torque, self.peak_torque]
        return np.stack(c_tau), np.stack(c_v), np.stack(rhs)

    def row_names(self):
        """Names of the rows of :meth:`inequalities`."""
        names = [
            "torque-speed (+tau, +qdot)",
            "torque-speed (+tau, -qdot)",
            "torque-speed (-tau, +qdot)",
            "torque-speed (-tau, -qdot)",
        ]
        if self.peak_torque is not None:
            names += ["peak torque upper", "peak torque lower"]
        return names

    def torque_bounds(self, qdot):
        """``+-(K1 - K2 |qdot|)``, capped by ``peak_torque``; empty beyond the no-load speed."""
        qdot = np.asarray(qdot, dtype=float)
        upper = self.stall_torque - self.torque_speed_slope * np.abs(qdot)
        if self.peak_torque is not None:
            upper = np.minimum(upper, self.peak_torque)
        return -upper, upper

    def to_dict(self):
        """``{"model": "linear", "stall_torque": [...], "no_load_speed": [...]}`` (+ peak)."""
        d = {
            "model": "linear",
            "stall_torque": self.stall_torque.tolist(),
            "no_load_speed": self.no_load_speed.tolist(),
        }
        if self.peak_torque is not None:
            d["peak_torque"] = self.peak_torque.tolist()
        return d


def actuators_from_dict(data: Mapping, robot: Robot | None = None) -> ActuatorModel:
    """Build an actuator model from :meth:`ActuatorModel.to_dict` or a task file's table.

    Parameters
    ----------
    data : mapping
        ``model`` (``"box"``, the default, or ``"linear"``) and the model's numbers:
        ``effort``/``velocity`` for ``box``; ``stall_torque``/``no_load_speed`` and
        optionally ``peak_torque`` for ``linear``; and optionally the drive-train keys of
        :mod:`loadcap.limits.drive_train` (friction, armature, torque rate, power, RMS),
        which make it a :class:`~loadcap.limits.DriveTrain`.
    robot : Robot, optional
        Missing numbers are taken from its URDF limits (effort -> stall torque, velocity ->
        no-load speed), and every vector must have one entry per joint of it.

    Raises
    ------
    InputError
        Unknown model or key, missing numbers without a robot, wrong lengths, non-positive
        values.
    LimitError
        A number taken from the robot whose URDF limit is missing or absurd.
    """
    if not isinstance(data, Mapping):
        raise InputError(f"actuators: expected a table (mapping), got {type(data).__name__}")
    from .limits.drive_train import drive_train_from_dict, has_drive_keys

    if has_drive_keys(data):  # friction, armature, rate, power, RMS: a drive train
        return drive_train_from_dict(data, robot)
    data = dict(data)
    kind = data.pop("model", "box")
    if kind == "box":
        allowed = {"effort", "velocity"}
    elif kind == "linear":
        allowed = {"stall_torque", "no_load_speed", "peak_torque"}
    else:
        raise InputError(f"actuators: unknown model {kind!r}; use 'box' or 'linear'")
    unknown = sorted(map(str, set(data) - allowed))
    if unknown:
        raise InputError(
            f"actuators: unknown key(s) {', '.join(unknown)} for model {kind!r}; allowed: "
            f"model, {', '.join(sorted(allowed))}"
        )
    if robot is not None:
        for key, values in data.items():
            if values is not None and np.size(values) != robot.nv:
                raise InputError(
                    f"actuators: {key} has {np.size(values)} values; robot {robot.name!r} has "
                    f"{robot.nv} joints ({', '.join(robot.joint_names)})"
                )
    if kind == "box":
        if robot is not None and ("effort" not in data or "velocity" not in data):
            missing = [w for w in ("effort", "velocity") if w not in data]
            require_limits(robot, missing)
        effort = data.get("effort", None if robot is None else robot.limits.effort)
        velocity = data.get("velocity", None if robot is None else robot.limits.velocity)
        if effort is None or velocity is None:
            raise InputError("actuators: the box model needs 'effort' and 'velocity'")
        return BoxActuators(effort, velocity)
    if robot is not None and ("stall_torque" not in data or "no_load_speed" not in data):
        missing = [
            w
            for k, w in (("stall_torque", "effort"), ("no_load_speed", "velocity"))
            if k not in data
        ]
        require_limits(robot, missing)
    k1 = data.get("stall_torque", None if robot is None else robot.limits.effort)
    w0 = data.get("no_load_speed", None if robot is None else robot.limits.velocity)
    if k1 is None or w0 is None:
        raise InputError("actuators: the linear model needs 'stall_torque' and 'no_load_speed'")
    return LinearTorqueSpeed(k1, w0, data.get("peak_torque"))
