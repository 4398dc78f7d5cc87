"""The CasADi + IPOPT yardstick of ``benchmarks/vs_ipopt.py`` (skipped without casadi).

* Its RNEA (``benchmarks/_ipopt.py``, written from the model's data) against
  ``pinocchio.rnea`` on a model whose payload body was built here with ``pin.Inertia``,
  at seeded random states, atol 1e-9 N m (measured ~1e-14): the seed arm, UR5, Panda,
  Kinova (continuous joints) and random chains (prismatic, continuous, unaligned axes).
* Its constraints at the starting guess against the same rows evaluated here with Pinocchio
  at the nodes and the midpoints (1e-9 relative).
* Its answers: feasible for Pinocchio's dynamics at the nodes and the midpoints (use
  <= 1 + 1e-6, IPOPT's tolerance is 1e-8); held ends never above the classic answer; on a
  pose held still (start == goal) the held-ends optimum is the pose's static payload, whose
  closed form (``g(q) + m g_1(q)`` within every row) is computed here.
* ``vs_ipopt.py --quick`` runs and prints the tables it promises (no time asserted).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

casadi = pytest.importorskip("casadi")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from random_chain import random_chain_urdf  # noqa: E402
from test_benchmarks import column, load_script, markdown_tables, number  # noqa: E402

import loadcap  # noqa: E402
from loadcap.payload import Payload  # noqa: E402
from loadcap.robot import load_robot  # noqa: E402

_ipopt = load_script("_ipopt")

SEED = 20261215
ATOL = 1e-9
_R = pin.utils.rpyToMatrix(0.3, -0.7, 1.1)
PAYLOADS = {
    "point": Payload(),
    "box": Payload.box((0.1, 0.2, 0.3), (0.05, -0.02, 0.1)),
    "tilted": Payload.from_inertia(1.0, _R @ np.diag([0.002, 0.003, 0.004]) @ _R.T, (0, 0.03, 0)),
}
ROBOTS = {
    "seed": (str(ROOT / "robots" / "yang3dof.urdf"), "tool", None),
    "ur5": ("ur5", "tool0", None),
    "panda": ("panda", "panda_hand_tcp", ["panda_finger_joint1", "panda_finger_joint2"]),
    "kinova": ("kinova", "j2s6s200_end_effector", None),
}


def loaded_model(robot, payload: Payload, mass: float) -> pin.Model:
    """The robot's model with ``mass`` kg of ``payload`` added to the payload frame's body."""
    model = pin.Model(robot.model)
    frame = model.frames[robot.payload_frame_id]
    body = pin.Inertia(mass, np.array(payload.com_offset), mass * np.array(payload.unit_inertia))
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(
        body
    )
    return model


def random_states(robot, count: int, rng: np.random.Generator):
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-3, 3, robot.nv), rng.uniform(-10, 10, robot.nv)


def check_rnea(robot, payload: Payload, rng: np.random.Generator) -> float:
    """Largest |casadi - pinocchio| over random states and masses, N m."""
    rnea = _ipopt.CasadiRNEA(
        robot.model, robot.payload_joint_id, _ipopt.unit_payload(robot, payload)
    ).function()
    worst = 0.0
    for mass in (0.0, 3.7):
        model = loaded_model(robot, payload, mass)
        data = model.createData()
        for q, v, a in random_states(robot, 5, rng):
            ref = pin.rnea(model, data, robot.configuration(q), v, a)
            got = np.array(rnea(q, v, a, mass)).reshape(-1)
            worst = max(worst, float(np.abs(got - ref).max()))
    return worst


@pytest.mark.parametrize("payload", sorted(PAYLOADS))
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_rnea_matches_pinocchio(name, payload):
    source, frame, locked = ROBOTS[name]
    robot = load_robot(source, frame, locked)
    assert check_rnea(robot, PAYLOADS[payload], np.random.default_rng(SEED)) <= ATOL


@pytest.mark.parametrize("seed", range(6))
def test_rnea_matches_pinocchio_on_random_chains(tmp_path, seed):
    rng = np.random.default_rng(SEED + seed)
    path = tmp_path / "chain.urdf"
    path.write_text(random_chain_urdf(rng, 5, prismatic_probability=0.3))
    robot = load_robot(path, "tool")
    kinds = {_ipopt.joint_of(robot.model, j).kind for j in range(1, robot.model.njoints)}
    assert kinds  # a chain with joints
    assert check_rnea(robot, PAYLOADS["tilted"], rng) <= ATOL


def test_random_chains_cover_every_joint_kind(tmp_path):
    """The seeds above exercise prismatic and continuous joints and unaligned axes."""
    shortnames = set()
    for seed in range(6):
        path = tmp_path / f"chain{seed}.urdf"
        path.write_text(
            random_chain_urdf(np.random.default_rng(SEED + seed), 5, prismatic_probability=0.3)
        )
        model = load_robot(path, "tool").model
        shortnames |= {model.joints[j].shortname() for j in range(1, model.njoints)}
    assert any("Prismatic" in s for s in shortnames), shortnames
    assert any("Unbounded" in s for s in shortnames), shortnames
    assert any("Unaligned" in s for s in shortnames), shortnames


# ---------------------------------------------------------------------- the NLP
def seed_task(nodes: int) -> loadcap.Task:
    return loadcap.load_task(ROOT / "robots" / "yang3dof.toml").with_settings(nodes=nodes)


def ur5_hold_task(nodes: int) -> loadcap.Task:
    pose = np.radians([0.0, -100.0, 100.0, -90.0, -90.0, 0.0])
    return loadcap.make_task("ur5", pose, pose, 1.0, payload_frame="tool0", nodes=nodes)


def pin_use(task, q, v, a, mass: float) -> np.ndarray:
    """Largest row use ``(c_tau tau + c_v v) / rhs`` per state ``(C,)``, tau by pin.rnea."""
    model = loaded_model(task.robot, task.payload, mass)
    data = model.createData()
    c_tau, c_v, rhs = task.actuators.inequalities()
    out = []
    for qk, vk, ak in zip(q, v, a, strict=True):
        tau = pin.rnea(model, data, task.robot.configuration(qk), vk, ak)
        out.append((c_tau * tau + c_v * vk) / rhs)
    return np.array(out)  # (C, R, n)


def midpoints(q, v, a, h):
    return (
        q[:-1] + h / 8 * (3 * v[:-1] + v[1:]),
        v[:-1] + h / 8 * (3 * a[:-1] + a[1:]),
        (a[:-1] + a[1:]) / 2,
    )


def test_constraints_at_the_guess_match_pinocchio():
    task = seed_task(12)
    K, n = 12, task.n
    nlp, x0, *_ = _ipopt.build_nlp(task, _ipopt.Formulation(held_ends=False))
    mass = 1.3
    x0 = x0.copy()
    x0[0] = mass
    g = np.array(casadi.Function("g", [nlp["x"]], [nlp["g"]])(x0)).reshape(-1)
    _, q, v, a = (x0[0], *(x0[1:].reshape(3, K, n)))
    R = task.actuators.inequalities()[0].shape[0]
    scheme = g[: 2 * n * (K - 1)]
    assert np.abs(scheme).max() <= 1e-12  # the quintic satisfies the scheme
    at_nodes = g[2 * n * (K - 1) :][: R * n * K]
    at_mids = g[2 * n * (K - 1) + R * n * K :][: R * n * (K - 1)]
    ref_nodes = pin_use(task, q, v, a, mass)  # (K, R, n): the map's column k is (R n) rows
    ref_mids = pin_use(task, *midpoints(q, v, a, task.duration / (K - 1)), mass)
    np.testing.assert_allclose(at_nodes, ref_nodes.reshape(-1), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(at_mids, ref_mids.reshape(-1), rtol=1e-9, atol=1e-9)


def static_payload(task, q) -> float:
    """Largest m with every row of ``g(q) + m g_1(q)`` (v = 0) within its limit."""
    c_tau, _, rhs = task.actuators.inequalities()
    g0 = pin_use(task, [q], [np.zeros(task.n)], [np.zeros(task.n)], 0.0)[0]
    g1 = pin_use(task, [q], [np.zeros(task.n)], [np.zeros(task.n)], 1.0)[0] - g0
    assert np.all(g0 <= 1)
    slope = g1[g1 > 0]
    return float(np.min((1 - g0[g1 > 0]) / slope)) if slope.size else math.inf


def test_answer_is_feasible_for_pinocchio():
    task = seed_task(15)
    res = _ipopt.solve_ipopt(task)
    assert res.found, res.status
    h = task.duration / 14
    for state in ((res.q, res.v, res.a), midpoints(res.q, res.v, res.a, h)):
        assert pin_use(task, *state, res.payload_kg).max() <= 1 + 1e-6
    # and the answer is a real maximum: 1 % more payload breaks a limit on that motion
    assert pin_use(task, res.q, res.v, res.a, 1.01 * res.payload_kg).max() > 1 + 1e-4
    np.testing.assert_allclose(res.q[[0, -1]], [task.start, task.goal], atol=1e-9)
    np.testing.assert_allclose(res.v[[0, -1]], 0.0, atol=1e-9)


def test_held_pose_gives_the_static_payload():
    task = ur5_hold_task(8)
    held = _ipopt.solve_ipopt(task, _ipopt.Formulation(held_ends=True))
    classic = _ipopt.solve_ipopt(task, _ipopt.Formulation(held_ends=False))
    assert held.found and classic.found
    expected = static_payload(task, task.start)
    assert held.payload_kg == pytest.approx(expected, rel=1e-6)
    # free ends let the payload fall at t = 0: more than it can hold still (issue 9)
    assert classic.payload_kg > 1.1 * held.payload_kg


def wrist_turn_task(nodes: int, duration: float) -> loadcap.Task:
    """UR5 turning its last wrist joint by 180 deg (3.2 rad/s limit: >= 0.98 s)."""
    start = np.radians([0.0, -100.0, 100.0, -90.0, -90.0, 0.0])
    goal = start + np.radians([0.0, 0.0, 0.0, 0.0, 0.0, 180.0])
    return loadcap.make_task("ur5", start, goal, duration, payload_frame="tool0", nodes=nodes)


def peak_speed_use(task, res) -> float:
    """Largest |v| / limit on the quadratic rate of every interval (21 points each)."""
    K = res.q.shape[0]
    h = task.duration / (K - 1)
    s = np.linspace(0, h, 21)[:, None, None]
    v = res.v[:-1][None] + res.a[:-1][None] * s + (res.a[1:] - res.a[:-1])[None] * s**2 / (2 * h)
    return float(np.max(np.abs(v) / task.actuators.speed_limits))


def test_rows_at_the_control_points():
    K = 10
    task = wrist_turn_task(K, 1.12)
    n, h = task.n, 1.12 / (K - 1)
    off = _ipopt.Formulation.nodes_only(held_ends=False)
    on = _ipopt.Formulation(midpoints=False, held_ends=False)
    g_off = _ipopt.build_nlp(task, off)[0]["g"]
    nlp, x0, _, _, lbg, ubg, _ = _ipopt.build_nlp(task, on)
    # the extra rows: +-v / velocity at v_k + h a_k / 2, and the ranges at q_k + h v_k / 2,
    # for every joint and interval (the UR5's ranges are all finite)
    assert nlp["g"].numel() - g_off.numel() == 3 * n * (K - 1)
    x = np.random.default_rng(SEED).normal(size=x0.size)
    g = np.array(casadi.Function("g", [nlp["x"]], [nlp["g"]])(x)).reshape(-1)
    _, q, v, a = (x[0], *(x[1:].reshape(3, K, n)))
    b = (v[:-1] + h / 2 * a[:-1]) / task.actuators.velocity  # (K-1, n)
    c = q[:-1] + h / 2 * v[:-1]
    expected = np.concatenate(
        [sign * b[:, i] for sign in (1, -1) for i in range(n)] + [c[:, i] for i in range(n)]
    )
    np.testing.assert_allclose(g[g_off.numel() :], expected, rtol=1e-12, atol=1e-12)
    extra = slice(g_off.numel() + 2 * n * (K - 1), None)
    np.testing.assert_array_equal(lbg[extra], np.repeat(task.robot.limits.lower, K - 1))
    np.testing.assert_array_equal(ubg[extra], np.repeat(task.robot.limits.upper, K - 1))
    # with them (and the nodes) the whole quadratic rate of the answer keeps within the
    # limit; here the wrist runs close to it
    res = _ipopt.solve_ipopt(task, _ipopt.Formulation(held_ends=False))
    assert res.found
    assert 0.95 < peak_speed_use(task, res) <= 1 + 1e-6


# ---------------------------------------------------------------------- the script
# the script end to end (~25-45 s on 2 cores): run with -m slow; its parts have fast tests
@pytest.mark.slow
def test_quick_run(tmp_path, capsys):
    module = load_script("vs_ipopt")
    module.main(["--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert f"Regenerate with: `python benchmarks/vs_ipopt.py --quick --out {tmp_path}`" in out
    md = (tmp_path / "vs_ipopt-quick.md").read_text()
    assert markdown_tables(md) == markdown_tables(out)
    tables = markdown_tables(out)
    held = tables[0]
    assert held[0] == [c.header for c in module.COLUMNS]
    assert column(held, "task") == [c.label for c in module.QUICK_CASES]
    assert column(held, "nodes") == [str(c.nodes) for c in module.QUICK_CASES]
    for cell in column(held, "IPOPT payload (kg)"):
        assert number(cell) > 0
    for cell in column(held, "payload loadcap/IPOPT"):
        assert 0.5 < float(cell.rstrip("%")) / 100 < 1.5
    # the held pose differs between the formulations, so a classic table follows
    assert len(tables) == 2
    assert column(tables[1], "task") == [module.QUICK_CASES[1].label]
    assert (tmp_path / "vs_ipopt-quick-held.csv").exists()


def test_fastest_of_repeated_runs():
    """``--repeat``: the fields of the fastest run are kept, every run's time is listed."""
    module = load_script("vs_ipopt")
    walls = iter([3.0, 1.0, 2.0])
    calls = []

    def run():
        wall = next(walls)
        calls.append(wall)
        return {"lc_wall": wall, "lc_payload": 10.0 + wall}

    row = module.fastest(3, run, "lc_wall")
    assert calls == [3.0, 1.0, 2.0]
    assert row["lc_wall"] == 1.0 and row["lc_payload"] == 11.0
    assert row["lc_walls"] == [3.0, 1.0, 2.0]
    assert module.fastest(1, lambda: {"lc_wall": 5.0}, "lc_wall")["lc_walls"] == [5.0]
