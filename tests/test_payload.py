"""Payload: the shape of the body whose mass loadcap maximises."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from loadcap.errors import InputError
from loadcap.payload import Payload


def test_default_is_a_point_mass_at_the_origin():
    p = Payload()
    assert p.is_point_mass
    body = p.inertia(4.0)
    assert body.mass == 4.0
    np.testing.assert_array_equal(body.lever, np.zeros(3))
    np.testing.assert_array_equal(body.inertia, np.zeros((3, 3)))


def test_box_is_pinocchios_box():
    size, com = (0.1, 0.2, 0.3), (0.05, -0.02, 0.1)
    body = Payload.box(size, com).inertia(2.5)
    reference = pin.Inertia.FromBox(2.5, *size)
    np.testing.assert_allclose(body.inertia, reference.inertia, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(body.lever, com)
    assert body.mass == 2.5


def test_box_by_hand():
    # 12 kg cube of 1 m: I = m a^2 / 6 = 2 kg m^2 about every axis
    np.testing.assert_allclose(Payload.box((1, 1, 1)).inertia(12.0).inertia, 2 * np.eye(3))


def test_from_inertia_gives_the_body_back():
    R = pin.utils.rpyToMatrix(0.3, -0.5, 1.1)
    inertia = R @ np.diag([0.02, 0.03, 0.04]) @ R.T
    p = Payload.from_inertia(3.0, inertia, (0.0, 0.1, 0.0))
    body = p.inertia(3.0)
    np.testing.assert_allclose(body.inertia, inertia, rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(p.unit_inertia, inertia / 3.0, rtol=1e-15)


def test_inertia_is_linear_in_the_mass():
    p = Payload.box((0.1, 0.2, 0.3), (0.05, -0.02, 0.1))
    phi1 = p.inertia(1.0).toDynamicParameters()
    for m in (-2.0, 0.0, 0.5, 40.0):  # negative too: linearisations evaluate there
        np.testing.assert_allclose(p.inertia(m).toDynamicParameters(), m * phi1, atol=1e-15)


def test_round_trip_and_equality():
    p = Payload.box((0.1, 0.2, 0.3), (0.05, -0.02, 0.1))
    q = Payload.from_dict(p.to_dict())
    assert q == p and hash(q) == hash(p)
    assert Payload() != p
    assert Payload.from_dict({}) == Payload()
    assert {p: 1}[q] == 1


def test_arrays_are_read_only_copies():
    com = np.array([0.1, 0.0, 0.0])
    p = Payload.point(com)
    com[0] = 5.0
    assert p.com_offset[0] == 0.1
    with pytest.raises(ValueError):
        p.com_offset[0] = 1.0
    with pytest.raises(ValueError):
        p.unit_inertia[0, 0] = 1.0


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"com_offset": (0.1, 0.2)}, ["com_offset", "3"]),
        ({"com_offset": (0.1, 0.2, 0.3, 0.4)}, ["com_offset"]),
        ({"com_offset": (0.1, float("nan"), 0.3)}, ["com_offset", "finite"]),
        ({"com_offset": "abc"}, ["com_offset"]),
        ({"unit_inertia": -np.eye(3)}, ["unit_inertia", "positive semidefinite"]),
        ({"unit_inertia": np.diag([0.01, 0.01, 0.05])}, ["unit_inertia", "triangle"]),
        ({"unit_inertia": np.array([[1, 0.2, 0], [0, 1, 0], [0, 0, 1]])}, ["symmetric"]),
        ({"unit_inertia": np.eye(2)}, ["3x3"]),
        ({"unit_inertia": [["a", 0, 0], [0, 1, 0], [0, 0, 1]]}, ["unit_inertia"]),
    ],
)
def test_bad_payload(kwargs, words):
    with pytest.raises(InputError) as info:
        Payload(**kwargs)
    for word in words:
        assert word in str(info.value)
    assert "kg m^2" not in str(info.value)  # the unit inertia is per kilogram: m^2


def test_bad_constructors():
    with pytest.raises(InputError, match="size"):
        Payload.box((0.1, -0.2, 0.3))
    with pytest.raises(InputError, match="size"):
        Payload.box((0.1, 0.2))
    with pytest.raises(InputError, match="reference mass"):
        Payload.from_inertia(0.0, np.eye(3))
    with pytest.raises(InputError, match="reference mass"):
        Payload.from_inertia(float("nan"), np.eye(3))
    with pytest.raises(InputError, match="mass_kg"):
        Payload.from_dict({"mass_kg": 3.0})
