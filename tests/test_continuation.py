"""Grid continuation and refinement until verified (:mod:`loadcap.continuation`).

The answers are checked with the independent helpers of ``test_properties`` (Pinocchio
models built here from the URDF, the limits recomputed from the actuators' numbers), the
interpolation against the closed-form quintic.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROOT, UR10_FAST_TRANSFER
from test_properties import limit_use, loaded_model, rnea

import loadcap
from loadcap.continuation import (
    blend,
    grid_schedule,
    refinable,
    refined_nodes,
    transfer,
    warm_start,
)
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.errors import InputError
from loadcap.settings import SolverSettings
from loadcap.trajectory import project_to_goal, quintic
from loadcap.verify import Verification

SEED_TASK = ROOT / "robots" / "yang3dof.toml"


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(SEED_TASK)


@pytest.fixture(scope="module")
def seed_pair(seed_task):
    """The seed task at 100 nodes with continuation (the default) and solved directly."""
    return loadcap.solve(seed_task), loadcap.solve(seed_task, grid_continuation=False)


# ------------------------------------------------------------------ the schedule


@pytest.mark.parametrize(
    ("nodes", "changes", "expected"),
    [
        (100, {}, [26, 100]),
        (100, {"coarse_nodes": 13, "grid_ratio": 2.0}, [14, 26, 51, 100]),
        (400, {}, [26, 101, 400]),
        (40, {}, [25, 40]),
        (30, {}, [30]),  # 25 nodes would keep more than two thirds of the intervals
        (100, {"grid_continuation": False}, [100]),
    ],
)
def test_grid_schedule(nodes, changes, expected):
    settings = SolverSettings(**changes)
    schedule = grid_schedule(nodes, settings)
    assert schedule == expected
    for coarse, fine in zip(schedule, schedule[1:], strict=False):
        assert coarse >= settings.coarse_nodes
        assert 3 * (coarse - 1) <= 2 * (fine - 1)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("coarse_nodes", 4),
        ("coarse_nodes", 2.5),
        ("grid_ratio", 1.5),
        ("grid_ratio", float("nan")),
        ("coarse_improvement_tolerance", 0.0),
        ("max_refinements", -1),
        ("max_nodes", 5000),
        ("grid_continuation", "yes"),
    ],
)
def test_bad_grid_settings_are_named(name, value):
    with pytest.raises(InputError, match=name):
        SolverSettings(**{name: value})


def test_refined_nodes_halve_every_interval_up_to_the_cap():
    s = SolverSettings(max_nodes=150)
    assert refined_nodes(20, s) == 39
    assert refined_nodes(100, s) == 150
    assert refined_nodes(150, s) is None


def _verification(dense: float, range_violation: float, reasons: list[str]) -> Verification:
    return Verification(
        correction_max=0.0,
        correction_rl_max=None,
        model_discrepancy=None,
        node_use_max=1.0,
        dense_use_max=dense,
        dense_factor=10,
        dense_worst={},
        range_violation=range_violation,
        simulation={},
        passed=not reasons,
        reasons=reasons,
    )


def test_only_mesh_failures_are_refined():
    s = SolverSettings()  # dense tolerance 2 %
    assert refinable(_verification(1.05, 0.0, ["dense"]), 1e-4, s)
    assert refinable(_verification(1.0, 1e-3, ["range"]), 1e-4, s)
    assert refinable(_verification(1.05, 1e-3, ["dense", "range"]), 1e-4, s)
    assert not refinable(_verification(1.01, 0.0, []), 1e-4, s)  # passed
    # a correction-torque failure as well: a finer grid cannot fix it
    assert not refinable(_verification(1.05, 0.0, ["dense", "correction"]), 1e-4, s)
    assert not refinable(_verification(1.0, 0.0, ["correction"]), 1e-4, s)


# ------------------------------------------------------------------ interpolation


def _closed_form_quintic(start, goal, t, duration):
    s = (t / duration)[:, None]
    return start + (goal - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
@pytest.mark.parametrize(("coarse", "fine"), [(26, 100), (20, 39), (51, 26)])
def test_transfer_keeps_the_scheme_and_the_ends(scheme, coarse, fine):
    start, goal, duration = np.array([0.0, 0.5, 0.5]), np.array([0.3, -0.2, 0.0]), 0.65
    source = quintic(start, goal, duration, coarse, scheme)
    moved = transfer(source, fine)
    assert moved.nodes == fine and moved.scheme == scheme
    np.testing.assert_allclose(moved.t, np.linspace(0.0, duration, fine), atol=1e-15)
    assert moved.residual() <= 1e-12
    np.testing.assert_allclose(moved.q[0], start, atol=1e-15)
    np.testing.assert_allclose(moved.v[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(moved.q[-1], goal, atol=1e-12)
    np.testing.assert_allclose(moved.v[-1], 0.0, atol=1e-12)
    # close to the motion it came from: within the coarser grid's discretisation error
    h = duration / (min(coarse, fine) - 1)
    order = 2 if scheme == "trapezoid" else 1
    error = np.abs(moved.q - _closed_form_quintic(start, goal, moved.t, duration)).max()
    assert error <= 5 * h**order * np.abs(goal - start).max(), error  # measured: <= 2.9


# ------------------------------------------------------------------ continuation


def test_continuation_gives_the_direct_payload_on_the_seed_task(seed_pair):
    continued, direct = seed_pair
    assert continued.status == direct.status == "converged", (continued.message, direct.message)
    # both are the 100-node optimum up to the stopping rule (0.01 % of the payload per unit
    # trust region; measured: the two differ by 0.03 %)
    assert continued.payload_kg == pytest.approx(direct.payload_kg, rel=2e-3)
    assert continued.t.size == direct.t.size == 100


def test_the_grids_are_reported(seed_pair):
    continued, direct = seed_pair
    assert [(g["nodes"], g["purpose"]) for g in continued.grids] == [
        (26, "coarse"),
        (100, "requested"),
    ]
    assert [(g["nodes"], g["purpose"]) for g in direct.grids] == [(100, "requested")]
    for result in seed_pair:
        assert sum(g["subproblems"] for g in result.grids) == result.iterations
        assert result.grids[-1]["payload_kg"] == pytest.approx(result.payload_kg, rel=1e-12)
        assert result.grids[-1]["verified"] is True
        assert result.grids[-1]["dense_use_max"] == result.verification["dense_use_max"]
        assert all(g["status"] == "converged" and g["time_s"] > 0 for g in result.grids)
        per_grid = [sum(h["nodes"] == g["nodes"] for h in result.history) for g in result.grids]
        assert per_grid == [g["subproblems"] for g in result.grids]
    # the coarse grid's answer is a start, not the answer: it carries less at 26 nodes
    assert continued.grids[0]["payload_kg"] < continued.payload_kg
    text = continued.summary()
    assert "grids:           26 nodes (coarse:" in text and "-> 100 nodes (requested:" in text
    again = loadcap.PayloadResult.from_json(continued.to_json())
    assert again.grids == continued.grids



def test_a_warm_grid_opens_with_the_interior_phase(seed_pair):
    """The requested grid starts from the coarse answer interpolated (its active set known,
    its limits held): the interior-point phase at once, no LP, and it converges (the grid's
    only subproblem); the payload is the direct solve's (the other test) and above the coarse
    grid's."""
    continued, direct = seed_pair
    fine = [h for h in continued.history if h["nodes"] == 100]
    assert [h["phase"] for h in fine] == ["interior"], fine
    assert fine[0]["accepted"] and "converged" in fine[0]["lp_status"]
    assert [g["subproblems"] for g in continued.grids][-1] == 1
    coarse = [h for h in continued.history if h["nodes"] == 26]
    assert fine[0]["payload_kg"] > max(h["payload_kg"] for h in coarse)
    # the direct solve starts cold: three accepted LPs at least before its phase
    first = next(k for k, h in enumerate(direct.history) if h["phase"] == "interior")
    assert sum(h["accepted"] for h in direct.history[:first]) >= 3


