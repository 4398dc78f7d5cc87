"""Shared fixtures: the robots the tests load, and an independently built reference model.

The reference model (:func:`reference_model`) is built straight from the URDF with
Pinocchio, without going through :func:`loadcap.load_robot`, so that tests comparing the
two check loadcap's loading, locking and payload handling rather than repeat them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from loadcap.robot import Robot, example_robot_urdf, load_robot

#: the cross-check model's disk cache (loadcap.dynamics.hand_cache) is off for the suite,
#: child processes included: every test builds its models from the URDF, whatever the
#: machine ran before; tests/test_hand_cache.py turns it on in a temporary folder
os.environ["LOADCAP_CACHE_DIR"] = "off"

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
URDF_DIR = TESTS / "urdf"
SEED_URDF = ROOT / "robots" / "yang3dof.urdf"
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
#: a near-critical 6-DOF motion as the quick form writes it (UR10, 90 deg base turn in
#: 0.75 s, ~1 kg at 100 nodes, infeasible at 50): the benchmark's "UR10 fast transfer" row
UR10_FAST_TRANSFER = {
    "name": "ur10 fast",
    "robot": {"name": "ur10", "payload_frame": "tool0"},
    "actuators": {"model": "box"},
    "motion": {
        "start_deg": [0, -90, 90, -90, -90, 0],
        "goal_deg": [90, -60, 60, -90, -90, 0],
        "duration_s": 0.75,
    },
}


@dataclass(frozen=True)
class RobotCase:
    """How to load one test robot, and what its URDF says."""

    name: str
    source: str
    payload_frame: str
    locked: tuple[str, ...] = ()

    def load(self) -> Robot:
        return load_robot(self.source, self.payload_frame, list(self.locked) or None)

    def urdf_path(self) -> Path:
        path = Path(self.source)
        return path if path.suffix == ".urdf" else example_robot_urdf(self.source)


CASES = {
    "seed": RobotCase("seed", str(SEED_URDF), "tool"),
    "ur5": RobotCase("ur5", "ur5", "tool0"),
    "panda": RobotCase("panda", "panda", "panda_hand_tcp", PANDA_FINGERS),
    "rcp3": RobotCase("rcp3", str(URDF_DIR / "rcp3.urdf"), "tool"),
}


def reference_model(case: RobotCase) -> pin.Model:
    """The arm straight from Pinocchio: buildModelFromUrdf, locked joints held at 0."""
    model = pin.buildModelFromUrdf(str(case.urdf_path()))
    if case.locked:
        ids = [model.getJointId(name) for name in case.locked]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


def reference_configuration(model: pin.Model, theta: np.ndarray) -> np.ndarray:
    """Pinocchio configuration of one angle per joint; (cos, sin) for continuous joints."""
    q = []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        x = theta[joint.idx_v]
        q.extend([np.cos(x), np.sin(x)] if joint.nq == 2 else [x])
    return np.array(q)


def random_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Joint coordinates inside the ranges (or +-pi), rates and accelerations of order 1."""
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    theta = rng.uniform(lo, hi)
    v = rng.uniform(-2.0, 2.0, robot.nv)
    a = rng.uniform(-5.0, 5.0, robot.nv)
    return theta, v, a


@pytest.fixture(scope="session")
def robots() -> dict[str, Robot]:
    """Every test robot, loaded once."""
    return {name: case.load() for name, case in CASES.items()}


@pytest.fixture(scope="session")
def seed_robot(robots) -> Robot:
    return robots["seed"]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20130101)
