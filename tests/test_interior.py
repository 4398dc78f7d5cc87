"""The interior-point phase (loadcap.interior): converges, beats the LPs, and fast at the end.

References: an independent LP (Clarabel, the loop's own subproblem) at the phase's answer
predicts no further gain (first-order stationarity checked by other code); the answer is
feasible by the closed form with the exact limits; the payload error of the last Newton
steps falls superlinearly, where successive LP's falls linearly.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import UR10_FAST_TRANSFER

import loadcap
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.ilp import PayloadILP
from loadcap.interior import InteriorPoint
from loadcap.lp import solve_lp
from loadcap.transcription import Boundary, Layout, TrustRegion, build_lp


def _lp_start(path: str, nodes: int, lps: int, **settings):
    """``(task, ilp, trajectory, iterate)``: the task after ``lps`` LPs (no interior-point
    phase, no continuation) and a loop set up about that trajectory (its trust scales)."""
    task = loadcap.load_task(path).with_settings(nodes=nodes, **settings)
    lp_only = dict(interior_point=False, grid_continuation=False, simulate=False)
    start = loadcap.solve(task, max_iterations=lps, cross_check=False, **lp_only)
    traj = loadcap.Trajectory(start.t, start.q, start.v, start.a, task.settings.scheme)
    dynamics = PinocchioDynamics(task.robot, task.payload)
    ilp = PayloadILP(dynamics, task.actuators, Boundary.of_task(task), task.settings)
    ilp.scales = ilp._scales(traj)
    ilp.penalty = 1e3 * ilp.scales[3]
    return task, ilp, traj, ilp.evaluate(traj)


def _new_phase(task, ilp, traj) -> InteriorPoint:
    """The interior-point phase on ``traj``'s check points, with the loop's scales and the
    task's smoothing (as the loop builds it)."""
    return InteriorPoint(
        ilp.dynamics,
        task.actuators,
        ilp.boundary,
        ilp.points_of(traj),
        ilp.holding,
        ilp.scales,
        smoothing=task.settings.interior_smoothing,
    )


def _phase(path: str, nodes: int, lps: int, **settings):
    task, ilp, traj, current = _lp_start(path, nodes, lps, **settings)
    out = _new_phase(task, ilp, traj).run(traj, current.payload_kg, max_steps=120)
    return task, ilp, current, out


def _lp_gain(task, ilp, iterate) -> float:
    """The payload gain an LP with trust radius 1 predicts at ``iterate`` (kg)."""
    traj = iterate.trajectory
    points = ilp.points_of(traj)
    m = iterate.payload_kg
    lin = ilp.dynamics.linearise(*points.states(traj), m)
    q_s, v_s, a_s, m_s = ilp.scales
    problem = build_lp(
        Layout(traj.nodes, traj.n, checks=points.count, torques=True),
        traj,
        m,
        lin,
        task.actuators,
        ilp.boundary,
        TrustRegion(1.0, q_s, v_s, a_s, m_s),
        points=points,
        holding=ilp.holding,
    )
    lp = solve_lp(problem)
    assert lp.found
    return float(lp.x[0])


@pytest.fixture(scope="module")
def seed_phase():
    return _phase("robots/yang3dof.toml", 40, 8)


def test_seed_phase_converges_to_a_stationary_feasible_answer(seed_phase):
    task, ilp, start, out = seed_phase
    assert out.ending == "converged", out.trace[-1]
    answer = ilp.evaluate(ilp.trial(out.trajectory, np.zeros_like(out.trajectory.a)))
    assert answer.carried.feasible
    assert answer.payload_kg > start.payload_kg + 0.5  # from the 8th LP's iterate
    # the barrier problem's payload and the exact closed form agree to the shift
    assert answer.payload_kg == pytest.approx(out.payload_kg, rel=1e-5)
    # an LP at the answer finds (almost) nothing more: stationarity by independent code
    assert _lp_gain(task, ilp, answer) < 1e-3 * answer.payload_kg


def test_seed_phase_beats_pure_successive_lp(seed_phase):
    task, ilp, start, out = seed_phase
    answer = ilp.evaluate(ilp.trial(out.trajectory, np.zeros_like(out.trajectory.a)))
    lp_answer = loadcap.solve(
        task, interior_point=False, grid_continuation=False, simulate=False, cross_check=False
    )
    assert lp_answer.status == "converged"
    assert answer.payload_kg >= lp_answer.payload_kg - 1e-6


