r"""The seed paper's dynamics model, derived by hand and independent of Pinocchio.

This module re-derives the rigid-body dynamics of a serial arm the way the seed paper does
(Yang et al., eqs. 1-12; see ``shared/seed/README.md``), so that it can be checked against
Pinocchio and used to verify what the optimiser returns.  It reads the URDF with
``yourdfpy``, never with Pinocchio.

Model
-----
The chain has ``n`` moving joints (revolute, continuous or prismatic); joint ``j`` carries
body ``j``, the rigid union of its child link, every link hung below that link on fixed
(or locked) joints, and the payload if the payload frame is one of those links.

* Joint rotations by Rodrigues' formula (eq. 3), for the unit axis ``a_j`` of joint ``j``
  in its joint frame, with skew matrix ``V_j``::

      A_j(theta_j) = I + V_j sin(theta_j) + 2 V_j^2 sin^2(theta_j / 2)

  and a prismatic joint translates by ``q_j a_j``.
* World-frame quantities: joint axis ``z_j``, joint origin ``p_j``, centre of mass ``c_i``
  and rotation ``R_i`` of body ``i``.  With ``w_j = z_j`` for a rotation and ``w_j = 0`` for a
  translation, the angular-velocity Jacobian (eq. 7) and centre-of-mass Jacobian (eqs. 9-10)
  of body ``i`` have the columns, for ``j <= i`` (zero for ``j > i``)::

      A_v^i[:, j]  = w_j
      A_vc^i[:, j] = z_j x (c_i - p_j)   (rotation)      z_j   (translation)

* Mass matrix (eq. 11), with ``I_i`` the inertia of body ``i`` about its centre of mass::

      M(q) = sum_i m_i (A_vc^i)^T A_vc^i + (A_v^i)^T R_i I_i R_i^T A_v^i

* Its derivative is analytic.  A joint ``k`` before column ``j`` turns that column
  rigidly, and a joint ``k`` at or after ``j`` moves the centre of mass about ``z_j``::

      d A_vc^i[:, j] / dq_k = w_k x A_vc^i[:, j]   (k < j),   w_j x A_vc^i[:, k]   (k >= j)
      d A_v^i[:, j]  / dq_k = w_k x A_v^i[:, j]    (k < j),   0                    (k >= j)
      d (R_i I_i R_i^T) / dq_k = [w_k]x R_i I_i R_i^T - R_i I_i R_i^T [w_k]x       (k <= i)

* Coriolis and centrifugal vector from the Lagrange equations (eq. 12, Christoffel form)::

      c(q, v) = Mdot v - 1/2 d(v^T M v)/dq,
      c_i     = sum_{j,k} (dM[i, j, k] - 1/2 dM[j, k, i]) v_j v_k

* Gravity: the generalised force of ``m_i g`` at each centre of mass, with the sign of
  Pinocchio's ``computeGeneralizedGravity`` (the torque that holds the arm still)::

      g(q) = - sum_i m_i (A_vc^i)^T g_vec

* ``tau = M(q) a + c(q, v) + g(q)`` and ``a = M(q)^{-1} (tau - c - g)``.
* Rotor inertia reflected through the gears (``armature``, ``N^2 I_rotor`` per joint,
  :meth:`RodriguesLagrangeModel.with_armature`) adds ``diag(armature)`` to ``M``.

Every quantity is affine in the payload mass, which is passed per call (``payload_kg``).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import yourdfpy

from ..errors import FrameNotFound, InputError, ModelError

__all__ = ["RodriguesLagrangeModel"]

_ROTATION_TYPES = ("revolute", "continuous")
_MOVING_TYPES = ("revolute", "continuous", "prismatic")
_UNSUPPORTED_TYPES = ("floating", "planar")


def _skew(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[a]x`` of a 3-vector, so that ``[a]x b = a x b``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, with broadcasting (lighter than ``np.cross``)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _rodrigues(axis_skew: np.ndarray, axis_skew_sq: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about a unit axis, eq. 3 of the seed paper.

    Parameters
    ----------
    axis_skew, axis_skew_sq : (3, 3) arrays
        ``V`` and ``V @ V`` for the unit axis.
    angle : float, rad
    """
    half = np.sin(0.5 * angle)
    return np.eye(3) + np.sin(angle) * axis_skew + (2.0 * half * half) * axis_skew_sq


