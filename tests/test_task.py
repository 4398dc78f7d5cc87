"""Task files: the shipped tasks read as written, every key checked, units honoured, round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT, SEED_URDF, URDF_DIR

from loadcap import (
    BoxActuators,
    InputError,
    LinearTorqueSpeed,
    SolverSettings,
    load_task,
    task_from_dict,
)
from loadcap.settings import MAX_NODES

ROBOTS = ROOT / "robots"
RCP3 = URDF_DIR / "rcp3.urdf"

#: the seed task with every table present, the URDF given by absolute path
SEED_TEXT = """\
name = "seed copy"
description = "test"

[robot]
urdf = "{urdf}"
payload_frame = "tool"
{robot_extra}

[payload]
com_offset_m = [0.0, 0.0, 0.0]
{payload_extra}

[actuators]
model = "linear"
stall_torque = [500.0, 1000.0, 400.0]
no_load_speed = [3.0, 3.0, 4.0]
{actuators_extra}

[motion]
{start}
goal_deg = [0.0, 0.0, 0.0]
duration_s = {duration}
{motion_extra}

[solver]
nodes = {nodes}
{solver_extra}
{top_extra}
"""


def seed_text(**changes) -> str:
    values = {
        "urdf": SEED_URDF.as_posix(),
        "start": "start_deg = [0.0, 30.0, 30.0]",
        "duration": "0.65",
        "nodes": "100",
        "robot_extra": "",
        "payload_extra": "",
        "actuators_extra": "",
        "motion_extra": "",
        "solver_extra": "",
        "top_extra": "",
    }
    values.update(changes)
    return SEED_TEXT.format(**values)


def write_task(tmp_path, text: str, name: str = "task.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def load_seed(tmp_path, **changes):
    return load_task(write_task(tmp_path, seed_text(**changes)))


# ------------------------------------------------------------------ shipped tasks


def test_seed_task_is_the_digest():
    task = load_task(ROBOTS / "yang3dof.toml")
    assert task.name == "yang3dof"
    assert task.robot.joint_names == ["joint1", "joint2", "joint3"]
    assert task.robot.payload_frame == "tool"
    np.testing.assert_array_equal(task.start, np.radians([0.0, 30.0, 30.0]))
    np.testing.assert_array_equal(task.goal, np.zeros(3))
    np.testing.assert_array_equal(task.start_velocity, np.zeros(3))
    np.testing.assert_array_equal(task.goal_velocity, np.zeros(3))
    assert task.duration == 0.65
    assert isinstance(task.actuators, LinearTorqueSpeed)
    np.testing.assert_array_equal(task.actuators.stall_torque, [500.0, 1000.0, 400.0])
    np.testing.assert_array_equal(task.actuators.no_load_speed, [3.0, 3.0, 4.0])
    assert task.actuators.peak_torque is None
    np.testing.assert_array_equal(task.payload.com_offset, np.zeros(3))
    assert task.settings.scheme == "trapezoid"
    assert task.settings.terminal == "hard"


def test_ur5_task_uses_the_urdf_box_limits():
    task = load_task(ROBOTS / "ur5.toml")
    assert task.robot.nv == 6
    assert task.robot.payload_frame == "tool0"
    np.testing.assert_allclose(task.start, np.radians([0.0, -100.0, 100.0, -90.0, -90.0, 0.0]))
    np.testing.assert_allclose(task.goal, np.radians([90.0, -80.0, 80.0, -90.0, -90.0, 0.0]))
    assert isinstance(task.actuators, BoxActuators)
    np.testing.assert_array_equal(task.actuators.effort, task.robot.limits.effort)
    np.testing.assert_array_equal(task.actuators.velocity, task.robot.limits.velocity)
    assert 0 < task.duration < 10


def test_panda_task_locks_the_fingers():
    task = load_task(ROBOTS / "panda.toml")
    assert task.robot.nv == 7
    assert set(task.robot.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert all(name.startswith("panda_joint") for name in task.robot.joint_names)
    assert not any("finger" in name for name in task.robot.joint_names)
    assert isinstance(task.actuators, BoxActuators)
    np.testing.assert_array_equal(task.actuators.effort, [87.0] * 4 + [12.0] * 3)


# ------------------------------------------------------------------ unknown keys


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ("top_extra", "colour"),
        ("robot_extra", "payload_frme"),
        ("payload_extra", "mass_kg"),
        ("actuators_extra", "stall_torq"),
        ("motion_extra", "durations"),
        ("solver_extra", "nodez"),
    ],
)
def test_unknown_key_at_every_level_is_named(tmp_path, table, key):
    # a top-level key must come before the first table header
    text = seed_text()
    if table == "top_extra":
        text = f'{key} = "blue"\n' + text
    else:
        text = seed_text(**{table: f"{key} = 1"})
    with pytest.raises(InputError, match=key):
        load_task(write_task(tmp_path, text))


def test_unknown_top_level_table_is_named(tmp_path):
    with pytest.raises(InputError, match="moton"):
        load_seed(tmp_path, top_extra="[moton]\nduration_s = 1.0")


# ------------------------------------------------------------------ units


def test_start_deg_and_start_rad_agree(tmp_path):
    by_deg = load_seed(tmp_path, start="start_deg = [10.0, 30.0, -45.0]")
    rad = ", ".join(repr(float(x)) for x in np.radians([10.0, 30.0, -45.0]))
    by_rad = load_seed(tmp_path, start=f"start_rad = [{rad}]")
    np.testing.assert_allclose(by_deg.start, by_rad.start, rtol=0, atol=1e-15)
    np.testing.assert_allclose(by_deg.start, [math.pi / 18, math.pi / 6, -math.pi / 4])


def test_both_units_given_is_an_error(tmp_path):
    text = "start_deg = [0.0, 30.0, 30.0]\nstart_rad = [0.0, 0.5, 0.5]"
    with pytest.raises(InputError, match="start_deg.*start_rad"):
        load_seed(tmp_path, start=text)


def test_angles_without_unit_are_refused(tmp_path):
    with pytest.raises(InputError, match="'start'"):
        load_seed(tmp_path, start="start = [0.0, 30.0, 30.0]")


def test_missing_start_asks_for_a_unit(tmp_path):
    with pytest.raises(InputError, match="start_deg or start_rad"):
        load_seed(tmp_path, start="")


def test_velocities_in_degrees_per_second(tmp_path):
    task = load_seed(tmp_path, motion_extra="start_velocity_deg_s = [0.0, 0.0, 10.0]")
    np.testing.assert_allclose(task.start_velocity, [0.0, 0.0, math.radians(10.0)])


RCP3_TEXT = """\
[robot]
urdf = "{urdf}"
payload_frame = "tool"

