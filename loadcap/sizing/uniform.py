"""Uniform actuator sizing: the smallest scale of the rated torques that carries a payload.

The question is the dual of :func:`loadcap.solve`: the payload ``P`` is given, and the
answer is the smallest torque scale ``s`` (:mod:`loadcap.sizing.scaling`: what a scale
multiplies) at which the arm carries ``P`` from start to goal in the task's duration (and
holds it at rest at the ends when ``ends = "held"``, the default).  The largest payload
``m*(s)`` does not fall when ``s`` grows (every limit only widens), so the answer is the
root of ``m*(s) - P``, found by a safeguarded search in which every evaluation is one
:func:`loadcap.solve` of the scaled task:

1. bounds that cost no solve: holding ``P`` at rest needs ``s >= s_hold`` in closed form
   (:func:`~loadcap.sizing.scaling.holding_scale`), and a motion that the speed limits and
   joint ranges alone forbid is refused (no scale changes them;
   :func:`~loadcap.sizing.scaling.require_speed_feasible`);
2. the first solve at ``max(1, s_hold)`` (the rated motors), then a bracket: from a scale
   whose answer ``m`` misses ``P``, the next is ``1.05 s P / m`` (at most ``4 s``; ``2 s``
   when nothing was carried); from one that carries more than ``P``, the next is
   ``max(s_hold, s P / m)``.  Both guesses fall on the far side of the root when the
   torque grows affinely with the payload, ``tau = tau_arm + m w`` with ``tau_arm`` of the
   sign of ``w`` (an arm moving and holding itself), so that ``m* + m_arm`` is nearly
   proportional to ``s``;
3. inside the bracket, regula falsi with the Illinois modification (the end kept twice in
   a row has its value halved), each point kept at least 5 % of the width from the ends.

A scale *carries* ``P`` when its solve ended ``converged`` (verified) with
``payload_kg >= P (1 - 1e-6)``; any other outcome counts as too small (the safe side: a
solve that stalls short of ``P`` never makes the answer smaller).  The search stops when
the smallest scale that carries ``P`` carries at most ``P (1 + rtol)``, or when the
bracket is narrower than ``rtol`` of it, or after ``max_solves``; the answer is that
scale, its solve (motion, torques, verification) and every evaluation.  Each solve after
the first starts from the motion of the nearest scale solved so far
(``loadcap.solve(task, initial=...)`` without the coarse grids, as
:mod:`loadcap.multistart` finishes a transferred answer).

The problem is nonconvex: ``m*`` here is the local optimum each solve reaches, so the
answer is the smallest scale shown to carry ``P``, not a proven global minimum.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .scaling import (
    SCALED_TERMS,
    check_scalable,
    holding_scale,
    rated_torques,
    require_speed_feasible,
    scaled_task,
)

#: a solve carries the payload when its answer is at least ``P (1 - CARRY_RTOL)`` (the
#: holding rows cap an answer at the static payload to round-off)
CARRY_RTOL = 1e-6
#: a solve starts from the motion of a solved scale only within this ratio of it.  From a
#: far one (the rated motors' motion for half the torque) the start is infeasible and the
#: restoration's path lands where it happens to: measured on the seed arm at 25 nodes, scale
#: 1 -> 0.5 warm 42.61 or 43.08 kg (two runs whose start differed by 1e-12 kg), 5-8 s, 35-83
#: LPs; cold (from the quintic, with grid continuation) 43.07 kg in ~1 s
WARM_SCALE_RATIO = 1.1
#: the first guess beyond a scale that misses the payload overshoots the proportional one
OVERSHOOT = 1.05
#: a regula-falsi point keeps this fraction of the bracket's width from either end
SAFEGUARD = 0.05


def check_payload(payload_kg) -> float:
    """``payload_kg`` as a positive finite float, or :class:`InputError`."""
    if isinstance(payload_kg, bool) or not isinstance(payload_kg, (int, float, np.number)):
        raise InputError(f"payload must be a number of kg, got {payload_kg!r}")
    value = float(payload_kg)
    if not (math.isfinite(value) and value > 0):
        raise InputError(
            f"payload must be a positive finite number of kg, got {payload_kg!r} (sizing for "
            "no payload: use 'loadcap solve' to see what the rated motors carry)"
        )
    return value


@dataclass
class Evaluation:
    """One solve of the search: the scale, what it carried, how it ended."""

    scale: float
    payload_kg: float
    status: str
    carries: bool
    time_s: float
    warm: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class UniformSizing:
    """The smallest uniform torque scale that carries the payload.

    Attributes
    ----------
    status : str
        ``converged`` (bracket within tolerance, the answer's solve verified),
        ``max_solves`` (a scale that carries the payload, bracket still wider than the
        tolerance) or ``not_found`` (no scale tried carried it).
    message : str
    payload_kg : float
        The payload asked for, kg.
    scale : float
        The answer ``s`` (NaN when not found).
    rated_torque, torque : (n,) arrays, N m (N)
        The torque each joint's rows allow at rest, and ``s`` times it.
    scaled_terms : str
        What the scale multiplies, in words.
    lower_scale : float
        The largest scale shown too small (a solve, or the holding bound).
    holding_scale : float
        ``s_hold``, the closed-form lower bound (0 with free ends).
    holding_joint : str
        The joint (and pose) that sets it.
    speed_use : float
        The least speed use any motion needs (below 1: a scale exists).
    evaluations : list of Evaluation
    result : PayloadResult or None
        The solve at ``scale``: the motion, its torques and its verification.
    dense_use_at_payload : float
        The answer's motion carrying exactly ``payload_kg``: largest limit use on the dense
        grid under the scaled limits (the solve's own check is at its ``payload_kg``).
    time_s : float
    joint_names : list of str
    """

    status: str
    message: str
    payload_kg: float
    scale: float
    rated_torque: np.ndarray
    torque: np.ndarray
    scaled_terms: str
    lower_scale: float
    holding_scale: float
    holding_joint: str
    speed_use: float
    evaluations: list[Evaluation] = field(default_factory=list)
    result: object = None
    dense_use_at_payload: float = math.nan
    time_s: float = 0.0
    joint_names: list[str] = field(default_factory=list)

    @property
    def solves(self) -> int:
        """Number of :func:`loadcap.solve` calls."""
        return len(self.evaluations)

    @property
    def verification(self) -> dict:
        return {} if self.result is None else dict(self.result.verification)

    def to_dict(self) -> dict:
        """Plain data (the answer's solve as :meth:`PayloadResult.to_dict`; NaN as None)."""
        from ..verify import _clean

        return _clean(
            {
                "status": self.status,
                "message": self.message,
                "payload_kg": self.payload_kg,
                "scale": None if math.isnan(self.scale) else self.scale,
                "rated_torque": self.rated_torque.tolist(),
                "torque": self.torque.tolist(),
                "scaled_terms": self.scaled_terms,
                "lower_scale": self.lower_scale,
                "holding_scale": self.holding_scale,
                "holding_joint": self.holding_joint,
                "speed_use": self.speed_use,
                "solves": self.solves,
                "evaluations": [e.to_dict() for e in self.evaluations],
                "dense_use_at_payload": None
                if math.isnan(self.dense_use_at_payload)
                else self.dense_use_at_payload,
                "time_s": self.time_s,
                "joint_names": list(self.joint_names),
                "result": None if self.result is None else self.result.to_dict(),
            }
        )

    def summary(self) -> str:
        """A few lines: scale, torques per joint, bracket, solves, verification."""
        lines = [f"sizing:          {self.status}: {self.message}"]
        if not math.isnan(self.scale):
            lines.append(
                f"scale:           {self.scale:.5g} x the rated torques ({self.scaled_terms})"
            )
            per = ", ".join(
                f"{name} {t:.4g} (rated {r:.4g})"
                for name, t, r in zip(self.joint_names, self.torque, self.rated_torque, strict=True)
            )
            lines.append(f"torques:         {per} N m")
        hold = (
            f"; holding at rest needs {self.holding_scale:.5g} ({self.holding_joint})"
            if self.holding_scale > 0
            else ""
        )
        lines.append(f"bracket:         shown too small at {self.lower_scale:.5g}{hold}")
        solved = "; ".join(
            f"{e.scale:.5g} -> {e.payload_kg:.4f} kg ({e.status})" for e in self.evaluations
        )
        lines.append(f"solves:          {self.solves} ({self.time_s:.1f} s): {solved}")
        if self.result is not None:
            v = self.result.verification or {}
            lines.append(
                f"verification:    {'passed' if v.get('passed') else 'FAILED'} (dense-grid use "
                f"{v.get('dense_use_max', math.nan):.4f}; at exactly {self.payload_kg:g} kg "
                f"{self.dense_use_at_payload:.4f}); motion carries "
                f"{self.result.payload_kg:.4f} kg"
            )
        return "\n".join(lines)


class _Search:
    """The evaluations so far and the bracket they give."""

    def __init__(self, task, payload_kg, warm_start, progress) -> None:
        self.task = task
        self.payload = payload_kg
        self.warm_start = warm_start
        self.progress = progress or (lambda line: None)
        self.evaluations: list[Evaluation] = []
        self.results: list = []

    def evaluate(self, scale: float):
        from ..solve import solve

        t0 = time.perf_counter()
        initial = self._nearest(scale) if self.warm_start else None
        overrides = {"grid_continuation": False} if initial is not None else {}
        result = solve(scaled_task(self.task, scale), initial=initial, **overrides)
        kg = float(result.payload_kg or 0.0)
        carries = result.status == "converged" and kg >= self.payload * (1 - CARRY_RTOL)
        ev = Evaluation(
            scale, kg, result.status, carries, time.perf_counter() - t0, initial is not None
        )
        self.evaluations.append(ev)
        self.results.append(result)
        self.progress(
            f"scale {scale:.6g}: {kg:.4f} kg, {result.status}"
            f"{' (warm start)' if ev.warm else ''} ({ev.time_s:.1f} s)"
        )
        return ev

    def _nearest(self, scale: float):
        """The motion of the solved scale nearest to ``scale`` that carried a payload, when
        it is within :data:`WARM_SCALE_RATIO` of ``scale``."""
        from ..trajectory import Trajectory

        done = [
            (abs(math.log(e.scale / scale)), r)
            for e, r in zip(self.evaluations, self.results, strict=True)
            if r.status not in ("infeasible",) and (r.payload_kg or 0.0) > 0
        ]
        if not done:
            return None
        distance, r = min(done, key=lambda d: d[0])
        if distance > math.log(WARM_SCALE_RATIO):
            return None  # a far scale's motion is a worse start than the quintic
        return Trajectory(r.t, r.q, r.v, r.a, self.task.settings.scheme)

    def upper(self) -> int | None:
        """Index of the smallest scale that carries the payload."""
        ok = [k for k, e in enumerate(self.evaluations) if e.carries]
        return min(ok, key=lambda k: self.evaluations[k].scale) if ok else None

    def lower(self) -> int | None:
        """Index of the largest scale that does not, below the upper one."""
        hi = self.upper()
        top = math.inf if hi is None else self.evaluations[hi].scale
        no = [k for k, e in enumerate(self.evaluations) if not e.carries and e.scale < top]
        return max(no, key=lambda k: self.evaluations[k].scale) if no else None


def _next_scale(search: _Search, floor: float, illinois: dict) -> float:
    """The next scale to solve (module docstring, steps 2 and 3)."""
    P = search.payload
    hi, lo = search.upper(), search.lower()
    if hi is None:  # nothing carries it yet: grow
        e = search.evaluations[lo]
        if e.payload_kg <= 0:
            return 2.0 * e.scale
        return min(4.0 * e.scale, max(1.05 * e.scale, OVERSHOOT * e.scale * P / e.payload_kg))
    h = search.evaluations[hi]
    if lo is None:  # everything tried carries it: shrink
        guess = h.scale * P / h.payload_kg
        if floor > 0 and guess <= floor:
            return floor
        return max(guess, floor, 0.25 * h.scale)
    e = search.evaluations[lo]
    f_hi = h.payload_kg - P
    f_lo = e.payload_kg - P
    # Illinois: halve the value of an end kept for the second time in a row
    side, halvings = illinois.get("last"), max(0, illinois.get("count", 0) - 1)
    if side == "hi":
        f_hi *= 0.5**halvings
    elif side == "lo":
        f_lo *= 0.5**halvings
    width = h.scale - e.scale
    s = h.scale - f_hi * width / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (h.scale + e.scale)
    return min(max(s, e.scale + SAFEGUARD * width), h.scale - SAFEGUARD * width)


def size_uniform(
    task,
    payload_kg: float,
    *,
    rtol: float = 1e-3,
    max_solves: int = 12,
    first_scale: float | None = None,
    warm_start: bool = True,
    progress: Callable[[str], None] | None = None,
) -> UniformSizing:
    """The smallest scale of the rated torques at which the arm carries ``payload_kg``.

    Parameters
    ----------
    task : Task
        Its actuators box or linear (:mod:`loadcap.sizing.scaling`); its settings are
        those of every solve.
    payload_kg : float
        ``P > 0``, kg.
    rtol : float
        Relative tolerance, on the payload carried at the answer and on the bracket.
    max_solves : int
        Largest number of :func:`loadcap.solve` calls.
    first_scale : float, optional
        The first scale solved (default 1, the rated motors; never below the holding bound).
    warm_start : bool
        Start each solve from the motion of the nearest scale solved before, when it is
        within :data:`WARM_SCALE_RATIO` of the scale (else from the quintic).
    progress : callable(str), optional
        Called with one line per solve.

    Returns
    -------
    UniformSizing

    Raises
    ------
    InputError
        A payload that is not a positive number, actuators that are not box or linear, a
        motion the speed limits or joint ranges alone forbid (no scale helps).
    """
    from ..dynamics.pinocchio_ import PinocchioDynamics
    from ..holding import held_poses
    from ..transcription import Boundary
    from ..verify import dense_check

    clock = time.perf_counter()
    P = check_payload(payload_kg)
    if not (isinstance(max_solves, int) and max_solves >= 1):
        raise InputError(f"max_solves must be a positive integer, got {max_solves!r}")
    if not (0 < rtol < 0.5):
        raise InputError(f"rtol must be in (0, 0.5), got {rtol!r}")
    check_scalable(task.actuators)
    speed = require_speed_feasible(task)
    dynamics = PinocchioDynamics(task.robot, task.payload)
    boundary = Boundary.of_task(task)
    poses = held_poses(boundary) if task.settings.ends == "held" else np.zeros((0, task.n))
    s_hold, where = holding_scale(dynamics, task.actuators, poses, P)
    names = list(task.robot.joint_names)
    hold_joint = ""
    if where is not None:
        at_start = not np.any(task.start_velocity) and where[0] == 0
        hold_joint = f"{names[where[1]]} at the {'start' if at_start else 'goal'}"

    search = _Search(task, P, warm_start, progress)
    illinois: dict = {}
    s = max(1.0 if first_scale is None else float(first_scale), s_hold)
    status, message = "max_solves", ""
    while len(search.evaluations) < max_solves:
        before = (search.upper(), search.lower())
        search.evaluate(s)
        hi, lo = search.upper(), search.lower()
        _track_illinois(illinois, before, (hi, lo))
        if hi is not None:
            h = search.evaluations[hi]
            floor = max(s_hold, search.evaluations[lo].scale if lo is not None else 0.0)
            if h.payload_kg <= P * (1 + rtol):
                status, message = (
                    "converged",
                    (
                        f"scale {h.scale:.5g} carries {h.payload_kg:.4f} kg, within "
                        f"{100 * rtol:.2g} % of the payload"
                    ),
                )
                break
            if floor >= h.scale * (1 - rtol):
                status, message = (
                    "converged",
                    (
                        f"scale {h.scale:.5g} carries the payload and {floor:.5g} does not "
                        f"(bracket within {100 * rtol:.2g} %)"
                    ),
                )
                break
        s = _next_scale(search, s_hold, illinois)
    hi, lo = search.upper(), search.lower()
    rated = rated_torques(task.actuators)
    lower = max(s_hold, search.evaluations[lo].scale if lo is not None else 0.0)
    if hi is None:
        tried = max(e.scale for e in search.evaluations)
        return UniformSizing(
            "not_found",
            f"no scale up to {tried:.5g} carried {P:g} kg in {len(search.evaluations)} solves "
            "(raise max_solves, or check the last solve's message)",
            P, math.nan, rated, np.full(task.n, math.nan), SCALED_TERMS[task.actuators.kind],
            lower, s_hold, hold_joint, speed.use, search.evaluations,
            search.results[-1], math.nan, time.perf_counter() - clock, names,
        )  # fmt: skip
    h = search.evaluations[hi]
    if status != "converged":
        message = (
            f"scale {h.scale:.5g} carries {h.payload_kg:.4f} kg; the bracket "
            f"[{lower:.5g}, {h.scale:.5g}] is still wider than {100 * rtol:.2g} % after "
            f"{max_solves} solves"
        )
    result = search.results[hi]
    from ..trajectory import Trajectory

    traj = Trajectory(result.t, result.q, result.v, result.a, task.settings.scheme)
    scaled = scaled_task(task, h.scale).actuators
    dense_use = dense_check(dynamics, scaled, traj, P, task.settings.dense_factor)[0]
    return UniformSizing(
        status, message, P, h.scale, rated, h.scale * rated, SCALED_TERMS[task.actuators.kind],
        lower, s_hold, hold_joint, speed.use, search.evaluations, result, float(dense_use),
        time.perf_counter() - clock, names,
    )  # fmt: skip


def _track_illinois(state: dict, before, after) -> None:
    """Which end of the bracket the last point replaced; an end kept again is halved."""
    hi0, lo0 = before
    hi1, lo1 = after
    if hi0 is None or lo0 is None:
        state.clear()
        return
    kept = "lo" if lo1 == lo0 else "hi" if hi1 == hi0 else None
    if kept is not None and state.get("last") == kept:
        state["count"] = state.get("count", 1) + 1
    else:
        state["last"], state["count"] = kept, 1 if kept else 0
