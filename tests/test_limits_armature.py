"""Armature (reflected rotor inertia, ``gear_ratio^2 rotor_inertia``) in every dynamics model.

References: the Rodrigues-Lagrange model (independent code) with ``diag(armature)`` added to
its mass matrix, against Pinocchio with ``model.armature``; central finite differences of
the torques for the first derivatives; the second-order blocks and the payload gradient
without armature (armature is linear in the acceleration and constant in the state); the
1-DOF bang-bang closed form ``J_total = T T_f^2 / (4 D)`` with the armature in ``J_total``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, URDF_DIR

import loadcap
from loadcap.actuators import BoxActuators
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.dynamics.second_order import lagrangian_hessian, payload_gradient
from loadcap.limits.drive_train import DriveTrain
from loadcap.solve import hand_model

SEED_TASK = ROOT / "robots" / "yang3dof.toml"
ARMATURE = np.array([2.0, 1.5, 0.4])  # kg m^2: N = 100, I_rotor = 2e-4 .. 4e-5


@pytest.fixture(scope="module")
def seed_with_armature():
    task = loadcap.load_task(SEED_TASK)
    act = DriveTrain(task.actuators, armature=ARMATURE, joint_names=task.robot.joint_names)
    plain = task
    armed = loadcap.Task(
        robot=task.robot,
        actuators=act,
        start=task.start,
        goal=task.goal,
        duration=task.duration,
        payload=task.payload,
        settings=task.settings,
    )
    return plain, armed


def states(n, count=6, seed=3):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1.5, 1.5, (3, n)) for _ in range(count)]


def test_pinocchio_adds_armature_times_acceleration(seed_with_armature):
    plain, armed = seed_with_armature
    assert not np.any(plain.robot.model.armature)  # the task given is untouched
    np.testing.assert_array_equal(armed.robot.model.armature, ARMATURE)
    bare = PinocchioDynamics(plain.robot, plain.payload)
    dyn = PinocchioDynamics(armed.robot, armed.payload)
    for q, v, a in states(3):
        for m in (0.0, 40.0):
            np.testing.assert_allclose(
                dyn.inverse_dynamics(q, v, a, m),
                bare.inverse_dynamics(q, v, a, m) + ARMATURE * a,
                rtol=1e-12,
                atol=1e-9,
            )
            np.testing.assert_allclose(
                dyn.mass_matrix(q, m), bare.mass_matrix(q, m) + np.diag(ARMATURE), atol=1e-9
            )
            tau = dyn.inverse_dynamics(q, v, a, m)
            np.testing.assert_allclose(dyn.forward_dynamics(q, v, tau, m), a, atol=1e-9)
        tau_r, w = dyn.split(q[None], v[None], a[None])
        tau_r0, w0 = bare.split(q[None], v[None], a[None])
        np.testing.assert_allclose(w, w0, atol=1e-12)  # the payload term is unchanged
        np.testing.assert_allclose(tau_r, tau_r0 + ARMATURE * a, atol=1e-9)


def test_rodrigues_lagrange_agrees_with_pinocchio(seed_with_armature):
    _, armed = seed_with_armature
    dyn = PinocchioDynamics(armed.robot, armed.payload)
    hand = hand_model(armed).with_armature(ARMATURE)
    for q, v, a in states(3, seed=5):
        for m in (0.0, 25.0):
            tau = dyn.inverse_dynamics(q, v, a, m)
            scale = max(1.0, float(np.max(np.abs(tau))))
            np.testing.assert_allclose(
                hand.inverse_dynamics(q, v, a, m), tau, rtol=1e-9, atol=1e-9 * scale
            )
            np.testing.assert_allclose(hand.mass_matrix(q, m), dyn.mass_matrix(q, m), atol=1e-9)
            np.testing.assert_allclose(hand.forward_dynamics(q, v, tau, m), a, rtol=1e-9, atol=1e-9)


def test_derivatives_against_finite_differences(seed_with_armature):
    _, armed = seed_with_armature
    dyn = PinocchioDynamics(armed.robot, armed.payload)
    step = 1e-6
    for q, v, a in states(3, count=3, seed=7):
        lin = dyn.linearise(q, v, a, 30.0)
        for name, x, D in (("a", a, lin.dtau_da[0]), ("v", v, lin.dtau_dv[0])):
            fd = np.empty((3, 3))
            for j in range(3):
                e = np.zeros(3)
                e[j] = step
                args = {"q": q, "v": v, "a": a}
                plus = dict(args, **{name: x + e})
                minus = dict(args, **{name: x - e})
                fd[:, j] = (
                    dyn.inverse_dynamics(**plus, payload_kg=30.0)
                    - dyn.inverse_dynamics(**minus, payload_kg=30.0)
                ) / (2 * step)
            np.testing.assert_allclose(D, fd, rtol=1e-6, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(
            np.diag(lin.dtau_da[0]) - np.diag(dyn.mass_matrix(q, 30.0)), 0, atol=1e-9
        )


def test_second_order_blocks_do_not_see_the_armature(seed_with_armature):
    plain, armed = seed_with_armature
    bare = PinocchioDynamics(plain.robot, plain.payload)
    dyn = PinocchioDynamics(armed.robot, armed.payload)
    rng = np.random.default_rng(11)
    q, v, a, lam = rng.uniform(-1, 1, (4, 4, 3))
    H0 = lagrangian_hessian(bare, q, v, a, lam, 20.0)
    H1 = lagrangian_hessian(dyn, q, v, a, lam, 20.0)
    np.testing.assert_allclose(H1, H0, rtol=1e-7, atol=1e-7 * np.max(np.abs(H0)))
    np.testing.assert_allclose(
        payload_gradient(dyn, q, v, a, lam), payload_gradient(bare, q, v, a, lam), atol=1e-10
    )


def test_fallback_adds_armature_itself(seed_with_armature):
    # a Pinocchio whose RNEA ignored model.armature: the class adds it, same numbers
    plain, armed = seed_with_armature
    dyn = PinocchioDynamics(armed.robot, armed.payload)
    fallback = PinocchioDynamics(plain.robot, plain.payload)
    fallback.armature = ARMATURE.copy()
    fallback._rnea_armature = fallback._aba_armature = False
    for q, v, a in states(3, count=2, seed=13):
        np.testing.assert_allclose(
            fallback.inverse_dynamics(q, v, a, 10.0), dyn.inverse_dynamics(q, v, a, 10.0)
        )
        lf, ld = fallback.linearise(q, v, a, 10.0), dyn.linearise(q, v, a, 10.0)
        np.testing.assert_allclose(lf.dtau_da, ld.dtau_da, atol=1e-9)
        tau = dyn.inverse_dynamics(q, v, a, 10.0)
        np.testing.assert_allclose(fallback.forward_dynamics(q, v, tau, 10.0), a, atol=1e-9)


def test_one_dof_bang_bang_with_armature():
    # J_total = T T_f^2 / (4 D) = 2.5 kg m^2, of which 0.26 the arm and 0.5 the rotor
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    act = DriveTrain(BoxActuators([10.0], [100.0]), armature=[0.5])
    task = loadcap.make_task(robot, [0.0], [1.0], 1.0, actuators=act)
    result = loadcap.solve(task, nodes=200)
    assert result.status == "converged", result.message
    expected = 10.0 / 4 - 0.26 - 0.5
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    assert result.payload_kg <= expected * (1 + 1e-6)
    # the verification's independent model carries the armature too
    assert result.verification["model_discrepancy"] < 1e-9
