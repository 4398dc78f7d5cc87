"""The Rodrigues-Lagrange model on its own: closed forms, energy, derivatives, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel
from loadcap.errors import FrameNotFound, InputError, ModelError

try:
    from random_chain import random_chain_urdf
except ImportError:  # tests/ imported as a package
    from tests.random_chain import random_chain_urdf

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
G = 9.81


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def inertial(mass: float, xyz: str = "0 0 0", ixx=0.1, iyy=0.1, izz=0.1, ixy=0.0) -> str:
    return (
        f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>'
    )


def revolute(name: str, parent: str, child: str, xyz="0 0 0", axis="0 0 1", kind="revolute"):
    limit = '<limit lower="-3" upper="3" effort="10" velocity="1"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>{limit}</joint>'
    )


def robot(*parts: str) -> str:
    return '<?xml version="1.0"?><robot name="r">' + "".join(parts) + "</robot>"


# ---------------------------------------------------------------------- closed forms
PENDULUM = dict(m=2.0, length=0.6, iyy=0.05, tool=0.8)


@pytest.fixture
def pendulum(tmp_path) -> RodriguesLagrangeModel:
    p = PENDULUM
    arm = inertial(p["m"], f"{p['length']} 0 0", iyy=p["iyy"])
    text = robot(
        '<link name="base_link"/>',
        revolute("hinge", "base_link", "arm", axis="0 1 0"),
        f'<link name="arm">{arm}</link>',
        revolute("tool_joint", "arm", "tool", xyz=f"{p['tool']} 0 0", kind="fixed"),
        '<link name="tool"/>',
    )
    return RodriguesLagrangeModel.from_urdf(write(tmp_path, text), payload_frame="tool")


@pytest.mark.parametrize("angle", [-2.0, -0.3, 0.0, 0.7, 2.5])
@pytest.mark.parametrize("payload_kg", [0.0, 1.7])
def test_pendulum_closed_form(pendulum, angle, payload_kg):
    # About +y, x turns to (cos q, 0, -sin q): the centre of mass sits at height -L sin q,
    # V = -m g L sin q and the holding torque is dV/dq = -m g L cos q.
    p = PENDULUM
    q = np.array([angle])
    inertia = p["iyy"] + p["m"] * p["length"] ** 2 + payload_kg * p["tool"] ** 2
    moment = p["m"] * p["length"] + payload_kg * p["tool"]
    np.testing.assert_allclose(pendulum.mass_matrix(q, payload_kg), [[inertia]], rtol=1e-14)
    np.testing.assert_allclose(
        pendulum.gravity_torque(q, payload_kg), [-G * moment * np.cos(angle)], rtol=1e-13
    )
    np.testing.assert_allclose(pendulum.coriolis(q, [3.0], payload_kg), [0.0], atol=1e-12)
    tau = np.array([1.3])
    expected = (tau + G * moment * np.cos(angle)) / inertia
    np.testing.assert_allclose(pendulum.forward_dynamics(q, [0.4], tau, payload_kg), expected)


PLANAR = dict(m1=3.0, m2=2.0, l1=0.7, l2=0.5, lc1=0.3, lc2=0.2, i1=0.04, i2=0.03)


@pytest.fixture
def planar(tmp_path) -> RodriguesLagrangeModel:
    p = PLANAR
    upper = inertial(p["m1"], f"{p['lc1']} 0 0", izz=p["i1"])
    fore = inertial(p["m2"], f"{p['lc2']} 0 0", izz=p["i2"])
    text = robot(
        '<link name="base_link"/>',
        revolute("shoulder", "base_link", "upper"),
        f'<link name="upper">{upper}</link>',
        revolute("elbow", "upper", "fore", xyz=f"{p['l1']} 0 0"),
        f'<link name="fore">{fore}</link>',
        revolute("tool_joint", "fore", "tool", xyz=f"{p['l2']} 0 0", kind="fixed"),
        '<link name="tool"/>',
    )
    # Arm in the x-y plane, gravity along -y.
    return RodriguesLagrangeModel.from_urdf(
        write(tmp_path, text), payload_frame="tool", gravity=(0.0, -G, 0.0)
    )


def test_planar_two_link_closed_form(planar):
    p = PLANAR
    mp = 1.2  # point payload at the tip
    rng = np.random.default_rng(7)
    for _ in range(5):
        q1, q2 = q = rng.uniform(-np.pi, np.pi, 2)
        v1, v2 = v = rng.normal(size=2)
        # Link 2 and payload: "mass times lever" about joint 2, and about joint 1 through l1.
        m2a = p["m2"] * p["lc2"] * p["l1"] + mp * p["l2"] * p["l1"]
        m22 = p["i2"] + p["m2"] * p["lc2"] ** 2 + mp * p["l2"] ** 2
        m11 = p["i1"] + p["m1"] * p["lc1"] ** 2 + (p["m2"] + mp) * p["l1"] ** 2
        m11 += m22 + 2 * m2a * np.cos(q2)
        m12 = m22 + m2a * np.cos(q2)
        mass_matrix = np.array([[m11, m12], [m12, m22]])
        h = m2a * np.sin(q2)
        coriolis = np.array([-h * (2 * v1 * v2 + v2**2), h * v1**2])
        outer = G * (p["m2"] * p["lc2"] + mp * p["l2"]) * np.cos(q1 + q2)
        inner = G * (p["m1"] * p["lc1"] + (p["m2"] + mp) * p["l1"]) * np.cos(q1)
        gravity = np.array([inner + outer, outer])
        np.testing.assert_allclose(planar.mass_matrix(q, mp), mass_matrix, rtol=1e-13)
        np.testing.assert_allclose(planar.coriolis(q, v, mp), coriolis, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(planar.gravity_torque(q, mp), gravity, rtol=1e-12, atol=1e-13)
        a = rng.normal(size=2)
        tau = mass_matrix @ a + coriolis + gravity
        np.testing.assert_allclose(planar.inverse_dynamics(q, v, a, mp), tau, rtol=1e-12)
        np.testing.assert_allclose(planar.forward_dynamics(q, v, tau, mp), a, rtol=1e-10)


# ---------------------------------------------------------------------- consistency
@pytest.fixture(scope="module")
def chain(tmp_path_factory) -> RodriguesLagrangeModel:
    rng = np.random.default_rng(2013)
    text = random_chain_urdf(rng, 5, prismatic_probability=0.3, continuous_probability=0.3)
    path = write(tmp_path_factory.mktemp("chain"), text)
    return RodriguesLagrangeModel.from_urdf(
        path, payload_frame="tool", payload_com=(0.05, 0.1, -0.02), payload_unit_inertia=np.eye(3)
    )


def test_energy_balance_along_simulation(chain):
    """d/dt (1/2 v^T M v) = v^T (tau - g): the kinetic energy gained is the work done."""
    payload = 2.0
    rng = np.random.default_rng(1)
    tau = rng.normal(scale=5.0, size=chain.nv)

    def rates(state):
        q, v = state[: chain.nv], state[chain.nv : 2 * chain.nv]
        a = chain.forward_dynamics(q, v, tau, payload)
        power = v @ (tau - chain.gravity_torque(q, payload))
        return np.concatenate([v, a, [power]])

    def kinetic(state):
        q, v = state[: chain.nv], state[chain.nv : 2 * chain.nv]
        return 0.5 * v @ chain.mass_matrix(q, payload) @ v

    state = np.concatenate([rng.uniform(-1, 1, chain.nv), rng.normal(size=chain.nv), [0.0]])
    start = kinetic(state)
    dt = 2e-3
    for _ in range(100):  # classic Runge-Kutta over 0.2 s
        k1 = rates(state)
        k2 = rates(state + 0.5 * dt * k1)
        k3 = rates(state + 0.5 * dt * k2)
        k4 = rates(state + dt * k3)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    gained, work = kinetic(state) - start, state[-1]
    assert abs(gained) > 1e-2  # the test means something
    np.testing.assert_allclose(gained, work, rtol=1e-7, atol=1e-9 * max(1.0, start))


def test_coriolis_power_identity(chain):
    """v^T c = 1/2 v^T Mdot v, i.e. Mdot - 2 C is skew: Coriolis forces do no work."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = rng.uniform(-2, 2, chain.nv), rng.normal(size=chain.nv)
        mdot = chain.mass_matrix_derivative(q, 1.5) @ v
        np.testing.assert_allclose(v @ chain.coriolis(q, v, 1.5), 0.5 * v @ mdot @ v, rtol=1e-12)


