"""Limit families: each turns physics into rows for the LP and evaluates its own use.

==========================  ===============================================================
``base``                    :func:`row_use` (the use formula, once), :class:`PointLimit`,
                            :class:`TrajectoryLimit`, :class:`DriveState`, the LP's maps
``friction``                viscous and Coulomb friction, a transform of point rows
``torque_rate``             ``|d tau_m / dt| <= R`` (N m/s), from the holding torque at rest
``power``                   ``|tau_m qdot| <= P`` (W)
``rms``                     ``RMS(tau_m) <= T_rms`` (N m) over the cycle with a dwell
``drive_train``             :class:`DriveTrain`: an actuator model with all of the above and
                            the armature (reflected rotor inertia, kg m^2)
==========================  ===============================================================

The point-wise envelopes themselves (box, linear torque-speed) are the actuator models of
:mod:`loadcap.actuators`, which are :class:`PointLimit` s.  Adding a family is one file here
(a :class:`TrajectoryLimit` subclass) plus its key in ``drive_train.DRIVE_KEYS``.
"""

from .base import DriveState, PointLimit, TrajectoryLimit, row_coefficients, row_use
from .friction import Friction
from .power import PowerLimit
from .rms import RMSTorque
from .torque_rate import TorqueRate

__all__ = [
    "DriveState",
    "DriveTrain",
    "Friction",
    "PointLimit",
    "PowerLimit",
    "RMSTorque",
    "TorqueRate",
    "TrajectoryLimit",
    "row_coefficients",
    "row_use",
]


def __getattr__(name):  # DriveTrain imports loadcap.actuators, which imports this package
    if name in ("DriveTrain", "drive_train_from_dict"):
        from . import drive_train

        return getattr(drive_train, name)
    raise AttributeError(name)
