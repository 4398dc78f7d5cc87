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

Every method takes one state, ``(n,)`` arrays, or ``K`` nodes at once, ``(K, n)`` arrays, and
then computes with array operations over the nodes (the only Python loop runs over the
``n`` joints, along the chain).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import FrameNotFound, InputError, ModelError

if TYPE_CHECKING:  # imported where a URDF is read: its import takes ~1.8 s (hand_cache)
    import yourdfpy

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


def _as_states(value, size: int, name: str, like: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a finite float array of shape ``(size,)`` or ``(K, size)``, or InputError.

    With ``like`` (the shape of ``q``), the shape must be exactly that one.
    """
    expected = f"({size},) or (K, {size})" if like is None else f"{like}, that of q"
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of shape {expected}, got {value!r}") from exc
    if like is None:
        fits = array.ndim in (1, 2) and array.shape[-1] == size
    else:
        fits = array.shape == like
    if not fits:
        raise InputError(f"{name} must have shape {expected}, got shape {array.shape}")
    finite = np.isfinite(array)
    if not np.all(finite):
        if array.ndim == 1:
            raise InputError(f"{name} must be finite, got {array}")
        node = int(np.flatnonzero(~finite.all(axis=1))[0])
        raise InputError(f"{name} must be finite, got {array[node]} at node {node}")
    return array


class RodriguesLagrangeModel:
    """Serial-arm dynamics by Rodrigues' rotations and the Lagrange equations.

    Build it with :meth:`from_urdf`.  All methods take joint coordinates ``q`` (rad for
    revolute and continuous joints, m for prismatic ones) and rates ``v`` in the order of
    :attr:`joint_names`, of shape ``(n,)`` for one state or ``(K, n)`` for ``K`` nodes (the
    other arrays then have the shape of ``q``, and every result gains a leading ``K`` axis),
    and the payload mass ``payload_kg`` (kg), the same at every node.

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
        # the joint frames' rotations applied to the axis and to V, V^2 (see _kinematics)
        self._origin_axes = np.einsum("jab,jb->ja", self._origins[:, :3, :3], self._axes)
        self._origin_skews = self._origins[:, :3, :3] @ self._skews
        self._origin_skews_sq = self._origins[:, :3, :3] @ self._skews_sq
        self._mass = np.array([b.mass for b in bodies], dtype=float)
        self._first_moment = np.array([b.first_moment for b in bodies]).reshape(self.nv, 3)
        self._inertia_origin = np.array([b.inertia_origin for b in bodies]).reshape(self.nv, 3, 3)
        # Per kilogram of payload, what the payload adds to its body.
        self._payload_body = int(payload_body)
        self._payload_com = np.array(payload_com, dtype=float)
        self._payload_unit_inertia = np.array(payload_unit_inertia, dtype=float)
        self._payload_inertia_origin = self._payload_unit_inertia + (
            _parallel_axis(self._payload_com)
        )
        idx = np.arange(self.nv)
        #: reflected rotor inertia per joint (gear ratio^2 x rotor inertia), kg m^2; set with
        #: :meth:`with_armature`
        self.armature = np.zeros(self.nv)
        self._lower = idx[None, :] <= idx[:, None]  # [i, j]: joint j moves body i
        self._before = idx[None, :] < idx[:, None]  # [j, k]: joint k < j

    # ------------------------------------------------------------------ building
    def parameters(self) -> dict:
        """The constructor's arguments (copies; bodies as ``mass`` (n,), ``first_moment``
        (n, 3) and ``inertia_origin`` (n, 3, 3) arrays): :meth:`from_parameters` rebuilds
        the model from them (:mod:`loadcap.dynamics.hand_cache` keeps them)."""
        return {
            "joint_names": list(self.joint_names),
            "joint_types": list(self.joint_types),
            "axes": self._axes.copy(),
            "origins": self._origins.copy(),
            "mass": self._mass.copy(),
            "first_moment": self._first_moment.copy(),
            "inertia_origin": self._inertia_origin.copy(),
            "payload_body": self._payload_body,
            "payload_com": self._payload_com.copy(),
            "payload_unit_inertia": self._payload_unit_inertia.copy(),
            "gravity": self.gravity.copy(),
        }

    @classmethod
    def from_parameters(
        cls, mass, first_moment, inertia_origin, **others
    ) -> RodriguesLagrangeModel:
        """The model of :meth:`parameters`' output."""
        bodies = [
            _BodyInertia(float(m), np.array(f, dtype=float), np.array(i, dtype=float))
            for m, f, i in zip(mass, first_moment, inertia_origin, strict=True)
        ]
        return cls(bodies=bodies, **others)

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
        from . import hand_cache

        arguments = {
            "path": path,
            "payload_frame": payload_frame,
            "payload_com": payload_com,
            "payload_unit_inertia": payload_unit_inertia,
            "locked_joints": locked_joints,
            "gravity": gravity,
        }
        cached = hand_cache.load(arguments)
        if cached is not None:
            return cached
        import yourdfpy

        try:
            urdf = yourdfpy.URDF.load(os.fspath(path), build_scene_graph=False, load_meshes=False)
        except (OSError, ValueError) as exc:
            raise ModelError(f"cannot read URDF {os.fspath(path)!r}: {exc}") from exc
        _check_inertial_elements(path)
        model = cls._from_robot(
            urdf.robot,
            payload_frame=payload_frame,
            payload_com=payload_com,
            payload_unit_inertia=payload_unit_inertia,
            locked_joints=locked_joints,
            gravity=gravity,
        )
        hand_cache.store(arguments, model)
        return model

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
    def _check_states(self, q, *others: tuple[object, str]) -> tuple[bool, list[np.ndarray]]:
        """Validate ``q`` ``(n,)`` or ``(K, n)`` and the ``(value, name)`` pairs of its shape.

        Returns
        -------
        single : bool
            Whether ``q`` was one state ``(n,)``.
        arrays : list of (K, n) arrays
            ``q`` and the others, one state as ``K = 1``.
        """
        q = _as_states(q, self.nv, "q")
        arrays = [q] + [_as_states(value, self.nv, name, like=q.shape) for value, name in others]
        return q.ndim == 1, [array[None] if array.ndim == 1 else array for array in arrays]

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
        """World-frame joint axes, joint origins, body centres of mass and inertias at K nodes.

        Parameters
        ----------
        q : (K, n) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        mass : (n,) array, kg
        z : (K, n, 3) array
            Unit joint axes.
        w : (K, n, 3) array
            ``z`` for rotations, zero for translations.
        p : (K, n, 3) array, m
            Joint-frame origins.
        c : (K, n, 3) array, m
            Body centres of mass.
        inertia : (K, n, 3, 3) array, kg m^2
            ``R_i I_i R_i^T``, body inertias about their centres of mass, world axes.
        """
        mass, com_local, inertia_local = self._body_parameters(payload_kg)
        nodes, n = q.shape
        z = np.empty((nodes, n, 3))
        p = np.empty((nodes, n, 3))
        body_rotation = np.empty((nodes, n, 3, 3))
        body_position = np.empty((nodes, n, 3))
        rotation = np.broadcast_to(np.eye(3), (nodes, 3, 3))
        position = np.zeros((nodes, 3))
        sin = np.sin(q)
        versine = 2.0 * np.sin(0.5 * q) ** 2  # 2 sin^2(q / 2) = 1 - cos q
        for j in range(n):  # along the chain, every node at once
            origin = self._origins[j]
            position = position + rotation @ origin[:3, 3]
            z[:, j] = rotation @ self._origin_axes[j]
            p[:, j] = position
            if self._is_rotation[j]:
                # origin rotation times Rodrigues' A_j(q_j), eq. 3: O + sin q O V + vers q O V^2
                turn = origin[:3, :3] + (
                    sin[:, j, None, None] * self._origin_skews[j]
                    + versine[:, j, None, None] * self._origin_skews_sq[j]
                )
                rotation = rotation @ turn
            else:
                rotation = rotation @ origin[:3, :3]
                position = position + q[:, j, None] * z[:, j]
            body_rotation[:, j] = rotation
            body_position[:, j] = position
        c = body_position + (body_rotation @ com_local[..., None])[..., 0]
        inertia = body_rotation @ inertia_local @ body_rotation.transpose(0, 1, 3, 2)
        w = z * self._is_rotation[:, None]
        return mass, z, w, p, c, inertia

    def _com_jacobians(self, z, p, c) -> np.ndarray:
        """Centre-of-mass Jacobians ``A_vc``, ``(K, n, n, 3)`` laid out ``[node, body i,
        joint j, xyz]``, from the ``(K, n, 3)`` arrays of :meth:`_kinematics`.  (The angular
        ones, ``w_j`` for ``j <= i``, enter :meth:`_terms` through suffix sums instead.)"""
        lever = _cross(z[:, None, :, :], c[:, :, None, :] - p[:, None, :, :])
        jac_com = np.where(self._is_rotation[:, None], lever, z[:, None, :, :])
        return jac_com * self._lower[:, :, None]

    def _terms(self, q: np.ndarray, payload_kg: float, derivative: bool):
        """Mass matrix, gravity torque and (optionally) the mass-matrix derivative at K nodes.

        The sums over the bodies ``i`` of the module docstring are taken once per node:

        * translation, with ``(w x a) . b = w . (a x b)``: the Gram matrix
          ``G[j, a, l, b] = sum_i m_i A_vc^i[a, j] A_vc^i[b, l]`` (a batched matrix product)
          gives ``sum_i m_i (A_vc^i)^T A_vc^i`` (its trace over ``a = b``) and
          ``S[j, l] = sum_i m_i A_vc^i[:, j] x A_vc^i[:, l]``, and the derivative's half
          ``sum_i m_i (d A_vc^i[:, j] / dq_k) . A_vc^i[:, l]`` is ``w_k . S[j, l]`` for
          ``k < j`` and ``w_j . S[k, l]`` for ``k >= j``;
        * rotation: body ``i`` sees the axes ``w_j`` of the joints ``j <= i``, so with the
          suffix sums ``Isum_m = sum_{i >= m} R_i I_i R_i^T`` and
          ``U[j, l] = Isum_{max(j, l)} w_l``, the rotational part of ``M`` is
          ``w_j . U[j, l]``; of its derivative's half, the turning of the axis ``w_j``
          (``k < j``) and of the inertias (``k <= i``) cancel for ``k <= j``, leaving
          ``w_j . (w_k x U[k, l])`` for ``k > j``.

        Parameters
        ----------
        q : (K, n) array, rad or m
            Checked by :meth:`_check_states`.
        payload_kg : float, kg
        derivative : bool
            Whether to compute ``dmass`` (else None).

        Returns
        -------
        mass_matrix : (K, n, n) array
        gravity_torque : (K, n) array
        dmass : (K, n, n, n) array or None
            ``dmass[node, j, l, k] = d M[j, l] / d q_k`` at that node.
        """
        mass, z, w, p, c, inertia = self._kinematics(q, payload_kg)
        jac_com = self._com_jacobians(z, p, c)
        nodes, n = q.shape
        # G[node, (j, a), (l, b)] = sum_i m_i A_vc^i[a, j] A_vc^i[b, l]
        by_body = jac_com.reshape(nodes, n, 3 * n)  # [node, i, (j, a)]
        gram = np.matmul(by_body.transpose(0, 2, 1), mass[:, None] * by_body)
        gram = gram.reshape(nodes, n, 3, n, 3)
        # U[node, j, l] = (sum_{i >= max(j, l)} R_i I_i R_i^T) w_l
        inertia_suffix = np.cumsum(inertia[:, ::-1], axis=1)[:, ::-1]
        # [node, m, l, xyz]; the inertias are symmetric: w_l^T Isum_m = (Isum_m w_l)^T
        inertia_axes = np.matmul(w[:, None], inertia_suffix)
        idx = np.arange(n)
        upper = inertia_axes[:, np.maximum.outer(idx, idx), idx[None, :]]  # [node, j, l, xyz]

        rotational = (w[:, :, None, :] * upper).sum(axis=-1)  # w_j . U[j, l]
        mass_matrix = np.einsum("njala->njl", gram) + rotational
        # reflected rotor inertia: constant, on the diagonal (no q derivative)
        mass_matrix[:, idx, idx] += self.armature
        gravity_torque = -np.einsum("i,nij->nj", mass, jac_com @ self.gravity)
        if not derivative:
            return mass_matrix, gravity_torque, None

        moment = np.stack(  # S[node, j, l] = sum_i m_i A_vc^i[:, j] x A_vc^i[:, l]
            [
                gram[:, :, 1, :, 2] - gram[:, :, 2, :, 1],
                gram[:, :, 2, :, 0] - gram[:, :, 0, :, 2],
                gram[:, :, 0, :, 1] - gram[:, :, 1, :, 0],
            ],
            axis=-1,
        )
        # (S + w x U)[k, l]; its w x U part is the rotation's k > j (zero at k = j)
        after = moment + _cross(w[:, :, None, :], upper)
        # half[node, j, l, k] = w_k . S[j, l] (k < j),  w_j . (S + w x U)[k, l] (k >= j)
        w_t = w.transpose(0, 2, 1)  # [node, xyz, k]
        turned = np.matmul(moment.reshape(nodes, n * n, 3), w_t).reshape(nodes, n, n, n)
        swung = np.matmul(w, after.reshape(nodes, n * n, 3).transpose(0, 2, 1))
        swung = swung.reshape(nodes, n, n, n).transpose(0, 1, 3, 2)  # [node, j, k, l] -> l, k
        half = np.where(self._before[:, None, :], turned, swung)
        dmass = half + half.transpose(0, 2, 1, 3)
        return mass_matrix, gravity_torque, dmass

    # ------------------------------------------------------------------ public API
    def mass_matrix(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Joint-space mass matrix ``M(q)`` (eq. 11).

        Parameters
        ----------
        q : (n,) or (K, n) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        (n, n) array, or (K, n, n); kg m^2 (kg for prismatic rows/columns), symmetric
        """
        single, (q,) = self._check_states(q)
        mass_matrix = self._terms(q, payload_kg, derivative=False)[0]
        return mass_matrix[0] if single else mass_matrix

    def mass_matrix_derivative(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Analytic derivative of the mass matrix with respect to the joint coordinates.

        Parameters
        ----------
        q : (n,) or (K, n) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        (n, n, n) array, or (K, n, n, n)
            ``dM[i, j, k] = d M[i, j] / d q_k`` (``dM[node, i, j, k]`` for K nodes).
        """
        single, (q,) = self._check_states(q)
        dmass = self._terms(q, payload_kg, derivative=True)[2]
        return dmass[0] if single else dmass

    @staticmethod
    def _christoffel(dmass: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``c = Mdot v - 1/2 d(v^T M v)/dq`` from ``dmass`` (K, n, n, n) and ``v`` (K, n)."""
        mdot_v = np.einsum("nijk,nj,nk->ni", dmass, v, v)
        grad_energy = np.einsum("njki,nj,nk->ni", dmass, v, v)
        return mdot_v - 0.5 * grad_energy

    def coriolis(self, q, v, payload_kg: float = 0.0) -> np.ndarray:
        """Coriolis and centrifugal torques ``c(q, v) = Mdot v - 1/2 d(v^T M v)/dq`` (eq. 12).

        Parameters
        ----------
        q : (n,) or (K, n) array, rad or m
        v : array of the shape of q, rad/s or m/s
        payload_kg : float, kg

        Returns
        -------
        (n,) or (K, n) array, N m (N for prismatic joints); gravity not included
        """
        single, (q, v) = self._check_states(q, (v, "v"))
        dmass = self._terms(q, payload_kg, derivative=True)[2]
        coriolis = self._christoffel(dmass, v)
        return coriolis[0] if single else coriolis

    def gravity_torque(self, q, payload_kg: float = 0.0) -> np.ndarray:
        """Joint torques that balance gravity, ``g(q) = dV/dq``.

        Same sign as Pinocchio's ``computeGeneralizedGravity``: ``tau = g(q)`` holds the arm
        at rest.

        Parameters
        ----------
        q : (n,) or (K, n) array, rad or m
        payload_kg : float, kg

        Returns
        -------
        (n,) or (K, n) array, N m (N for prismatic joints)
        """
        single, (q,) = self._check_states(q)
        gravity_torque = self._terms(q, payload_kg, derivative=False)[1]
        return gravity_torque[0] if single else gravity_torque

    def inverse_dynamics(self, q, v, a, payload_kg: float = 0.0) -> np.ndarray:
        """Joint torques ``tau = M(q) a + c(q, v) + g(q)``, at one state or at K nodes at once.

        Parameters
        ----------
        q : (n,) or (K, n) array, rad or m
        v : array of the shape of q, rad/s or m/s
        a : array of the shape of q, rad/s^2 or m/s^2
        payload_kg : float, kg

        Returns
        -------
        (n,) or (K, n) array, N m (N for prismatic joints)
        """
        single, (q, v, a) = self._check_states(q, (v, "v"), (a, "a"))
        mass_matrix, gravity_torque, dmass = self._terms(q, payload_kg, derivative=True)
        tau = np.einsum("njk,nk->nj", mass_matrix, a) + self._christoffel(dmass, v)
        tau += gravity_torque
        return tau[0] if single else tau

    def forward_dynamics(self, q, v, tau, payload_kg: float = 0.0) -> np.ndarray:
        """Joint accelerations ``a = M(q)^-1 (tau - c(q, v) - g(q))``.

        Parameters
        ----------
        q : (n,) or (K, n) array, rad or m
        v : array of the shape of q, rad/s or m/s
        tau : array of the shape of q, N m (N for prismatic joints)
        payload_kg : float, kg

        Returns
        -------
        (n,) or (K, n) array, rad/s^2 or m/s^2
        """
        single, (q, v, tau) = self._check_states(q, (v, "v"), (tau, "tau"))
        mass_matrix, gravity_torque, dmass = self._terms(q, payload_kg, derivative=True)
        rhs = tau - self._christoffel(dmass, v) - gravity_torque
        try:
            accel = np.linalg.solve(mass_matrix, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError as exc:
            raise ModelError(
                "the mass matrix is singular: some joint moves no mass; "
                "give its links an inertia or lock it"
            ) from exc
        return accel[0] if single else accel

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
