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

Armature (reflected rotor inertia ``N^2 I_rotor`` per joint, kg m^2) is Pinocchio's
``model.armature`` (a task's drive train puts it there): it adds ``armature * a`` to the
torques and ``diag(armature)`` to the mass matrix and to ``dtau/da``.  Pinocchio 3 and later
count it in RNEA, its derivatives, CRBA and ABA; with a Pinocchio that does not,
the class adds it itself (:func:`_armature_support` probes which).  It does not depend on
the payload, so ``w`` is unchanged, and it is linear in ``a``: no second derivative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InputError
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


def symmetric_from_upper(m: np.ndarray) -> np.ndarray:
    """The symmetric matrices ``(..., n, n)`` whose upper triangles ``m`` holds (Pinocchio
    fills only the upper triangle of the mass matrix)."""
    n = m.shape[-1]
    return np.where(np.triu(np.ones((n, n), dtype=bool)), m, np.swapaxes(m, -1, -2))


def _as_nodes(x: np.ndarray, n: int, what: str = "joint values") -> np.ndarray:
    """``(n,)`` or ``(K, n)`` -> ``(K, n)``; anything else is an :class:`InputError`."""
    try:
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: not an array of numbers") from None
    if x.ndim == 1 and x.shape[0] == n:
        return x.reshape(1, n)
    if x.ndim == 2 and x.shape[1] == n:
        return x
    raise InputError(f"{what}: expected shape ({n},) or (K, {n}), got {x.shape}")


def _one_node(x, n: int, what: str) -> np.ndarray:
    x = _as_nodes(x, n, what)
    if x.shape[0] != 1:
        raise InputError(f"{what}: expected one node, shape ({n},), got {x.shape}")
    return x[0]


def _nodes(q, v, a, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = _as_nodes(q, n, "q (joint coordinates)")
    v = _as_nodes(v, n, "v (joint rates)")
    a = _as_nodes(a, n, "a (joint accelerations)")
    if not q.shape[0] == v.shape[0] == a.shape[0]:
        raise InputError(
            f"q, v, a have {q.shape[0]}, {v.shape[0]}, {a.shape[0]} nodes; they must agree"
        )
    return q, v, a


def _armature_support(model: pin.Model, armature: np.ndarray) -> tuple[bool, bool]:
    """Whether this Pinocchio's RNEA (with its derivatives and CRBA) and its ABA already
    count ``model.armature``: ``(rnea, aba)``.  Pinocchio 3 and later do; where one does not,
    :class:`PinocchioDynamics` adds ``armature * a`` (and ``diag(armature)``) itself."""
    if not np.any(armature):
        return True, True
    bare = pin.Model(model)
    bare.armature[:] = 0.0
    q = pin.neutral(model)
    zero = np.zeros(model.nv)
    unit = np.ones(model.nv)
    with_arm = pin.rnea(model, model.createData(), q, zero, unit)
    without = pin.rnea(bare, bare.createData(), q, zero, unit)
    rnea_counts = bool(np.allclose(with_arm - without, armature, rtol=1e-9, atol=1e-12))
    tau = without + armature * unit
    a = pin.aba(model, model.createData(), q, zero, tau)
    aba_counts = bool(np.allclose(a, unit, rtol=1e-8, atol=1e-10))
    return rnea_counts, aba_counts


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
        # the regressor's columns 10 (j - 1) .. 10 j hold body j's parameters
        self._cols = slice(10 * (self._joint - 1), 10 * self._joint)
        #: the arm's kinematics with one kilogram of payload as its only mass (no armature):
        #: RNEA is linear in the inertias, so its RNEA is exactly the torque per kilogram
        #: ``w`` and its RNEA derivatives are ``dw/dx``
        self.unit_model = pin.Model(self._model)
        self.unit_model.armature[:] = 0.0
        for j in range(len(self.unit_model.inertias)):
            self.unit_model.inertias[j] = pin.Inertia.Zero()
        self.unit_model.inertias[self._joint] = self._unit_in_joint
        self._model_m = pin.Model(self._model)
        self._data_m = self._model_m.createData()
        self._base_inertia = self._model.inertias[self._joint].copy()
        self._phi_base = self._base_inertia.toDynamicParameters()
        self._mass_loaded = 0.0
        #: reflected rotor inertia per joint (Pinocchio's ``model.armature``), kg m^2
        self.armature = np.array(self._model.armature, dtype=float)
        self._rnea_armature, self._aba_armature = _armature_support(self._model, self.armature)

    # ---------------------------------------------------------------- payload-laden model
    def _loaded(self, payload_kg: float) -> tuple[pin.Model, pin.Data]:
        """The model whose payload joint carries ``payload_kg`` (kept and updated in place)."""
        if not np.isfinite(payload_kg):
            raise InputError(f"payload mass {payload_kg!r} kg is not a finite number")
        if payload_kg != self._mass_loaded:
            # the body's dynamic parameters are linear in the payload mass, for any sign
            phi = self._phi_base + payload_kg * self._phi_unit
            if payload_kg == 0.0:
                body = self._base_inertia.copy()
            elif phi[0] == 0.0:
                raise InputError(
                    f"payload mass {payload_kg!r} kg cancels the mass of the body that carries "
                    "it; a massless body with a payload has no centre of mass"
                )
            else:
                body = pin.Inertia.FromDynamicParameters(phi)
            self._model_m.inertias[self._joint] = body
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
        q, v, a : (K, n) arrays (or (n,) for one node)
            Joint coordinates (rad, m), rates and accelerations at K nodes.

        Returns
        -------
        tau_robot : (K, n) array, N m
            RNEA of the arm without payload (always two-dimensional).
        w : (K, n) array, N m / kg
            Torque per kilogram of payload: ``tau = tau_robot + m * w`` exactly.
        """
        n = self.n
        q, v, a = _nodes(q, v, a, n)
        tau_robot = np.empty_like(q)
        w = np.empty_like(q)
        model, data = self._model, self._data
        configs = self.robot.configurations(q)
        for k, qk in enumerate(configs):
            tau_robot[k] = pin.rnea(model, data, qk, v[k], a[k])
            y = pin.computeJointTorqueRegressor(model, data, qk, v[k], a[k]).reshape(n, -1)
            w[k] = y[:, self._cols] @ self._phi_unit
        if not self._rnea_armature:
            tau_robot += self.armature * a
        return tau_robot, w

    def inverse_dynamics(self, q, v, a, payload_kg: float = 0.0) -> np.ndarray:
        """Torques with a payload of ``payload_kg`` (kg), by RNEA.

        Parameters
        ----------
        q, v, a : (K, n) or (n,) arrays
            Joint coordinates (rad, m), rates (rad/s, m/s), accelerations (rad/s^2, m/s^2).
        payload_kg : float
            Payload mass, kg (any finite value; the torques are affine in it).

        Returns
        -------
        tau : (K, n) array, or (n,) when ``q`` is one node; N m (N for prismatic joints)
        """
        single = np.ndim(q) == 1
        n = self.n
        q, v, a = _nodes(q, v, a, n)
        model, data = self._loaded(float(payload_kg))
        tau = np.empty_like(q)
        for k, qk in enumerate(self.robot.configurations(q)):
            tau[k] = pin.rnea(model, data, qk, v[k], a[k])
        if not self._rnea_armature:
            tau += self.armature * a
        return tau[0] if single else tau

    def linearise(self, q, v, a, payload_kg: float) -> Linearisation:
        """Torques and their derivatives at K nodes with the payload ``payload_kg`` (kg).

        Parameters
        ----------
        q, v, a : (K, n) arrays (or (n,) for one node)
        payload_kg : float
            Mass at which ``tau`` and the derivatives are evaluated, kg.

        Returns
        -------
        Linearisation
            Always with a leading node axis ``K``.  ``dtau_dq`` is with respect to the joint
            coordinates ``theta`` (Pinocchio's tangent space), ``dtau_da`` is the (symmetric)
            mass matrix with the payload.
        """
        n = self.n
        q, v, a = _nodes(q, v, a, n)
        K = q.shape[0]
        model, data = self._loaded(float(payload_kg))
        tau = np.empty((K, n))
        dq = np.empty((K, n, n))
        dv = np.empty((K, n, n))
        da = np.empty((K, n, n))
        w = np.empty((K, n))
        base, base_data = self._model, self._data
        for k, qk in enumerate(self.robot.configurations(q)):
            # the derivatives' pass computes the torques too (data.tau, armature included)
            dq[k], dv[k], da[k] = pin.computeRNEADerivatives(model, data, qk, v[k], a[k])
            tau[k] = data.tau
            y = pin.computeJointTorqueRegressor(base, base_data, qk, v[k], a[k]).reshape(n, -1)
            w[k] = y[:, self._cols] @ self._phi_unit
        da = symmetric_from_upper(da)
        if not self._rnea_armature:
            tau += self.armature * a
            da += np.diag(self.armature)
        return Linearisation(tau=tau, dtau_dq=dq, dtau_dv=dv, dtau_da=da, w=w)

    def rnea_derivatives_of(self, lin: Linearisation) -> np.ndarray:
        """``(D_q, D_v, M)`` ``(K, 3, n, n)`` of ``lin`` as ``computeRNEADerivatives`` of the
        loaded model gives them (``M`` symmetrised): without the armature this class adds
        itself where Pinocchio's RNEA does not count it."""
        da = lin.dtau_da if self._rnea_armature else lin.dtau_da - np.diag(self.armature)
        return np.stack([lin.dtau_dq, lin.dtau_dv, da], axis=1)

    # ---------------------------------------------------------------- other quantities
    def forward_dynamics(self, q, v, tau, payload_kg: float = 0.0) -> np.ndarray:
        """Accelerations ``(n,)`` under torques ``tau`` ``(n,)`` at one node, by ABA."""
        model, data = self._loaded(float(payload_kg))
        v = _one_node(v, self.n, "v (joint rates)")
        tau = _one_node(tau, self.n, "tau (joint torques)")
        if not self._aba_armature:
            cfg = self.robot.configuration(q)
            rhs = tau - pin.nonLinearEffects(model, data, cfg, v)
            return np.linalg.solve(self.mass_matrix(q, payload_kg), rhs)
        return pin.aba(model, data, self.robot.configuration(q), v, tau).copy()

    def mass_matrix(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Joint-space inertia matrix ``(n, n)``, kg m^2, by CRBA."""
        model, data = self._loaded(float(payload_kg))
        m = pin.crba(model, data, self.robot.configuration(q))
        m = symmetric_from_upper(m)
        if not self._rnea_armature:  # crba and rnea agree on the armature (probed together)
            m += np.diag(self.armature)
        return m

    def gravity_torque(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Torques ``(n,)`` that hold the arm still against gravity, N m."""
        model, data = self._loaded(float(payload_kg))
        return pin.computeGeneralizedGravity(model, data, self.robot.configuration(q)).copy()

    def coriolis(self, q, v, payload_kg: float = 0.0) -> np.ndarray:
        """Coriolis and centrifugal torques ``(n,)``, N m (no gravity)."""
        model, data = self._loaded(float(payload_kg))
        cfg = self.robot.configuration(q)
        v = _one_node(v, self.n, "v (joint rates)")
        return (
            pin.nonLinearEffects(model, data, cfg, v)
            - pin.computeGeneralizedGravity(model, data, cfg)
        ).copy()
