r"""A drive train: an actuator model with friction, rotor inertia and trajectory families.

:class:`DriveTrain` is an :class:`~loadcap.actuators.ActuatorModel`, so every part of the
solver that asks an actuator for its rows (the LPs, the interior-point phase, holding at
rest, the verification) works with it unchanged:

- its :meth:`~DriveTrain.inequalities` are the base model's rows on the drive torque
  ``tau_m = tau + b qdot + c sign(qdot)`` turned into rows on the rigid-body ``tau``
  (:mod:`loadcap.limits.friction`: viscous exact, Coulomb on the sound side);
- the *armature* (reflected rotor inertia ``N^2 I_rotor`` per joint, kg m^2) belongs to the
  dynamics: the task puts it in Pinocchio's ``model.armature`` and
  :class:`~loadcap.dynamics.pinocchio_.PinocchioDynamics` honours it (torques, derivatives,
  forward dynamics; the Rodrigues-Lagrange model adds ``diag(armature)`` to its mass
  matrix);
- :attr:`~DriveTrain.trajectory_limits` are the families over the whole motion (torque
  rate, power, RMS torque; :mod:`loadcap.limits.torque_rate`, ``power``, ``rms``), which
  the LP (:func:`loadcap.transcription.build_lp`), the closed-form payload
  (:func:`loadcap.capacity.carried_at`) and the dense-grid check
  (:func:`loadcap.verify.dense_check`) stack with the rows.

Task-file keys (``[actuators]``, beside the base model's):

``viscous_friction``   N m s/rad per joint (or ``"urdf"``: ``<dynamics damping>``)
``coulomb_friction``   N m per joint (or ``"urdf"``: ``<dynamics friction>``)
``armature``           kg m^2 per joint; or ``gear_ratio`` (1) with ``rotor_inertia`` kg m^2
``max_torque_rate``    N m/s per joint
``max_power``          W per joint (mechanical, ``|tau_m qdot|``)
``rms_torque``         N m per joint (continuous rating), with ``rms_dwell_s`` (s) at rest
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..actuators import ActuatorModel
from ..errors import InputError
from .base import DriveState, TrajectoryLimit
from .friction import Friction, nonnegative_vector

#: the task-file keys a drive train adds to an actuator table
DRIVE_KEYS = (
    "viscous_friction",
    "coulomb_friction",
    "armature",
    "gear_ratio",
    "rotor_inertia",
    "max_torque_rate",
    "max_power",
    "rms_torque",
    "rms_dwell_s",
)


class DriveTrain(ActuatorModel):
    """An actuator model with friction, armature and trajectory-wide limit families.

    Parameters
    ----------
    base : ActuatorModel
        The torque-speed envelope of the drive (box or linear), on the drive torque.
    viscous_friction : (n,) array, N m s/rad, optional
    coulomb_friction : (n,) array, N m, optional
    armature : (n,) array, kg m^2, optional
        Reflected rotor inertia ``gear_ratio^2 rotor_inertia`` added to the joint's inertia.
    families : list of TrajectoryLimit, optional
    joint_names : list of str, optional
        For the messages.

    Raises
    ------
    InputError
        A negative value, a Coulomb friction the drive cannot overcome at rest, an RMS
        rating above the peak torque.
    """

    def __init__(
        self,
        base: ActuatorModel,
        viscous_friction=None,
        coulomb_friction=None,
        armature=None,
        families: list[TrajectoryLimit] | None = None,
        joint_names: list[str] | None = None,
    ) -> None:
        if isinstance(base, DriveTrain):
            raise InputError("a drive train's base must be a plain actuator model (box, linear)")
        self.base = base
        n = base.n
        self.joint_names = list(joint_names) if joint_names else [f"{i + 1}" for i in range(n)]
        zero = np.zeros(n)
        self.friction = Friction(
            zero
            if viscous_friction is None
            else nonnegative_vector(viscous_friction, n, "viscous_friction", self.joint_names),
            zero
            if coulomb_friction is None
            else nonnegative_vector(coulomb_friction, n, "coulomb_friction", self.joint_names),
            self.joint_names,
        )
        self.armature = (
            zero.copy()
            if armature is None
            else nonnegative_vector(armature, n, "armature", self.joint_names)
        )
        self.families = list(families or [])
        for fam in self.families:
            if fam.limit.size != n:
                raise InputError(f"{fam.name}: expected {n} values, got {fam.limit.size}")
        self.kind = base.kind
        self._rows = self.friction.transform(*base.inequalities(), self.joint_names)
        self._check_ratings()

    def _check_ratings(self) -> None:
        from .rms import RMSTorque

        c_tau, _, rhs = self._rows
        with np.errstate(divide="ignore"):
            peak = np.where(np.abs(c_tau) > 0, rhs / np.abs(c_tau), np.inf).min(axis=0)
        for fam in self.families:
            if isinstance(fam, RMSTorque):
                over = np.flatnonzero(fam.limit > peak * (1 + 1e-12))
                if over.size:
                    i = int(over[0])
                    raise InputError(
                        f"rms_torque of joint {self.joint_names[i]!r} ({fam.limit[i]:.4g} N m) "
                        f"is above its peak torque at rest ({peak[i]:.4g} N m, friction "
                        "deducted): a continuous rating cannot exceed the peak"
                    )

    @classmethod
    def build(cls, base: ActuatorModel, robot=None, **values) -> DriveTrain:
        """A drive train from the task-file keys with their units, e.g.
        ``DriveTrain.build(base, viscous_friction=[..], coulomb_friction=[..],
        gear_ratio=[..], rotor_inertia=[..], max_torque_rate=[..], max_power=[..],
        rms_torque=[..], rms_dwell_s=0.5)`` (N m s/rad, N m, -, kg m^2, N m/s, W, N m, s);
        ``robot`` names the joints in messages and lends its URDF friction to ``"urdf"``.
        """
        return _drive_from_keys(base, values, robot)

    # ---------------------------------------------------------------- ActuatorModel
    @property
    def n(self) -> int:
        """Number of joints."""
        return self.base.n

    @property
    def viscous(self) -> np.ndarray:
        """``b`` ``(n,)``, N m s/rad."""
        return self.friction.viscous

    @property
    def coulomb(self) -> np.ndarray:
        """``c`` ``(n,)``, N m."""
        return self.friction.coulomb

    @property
    def trajectory_limits(self) -> list[TrajectoryLimit]:
        """The families over the whole motion (torque rate, power, RMS)."""
        return self.families

    def inequalities(self):
        """The base rows on ``tau + b qdot + c sign(qdot)``, as rows on ``tau``."""
        return tuple(x.copy() for x in self._rows)

    def row_names(self):
        """The base model's row names."""
        return self.base.row_names()

    def torque_bounds(self, qdot):
        """The base envelope shifted by the friction: ``tau`` such that ``tau_m`` is within it
        for either sign of the Coulomb term; with a power family also ``|tau_m qdot| <= P``
        (a point-wise bound, exact in the sign: the envelope the figures draw)."""
        from .power import PowerLimit

        qdot = np.asarray(qdot, dtype=float)
        lo, hi = self.base.torque_bounds(qdot)
        shift = self.viscous * qdot
        lo, hi = lo - shift + self.coulomb, hi - shift - self.coulomb
        for fam in self.families:
            if isinstance(fam, PowerLimit):
                with np.errstate(divide="ignore"):
                    cap = np.where(qdot != 0, fam.power / np.abs(qdot), np.inf)
                friction = shift + self.coulomb * np.sign(qdot)
                lo = np.maximum(lo, -cap - friction)
                hi = np.minimum(hi, cap - friction)
        return lo, hi

    def exact_usage(self, tau, qdot) -> np.ndarray:
        """Largest row use per joint with the sign of the rate (see
        :meth:`loadcap.limits.friction.Friction.exact_usage`), shape of ``tau``."""
        return self.friction.exact_usage(*self.base.inequalities(), tau, qdot).max(axis=-2)

    def to_dict(self) -> dict:
        """The base model's dict with the drive-train keys that are set."""
        d = self.base.to_dict()
        if np.any(self.viscous > 0):
            d["viscous_friction"] = self.viscous.tolist()
        if np.any(self.coulomb > 0):
            d["coulomb_friction"] = self.coulomb.tolist()
        if np.any(self.armature > 0):
            d["armature"] = self.armature.tolist()
        for fam in self.families:
            d.update(fam.to_dict())
        return d

    # ---------------------------------------------------------------- families
    def state(self, t, tau_robot, w, v, nodes=None, holds=(None, None)) -> DriveState:
        """The :class:`DriveState` of a sampled motion (``nodes``: how many of the samples,
        first, are the time-ordered nodes; default all)."""
        return DriveState(
            t=np.asarray(t, dtype=float),
            tau_robot=np.asarray(tau_robot, dtype=float),
            w=np.asarray(w, dtype=float),
            v=np.asarray(v, dtype=float),
            viscous=self.viscous,
            coulomb=self.coulomb,
            nodes=len(t) if nodes is None else int(nodes),
            hold_start=holds[0],
            hold_goal=holds[1],
        )

    def family_use(self, state: DriveState, payload_kg: float) -> dict[str, np.ndarray]:
        """Use per joint ``(n,)`` of every family, by name."""
        return {fam.name: fam.use(state, payload_kg) for fam in self.families}

    def __repr__(self) -> str:
        parts = [repr(self.base.to_dict())]
        for key in ("viscous_friction", "coulomb_friction", "armature"):
            value = self.to_dict().get(key)
            if value is not None:
                parts.append(f"{key}={value}")
        parts += [f.name for f in self.families]
        return f"DriveTrain({', '.join(parts)})"