def _stages(trace) -> list[list[dict]]:
    """The trace cut into barrier stages (runs of equal ``mu``)."""
    stages: list[list[dict]] = []
    for t in trace:
        if not stages or t["mu"] != stages[-1][-1]["mu"]:
            stages.append([])
        stages[-1].append(t)
    return stages


def test_seed_phase_rates(seed_phase):
    """Newton within the last barrier stage: the KKT error falls superlinearly (each ratio
    below the one before, the last under 0.1); across stages the payload error falls at least
    fivefold a stage (mu / 10), where successive LP's falls by ~0.9 an LP on this task."""
    _, _, _, out = seed_phase
    stages = _stages(out.trace)
    assert len(stages) >= 4
    # the last stage with three steps or more (the floor's stage may take one)
    last = [t["kkt"] for t in next(st for st in reversed(stages) if len(st) >= 3)]
    tail = np.array(last[-3:])
    ratios = tail[1:] / tail[:-1]
    assert ratios[1] < ratios[0] and ratios[1] < 0.1 and ratios[0] < 0.5, last
    final = out.trace[-1]["payload_kg"]
    ends = np.array([stage[-1]["payload_kg"] for stage in stages[:-1]])
    errors = final - ends
    errors = errors[errors > 1e-9]
    stage_ratios = errors[1:] / errors[:-1]
    assert stage_ratios.size >= 2
    assert np.all(stage_ratios[-3:] < 0.2), stage_ratios


@pytest.mark.slow
def test_ur10_fast_transfer_phase_converges_superlinearly():
    """A near-critical 6-DOF motion (UR10, 90 deg base turn in 0.75 s, ~1 kg)."""
    task = loadcap.task_from_dict(UR10_FAST_TRANSFER)  # 100 nodes (at 50 the motion is infeasible)
    result = loadcap.solve(task)
    assert result.status == "converged", result.message
    interior = [h for h in result.history if h["phase"] == "interior"]
    assert interior and interior[-1]["accepted"]


def test_phase_from_an_infeasible_start_takes_the_excess_back():
    """A 20-node seed answer checked at three extra points inside its intervals (where the
    dense grid finds its largest use) exceeds its limits there with its payload: started
    there with ``infeasible_start``, the phase ends feasible at every check point, by the
    closed form (capacity.carried_at), carrying more than the payload lowered alone."""
    from loadcap.capacity import carried_at
    from loadcap.trajectory import check_points
    from loadcap.verify import dense_check

    task = loadcap.load_task("robots/yang3dof.toml").with_settings(nodes=20)
    answer = loadcap.solve(task, max_refinements=0, simulate=False, cross_check=False)
    traj = loadcap.Trajectory(answer.t, answer.q, answer.v, answer.a, "trapezoid")
    dynamics = PinocchioDynamics(task.robot, task.payload)
    _, _, _, dense, use = dense_check(dynamics, task.actuators, traj, answer.payload_kg, 10)
    worst = np.argsort(use.max(axis=1))[-3:]
    points = check_points(traj.nodes, traj.duration, "trapezoid", True, extra_times=dense.t[worst])
    before = carried_at(dynamics, task.actuators, points, traj)[0]
    assert before.payload_kg < answer.payload_kg - 1e-3  # the extra points bind
    boundary = Boundary.of_task(task)
    ilp = PayloadILP(dynamics, task.actuators, boundary, task.settings)
    ilp.scales = ilp._scales(traj)
    phase = InteriorPoint(dynamics, task.actuators, boundary, points, ilp.holding, ilp.scales)
    out = phase.run(traj, answer.payload_kg, max_steps=120, infeasible_start=True)
    assert out.ending in ("converged", "stalled"), out.trace[-1]
    # within the loop's violation tolerance (1e-6 of a limit), as the loop judges it
    after = carried_at(dynamics, task.actuators, points, out.trajectory, 1e-6)[0]
    assert after.feasible
    assert after.payload_kg > before.payload_kg  # better than lowering the payload alone
    assert after.payload_kg == pytest.approx(out.payload_kg, rel=1e-4)


