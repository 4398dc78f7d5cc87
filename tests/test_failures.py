"""Hard inputs and failure modes: clear errors, honest statuses, nothing lost.

- boundary states that violate the limits by themselves: ``infeasible`` before any LP;
- a motion impossible with zero payload: ``infeasible``, the blocking limit and the shortest
  duration feasible with zero payload (the bisection, also checked on a fake feasibility
  test whose threshold is known);
- LP back-end failures and numerical breakdowns mid-run (monkeypatched back-ends): a status
  that names the failure, the last verified iterate, no exception;
- iteration and time limits: the best verified iterate;
- bad input through the API (``make_task``, ``task_from_dict``, ``solve`` overrides): a
  ``loadcap`` exception whose message names the offending key, joint or value.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
import scipy.sparse as sp
from conftest import ROOT, SEED_URDF, URDF_DIR
from qpsolvers import Problem, Solution
from test_properties import independent_check

import loadcap
import loadcap.feasibility as feasibility
from loadcap import FrameNotFound, InputError, LimitError, ModelError, SolverError
from loadcap.feasibility import (
    FeasibilityTest,
    boundary_state_problems,
    feasibility_test,
    is_feasible,
    search_shortest_duration,
    shortest_feasible_duration,
)
from loadcap.lp import LPOutcome, primal_residual, solve_lp
from loadcap.settings import MAX_NODES

SEED_TASK = ROOT / "robots" / "yang3dof.toml"


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(SEED_TASK).with_settings(nodes=40)


def with_actuators(task, **numbers):
    data = task.to_dict()
    data["actuators"].update(numbers)
    return loadcap.task_from_dict(data)


def gravity_torque(q) -> np.ndarray:
    """Holding torques of the seed arm straight from Pinocchio (no payload)."""
    model = pin.buildModelFromUrdf(str(SEED_URDF))
    return pin.computeGeneralizedGravity(model, model.createData(), np.asarray(q, dtype=float))


def forbid_lps(monkeypatch):
    def no_lp(*args, **kwargs):
        raise AssertionError("an LP was solved")

    monkeypatch.setattr(loadcap.ilp, "solve_lp", no_lp)
    monkeypatch.setattr(loadcap.lp.qpsolvers, "solve_problem", no_lp)


# ------------------------------------------------------------------ boundary states


def test_arm_that_cannot_hold_itself_is_infeasible_before_any_lp(seed_task, monkeypatch):
    weak = with_actuators(seed_task, stall_torque=[500.0, 50.0, 400.0])
    problems = boundary_state_problems(weak)
    assert len(problems) == 2, problems
    for state, q, problem in zip(("start", "goal"), (weak.start, weak.goal), problems, strict=True):
        use = abs(gravity_torque(q)[1]) / 50.0
        assert problem.startswith(f"{state} state: joint 'joint2'")
        assert "hold the arm still" in problem and f"{use:.3g}x" in problem
    forbid_lps(monkeypatch)
    result = loadcap.solve(weak)
    assert result.status == "infeasible"
    assert "violates the limits by itself" in result.message
    assert "start state: joint 'joint2'" in result.message
    assert "goal state: joint 'joint2'" in result.message
    assert result.payload_kg == 0.0 and result.payload_before_kg == 0.0
    assert result.history == [] and result.iterations == 0
    assert result.shortest_feasible_duration_s is None
    again = loadcap.PayloadResult.from_json(result.to_json())
    assert again.to_dict() == result.to_dict()
    # no duration helps: the feasibility helpers say so without any LP either
    assert not is_feasible(weak)
    assert shortest_feasible_duration(weak) is None
    assert search_shortest_duration(weak).reason == "boundary state"
    assert feasibility_test(weak).verdict == "boundary state"


def test_only_the_goal_state_fails(seed_task):
    # holding torques of joint2: about 85.5 N m at the start, 95.7 N m at the goal
    problems = boundary_state_problems(with_actuators(seed_task, stall_torque=[500.0, 90.0, 400.0]))
    assert len(problems) == 1 and problems[0].startswith("goal state: joint 'joint2'")


def test_moving_boundary_state_on_the_torque_speed_line(seed_task):
    # at 2.8 rad/s the line leaves joint2 1000 (1 - 2.8 / 3) = 67 N m: less than its 96 N m
    data = seed_task.to_dict()
    data["motion"]["goal_velocity_rad_s"] = [0.0, 2.8, 0.0]
    task = loadcap.task_from_dict(data)
    problems = boundary_state_problems(task)
    assert len(problems) == 1, problems
    assert problems[0].startswith("goal state: joint 'joint2'")
    assert "without acceleration" in problems[0]


def test_boundary_speed_beyond_the_limit_is_named(seed_task):
    task = loadcap.load_task(SEED_TASK)
    task.start_velocity = np.array([0.0, 0.0, 5.0])  # the Task refuses it; set behind its back
    problems = boundary_state_problems(task)
    assert any(
        p.startswith("start state: joint 'joint3' moves at 5 rad/s") and "speed limit 4" in p
        for p in problems
    ), problems


def test_feasible_boundary_states_have_no_problem(seed_task):
    assert boundary_state_problems(seed_task) == []


# ------------------------------------------------------------------ impossible motions


@pytest.fixture(scope="module")
def too_short(seed_task):
    task = seed_task.with_settings(duration=0.2)
    return task, loadcap.solve(task)


def test_impossible_motion_names_the_limit_and_the_shortest_duration(too_short):
    task, result = too_short
    assert result.status == "infeasible", result.message
    assert result.payload_kg == 0.0 and not result.success
    assert "even with zero payload" in result.message
    assert "joint 'joint" in result.message and "limit used at" in result.message
    shortest = result.shortest_feasible_duration_s
    assert shortest is not None and 0.2 < shortest < 0.65
    assert f"the shortest duration feasible with zero payload is {shortest:.4g} s" in result.message
    assert "duration_search" in result.timing_s
    data = result.to_dict()
    assert data["shortest_feasible_duration_s"] == shortest
    # the duration found is feasible (with zero payload), 2 % less is not shown feasible
    assert is_feasible(task, shortest)
    assert not is_feasible(task, 0.98 * shortest)


def test_impossible_motion_is_infeasible_at_zero_payload_too(too_short):
    task, result = too_short
    assert not is_feasible(task)
    assert feasibility_test(task).verdict in ("stalled", "infeasible", "iteration limit")


# the bisection, on a fake feasibility test with a known threshold


class FakeFeasibility:
    """Feasible iff ``duration >= threshold`` (per grid: ``{nodes: threshold}``)."""

    def __init__(self, threshold, interrupt_at: int | None = None):
        self.threshold = threshold
        self.calls: list[tuple[float, int]] = []
        self.interrupt_at = interrupt_at

    def __call__(self, task, duration, max_iterations=25, time_limit_s=math.inf, **kwargs):
        nodes = task.settings.nodes
        self.calls.append((duration, nodes))
        if self.interrupt_at is not None and len(self.calls) >= self.interrupt_at:
            raise KeyboardInterrupt
        threshold = self.threshold
        if isinstance(threshold, dict):
            threshold = threshold[nodes]
        ok = duration >= threshold
        return FeasibilityTest(duration, ok, "feasible" if ok else "stalled", 1, 0.0, "", nodes)


@pytest.mark.parametrize(
    ("duration", "known_infeasible", "threshold"),
    [
        (0.2, True, 0.37),
        (0.2, False, 0.37),
        (0.65, False, 0.37),
        (0.05, True, 1.3),
        (1.0, False, 0.9),
    ],
)
def test_bisection_finds_a_known_threshold(
    seed_task, monkeypatch, duration, known_infeasible, threshold
):
    fake = FakeFeasibility(threshold)
    monkeypatch.setattr(feasibility, "feasibility_test", fake)
    task = seed_task.with_settings(duration=duration, nodes=20)  # one grid: no confirmation
    search = search_shortest_duration(task, known_infeasible=known_infeasible)
    assert search.reason == "converged", search
    lo, hi = search.bracket
    assert search.duration_s == hi
    assert lo < threshold <= hi and hi - lo <= 0.01 * hi
    assert search.evaluations == len(fake.calls) <= 12
    assert (duration, 20) not in fake.calls or not known_infeasible


def test_bisection_is_bounded(seed_task, monkeypatch):
    fake = FakeFeasibility(math.inf)  # never feasible
    monkeypatch.setattr(feasibility, "feasibility_test", fake)
    search = search_shortest_duration(seed_task.with_settings(duration=0.2, nodes=20))
    assert search.duration_s is None and search.reason == "test limit"
    assert len(fake.calls) == 12
    fast = search_shortest_duration(
        seed_task.with_settings(duration=0.2, nodes=20), growth=100.0, max_tests=50
    )
    assert fast.duration_s is None and fast.reason == "longest duration reached"
    assert max(t.duration_s for t in fast.tests) == loadcap.task.MAX_DURATION_S
    assert search_shortest_duration(seed_task, time_budget_s=0.0).reason == "time limit"


def test_bisection_on_a_coarse_grid_is_confirmed_on_the_task_grid(seed_task, monkeypatch):
    fake = FakeFeasibility({25: 0.37, 40: 0.3735})
    monkeypatch.setattr(feasibility, "feasibility_test", fake)
    search = search_shortest_duration(seed_task.with_settings(duration=0.2), known_infeasible=True)
    assert search.reason == "converged"
    assert search.duration_s >= 0.3735
    grids = [nodes for _, nodes in fake.calls]
    assert set(grids[:-2]) == {25} and grids[-1] == 40  # bisection coarse, confirmation fine
    assert search.duration_s == fake.calls[-1][0]
    assert search.duration_s <= 0.37 * 1.01**2 * 1.011


def test_bisection_interrupted_keeps_going_home(seed_task, monkeypatch):
    monkeypatch.setattr(feasibility, "feasibility_test", FakeFeasibility(0.37, interrupt_at=3))
    search = search_shortest_duration(seed_task.with_settings(duration=0.2))
    assert search.reason == "interrupted" and search.duration_s is None


def test_real_bisection_of_the_seed_task_from_a_feasible_duration(seed_task):
    """The seed task (0.65 s, 40 nodes) made faster: the shortest zero-payload duration."""
    search = search_shortest_duration(seed_task)
    assert search.reason == "converged", search.to_dict()
    assert search.evaluations <= 12
    lo, hi = search.bracket
    assert 0.25 < lo < hi < 0.35 and (hi - lo) <= 0.01 * hi
    assert search.tests[-1].nodes == 40 and search.tests[-1].feasible
    assert search.duration_s == search.tests[-1].duration_s


# ------------------------------------------------------------------ LP failures mid-run


def after(n: int, then):
    """A replacement that calls the real function ``n`` times, then ``then``."""

    def install(module, name):
        real = getattr(module, name)
        calls = {"n": 0}

        def replacement(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] <= n:
                return real(*args, **kwargs)
            return then(*args, **kwargs)

        return replacement

    return install


class PanicException(BaseException):
    """What a Rust back-end raises on a panic (pyo3's PanicException is a BaseException)."""


def _raise(exc):
    def f(*args, **kwargs):
        raise exc

    return f


def _not_found(problem, solver=None, **kwargs):
    return Solution(problem, extras={"status": "NumericalError"}, found=False)


def _nan_x(problem, solver=None, **kwargs):
    return Solution(problem, found=True, x=np.full(problem.q.shape, np.nan))


def assert_last_verified_iterate(task, result):
    accepted = [h["payload_kg"] for h in result.history if h["accepted"]]
    assert result.payload_kg == pytest.approx(max(accepted + [result.payload_before_kg]))
    assert result.payload_kg >= result.payload_before_kg > 0
    assert result.verification["node_use_max"] <= 1 + 1e-6
    independent_check(task, result, dense=False)


@pytest.mark.parametrize(
    ("then", "words"),
    [
        (_raise(RuntimeError("boom")), "RuntimeError: boom"),
        (_raise(PanicException("rust panicked")), "PanicException: rust panicked"),
        (_not_found, "NumericalError"),
        (_nan_x, "not finite"),
    ],
)
def test_back_end_failure_mid_run(seed_task, monkeypatch, then, words):
    # 6 LPs succeed, then every call fails (the HiGHS fallback too)
    install = after(6, then)
    monkeypatch.setattr(
        loadcap.lp.qpsolvers, "solve_problem", install(loadcap.lp.qpsolvers, "solve_problem")
    )
    result = loadcap.solve(seed_task)
    assert result.status == "lp_failure", result.message
    assert words in result.message
    assert "highs" in result.message  # the fallback was tried
    assert result.iterations == 8  # 6 good LPs, then two failures in a row
    assert_last_verified_iterate(seed_task, result)


def test_exception_out_of_the_lp_layer_does_not_leak(seed_task, monkeypatch):
    install = after(5, _raise(FloatingPointError("overflow in the LP")))
    monkeypatch.setattr(loadcap.ilp, "solve_lp", install(loadcap.ilp, "solve_lp"))
    result = loadcap.solve(seed_task)
    assert result.status in ("numerical_failure", "lp_failure"), result.message
    assert "FloatingPointError" in result.message and "overflow in the LP" in result.message
    assert result.iterations >= 5  # the history so far is kept
    assert result.payload_kg >= result.payload_before_kg > 0
    independent_check(seed_task, result, dense=False)
    assert loadcap.PayloadResult.from_json(result.to_json()).status == result.status


def test_lp_outcome_not_found_ends_as_lp_failure(seed_task, monkeypatch):
    def failed(problem, solver="clarabel"):
        return LPOutcome(False, None, math.nan, f"{solver}: MaxIterations", 0.0, solver)

    monkeypatch.setattr(loadcap.ilp, "solve_lp", after(4, failed)(loadcap.ilp, "solve_lp"))
    result = loadcap.solve(seed_task)
    assert result.status == "lp_failure" and "MaxIterations" in result.message
    assert_last_verified_iterate(seed_task, result)


def test_fallback_back_end_rescues_a_failing_one(seed_task, monkeypatch):
    real = qpsolvers.solve_problem

    def clarabel_broken(problem, solver, **kwargs):
        if solver == "clarabel":
            raise RuntimeError("clarabel is broken today")
        return real(problem, solver=solver, **kwargs)

    monkeypatch.setattr(loadcap.lp.qpsolvers, "solve_problem", clarabel_broken)
    result = loadcap.solve(seed_task)
    assert result.status == "converged", result.message
    assert result.payload_kg == pytest.approx(86.3, rel=0.01)
    assert all(
        "clarabel failed" in h["lp_status"] for h in result.history if h["phase"] != "interior"
    )


def test_lp_failure_while_restoring_is_not_called_infeasible(seed_task, monkeypatch):
    task = seed_task.with_settings(duration=0.35)  # the quintic is too fast: restoration
    assert not loadcap.payload_along(
        task.robot, loadcap.quintic(task.start, task.goal, 0.35, 40), task.actuators
    ).feasible
    monkeypatch.setattr(loadcap.lp.qpsolvers, "solve_problem", _raise(RuntimeError("boom")))
    result = loadcap.solve(task)
    assert result.status == "lp_failure", result.message
    assert "whether the motion is feasible is unknown" in result.message
    assert result.payload_kg == 0.0 and result.shortest_feasible_duration_s is None


def test_a_callback_error_is_the_callers(seed_task):
    def callback(record):
        raise ValueError("my progress bar broke")

    with pytest.raises(ValueError, match="my progress bar broke"):
        loadcap.solve(seed_task, callback=callback)


def test_verification_breakdown_keeps_the_answer(monkeypatch):
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    task = loadcap.make_task(robot, [0.0], [1.0], 1.0, nodes=40)
    solve_module = importlib.import_module("loadcap.solve")  # loadcap.solve is the function
    monkeypatch.setattr(solve_module, "verify", _raise(np.linalg.LinAlgError("singular")))
    result = loadcap.solve(task)
    assert result.status == "unverified"
    assert "verification failed to run" in result.message and "singular" in result.message
    assert result.payload_kg > 0


# ------------------------------------------------------------------ iteration and time limits


def test_tiny_time_limit_returns_the_starting_trajectory_verified(seed_task):
    result = loadcap.solve(seed_task, time_limit_s=1e-9)
    assert result.status == "time_limit", result.message
    assert result.iterations == 0
    assert result.payload_kg == result.payload_before_kg > 0
    assert result.verification["node_use_max"] <= 1 + 1e-6
    independent_check(seed_task, result, dense=False)


def test_short_time_limit_returns_the_best_iterate(seed_task):
    result = loadcap.solve(seed_task, time_limit_s=0.05)
    assert result.status == "time_limit", result.message
    assert result.payload_kg >= result.payload_before_kg > 0
    independent_check(seed_task, result, dense=False)


def test_iteration_limit_returns_the_best_iterate(seed_task):
    result = loadcap.solve(seed_task, max_iterations=2)
    assert result.status == "max_iterations" and result.iterations == 2
    assert_last_verified_iterate(seed_task, result)


def test_time_limit_while_restoring_is_not_called_infeasible(seed_task):
    result = loadcap.solve(seed_task, duration=0.35, time_limit_s=1e-9)
    assert result.status == "time_limit", result.message
    assert "whether the motion is feasible is unknown" in result.message
    assert result.payload_kg == 0.0


# ------------------------------------------------------------------ the LP layer


def tiny_lp() -> Problem:
    """min x1 + x2 s.t. x1 >= 1, x2 >= 2, x1 + x2 <= 10; solution (1, 2)."""
    G = sp.csc_matrix(np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]))
    return Problem(sp.csc_matrix((2, 2)), np.ones(2), G, np.array([-1.0, -2.0, 10.0]))