def test_a_coarse_grid_ends_after_its_interior_phase_even_unconverged(seed_task):
    """With too few Newton steps for the coarse grid's phase to converge, the coarse grid
    still ends right after it (its answer only starts the next grid: no LPs after it), and
    the requested grid finishes the job: converged and verified, the seed's payload."""
    result = loadcap.solve(seed_task, interior_steps=4)
    coarse = [h for h in result.history if h["nodes"] == 26]
    assert coarse[-1]["phase"] == "interior", coarse[-1]
    assert "out of steps" in coarse[-1]["lp_status"], coarse[-1]["lp_status"]
    assert sum(h["phase"] == "interior" for h in coarse) == 1
    assert result.grids[0]["status"] == "converged"
    assert result.status == "converged", result.message
    assert result.payload_kg == pytest.approx(86.47, rel=2e-3)


def test_the_iteration_limit_is_shared_by_the_grids(seed_task):
    result = loadcap.solve(seed_task, max_iterations=4, second_order=False)
    assert result.status == "max_iterations", result.message
    assert result.iterations == 4 == sum(g["subproblems"] for g in result.grids)
    # spent on the coarse grid: its answer, on its grid, is the answer (and its "before")
    assert [g["nodes"] for g in result.grids] == [26] and result.t.size == 26
    assert result.payload_kg >= result.payload_before_kg > 0