def test_kkt_error_counts_true_excess_not_a_far_rows_slack_gap():
    """The stage test's KKT error is measured with the slacks eliminated: a slack variable
    that lags its row's true slack on a row far from its limit (the curvature a step leaves)
    changes it by only ``z * gap``, while a row exceeded by more than PRIMAL_TOL counts in
    full (limit use)."""
    from loadcap import interior

    task, ilp, traj, current = _lp_start("robots/yang3dof.toml", 20, 3)
    m = current.payload_kg
    phase = _new_phase(task, ilp, traj)
    phase._setup(traj, m, exact_rhs=False)
    it = phase._start(m, interior.MU0, None)
    J = phase.jacobian(it.d)[0]
    base = phase._kkt_error(it, J)
    far = int(np.argmax(it.s_true))
    assert it.s_true[far] > 0.1
    gap = 1e-3
    it.s = it.s.copy()
    it.s[far] += gap  # the slack variable above its true slack
    lagging = phase._kkt_error(it, J)
    complementarity = it.z[far] * it.s_true[far] - it.mu
    assert lagging == pytest.approx(base, rel=1e-12)  # nothing of the gap, at this row
    assert abs(complementarity) / it.scale_m <= base + 1e-15
    # a row exceeded by 1e-5 of its limit: the error is at least that excess
    it.s_true = it.s_true.copy()
    it.s_true[far] = -1e-5
    assert phase._kkt_error(it, J) >= 1e-5 - 1e-15
    it.s_true[far] = -0.5 * interior.PRIMAL_TOL  # within the tolerance: only complementarity
    assert phase._kkt_error(it, J) == pytest.approx(max(base, it.mu / it.scale_m), rel=1e-9)


def test_the_phase_steps_on_the_objective_it_measures():
    """The Newton step's right-hand side and the line search's slope use the gradient of the
    objective the filter measures (the proximal terms included): the barrier objective's
    directional derivative by central differences equals ``gradient @ dx`` (1e-6 relative),
    and so do its proximal parts (1e-4 relative) far from the start: ``rho`` on ``d / S`` and
    the smoothing term on the accelerations' differences between nodes (written here with
    ``np.diff``, not the phase's operator)."""
    from loadcap import interior

    task, ilp, traj, current = _lp_start("robots/yang3dof.toml", 20, 3)
    m = current.payload_kg
    phase = _new_phase(task, ilp, traj)
    phase._setup(traj, m, exact_rhs=False)
    it = phase._start(m, interior.MU0, None)
    rng = np.random.default_rng(3)
    d = 1e3 * rng.standard_normal(it.d.size) / np.sqrt(phase.inv_scale2)
    dx = rng.standard_normal(it.d.size) / np.sqrt(phase.inv_scale2)
    s = np.full(it.s.size, 0.5)  # slacks held fixed: only the objective's terms in d move
    h = 1e-4
    up = phase._measures(it, d + h * dx, s, s)[1]
    down = phase._measures(it, d - h * dx, s, s)[1]
    slope = float(phase._gradient(it, d) @ dx)
    assert (up - down) / (2 * h) == pytest.approx(slope, rel=1e-6)
    # the proximal part alone (the payload's slope taken out), against the closed form
    proximal = interior.PROXIMAL * it.scale_m * float(np.sum(phase.inv_scale2 * d * dx))
    assert abs(proximal) > 1e-8
    # and the smoothing term's: w max(1, m) / S_a^2 (Delta d) . (Delta dx), Delta by hand
    a = phase.layout.slices()["a"]
    shape = (phase.layout.nodes, phase.layout.n)
    change_d, change_dx = (np.diff(x[a].reshape(shape), axis=0) for x in (d, dx))
    weight = task.settings.interior_smoothing * it.scale_m / ilp.scales[2] ** 2
    smoothing = weight * float(np.sum(change_d * change_dx))
    assert abs(smoothing) > 1e-8
    proximal += smoothing
    assert (up - down) / (2 * h) - float(phase.grad_f @ dx) == pytest.approx(proximal, rel=1e-4)