def test_primal_residual_by_hand():
    problem = tiny_lp()
    assert primal_residual(problem, np.array([1.0, 2.0])) == 0.0
    # x1 = 0.9 violates x1 >= 1 by 0.1; the rhs scale is 1 + 10
    assert primal_residual(problem, np.array([0.9, 2.0])) == pytest.approx(0.1 / 11)


def test_almost_solved_is_used_when_the_residual_is_small(monkeypatch):
    def almost(problem, solver, **kwargs):
        return Solution(
            problem, extras={"status": "AlmostSolved"}, found=False, x=np.array([1.0, 2.0])
        )

    monkeypatch.setattr(loadcap.lp.qpsolvers, "solve_problem", almost)
    outcome = solve_lp(tiny_lp(), "clarabel", fallback=None)
    assert outcome.found and outcome.status == "AlmostSolved" and outcome.objective == 3.0


def test_a_solution_that_breaks_the_constraints_is_refused(monkeypatch):
    def wrong(problem, solver, **kwargs):
        return Solution(problem, extras={"status": "Solved"}, found=True, x=np.array([0.0, 0.0]))

    monkeypatch.setattr(loadcap.lp.qpsolvers, "solve_problem", wrong)
    outcome = solve_lp(tiny_lp(), "clarabel", fallback=None)
    assert not outcome.found and "violated" in outcome.status