# ------------------------------------------------------------------ refinement


def _euler_dense_use(task, result, factor: int = 10) -> float:
    """Largest limit use between the nodes of an explicit-Euler answer (q and v linear,
    a held), recomputed with a Pinocchio model built here."""
    model = loaded_model(
        task.robot.urdf_path,
        task.robot.payload_frame,
        result.payload_kg,
        task.payload.com_offset,
        task.payload.unit_inertia,
    )
    t, q, v, a = result.t, result.q, result.v, result.a
    s = (np.arange(factor) / factor)[None, :, None]
    h = t[1] - t[0]
    qd = (q[:-1, None] + s * h * v[:-1, None]).reshape(-1, q.shape[1])
    vd = (v[:-1, None] + s * h * a[:-1, None]).reshape(-1, q.shape[1])
    ad = np.repeat(a[:-1], factor, axis=0)
    use = limit_use(task.actuators.to_dict(), rnea(model, qd, vd, ad), vd)
    return float(use.max())


def test_refinement_makes_a_failing_grid_pass(seed_task):
    # explicit Euler is first order: at 20 nodes its answer exceeds the limits between the
    # nodes by ~10 %, at 39 nodes by ~5 %
    settings = {"scheme": "euler", "nodes": 20, "dense_tolerance": 0.07, "point_refinement": False}
    unrefined = loadcap.solve(seed_task, max_refinements=0, **settings)
    assert unrefined.status == "unverified", unrefined.message
    assert _euler_dense_use(seed_task, unrefined) > 1.07
    assert "max_refinements = 0" in unrefined.message

    result = loadcap.solve(seed_task, **settings)
    assert result.status == "converged", result.message
    assert [(g["nodes"], g["purpose"], g["verified"]) for g in result.grids] == [
        (20, "requested", False),
        (39, "refined", True),
    ]
    assert result.grids[0]["dense_use_max"] > 1.07
    assert result.t.size == 39
    assert _euler_dense_use(seed_task, result) <= 1.07
    assert "refined to 39 nodes (on the requested 20" in result.message
    assert result.iterations == sum(g["subproblems"] for g in result.grids)


def _records_of_grids(result) -> list[list[dict]]:
    """The result's history cut into its grids' records (each grid's ``subproblems``)."""
    out, k = [], 0
    for g in result.grids:
        out.append(result.history[k : k + g["subproblems"]])
        k += g["subproblems"]
    assert k == len(result.history)
    return out


