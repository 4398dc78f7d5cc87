"""PinocchioDynamics: the payload split against an independently loaded model, and the
linearisation against central finite differences.

Reference: the URDF built straight with ``pin.buildModelFromUrdf`` (fingers locked with
``pin.buildReducedModel`` for the Panda), the payload's ``pin.Inertia`` built here from its
definition and added to the body of the payload frame's parent joint through
``frame.placement.act``, and ``pin.rnea`` on that model.

Tolerances
----------
* split and inverse dynamics vs the reference: 1e-9 relative to max(1, |tau|_inf).
* linearise vs central differences, step 1e-6 (rad, rad/s, rad/s^2; m for the slide):
  1e-7 relative to max(1, |derivative|_inf); the truncation error is O(h^2 |tau'''|)
  and the rounding error O(eps |tau| / h) ~ 1e-8 of |tau|.  Measured: split ~1e-15,
  derivatives <= 5e-9 on all four robots.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import CASES, random_state, reference_configuration, reference_model

from loadcap.dynamics.pinocchio_ import Linearisation, PinocchioDynamics
from loadcap.errors import InputError
from loadcap.payload import Payload

ROBOTS = ["seed", "ur5", "panda", "rcp3"]
BOX = (0.1, 0.2, 0.3)
BOX_COM = (0.05, -0.02, 0.1)
_R = pin.utils.rpyToMatrix(0.4, -0.3, 1.2)
TILTED = _R @ np.diag([0.002, 0.003, 0.004]) @ _R.T  # kg m^2 for a 1 kg body


def payload_cases():
    """name -> (Payload, function mass -> the pin.Inertia it must be, built here)."""
    return {
        "point": (Payload(), lambda m: pin.Inertia(m, np.zeros(3), np.zeros((3, 3)))),
        "offset": (
            Payload.point((0.05, -0.1, 0.2)),
            lambda m: pin.Inertia(m, np.array([0.05, -0.1, 0.2]), np.zeros((3, 3))),
        ),
        "box": (
            Payload.box(BOX, BOX_COM),
            lambda m: pin.Inertia(m, np.array(BOX_COM), pin.Inertia.FromBox(m, *BOX).inertia),
        ),
        "tilted": (
            Payload.from_inertia(1.0, TILTED, (0.0, 0.03, -0.02)),
            lambda m: pin.Inertia(m, np.array([0.0, 0.03, -0.02]), m * TILTED),
        ),
    }


def reference_loaded(name: str, body: pin.Inertia) -> pin.Model:
    """The reference model with ``body`` (in the payload frame) added to its parent body."""
    case = CASES[name]
    model = reference_model(case)
    frame = model.frames[model.getFrameId(case.payload_frame)]
    j = frame.parentJoint
    model.inertias[j] = model.inertias[j] + frame.placement.act(body)
    return model


def rel_error(x, reference) -> float:
    return float(np.abs(np.asarray(x) - reference).max() / max(1.0, np.abs(reference).max()))


def states(robot, rng, count):
    return [
        np.array(x) for x in zip(*(random_state(robot, rng) for _ in range(count)), strict=True)
    ]


@pytest.mark.parametrize("payload_name", ["point", "offset", "box", "tilted"])
@pytest.mark.parametrize("name", ROBOTS)
def test_split_equals_rnea_with_the_payload(robots, rng, name, payload_name):
    robot = robots[name]
    payload, body_of = payload_cases()[payload_name]
    dyn = PinocchioDynamics(robot, payload)
    q, v, a = states(robot, rng, 8)
    tau_robot, w = dyn.split(q, v, a)
    assert tau_robot.shape == w.shape == (8, robot.nv)
    bare = reference_model(CASES[name])
    bare_data = bare.createData()
    worst = 0.0
    for m in (0.5, 7.3, 40.0):
        model = reference_loaded(name, body_of(m))
        data = model.createData()
        tau_id = dyn.inverse_dynamics(q, v, a, m)
        for k in range(q.shape[0]):
            qk = reference_configuration(model, q[k])
            ref = pin.rnea(model, data, qk, v[k], a[k])
            worst = max(worst, rel_error(tau_robot[k] + m * w[k], ref))
            worst = max(worst, rel_error(tau_id[k], ref))
            if m == 0.5:
                ref_bare = pin.rnea(bare, bare_data, qk, v[k], a[k])
                worst = max(worst, rel_error(tau_robot[k], ref_bare))
    assert worst < 1e-9


@pytest.mark.parametrize("name", ROBOTS)
def test_w_is_the_torque_of_one_kilogram(robots, rng, name):
    """w = d tau / d m, and tau is affine in m: a three-point check away from the data."""
    robot = robots[name]
    dyn = PinocchioDynamics(robot, Payload.box(BOX, BOX_COM))
    q, v, a = states(robot, rng, 5)
    _, w = dyn.split(q, v, a)
    t0, t1, t3 = (dyn.inverse_dynamics(q, v, a, m) for m in (0.0, 1.0, 3.0))
    assert rel_error(t1 - t0, w) < 1e-9
    assert rel_error(t3 - t0, 3 * w) < 1e-9


@pytest.mark.parametrize("name", ROBOTS)
def test_linearise_against_finite_differences(robots, rng, name):
    robot = robots[name]
    dyn = PinocchioDynamics(robot, Payload.box(BOX, BOX_COM))
    m, h, n = 6.0, 1e-6, robot.nv
    q, v, a = states(robot, rng, 3)
    lin = dyn.linearise(q, v, a, m)
    assert isinstance(lin, Linearisation)
    assert lin.dtau_dq.shape == lin.dtau_dv.shape == lin.dtau_da.shape == (3, n, n)
    np.testing.assert_allclose(lin.tau, dyn.inverse_dynamics(q, v, a, m), rtol=0, atol=1e-9)
    np.testing.assert_allclose(lin.w, dyn.split(q, v, a)[1], rtol=0, atol=1e-12)
    worst = {"q": 0.0, "v": 0.0, "a": 0.0}
    for k in range(3):
        for which, analytic in (("q", lin.dtau_dq), ("v", lin.dtau_dv), ("a", lin.dtau_da)):
            fd = np.empty((n, n))
            for j in range(n):
                step = np.zeros(n)
                step[j] = h
                args_p = [q[k], v[k], a[k]]
                args_m = [q[k], v[k], a[k]]
                i = "qva".index(which)
                args_p[i] = args_p[i] + step
                args_m[i] = args_m[i] - step
                fd[:, j] = (dyn.inverse_dynamics(*args_p, m) - dyn.inverse_dynamics(*args_m, m)) / (
                    2 * h
                )
            worst[which] = max(worst[which], rel_error(analytic[k], fd))
    assert max(worst.values()) < 1e-7, worst


@pytest.mark.parametrize("name", ["seed", "rcp3"])
def test_consistency_of_the_other_quantities(robots, rng, name):
    robot = robots[name]
    dyn = PinocchioDynamics(robot, Payload.box(BOX, BOX_COM))
    m = 4.0
    zero = np.zeros(robot.nv)
    for _ in range(5):
        q, v, a = random_state(robot, rng)
        tau = dyn.inverse_dynamics(q, v, a, m)
        assert tau.shape == (robot.nv,)
        M = dyn.mass_matrix(q, m)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        g = dyn.gravity_torque(q, m)
        c = dyn.coriolis(q, v, m)
        assert rel_error(g, dyn.inverse_dynamics(q, zero, zero, m)) < 1e-12
        assert rel_error(c, dyn.inverse_dynamics(q, v, zero, m) - g) < 1e-12
        assert rel_error(M @ a + c + g, tau) < 1e-12
        assert rel_error(dyn.forward_dynamics(q, v, tau, m), a) < 1e-9
        assert rel_error(dyn.linearise(q, v, a, m).dtau_da[0], M) < 1e-12


def test_the_robot_model_is_never_changed(robots, rng):
    robot = robots["ur5"]
    j = robot.payload_joint_id
    before = robot.model.inertias[j].copy()
    dyn = PinocchioDynamics(robot, Payload.box(BOX, BOX_COM))
    q, v, a = random_state(robot, rng)
    bare = dyn.inverse_dynamics(q, v, a, 0.0)
    dyn.inverse_dynamics(q, v, a, 10.0)
    dyn.linearise(q, v, a, 12.0)
    loaded = dyn.loaded_model(3.0)
    assert robot.model.inertias[j] == before
    np.testing.assert_array_equal(dyn.inverse_dynamics(q, v, a, 0.0), bare)
    # the copy carries exactly the payload
    added = loaded.inertias[j].toDynamicParameters() - before.toDynamicParameters()
    expected = robot.payload_placement.act(Payload.box(BOX, BOX_COM).inertia(3.0))
    np.testing.assert_allclose(added, expected.toDynamicParameters(), rtol=0, atol=1e-12)
    loaded.inertias[j] = pin.Inertia.Zero()  # a copy: changing it changes nothing here
    np.testing.assert_array_equal(dyn.inverse_dynamics(q, v, a, 0.0), bare)


def test_negative_mass_is_linear_too(robots, rng):
    """The linearisation may be evaluated at a negative trial mass: tau stays affine."""
    robot = robots["seed"]
    dyn = PinocchioDynamics(robot, Payload.box(BOX, BOX_COM))
    q, v, a = states(robot, rng, 4)
    tau_robot, w = dyn.split(q, v, a)
    assert rel_error(dyn.inverse_dynamics(q, v, a, -2.0), tau_robot - 2.0 * w) < 1e-9


def test_one_node_and_many(robots, rng):
    robot = robots["rcp3"]
    dyn = PinocchioDynamics(robot)
    q, v, a = states(robot, rng, 4)
    many = dyn.inverse_dynamics(q, v, a, 2.0)
    for k in range(4):
        np.testing.assert_array_equal(dyn.inverse_dynamics(q[k], v[k], a[k], 2.0), many[k])
    tau_robot, w = dyn.split(q[0], v[0], a[0])
    assert tau_robot.shape == w.shape == (1, robot.nv)


@pytest.mark.parametrize(
    "shapes",
    [((4, 3), (4, 3), (4, 2)), ((4, 3), (3, 3), (4, 3)), ((6,), (6,), (6,)), ((2, 2, 3),) * 3],
)
def test_bad_shapes(robots, shapes):
    dyn = PinocchioDynamics(robots["seed"])
    q, v, a = (np.zeros(s) for s in shapes)
    with pytest.raises(InputError):
        dyn.inverse_dynamics(q, v, a)
    with pytest.raises(InputError):
        dyn.split(q, v, a)
    with pytest.raises(InputError):
        dyn.linearise(q, v, a, 1.0)


def test_bad_mass(robots):
    dyn = PinocchioDynamics(robots["seed"])
    zero = np.zeros(3)
    with pytest.raises(InputError, match="payload"):
        dyn.inverse_dynamics(zero, zero, zero, float("nan"))


def test_single_node_functions_check_shapes(robots):
    dyn = PinocchioDynamics(robots["seed"])
    zero = np.zeros(3)
    with pytest.raises(InputError, match="tau"):
        dyn.forward_dynamics(zero, zero, np.zeros((2, 3)))
    with pytest.raises(InputError, match="v"):
        dyn.coriolis(zero, np.zeros(2))
    with pytest.raises(InputError, match="3"):
        dyn.mass_matrix(np.zeros(4))