def test_fallback_is_named_in_the_status(monkeypatch):
    real = qpsolvers.solve_problem

    def clarabel_broken(problem, solver, **kwargs):
        if solver == "clarabel":
            return Solution(problem, extras={"status": "InsufficientProgress"}, found=False)
        return real(problem, solver=solver, **kwargs)

    monkeypatch.setattr(loadcap.lp.qpsolvers, "solve_problem", clarabel_broken)
    outcome = solve_lp(tiny_lp(), "clarabel")
    assert outcome.found and outcome.solver == "highs"
    assert outcome.status.startswith("clarabel: InsufficientProgress; then")
    np.testing.assert_allclose(outcome.x, [1.0, 2.0])
    alone = solve_lp(tiny_lp(), "clarabel", fallback=None)
    assert not alone.found and alone.status == "clarabel: InsufficientProgress"


def test_unknown_back_end_raises_before_anything(seed_task, monkeypatch):
    forbid_lps(monkeypatch)
    with pytest.raises(SolverError, match="'gurobo'.*clarabel"):
        loadcap.solve(seed_task, lp_solver="gurobo")
    with pytest.raises(SolverError, match="'gurobo'"):
        solve_lp(tiny_lp(), "gurobo")


# ------------------------------------------------------------------ bad input (API)