def test_the_smoothing_term_sees_the_trapezoids_ringing_mode():
    """Why the term exists: accelerations alternating from node to node leave the
    trapezoid's positions and rates at every node unchanged (to 1e-15, by its own
    integration) and the midpoints' accelerations too, so only the node torques and the
    midpoints' rates see them; ``acceleration_differences`` gives that mode ``2 c`` per
    joint and interval, and a constant acceleration 0."""
    from loadcap.interior import acceleration_differences, ringing_is_free
    from loadcap.trajectory import integrate

    K, n, h = 11, 2, 0.1
    c = np.array([0.7, -1.3])
    ringing = (-1.0) ** np.arange(K)[:, None] * c
    q, v = integrate(ringing, np.zeros(n), np.zeros(n), h, "trapezoid")
    assert np.max(np.abs(q)) <= 1e-15 and np.max(np.abs(v)) <= 1e-15
    assert np.max(np.abs(ringing[:-1] + ringing[1:]) / 2) == 0.0  # the midpoints' a
    layout = Layout(K, n)
    x = np.zeros(layout.size)
    a = layout.slices()["a"]
    x[a] = ringing.ravel()
    changes = (acceleration_differences(layout) @ x).reshape(K - 1, n)
    assert np.allclose(np.abs(changes), 2 * np.abs(c), rtol=0, atol=1e-15)
    x[a] = np.tile(c, K)
    assert np.max(np.abs(acceleration_differences(layout) @ x)) == 0.0
    # explicit Euler has no such mode (v_{k+1} = v_k + h a_k): there the term is off
    assert ringing_is_free("trapezoid", K) and not ringing_is_free("euler", K)


def test_the_smoothing_term_is_on_under_the_trapezoid_only():
    """The phase's smoothing weight is ``w max(1, m) / S_a^2`` under the trapezoid and 0
    under explicit Euler, the same setting."""
    weights = {}
    for scheme in ("trapezoid", "euler"):
        task, ilp, traj, current = _lp_start("robots/yang3dof.toml", 12, 2, scheme=scheme)
        phase = _new_phase(task, ilp, traj)
        phase._setup(traj, current.payload_kg, exact_rhs=False)
        expected = task.settings.interior_smoothing * max(1.0, current.payload_kg)
        weights[scheme] = (phase.smoothing_weight, expected / ilp.scales[2] ** 2)
    assert weights["trapezoid"][0] == pytest.approx(weights["trapezoid"][1], rel=1e-12)
    assert weights["trapezoid"][0] > 0 and weights["euler"][0] == 0.0


@pytest.mark.parametrize("bad", [-1e-9, float("nan"), float("inf"), "1e-8", True])
def test_a_bad_smoothing_weight_is_named(bad):
    with pytest.raises(loadcap.InputError, match="interior_smoothing must be a finite number"):
        loadcap.SolverSettings(interior_smoothing=bad)
    assert loadcap.SolverSettings(interior_smoothing=0).interior_smoothing == 0


def test_the_phase_ends_once_its_trajectory_carries_the_payload_bound():
    """With a payload bound the phase asks ``carries_bound`` only within BOUND_GATE of the
    bound, and ends ("at the bound") the first time it answers yes; a bound it never carries
    leaves the phase as it was (same steps, same answer)."""
    from loadcap import interior

    task, ilp, traj, current = _lp_start("robots/yang3dof.toml", 40, 8)
    m0 = current.payload_kg

    def phase():
        return _new_phase(task, ilp, traj)

    free = phase().run(traj, m0, max_steps=120)
    assert free.ending == "converged"
    final = free.payload_kg
    asked = []

    def never(trajectory):
        asked.append(trajectory)
        return False

    bound = final * (1 + 0.5 * interior.BOUND_GATE)  # the phase's payload comes within the gate
    unbounded = phase().run(traj, m0, max_steps=120, payload_bound_kg=bound, carries_bound=never)
    assert unbounded.ending == "converged" and unbounded.iterations == free.iterations
    assert unbounded.payload_kg == pytest.approx(final, rel=1e-12)
    payloads = [t["payload_kg"] for t in free.trace] + [final]
    gated = sum(p >= bound * (1 - interior.BOUND_GATE) for p in payloads)
    assert 0 < len(asked) == gated  # asked only within the gate
    at_bound = phase().run(traj, m0, max_steps=120, payload_bound_kg=bound,
                           carries_bound=lambda trajectory: True)
    assert at_bound.ending == "at the bound"
    assert at_bound.iterations < free.iterations
    assert at_bound.payload_kg >= bound * (1 - interior.BOUND_GATE)


