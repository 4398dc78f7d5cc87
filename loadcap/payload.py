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

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import InputError, ModelError
from .robot import check_inertia


@dataclass(frozen=True)
class Payload:
    """Shape of the payload (its mass is what loadcap maximises).

    Attributes
    ----------
    com_offset : (3,) array, m
        Centre of mass in the payload frame.
    unit_inertia : (3, 3) array, m^2
        Rotational inertia about the centre of mass per kilogram of payload, payload-frame
        axes (e.g. ``diag(b^2 + c^2, a^2 + c^2, a^2 + b^2) / 12`` for an a x b x c box).
    """

    com_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    unit_inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        com = np.asarray(self.com_offset, dtype=float).reshape(-1)
        if com.size != 3 or not np.all(np.isfinite(com)):
            raise InputError(f"payload com_offset must be 3 finite numbers (m), got {self.com_offset!r}")
        inertia = np.asarray(self.unit_inertia, dtype=float)
        if inertia.shape != (3, 3):
            raise InputError(f"payload unit_inertia must be 3x3 (m^2), got shape {inertia.shape}")
        try:
            check_inertia(1.0, inertia, "payload")
        except ModelError as exc:
            raise InputError(str(exc)) from None
        object.__setattr__(self, "com_offset", com)
        object.__setattr__(self, "unit_inertia", inertia)

    @classmethod
    def point(cls, com_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> Payload:
        """A point mass at ``com_offset`` (m)."""
        return cls(com_offset=np.asarray(com_offset, dtype=float))

    @classmethod
    def box(cls, size: Sequence[float], com_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> Payload:
        """A solid box of edge lengths ``size`` (m), axes along the payload frame."""
        a, b, c = (float(x) for x in size)
        if min(a, b, c) < 0:
            raise InputError(f"payload box size must be >= 0 (m), got {size!r}")
        unit = np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
        return cls(com_offset=np.asarray(com_offset, dtype=float), unit_inertia=unit)

    @classmethod
    def from_inertia(
        cls, mass_kg: float, inertia: np.ndarray, com_offset: Sequence[float] = (0.0, 0.0, 0.0)
    ) -> Payload:
        """The shape of a body of mass ``mass_kg`` with rotational inertia ``inertia`` (kg m^2)."""
        if not mass_kg > 0:
            raise InputError(f"payload reference mass must be > 0 kg, got {mass_kg!r}")
        return cls(com_offset=np.asarray(com_offset, dtype=float), unit_inertia=np.asarray(inertia) / mass_kg)

    def inertia(self, mass_kg: float) -> pin.Inertia:
        """Spatial inertia of the payload of mass ``mass_kg``, in the payload frame."""
        return pin.Inertia(float(mass_kg), self.com_offset, float(mass_kg) * self.unit_inertia)

    def to_dict(self) -> dict:
        return {
            "com_offset_m": [float(x) for x in self.com_offset],
            "unit_inertia_m2": [[float(x) for x in row] for row in self.unit_inertia],
        }

    @classmethod
    def from_dict(cls, data: dict) -> Payload:
        return cls(
            com_offset=np.asarray(data.get("com_offset_m", (0, 0, 0)), dtype=float),
            unit_inertia=np.asarray(data.get("unit_inertia_m2", np.zeros((3, 3))), dtype=float),
        )
