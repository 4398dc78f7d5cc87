"""Cross-check: the hand-derived Rodrigues-Lagrange model against Pinocchio.

One abstract test case (:class:`CrossCheck`, in the manner of Crocoddyl's
``unittest/bindings/test_actions.py``) compares the two models on seeded random states,
with and without a payload: mass matrix, its derivative, Coriolis/centrifugal and gravity
torques, inverse and forward dynamics.  One subclass per robot.  Pinocchio is built here,
independently of loadcap: ``buildModelFromUrdf``, ``buildReducedModel`` for locked joints,
and the payload added to the inertia of the payload frame's parent joint.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest
from example_robot_data.robots_loader import getModelPath
from hypothesis import given, settings
from hypothesis import strategies as st

from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel

try:
    from random_chain import random_chain_from_seed, random_chain_urdf
except ImportError:  # tests/ imported as a package
    from tests.random_chain import random_chain_from_seed, random_chain_urdf

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
RTOL = 1e-9


def erd_urdf_path(name: str) -> str:
    """Path of an example-robot-data URDF (installed, not downloaded)."""
    loader = erd.robots_loader.ROBOTS[name]
    relative = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    return os.path.join(getModelPath(relative), relative)


def assert_close(x: np.ndarray, ref: np.ndarray, what: str) -> None:
    """``x == ref`` to RTOL, relative to ``max(1, |ref|_inf)``."""
    scale = max(1.0, float(np.max(np.abs(ref), initial=0.0)))
    np.testing.assert_allclose(x, ref, rtol=RTOL, atol=RTOL * scale, err_msg=what)


def box_unit_inertia(rng: np.random.Generator) -> np.ndarray:
    """Inertia per kilogram (m^2) of a random box, turned at random."""
    a, b, c = rng.uniform(0.02, 0.3, 3)
    principal = np.array([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
    rotation, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return rotation @ np.diag(principal) @ rotation.T


@dataclass
class Robot:
    """One robot as both models see it, with a factory for Pinocchio payload models."""

    urdf_path: str
    payload_frame: str
    locked_joints: dict[str, float]
    payload_com: np.ndarray
    payload_unit_inertia: np.ndarray

    def __post_init__(self) -> None:
        self.model = RodriguesLagrangeModel.from_urdf(
            self.urdf_path,
            payload_frame=self.payload_frame,
            payload_com=self.payload_com,
            payload_unit_inertia=self.payload_unit_inertia,
            locked_joints=self.locked_joints,
        )
        full = pin.buildModelFromUrdf(self.urdf_path)
        if self.locked_joints:
            q_ref = pin.neutral(full)
            for name, value in self.locked_joints.items():
                joint = full.joints[full.getJointId(name)]
                if joint.nq == 2:
                    q_ref[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
                else:
                    q_ref[joint.idx_q] = value
            ids = [full.getJointId(name) for name in self.locked_joints]
            full = pin.buildReducedModel(full, ids, q_ref)
        self._robot_model = full
        self._pinocchio: dict[float, tuple[pin.Model, pin.Data]] = {}

    def pinocchio(self, payload_kg: float) -> tuple[pin.Model, pin.Data]:
        """Pinocchio model and data with the payload added to its parent joint's body."""
        if payload_kg not in self._pinocchio:
            model = pin.Model(self._robot_model)
            frame = model.frames[model.getFrameId(self.payload_frame, pin.BODY)]
            payload = pin.Inertia(
                payload_kg, self.payload_com, payload_kg * self.payload_unit_inertia
            )
            parent = frame.parentJoint
            model.inertias[parent] = model.inertias[parent] + frame.placement.act(payload)
            self._pinocchio[payload_kg] = (model, model.createData())
        return self._pinocchio[payload_kg]

    def pinocchio_q(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration of joint coordinates: (cos, sin) for continuous joints."""
        model = self._robot_model
        q_pin = np.zeros(model.nq)
        for joint in model.joints[1:]:
            angle = q[joint.idx_v]
            if joint.nq == 2:
                q_pin[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
            else:
                q_pin[joint.idx_q] = angle
        return q_pin


@dataclass
class Case:
    """One state of one robot to compare the models at."""

    robot: Robot
    payload_kg: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    @property
    def model(self) -> RodriguesLagrangeModel:
        return self.robot.model

    @property
    def pin(self) -> tuple[pin.Model, pin.Data, np.ndarray]:
        model, data = self.robot.pinocchio(self.payload_kg)
        return model, data, self.robot.pinocchio_q(self.q)


def random_cases(robot: Robot, rng: np.random.Generator, n_states: int, payload_kg: float):
    """``n_states`` random states, each with no payload and with ``payload_kg``."""
    prismatic = np.array([t == "prismatic" for t in robot.model.joint_types], bool)
    for _ in range(n_states):
        q = np.where(prismatic, rng.uniform(-0.5, 0.5, robot.model.nv), 0.0)
        q = q + np.where(prismatic, 0.0, rng.uniform(-np.pi, np.pi, robot.model.nv))
        v = rng.normal(size=robot.model.nv)
        a = rng.normal(size=robot.model.nv)
        for payload in (0.0, payload_kg):
            yield Case(robot, payload, q, v, a)


# ---------------------------------------------------------------------- the comparisons
def check_joint_order(case: Case) -> None:
    model, _, _ = case.pin
    assert case.model.joint_names == list(model.names[1:])
    assert case.model.nv == model.nv


def check_mass_matrix(case: Case) -> None:
    model, data, q = case.pin
    upper = pin.crba(model, data, q)
    ref = np.triu(upper) + np.triu(upper, 1).T
    assert_close(case.model.mass_matrix(case.q, case.payload_kg), ref, "M vs crba")


def check_mass_matrix_derivative(case: Case) -> None:
    # With gravity off, v = 0 and a = e_j, rnea is the column M e_j; its derivative
    # with respect to q is dM[:, j, :].
    model, _, q = case.pin
    weightless = pin.Model(model)
    weightless.gravity = pin.Motion.Zero()
    data = weightless.createData()
    n = model.nv
    ref = np.zeros((n, n, n))
    for j in range(n):
        ddq, _, _ = pin.computeRNEADerivatives(weightless, data, q, np.zeros(n), np.eye(n)[j])
        ref[:, j, :] = ddq
    got = case.model.mass_matrix_derivative(case.q, case.payload_kg)
    assert_close(got, ref, "dM/dq vs computeRNEADerivatives")


def check_coriolis(case: Case) -> None:
    model, data, q = case.pin
    ref = pin.nonLinearEffects(model, data, q, case.v) - pin.computeGeneralizedGravity(
        model, data, q
    )
    assert_close(case.model.coriolis(case.q, case.v, case.payload_kg), ref, "c vs nle - g")


def check_gravity(case: Case) -> None:
    model, data, q = case.pin
    ref = pin.computeGeneralizedGravity(model, data, q)
    assert_close(case.model.gravity_torque(case.q, case.payload_kg), ref, "g vs pinocchio")


def check_inverse_dynamics(case: Case) -> None:
    model, data, q = case.pin
    ref = pin.rnea(model, data, q, case.v, case.a)
    got = case.model.inverse_dynamics(case.q, case.v, case.a, case.payload_kg)
    assert_close(got, ref, "inverse dynamics vs rnea")


def check_forward_dynamics(case: Case) -> None:
    model, data, q = case.pin
    tau = pin.rnea(model, data, q, case.v, case.a)
    ref = pin.aba(model, data, q, case.v, tau)
    got = case.model.forward_dynamics(case.q, case.v, tau, case.payload_kg)
    assert_close(got, ref, "forward dynamics vs aba")


# ---------------------------------------------------------------------- the test cases
class CrossCheck:
    """Abstract cross-check; a subclass names the robot (URDF, payload frame, locks)."""

    URDF_PATH: str
    PAYLOAD_FRAME: str
    LOCKED_JOINTS: dict[str, float] = {}
    PAYLOAD_KG = 2.5
    PAYLOAD_COM = (0.02, -0.01, 0.05)
    PAYLOAD_UNIT_INERTIA = np.diag([4e-3, 6e-3, 5e-3])
    N_STATES = 4
    SEED = 20130101
    _robot: Robot | None = None

    @classmethod
    def robot(cls) -> Robot:
        if cls.__dict__.get("_robot") is None:
            cls._robot = Robot(
                cls.URDF_PATH,
                cls.PAYLOAD_FRAME,
                dict(cls.LOCKED_JOINTS),
                np.array(cls.PAYLOAD_COM, dtype=float),
                np.array(cls.PAYLOAD_UNIT_INERTIA, dtype=float),
            )
        return cls._robot

    def run(self, check) -> None:
        """Apply ``check`` to every case of this robot."""
        rng = np.random.default_rng(self.SEED)
        for case in random_cases(self.robot(), rng, self.N_STATES, self.PAYLOAD_KG):
            check(case)

    def test_joint_order(self):
        self.run(check_joint_order)

    def test_mass_matrix(self):
        self.run(check_mass_matrix)

    def test_mass_matrix_derivative(self):
        self.run(check_mass_matrix_derivative)

    def test_coriolis(self):
        self.run(check_coriolis)

    def test_gravity(self):
        self.run(check_gravity)

    def test_inverse_dynamics(self):
        self.run(check_inverse_dynamics)

    def test_forward_dynamics(self):
        self.run(check_forward_dynamics)


class TestYang3dof(CrossCheck):
    URDF_PATH = str(ROBOTS_DIR / "yang3dof.urdf")
    PAYLOAD_FRAME = "tool"
    PAYLOAD_KG = 20.0
    PAYLOAD_COM = (0.0, 0.0, 0.0)
    PAYLOAD_UNIT_INERTIA = np.zeros((3, 3))


class TestUR5(CrossCheck):
    URDF_PATH = erd_urdf_path("ur5")
    PAYLOAD_FRAME = "tool0"
    PAYLOAD_KG = 3.0


class TestPanda(CrossCheck):
    URDF_PATH = erd_urdf_path("panda")
    PAYLOAD_FRAME = "panda_hand_tcp"
    LOCKED_JOINTS = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    PAYLOAD_KG = 1.5


class TestPandaHandLockedOpen(CrossCheck):
    """Fingers locked apart, payload on ``panda_hand``: locked prismatic joints move links."""

    URDF_PATH = erd_urdf_path("panda")
    PAYLOAD_FRAME = "panda_hand"
    LOCKED_JOINTS = {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.02}
    PAYLOAD_KG = 1.0
    N_STATES = 2


class TestRandomChains(CrossCheck):
    """Random 1-6 joint chains mixing revolute, continuous and prismatic joints."""

    N_STATES = 2

    def run(self, check) -> None:
        @settings(max_examples=25, deadline=None)
        @given(seed=st.integers(0, 2**31 - 1))
        def for_seed(seed: int) -> None:
            urdf, _ = random_chain_from_seed(seed)
            rng = np.random.default_rng(seed + 1)
            with tempfile.TemporaryDirectory() as tmp:
                path = os.path.join(tmp, "chain.urdf")
                Path(path).write_text(urdf)
                robot = Robot(
                    path,
                    "tool",
                    {},
                    rng.uniform(-0.2, 0.2, 3),
                    box_unit_inertia(rng),
                )
                for case in random_cases(robot, rng, self.N_STATES, rng.uniform(0.5, 5.0)):
                    check(case)

        for_seed()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_chain_with_locked_joint(seed):
    """Locking a middle joint of a random chain agrees with Pinocchio's reduced model."""
    rng = np.random.default_rng(1000 + seed)
    urdf = random_chain_urdf(rng, 4, prismatic_probability=0.3, continuous_probability=0.3)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "chain.urdf")
        Path(path).write_text(urdf)
        robot = Robot(path, "tool", {"joint2": rng.uniform(-1, 1)}, np.zeros(3), np.zeros((3, 3)))
        assert robot.model.joint_names == ["joint1", "joint3", "joint4"]
        for case in random_cases(robot, rng, 2, 2.0):
            for check in (check_mass_matrix, check_coriolis, check_gravity):
                check(case)


@pytest.mark.parametrize("seed", [3, 4, 5, 6])
def test_random_chain_with_payload_on_a_side_link(seed):
    """A payload on a link hung off the chain on a fixed joint (``side``).

    The joints after the side link's host are off the path to the payload frame, so they
    are locked (the model refuses them otherwise).
    """
    rng = np.random.default_rng(2000 + seed)
    urdf = ""
    while 'name="side"' not in urdf:
        n_joints = int(rng.integers(1, 6))
        urdf = random_chain_urdf(rng, n_joints)
    host = int(urdf.split('<joint name="side_joint" type="fixed"><parent link="link')[1][0])
    locked = {f"joint{k}": rng.uniform(-1, 1) for k in range(host + 1, n_joints + 1)}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "chain.urdf")
        Path(path).write_text(urdf)
        robot = Robot(path, "side", locked, rng.uniform(-0.2, 0.2, 3), box_unit_inertia(rng))
        assert robot.model.nv == host
        for case in random_cases(robot, rng, 2, 3.0):
            for check in (check_mass_matrix, check_mass_matrix_derivative, check_gravity):
                check(case)
