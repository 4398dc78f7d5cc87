"""Property tests (hypothesis): random tasks on the seed arm and on random 2-4 DOF chains.

Whatever the status, the answer must not lie:

- ``converged``: an independent check finds every limit satisfied, at the nodes within the
  node tolerance and on a grid ``dense_factor`` times denser within ``dense_tolerance``.
  The check is written here, apart from :mod:`loadcap.verify`: the model is built straight
  from the URDF with Pinocchio (the payload added to the body that carries the payload
  frame), the dense grid is interpolated here from ``result.t/q/v/a`` as the trapezoid
  scheme implies (linear ``a``; ``v`` and ``q`` integrate the linear ``a`` and the linear
  ``v`` of each interval), the limit rows are written out by hand from the actuator
  numbers;
- ``infeasible``: a zero-payload rerun (:func:`loadcap.feasibility.is_feasible`) of the
  same task is infeasible too;
- any other status: the payload reported still meets every limit at the nodes, and is at
  least what the starting trajectory carries.

The default runs few examples (CI); ``-m slow`` runs many more.  The solves are capped at
:data:`MAX_LPS` LPs to bound the time: a capped run ends ``max_iterations`` and is then
checked at the nodes only (the chains also stop at a looser :data:`CHAIN_IMPROVEMENT`).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import SEED_URDF, reference_configuration
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument
from random_chain import random_chain_urdf

import loadcap
from loadcap.feasibility import is_feasible
from loadcap.trajectory import quintic

#: LPs allowed to each solve of a property test
MAX_LPS = 40
#: convergence test of the chains (0.1 % of the payload over a unit trust region): with the
#: default 0.01 % the successive LPs crawl on random chains for hundreds of LPs; the
#: property is about honest statuses, not about the last 0.1 %
CHAIN_IMPROVEMENT = 1e-3
#: slack on the joint ranges between the check points, as a fraction of the narrowest
#: range: the tolerance the solver's verification states (loadcap.verify.RANGE_TOLERANCE)
RANGE_TOLERANCE = 1e-5
#: round-off allowed on top of the node tolerance
ROUND_OFF = 1e-9

FEW = settings(
    max_examples=5,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
MANY = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


# ------------------------------------------------------------------ the independent check


def loaded_model(urdf: str | Path, frame: str, mass: float, com=(0.0, 0.0, 0.0), unit=None):
    """Pinocchio model of the URDF with a payload of ``mass`` kg at ``frame``: its inertia
    (``mass`` at ``com``, ``mass * unit`` about it, frame axes) added to the parent body."""
    model = pin.buildModelFromUrdf(str(urdf))
    frame_id = model.getFrameId(frame)
    placement = model.frames[frame_id].placement
    joint = model.frames[frame_id].parentJoint
    if mass != 0.0:
        unit = np.zeros((3, 3)) if unit is None else np.asarray(unit, dtype=float)
        body = pin.Inertia(mass, np.asarray(com, dtype=float), mass * unit)
        model.inertias[joint] = model.inertias[joint] + placement.act(body)
    return model


def interpolate_trapezoid(t, q, v, a, factor: int):
    """States between the nodes as the trapezoid rule implies, ``factor`` points a step.

    On ``[t_k, t_k + h]`` with ``s = (t - t_k) / h``: ``a`` is linear; ``v`` is ``v_k``
    plus the integral of that line; ``q`` is ``q_k`` plus the integral of the line through
    ``v_k`` and ``v_{k+1}`` (each meets the next node exactly when the scheme holds).
    """
    times, qs, vs, as_ = [], [], [], []
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        for j in range(factor):
            s = j / factor
            times.append(t[k] + s * h)
            as_.append(a[k] + s * (a[k + 1] - a[k]))
            vs.append(v[k] + h * (s * a[k] + 0.5 * s * s * (a[k + 1] - a[k])))
            qs.append(q[k] + h * (s * v[k] + 0.5 * s * s * (v[k + 1] - v[k])))
    times.append(t[-1])
    qs.append(q[-1])
    vs.append(v[-1])
    as_.append(a[-1])
    return np.array(times), np.array(qs), np.array(vs), np.array(as_)


def limit_use(actuators: dict, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Largest use per point and joint ``(M, n)`` of the actuator limits, from their numbers:
    box ``max(|tau| / effort, |v| / velocity)``, linear ``(|tau| + K1 / w0 |v|) / K1``."""
    if actuators["model"] == "box":
        effort = np.asarray(actuators["effort"], dtype=float)
        velocity = np.asarray(actuators["velocity"], dtype=float)
        return np.maximum(np.abs(tau) / effort, np.abs(v) / velocity)
    stall = np.asarray(actuators["stall_torque"], dtype=float)
    speed = np.asarray(actuators["no_load_speed"], dtype=float)
    use = (np.abs(tau) + stall / speed * np.abs(v)) / stall
    if "peak_torque" in actuators:
        use = np.maximum(use, np.abs(tau) / np.asarray(actuators["peak_torque"], dtype=float))
    return use