def has_drive_keys(data: Mapping) -> bool:
    """The actuator table names any drive-train key."""
    return any(k in data for k in DRIVE_KEYS)


def drive_train_from_dict(data: Mapping, robot=None) -> ActuatorModel:
    """A :class:`DriveTrain` from an actuator table with drive-train keys (see the module
    docstring); the base model from the rest of the table.  Without any drive-train key,
    the plain base model.

    Raises
    ------
    InputError
        Bad values (named by joint), both ``armature`` and ``gear_ratio``/``rotor_inertia``,
        ``rms_dwell_s`` without ``rms_torque``, ``"urdf"`` without a robot.
    """
    from ..actuators import actuators_from_dict

    data = dict(data)
    drive = {k: data.pop(k) for k in DRIVE_KEYS if k in data}
    base = actuators_from_dict(data, robot)
    if not drive:
        return base
    return _drive_from_keys(base, drive, robot)


def _drive_from_keys(base: ActuatorModel, drive: dict, robot=None) -> DriveTrain:
    """A :class:`DriveTrain` of ``base`` and the task-file keys ``drive``."""
    from .power import PowerLimit
    from .rms import RMSTorque
    from .torque_rate import TorqueRate

    unknown = sorted(set(drive) - set(DRIVE_KEYS))
    if unknown:
        raise InputError(
            f"drive train: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(DRIVE_KEYS)}"
        )
    n = base.n
    names = list(robot.joint_names) if robot is not None else None

    def urdf_or(key, attribute):
        value = drive.get(key)
        if isinstance(value, str):
            if value != "urdf":
                raise InputError(f"actuators: {key} = {value!r}; give numbers or 'urdf'")
            if robot is None:
                raise InputError(f"actuators: {key} = 'urdf' needs a robot")
            return np.array(getattr(robot.model, attribute), dtype=float)
        return value

    viscous = urdf_or("viscous_friction", "damping")
    coulomb = urdf_or("coulomb_friction", "friction")
    armature = drive.get("armature")
    if armature is not None and ("gear_ratio" in drive or "rotor_inertia" in drive):
        raise InputError(
            "actuators: give either armature (kg m^2) or gear_ratio with rotor_inertia, not both"
        )
    if "rotor_inertia" in drive:
        rotor = nonnegative_vector(drive["rotor_inertia"], n, "rotor_inertia", names)
        ratio = nonnegative_vector(drive.get("gear_ratio", 1.0), n, "gear_ratio", names)
        armature = ratio**2 * rotor
    elif "gear_ratio" in drive:
        raise InputError("actuators: gear_ratio needs rotor_inertia (kg m^2) beside it")
    families: list[TrajectoryLimit] = []
    if "max_torque_rate" in drive:
        families.append(TorqueRate(drive["max_torque_rate"], n, names))
    if "max_power" in drive:
        families.append(PowerLimit(drive["max_power"], n, names))
    if "rms_torque" in drive:
        families.append(RMSTorque(drive["rms_torque"], n, drive.get("rms_dwell_s", 0.0), names))
    elif "rms_dwell_s" in drive:
        raise InputError("actuators: rms_dwell_s needs rms_torque beside it")
    return DriveTrain(base, viscous, coulomb, armature, families, names)
