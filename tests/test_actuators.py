"""Actuator models against hand-computed cases, and the rows against their definition."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF_DIR

from loadcap.actuators import (
    ActuatorModel,
    BoxActuators,
    LinearTorqueSpeed,
    actuators_from_dict,
)
from loadcap.errors import InputError, LimitError
from loadcap.robot import load_robot

# the seed task's motors (shared/seed/README.md), also the seed URDF's effort / velocity
K1 = np.array([500.0, 1000.0, 400.0])  # N m
W0 = np.array([3.0, 3.0, 4.0])  # rad/s


def feasible(model: ActuatorModel, tau, qdot) -> np.ndarray:
    """All rows hold, per joint."""
    c_tau, c_v, rhs = model.inequalities()
    return np.all(
        c_tau * tau[..., None, :] + c_v * qdot[..., None, :] <= rhs * (1 + 1e-12), axis=-2
    )


# --------------------------------------------------------------------------------------
# linear torque-speed curve
# --------------------------------------------------------------------------------------


def test_linear_slope_by_hand():
    motors = LinearTorqueSpeed(K1, W0)
    np.testing.assert_allclose(motors.torque_speed_slope, [500 / 3, 1000 / 3, 100], rtol=1e-15)
    assert motors.n == 3 and motors.kind == "linear"


def test_linear_half_speed_allows_half_the_stall_torque():
    motors = LinearTorqueSpeed(K1, W0)
    for sign in (1.0, -1.0):
        lower, upper = motors.torque_bounds(sign * W0 / 2)
        np.testing.assert_allclose(upper, K1 / 2, rtol=1e-15)
        np.testing.assert_allclose(lower, -K1 / 2, rtol=1e-15)
    lower, upper = motors.torque_bounds(np.zeros(3))
    np.testing.assert_array_equal(upper, K1)
    np.testing.assert_array_equal(lower, -K1)


def test_linear_usage_is_one_on_the_line():
    motors = LinearTorqueSpeed(K1, W0)
    rng = np.random.default_rng(7)
    s = rng.uniform(0, 1, (50, 3))  # fraction of the no-load speed
    signs = rng.choice([-1.0, 1.0], (2, 50, 3))
    qdot = signs[0] * s * W0
    tau = signs[1] * K1 * (1 - s)  # on the line |tau| = K1 - K2 |qdot|
    np.testing.assert_allclose(motors.usage(tau, qdot), 1.0, rtol=1e-12)
    np.testing.assert_allclose(motors.usage(tau / 2, qdot / 2), 0.5, rtol=1e-12)
    # by hand: joint 1 at 1 rad/s and 200 N m uses (200 + 500/3 * 1) / 500
    u = motors.usage(np.array([200.0, 0, 0]), np.array([1.0, 0, 0]))
    assert u[0] == pytest.approx((200 + 500 / 3) / 500, rel=1e-15)
    assert u[1] == u[2] == 0.0


def test_linear_implied_speed_limit():
    motors = LinearTorqueSpeed(K1, W0)
    np.testing.assert_array_equal(motors.speed_limits, W0)
    lower, upper = motors.torque_bounds(W0)
    np.testing.assert_allclose(upper, 0.0, atol=1e-12)
    lower, upper = motors.torque_bounds(-1.01 * W0)
    assert np.all(lower > upper)  # no torque at all beyond the no-load speed
    assert np.all(motors.usage(np.zeros(3), 1.01 * W0) > 1.0)
    assert not feasible(motors, np.zeros(3), 1.01 * W0).any()
    assert feasible(motors, np.zeros(3), 0.99 * W0).all()
    # the generic row-based speed limit agrees with the closed form
    np.testing.assert_allclose(ActuatorModel.speed_limits.fget(motors), W0, rtol=1e-15)


def test_linear_rows_are_the_diamond():
    motors = LinearTorqueSpeed(K1, W0)
    c_tau, c_v, rhs = motors.inequalities()
    assert c_tau.shape == c_v.shape == rhs.shape == (4, 3)
    assert np.all(rhs > 0)
    assert len(motors.row_names()) == 4
    rng = np.random.default_rng(3)
    tau = rng.uniform(-1.2, 1.2, (2000, 3)) * K1
    qdot = rng.uniform(-1.2, 1.2, (2000, 3)) * W0
    by_hand = np.abs(tau) <= K1 - K1 / W0 * np.abs(qdot)
    np.testing.assert_array_equal(feasible(motors, tau, qdot), by_hand)
    np.testing.assert_array_equal(motors.usage(tau, qdot) <= 1.0, by_hand)


def test_linear_peak_torque():
    peak = np.array([300.0, 1200.0, 100.0])
    motors = LinearTorqueSpeed(K1, W0, peak)
    assert len(motors.row_names()) == motors.inequalities()[0].shape[0] == 6
    _, upper = motors.torque_bounds(np.zeros(3))
    np.testing.assert_array_equal(upper, [300, 1000, 100])
    _, upper = motors.torque_bounds(W0 / 2)  # 250, 500, 200 from the curve
    np.testing.assert_array_equal(upper, [250, 500, 100])
    assert motors.usage(np.array([300.0, 0, 0]), np.zeros(3))[0] == pytest.approx(1.0)
    rng = np.random.default_rng(4)
    tau = rng.uniform(-1.2, 1.2, (2000, 3)) * K1
    qdot = rng.uniform(-1.2, 1.2, (2000, 3)) * W0
    by_hand = (np.abs(tau) <= K1 - K1 / W0 * np.abs(qdot)) & (np.abs(tau) <= peak)
    np.testing.assert_array_equal(feasible(motors, tau, qdot), by_hand)


# --------------------------------------------------------------------------------------
# box
# --------------------------------------------------------------------------------------


def test_box_by_hand():
    box = BoxActuators([10.0, 20.0], [1.0, 2.0])
    assert box.kind == "box" and box.n == 2
    u = box.usage(np.array([5.0, -20.0]), np.array([0.9, 1.0]))
    np.testing.assert_allclose(u, [0.9, 1.0], rtol=1e-15)  # max(|tau|/effort, |qdot|/vel)
    lower, upper = box.torque_bounds(np.array([0.5, -2.0]))
    np.testing.assert_array_equal(lower, [-10, -20])
    np.testing.assert_array_equal(upper, [10, 20])
    lower, upper = box.torque_bounds(np.array([1.5, 0.0]))
    assert lower[0] > upper[0] and (lower[1], upper[1]) == (-20, 20)
    np.testing.assert_array_equal(box.speed_limits, [1, 2])
    np.testing.assert_array_equal(ActuatorModel.speed_limits.fget(box), [1, 2])


def test_box_rows_are_the_box():
    box = BoxActuators([10.0, 20.0], [1.0, 2.0])
    rng = np.random.default_rng(5)
    tau = rng.uniform(-25, 25, (1000, 2))
    qdot = rng.uniform(-2.5, 2.5, (1000, 2))
    by_hand = (np.abs(tau) <= [10, 20]) & (np.abs(qdot) <= [1, 2])
    np.testing.assert_array_equal(feasible(box, tau, qdot), by_hand)
    assert box.row_names() == ["torque upper", "torque lower", "speed upper", "speed lower"]


def test_torque_bounds_over_many_nodes():
    motors = LinearTorqueSpeed(K1, W0)
    qdot = np.tile(W0 / 2, (5, 1))
    lower, upper = motors.torque_bounds(qdot)
    assert lower.shape == upper.shape == (5, 3)
    box = BoxActuators(K1, W0)
    lower, upper = box.torque_bounds(qdot)
    assert lower.shape == upper.shape == (5, 3)


# --------------------------------------------------------------------------------------
# from the robot, from a dict
# --------------------------------------------------------------------------------------


def test_from_robot_takes_the_urdf_limits(seed_robot):
    box = BoxActuators.from_robot(seed_robot)
    np.testing.assert_array_equal(box.effort, K1)
    np.testing.assert_array_equal(box.velocity, W0)
    motors = LinearTorqueSpeed.from_robot(seed_robot, peak_torque=[600, 600, 600])
    np.testing.assert_array_equal(motors.stall_torque, K1)
    np.testing.assert_array_equal(motors.no_load_speed, W0)
    np.testing.assert_array_equal(motors.peak_torque, [600, 600, 600])


@pytest.mark.parametrize(
    "model",
    [
        BoxActuators([10.0, 20.0], [1.0, 2.0]),
        LinearTorqueSpeed(K1, W0),
        LinearTorqueSpeed(K1, W0, [300.0, 1200.0, 100.0]),
    ],
)
def test_to_dict_round_trip(model):
    again = actuators_from_dict(model.to_dict())
    assert type(again) is type(model)
    assert again.to_dict() == model.to_dict()
    for a, b in zip(again.inequalities(), model.inequalities(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_dict_defaults_from_the_robot(seed_robot):
    box = actuators_from_dict({"model": "box"}, seed_robot)
    np.testing.assert_array_equal(box.effort, K1)
    box = actuators_from_dict({"velocity": [1, 1, 1]}, seed_robot)  # model defaults to box
    np.testing.assert_array_equal(box.effort, K1)
    np.testing.assert_array_equal(box.velocity, [1, 1, 1])
    motors = actuators_from_dict({"model": "linear", "stall_torque": [1, 2, 3]}, seed_robot)
    np.testing.assert_array_equal(motors.stall_torque, [1, 2, 3])
    np.testing.assert_array_equal(motors.no_load_speed, W0)


def test_dict_without_robot_needs_the_numbers():
    with pytest.raises(InputError, match="effort"):
        actuators_from_dict({"model": "box", "velocity": [1.0]})
    with pytest.raises(InputError, match="no_load_speed"):
        actuators_from_dict({"model": "linear", "stall_torque": [1.0]})


@pytest.mark.parametrize(
    "data, words",
    [
        ({"model": "linear", "stall": [1, 2, 3]}, ["'linear'", "stall", "stall_torque"]),
        ({"model": "box", "stall_torque": [1, 2, 3]}, ["stall_torque", "effort"]),
        ({"model": "quadratic"}, ["'quadratic'", "box", "linear"]),
        ({"model": "box", "effort": [1, 2]}, ["effort", "2", "3"]),
        ({"model": "linear", "peak_torque": [1, 2, 3, 4]}, ["peak_torque", "4"]),
        ({"model": "box", "effort": [1, -2, 3]}, ["effort", "-2"]),
        ({"model": "box", "effort": [1, 0, 3]}, ["effort", "joint 2"]),
        ({"model": "linear", "no_load_speed": [1, np.inf, 3]}, ["no_load_speed", "inf"]),
    ],
)
def test_bad_dicts(seed_robot, data, words):
    with pytest.raises(InputError) as info:
        actuators_from_dict(data, seed_robot)
    for word in words:
        assert word in str(info.value)


def test_not_a_mapping():
    with pytest.raises(InputError, match="mapping"):
        actuators_from_dict([("model", "box")])


def test_bad_constructor_values():
    with pytest.raises(InputError, match="box velocity"):
        BoxActuators([1.0, 2.0], [1.0])
    with pytest.raises(InputError, match="box effort"):
        BoxActuators([], [])
    with pytest.raises(InputError, match="stall_torque"):
        LinearTorqueSpeed(["x"], [1.0])


def test_bad_urdf_limits_are_refused_by_name():
    robot = load_robot(str(URDF_DIR / "bad_limits.urdf"), "l4")
    with pytest.raises(LimitError) as info:
        BoxActuators.from_robot(robot)
    message = str(info.value)
    for joint in ("'j1'", "'j2'", "'j3'", "'j4'"):
        assert joint in message
    assert "effort_limits=" in message
    with pytest.raises(LimitError, match="'j1'"):
        LinearTorqueSpeed.from_robot(robot)
    with pytest.raises(LimitError, match="'j2'.*velocity"):
        actuators_from_dict({"model": "box", "effort": [1, 1, 1, 1]}, robot)
    # the numbers given explicitly need nothing from the URDF
    box = actuators_from_dict({"effort": [1, 1, 1, 1], "velocity": [2, 2, 2, 2]}, robot)
    assert box.n == 4
    fixed = load_robot(
        str(URDF_DIR / "bad_limits.urdf"),
        "l4",
        effort_limits=[5, 6, 7, 8],
        velocity_limits=[1, 1, 1, 1],
    )
    np.testing.assert_array_equal(BoxActuators.from_robot(fixed).effort, [5, 6, 7, 8])
