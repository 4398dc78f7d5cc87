"""The payload: a rigid body of unknown mass attached to the payload frame.

The *shape* of the payload is fixed and its mass ``m`` (kg) is the decision variable: the
centre of mass sits at ``com_offset`` (m, in the payload frame) and the rotational inertia
about the centre of mass is ``m * unit_inertia`` (``unit_inertia`` in m^2, payload-frame
axes; a payload of uniform density scaled in mass keeps its shape).  With that convention
the joint torques are affine in the mass for a fixed motion::

    tau(q, v, a, m) = tau_robot(q, v, a) + m * w(q, v, a)

:class:`~loadcap.dynamics.pinocchio_.PinocchioDynamics` computes both parts.  The seed's
payload is a point mass at the frame origin: ``Payload()``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import InputError, ModelError
from .robot import check_inertia


def _vector3(values, what: str) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be 3 finite numbers, got {values!r}") from None
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be 3 finite numbers, got {values!r}")
    return arr


@dataclass(frozen=True, eq=False)
class Payload:
    """Shape of the payload (its mass is what loadcap maximises).

    Attributes
    ----------
    com_offset : (3,) array, m
        Centre of mass in the payload frame.
    unit_inertia : (3, 3) array, m^2
        Rotational inertia about the centre of mass per kilogram of payload, payload-frame
        axes (e.g. ``diag(b^2 + c^2, a^2 + c^2, a^2 + b^2) / 12`` for an a x b x c box).
        Symmetric, positive semidefinite, with principal moments that satisfy the triangle
        inequality.

    Both arrays are read-only copies of what was given.

    Raises
    ------
    InputError
        A ``com_offset`` that is not 3 finite numbers, a ``unit_inertia`` that is not 3x3 or
        not the inertia of a rigid body.
    """

    com_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    unit_inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        com = _vector3(self.com_offset, "payload com_offset (m)")
        try:
            inertia = np.array(self.unit_inertia, dtype=float)
        except (TypeError, ValueError):
            raise InputError(
                f"payload unit_inertia must be a 3x3 matrix of numbers (m^2), got "
                f"{self.unit_inertia!r}"
            ) from None
        if inertia.shape != (3, 3):
            raise InputError(f"payload unit_inertia must be 3x3 (m^2), got shape {inertia.shape}")
        try:
            check_inertia(1.0, inertia, "payload unit_inertia (per kg of payload, m^2)")
        except ModelError as exc:
            raise InputError(str(exc).replace("kg m^2", "m^2")) from None
        # the dynamics caches quantities derived from these: keep them immutable
        com.flags.writeable = False
        inertia.flags.writeable = False
        object.__setattr__(self, "com_offset", com)
        object.__setattr__(self, "unit_inertia", inertia)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Payload):
            return NotImplemented
        return bool(
            np.array_equal(self.com_offset, other.com_offset)
            and np.array_equal(self.unit_inertia, other.unit_inertia)
        )

    def __hash__(self) -> int:
        return hash((self.com_offset.tobytes(), self.unit_inertia.tobytes()))

    def __repr__(self) -> str:
        return (
            f"Payload(com_offset={self.com_offset.tolist()}, "
            f"unit_inertia={self.unit_inertia.tolist()})"
        )

    @property
    def is_point_mass(self) -> bool:
        """True when the payload has no rotational inertia about its centre of mass."""
        return not np.any(self.unit_inertia)

    @classmethod
    def point(cls, com_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> Payload:
        """A point mass at ``com_offset`` (m)."""
        return cls(com_offset=com_offset)

    @classmethod
    def box(cls, size: Sequence[float], com_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> Payload:
        """A solid box of edge lengths ``size`` (m), axes along the payload frame."""
        a, b, c = _vector3(size, "payload box size (m)")
        if min(a, b, c) < 0:
            raise InputError(f"payload box size must be >= 0 (m), got {size!r}")
        unit = np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
        return cls(com_offset=com_offset, unit_inertia=unit)

    @classmethod
    def from_inertia(
        cls, mass_kg: float, inertia: np.ndarray, com_offset: Sequence[float] = (0.0, 0.0, 0.0)
    ) -> Payload:
        """The shape of a body of mass ``mass_kg`` with rotational inertia ``inertia`` (kg m^2).

        ``inertia`` is about the centre of mass, payload-frame axes; the shape keeps
        ``inertia / mass_kg`` so that ``inertia(mass_kg)`` gives the body back.
        """
        try:
            mass = float(mass_kg)
        except (TypeError, ValueError):
            mass = math.nan
        if not (math.isfinite(mass) and mass > 0):
            raise InputError(f"payload reference mass must be > 0 kg, got {mass_kg!r}")
        try:
            unit = np.asarray(inertia, dtype=float) / mass
        except (TypeError, ValueError):
            raise InputError(
                f"payload inertia must be a 3x3 matrix (kg m^2), got {inertia!r}"
            ) from None
        return cls(com_offset=com_offset, unit_inertia=unit)

    def inertia(self, mass_kg: float) -> pin.Inertia:
        """Spatial inertia of the payload of mass ``mass_kg``, in the payload frame.

        Mass ``mass_kg`` at ``com_offset``, rotational inertia ``mass_kg * unit_inertia``
        about the centre of mass.  Linear in ``mass_kg`` (any sign: the linearisation
        evaluates it away from the physical range too).
        """
        m = float(mass_kg)
        if m == 0.0:
            return pin.Inertia.Zero()
        if m > 0.0:
            return pin.Inertia(m, np.array(self.com_offset), m * np.array(self.unit_inertia))
        unit = pin.Inertia(1.0, np.array(self.com_offset), np.array(self.unit_inertia))
        # pin.Inertia refuses a negative-definite inertia; its dynamic parameters do not
        return pin.Inertia.FromDynamicParameters(m * unit.toDynamicParameters())

    def to_dict(self) -> dict:
        """``{"com_offset_m": [3], "unit_inertia_m2": [[3] x 3]}``, for JSON."""
        return {
            "com_offset_m": [float(x) for x in self.com_offset],
            "unit_inertia_m2": [[float(x) for x in row] for row in self.unit_inertia],
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> Payload:
        """Inverse of :meth:`to_dict`; absent keys take the defaults (a point mass at the origin).

        Raises
        ------
        InputError
            Keys other than ``com_offset_m`` and ``unit_inertia_m2``.
        """
        allowed = {"com_offset_m", "unit_inertia_m2"}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise InputError(
                f"payload: unknown key(s) {', '.join(map(str, unknown))}; allowed: "
                f"{', '.join(sorted(allowed))}"
            )
        return cls(
            com_offset=data.get("com_offset_m", (0.0, 0.0, 0.0)),
            unit_inertia=data.get("unit_inertia_m2", np.zeros((3, 3))),
        )