def test_a_refined_grid_opens_with_the_interior_phase(seed_task):
    """Refining the whole grid (no check points added), the re-solve starts from the answer
    interpolated, which carries a payload: it is warm, as the requested grid started from a
    coarse answer is, and opens with the interior-point phase (before, 7 LPs came first on
    the 39-node grid here).  The seed task at 20 nodes solved exactly
    (``interior_smoothing = 0``) exceeds a 0.5 % tolerance between the nodes until 77."""
    result = loadcap.solve(
        seed_task,
        nodes=20,
        dense_tolerance=0.005,
        simulate=False,
        interior_smoothing=0.0,
        point_refinement=False,
    )
    assert result.status == "converged", result.message
    assert [(g["nodes"], g["purpose"]) for g in result.grids][:2] == [
        (20, "requested"),
        (39, "refined"),
    ]
    requested, refined = _records_of_grids(result)[:2]
    assert refined[0]["phase"] == "interior", refined
    assert refined[0]["accepted"] and "converged" in refined[0]["lp_status"]
    # measured 86.34 kg on 39 nodes against 85.90 on 20: the phase climbed, it did not only
    # take the interpolated answer's excess back
    assert refined[0]["payload_kg"] > result.grids[0]["payload_kg"] == requested[-1]["payload_kg"]
    assert result.grids[-1]["verified"] is True


def test_check_points_where_the_excess_is_make_the_same_grid_pass(seed_task):
    """The seed task at 20 nodes, solved exactly (``interior_smoothing = 0``: the answer
    rides the trapezoid's ringing), exceeds its limits between the check points by ~1.8 %
    in one interval: with a 0.5 % tolerance, one check point at the dense point of largest
    excess, on the same grid, makes it pass; the dense check of independent code (the
    scheme's curves, every limit row) then finds at most the tolerance.  With the default
    smoothing the same solve passes on its first grid (measured 0.12 % over, 85.8936 kg
    against the exact 85.8946), within 2e-4 of the payload."""
    smooth = loadcap.solve(seed_task, nodes=20, dense_tolerance=0.005, simulate=False)
    assert smooth.status == "converged", smooth.message
    assert [g["nodes"] for g in smooth.grids][-1:] == [20] and smooth.grids[-1]["verified"]
    assert not smooth.grids[-1].get("check_points_added")
    result = loadcap.solve(
        seed_task, nodes=20, dense_tolerance=0.005, simulate=False, interior_smoothing=0.0
    )
    assert smooth.payload_kg == pytest.approx(result.payload_kg, rel=2e-4)
    assert result.status == "converged", result.message
    assert [g["nodes"] for g in result.grids][-2:] == [20, 20]
    first, last = result.grids[-2], result.grids[-1]
    assert first["verified"] is False and first["dense_use_max"] > 1.005
    assert last["verified"] is True and last["check_points_added"] >= 1
    assert "added check points" in result.message
    # the re-solve starts from the answer itself: warm, the interior-point phase first
    assert _records_of_grids(result)[-1][0]["phase"] == "interior"
    traj = loadcap.Trajectory(result.t, result.q, result.v, result.a, "trapezoid")
    dynamics = PinocchioDynamics(seed_task.robot, seed_task.payload)
    dense = traj.dense(10)
    tau = dynamics.inverse_dynamics(dense.q, dense.v, dense.a, result.payload_kg)
    c_tau, c_v, rhs = seed_task.actuators.inequalities()
    use = (c_tau[None] * tau[:, None, :] + c_v[None] * dense.v[:, None, :]) / rhs[None]
    assert use.max() <= 1.005 + 1e-9
    assert result.iterations == sum(g["subproblems"] for g in result.grids)


def test_no_point_refinement_without_refinements(seed_task):
    result = loadcap.solve(seed_task, scheme="euler", nodes=20, max_refinements=0)
    assert result.status == "unverified", result.message
    assert [g["nodes"] for g in result.grids] == [20]


@pytest.mark.parametrize(
    ("caps", "grids", "words"),
    [
        ({"max_refinements": 1}, [20, 39], "max_refinements = 1"),
        ({"max_nodes": 30}, [20, 30], "max_nodes = 30"),
    ],
)
def test_refinement_stops_at_its_cap_as_unverified(seed_task, caps, grids, words):
    result = loadcap.solve(seed_task, scheme="euler", nodes=20, point_refinement=False, **caps)
    assert result.status == "unverified", result.message
    assert [g["nodes"] for g in result.grids] == grids
    assert [g["verified"] for g in result.grids] == [False, False]
    assert words in result.message and "is reached" in result.message
    assert _euler_dense_use(seed_task, result) > 1.02  # the answer really fails the check
    assert result.t.size == grids[-1]