[motion]
start_deg = [10.0, 200.0, 0.2]
goal_deg = [-30.0, 0.0, -0.05]
duration_s = 1.0
"""


def test_prismatic_joint_is_not_converted_from_degrees(tmp_path):
    path = write_task(tmp_path, RCP3_TEXT.format(urdf=RCP3.as_posix()))
    task = load_task(path)
    assert task.robot.joint_kinds == ["revolute", "continuous", "prismatic"]
    assert task.robot.joint_names == ["shoulder", "wrist", "slide"]
    np.testing.assert_allclose(task.start, [math.radians(10.0), math.radians(200.0), 0.2])
    np.testing.assert_allclose(task.goal, [math.radians(-30.0), 0.0, -0.05])
    # the default actuators are the URDF's box limits
    np.testing.assert_array_equal(task.actuators.effort, [40.0, 20.0, 100.0])


def test_prismatic_range_is_checked_in_metres(tmp_path):
    # 0.5 m is outside the slide's [-0.1, 0.3] m; 0.5 "degrees" converted would pass
    text = RCP3_TEXT.format(urdf=RCP3.as_posix()).replace("0.2]", "0.5]")
    with pytest.raises(InputError, match="slide"):
        load_task(write_task(tmp_path, text))


# ------------------------------------------------------------------ bad values


@pytest.mark.parametrize(
    ("changes", "fragments"),
    [
        ({"start": "start_deg = [0.0, 30.0]"}, ("start_deg", "expected 3", "got 2")),
        ({"start": "start_deg = [0.0, -10.0, 30.0]"}, ("start", "joint2", "outside")),
        ({"start": 'start_deg = [0.0, "x", 30.0]'}, ("start_deg", "'x'")),
        ({"duration": "0.0"}, ("duration_s", "0.0")),
        ({"duration": "-1.0"}, ("duration_s", "-1.0")),
        ({"duration": "nan"}, ("duration_s", "nan")),
        ({"duration": "1e9"}, ("duration_s", "1e+09")),
        ({"duration": '"long"'}, ("duration_s", "long")),
        ({"nodes": "1"}, ("nodes", "1")),
        ({"nodes": str(MAX_NODES + 1)}, ("nodes", str(MAX_NODES + 1))),
        ({"nodes": "50.5"}, ("nodes", "50.5")),
        ({"solver_extra": 'scheme = "rk4"'}, ("scheme", "rk4")),
        ({"urdf": "no/such/arm.urdf"}, ("urdf", "no/such/arm.urdf")),
        ({"robot_extra": "locked_joints = { elbow = 0.0 }"}, ("elbow",)),
        ({"actuators_extra": "peak_torque = [1.0, 2.0]"}, ("peak_torque", "2")),
    ],
)
def test_bad_values_are_named(tmp_path, changes, fragments):
    with pytest.raises(InputError) as info:
        load_seed(tmp_path, **changes)
    for fragment in fragments:
        assert fragment in str(info.value)


def test_payload_frame_not_on_the_chain(tmp_path):
    text = seed_text().replace('payload_frame = "tool"', 'payload_frame = "universe"')
    with pytest.raises(InputError, match="'universe'.*not on the moved chain"):
        load_task(write_task(tmp_path, text))


def test_unknown_payload_frame_lists_the_frames(tmp_path):
    from loadcap import FrameNotFound

    text = seed_text().replace('payload_frame = "tool"', 'payload_frame = "gripper"')
    with pytest.raises(FrameNotFound, match="'gripper'.*tool"):
        load_task(write_task(tmp_path, text))


def test_not_toml(tmp_path):
    path = write_task(tmp_path, "[robot\nurdf = 1\n", "broken.toml")
    with pytest.raises(InputError, match="broken.toml: not a valid TOML"):
        load_task(path)


def test_missing_task_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_task(tmp_path / "nothing.toml")


def test_unknown_robot_name(tmp_path):
    text = seed_text().replace(f'urdf = "{SEED_URDF.as_posix()}"', 'name = "ur55"')
    with pytest.raises(InputError, match="'ur55'"):
        load_task(write_task(tmp_path, text))


def test_relative_urdf_is_relative_to_the_file(tmp_path):
    (tmp_path / "arm").mkdir()
    (tmp_path / "arm" / "seed.urdf").write_text(SEED_URDF.read_text())
    task = load_seed(tmp_path, urdf="arm/seed.urdf")
    assert task.robot.urdf_path == (tmp_path / "arm" / "seed.urdf").resolve()


# ------------------------------------------------------------------ round trip


def _same_task(a, b) -> None:
    np.testing.assert_array_equal(a.start, b.start)
    np.testing.assert_array_equal(a.goal, b.goal)
    np.testing.assert_array_equal(a.start_velocity, b.start_velocity)
    np.testing.assert_array_equal(a.goal_velocity, b.goal_velocity)
    assert a.duration == b.duration
    assert a.actuators.to_dict() == b.actuators.to_dict()
    assert a.settings == b.settings
    assert a.payload == b.payload
    assert a.robot.joint_names == b.robot.joint_names
    assert a.robot.payload_frame == b.robot.payload_frame
    assert a.robot.locked_joints == b.robot.locked_joints
    assert a.name == b.name


@pytest.mark.parametrize("name", ["yang3dof", "ur5", "panda"])
def test_to_dict_round_trip(name):
    task = load_task(ROBOTS / f"{name}.toml")
    _same_task(task, task_from_dict(task.to_dict()))


def test_to_dict_round_trip_with_a_prismatic_joint_and_settings(tmp_path):
    task = load_task(write_task(tmp_path, RCP3_TEXT.format(urdf=RCP3.as_posix())))
    task = task.with_settings(nodes=37, scheme="euler", terminal="soft", time_limit_s=5.0)
    again = task_from_dict(task.to_dict())
    _same_task(task, again)
    assert again.settings.nodes == 37 and again.settings.time_limit_s == 5.0


def test_with_settings_keeps_the_motion_and_checks_names():
    task = load_task(ROBOTS / "yang3dof.toml")
    changed = task.with_settings(nodes=40, duration=0.8)
    assert changed.settings.nodes == 40 and changed.duration == 0.8
    np.testing.assert_array_equal(changed.start, task.start)
    assert task.settings == SolverSettings(nodes=100)  # the original is untouched
    with pytest.raises(InputError, match="nodez"):
        task.with_settings(nodez=40)
