"""Trajectory-wide limit families: torque rate, power and RMS torque.

References (the horizontal 1-DOF arm of tests/urdf/horizontal1dof.urdf, |tau| <= 10 N m,
rest to rest through 1 rad in 1 s, J_total = 0.26 kg m^2 + m (1 m)^2):

- torque rate R: the optimal torque is antisymmetric about T_f/2 and in the first half the
  pointwise largest ``min(R t, T, R (T_f/2 - t))`` (the weight ``T_f - 2t`` of the distance
  is positive there), so ``J D = int_0^{T_f/2} (T_f - 2t) u dt``: 2.0 kg m^2 for R = 100;
- power P: time-optimal bang-bang at the state-dependent bound ``min(T, P/|v|)``, switched at
  T_f/2: full torque until ``v = P/T``, then constant power, ``v^2 = v_1^2 + 2 P t / J``;
  the inertia for which the distance is D by Brent's method;
- RMS T_rms: maximise ``int (T_f/2 - t) u`` with ``int u^2 <= T_rms^2 T_f`` and
  ``|u| <= T``: ``u = clip(k (T_f/2 - t), -T, T)`` (Cauchy-Schwarz with the box), k found
  by Brent's method.

Besides: the RMS of known profiles (a sine, Coulomb friction at constant speed, a dwell),
the closed-form payload rows against the use on a grid of masses, and the LP rows against
finite differences of the exact families on the seed arm.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, URDF_DIR
from scipy.optimize import brentq

import loadcap
from loadcap.actuators import BoxActuators
from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.limits import PowerLimit, RMSTorque, TorqueRate
from loadcap.limits.drive_train import DriveTrain
from loadcap.trajectory import Trajectory, check_points
from loadcap.transcription import Layout, family_rows

T_MAX, J_ARM = 10.0, 0.26
SEED_TASK = ROOT / "robots" / "yang3dof.toml"


def solve_one_dof(family, nodes=100):
    robot = loadcap.load_robot(URDF_DIR / "horizontal1dof.urdf", "tool")
    act = DriveTrain(BoxActuators([T_MAX], [100.0]), families=[family])
    task = loadcap.make_task(robot, [0.0], [1.0], 1.0, actuators=act)
    result = loadcap.solve(task, nodes=nodes)
    assert result.status == "converged", result.message
    assert result.verification["passed"]
    return result


def rate_limited_inertia(rate: float, duration=1.0, distance=1.0) -> float:
    t = np.linspace(0.0, duration / 2, 400001)
    u = np.minimum.reduce([rate * t, np.full_like(t, T_MAX), rate * (duration / 2 - t)])
    return float(np.trapezoid((duration - 2 * t) * u, t)) / distance


def test_torque_rate_closed_form_and_start_from_rest():
    rate = 100.0
    expected = rate_limited_inertia(rate) - J_ARM  # 1.74 kg
    assert expected == pytest.approx(1.74, abs=1e-6)
    result = solve_one_dof(TorqueRate([rate], 1))
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    tau, t = result.tau_check[:, 0], result.t
    # the rate holds on every interval, and the torque starts (and ends) at the holding
    # torque, 0 for this horizontal arm, instead of jumping to the limit
    assert np.max(np.abs(np.diff(tau) / np.diff(t))) <= rate * (1 + 1e-6)
    step = t[1] - t[0]
    assert abs(tau[0]) <= rate * step * 1e-3
    assert abs(tau[-1]) <= rate * step * 1e-3
    # the plain bang-bang carries more
    assert result.payload_kg < T_MAX / 4 - J_ARM


def power_limited_inertia(power: float, duration=1.0, distance=1.0) -> float:
    def half_distance(J):
        v1 = power / T_MAX
        t1 = J * v1 / T_MAX
        half = duration / 2
        if t1 >= half:
            return 0.5 * T_MAX / J * half**2
        return v1 * t1 / 2 + J / (3 * power) * (
            (v1**2 + 2 * power * (half - t1) / J) ** 1.5 - v1**3
        )

    return brentq(lambda J: 2 * half_distance(J) - distance, 0.3, 10.0, xtol=1e-13)


def test_power_closed_form():
    expected = power_limited_inertia(10.0) - J_ARM  # 2.0856 kg
    result = solve_one_dof(PowerLimit([10.0], 1))
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    power = result.tau_check[:, 0] * result.v[:, 0]
    assert np.max(np.abs(power)) <= 10.0 * (1 + 1e-6)


def rms_limited_inertia(rms: float, duration=1.0, distance=1.0) -> float:
    t = np.linspace(0.0, duration, 400001)

    def mean_square(k):
        u = np.clip(k * (duration / 2 - t), -T_MAX, T_MAX)
        return np.trapezoid(u * u, t) / duration

    k = brentq(lambda k: mean_square(k) - rms**2, 1e-3, 1e4)
    u = np.clip(k * (duration / 2 - t), -T_MAX, T_MAX)
    return float(np.trapezoid((duration / 2 - t) * u, t)) / distance


def test_rms_closed_form_peak_and_continuous():
    expected = rms_limited_inertia(8.0) - J_ARM  # 1.997 kg: both ratings bind
    result = solve_one_dof(RMSTorque([8.0], 1))
    assert result.payload_kg == pytest.approx(expected, rel=0.01)
    tau, t = result.tau_check[:, 0], result.t
    rms = np.sqrt(np.trapezoid(tau**2, t) / t[-1])
    assert rms == pytest.approx(8.0, rel=1e-3)
    assert np.max(np.abs(tau)) == pytest.approx(T_MAX, rel=1e-3)  # the peak still rides


def state_of(t, tau, v=None, coulomb=0.0, holds=(None, None)):
    act = DriveTrain(BoxActuators([100.0], [100.0]), coulomb_friction=[coulomb])
    tau = np.asarray(tau, dtype=float)[:, None]
    v = np.zeros_like(tau) if v is None else np.asarray(v, dtype=float)[:, None]
    return act.state(t, tau, np.zeros_like(tau), v, holds=holds)


def test_rms_of_known_profiles():
    t = np.linspace(0.0, 2.0, 20001)
    sine = state_of(t, 6.0 * np.sin(np.pi * t), v=np.ones_like(t))
    assert RMSTorque([1.0], 1).use(sine, 0.0)[0] == pytest.approx(6.0 / np.sqrt(2), rel=1e-6)
    # Coulomb friction at a constant speed with no other torque: RMS = c
    moving = state_of(t, np.zeros_like(t), v=np.ones_like(t), coulomb=3.0)
    assert RMSTorque([1.0], 1).use(moving, 0.0)[0] == pytest.approx(3.0, rel=1e-12)
    # a dwell of 2 s holding 4 N m at both ends after the 2 s sine: (18 * 2 + 16 * 2) / 4
    holds = ((np.array([4.0]), np.zeros(1)), (np.array([-4.0]), np.zeros(1)))
    dwell = state_of(t, 6.0 * np.sin(np.pi * t), v=np.ones_like(t), holds=holds)
    assert RMSTorque([1.0], 1, dwell_s=2.0).use(dwell, 0.0)[0] == pytest.approx(
        np.sqrt((18 * 2 + 16 * 2) / 4), rel=1e-6
    )


@pytest.mark.parametrize(
    "family", [TorqueRate([400.0, 900.0], 2), PowerLimit([50.0, 80.0], 2), RMSTorque([9.0, 6.0], 2)]
)
def test_payload_rows_are_exact_in_the_mass(family):
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 21)
    act = DriveTrain(BoxActuators([50.0, 50.0], [9.0, 9.0]), [0.3, 0.1], [0.5, 0.2])
    tau_r, w, v = rng.normal(size=(3, 21, 2)) * [[3.0, 2.0]]
    state = act.state(t, tau_r, w, v)
    g, s = family.payload_rows(state)
    for m in np.linspace(-3.0, 6.0, 91):
        rows_ok = np.all(g + m * s <= 1 + 1e-9, axis=0)
        use_ok = family.use(state, m) <= 1 + 1e-9
        near = np.abs(family.use(state, m) - 1) < 1e-6
        np.testing.assert_array_equal(rows_ok[~near], use_ok[~near])


@pytest.mark.parametrize("name", ["rate", "power", "rms"])
def test_lp_rows_against_finite_differences(name):
    task = loadcap.load_task(SEED_TASK)
    family = {
        "rate": TorqueRate([4000.0, 8000.0, 3000.0], 3),
        "power": PowerLimit([600.0, 900.0, 400.0], 3),
        "rms": RMSTorque([300.0, 600.0, 250.0], 3),
    }[name]
    act = DriveTrain(task.actuators, [5.0, 8.0, 3.0], [10.0, 20.0, 5.0], families=[family])
    dyn = PinocchioDynamics(task.robot, task.payload)
    K, n, m0 = 12, 3, 30.0
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 0.65, K)
    q, v, a = rng.uniform(-1, 1, (3, K, n))
    v = v + 0.5  # away from a speed reversal (the Coulomb term is flat there)
    traj = Trajectory(t, q, v, a, "trapezoid")
    points = check_points(K, 0.65, "trapezoid", midpoints=False)
    layout = Layout(nodes=K, n=n)
    lin = dyn.linearise(q, v, a, m0)
    ((G, _),) = family_rows(layout, traj, m0, lin, act, points)
    d = rng.normal(size=layout.size) * 1e-6

    def value(x):
        tr = Trajectory(
            t,
            q + x[1 : 1 + K * n].reshape(K, n),
            v + x[1 + K * n : 1 + 2 * K * n].reshape(K, n),
            a + x[1 + 2 * K * n :].reshape(K, n),
            "trapezoid",
        )
        tau_r, w = dyn.split(tr.q, tr.v, tr.a)
        state = act.state(t, tau_r, w, tr.v)
        if name == "rms":
            return family.mean_square(state, m0 + x[0]) / family.rms**2
        g, s = family.payload_rows(state)
        return (g + (m0 + x[0]) * s)[: g.shape[0] // 2].reshape(-1)

    exact = value(d) - value(np.zeros_like(d))
    predicted = (G @ d)[: exact.size]
    scale = np.max(np.abs(exact))
    assert scale > 0
    np.testing.assert_allclose(predicted, exact, atol=1e-4 * scale)


def test_seed_families_verified_and_costly():
    # every family on at once on the seed arm: converged, verified, and below the 86.47 kg
    task = loadcap.load_task(SEED_TASK)
    act = DriveTrain(
        task.actuators,
        families=[TorqueRate([20000.0, 40000.0, 16000.0], 3), PowerLimit([1200, 2400, 1000], 3)],
        joint_names=task.robot.joint_names,
    )
    armed = loadcap.Task(
        robot=task.robot,
        actuators=act,
        start=task.start,
        goal=task.goal,
        duration=task.duration,
        payload=task.payload,
        settings=task.settings,
    )
    assert not armed.settings.interior_point  # the phases that know only the rows are off
    result = loadcap.solve(armed, nodes=50)
    assert result.status == "converged", result.message
    assert result.verification["passed"]
    assert 0 < result.payload_kg < 86.47
    # the summary shows each family's use on the dense grid
    line = [x for x in result.summary().splitlines() if "drive-train limits" in x]
    assert line and "max_torque_rate" in line[0] and "max_power" in line[0]


def test_power_envelope_in_the_figures():
    # the torque envelope at each speed includes |tau_m qdot| <= P, exact in the sign
    act = DriveTrain(BoxActuators([100.0], [10.0]), [2.0], [5.0], families=[PowerLimit([60.0], 1)])
    v = np.array([[-4.0], [-0.5], [0.0], [0.5], [4.0]])
    lo, hi = act.torque_bounds(v)
    drive_hi = hi + 2.0 * v + 5.0 * np.sign(v)
    drive_lo = lo + 2.0 * v + 5.0 * np.sign(v)
    fast = np.abs(v[:, 0]) == 4.0
    np.testing.assert_allclose(np.abs(drive_hi[fast] * v[fast]), 60.0)
    np.testing.assert_allclose(np.abs(drive_lo[fast] * v[fast]), 60.0)
    # slow, and at rest, the box (less the friction, on the sound side) is the envelope
    assert hi[2, 0] == pytest.approx(95.0) and lo[2, 0] == pytest.approx(-95.0)
    assert hi[3, 0] == pytest.approx(100.0 - 1.0 - 5.0)


def test_families_in_a_task_file_round_trip(tmp_path):
    text = SEED_TASK.read_text().replace(
        "no_load_speed = [3.0, 3.0, 4.0]         # rad/s",
        "no_load_speed = [3.0, 3.0, 4.0]\nmax_torque_rate = [10000, 20000, 8000]\n"
        "max_power = 500.0\nrms_torque = [300, 600, 240]\nrms_dwell_s = 0.5",
    )
    text = text.replace('urdf = "yang3dof.urdf"', f'urdf = "{ROOT / "robots" / "yang3dof.urdf"}"')
    path = tmp_path / "families.toml"
    path.write_text(text)
    task = loadcap.load_task(path)
    names = [f.name for f in task.actuators.trajectory_limits]
    assert names == ["max_torque_rate", "max_power", "rms_torque"]
    np.testing.assert_allclose(task.actuators.trajectory_limits[1].limit, [500.0] * 3)
    assert task.actuators.trajectory_limits[2].dwell_s == 0.5
    again = loadcap.task_from_dict(task.to_dict())
    assert again.actuators.to_dict() == task.actuators.to_dict()
    assert not again.settings.interior_point


@pytest.mark.slow
def test_drive_train_benchmark_quick(tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "benchmark_drive_train", ROOT / "benchmarks" / "drive_train.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(["--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "| seed | off |" in out and "| seed | all |" in out
    assert (tmp_path / "drive_train-quick.md").is_file()
    assert (tmp_path / "drive_train-quick.csv").is_file()


def test_rms_below_the_holding_torque_of_the_dwell_is_refused():
    task = loadcap.load_task(SEED_TASK)
    # joint 3 holds 3.7 + 1.7 m N m still at the start and 7.4 + 3.4 m at the goal (m the
    # payload, kg): over a 5 s dwell in a 5.65 s cycle that is at least 5.47 N m RMS (m = 0)
    act = DriveTrain(
        task.actuators,
        families=[RMSTorque([300.0, 600.0, 5.0], 3, dwell_s=5.0)],
        joint_names=task.robot.joint_names,
    )
    with pytest.raises(
        loadcap.InputError, match=r"rms_torque of joint 'joint3' \(5 N m\).*5\.47\d* N m RMS"
    ):
        loadcap.Task(
            robot=task.robot,
            actuators=act,
            start=task.start,
            goal=task.goal,
            duration=task.duration,
        )
    # 5.5 N m passes; without the dwell the motion alone is the solver's to judge
    act = DriveTrain(task.actuators, families=[RMSTorque([300.0, 600.0, 5.5], 3, dwell_s=5.0)])
    loadcap.Task(
        robot=task.robot, actuators=act, start=task.start, goal=task.goal, duration=task.duration
    )
    act = DriveTrain(task.actuators, families=[RMSTorque([300.0, 600.0, 5.0], 3)])
    loadcap.Task(
        robot=task.robot, actuators=act, start=task.start, goal=task.goal, duration=task.duration
    )