def seed_dict(**changes) -> dict:
    """The seed task's dict with ``table__key`` replaced (None removes)."""
    data = loadcap.load_task(SEED_TASK).to_dict()
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for path, value in changes.items():
        table, _, key = path.partition("__")
        where, name = (data[table], key) if key else (data, table)
        if value is None:
            where.pop(name, None)
        else:
            where[name] = value
    return data


BAD_LIMITS = str(URDF_DIR / "bad_limits.urdf")
FOUR_DOF_MOTION = {"start_rad": [0.0] * 4, "goal_rad": [0.1] * 4, "duration_s": 1.0}

BAD_DICTS = {
    "table not a table": ({"motion": [1, 2]}, ("[motion]", "[1, 2]")),
    "missing table": ({"motion": None}, ("missing table [motion]",)),
    "unknown top key": ({"colour": "blue"}, ("'colour'",)),
    "both urdf and name": ({"robot__name": "ur5"}, ("'urdf'", "'name'")),
    "no duration": ({"motion__duration_s": None}, ("duration_s",)),
    "duration zero": ({"motion__duration_s": 0.0}, ("duration_s", "0.0")),
    "duration nan": ({"motion__duration_s": math.nan}, ("duration_s", "nan")),
    "angles without unit": (
        {"motion__start_rad": None, "motion__start": [0.0, 0.5, 0.5]},
        ("'start'", "start_deg"),
    ),
    "velocity of the wrong length": (
        {"motion__goal_velocity_rad_s": [0.0, 0.0]},
        ("goal_velocity_rad_s", "expected 3", "got 2"),
    ),
    "velocity beyond the speed limit": (
        {"motion__start_velocity_rad_s": [0.0, 0.0, 5.0]},
        ("start velocity", "'joint3'", "5"),
    ),
    "goal outside the range": (
        {"motion__goal_rad": [0.0, -0.5, 0.0]},
        ("goal", "'joint2'", "-0.5", "outside its range"),
    ),
    "locked joint value": ({"robot__locked_joints": {"joint2": "up"}}, ("'joint2'", "'up'")),
    "unknown robot": ({"robot__urdf": None, "robot__name": "ur55"}, ("'ur55'",)),
    "urdf limits missing, zero or 1e308": (
        {
            "robot": {"urdf": BAD_LIMITS, "payload_frame": "l4"},
            "actuators": None,
            "motion": FOUR_DOF_MOTION,
        },
        ("'j1'", "effort limit 0", "'j2'", "velocity limit 1e+308", "'j4'", "missing"),
    ),
    "negative link mass": (
        {"robot": {"urdf": str(URDF_DIR / "negative_mass.urdf")}},
        ("'heavy_link'", "-2"),
    ),
    "link inertia not positive": (
        {"robot": {"urdf": str(URDF_DIR / "not_psd.urdf")}},
        ("'odd_link'", "positive semidefinite"),
    ),
    "payload inertia not positive": (
        {"payload": {"unit_inertia_m2": (-np.eye(3)).tolist()}},
        ("unit_inertia", "positive semidefinite", "-1"),
    ),
    "payload box negative": ({"payload": {"box_m": [0.1, -0.2, 0.3]}}, ("box", "-0.2")),
    "payload mass given": ({"payload": {"mass_kg": 2.0}}, ("'mass_kg'",)),
    "payload offset wrong length": (
        {"payload": {"com_offset_m": [0.1, 0.2]}},
        ("com_offset", "0.1, 0.2"),
    ),
    "stall torque zero": (
        {
            "actuators": {
                "model": "linear",
                "stall_torque": [500, 0, 400],
                "no_load_speed": [3, 3, 4],
            }
        },
        ("stall_torque", "joint 2", "0.0"),
    ),
    "box velocity 1e308": (
        {"actuators": {"model": "box", "effort": [1, 2, 3], "velocity": [1, 1e308, 1]}},
        ("velocity", "1e+308"),
    ),
    "unknown actuator model": ({"actuators": {"model": "quadratic"}}, ("'quadratic'",)),
    "nodes below 2": ({"solver": {"nodes": 1}}, ("nodes", "1")),
    "solver not a table": ({"solver": "fast"}, ("[solver]",)),
}