# ------------------------------------------------------------------ warm starts


class _SpeedLimited:
    """A stand-in for the loop's judgement of a start: it carries a payload when its peak
    speed is within ``limit``, the more the faster it is (as an answer riding its limits
    does); otherwise its merit is minus the excess."""

    def __init__(self, limit: float) -> None:
        self.limit = limit

    def merit(self, trajectory):
        peak = float(np.abs(trajectory.v).max())
        return (True, peak) if peak <= self.limit else (False, self.limit - peak)


def _run_of(trajectory):
    iterate = SimpleNamespace(carried=SimpleNamespace(feasible=True), trajectory=trajectory)
    return SimpleNamespace(outcome=SimpleNamespace(iterate=iterate, accepted=[(0, iterate)]))


@pytest.mark.parametrize(
    ("limit", "expected"),
    [
        (2.0, "moved"),  # the interpolated answer carries: taken as it is
        (1.8, 0.75),  # the largest weight of BLENDS whose blend carries
        (1.4, "anchor"),  # nothing carries: the smaller excess
    ],
)
def test_warm_start_blends_towards_a_start_that_carries(limit, expected):
    start, goal, duration = np.zeros(1), np.ones(1), 1.0
    answer = quintic(start, goal, duration, 26)  # peak speed ~1.875 rad/s
    third = np.linspace(0.0, duration, 100) < duration / 3
    last = np.linspace(0.0, duration, 100) > 2 * duration / 3
    a = (4.5 * third - 4.5 * last)[:, None]  # bang-coast-bang: peak ~1.5 rad/s
    anchor = project_to_goal(a, start, start, goal, start, duration, "trapezoid")
    chosen, weight = warm_start(_run_of(answer), 100, _SpeedLimited(limit), lambda nodes: anchor)
    assert weight == {"moved": 1.0, "anchor": 0.0}.get(expected, expected)
    moved = transfer(answer, 100)
    if expected == "moved":
        want = moved
    elif expected == "anchor":
        want = anchor
    else:
        want = blend(moved, anchor, expected)
    np.testing.assert_allclose(chosen.q, want.q, atol=1e-12)
    np.testing.assert_allclose(chosen.a, want.a, atol=1e-12)
    assert chosen.residual() <= 1e-12  # a blend keeps the scheme exact
    np.testing.assert_allclose(chosen.q[-1], goal, atol=1e-12)
    if expected == 0.75:  # and the next larger weight would not have carried
        assert np.abs(blend(moved, anchor, 0.9).v).max() > limit >= np.abs(chosen.v).max()


def test_a_start_outside_the_ranges_is_never_the_warm_start(seed_task):
    """A seed-arm motion starting on two range limits (joint1 at -pi, joint3 at -pi/2): the
    coarse answer, interpolated onto 40 nodes, dips 8e-4 rad past joint3's range at a node;
    taken as the start (the ranges are the LP's hard bounds) even the restoration LP was
    infeasible (lp_failure, an iterate 13 % over a limit). Found by the slow property test."""
    lower, upper = seed_task.robot.limits.lower, seed_task.robot.limits.upper
    task = loadcap.Task(
        robot=seed_task.robot,
        actuators=seed_task.actuators,
        start=lower.copy(),
        goal=np.clip(lower + np.radians([0.0, 24.0, 0.0]), lower, upper),
        duration=0.25,
        payload=seed_task.payload,
        settings=seed_task.settings.replace(nodes=40),
        name="seed arm on its range limits",
    )
    result = loadcap.solve(task, simulate=False)
    assert result.status == "converged", result.message
    q = np.asarray(result.q)
    # within the loop's range tolerance at the nodes (1e-6 rad: PayloadILP.merit); the
    # interior-point phase's rows are shifted by 1e-7 (measured here: 5e-8 rad past -pi/2)
    assert np.all(q >= lower - 1e-6) and np.all(q <= upper + 1e-6)
    assert result.payload_kg > 0


