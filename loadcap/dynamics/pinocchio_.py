"""Rigid-body dynamics with the payload, from Pinocchio (RNEA, CRBA, ABA, derivatives).

All functions take joint coordinates ``theta`` (one per degree of freedom, see
:mod:`loadcap.robot`) and work node by node on time-major arrays ``(K, n)``.

The payload term: for a fixed motion the torques are affine in the payload mass ``m``,
``tau = tau_robot + m * w``.  ``tau_robot`` is the RNEA of the bare arm; ``w`` is the
torque a payload of one kilogram needs, computed exactly from Pinocchio's joint-torque
regressor ``Y(q, v, a)`` (``tau = Y phi`` for the stacked dynamic parameters ``phi`` of
all bodies): ``w = Y[:, cols(j)] @ phi_1``, where ``j`` is the joint that carries the
payload frame and ``phi_1`` the ten dynamic parameters of a one-kilogram payload
expressed in that joint's frame.  Derivatives for the linearisation come from
``computeRNEADerivatives`` on a model whose payload joint carries the current payload.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..payload import Payload
from ..robot import Robot


@dataclass
class Linearisation:
    """Inverse dynamics and its first-order model at ``K`` nodes.

    ``tau(theta + dq, v + dv, a + da, m + dm) ~ tau + dtau_dq dq + dtau_dv dv + dtau_da da
    + w dm`` (exact in ``dm`` alone: the torques are affine in the mass).

    Attributes
    ----------
    tau : (K, n) array, N m
        Torques at the nodes with the payload.
    dtau_dq, dtau_dv, dtau_da : (K, n, n) arrays
        Partial derivatives, ``[k, i, j] = d tau_i / d x_j`` at node k.
    w : (K, n) array, N m / kg
        Torque per kilogram of payload.
    """

    tau: np.ndarray
    dtau_dq: np.ndarray
    dtau_dv: np.ndarray
    dtau_da: np.ndarray
    w: np.ndarray


def _as_nodes(x: np.ndarray, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x.reshape(-1, n)


class PinocchioDynamics:
    """Dynamics of ``robot`` carrying a payload of shape ``payload``.

    Parameters
    ----------
    robot : Robot
    payload : Payload, optional
        Default: a point mass at the payload frame's origin.
    """

    def __init__(self, robot: Robot, payload: Payload | None = None) -> None:
        self.robot = robot
        self.payload = payload if payload is not None else Payload()
        self.n = robot.nv
        self._model = robot.model
        self._data = self._model.createData()
        self._joint = robot.payload_joint_id
        #: one kilogram of payload, in the parent joint's frame
        self._unit_in_joint = robot.payload_placement.act(self.payload.inertia(1.0))
        self._phi_unit = self._unit_in_joint.toDynamicParameters()
        self._cols = slice(10 * (self._joint - 1), 10 * self._joint)
        self._model_m = pin.Model(self._model)
        self._data_m = self._model_m.createData()
        self._base_inertia = self._model.inertias[self._joint].copy()
        self._mass_loaded = 0.0

    # ---------------------------------------------------------------- payload-laden model
    def _loaded(self, payload_kg: float) -> tuple[pin.Model, pin.Data]:
        """The model whose payload joint carries ``payload_kg`` (kept and updated in place)."""
        if payload_kg != self._mass_loaded:
            placed = self.robot.payload_placement.act(self.payload.inertia(payload_kg))
            self._model_m.inertias[self._joint] = self._base_inertia + placed
            self._mass_loaded = payload_kg
        return self._model_m, self._data_m

    def loaded_model(self, payload_kg: float) -> pin.Model:
        """A copy of the Pinocchio model with the payload of ``payload_kg`` attached."""
        model, _ = self._loaded(float(payload_kg))
        return pin.Model(model)

    # ---------------------------------------------------------------- torques
    def split(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torques of the bare arm and torque per kilogram of payload.

        Parameters
        ----------
        q, v, a : (K, n) arrays
            Joint coordinates (rad, m), rates and accelerations at K nodes.

        Returns
        -------
        tau_robot : (K, n) array, N m
        w : (K, n) array, N m / kg
        """
        n = self.n
        q, v, a = _as_nodes(q, n), _as_nodes(v, n), _as_nodes(a, n)
        tau_robot = np.empty_like(q)
        w = np.empty_like(q)
        model, data = self._model, self._data
        cfg = self.robot.configuration
        for k in range(q.shape[0]):
            qk = cfg(q[k])
            tau_robot[k] = pin.rnea(model, data, qk, v[k], a[k])
            y = pin.computeJointTorqueRegressor(model, data, qk, v[k], a[k])
            w[k] = y[:, self._cols] @ self._phi_unit
        return tau_robot, w

    def inverse_dynamics(self, q, v, a, payload_kg: float = 0.0) -> np.ndarray:
        """Torques ``(K, n)`` (or ``(n,)`` for one node) with the payload, by RNEA."""
        single = np.ndim(q) == 1
        n = self.n
        q, v, a = _as_nodes(q, n), _as_nodes(v, n), _as_nodes(a, n)
        model, data = self._loaded(float(payload_kg))
        cfg = self.robot.configuration
        tau = np.empty_like(q)
        for k in range(q.shape[0]):
            tau[k] = pin.rnea(model, data, cfg(q[k]), v[k], a[k])
        return tau[0] if single else tau

    def linearise(self, q, v, a, payload_kg: float) -> Linearisation:
        """Torques and their derivatives at K nodes with the payload ``payload_kg``."""
        n = self.n
        q, v, a = _as_nodes(q, n), _as_nodes(v, n), _as_nodes(a, n)
        K = q.shape[0]
        model, data = self._loaded(float(payload_kg))
        cfg = self.robot.configuration
        tau = np.empty((K, n))
        dq = np.empty((K, n, n))
        dv = np.empty((K, n, n))
        da = np.empty((K, n, n))
        w = np.empty((K, n))
        base, base_data = self._model, self._data
        for k in range(K):
            qk = cfg(q[k])
            tau[k] = pin.rnea(model, data, qk, v[k], a[k])
            dq[k], dv[k], m = pin.computeRNEADerivatives(model, data, qk, v[k], a[k])
            da[k] = np.triu(m) + np.triu(m, 1).T
            y = pin.computeJointTorqueRegressor(base, base_data, qk, v[k], a[k])
            w[k] = y[:, self._cols] @ self._phi_unit
        return Linearisation(tau=tau, dtau_dq=dq, dtau_dv=dv, dtau_da=da, w=w)

    # ---------------------------------------------------------------- other quantities
    def forward_dynamics(self, q, v, tau, payload_kg: float = 0.0) -> np.ndarray:
        """Accelerations ``(n,)`` under torques ``tau`` ``(n,)``, by ABA."""
        model, data = self._loaded(float(payload_kg))
        return pin.aba(model, data, self.robot.configuration(q), np.asarray(v, float), np.asarray(tau, float)).copy()

    def mass_matrix(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Joint-space inertia matrix ``(n, n)``, kg m^2, by CRBA."""
        model, data = self._loaded(float(payload_kg))
        m = pin.crba(model, data, self.robot.configuration(q))
        return np.triu(m) + np.triu(m, 1).T

    def gravity_torque(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Torques ``(n,)`` that hold the arm still against gravity, N m."""
        model, data = self._loaded(float(payload_kg))
        return pin.computeGeneralizedGravity(model, data, self.robot.configuration(q)).copy()

    def coriolis(self, q, v, payload_kg: float = 0.0) -> np.ndarray:
        """Coriolis and centrifugal torques ``(n,)``, N m (no gravity)."""
        model, data = self._loaded(float(payload_kg))
        cfg = self.robot.configuration(q)
        return (pin.nonLinearEffects(model, data, cfg, np.asarray(v, float)) - pin.computeGeneralizedGravity(model, data, cfg)).copy()
