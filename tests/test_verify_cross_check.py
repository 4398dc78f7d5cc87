"""The Rodrigues-Lagrange cross-check on tips written as point masses (issue 9, item 4).

example-robot-data writes the Talos arm's, Baxter's and SO-101's tip links as a mass with a
zero inertia tensor (``wrist_left_ft_link`` 0.1 kg, ``left_gripper`` 1e-4 kg,
``gripper_frame_link`` 1e-9 kg).  Pinocchio takes them; the Rodrigues-Lagrange reader
refused them as "not positive definite", so the verification's cross-check was skipped
and the summary said nothing.  ``tests/urdf/massless_tip.urdf`` is such a tip.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from conftest import URDF_DIR

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel
from loadcap.errors import ModelError

TIP = URDF_DIR / "massless_tip.urdf"
solve_module = importlib.import_module("loadcap.solve")  # loadcap.solve is the function


def _task():
    robot = loadcap.load_robot(TIP, "tool")
    return loadcap.make_task(robot, [0.0, 0.3, 0.2], [1.0, -0.2, 0.4], 1.0)


def test_point_mass_tip_builds_and_matches_pinocchio():
    task = _task()
    hand, why = solve_module.hand_model_for(task)
    assert why == "" and isinstance(hand, RodriguesLagrangeModel)
    dyn = PinocchioDynamics(task.robot, task.payload)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 3)
        v = rng.uniform(-2.0, 2.0, 3)
        a = rng.uniform(-5.0, 5.0, 3)
        for m in (0.0, 3.0):
            ref = dyn.inverse_dynamics(q, v, a, m)
            got = hand.inverse_dynamics(q, v, a, m)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_negative_principal_moment_is_still_refused(tmp_path):
    text = TIP.read_text().replace(
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>\n'
        '  <link name="flange"/>',
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="-0.01" iyz="0" izz="0.01"/></inertial></link>\n'
        '  <link name="flange"/>',
    )
    assert text != TIP.read_text()
    path = tmp_path / "negative.urdf"
    path.write_text(text)
    with pytest.raises(ModelError, match="'wrist'.*negative principal moment"):
        RodriguesLagrangeModel.from_urdf(path, payload_frame="tool")


def test_solve_cross_checks_the_point_mass_tip():
    result = loadcap.solve(_task(), nodes=20)
    v = result.verification
    assert v, result.message
    assert "cross_check_unavailable" not in v
    assert v["correction_rl_max"] is not None and v["model_discrepancy"] < 1e-9
    assert "correction torques (R-L model vs LP)" in result.summary()


def test_summary_says_when_the_cross_check_could_not_run(monkeypatch):
    def refuse(task):
        raise ModelError("link 'x' cannot be read")

    monkeypatch.setattr(solve_module, "hand_model", refuse)
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    result = loadcap.solve(loadcap.make_task(robot, [0.0], [1.0], 1.0), nodes=20)
    assert result.verification["cross_check_unavailable"] == "link 'x' cannot be read"
    assert result.verification["correction_rl_max"] is None
    text = result.summary()
    assert "R-L model): not computed" in text and "link 'x' cannot be read" in text