@pytest.mark.parametrize("case", sorted(BAD_DICTS))
def test_task_from_dict_names_what_is_wrong(case):
    changes, fragments = BAD_DICTS[case]
    with pytest.raises(loadcap.LoadcapError) as info:
        loadcap.task_from_dict(seed_dict(**changes))
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


SEED = str(SEED_URDF)
START, GOAL = [0.0, 0.5, 0.5], [0.0, 0.0, 0.0]

BAD_MAKE_TASK = {
    "start of the wrong length": (
        dict(robot=SEED, start=[0.0, 0.5], goal=GOAL, duration=1.0, payload_frame="tool"),
        InputError,
        ("start", "expected 3", "joint1, joint2, joint3", "got 2"),
    ),
    "goal not finite": (
        dict(
            robot=SEED, start=START, goal=[0.0, math.nan, 0.0], duration=1.0, payload_frame="tool"
        ),
        InputError,
        ("goal", "nan"),
    ),
    "start outside the range": (
        dict(robot=SEED, start=[0.0, -0.2, 0.5], goal=GOAL, duration=1.0, payload_frame="tool"),
        InputError,
        ("start", "'joint2'", "-0.2", "outside its range"),
    ),
    "duration negative": (
        dict(robot=SEED, start=START, goal=GOAL, duration=-1.0, payload_frame="tool"),
        InputError,
        ("duration_s", "-1.0"),
    ),
    "duration absurd": (
        dict(robot=SEED, start=START, goal=GOAL, duration=1e9, payload_frame="tool"),
        InputError,
        ("duration_s", "1e+09", "absurd"),
    ),
    "payload frame on the base": (
        dict(robot=SEED, start=START, goal=GOAL, duration=1.0, payload_frame="universe"),
        InputError,
        ("'universe'", "not on the moved chain"),
    ),
    "unknown payload frame": (
        dict(robot=SEED, start=START, goal=GOAL, duration=1.0, payload_frame="gripper"),
        FrameNotFound,
        ("'gripper'", "tool"),
    ),
    "unknown robot name": (
        dict(robot="ur55", start=[0.0] * 6, goal=[0.0] * 6, duration=1.0),
        InputError,
        ("'ur55'", "ur5"),
    ),
    "urdf limits absurd for the default box": (
        dict(robot=BAD_LIMITS, start=[0.0] * 4, goal=[0.1] * 4, duration=1.0, payload_frame="l4"),
        LimitError,
        ("'j1'", "'j2'", "'j3'", "'j4'", "effort_limits="),
    ),
    "unknown setting": (
        dict(robot=SEED, start=START, goal=GOAL, duration=1.0, payload_frame="tool", nodez=3),
        InputError,
        ("nodez",),
    ),
    "nodes beyond the maximum": (
        dict(
            robot=SEED,
            start=START,
            goal=GOAL,
            duration=1.0,
            payload_frame="tool",
            nodes=MAX_NODES + 1,
        ),
        InputError,
        ("nodes", str(MAX_NODES), str(MAX_NODES + 1)),
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_MAKE_TASK))
def test_make_task_names_what_is_wrong(case):
    kwargs, error, fragments = BAD_MAKE_TASK[case]
    with pytest.raises(error) as info:
        loadcap.make_task(**kwargs)
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_negative_payload_reference_mass_is_refused():
    with pytest.raises(InputError, match="reference mass must be > 0 kg, got -1"):
        loadcap.Payload.from_inertia(-1.0, np.eye(3))


