"""Limit families, point rows and friction: the use formula, the friction transform, closed
forms of a 1-DOF arm with Coulomb and viscous friction, task files and bad input.

References: the bang-bang closed form of the horizontal 1-DOF arm (tests/test_solver.py)
with the torque limit lowered by the Coulomb friction (the sound side, see
loadcap/limits/friction.py); the bang-bang of a damped double integrator, ``J a + b v = +-T``,
solved in closed form per phase (exponentials) and for the inertia by Brent's method.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT, URDF_DIR
from scipy.optimize import brentq

import loadcap
from loadcap.actuators import BoxActuators, LinearTorqueSpeed, actuators_from_dict
from loadcap.cli import main
from loadcap.errors import InputError
from loadcap.limits import Friction, row_coefficients, row_use
from loadcap.limits.drive_train import DriveTrain

TAU_MAX = 10.0  # N m, tests/urdf/horizontal1dof.urdf
J_ARM = 0.26  # kg m^2
SEED_TASK = ROOT / "robots" / "yang3dof.toml"


def one_dof(actuators, distance=1.0, duration=1.0) -> loadcap.Task:
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    return loadcap.make_task(robot, [0.0], [distance], duration, actuators=actuators)


def test_row_use_is_the_formula():
    rng = np.random.default_rng(0)
    c_tau, c_v = rng.normal(size=(2, 4, 3))
    rhs = rng.uniform(1, 2, (4, 3))
    tau, v, w = rng.normal(size=(3, 5, 3))
    use = row_use(c_tau, c_v, rhs, tau, v)
    for k in range(5):
        for r in range(4):
            np.testing.assert_allclose(use[k, r], (c_tau[r] * tau[k] + c_v[r] * v[k]) / rhs[r])
    g, s = row_coefficients(c_tau, c_v, rhs, tau, w, v)
    np.testing.assert_allclose(g + 2.5 * s, row_use(c_tau, c_v, rhs, tau + 2.5 * w, v))


def test_friction_rows_are_the_drive_torque_rows():
    base = LinearTorqueSpeed([500.0, 400.0], [3.0, 4.0])
    drive = DriveTrain(base, viscous_friction=[20.0, 5.0], coulomb_friction=[30.0, 0.0])
    rng = np.random.default_rng(1)
    tau = rng.uniform(-400, 400, (200, 2))
    v = rng.uniform(-3, 3, (200, 2))
    # the rows on tau equal the base rows on tau + b v, with the Coulomb term on the worse
    # side of every row
    c_tau, c_v, rhs = base.inequalities()
    b, c = np.array([20.0, 5.0]), np.array([30.0, 0.0])
    worst = row_use(c_tau, c_v, rhs, tau + b * v, v) + np.abs(c_tau) * c / rhs
    rhs_drive = drive.inequalities()[2]
    np.testing.assert_allclose(rhs_drive, rhs - np.abs(c_tau) * c)
    # use on tau, times its rhs, plus the friction margin == the base use of tau_m, times rhs
    np.testing.assert_allclose(
        row_use(*drive.inequalities(), tau, v) * rhs_drive + np.abs(c_tau) * c,
        worst * rhs,
        rtol=1e-12,
        atol=1e-9,
    )
    # the use with the sign of the rate is never above the conservative rows' use where they
    # meet the limit: both say the same thing about feasibility when friction opposes
    exact = drive.exact_usage(tau, v)
    conservative_ok = drive.usage(tau, v) <= 1
    assert np.all(exact[conservative_ok] <= 1 + 1e-12)


def test_conservative_rows_contain_every_sign():
    drive = DriveTrain(BoxActuators([10.0], [5.0]), coulomb_friction=[2.0])
    # the rows allow |tau| <= 8 whatever the rate; the drive then supplies at most 10
    for v in (-1.0, 0.0, 1.0):
        lo, hi = drive.torque_bounds(np.array([v]))
        assert hi[0] == pytest.approx(8.0) and lo[0] == pytest.approx(-8.0)
        for sign in (-1, 1):
            assert abs(hi[0] + 2.0 * sign) <= 10.0 + 1e-12
    # braking (friction helps): the exact use is below the rows' use
    assert drive.exact_usage(np.array([-8.0]), np.array([1.0]))[0] == pytest.approx(0.6)
    assert drive.usage(np.array([-8.0]), np.array([1.0]))[0] == pytest.approx(1.0)


def test_coulomb_bang_bang_closed_form():
    # the sound rows make the usable torque T - c both ways: J = (T - c) T_f^2 / (4 D)
    c = 2.0
    expected = (TAU_MAX - c) / 4 - J_ARM
    result = loadcap.solve(one_dof(DriveTrain(BoxActuators([10.0], [100.0]), coulomb_friction=[c])))
    assert result.status == "converged", result.message
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    assert result.payload_kg <= expected * (1 + 1e-6)
    # with the sign of the speed the drive never exceeds its limit; braking it has 2c to spare
    tau_m = result.tau_check[:, 0] + c * np.sign(result.v[:, 0])
    assert np.max(np.abs(tau_m)) <= TAU_MAX * (1 + 1e-6)
    # the exact optimum (friction helps braking) is larger: J = (T^2 - c^2) T_f^2 / (4 T D)
    assert result.payload_kg < (TAU_MAX**2 - c**2) / (4 * TAU_MAX) - J_ARM


def damped_bang_bang_payload(b: float, distance=1.0, duration=1.0) -> float:
    """Largest payload of ``J a + b v = +-T`` rest to rest (one switch), at L = 1 m."""

    def end_state(J, t1):
        tau_c = J / b
        vmax = TAU_MAX / b
        v1 = vmax * (1 - math.exp(-t1 / tau_c))
        x1 = vmax * (t1 - tau_c * (1 - math.exp(-t1 / tau_c)))
        t2 = duration - t1
        v2 = -vmax + (v1 + vmax) * math.exp(-t2 / tau_c)
        x2 = x1 - vmax * t2 + (v1 + vmax) * tau_c * (1 - math.exp(-t2 / tau_c))
        return x2, v2

    def distance_of(J):
        t1 = brentq(lambda t: end_state(J, t)[1], 1e-9, duration - 1e-9, xtol=1e-15)
        return end_state(J, t1)[0]

    J = brentq(lambda J: distance_of(J) - distance, 0.05, 10.0, xtol=1e-14)
    return J - J_ARM


def test_viscous_bang_bang_closed_form():
    b = 2.0
    expected = damped_bang_bang_payload(b)
    assert expected < TAU_MAX / 4 - J_ARM  # the friction costs payload
    act = DriveTrain(BoxActuators([10.0], [100.0]), viscous_friction=[b])
    result = loadcap.solve(one_dof(act), nodes=200)
    assert result.status == "converged", result.message
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    drive = result.tau_check[:, 0] + b * result.v[:, 0]
    assert np.mean(np.abs(drive) > TAU_MAX * 0.999) > 0.9  # bang-bang on the drive torque


def test_families_off_change_nothing():
    task = loadcap.load_task(SEED_TASK)
    plain = task.actuators
    wrapped = DriveTrain(plain)
    for a, b in zip(plain.inequalities(), wrapped.inequalities(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert wrapped.to_dict() == plain.to_dict()
    # a table without drive-train keys builds the plain model
    assert type(actuators_from_dict(plain.to_dict(), task.robot)) is LinearTorqueSpeed


def test_task_file_round_trip(tmp_path):
    text = SEED_TASK.read_text().replace(
        "no_load_speed = [3.0, 3.0, 4.0]         # rad/s",
        "no_load_speed = [3.0, 3.0, 4.0]\nviscous_friction = [10.0, 10.0, 5.0]\n"
        "coulomb_friction = [20.0, 20.0, 10.0]\ngear_ratio = [100, 100, 80]\n"
        "rotor_inertia = [1e-4, 1e-4, 5e-5]",
    )
    text = text.replace('urdf = "yang3dof.urdf"', f'urdf = "{ROOT / "robots" / "yang3dof.urdf"}"')
    path = tmp_path / "drive.toml"
    path.write_text(text)
    task = loadcap.load_task(path)
    assert isinstance(task.actuators, DriveTrain)
    np.testing.assert_allclose(task.actuators.armature, [1.0, 1.0, 0.32])
    np.testing.assert_allclose(task.robot.model.armature, [1.0, 1.0, 0.32])
    again = loadcap.task_from_dict(task.to_dict())
    assert again.actuators.to_dict() == task.actuators.to_dict()
    # the robot the task was given keeps its own model
    assert not np.any(loadcap.load_task(SEED_TASK).robot.model.armature)


def test_friction_from_urdf(tmp_path):
    urdf = (
        (URDF_DIR / "horizontal1dof.urdf")
        .read_text()
        .replace(
            '<axis xyz="0 0 1"/>',
            '<axis xyz="0 0 1"/>\n    <dynamics damping="0.5" friction="1.5"/>',
        )
    )
    path = tmp_path / "damped.urdf"
    path.write_text(urdf)
    robot = loadcap.load_robot(path, "tool")
    act = actuators_from_dict(
        {"model": "box", "viscous_friction": "urdf", "coulomb_friction": "urdf"}, robot
    )
    np.testing.assert_allclose(act.viscous, [0.5])
    np.testing.assert_allclose(act.coulomb, [1.5])


@pytest.mark.parametrize(
    "table,words",
    [
        ({"viscous_friction": [-1.0, 0, 0]}, ["viscous_friction", "joint1", "-1.0"]),
        ({"coulomb_friction": [0, -2.0, 0]}, ["coulomb_friction", "joint2", "-2.0"]),
        ({"armature": [0, 0, -0.1]}, ["armature", "joint3", "-0.1"]),
        ({"coulomb_friction": [0, 1200.0, 0]}, ["coulomb_friction", "joint2", "1200"]),
        ({"max_torque_rate": [0, 1, 1]}, ["max_torque_rate", "joint1", "positive"]),
        ({"max_power": [1, -5, 1]}, ["max_power", "joint2", "-5"]),
        ({"rms_torque": [100, 100, -1]}, ["rms_torque", "joint3", "-1"]),
        ({"rms_torque": [600, 100, 100]}, ["rms_torque", "joint1", "600", "peak"]),
        ({"rms_torque": [100, 100, 100], "rms_dwell_s": -1}, ["rms_dwell_s", "-1"]),
        ({"gear_ratio": [10, 10, 10]}, ["gear_ratio", "rotor_inertia"]),
    ],
)
def test_bad_drive_train_values(table, words):
    robot = loadcap.load_task(SEED_TASK).robot
    data = {"model": "linear", "stall_torque": [500, 1000, 400], "no_load_speed": [3, 3, 4]}
    with pytest.raises(InputError) as info:
        actuators_from_dict({**data, **table}, robot)
    for word in words:
        assert word in str(info.value)


def test_bad_friction_exits_2(tmp_path, capsys):
    text = SEED_TASK.read_text().replace(
        "no_load_speed = [3.0, 3.0, 4.0]         # rad/s",
        "no_load_speed = [3.0, 3.0, 4.0]\ncoulomb_friction = [0.0, -3.0, 0.0]",
    )
    text = text.replace('urdf = "yang3dof.urdf"', f'urdf = "{ROOT / "robots" / "yang3dof.urdf"}"')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "joint2" in err[0] and "-3.0" in err[0]


def test_friction_class_checks_its_values():
    with pytest.raises(InputError, match="viscous_friction"):
        Friction([np.nan], [0.0])