def _joint_motion(joint_type: str, axis: np.ndarray, value: float) -> np.ndarray:
    """(4, 4) transform of a joint frame to its child link frame at coordinate ``value``."""
    motion = np.eye(4)
    if joint_type in _ROTATION_TYPES:
        skew = _skew(axis)
        motion[:3, :3] = _rodrigues(skew, skew @ skew, value)
    elif joint_type == "prismatic":
        motion[:3, 3] = value * axis
    return motion


@dataclass
class _BodyInertia:
    """Mass, first moment (kg m) and inertia about the body origin (kg m^2), body axes."""

    mass: float = 0.0
    first_moment: np.ndarray | None = None
    inertia_origin: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.first_moment is None:
            self.first_moment = np.zeros(3)
        if self.inertia_origin is None:
            self.inertia_origin = np.zeros((3, 3))

    def add(self, mass: float, com: np.ndarray, inertia_com: np.ndarray) -> None:
        """Add a rigid body of ``mass`` (kg), centre of mass ``com`` (m) and inertia about it."""
        self.mass += mass
        self.first_moment = self.first_moment + mass * com
        self.inertia_origin = self.inertia_origin + inertia_com + mass * _parallel_axis(com)


def _parallel_axis(offset: np.ndarray) -> np.ndarray:
    """``|r|^2 I - r r^T`` (m^2): the per-kilogram parallel-axis term of an offset ``r``."""
    return float(offset @ offset) * np.eye(3) - np.outer(offset, offset)


