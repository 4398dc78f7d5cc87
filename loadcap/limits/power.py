r"""Mechanical power limit per joint: ``|tau_m qdot| <= P`` (W).

With friction the drive's power is ``p = tau_m qdot = (tau + b qdot) qdot + c |qdot|``:
the Coulomb term's sign is the rate's, so ``p`` is exact (no sign is uncertain).  At every
check point::

    -1 <= p / P <= 1

``p`` is bilinear in the torque and the rate.  For a fixed motion it is affine in the
payload mass (exact closed-form rows); in the LP it is linearised about the iterate,
``dp = qdot^0 d(tau + b qdot) + (tau^0 + b qdot^0 + c sign(qdot^0)) d qdot``, with the
trust region keeping the step where that is accurate and the exact check (closed-form
payload, dense grid) judging every iterate.  Between the check points the dense grid of
the verification measures it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .base import DriveState, LPContext, TrajectoryLimit, positive_rating, two_sided


class PowerLimit(TrajectoryLimit):
    """``|tau_m qdot| <= max_power`` per joint.

    Parameters
    ----------
    max_power : (n,) array or number, W
    n : int
    joint_names : list of str, optional
    """

    name = "max_power"
    unit = "W"

    def __init__(self, max_power, n: int, joint_names=None) -> None:
        self.power = positive_rating(max_power, n, "max_power", joint_names)

    @property
    def limit(self) -> np.ndarray:
        return self.power

    def _coefficients(self, state: DriveState):
        v = state.v
        g = ((state.tau_robot + state.viscous * v) * v + state.coulomb * np.abs(v)) / self.power
        s = state.w * v / self.power
        return g, s

    def payload_rows(self, state: DriveState):
        g, s = self._coefficients(state)
        return np.concatenate([g, -g]), np.concatenate([s, -s])

    def use(self, state: DriveState, payload_kg: float) -> np.ndarray:
        g, s = self._coefficients(state)
        return np.abs(g + payload_kg * s).max(axis=0)

    def lp_rows(self, lp: LPContext):
        state = lp.state
        v = state.v
        smooth = state.smooth_torque(lp.payload_kg)
        p0 = (smooth * v + state.coulomb * np.abs(v)) / self.power
        slope = (smooth + state.coulomb * np.sign(v)) / self.power  # d p / d qdot, per W
        G = (
            sp.diags((v / self.power).reshape(-1)) @ lp.tau_map
            + sp.diags(slope.reshape(-1)) @ lp.v_map
        )
        return two_sided(G.tocsr(), p0.reshape(-1), 1.0)
