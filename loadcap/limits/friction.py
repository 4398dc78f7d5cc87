r"""Joint friction: viscous ``b`` and Coulomb ``c`` per joint, as a transform of point rows.

The drive must supply the rigid-body torque plus the friction,
``tau_m = tau + b qdot + c sign(qdot)``, and the actuator's rows bound ``tau_m``::

    c_tau tau_m + c_v qdot <= rhs

*Viscous* friction is linear in the rate, so it folds into the rows exactly:
``c_tau tau + (c_v + c_tau b) qdot <= rhs``.

*Coulomb* friction jumps with the sign of the rate, and at rest static friction may act
either way.  The rows here take the sound side for every sign: ``c_tau c sign(qdot) <=
|c_tau| c``, so ``c_tau tau + (c_v + c_tau b) qdot <= rhs - |c_tau| c``.  That is exact
whenever the friction opposes the drive (the drive pushes the joint along its motion, or
holds it at rest against static friction) and conservative when it helps (braking), by
at most ``2 c`` of torque.  The rows stay constant, so every phase of the solver (LPs,
interior point, holding at rest, verification) uses them unchanged.
:meth:`Friction.exact_usage` evaluates the rows with the sign of the rate instead (the
worst sign at rest), for the reports and the figures.

Values: ``viscous_friction`` N m s/rad (N s/m for prismatic joints), ``coulomb_friction``
N m (N), each ``>= 0``; from the task file or from the URDF's ``<dynamics damping
friction>`` (Pinocchio's ``model.damping`` and ``model.friction``).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .base import per_joint, row_use


def nonnegative_vector(values, n: int, what: str, joint_names=None) -> np.ndarray:
    """``values`` as an ``(n,)`` array of finite numbers ``>= 0`` (one number: every joint)."""
    arr = per_joint(values, n, what)
    bad = [i for i, x in enumerate(arr) if not (np.isfinite(x) and 0 <= x < 1e9)]
    if bad:
        i = bad[0]
        name = joint_names[i] if joint_names else f"{i + 1}"
        raise InputError(
            f"{what} of joint {name!r} is {float(arr[i])!r}; it must be a finite number >= 0"
        )
    return arr


class Friction:
    """Viscous and Coulomb friction of ``n`` joints.

    Parameters
    ----------
    viscous : (n,) array, N m s/rad
    coulomb : (n,) array, N m
    """

    def __init__(self, viscous, coulomb, joint_names=None) -> None:
        viscous = np.asarray(viscous, dtype=float)
        n = viscous.size
        self.viscous = nonnegative_vector(viscous, n, "viscous_friction", joint_names)
        self.coulomb = nonnegative_vector(coulomb, n, "coulomb_friction", joint_names)

    @property
    def active(self) -> bool:
        """Any joint has friction."""
        return bool(np.any(self.viscous > 0) or np.any(self.coulomb > 0))

    def transform(self, c_tau, c_v, rhs, joint_names=None):
        """The rows on ``tau_m`` as rows on the rigid-body ``tau`` (see the module docstring).

        Raises
        ------
        InputError
            When the Coulomb friction of a joint uses up a row's whole right-hand side: the
            drive could not even overcome its friction at rest.
        """
        c_v2 = c_v + c_tau * self.viscous[None, :]
        rhs2 = rhs - np.abs(c_tau) * self.coulomb[None, :]
        bad = np.argwhere(rhs2 <= 1e-9 * rhs)
        if bad.size:
            r, i = (int(x) for x in bad[0])
            name = joint_names[i] if joint_names else f"{i + 1}"
            limit = rhs[r, i] / abs(c_tau[r, i])
            raise InputError(
                f"coulomb_friction of joint {name!r} ({self.coulomb[i]:.4g} N m) is at least "
                f"the drive's torque at rest ({limit:.4g} N m): it could not move the joint; "
                "lower the friction or raise the torque limit"
            )
        return c_tau, c_v2, rhs2

    def drive_torque(self, tau, v):
        """``tau + b v + c sign(v)`` with the sign that makes ``|tau_m|`` largest at rest."""
        tau = np.asarray(tau, dtype=float)
        v = np.asarray(v, dtype=float)
        smooth = tau + self.viscous * v
        sign = np.sign(v)
        worst = np.where(smooth == 0, 1.0, np.sign(smooth))
        return smooth + self.coulomb * np.where(sign == 0, worst, sign)

    def exact_usage(self, c_tau, c_v, rhs, tau, v) -> np.ndarray:
        """Row use ``(..., r, n)`` of the drive torque with the sign of the rate: what the
        drive really uses (at most what the conservative rows say)."""
        v = np.asarray(v, dtype=float)
        smooth = row_use(c_tau, c_v, rhs, np.asarray(tau) + self.viscous * v, v)
        sign = np.sign(v)[..., None, :]
        # at rest the friction's sign is unknown: the worse one for each row
        friction = np.where(sign == 0, np.abs(c_tau), c_tau * sign) * self.coulomb / rhs
        return smooth + friction