def rnea(model: pin.Model, q, v, a) -> np.ndarray:
    data = model.createData()
    return np.array(
        [
            pin.rnea(model, data, reference_configuration(model, q[k]), v[k], a[k])
            for k in range(len(q))
        ]
    )


def independent_check(task: loadcap.Task, result: loadcap.PayloadResult, dense: bool) -> dict:
    """Every limit of ``task`` on ``result``, recomputed here; returns the figures and
    asserts them (the dense grid only when ``dense``)."""
    s = task.settings
    payload = task.payload
    model = loaded_model(
        task.robot.urdf_path,
        task.robot.payload_frame,
        result.payload_kg,
        payload.com_offset,
        payload.unit_inertia,
    )
    actuators = task.actuators.to_dict()
    lower, upper = task.robot.limits.lower, task.robot.limits.upper
    t, q, v, a = result.t, result.q, result.v, result.a
    # the motion: boundary states and the scheme itself
    np.testing.assert_allclose(q[0], task.start, atol=1e-9)
    np.testing.assert_allclose(v[0], task.start_velocity, atol=1e-9)
    np.testing.assert_allclose(q[-1], task.goal, atol=1e-7)
    np.testing.assert_allclose(v[-1], task.goal_velocity, atol=1e-7)
    h = np.diff(t)[:, None]
    scale = 1.0 + np.abs(q).max() + np.abs(v).max()
    assert np.abs(q[1:] - q[:-1] - h / 2 * (v[1:] + v[:-1])).max() <= 1e-9 * scale
    assert np.abs(v[1:] - v[:-1] - h / 2 * (a[1:] + a[:-1])).max() <= 1e-9 * scale
    # at the nodes
    tau = rnea(model, q, v, a)
    node_use = float(limit_use(actuators, tau, v).max())
    assert node_use <= 1 + s.violation_tolerance + ROUND_OFF, node_use
    # the ranges at the nodes: within violation_tolerance (rad, m), as the settings state
    excursion = max(0.0, float(np.max(lower - q)), float(np.max(q - upper)))
    assert excursion <= s.violation_tolerance, excursion
    torque_scale = 1.0 + np.abs(tau).max()
    np.testing.assert_allclose(result.tau_check, tau, rtol=0, atol=1e-8 * torque_scale)
    figures = {"node_use": node_use}
    if dense:
        td, qd, vd, ad = interpolate_trapezoid(t, q, v, a, s.dense_factor)
        use = limit_use(actuators, rnea(model, qd, vd, ad), vd)
        figures["dense_use"] = float(use.max())
        k, i = np.unravel_index(np.argmax(use), use.shape)
        assert use[k, i] <= 1 + s.dense_tolerance, (
            f"joint {i} at t = {td[k]:.4g} s uses {use[k, i]:.5f} of its limit"
        )
        excursion = max(0.0, float(np.max(lower - qd)), float(np.max(qd - upper)))
        span = upper - lower
        narrowest = float(span[np.isfinite(span)].min()) if np.isfinite(span).any() else 1.0
        assert excursion <= RANGE_TOLERANCE * narrowest, excursion
    return figures


def check_answer(task: loadcap.Task, result: loadcap.PayloadResult) -> None:
    """The property, for any status."""
    try:
        event(f"status {result.status}")
    except InvalidArgument:  # called outside a hypothesis test
        pass
    if result.status == "converged":
        independent_check(task, result, dense=True)
        assert result.payload_kg >= result.payload_before_kg - 1e-9
    elif result.status == "infeasible":
        assert result.payload_kg == 0.0
        assert not is_feasible(task)
    else:
        assert result.status in loadcap.result.STATUS_TEXT, result.status
        if result.payload_before_kg > 0 or result.iterates:
            independent_check(task, result, dense=False)
            assert result.payload_kg >= result.payload_before_kg - 1e-9


# ------------------------------------------------------------------ the seed arm


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(SEED_URDF.parent / "yang3dof.toml")


seed_motions = st.fixed_dictionaries(
    {
        "start": st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
        "move_deg": st.lists(st.floats(-40.0, 40.0), min_size=3, max_size=3),
        "duration": st.floats(0.25, 1.0),
        "nodes": st.integers(40, 60),
    }
)


def seed_arm_task(base: loadcap.Task, motion: dict) -> loadcap.Task:
    """A motion of the seed arm: start anywhere in the ranges, goal up to 40 deg away."""
    lower, upper = base.robot.limits.lower, base.robot.limits.upper
    start = lower + np.array(motion["start"]) * (upper - lower)
    goal = np.clip(start + np.radians(motion["move_deg"]), lower, upper)
    return loadcap.Task(
        robot=base.robot,
        actuators=base.actuators,
        start=start,
        goal=goal,
        duration=motion["duration"],
        payload=base.payload,
        settings=base.settings.replace(nodes=motion["nodes"], max_iterations=MAX_LPS),
        name="seed arm, random motion",
    )


def _seed_arm_property(base, motion):
    task = seed_arm_task(base, motion)
    check_answer(task, loadcap.solve(task))