def test_mass_matrix_derivative_against_finite_differences(chain):
    rng = np.random.default_rng(4)
    q = rng.uniform(-2, 2, chain.nv)
    step = 1e-6
    columns = [
        (chain.mass_matrix(q + step * e, 0.8) - chain.mass_matrix(q - step * e, 0.8)) / (2 * step)
        for e in np.eye(chain.nv)
    ]
    numeric = np.stack(columns, axis=-1)
    np.testing.assert_allclose(chain.mass_matrix_derivative(q, 0.8), numeric, atol=1e-7)


def test_mass_matrix_symmetric_positive_definite_and_affine_in_payload(chain):
    q = np.random.default_rng(5).uniform(-2, 2, chain.nv)
    empty, one, three = (chain.mass_matrix(q, m) for m in (0.0, 1.0, 3.0))
    np.testing.assert_allclose(one, one.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(empty)[0] > 0.0
    np.testing.assert_allclose(three, empty + 3.0 * (one - empty), rtol=1e-12, atol=1e-14)


def test_seed_arm_reads_as_three_revolute_joints():
    model = RodriguesLagrangeModel.from_urdf(ROBOTS_DIR / "yang3dof.urdf", payload_frame="tool")
    assert model.joint_names == ["joint1", "joint2", "joint3"]
    assert model.nv == 3
    # Joint 1 turns about the vertical: gravity never loads it.
    q = np.deg2rad([40.0, 30.0, 30.0])
    assert abs(model.gravity_torque(q, 10.0)[0]) < 1e-12


# ---------------------------------------------------------------------- bad input
def two_link(first_inertial: str, second_inertial: str = inertial(1.0, "0.1 0 0")) -> str:
    return robot(
        '<link name="base_link"/>',
        revolute("j1", "base_link", "l1"),
        f'<link name="l1">{first_inertial}</link>',
        revolute("j2", "l1", "l2", xyz="0.3 0 0"),
        f'<link name="l2">{second_inertial}</link>',
    )


def test_negative_mass_names_the_link(tmp_path):
    path = write(tmp_path, two_link(inertial(-1.0)))
    with pytest.raises(ModelError, match="'l1'.*mass"):
        RodriguesLagrangeModel.from_urdf(path)


def test_non_positive_definite_inertia_names_the_link(tmp_path):
    path = write(tmp_path, two_link(inertial(1.0), inertial(1.0, ixx=0.1, iyy=0.1, ixy=0.2)))
    with pytest.raises(ModelError, match="'l2'.*positive definite"):
        RodriguesLagrangeModel.from_urdf(path)


def test_zero_mass_links_without_inertial_are_fine(tmp_path):
    model = RodriguesLagrangeModel.from_urdf(write(tmp_path, two_link("")))
    assert model.nv == 2


def branching() -> str:
    return robot(
        '<link name="base_link"/>',
        revolute("left", "base_link", "a"),
        f'<link name="a">{inertial(1.0, "0.1 0 0")}</link>',
        revolute("right", "base_link", "b", axis="0 1 0"),
        f'<link name="b">{inertial(1.0, "0.1 0 0")}</link>',
    )


def test_branching_chain_names_the_joints(tmp_path):
    path = write(tmp_path, branching())
    with pytest.raises(ModelError, match="'left'.*'right'"):
        RodriguesLagrangeModel.from_urdf(path)
    with pytest.raises(ModelError, match="'right'.*not on the serial chain"):
        RodriguesLagrangeModel.from_urdf(path, payload_frame="a")
    # Locking the other branch makes it a chain.
    model = RodriguesLagrangeModel.from_urdf(path, payload_frame="a", locked_joints={"right": 0.5})
    assert model.joint_names == ["left"]


def test_moving_joint_beyond_the_payload_frame_is_refused(tmp_path):
    path = write(tmp_path, two_link(inertial(1.0)))
    with pytest.raises(ModelError, match="'j2'"):
        RodriguesLagrangeModel.from_urdf(path, payload_frame="l1")


def test_floating_joint_names_the_joint(tmp_path):
    text = robot(
        '<link name="world"/>',
        '<joint name="free" type="floating"><parent link="world"/><child link="base"/></joint>',
        f'<link name="base">{inertial(1.0)}</link>',
    )
    with pytest.raises(ModelError, match="'free'.*floating"):
        RodriguesLagrangeModel.from_urdf(write(tmp_path, text))


def test_unknown_names_list_what_exists(tmp_path):
    path = write(tmp_path, two_link(inertial(1.0)))
    with pytest.raises(FrameNotFound, match="'hand'.*base_link, l1, l2"):
        RodriguesLagrangeModel.from_urdf(path, payload_frame="hand")
    with pytest.raises(FrameNotFound, match="unknown joint 'j9'.*j1, j2"):
        RodriguesLagrangeModel.from_urdf(path, locked_joints={"j9": 0.0})


def test_bad_state_shapes_and_payload_inertia(tmp_path):
    path = write(tmp_path, two_link(inertial(1.0)))
    model = RodriguesLagrangeModel.from_urdf(path)
    with pytest.raises(InputError, match="q must have shape"):
        model.mass_matrix(np.zeros(3))
    with pytest.raises(InputError, match="v must have shape"):
        model.coriolis(np.zeros(2), np.zeros(1))
    with pytest.raises(InputError, match="positive semi-definite"):
        RodriguesLagrangeModel.from_urdf(path, payload_unit_inertia=-np.eye(3))


def test_incomplete_inertia_is_refused(tmp_path):
    # yourdfpy would read the missing izz as 1 kg m^2, urdfdom as 0: refuse instead.
    partial = '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1"/></inertial>'
    with pytest.raises(ModelError, match="'l2'.*iyz, izz"):
        RodriguesLagrangeModel.from_urdf(write(tmp_path, two_link(inertial(1.0), partial)))