def _as_vector(value, size: int, name: str) -> np.ndarray:
    """``value`` as a finite float array of shape ``(size,)``, or InputError."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of {size} numbers, got {value!r}") from exc
    if array.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name} must be finite, got {array}")
    return array


class RodriguesLagrangeModel:
    """Serial-arm dynamics by Rodrigues' rotations and the Lagrange equations.

    Build it with :meth:`from_urdf`.  All methods take joint coordinates ``q`` (rad for
    revolute and continuous joints, m for prismatic ones) and rates ``v`` of shape ``(n,)``
    in the order of :attr:`joint_names`, and the payload mass ``payload_kg`` (kg).

    Attributes
    ----------
    joint_names : list of str
        The moving (non-fixed, non-locked) joints, root to tip.
    joint_types : list of str
        Their URDF types: ``"revolute"``, ``"continuous"`` or ``"prismatic"``.
    nv : int
        Number of degrees of freedom ``n``.
    gravity : (3,) array, m/s^2
        Gravity acceleration in the root-link frame.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        joint_types: Sequence[str],
        axes: np.ndarray,
        origins: np.ndarray,
        bodies: Sequence[_BodyInertia],
        payload_body: int,
        payload_com: np.ndarray,
        payload_unit_inertia: np.ndarray,
        gravity: np.ndarray,
    ) -> None:
        """Store a chain; prefer :meth:`from_urdf`.

        Parameters
        ----------
        joint_names, joint_types : sequences of n str
        axes : (n, 3) array
            Unit joint axes in their joint frames.
        origins : (n, 4, 4) array
            Transform from the previous body frame (the root link for joint 0) to each joint
            frame, fixed and locked joints in between included.
        bodies : sequence of n _BodyInertia
            Inertia of each body without the payload, in the body (child link) frame.
        payload_body : int
            Index of the body carrying the payload, -1 if it is fixed to the root.
        payload_com : (3,) array, m
            Payload centre of mass in that body frame.
        payload_unit_inertia : (3, 3) array, m^2
            Payload inertia about its centre of mass per kilogram, body-frame axes.
        gravity : (3,) array, m/s^2
        """
        self.joint_names = list(joint_names)
        self.joint_types = list(joint_types)
        self.nv = len(self.joint_names)
        self.gravity = np.array(gravity, dtype=float)
        self._axes = np.array(axes, dtype=float).reshape(self.nv, 3)
        self._origins = np.array(origins, dtype=float).reshape(self.nv, 4, 4)
        self._is_rotation = np.array([t in _ROTATION_TYPES for t in self.joint_types], bool)
        self._skews = np.array([_skew(a) for a in self._axes]).reshape(self.nv, 3, 3)
        self._skews_sq = self._skews @ self._skews
        self._mass = np.array([b.mass for b in bodies], dtype=float)
        self._first_moment = np.array([b.first_moment for b in bodies]).reshape(self.nv, 3)
        self._inertia_origin = np.array([b.inertia_origin for b in bodies]).reshape(self.nv, 3, 3)
        # Per kilogram of payload, what the payload adds to its body.
        self._payload_body = int(payload_body)
        self._payload_com = np.array(payload_com, dtype=float)
        self._payload_inertia_origin = np.array(payload_unit_inertia, dtype=float) + (
            _parallel_axis(self._payload_com)
        )
        idx = np.arange(self.nv)
        #: reflected rotor inertia per joint (gear ratio^2 x rotor inertia), kg m^2; set with
        #: :meth:`with_armature`
        self.armature = np.zeros(self.nv)
        self._lower = idx[None, :] <= idx[:, None]  # [i, j]: joint j moves body i
        self._before = idx[None, :] < idx[:, None]  # [j, k]: joint k < j

    # ------------------------------------------------------------------ building
    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike,
        payload_frame: str | None = None,
        payload_com: Sequence[float] = (0.0, 0.0, 0.0),
        payload_unit_inertia: np.ndarray | None = None,
        locked_joints: Mapping[str, float] | None = None,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
    ) -> RodriguesLagrangeModel:
        """Read a serial arm from a URDF file (with yourdfpy).

        Parameters
        ----------
        path : str or path-like
            The URDF file.
        payload_frame : str, optional
            URDF link the payload is rigidly attached to (any link, also one hung on fixed
            joints such as ``tool``).  The chain is the path from the root link to it.
            Default: the single chain's tip.
        payload_com : (3,) array, m
            Payload centre of mass in the ``payload_frame`` link frame.
        payload_unit_inertia : (3, 3) array, m^2, optional
            Payload rotational inertia about its centre of mass divided by its mass, in the
            ``payload_frame`` axes; default zero (a point mass).
        locked_joints : mapping of str to float, optional
            Joints held fixed at the given coordinate (rad or m), treated as fixed joints.
        gravity : (3,) array, m/s^2
            Gravity acceleration in the root-link frame.

        Returns
        -------
        RodriguesLagrangeModel

        Raises
        ------
        ModelError
            The URDF is not a serial chain (a moving joint off the chain, a floating or
            planar joint, a link with two parents), or a link of the chain has a negative
            mass or an inertia with a negative principal moment (a zero inertia, a point
            mass, is accepted).
        FrameNotFound
            ``payload_frame`` is not a link, or a locked joint is not a joint.
        InputError
            A malformed payload, gravity or locked-joint value.
        """
        try:
            urdf = yourdfpy.URDF.load(os.fspath(path), build_scene_graph=False, load_meshes=False)
        except (OSError, ValueError) as exc:
            raise ModelError(f"cannot read URDF {os.fspath(path)!r}: {exc}") from exc
        _check_inertial_elements(path)
        return cls._from_robot(
            urdf.robot,
            payload_frame=payload_frame,
            payload_com=payload_com,
            payload_unit_inertia=payload_unit_inertia,
            locked_joints=locked_joints,
            gravity=gravity,
        )

    @classmethod
    def _from_robot(
        cls,
        robot: yourdfpy.Robot,
        payload_frame: str | None,
        payload_com: Sequence[float],
        payload_unit_inertia: np.ndarray | None,
        locked_joints: Mapping[str, float] | None,
        gravity: Sequence[float],
    ) -> RodriguesLagrangeModel:
        """Build the model from a parsed yourdfpy ``Robot``; see :meth:`from_urdf`."""
        links = {link.name: link for link in robot.links}
        joints = {joint.name: joint for joint in robot.joints}
        locked = dict(locked_joints or {})
        com = _as_vector(payload_com, 3, "payload_com")
        unit_inertia = _payload_unit_inertia(payload_unit_inertia)
        gravity_vec = _as_vector(gravity, 3, "gravity")

        for name, value in locked.items():
            if name not in joints:
                raise FrameNotFound(name, sorted(joints), what="joint")
            if joints[name].type not in _MOVING_TYPES:
                raise InputError(
                    f"locked joint {name!r} is of type {joints[name].type!r}; only revolute, "
                    "continuous and prismatic joints can be locked"
                )
            try:
                finite = bool(np.isfinite(float(value)))
            except (TypeError, ValueError):
                finite = False
            if not finite:
                raise InputError(f"locked joint {name!r} needs a finite value, got {value!r}")

        parent_joint: dict[str, yourdfpy.Joint] = {}
        children: dict[str, list[yourdfpy.Joint]] = {name: [] for name in links}
        for joint in robot.joints:
            for end in (joint.parent, joint.child):
                if end not in links:
                    raise ModelError(f"joint {joint.name!r} refers to an unknown link {end!r}")
            if joint.type in _UNSUPPORTED_TYPES:
                raise ModelError(
                    f"joint {joint.name!r} is {joint.type}; only serial chains of revolute, "
                    "continuous and prismatic joints are supported"
                )
            if joint.type not in _MOVING_TYPES + ("fixed",):
                raise ModelError(f"joint {joint.name!r} has an unknown type {joint.type!r}")
            if joint.child in parent_joint:
                raise ModelError(
                    f"link {joint.child!r} is the child of two joints, "
                    f"{parent_joint[joint.child].name!r} and {joint.name!r}: not a tree"
                )
            parent_joint[joint.child] = joint
            children[joint.parent].append(joint)
        roots = [name for name in links if name not in parent_joint]
        if len(roots) != 1:
            raise ModelError(f"the URDF must have exactly one root link, it has {roots}")
        root = roots[0]

        def is_moving(joint: yourdfpy.Joint) -> bool:
            return joint.type in _MOVING_TYPES and joint.name not in locked

        if payload_frame is not None:
            if payload_frame not in links:
                raise FrameNotFound(payload_frame, sorted(links), what="link")
            tip = payload_frame
        else:
            tip = _single_chain_tip(root, children, is_moving)

        path_joints: list[yourdfpy.Joint] = []
        link = tip
        while link != root:
            path_joints.append(parent_joint[link])
            link = parent_joint[link].parent
        path_joints.reverse()
        on_path = {joint.name for joint in path_joints}
        for joint in robot.joints:
            if is_moving(joint) and joint.name not in on_path:
                raise ModelError(
                    f"joint {joint.name!r} ({joint.type}) is not on the serial chain from "
                    f"{root!r} to {tip!r}; lock it with locked_joints={{{joint.name!r}: value}}"
                    " or choose another payload frame"
                )

        chain = [joint for joint in path_joints if is_moving(joint)]
        index = {joint.name: k for k, joint in enumerate(chain)}
        n = len(chain)
        axes = np.zeros((n, 3))
        origins = np.zeros((n, 4, 4))
        bodies = [_BodyInertia() for _ in range(n)]
        link_body: dict[str, tuple[int, np.ndarray]] = {}

        # Walk the tree: every link belongs to the body of its nearest moving ancestor,
        # at a fixed placement in that body's frame.
        stack: list[tuple[str, int, np.ndarray]] = [(root, -1, np.eye(4))]
        while stack:
            name, body, placement = stack.pop()
            link_body[name] = (body, placement)
            if body >= 0:
                _add_link_inertia(bodies[body], links[name], placement)
            for joint in children[name]:
                origin = _origin(joint.origin)
                if joint.name in index:
                    k = index[joint.name]
                    axes[k] = _unit_axis(joint)
                    origins[k] = placement @ origin
                    stack.append((joint.child, k, np.eye(4)))
                else:
                    value = float(locked.get(joint.name, 0.0))
                    motion = (
                        _joint_motion(joint.type, _unit_axis(joint), value)
                        if joint.type in _MOVING_TYPES
                        else np.eye(4)
                    )
                    stack.append((joint.child, body, placement @ origin @ motion))

        payload_body, payload_placement = link_body[tip]
        rotation = payload_placement[:3, :3]
        return cls(
            joint_names=[joint.name for joint in chain],
            joint_types=[joint.type for joint in chain],
            axes=axes,
            origins=origins,
            bodies=bodies,
            payload_body=payload_body,
            payload_com=payload_placement[:3, :3] @ com + payload_placement[:3, 3],
            payload_unit_inertia=rotation @ unit_inertia @ rotation.T,
            gravity=gravity_vec,
        )

    # ------------------------------------------------------------------ kinematics
    def _check_state(self, value, name: str) -> np.ndarray:
        return _as_vector(value, self.nv, name)

    def _body_parameters(self, payload_kg: float) -> tuple[np.ndarray, ...]:
        """Masses (n,), centres of mass (n, 3) and inertias about them (n, 3, 3), body frames."""
        payload = float(payload_kg)
        if not np.isfinite(payload):
            raise InputError(f"payload_kg must be finite, got {payload_kg!r}")
        mass = self._mass.copy()
        first_moment = self._first_moment.copy()
        inertia_origin = self._inertia_origin.copy()
        b = self._payload_body
        if b >= 0 and payload != 0.0:
            mass[b] += payload
            first_moment[b] += payload * self._payload_com
            inertia_origin[b] += payload * self._payload_inertia_origin
        com = np.zeros_like(first_moment)
        has_mass = mass != 0.0
        com[has_mass] = first_moment[has_mass] / mass[has_mass, None]
        shift = np.einsum("ia,ia->i", com, com)[:, None, None] * np.eye(3) - np.einsum(
            "ia,ib->iab", com, com
        )
        return mass, com, inertia_origin - mass[:, None, None] * shift

    def _kinematics(self, q: np.ndarray, payload_kg: float):
        """World-frame joint axes, joint origins, body centres of mass and inertias.

        Returns
        -------
        mass : (n,) array, kg
        z : (n, 3) array
            Unit joint axes.
        w : (n, 3) array
            ``z`` for rotations, zero for translations.
        p : (n, 3) array, m
            Joint-frame origins.
        c : (n, 3) array, m
            Body centres of mass.
        inertia : (n, 3, 3) array, kg m^2
            ``R_i I_i R_i^T``, body inertias about their centres of mass, world axes.
        """
        mass, com_local, inertia_local = self._body_parameters(payload_kg)
        n = self.nv
        z = np.empty((n, 3))
        p = np.empty((n, 3))
        c = np.empty((n, 3))
        inertia = np.empty((n, 3, 3))
        rotation = np.eye(3)
        position = np.zeros(3)
        for k in range(n):
            origin = self._origins[k]
            position = position + rotation @ origin[:3, 3]
            rotation = rotation @ origin[:3, :3]
            z[k] = rotation @ self._axes[k]
            p[k] = position
            if self._is_rotation[k]:
                rotation = rotation @ _rodrigues(self._skews[k], self._skews_sq[k], q[k])
            else:
                position = position + q[k] * z[k]
            c[k] = position + rotation @ com_local[k]
            inertia[k] = rotation @ inertia_local[k] @ rotation.T
        w = z * self._is_rotation[:, None]
        return mass, z, w, p, c, inertia

    def _jacobians(self, z, w, p, c) -> tuple[np.ndarray, np.ndarray]:
        """Centre-of-mass and angular Jacobians, laid out ``[body i, joint j, xyz]``."""
        lever = _cross(z[None, :, :], c[:, None, :] - p[None, :, :])
        jac_com = np.where(self._is_rotation[None, :, None], lever, z[None, :, :])
        jac_com = jac_com * self._lower[:, :, None]
        jac_ang = w[None, :, :] * self._lower[:, :, None]
        return jac_com, jac_ang

    def _terms(self, q, payload_kg: float, derivative: bool):
        """Mass matrix, gravity torque and (optionally) the mass-matrix derivative."""
        q = self._check_state(q, "q")
        mass, z, w, p, c, inertia = self._kinematics(q, payload_kg)
        jac_com, jac_ang = self._jacobians(z, w, p, c)
        inertia_jac = np.einsum("iab,ijb->ija", inertia, jac_ang)  # R I R^T A_v, [i, j, xyz]
        mass_matrix = np.einsum("i,ija,ika->jk", mass, jac_com, jac_com) + np.einsum(
            "ija,ika->jk", jac_ang, inertia_jac
        )
        # reflected rotor inertia: constant, on the diagonal (no q derivative)
        mass_matrix[np.diag_indices(self.nv)] += self.armature
        gravity_torque = -np.einsum("i,ija,a->j", mass, jac_com, self.gravity)
        if not derivative:
            return mass_matrix, gravity_torque, None

        before = self._before[None, :, :, None]  # [., j, k, .]: k < j
        # d A_vc^i[:, j] / dq_k, laid out [i, j, k, xyz]
        turned = _cross(w[None, None, :, :], jac_com[:, :, None, :])  # w_k x A_vc^i[:, j]
        swung = _cross(w[None, :, None, :], jac_com[:, None, :, :])  # w_j x A_vc^i[:, k]
        djac_com = np.where(before, turned, swung)
        djac_ang = np.where(before, _cross(w[None, None, :, :], jac_ang[:, :, None, :]), 0.0)

        translational = np.einsum("i,ijka,ila->jlk", mass, djac_com, jac_com)
        rotational = np.einsum("ijka,ila->jlk", djac_ang, inertia_jac)
        # Turning of R_i I_i R_i^T by joint k <= i:
        # A_j^T ([w_k]x I - I [w_k]x) A_l = A_j . (w_k x I A_l) + (A_l . (w_k x I A_j))
        spin = _cross(w[None, None, :, :], inertia_jac[:, :, None, :])  # [i, l, k, xyz]
        spin = spin * self._lower[:, None, :, None]
        turning = np.einsum("ija,ilka->jlk", jac_ang, spin)
        half = translational + rotational + turning
        dmass = half + half.transpose(1, 0, 2)
        return mass_matrix, gravity_torque, dmass

    # ------------------------------------------------------------------ public API
    def mass_matrix(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Joint-space mass matrix ``M(q)`` (eq. 11).

        Parameters
        ----------
        q : (n,) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        (n, n) array, kg m^2 (kg for prismatic rows/columns), symmetric
        """
        return self._terms(q, payload_kg, derivative=False)[0]

    def mass_matrix_derivative(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Analytic derivative of the mass matrix with respect to the joint coordinates.

        Parameters
        ----------
        q : (n,) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        (n, n, n) array
            ``dM[i, j, k] = d M[i, j] / d q_k``.
        """
        return self._terms(q, payload_kg, derivative=True)[2]

    @staticmethod
    def _christoffel(dmass: np.ndarray, v: np.ndarray) -> np.ndarray:
        mdot_v = np.einsum("ijk,j,k->i", dmass, v, v)
        grad_energy = np.einsum("jki,j,k->i", dmass, v, v)
        return mdot_v - 0.5 * grad_energy

    def coriolis(self, q, v, payload_kg: float = 0.0) -> np.ndarray:
        """Coriolis and centrifugal torques ``c(q, v) = Mdot v - 1/2 d(v^T M v)/dq`` (eq. 12).

        Parameters
        ----------
        q : (n,) array, rad or m
        v : (n,) array, rad/s or m/s
        payload_kg : float, kg

        Returns
        -------
        (n,) array, N m (N for prismatic joints); gravity not included
        """
        v = self._check_state(v, "v")
        dmass = self._terms(q, payload_kg, derivative=True)[2]
        return self._christoffel(dmass, v)

    def gravity_torque(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Joint torques that balance gravity, ``g(q) = dV/dq``.

        Same sign as Pinocchio's ``computeGeneralizedGravity``: ``tau = g(q)`` holds the arm
        at rest.

        Parameters
        ----------
        q : (n,) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        (n,) array, N m (N for prismatic joints)
        """
        return self._terms(q, payload_kg, derivative=False)[1]

    def inverse_dynamics(self, q, v, a, payload_kg: float = 0.0) -> np.ndarray:
        """Joint torques ``tau = M(q) a + c(q, v) + g(q)``.

        Parameters
        ----------
        q : (n,) array, rad or m
        v : (n,) array, rad/s or m/s
        a : (n,) array, rad/s^2 or m/s^2
        payload_kg : float, kg

        Returns
        -------
        (n,) array, N m (N for prismatic joints)
        """
        v = self._check_state(v, "v")
        a = self._check_state(a, "a")
        mass_matrix, gravity_torque, dmass = self._terms(q, payload_kg, derivative=True)
        return mass_matrix @ a + self._christoffel(dmass, v) + gravity_torque

    def forward_dynamics(self, q, v, tau, payload_kg: float = 0.0) -> np.ndarray:
        """Joint accelerations ``a = M(q)^-1 (tau - c(q, v) - g(q))``.

        Parameters
        ----------
        q : (n,) array, rad or m
        v : (n,) array, rad/s or m/s
        tau : (n,) array, N m (N for prismatic joints)
        payload_kg : float, kg

        Returns
        -------
        (n,) array, rad/s^2 or m/s^2
        """
        v = self._check_state(v, "v")
        tau = self._check_state(tau, "tau")
        mass_matrix, gravity_torque, dmass = self._terms(q, payload_kg, derivative=True)
        rhs = tau - self._christoffel(dmass, v) - gravity_torque
        try:
            return np.linalg.solve(mass_matrix, rhs)
        except np.linalg.LinAlgError as exc:
            raise ModelError(
                "the mass matrix is singular: some joint moves no mass; "
                "give its links an inertia or lock it"
            ) from exc

    def with_armature(self, armature) -> RodriguesLagrangeModel:
        """A copy whose joints carry the reflected rotor inertia ``armature`` ``(n,)``, kg m^2
        (added to the mass matrix's diagonal, as Pinocchio's ``model.armature``)."""
        import copy

        arm = _as_vector(armature, self.nv, "armature")
        if np.any(arm < 0):
            raise InputError(f"armature must be >= 0 kg m^2 per joint, got {arm.tolist()}")
        out = copy.copy(self)
        out.armature = arm.copy()
        return out

    def __repr__(self) -> str:
        return f"RodriguesLagrangeModel(nv={self.nv}, joint_names={self.joint_names})"


# ---------------------------------------------------------------------- URDF helpers
def _origin(origin: np.ndarray | None) -> np.ndarray:
    """A yourdfpy origin (4x4, or None when the element is absent) as a transform."""
    return np.eye(4) if origin is None else np.asarray(origin, dtype=float)


def _unit_axis(joint: yourdfpy.Joint) -> np.ndarray:
    """Joint axis normalised to unit length (URDF default x, as Pinocchio does)."""
    axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, float)
    norm = float(np.linalg.norm(axis))
    if not np.isfinite(norm) or norm < 1e-12:
        raise ModelError(f"joint {joint.name!r} has a zero or invalid axis {joint.axis}")
    return axis / norm


def _single_chain_tip(root: str, children, is_moving) -> str:
    """Tip of the chain when no payload frame is given: follow the moving joints."""

    def has_moving(link: str) -> bool:
        return any(is_moving(j) or has_moving(j.child) for j in children[link])

    link = root
    while children[link]:
        branches = [j for j in children[link] if is_moving(j) or has_moving(j.child)]
        if len(branches) > 1:
            names = ", ".join(repr(j.name) for j in branches)
            raise ModelError(
                f"link {link!r} branches into joints {names} that each lead to moving "
                "joints: not a serial chain; give payload_frame and lock the other branch"
            )
        if branches:
            link = branches[0].child
        elif len(children[link]) == 1:
            link = children[link][0].child
        else:
            break
    return link


_INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _check_inertial_elements(path: str | os.PathLike) -> None:
    """Refuse an <inertial> without <mass>, or an <inertia> missing one of its six values.

    yourdfpy reads a missing ``ixx``/``iyy``/``izz`` as 1 and a missing ``<mass>`` as none,
    while urdfdom (Pinocchio) logs an error and carries on with another guess, so such a
    file would give two different robots.
    """
    try:
        root = ElementTree.parse(os.fspath(path)).getroot()
    except ElementTree.ParseError:
        return  # yourdfpy recovered from it; nothing more to check here
    for link in root.iter("link"):
        for inertial in link.findall("inertial"):
            name = link.get("name")
            if inertial.find("mass") is None or inertial.find("mass").get("value") is None:
                raise ModelError(f"link {name!r}: <inertial> needs <mass value=...>")
            inertia = inertial.find("inertia")
            missing = [a for a in _INERTIA_ATTRIBUTES if inertia is None or a not in inertia.attrib]
            if missing:
                raise ModelError(
                    f"link {name!r}: <inertia> misses {', '.join(missing)} (URDF needs all six)"
                )


def _add_link_inertia(body: _BodyInertia, link: yourdfpy.Link, placement: np.ndarray) -> None:
    """Validate a link's <inertial> and add it to ``body`` at ``placement`` (4x4)."""
    inertial = link.inertial
    if inertial is None:
        return
    mass = 0.0 if inertial.mass is None else float(inertial.mass)
    inertia = np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia)
    if not np.isfinite(mass) or mass < 0.0:
        raise ModelError(f"link {link.name!r} has mass {mass}; it must be >= 0 kg")
    if not np.all(np.isfinite(inertia)):
        raise ModelError(f"link {link.name!r} has a non-finite inertia")
    eig = np.linalg.eigvalsh(inertia)
    # a zero (or singular) inertia with a mass is a point mass (or a thin rod): frame links
    # such as SO-101's gripper_frame_link or Baxter's left_gripper are written so, and
    # Pinocchio takes them; only a negative principal moment is not a body
    if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
        raise ModelError(
            f"link {link.name!r} has an inertia that is not positive definite nor a point "
            f"mass's (a negative principal moment; eigenvalues {eig} kg m^2)"
        )
    frame = placement @ _origin(inertial.origin)
    rotation = frame[:3, :3]
    body.add(mass, frame[:3, 3], rotation @ inertia @ rotation.T)


def _payload_unit_inertia(value) -> np.ndarray:
    """Payload inertia per kilogram (3x3, m^2), validated symmetric positive semi-definite."""
    if value is None:
        return np.zeros((3, 3))
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"payload_unit_inertia must be a 3x3 array, got {value!r}") from exc
    if array.shape != (3, 3) or not np.all(np.isfinite(array)):
        raise InputError(f"payload_unit_inertia must be a finite 3x3 array, got {array}")
    if not np.allclose(array, array.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(array).max())):
        raise InputError(f"payload_unit_inertia must be symmetric, got {array}")
    if np.linalg.eigvalsh(array)[0] < -1e-12 * max(1.0, np.abs(array).max()):
        raise InputError(f"payload_unit_inertia must be positive semi-definite, got {array}")
    return array
