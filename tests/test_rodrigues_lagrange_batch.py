"""The Rodrigues-Lagrange model over K nodes at once, ``(K, n)`` arrays.

* against the same model called node by node (the per-node loop the verification ran
  before), to ``rtol = 1e-12`` with ``atol = 1e-12 * max(1, max |per-node|)``, on random
  states of the chains of ``tests/test_rodrigues_lagrange.py`` and of example-robot-data
  arms, every public method, with and without payload and armature;
* against Pinocchio's RNEA (``PinocchioDynamics.inverse_dynamics`` on the same ``(K, n)``
  arrays, an independent implementation), to ``atol = 1e-9`` N m;
* the verification's cross-check against the per-node loop;
* the shape checks and their messages.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel
from loadcap.errors import InputError
from loadcap.payload import Payload
from loadcap.verify import torque_scale, verify

try:
    from random_chain import random_chain_urdf
except ImportError:  # tests/ imported as a package
    from tests.random_chain import random_chain_urdf

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
NODES = 23
RTOL = 1e-12
PAYLOAD_COM = (0.02, -0.01, 0.05)
PAYLOAD_UNIT_INERTIA = np.diag([4e-3, 6e-3, 5e-3])

#: example-robot-data arms: name, payload frame, locked joints (robots/panda.toml's locks)
ARMS = {
    "ur5": ("tool0", None),
    "panda": ("panda_hand_tcp", {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
    "kinova": ("j2s6s200_end_effector", None),
}

PENDULUM_URDF = """<?xml version="1.0"?><robot name="pendulum"><link name="base_link"/>
<joint name="hinge" type="revolute"><parent link="base_link"/><child link="arm"/>
<origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
<limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
<link name="arm"><inertial><origin xyz="0.6 0 0" rpy="0 0 0"/><mass value="2"/>
<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.1"/></inertial></link>
<joint name="tool_joint" type="fixed"><parent link="arm"/><child link="tool"/>
<origin xyz="0.8 0 0" rpy="0 0 0"/></joint><link name="tool"/></robot>"""


def _chain_model(tmp_path: Path, seed: int, joints: int, locked=None) -> RodriguesLagrangeModel:
    """A random chain as tests/test_rodrigues_lagrange.py draws them (seed 2013, 5 joints
    there), revolute, continuous and prismatic joints mixed."""
    rng = np.random.default_rng(seed)
    text = random_chain_urdf(rng, joints, prismatic_probability=0.3, continuous_probability=0.3)
    path = tmp_path / f"chain{seed}.urdf"
    path.write_text(text)
    return RodriguesLagrangeModel.from_urdf(
        path,
        payload_frame="tool",
        payload_com=(0.05, 0.1, -0.02),
        payload_unit_inertia=np.eye(3),
        locked_joints=locked,
    )


def _arm(name: str):
    """The loadcap robot and its hand model, built from the URDF as ``solve.hand_model``
    builds it, with a payload that is not a point mass."""
    frame, locked = ARMS[name]
    robot = loadcap.load_robot(name, payload_frame=frame, locked_joints=locked)
    model = RodriguesLagrangeModel.from_urdf(
        robot.urdf_path,
        payload_frame=robot.payload_frame,
        payload_com=PAYLOAD_COM,
        payload_unit_inertia=PAYLOAD_UNIT_INERTIA,
        locked_joints=robot.locked_joints or None,
        gravity=tuple(robot.model.gravity.linear),
    )
    return robot, model


def _build(name: str, tmp_path: Path) -> RodriguesLagrangeModel:
    if name == "pendulum":
        path = tmp_path / "pendulum.urdf"
        path.write_text(PENDULUM_URDF)
        return RodriguesLagrangeModel.from_urdf(path, payload_frame="tool")
    if name == "yang3dof":
        return RodriguesLagrangeModel.from_urdf(ROBOTS_DIR / "yang3dof.urdf", payload_frame="tool")
    if name == "chain2013":
        return _chain_model(tmp_path, 2013, 5)
    if name == "chain_locked":
        return _chain_model(tmp_path, 1001, 4, locked={"joint2": 0.4})
    if name.startswith("chain"):
        seed = int(name[len("chain") :])
        return _chain_model(tmp_path, seed, 1 + seed % 6)
    return _arm(name)[1]


MODELS = ["pendulum", "yang3dof", "chain2013", "chain_locked", "chain7", "chain8", *ARMS]


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, RodriguesLagrangeModel]:
    tmp = tmp_path_factory.mktemp("batch")
    return {name: _build(name, tmp) for name in MODELS}


def _states(model: RodriguesLagrangeModel, rng: np.random.Generator, nodes: int = NODES):
    """Random (K, n) coordinates (rad in [-pi, pi], m in [-0.5, 0.5]), rates, accelerations
    and torques."""
    prismatic = np.array([t == "prismatic" for t in model.joint_types], bool)
    shape = (nodes, model.nv)
    q = np.where(prismatic, rng.uniform(-0.5, 0.5, shape), rng.uniform(-np.pi, np.pi, shape))
    return q, rng.normal(size=shape), rng.normal(size=shape), rng.normal(scale=5.0, size=shape)


def _assert_matches_loop(batched: np.ndarray, per_node: list[np.ndarray], what: str) -> None:
    ref = np.array(per_node)
    assert batched.shape == ref.shape, what
    scale = max(1.0, float(np.max(np.abs(ref))))
    np.testing.assert_allclose(batched, ref, rtol=RTOL, atol=RTOL * scale, err_msg=what)


# ---------------------------------------------------------------------- vs the per-node loop
@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("payload_kg", [0.0, 2.5])
def test_batched_matches_the_per_node_loop(models, name, payload_kg):
    model = models[name]
    q, v, a, tau = _states(model, np.random.default_rng(sum(map(ord, name))))
    rows = range(NODES)
    m = payload_kg
    _assert_matches_loop(
        model.inverse_dynamics(q, v, a, m),
        [model.inverse_dynamics(q[k], v[k], a[k], m) for k in rows],
        "inverse_dynamics",
    )
    _assert_matches_loop(
        model.mass_matrix(q, m), [model.mass_matrix(q[k], m) for k in rows], "mass_matrix"
    )
    _assert_matches_loop(
        model.mass_matrix_derivative(q, m),
        [model.mass_matrix_derivative(q[k], m) for k in rows],
        "mass_matrix_derivative",
    )
    _assert_matches_loop(
        model.coriolis(q, v, m), [model.coriolis(q[k], v[k], m) for k in rows], "coriolis"
    )
    _assert_matches_loop(
        model.gravity_torque(q, m), [model.gravity_torque(q[k], m) for k in rows], "gravity"
    )
    _assert_matches_loop(
        model.forward_dynamics(q, v, tau, m),
        [model.forward_dynamics(q[k], v[k], tau[k], m) for k in rows],
        "forward_dynamics",
    )


@pytest.mark.parametrize("name", ["chain2013", "panda"])
def test_batched_with_armature_matches_the_per_node_loop(models, name):
    model = models[name]
    rng = np.random.default_rng(11)
    armed = model.with_armature(rng.uniform(0.05, 0.5, model.nv))
    q, v, a, tau = _states(model, rng)
    rows = range(NODES)
    tau_batched = armed.inverse_dynamics(q, v, a, 1.2)
    _assert_matches_loop(
        tau_batched, [armed.inverse_dynamics(q[k], v[k], a[k], 1.2) for k in rows], "armed"
    )
    # the armature's torque is armature * a, nothing else
    bare = model.inverse_dynamics(q, v, a, 1.2)
    np.testing.assert_allclose(tau_batched - bare, armed.armature * a, rtol=1e-9, atol=1e-12)
    _assert_matches_loop(
        armed.forward_dynamics(q, v, tau, 1.2),
        [armed.forward_dynamics(q[k], v[k], tau[k], 1.2) for k in rows],
        "armed forward_dynamics",
    )


def test_one_state_and_one_node_agree(models):
    model = models["ur5"]
    q, v, a, _ = _states(model, np.random.default_rng(2), nodes=1)
    single = model.inverse_dynamics(q[0], v[0], a[0], 1.0)
    batch = model.inverse_dynamics(q, v, a, 1.0)
    assert single.shape == (model.nv,) and batch.shape == (1, model.nv)
    np.testing.assert_array_equal(single, batch[0])
    assert model.mass_matrix(q[0]).shape == (model.nv, model.nv)
    assert model.mass_matrix(q).shape == (1, model.nv, model.nv)
    assert model.mass_matrix_derivative(q).shape == (1, model.nv, model.nv, model.nv)
    empty = np.zeros((0, model.nv))
    assert model.inverse_dynamics(empty, empty, empty, 1.0).shape == (0, model.nv)


# ---------------------------------------------------------------------- vs Pinocchio
@pytest.mark.parametrize("name", list(ARMS))
@pytest.mark.parametrize("payload_kg", [0.0, 3.0])
def test_batched_matches_pinocchio_rnea(name, payload_kg):
    robot, model = _arm(name)
    payload = Payload(com_offset=np.array(PAYLOAD_COM), unit_inertia=PAYLOAD_UNIT_INERTIA)
    dynamics = PinocchioDynamics(robot, payload)
    q, v, a, _ = _states(model, np.random.default_rng(5), nodes=40)
    ref = dynamics.inverse_dynamics(q, v, a, payload_kg)
    assert np.max(np.abs(ref)) > 1.0  # the torques are not trivially small
    got = model.inverse_dynamics(q, v, a, payload_kg)
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-9)
    # Pinocchio's armature is armature * a on top of RNEA's torques
    armature = np.linspace(0.1, 0.6, model.nv)
    got_armed = model.with_armature(armature).inverse_dynamics(q, v, a, payload_kg)
    np.testing.assert_allclose(got_armed, ref + armature * a, rtol=0.0, atol=1e-9)


# ---------------------------------------------------------------------- the verification
def test_verification_cross_check_equals_the_per_node_loop():
    """verify()'s correction_rl_max and model_discrepancy from the batched call are the
    per-node loop's, on the Panda task's quintic with LP torques off by a known amount."""
    task = loadcap.load_task(ROBOTS_DIR / "panda.toml")
    robot = task.robot
    hand = RodriguesLagrangeModel.from_urdf(
        robot.urdf_path,
        payload_frame=robot.payload_frame,
        payload_com=task.payload.com_offset,
        payload_unit_inertia=task.payload.unit_inertia,
        locked_joints=robot.locked_joints or None,
        gravity=tuple(robot.model.gravity.linear),
    )
    dynamics = PinocchioDynamics(robot, task.payload)
    trajectory = task.quintic()
    payload_kg = 2.0
    rng = np.random.default_rng(9)
    tau_rnea = dynamics.inverse_dynamics(trajectory.q, trajectory.v, trajectory.a, payload_kg)
    tau_lp = tau_rnea + rng.normal(scale=1e-3, size=tau_rnea.shape)
    settings = dataclasses.replace(task.settings, simulate=False)
    check, _ = verify(
        dynamics, task.actuators, trajectory, payload_kg, tau_lp, settings, hand_model=hand
    )
    tau_rl = np.array(
        [
            hand.inverse_dynamics(trajectory.q[k], trajectory.v[k], trajectory.a[k], payload_kg)
            for k in range(trajectory.nodes)
        ]
    )
    scale = torque_scale(task.actuators)
    np.testing.assert_allclose(
        check.correction_rl_max, np.max(np.abs(tau_lp - tau_rl) / scale), rtol=1e-9
    )
    np.testing.assert_allclose(
        check.model_discrepancy, np.max(np.abs(tau_rnea - tau_rl) / scale), rtol=1e-6, atol=1e-14
    )
    assert check.model_discrepancy < 1e-9  # the two models agree on the whole trajectory


# ---------------------------------------------------------------------- shapes and values
@pytest.fixture(scope="module")
def seven(models) -> RodriguesLagrangeModel:
    return models["panda"]


def test_bad_q_shapes_name_both_accepted_shapes(seven):
    n = seven.nv
    for bad in (np.zeros(n + 1), np.zeros((4, n + 1)), np.zeros((2, 4, n)), np.zeros(())):
        with pytest.raises(InputError, match=rf"q must have shape \({n},\) or \(K, {n}\)"):
            seven.inverse_dynamics(bad, bad, bad, 1.0)
    with pytest.raises(InputError, match=r"q must be an array of shape"):
        seven.inverse_dynamics("not numbers", np.zeros(n), np.zeros(n))


def test_other_arrays_must_have_the_shape_of_q(seven):
    n = seven.nv
    q = np.zeros((5, n))
    message = rf"must have shape \(5, {n}\), that of q, got shape"
    with pytest.raises(InputError, match="v " + message + rf" \(4, {n}\)"):
        seven.inverse_dynamics(q, np.zeros((4, n)), q, 1.0)
    with pytest.raises(InputError, match="a " + message + rf" \({n},\)"):
        seven.inverse_dynamics(q, q, np.zeros(n), 1.0)
    with pytest.raises(InputError, match="tau " + message):
        seven.forward_dynamics(q, q, np.zeros((5, n + 1)), 1.0)
    with pytest.raises(InputError, match=rf"v must have shape \({n},\), that of q"):
        seven.coriolis(np.zeros(n), q)


def test_non_finite_values_name_the_node(seven):
    n = seven.nv
    a = np.zeros((6, n))
    a[3, 2] = np.nan
    with pytest.raises(InputError, match=r"a must be finite, got .* at node 3"):
        seven.inverse_dynamics(np.zeros((6, n)), np.zeros((6, n)), a, 1.0)
    with pytest.raises(InputError, match=r"q must be finite"):
        seven.mass_matrix(np.full(n, np.inf))
    with pytest.raises(InputError, match="payload_kg must be finite"):
        seven.inverse_dynamics(np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, n)), np.nan)
