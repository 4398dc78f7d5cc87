"""load_robot: DOF, names, limits, coordinates, the seed arm's DH table, and bad input."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from conftest import CASES, PANDA_FINGERS, SEED_URDF, URDF_DIR, reference_configuration

from loadcap.errors import FrameNotFound, InputError, LimitError, LoadcapError, ModelError
from loadcap.robot import JointLimits, Robot, check_inertia, load_robot, require_limits


def urdf_joint_limits(path, names):
    """(lower, upper, effort, velocity) of the named joints, read from the XML by hand."""
    joints = {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}
    out = []
    for name in names:
        limit = joints[name].find("limit")
        kind = joints[name].get("type")
        lower = -math.inf if kind == "continuous" else float(limit.get("lower", 0))
        upper = math.inf if kind == "continuous" else float(limit.get("upper", 0))
        out.append((lower, upper, float(limit.get("effort")), float(limit.get("velocity"))))
    return np.array(out)


# --------------------------------------------------------------------------------------
# loading: DOF, names, limits
# --------------------------------------------------------------------------------------

EXPECTED = {
    "seed": (3, ["joint1", "joint2", "joint3"], ["revolute"] * 3),
    "ur5": (
        6,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
        ["revolute"] * 6,
    ),
    "panda": (7, [f"panda_joint{i}" for i in range(1, 8)], ["revolute"] * 7),
    "rcp3": (3, ["shoulder", "wrist", "slide"], ["revolute", "continuous", "prismatic"]),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_dof_names_kinds(robots, name):
    robot = robots[name]
    n, names, kinds = EXPECTED[name]
    assert robot.nv == n
    assert robot.joint_names == names
    assert robot.joint_kinds == kinds
    assert robot.payload_frame == CASES[name].payload_frame
    assert robot.model.frames[robot.payload_frame_id].name == CASES[name].payload_frame
    assert robot.limit_problems == []


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_limits_are_the_urdf_values(robots, name):
    robot = robots[name]
    expected = urdf_joint_limits(CASES[name].urdf_path(), robot.joint_names)
    np.testing.assert_array_equal(robot.limits.lower, expected[:, 0])
    np.testing.assert_array_equal(robot.limits.upper, expected[:, 1])
    np.testing.assert_array_equal(robot.limits.effort, expected[:, 2])
    np.testing.assert_array_equal(robot.limits.velocity, expected[:, 3])


def test_seed_limits_by_hand(seed_robot):
    # the numbers of robots/yang3dof.urdf (stall torques and no-load speeds of the seed task)
    np.testing.assert_array_equal(seed_robot.limits.effort, [500, 1000, 400])
    np.testing.assert_array_equal(seed_robot.limits.velocity, [3, 3, 4])
    np.testing.assert_allclose(
        np.rad2deg(np.c_[seed_robot.limits.lower, seed_robot.limits.upper]),
        [[-180, 180], [0, 180], [-90, 90]],
        rtol=0,
        atol=1e-12,
    )


def test_panda_fingers_locked(robots):
    robot = robots["panda"]
    assert robot.locked_joints == {name: 0.0 for name in PANDA_FINGERS}
    assert not any("finger" in robot.model.names[j] for j in range(robot.model.njoints))
    # the fingers' mass stays on the hand: total mass equals the full URDF's
    full = pin.buildModelFromUrdf(str(CASES["panda"].urdf_path()))
    total = sum(full.inertias[j].mass for j in range(1, full.njoints))
    assert sum(robot.model.inertias[j].mass for j in range(1, robot.model.njoints)) == (
        pytest.approx(total, rel=1e-12)
    )


def test_locked_joint_value_moves_the_frame():
    path = str(URDF_DIR / "rcp3.urdf")
    free = load_robot(path, "tool")
    locked = load_robot(path, "tool", {"slide": 0.2})
    assert locked.joint_names == ["shoulder", "wrist"]
    theta = np.array([0.3, -1.1])
    expected = free.frame_position(np.r_[theta, 0.2])
    np.testing.assert_allclose(locked.frame_position(theta), expected, rtol=0, atol=1e-12)
    assert not np.allclose(free.frame_position(np.r_[theta, 0.0]), expected)


def test_locked_joints_as_a_single_name():
    robot = load_robot(str(URDF_DIR / "rcp3.urdf"), "tool", "slide")
    assert robot.joint_names == ["shoulder", "wrist"]


def test_explicit_limits_replace_the_urdf(seed_robot):
    robot = load_robot(
        SEED_URDF,
        "tool",
        position_limits=([-1, -1, -1], [1, 1, 1]),
        velocity_limits=[1, 2, 3],
        effort_limits=[10, 20, 30],
    )
    np.testing.assert_array_equal(robot.limits.lower, [-1, -1, -1])
    np.testing.assert_array_equal(robot.limits.upper, [1, 1, 1])
    np.testing.assert_array_equal(robot.limits.velocity, [1, 2, 3])
    np.testing.assert_array_equal(robot.limits.effort, [10, 20, 30])
    # the URDF's values are untouched in the other robot
    np.testing.assert_array_equal(seed_robot.limits.effort, [500, 1000, 400])


def test_joint_limits_value_semantics(seed_robot):
    same = JointLimits(**{k: np.array(v) for k, v in seed_robot.limits.to_dict().items()})
    assert same == seed_robot.limits
    other = JointLimits(same.lower, same.upper, same.velocity, same.effort * 2)
    assert other != seed_robot.limits
    with pytest.raises(InputError, match="effort"):
        JointLimits(same.lower, same.upper, same.velocity, same.effort[:2])


def test_default_payload_frame_is_the_last_frame():
    assert load_robot(SEED_URDF).payload_frame == "tool"
    assert load_robot("ur5").payload_frame == "tool0"


def test_summary_names_every_joint(robots):
    text = robots["rcp3"].summary()
    for name in ("shoulder", "wrist", "slide", "continuous", "prismatic", "tool"):
        assert name in text


# --------------------------------------------------------------------------------------
# joint coordinates <-> Pinocchio configuration
# --------------------------------------------------------------------------------------


def test_continuous_joint_has_two_coordinates(robots):
    robot = robots["rcp3"]
    assert (robot.model.nq, robot.model.nv) == (4, 3)
    assert robot.model.joints[2].nq == 2


def test_configuration_round_trip(robots, rng):
    robot = robots["rcp3"]
    for _ in range(20):
        theta = np.array([rng.uniform(-2, 2.5), rng.uniform(-np.pi, np.pi), rng.uniform(-0.1, 0.3)])
        q = robot.configuration(theta)
        np.testing.assert_allclose(q, reference_configuration(robot.model, theta), atol=1e-15)
        np.testing.assert_allclose(robot.coordinates(q), theta, rtol=0, atol=1e-14)
        # a random normalised configuration back and forth
        q_rand = pin.randomConfiguration(robot.model, -np.ones(4), np.ones(4))
        np.testing.assert_allclose(
            robot.configuration(robot.coordinates(q_rand)), q_rand, atol=1e-14
        )


def test_continuous_angle_is_the_rotation_angle(robots):
    """theta of the continuous joint turns the child exactly by theta about the axis."""
    robot = robots["rcp3"]
    data = robot.model.createData()
    poses = []
    for angle in (0.0, 0.7):
        pin.forwardKinematics(robot.model, data, robot.configuration([0.2, angle, 0.05]))
        poses.append(data.oMi[2].copy())
    relative = poses[0].actInv(poses[1])
    np.testing.assert_allclose(relative.rotation, pin.utils.rotate("y", 0.7), atol=1e-14)


def test_prismatic_joint_translates(robots):
    robot = robots["rcp3"]
    p0 = robot.frame_position([0.4, 0.3, 0.0])
    p1 = robot.frame_position([0.4, 0.3, 0.25])
    assert np.linalg.norm(p1 - p0) == pytest.approx(0.25, abs=1e-14)


@pytest.mark.parametrize("name", ["rcp3", "seed"])
def test_configurations_are_the_configuration_of_each_row(robots, rng, name):
    robot = robots[name]
    theta = rng.uniform(-3.0, 3.0, (7, robot.model.nv))
    batch = robot.configurations(theta)
    assert batch.shape == (7, robot.model.nq)
    for k in range(7):
        np.testing.assert_array_equal(batch[k], robot.configuration(theta[k]))
    with pytest.raises(InputError, match=r"\(K, "):
        robot.configurations(theta[0])


def test_configuration_checks_length(robots):
    with pytest.raises(InputError, match="3"):
        robots["rcp3"].configuration([0.0, 0.0])
    with pytest.raises(InputError, match="3"):
        robots["seed"].configuration([0.0, 0.0, 0.0, 0.0])


def test_check_within_range(seed_robot):
    seed_robot.check_within_range(np.deg2rad([0, 30, 30]), "start")
    with pytest.raises(InputError, match=r"start: joint 'joint2'"):
        seed_robot.check_within_range(np.deg2rad([0, -10, 30]), "start")


# --------------------------------------------------------------------------------------
# the seed arm is the DH table of shared/seed/README.md
# --------------------------------------------------------------------------------------

DH = [  # alpha (rad), a (m), d (m)
    (-math.pi / 2, 0.0, -0.75),
    (0.0, 0.5, 0.0),
    (0.0, 0.35, 0.0),
]
LINKS = [  # mass (kg), centre of mass in DH frame i (m), principal inertia in frame-i axes
    (90.0, (0.0, -0.65, 0.0), (33.7, 2.9, 33.0)),
    (120.0, (-0.65, 0.0, 0.0), (1.9, 13.5, 13.0)),
    (15.0, (-0.3, 0.0, 0.0), (0.16, 0.33, 0.24)),
]


def dh_matrix(theta, alpha, a, d):
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha), written out."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_frames(theta):
    """A_1, A_1 A_2, A_1 A_2 A_3."""
    frames, T = [], np.eye(4)
    for t, (alpha, a, d) in zip(theta, DH, strict=True):
        T = T @ dh_matrix(t, alpha, a, d)
        frames.append(T)
    return frames


def test_seed_tool_pose_is_the_dh_product(seed_robot, rng):
    model = seed_robot.model
    data = model.createData()
    tool = model.getFrameId("tool")
    worst = 0.0
    for _ in range(50):
        theta = rng.uniform(-np.pi, np.pi, 3)
        pin.framesForwardKinematics(model, data, theta)
        error = np.abs(data.oMf[tool].homogeneous - dh_frames(theta)[-1]).max()
        worst = max(worst, error)
    assert worst < 1e-12


def test_seed_home_pose_by_hand(seed_robot):
    # theta = 0: shoulder 0.75 m below the base, arm stretched 0.85 m along x
    np.testing.assert_allclose(seed_robot.frame_position([0, 0, 0]), [0.85, 0, -0.75], atol=1e-15)
    np.testing.assert_allclose(seed_robot.model.gravity.linear, [0, 0, -9.81], rtol=0, atol=0)


def test_seed_links_are_the_table(seed_robot, rng):
    model = seed_robot.model
    data = model.createData()
    for _ in range(20):
        theta = rng.uniform(-np.pi, np.pi, 3)
        pin.forwardKinematics(model, data, theta)
        frames = dh_frames(theta)
        for i, (mass, com, moments) in enumerate(LINKS):
            body = model.inertias[i + 1]
            assert body.mass == mass
            com_world = frames[i] @ np.r_[com, 1.0]
            np.testing.assert_allclose(
                data.oMi[i + 1].act(body.lever), com_world[:3], rtol=0, atol=1e-12
            )
            R = frames[i][:3, :3]
            oR = data.oMi[i + 1].rotation
            np.testing.assert_allclose(
                oR @ body.inertia @ oR.T, R @ np.diag(moments) @ R.T, rtol=0, atol=1e-12
            )
        # and the centre of mass of the whole arm
        total = sum(m for m, _, _ in LINKS)
        com = sum(m * (frames[i] @ np.r_[c, 1.0])[:3] for i, (m, c, _) in enumerate(LINKS)) / total
        np.testing.assert_allclose(pin.centerOfMass(model, data, theta), com, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


def bad(name):
    return str(URDF_DIR / name)


@pytest.mark.parametrize(
    "file, words",
    [
        ("not_xml.urdf", ["not_xml.urdf", "XML"]),
        ("not_robot.urdf", ["not_robot.urdf", "<sdf>", "<robot>"]),
        ("loop.urdf", ["loop.urdf", "'c'", "'ac'", "'bc'", "loop"]),
        ("floating.urdf", ["floating.urdf", "'free'", "floating"]),
        ("massless_link.urdf", ["massless_link.urdf", "'elbow_housing'", "'j1'", "inertia"]),
        ("negative_mass.urdf", ["negative_mass.urdf", "'heavy_link'", "-2"]),
        ("not_psd.urdf", ["not_psd.urdf", "'odd_link'", "positive semidefinite"]),
        ("triangle.urdf", ["triangle.urdf", "'flat_link'", "triangle"]),
    ],
)
def test_bad_urdf(file, words):
    with pytest.raises(ModelError) as info:
        load_robot(bad(file))
    for word in words:
        assert word in str(info.value)


def test_missing_file():
    with pytest.raises(InputError, match="nowhere.urdf"):
        load_robot(bad("nowhere.urdf"))


def test_directory_is_not_a_urdf():
    with pytest.raises(InputError, match="not a file"):
        load_robot(URDF_DIR)


def test_unknown_example_robot():
    with pytest.raises(InputError) as info:
        load_robot("ur55")
    message = str(info.value)
    assert "'ur55'" in message
    for known in ("ur5", "panda"):
        assert re.search(rf"\b{known}\b", message)


def test_floating_example_robot():
    with pytest.raises(ModelError, match="floating base"):
        load_robot("solo12")


def test_unknown_payload_frame():
    with pytest.raises(FrameNotFound) as info:
        load_robot(SEED_URDF, "flange")
    assert info.value.name == "flange"
    assert "tool" in info.value.available and "link3" in info.value.available
    assert "'flange'" in str(info.value) and "tool" in str(info.value)
    assert isinstance(info.value, LoadcapError)


def test_payload_frame_fixed_to_the_base():
    with pytest.raises(InputError, match="'base_link'.*fixed to the base"):
        load_robot(SEED_URDF, "base_link")


def test_unknown_locked_joint():
    with pytest.raises(InputError) as info:
        load_robot("panda", "panda_hand_tcp", ["panda_finger_joint3"])
    assert "'panda_finger_joint3'" in str(info.value)
    assert "panda_finger_joint1" in str(info.value)


def test_locked_joint_value_must_be_a_number():
    with pytest.raises(InputError, match="'slide'"):
        load_robot(bad("rcp3.urdf"), "tool", {"slide": "half"})
    with pytest.raises(InputError, match="'slide'"):
        load_robot(bad("rcp3.urdf"), "tool", {"slide": float("nan")})


def test_branching_chain_asks_to_lock_joints():
    with pytest.raises(ModelError) as info:
        load_robot("panda", "panda_hand_tcp")
    message = str(info.value)
    assert "panda_finger_joint1" in message and "panda_finger_joint2" in message
    assert "locked_joints" in message


def test_everything_locked():
    with pytest.raises(ModelError, match="no moving joint"):
        load_robot(SEED_URDF, "tool", ["joint1", "joint2", "joint3"])


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"velocity_limits": [1, 2]}, "velocity_limits"),
        ({"effort_limits": [1, 2, 3, 4]}, "effort_limits"),
        ({"position_limits": ([0, 0, 0], [1, 1])}, "position_limits upper"),
        ({"position_limits": ([0, 0, 0],)}, "position_limits"),
        ({"effort_limits": "big"}, "effort_limits"),
    ],
)
def test_limits_of_the_wrong_length(kwargs, word):
    with pytest.raises(InputError, match=word):
        load_robot(SEED_URDF, "tool", **kwargs)


def test_bad_limits_are_reported():
    robot = load_robot(bad("bad_limits.urdf"), "l4")
    assert robot.joint_kinds == ["revolute", "revolute", "continuous", "prismatic"]
    problems = robot.limit_problems
    joined = "\n".join(problems)
    assert any("'j1'" in p and "effort" in p for p in problems), joined
    assert any("'j2'" in p and "velocity" in p for p in problems), joined
    assert any("'j3'" in p and "effort" in p for p in problems), joined
    assert any("'j3'" in p and "velocity" in p for p in problems), joined
    assert any("'j4'" in p and "effort" in p and "missing" in p for p in problems), joined
    assert not any("'j1'" in p and "velocity" in p for p in problems), joined
    assert not any("'j4'" in p and "velocity" in p for p in problems), joined
    assert len(problems) == 5, joined
    with pytest.raises(LimitError) as info:
        require_limits(robot, ["effort"])
    for joint in ("'j1'", "'j3'", "'j4'"):
        assert joint in str(info.value)
    assert "'j2'" not in str(info.value)
    assert "effort_limits=" in str(info.value)


def test_explicit_limits_fix_bad_limits():
    robot = load_robot(
        bad("bad_limits.urdf"), "l4", effort_limits=[1, 2, 3, 4], velocity_limits=[1, 1, 1, 1]
    )
    assert robot.limit_problems == []
    np.testing.assert_array_equal(robot.limits.effort, [1, 2, 3, 4])
    # the continuous joint j3 keeps its unbounded range, the others their URDF ranges
    assert robot.limits.lower[2] == -np.inf and robot.limits.upper[2] == np.inf
    np.testing.assert_array_equal(robot.limits.upper[[0, 1, 3]], [1, 1, 0.2])


def test_robot_checks_its_payload_frame(seed_robot):
    kwargs = dict(
        name="x",
        urdf_path=seed_robot.urdf_path,
        model=seed_robot.model,
        joint_names=seed_robot.joint_names,
        joint_kinds=seed_robot.joint_kinds,
        limits=seed_robot.limits,
    )
    with pytest.raises(FrameNotFound, match="flange"):
        Robot(payload_frame="flange", **kwargs)
    assert Robot(payload_frame="link3", **kwargs).payload_joint_id == 3


@pytest.mark.parametrize(
    "mass, inertia, word",
    [
        (-1.0, np.eye(3), "negative"),
        (float("nan"), np.eye(3), "negative or not finite"),
        (1.0, np.diag([1.0, -1.0, 1.0]), "positive semidefinite"),
        (1.0, np.diag([1.0, 1.0, 2.5]), "triangle"),
        (1.0, np.array([[1.0, 0.5, 0], [0.0, 1, 0], [0, 0, 1]]), "symmetric"),
        (1.0, np.full((3, 3), np.inf), "finite"),
    ],
)
def test_check_inertia(mass, inertia, word):
    with pytest.raises(ModelError, match=word):
        check_inertia(mass, inertia, "body")


def test_check_inertia_accepts_edge_cases():
    check_inertia(0.0, np.zeros((3, 3)), "point")
    check_inertia(2.0, np.diag([1.0, 1.0, 2.0]), "thin disc")  # triangle inequality, equality
    check_inertia(2.0, np.diag([0.0, 1.0, 1.0]), "thin rod")


RCP3 = (URDF_DIR / "rcp3.urdf").read_text()


@pytest.mark.parametrize(
    "old, new, words",
    [
        ('type="prismatic"', 'type="screw"', ["'slide'", "'screw'"]),
        ('<link name="tool"/>', '<link name="tool"/><link name="upper"/>', ["'upper'", "twice"]),
        ('<link name="tool"/>', '<link name="tool"/><link name="stray"/>', ["'stray'", "root"]),
        ('<mass value="2"/>', "", ["'fore'", "<mass>"]),
        ('<mass value="2"/>', '<mass value="two"/>', ["'fore'", "'two'"]),
        ('ixx="0.02"', 'ixx="big"', ["'fore'", "ixx"]),
        ('effort="20"', 'effort="lots"', ["'wrist'", "effort"]),
        ('xyz="0 1 0"', 'xyz="0 0 0"', ["'wrist'", "zero"]),
        ('xyz="0.3 0 0"', 'xyz="0.3 0"', ["'slide'", "xyz"]),
        ('<child link="fore"/>', '<child link="forearm"/>', ["'wrist'", "'forearm'"]),
    ],
)
def test_more_bad_urdfs(tmp_path, old, new, words):
    assert old in RCP3
    path = tmp_path / "broken.urdf"
    path.write_text(RCP3.replace(old, new, 1))
    with pytest.raises(ModelError) as info:
        load_robot(path, "tool")
    for word in ["broken.urdf", *words]:
        assert word in str(info.value)


def test_patched_urdf_builds_the_same_model(tmp_path):
    """Filling in an absent effort changes nothing but that limit."""
    path = tmp_path / "no_effort.urdf"
    path.write_text(RCP3.replace('effort="100" ', ""))
    patched = load_robot(path, "tool")
    original = load_robot(URDF_DIR / "rcp3.urdf", "tool")
    assert patched.limit_problems == ["joint 'slide' has effort limit missing (not in the URDF)"]
    for j in range(1, original.model.njoints):
        assert patched.model.inertias[j] == original.model.inertias[j]
        assert patched.model.jointPlacements[j] == original.model.jointPlacements[j]
    assert patched.payload_placement == original.payload_placement
    fixed = load_robot(path, "tool", effort_limits=[40, 20, 100])
    assert fixed.limit_problems == [] and fixed.limits == original.limits


# --------------------------------------------------------------------------------------
# example-robot-data loaders that name another robot's URDF (issue 9, item 2)
# --------------------------------------------------------------------------------------


def _robot_element_name(path) -> str | None:
    return ET.parse(path).getroot().get("name")


def test_ur3_loads_the_ur3_description():
    # example-robot-data 5.0.0 registers UR5Loader (ur5_robot.urdf) under "ur3"
    from example_robot_data.robots_loader import ROBOTS

    ur3 = load_robot("ur3", "tool0")
    ur5 = load_robot("ur5", "tool0")
    assert _robot_element_name(ur3.urdf_path) == "ur3"
    assert ur3.urdf_path != ur5.urdf_path
    assert ur3.name == "ur3"
    if ROBOTS["ur3"].urdf_filename == "ur5_robot.urdf":  # the loader's bug is still there
        assert "ur5_robot.urdf" in ur3.note and ur3.urdf_path.name in ur3.note
    # the UR3 is the lighter arm: its links weigh less than the UR5's
    mass = [sum(r.model.inertias[j].mass for j in range(1, r.model.njoints)) for r in (ur3, ur5)]
    assert mass[0] < 0.7 * mass[1]
    assert ur5.note == ""


def test_a_loader_of_another_robot_without_its_own_file_is_refused(monkeypatch):
    from example_robot_data.robots_loader import ROBOTS

    monkeypatch.setitem(ROBOTS, "ur7", ROBOTS["ur5"])  # no ur7 URDF is installed
    with pytest.raises(ModelError) as info:
        load_robot("ur7", "tool0")
    message = str(info.value)
    for word in ("'ur7'", "ur5_robot.urdf", "ur5", "--urdf"):
        assert word in message


def test_loaders_of_variants_are_not_taken_for_another_robot():
    from loadcap.robot import example_robot

    for name in ("ur5", "ur10_limited", "ur3_gripper", "panda_collision", "double_pendulum"):
        found = example_robot(name)
        assert found.note == "" and found.problem == "", (name, found)
        assert found.urdf_path is not None and found.urdf_path.is_file()


# --------------------------------------------------------------------------------------
# frame names shared by two frames, and the default payload frame (issue 9, item 6)
# --------------------------------------------------------------------------------------


def test_a_frame_name_of_a_link_and_a_fixed_joint_is_the_link():
    # z1.urdf has a link and a fixed joint both named gripperStator (two Pinocchio frames)
    robot = load_robot("z1", "gripperStator", {"jointGripper": 0.0})
    frames = [f for f in robot.model.frames if f.name == "gripperStator"]
    assert len(frames) == 2
    chosen = robot.model.frames[robot.payload_frame_id]
    assert chosen.name == "gripperStator" and chosen.type == pin.FrameType.BODY
    assert all(f.placement == chosen.placement for f in frames)
    assert robot.frame_id("gripperStator") == robot.payload_frame_id


def test_a_frame_name_at_two_places_is_refused():
    from loadcap.robot import find_frame

    model = load_robot(SEED_URDF, "tool").model.copy()
    # Pinocchio keeps one frame of a name and type: an operational and a sensor frame
    for joint, x, kind in ((2, 0.1, pin.FrameType.OP_FRAME), (3, 0.2, pin.FrameType.SENSOR)):
        placement = pin.SE3(np.eye(3), np.array([x, 0.0, 0.0]))
        model.addFrame(pin.Frame("marker", joint, 0, placement, kind))
    assert sum(f.name == "marker" for f in model.frames) == 2
    with pytest.raises(InputError) as info:
        find_frame(model, "marker", "payload frame")
    message = str(info.value)
    for word in (
        "'marker'",
        "2 frames",
        "OP_FRAME",
        "SENSOR",
        "'joint2'",
        "'joint3'",
        "0.1",
        "0.2",
    ):
        assert word in message
    assert isinstance(find_frame(model, "tool"), int)


def test_default_frame_needs_a_single_tip():
    with pytest.raises(InputError) as info:  # the Kinova's hand: an end effector, two fingers
        load_robot("kinova")
    message = str(info.value)
    for word in ("3 frames", "j2s6s200_end_effector", "finger_tip_1", "finger_tip_2", "--frame"):
        assert word in message
    with pytest.raises(InputError) as info:  # the double pendulum's last frame: the elbow
        load_robot("double_pendulum")
    for word in ("'link2'", "'joint2'", "axis", "--frame", "link1"):
        assert word in str(info.value)
    # an explicit choice is taken as given
    assert load_robot("double_pendulum", "link2").payload_frame == "link2"
    assert load_robot("kinova", "j2s6s200_end_effector").payload_frame == "j2s6s200_end_effector"


def test_tips_at_one_place_are_one_tip():
    from loadcap.robot import tip_frames

    ur5 = load_robot("ur5", "tool0")
    assert tip_frames(ur5.model) == [["ee_link", "tool0"]]
    ee, tool = (ur5.model.frames[ur5.frame_id(n)] for n in ("ee_link", "tool0"))
    np.testing.assert_array_equal(ee.placement.translation, tool.placement.translation)
