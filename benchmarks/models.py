"""Pinocchio against the Rodrigues-Lagrange model: values, time per call, and the payload.

1. On the seed arm, the UR5 and the Panda (fingers locked, payload frame ``panda_hand_tcp``),
   each with its task file's payload shape and a nonzero payload mass, over seeded random
   states: the largest discrepancy of the mass matrix, the bias (Coriolis and centrifugal)
   torques, the gravity torques and the inverse dynamics, relative to the largest magnitude
   of Pinocchio's value (``max |RL - pin| / max |pin|`` over all states and entries); and
   the time per call of each model (microseconds, median of repeats over the same states)
   and their ratio, measured in the same run.  Pinocchio is timed through
   :class:`loadcap.dynamics.pinocchio_.PinocchioDynamics`, the calls the solver makes.

2. The maximum payload of the seed task with each model supplying the dynamics to the
   solver: :class:`loadcap.ilp.PayloadILP` run as :func:`loadcap.solve` runs it, once with
   :class:`~loadcap.dynamics.pinocchio_.PinocchioDynamics` (analytic derivatives) and once
   with :class:`RodriguesLagrangeDynamics` (this file: the hand model with finite-difference
   derivatives).  The payload of each answer is also re-evaluated with Pinocchio along the
   answer's trajectory (``payload_along``), so a model error would show as a difference.

Run ``python benchmarks/models.py [--quick]`` from the repository root.
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (  # noqa: E402
    PANDA_TASK,
    SEED_TASK,
    UR5_TASK,
    Column,
    Report,
    command,
    fmt_e,
)
from _common import parse_args as _parse_args  # noqa: E402

import loadcap  # noqa: E402
from loadcap.dynamics.pinocchio_ import Linearisation, PinocchioDynamics  # noqa: E402
from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel  # noqa: E402
from loadcap.ilp import PayloadILP  # noqa: E402
from loadcap.solve import hand_model  # noqa: E402
from loadcap.transcription import Boundary  # noqa: E402

ROBOTS = (("seed (3)", SEED_TASK), ("UR5 (6)", UR5_TASK), ("Panda (7)", PANDA_TASK))
QUANTITIES = ("M", "bias", "gravity", "ID")
PAYLOAD_KG = 3.0
SEED = 20130101


class RodriguesLagrangeDynamics:
    """The hand-derived model behind the interface :class:`~loadcap.ilp.PayloadILP` uses.

    Offers what :class:`~loadcap.dynamics.pinocchio_.PinocchioDynamics` offers the loop:
    ``robot`` and ``n`` (the robot supplies only limits and link masses, for the trust-region
    scales; every torque comes from the hand model), ``split``, ``inverse_dynamics`` and
    ``linearise``.  Derivatives: ``dtau_dq`` by central differences (step ``q_step``, rad),
    ``dtau_dv`` by central differences (exact up to round-off: the torques are quadratic in
    the rates), ``dtau_da`` the mass matrix (the torques are linear in the accelerations).
    ``w = ID(m = 1) - ID(m = 0)`` is exact since the torques are affine in the mass.

    Parameters
    ----------
    task : Task
    q_step : float, rad
        Central-difference step of the joint coordinates.
    v_step : float, rad/s
        Central-difference step of the joint rates.
    """

    def __init__(self, task: loadcap.Task, q_step: float = 1e-6, v_step: float = 1e-3) -> None:
        self.robot = task.robot
        self.n = task.robot.nv
        self.model = hand_model(task)
        if self.model.joint_names != list(self.robot.joint_names):
            raise RuntimeError(
                f"joint order differs: {self.model.joint_names} vs {self.robot.joint_names}"
            )
        self.q_step = q_step
        self.v_step = v_step

    @staticmethod
    def _nodes(q, v, a) -> tuple[np.ndarray, ...]:
        return tuple(np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, a))

    def _id(self, q, v, a, payload_kg: float) -> np.ndarray:
        return self.model.inverse_dynamics(q, v, a, payload_kg)

    def split(self, q, v, a) -> tuple[np.ndarray, np.ndarray]:
        """``tau_robot`` (K, n) N m and ``w`` (K, n) N m / kg: ``tau = tau_robot + m w``."""
        q, v, a = self._nodes(q, v, a)
        tau0 = np.array([self._id(q[k], v[k], a[k], 0.0) for k in range(q.shape[0])])
        tau1 = np.array([self._id(q[k], v[k], a[k], 1.0) for k in range(q.shape[0])])
        return tau0, tau1 - tau0

    def inverse_dynamics(self, q, v, a, payload_kg: float = 0.0) -> np.ndarray:
        """Torques (K, n), or (n,) for one node, N m."""
        single = np.ndim(q) == 1
        q, v, a = self._nodes(q, v, a)
        tau = np.array([self._id(q[k], v[k], a[k], payload_kg) for k in range(q.shape[0])])
        return tau[0] if single else tau

    def linearise(self, q, v, a, payload_kg: float) -> Linearisation:
        """Torques and derivatives at K nodes (see the class docstring for how)."""
        q, v, a = self._nodes(q, v, a)
        K, n = q.shape
        m = float(payload_kg)
        tau = np.empty((K, n))
        dq = np.empty((K, n, n))
        dv = np.empty((K, n, n))
        da = np.empty((K, n, n))
        w = np.empty((K, n))
        eye = np.eye(n)
        for k in range(K):
            qk, vk, ak = q[k], v[k], a[k]
            tau[k] = self._id(qk, vk, ak, m)
            w[k] = self._id(qk, vk, ak, 1.0) - self._id(qk, vk, ak, 0.0)
            for j in range(n):
                e = eye[j]
                up = self._id(qk + self.q_step * e, vk, ak, m)
                down = self._id(qk - self.q_step * e, vk, ak, m)
                dq[k, :, j] = (up - down) / (2 * self.q_step)
                up = self._id(qk, vk + self.v_step * e, ak, m)
                down = self._id(qk, vk - self.v_step * e, ak, m)
                dv[k, :, j] = (up - down) / (2 * self.v_step)
            da[k] = self.model.mass_matrix(qk, m)
        return Linearisation(tau=tau, dtau_dq=dq, dtau_dv=dv, dtau_da=da, w=w)


# ---------------------------------------------------------------------- cross-check
def random_states(robot, count: int, rng: np.random.Generator) -> list[tuple[np.ndarray, ...]]:
    """Coordinates inside the ranges (+-pi where unbounded), rates within the speed limits."""
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    speed = np.where(np.isfinite(robot.limits.velocity), robot.limits.velocity, 2.0)
    return [
        (rng.uniform(lo, hi), rng.uniform(-speed, speed), rng.uniform(-5.0, 5.0, robot.nv))
        for _ in range(count)
    ]


def _calls(pin_dyn: PinocchioDynamics, rl: RodriguesLagrangeModel, m: float) -> dict:
    """Per quantity: (Pinocchio call, hand-model call), both on a state (q, v, a)."""
    return {
        "M": (
            lambda q, v, a: pin_dyn.mass_matrix(q, m),
            lambda q, v, a: rl.mass_matrix(q, m),
        ),
        "bias": (
            lambda q, v, a: pin_dyn.coriolis(q, v, m),
            lambda q, v, a: rl.coriolis(q, v, m),
        ),
        "gravity": (
            lambda q, v, a: pin_dyn.gravity_torque(q, m),
            lambda q, v, a: rl.gravity_torque(q, m),
        ),
        "ID": (
            lambda q, v, a: pin_dyn.inverse_dynamics(q, v, a, m),
            lambda q, v, a: rl.inverse_dynamics(q, v, a, m),
        ),
    }


def time_per_call(fn, states, repeats: int) -> float:
    """Median over ``repeats`` of the mean time per call over ``states``, microseconds."""
    samples = []
    for _ in range(repeats):
        clock = time.perf_counter()
        for q, v, a in states:
            fn(q, v, a)
        samples.append((time.perf_counter() - clock) / len(states))
    return 1e6 * statistics.median(samples)


def cross_check(label: str, task_path: Path, count: int, repeats: int) -> list[dict]:
    """Discrepancy and time per call of each quantity on one robot (rows of the table)."""
    task = loadcap.load_task(task_path)
    pin_dyn = PinocchioDynamics(task.robot, task.payload)
    rl = hand_model(task)
    states = random_states(task.robot, count, np.random.default_rng(SEED))
    rows = []
    for quantity, (f_pin, f_rl) in _calls(pin_dyn, rl, PAYLOAD_KG).items():
        ref = np.array([f_pin(*s) for s in states])
        got = np.array([f_rl(*s) for s in states])
        scale = float(np.max(np.abs(ref)))
        t_pin = time_per_call(f_pin, states, repeats)
        t_rl = time_per_call(f_rl, states, repeats)
        rows.append(
            {
                "robot": label,
                "quantity": quantity,
                "states": count,
                "discrepancy": float(np.max(np.abs(got - ref))) / scale,
                "max_ref": scale,
                "pinocchio_us": t_pin,
                "rl_us": t_rl,
                "ratio": t_rl / t_pin,
            }
        )
    return rows


# ---------------------------------------------------------------------- payload
def payload_run(task: loadcap.Task, dynamics, label: str) -> dict:
    """PayloadILP with ``dynamics``, started from the quintic, as :func:`loadcap.solve` does."""
    s = task.settings
    robot = task.robot
    boundary = Boundary.of_task(task)
    guess = task.quintic()
    clock = time.perf_counter()
    outcome = PayloadILP(dynamics, task.actuators, boundary, s).run(guess)
    elapsed = time.perf_counter() - clock
    best = outcome.iterate
    # the answer's trajectory judged by Pinocchio: a model error would show here
    recheck = loadcap.payload_along(
        PinocchioDynamics(robot, task.payload),
        best.trajectory,
        task.actuators,
        tolerance=s.violation_tolerance,
    )
    timing = outcome.timing_s
    return {
        "model": label,
        "payload_kg": best.payload_kg,
        "payload_before_kg": outcome.initial.payload_kg,
        "payload_pinocchio_kg": recheck.payload_kg,
        "lps": len(outcome.history),
        "status": outcome.status,
        "time_s": elapsed,
        "linearisation_s": timing.get("linearisation"),
        "lp_s": timing.get("lp"),
        "evaluation_s": timing.get("evaluation"),
    }


MODEL_COLUMNS = [
    Column("robot", "robot"),
    Column("quantity", "quantity"),
    Column("states", "states"),
    Column("max abs(RL - pin) / max abs(pin)", "discrepancy", fmt_e(1)),
    Column("max abs(pin)", "max_ref", "{:.4g}"),
    Column("Pinocchio (us/call)", "pinocchio_us", "{:.1f}"),
    Column("RL (us/call)", "rl_us", "{:.1f}"),
    Column("RL / Pinocchio", "ratio", "{:.1f}"),
]
PAYLOAD_COLUMNS = [
    Column("dynamics", "model"),
    Column("payload (kg)", "payload_kg", "{:.4f}"),
    Column("before (kg)", "payload_before_kg", "{:.4f}"),
    Column("answer re-checked by Pinocchio (kg)", "payload_pinocchio_kg", "{:.4f}"),
    Column("LPs", "lps"),
    Column("status", "status"),
    Column("time (s)", "time_s", "{:.2f}"),
    Column("linearisation (s)", "linearisation_s", "{:.2f}"),
    Column("LP (s)", "lp_s", "{:.2f}"),
    Column("evaluation (s)", "evaluation_s", "{:.2f}"),
]


def main(argv: Sequence[str] | None = None) -> tuple[list[dict], list[dict]]:
    args = _parse_args(__doc__.splitlines()[0], argv)
    report = Report("models", args.out, args.quick)
    clock = time.perf_counter()
    count, repeats = (10, 3) if args.quick else (50, 7)

    rows = []
    for label, path in ROBOTS:
        rows.extend(cross_check(label, path, count, repeats))
    report.add("## Pinocchio vs the Rodrigues-Lagrange model (RL)")
    report.add()
    report.add(
        f"{count} seeded random states per robot (coordinates in range, rates within the speed "
        f"limits, accelerations in +-5 rad/s^2), payload {PAYLOAD_KG:g} kg of the task file's "
        f"shape; time per call: median of {repeats} passes over the states, both models in "
        "the same run (Pinocchio through loadcap's PinocchioDynamics). bias = Coriolis and "
        "centrifugal torques, ID = inverse dynamics."
    )
    report.add()
    report.table(MODEL_COLUMNS, rows, csv_name="cross_check")
    worst = max(rows, key=lambda r: r["discrepancy"])
    report.add()
    report.add(
        f"- Largest discrepancy {worst['discrepancy']:.1e} ({worst['robot']}, "
        f"{worst['quantity']}); the hand model is "
        f"{min(r['ratio'] for r in rows):.0f}-{max(r['ratio'] for r in rows):.0f}x slower per "
        "call."
    )

    task = loadcap.load_task(SEED_TASK)
    if args.quick:
        task = task.with_settings(nodes=25, max_iterations=4)
    s = task.settings
    payload_rows = [
        payload_run(task, PinocchioDynamics(task.robot, task.payload), "Pinocchio (analytic)"),
        payload_run(task, RodriguesLagrangeDynamics(task), "Rodrigues-Lagrange (finite diff.)"),
    ]
    report.add()
    report.add("## Seed task payload with each model supplying the dynamics")
    report.add()
    report.add(
        f"{SEED_TASK.name}: {s.nodes} nodes, {s.scheme}, terminal {s.terminal!r}, "
        f"max_iterations {s.max_iterations}; PayloadILP only (no verification step)."
    )
    report.add()
    report.table(PAYLOAD_COLUMNS, payload_rows, csv_name="payload")
    a, b = payload_rows
    report.add()
    report.add(
        f"- Payloads differ by {abs(a['payload_kg'] - b['payload_kg']):.2e} kg "
        f"({abs(a['payload_kg'] - b['payload_kg']) / a['payload_kg']:.1e} relative), "
        f"LPs {a['lps']} vs {b['lps']}; the hand model's run takes "
        f"{b['time_s'] / a['time_s']:.1f}x as long."
    )
    report.add()
    report.add(f"total run time {time.perf_counter() - clock:.1f} s")
    report.finish(command("models.py", argv))
    return rows, payload_rows


if __name__ == "__main__":
    main()