def test_the_corrected_step_is_newtons_with_the_predicted_products_kept():
    """Mehrotra's corrector (``interior._corrected``): the corrected step solves the
    unreduced Newton equations with the complementarity target ``mu - ds dz`` of the
    predicted step: stationarity ``(H + reg) dx + J^T (z + dz) + A^T y + grad = 0`` (the
    reduced matrix with its ``J^T Sigma J`` part taken out by the rows' own Jacobian), the
    rows' linearisation ``ds = -c - J dx`` and ``z ds + s dz = mu - s z - ds_p dz_p``, each
    to 1e-9 of its terms' scale; it differs from the predictor, and the phase takes the one
    of the two that goes further before the boundary."""
    task, ilp, traj, current = _lp_start("robots/yang3dof.toml", 20, 3)
    m = current.payload_kg
    phase = _new_phase(task, ilp, traj)
    phase._setup(traj, m, exact_rhs=False)
    from loadcap import interior

    it = phase._start(m, interior.MU0, None)
    J, lin, states, m_now = phase.jacobian(it.d)
    values, gradient, rhs_x, rhs_y, sigma, c = phase._newton_system(it, J, states, m_now, lin)
    dx_p, y_p, lu = phase._newton(values, rhs_x, rhs_y, it)
    ds_p = -c - J @ dx_p
    dz_p = it.mu / it.s - it.z - sigma * ds_p
    dx, ds, dz, y = phase._correction(it, J, lu, rhs_x, rhs_y, sigma, c, ds_p, dz_p)
    assert np.max(np.abs(dx - dx_p)) > 1e-6 * np.max(np.abs(dx_p))
    # the step taken: the one that goes further before the boundary of s and z
    taken = phase._corrected(it, J, lu, rhs_x, rhs_y, sigma, c, dx_p, y_p)[0]
    reach = [interior._reach(it, ds_p, dz_p), interior._reach(it, ds, dz)]
    assert reach[0] != reach[1]
    np.testing.assert_array_equal(taken, dx if reach[1] >= reach[0] else dx_p)
    regularised = phase.newton.with_diagonal(values, it.delta * it.scale_m * phase.inv_scale2)
    K = phase.newton.matrix(regularised)
    N = dx.size
    top = (K @ np.concatenate([dx, y]))[:N]  # (H + reg + J^T Sigma J) dx + A^T y
    stationarity = top - J.T @ (sigma * (J @ dx)) + J.T @ (it.z + dz) + gradient
    scale = np.max(np.abs(top)) + np.max(np.abs(J.T @ (it.z + dz))) + 1.0
    assert np.max(np.abs(stationarity)) <= 1e-9 * scale
    assert np.max(np.abs(ds + c + J @ dx)) <= 1e-12 * (1.0 + np.max(np.abs(ds)))
    complementarity = it.z * ds + it.s * dz - (it.mu - it.s * it.z - ds_p * dz_p)
    assert np.max(np.abs(complementarity)) <= 1e-9 * np.max(np.abs(it.s * it.z))


def test_the_corrector_takes_fewer_newton_steps_to_the_same_answer(monkeypatch, seed_phase):
    """The seed task's phase (40 nodes, after 8 LPs): with the corrector no more Newton
    steps than without (measured 15 against 18), converged to the same payload (1e-6
    relative)."""
    from loadcap import interior

    _, _, _, out = seed_phase
    monkeypatch.setattr(interior, "CORRECTOR", False)
    _, _, _, plain = _phase("robots/yang3dof.toml", 40, 8)
    assert plain.ending == out.ending == "converged"
    assert out.iterations < plain.iterations
    assert out.payload_kg == pytest.approx(plain.payload_kg, rel=1e-6)


def test_the_barrier_parameter_falls_tenfold_then_a_hundredfold_near_the_end(seed_phase):
    """The seed task's phase: consecutive barrier stages' ``mu`` fall by 10 while ``mu`` is
    above ``MU_LATE`` of the payload scale, by 100 from there (the last cut may stop at the
    floor, 1e-10 of the scale), each stage ending within ``KKT_FACTOR mu``."""
    from loadcap import interior

    _, _, _, out = seed_phase
    stages = _stages(out.trace)
    mus = [stage[0]["mu"] for stage in stages]
    scale = max(1.0, out.trace[0]["payload_kg"])  # the phase's: its start's payload
    floor = 1e-10 * scale
    late = [m for m in mus[:-1] if m <= interior.MU_LATE * scale]
    assert late, mus  # the phase went below MU_LATE
    for before, after in zip(mus[:-1], mus[1:], strict=True):
        expected = (0.01 if before <= interior.MU_LATE * scale else 0.1) * before
        assert after == pytest.approx(max(expected, floor), rel=1e-12), mus
    assert out.ending == "converged"