def test_an_interrupt_between_grids_keeps_the_coarse_answer(monkeypatch):
    """Ctrl-C (or SIGTERM) while the coarse answer is moved onto the requested grid: the
    result is the coarse grid's answer, status interrupted, not a lost run."""
    import loadcap.continuation as continuation

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(continuation, "warm_start", interrupted)
    task = loadcap.load_task(ROOT / "robots" / "yang3dof.toml").with_settings(nodes=40)
    result = loadcap.solve(task)
    assert result.status == "interrupted"
    assert [g["purpose"] for g in result.grids] == ["coarse"]
    assert result.payload_kg > 80.0  # the coarse grid's answer (86.1 kg at 11 nodes)
    assert len(result.t) == result.grids[0]["nodes"]


def _restore_record(iteration: int, violation: float, accepted: bool = True, payload=1.0):
    from loadcap.ilp import IterationRecord

    return IterationRecord(
        iteration, "restore", payload, 1e-3, 1e-3, 1.0, accepted, 1.0, 0.1, violation, "Solved",
        0.0,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("violations", "accepted", "payload", "creeps"),
    [
        ([1.0, 0.99, 0.985, 0.98], True, 1.0, True),  # 2 % over three LPs: creeping
        ([1.0, 0.9, 0.8, 0.7], True, 1.0, False),  # 30 %: still restoring
        ([1.0, 0.9, 0.8, 0.7], True, 0.0, True),  # 30 % with no payload left to shed
        ([1.0, 0.9, 0.8, 0.7], True, 1e-7, True),  # none, to the LP's rounding
        ([1.0, 0.9, 0.8, 0.7], True, 1e-3, False),  # 1 g is a payload
        ([1.0, 0.7, 0.5, 0.4], True, 0.0, False),  # 60 % with none: still restoring
        ([1.0, 0.99, 0.985, 0.98], False, 1.0, False),  # a rejected LP: the trust region works
        ([0.99, 0.985, 0.98], True, 1.0, False),  # too few LPs to judge
    ],
)
def test_restoration_creeps_on_its_last_lps(violations, accepted, payload, creeps):
    from loadcap.ilp import RESTORE_CREEP, RESTORE_CREEP_UNLOADED, RESTORE_WINDOW, PayloadILP

    history = [_restore_record(k + 1, v, payload=payload) for k, v in enumerate(violations)]
    if not accepted:
        history[-2].accepted = False
    # the cases above are cut for these
    assert (RESTORE_WINDOW, RESTORE_CREEP, RESTORE_CREEP_UNLOADED) == (3, 0.05, 0.5)
    loop = SimpleNamespace(history=history)
    assert PayloadILP._restoration_creeps(SimpleNamespace(), loop) is creeps


@pytest.mark.slow
def test_a_creeping_coarse_restoration_hands_over_to_the_requested_grid():
    """UR10 fast transfer (0.75 s, quick form): infeasible on the 26-node grid; its
    restoration crept (measured: at zero payload from its 8th LP, ~7 % an LP) before it
    hands over. IPOPT on the same
    100-node problem: 0.98622 kg (benchmarks/results/vs_ipopt.md): reached to 1e-4 by the
    exact solve (``interior_smoothing = 0``), and within 0.1 % below by the default one
    (measured 0.98580 kg: the smoothing term's price)."""
    task = loadcap.task_from_dict(UR10_FAST_TRANSFER)
    for smoothing, low, high in ((0.0, 0.98612, 0.98632), (None, 0.98523, 0.98632)):
        changes = {} if smoothing is None else {"interior_smoothing": smoothing}
        result = loadcap.solve(task.with_settings(**changes))
        coarse, requested = result.grids
        assert coarse["status"] == "infeasible" and coarse["subproblems"] <= 12
        assert result.status == "converged"
        assert low <= result.payload_kg <= high, (smoothing, result.payload_kg)