def test_negative_link_mass_through_make_task():
    with pytest.raises(ModelError, match="'heavy_link'.*-2"):
        loadcap.make_task(URDF_DIR / "negative_mass.urdf", [0.0], [0.1], 1.0)


BAD_OVERRIDES = {
    "unknown setting": ({"nodez": 40}, ("nodez", "known:")),
    "nodes 1": ({"nodes": 1}, ("nodes", "got 1")),
    "nodes too many": ({"nodes": MAX_NODES + 1}, ("nodes", str(MAX_NODES + 1))),
    "nodes not an integer": ({"nodes": 50.5}, ("nodes", "50.5")),
    "nodes a bool": ({"nodes": True}, ("nodes", "True")),
    "duration zero": ({"duration": 0.0}, ("duration_s", "0.0")),
    "duration negative": ({"duration": -0.5}, ("duration_s", "-0.5")),
    "duration nan": ({"duration": math.nan}, ("duration_s", "nan")),
    "duration inf": ({"duration": math.inf}, ("duration_s", "inf")),
    "duration absurd": ({"duration": 1e9}, ("duration_s", "1e+09")),
    "duration a word": ({"duration": "fast"}, ("duration_s", "'fast'")),
    "scheme": ({"scheme": "rk4"}, ("scheme", "'rk4'")),
    "terminal": ({"terminal": "sticky"}, ("terminal", "'sticky'")),
    "max iterations": ({"max_iterations": 0}, ("max_iterations", "0")),
    "time limit": ({"time_limit_s": -1.0}, ("time_limit_s", "-1.0")),
    "tolerance nan": ({"dense_tolerance": math.nan}, ("dense_tolerance", "nan")),
    "weight below 1": ({"position_weight": 0.5}, ("position_weight", "0.5")),
}