@FEW
@given(motion=seed_motions)
def test_seed_arm_random_tasks(seed_task, motion):
    _seed_arm_property(seed_task, motion)


@pytest.mark.slow
@MANY
@given(motion=seed_motions)
def test_seed_arm_random_tasks_many(seed_task, motion):
    _seed_arm_property(seed_task, motion)


def test_seed_arm_infeasible_motion_is_infeasible_at_zero_payload(seed_task):
    """One motion sure to be impossible: the infeasible branch of the property, always run."""
    task = seed_arm_task(
        seed_task,
        {"start": [0.5, 0.1, 0.5], "move_deg": [40, 40, -40], "duration": 0.12, "nodes": 40},
    )
    result = loadcap.solve(task)
    assert result.status == "infeasible", result.message
    check_answer(task, result)
    shortest = result.shortest_feasible_duration_s
    assert shortest is not None and shortest > task.duration
    assert is_feasible(task, shortest)


# ------------------------------------------------------------------ random chains


chain_draws = st.fixed_dictionaries(
    {
        "seed": st.integers(0, 2**32 - 1),
        "joints": st.integers(2, 4),
        "duration": st.floats(0.8, 2.0),
        "nodes": st.integers(40, 60),
        "margin": st.floats(1.5, 3.0),
    }
)


def chain_task(draw: dict, directory: Path) -> loadcap.Task:
    """A random chain (tests/random_chain.py) and a motion it can make with zero payload:
    box actuators ``margin`` times the torques and speeds of the quintic."""
    rng = np.random.default_rng(draw["seed"])
    path = directory / "chain.urdf"
    path.write_text(random_chain_urdf(rng, draw["joints"]))
    robot = loadcap.load_robot(path, "tool")
    lower = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    upper = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    prismatic = np.array([k == "prismatic" for k in robot.joint_kinds])
    start = rng.uniform(0.7 * lower, 0.7 * upper)
    move = np.where(prismatic, 0.3, 1.0) * rng.uniform(-1.0, 1.0, robot.nv)
    goal = np.clip(start + move, 0.9 * lower, 0.9 * upper)
    T, nodes = draw["duration"], draw["nodes"]
    guess = quintic(start, goal, T, nodes)
    bare = loaded_model(path, "tool", 0.0)
    tau = rnea(bare, guess.q, guess.v, guess.a)
    margin = draw["margin"]
    actuators = loadcap.BoxActuators(
        margin * np.maximum(np.abs(tau).max(axis=0), 0.5),
        margin * np.maximum(np.abs(guess.v).max(axis=0), 0.1),
    )
    return loadcap.Task(
        robot=robot,
        actuators=actuators,
        start=start,
        goal=goal,
        duration=T,
        settings=loadcap.SolverSettings(
            nodes=nodes, max_iterations=MAX_LPS, improvement_tolerance=CHAIN_IMPROVEMENT
        ),
        name=f"random chain {draw['seed']}",
    )


def _chain_property(draw):
    with tempfile.TemporaryDirectory() as directory:
        task = chain_task(draw, Path(directory))
        result = loadcap.solve(task)
        # feasible by construction: the quintic carries zero payload at least
        assert result.status != "infeasible", result.message
        assert result.payload_before_kg >= 0.0
        check_answer(task, result)


@FEW
@given(draw=chain_draws)
def test_random_chain_tasks(draw):
    _chain_property(draw)


@pytest.mark.slow
@MANY
@given(draw=chain_draws)
def test_random_chain_tasks_many(draw):
    _chain_property(draw)


# ------------------------------------------------------------------ the check itself


def test_independent_check_catches_a_wrong_payload(seed_task):
    """The check is not vacuous: 2 % more payload than the answer breaks a limit."""
    result = loadcap.solve(seed_task, nodes=40)
    assert result.status == "converged", result.message
    figures = independent_check(seed_task, result, dense=True)
    assert figures["node_use"] == pytest.approx(1.0, abs=1e-6)
    wrong = loadcap.PayloadResult.from_dict(
        dict(result.to_dict(), payload_kg=1.02 * result.payload_kg)
    )
    with pytest.raises(AssertionError):
        independent_check(seed_task, wrong, dense=False)


def test_interpolation_meets_the_nodes_and_is_exact_for_quadratic_motion():
    t = np.linspace(0.0, 1.0, 6)
    # q = t^2 / 2 is exact for the trapezoid rule: a = 1, v = t
    q, v, a = (0.5 * t**2)[:, None], t[:, None], np.ones((6, 1))
    td, qd, vd, ad = interpolate_trapezoid(t, q, v, a, 7)
    assert len(td) == 5 * 7 + 1
    np.testing.assert_allclose(qd[:, 0], 0.5 * td**2, atol=1e-15)
    np.testing.assert_allclose(vd[:, 0], td, atol=1e-15)
    np.testing.assert_allclose(qd[::7], q, atol=1e-15)
    assert math.isclose(td[-1], 1.0)