@pytest.mark.parametrize("case", sorted(BAD_OVERRIDES))
def test_solve_overrides_are_checked_before_any_lp(seed_task, monkeypatch, case):
    overrides, fragments = BAD_OVERRIDES[case]
    forbid_lps(monkeypatch)
    with pytest.raises(InputError) as info:
        loadcap.solve(seed_task, **overrides)
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_unknown_back_end_in_a_task_file_is_refused_at_load():
    with pytest.raises(SolverError, match="'gurobo'.*installed: clarabel"):
        loadcap.task_from_dict(seed_dict(solver={"lp_solver": "gurobo"}))


def test_initial_trajectory_that_does_not_fit(seed_task):
    other = loadcap.quintic([0.0, 0.0], [0.1, 0.1], 0.65, 20)
    with pytest.raises(InputError, match="initial trajectory has 2 joints, the robot 3"):
        loadcap.solve(seed_task, initial=other)
    slow = loadcap.quintic(seed_task.start, seed_task.goal, 1.0, 20)
    with pytest.raises(InputError, match="lasts 1 s, the task 0.65 s"):
        loadcap.solve(seed_task, initial=slow)
    elsewhere = loadcap.quintic(seed_task.goal, seed_task.start, 0.65, 20)
    with pytest.raises(InputError, match="start"):
        loadcap.solve(seed_task, initial=elsewhere)
