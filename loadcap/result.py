"""The answer: :class:`PayloadResult`, and its JSON file.

JSON layout (names fixed, SI units, radians, arrays time-major ``(K, n)``, one coordinate
per degree of freedom, angles for continuous joints; non-finite numbers are ``null``):

``payload_kg``            the largest payload found (kg); meaningful as an answer only
                          when ``status`` is ``converged``
``payload_before_kg``     what the starting trajectory can carry ("before optimisation")
``status``, ``message``   how the run ended, in words (see :class:`~loadcap.status.Status`)
``shortest_feasible_duration_s`` for an ``infeasible`` motion, the shortest duration (s)
                          feasible with zero payload; ``null`` when not computed or found
``t``, ``q``, ``v``, ``a`` the final trajectory at the nodes
``tau``                   the LP torques at the nodes (the linear model of the last LP)
``tau_check``             the correction torques: RNEA with the payload on ``(q, v, a)``
``initial``               the starting trajectory (``t``, ``q``, ``v``, ``a``, ``tau``)
``history``               one entry per LP: ``payload_kg``, predicted and actual gain,
                          ratio, accepted, trust radius, step, violation, LP status and time
``holding``               the payload held at rest at the ends: ``ends`` (``held`` or
                          ``free``), ``start`` and ``goal`` (``payload_kg``, ``joint`` and
                          ``limit`` that cap it, ``holds_itself``), and ``limited_by``: what
                          caps the answer (``holding at the goal``, ``the motion``, ...)
``iterates``              accepted iterates: iteration and ``payload_kg`` of each, ``tau`` of
                          at most 20 spread over the run, first and last included (for the
                          figures; :data:`loadcap.solve.ITERATE_TORQUES`), on the grid of
                          the answer
``grids``                 the grids solved, in order (:mod:`loadcap.continuation`): ``nodes``,
                          ``purpose`` (``coarse``, ``requested``, ``refined``),
                          ``subproblems``, ``payload_kg``, ``status``, ``time_s``, and for a
                          verified grid ``verified`` and ``dense_use_max``; each ``history``
                          entry names its grid's ``nodes``
``verification``          the three checks of :mod:`loadcap.verify`
``timing_s``              seconds: ``linearisation``, ``assembly``, ``lp``, ``evaluation``,
                          ``loop`` (the whole iteration), ``verification``, ``total``, and
                          ``duration_search`` when an infeasible run searched the shortest
                          feasible duration, ``interior`` (the interior-point phase) and
                          ``second_order`` (the experimental EQP steps) when they ran
``task``                  the task, as :meth:`loadcap.task.Task.to_dict` gives it
``starts``                several starts (:mod:`loadcap.multistart`): ``count``, ``best``
                          (the start that found the answer), ``optima`` (distinct payloads,
                          how many starts reached each), ``runs``; empty for one start
``joint_names``, ``version``
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .status import Status

#: The words of every status :func:`loadcap.solve` returns, ``{name: sentence}``: a view of
#: :class:`loadcap.status.Status`, which holds them (kept for code that imports it).
STATUS_TEXT = {s.value: s.text for s in Status.of_solve()}

_ARRAYS = ("t", "q", "v", "a", "tau", "tau_check")


def _finite_or_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _counted(count, noun: str) -> str:
    """``"1 LP"``, ``"3 LPs"``: ``count`` and ``noun``, plural unless the count is one."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


@dataclass
class PayloadResult:
    """Outcome of :func:`loadcap.solve`.

    Attributes
    ----------
    status : str
        ``converged`` (the only success), ``unverified``, ``max_iterations``, ``time_limit``,
        ``stalled``, ``lp_failure``, ``numerical_failure``, ``interrupted`` or
        ``infeasible``.
    message : str
        The status in words, with the reason.
    payload_kg : float
        Largest payload found (kg).
    payload_before_kg : float
        Largest payload of the starting trajectory (kg).
    t : (K,) array, s
    q, v, a : (K, n) arrays
        Final trajectory (rad, rad/s, rad/s^2; m for prismatic joints).
    tau : (K, n) array, N m
        LP torques.
    tau_check : (K, n) array, N m
        Correction torques (RNEA with the payload).
    initial : dict
        Starting trajectory: ``t``, ``q``, ``v``, ``a``, ``tau`` (lists).
    history : list of dict
        One entry per LP.
    iterates : list of dict
        Accepted iterates (``iteration``, ``payload_kg``; ``tau`` for at most 20 of them).
    verification : dict
    timing_s : dict
    task : dict
    joint_names : list of str
    version : str
        loadcap version that produced it.
    shortest_feasible_duration_s : float or None
        For an ``infeasible`` motion: the shortest duration (s) shown feasible with zero
        payload (:func:`loadcap.feasibility.search_shortest_duration`); None otherwise, or
        when none was found.
    holding : dict
        Static payloads at the start and goal and what limits the answer (see the module
        docstring's ``holding``).
    grids : list of dict
        The grids solved, coarsest first, the answer's last (see the module docstring's
        ``grids``).
    starts : dict
        Several starts: the distinct local optima found (see the module docstring's
        ``starts``); empty for one start.
    """

    status: str
    message: str
    payload_kg: float
    payload_before_kg: float
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    tau_check: np.ndarray
    initial: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    iterates: list = field(default_factory=list)
    verification: dict = field(default_factory=dict)
    timing_s: dict = field(default_factory=dict)
    task: dict = field(default_factory=dict)
    joint_names: list = field(default_factory=list)
    version: str = ""
    shortest_feasible_duration_s: float | None = None
    holding: dict = field(default_factory=dict)
    grids: list = field(default_factory=list)
    starts: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True only for a converged and verified answer."""
        return self.status == "converged"

    @property
    def iterations(self) -> int:
        """Number of LPs solved."""
        return len(self.history)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        data = {
            "payload_kg": _finite_or_none(float(self.payload_kg)),
            "payload_before_kg": _finite_or_none(float(self.payload_before_kg)),
            "status": self.status,
            "message": self.message,
            "iterations": self.iterations,
            "shortest_feasible_duration_s": (
                None
                if self.shortest_feasible_duration_s is None
                else _finite_or_none(float(self.shortest_feasible_duration_s))
            ),
        }
        for name in _ARRAYS:
            data[name] = np.asarray(getattr(self, name), dtype=float).tolist()
        data.update(
            initial=self.initial,
            history=self.history,
            iterates=self.iterates,
            verification=self.verification,
            timing_s=self.timing_s,
            task=self.task,
            joint_names=list(self.joint_names),
            version=self.version,
            holding=self.holding,
            grids=self.grids,
            starts=self.starts,
        )
        return data

    def to_json(self, path: str | os.PathLike | None = None, indent: int | None = 1) -> str:
        """The JSON text; written to ``path`` atomically (temporary file, then rename)."""
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False)
        if path is not None:
            path = Path(path)
            directory = path.parent if str(path.parent) else Path(".")
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
            try:
                with os.fdopen(fd, "w") as fh:  # owns fd from here on
                    # mkstemp makes the file private; a result file is an ordinary file
                    umask = os.umask(0)
                    os.umask(umask)
                    os.chmod(tmp, 0o666 & ~umask)
                    fh.write(text)
                    fh.flush()
                    os.fsync(fh.fileno())
                os.replace(tmp, path)
            except BaseException:
                # an interrupted write leaves the old file (or none), never half a file
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise
        return text

    @classmethod
    def from_dict(cls, data: dict) -> PayloadResult:
        try:
            arrays = {name: np.asarray(data[name], dtype=float) for name in _ARRAYS}
            payload = data["payload_kg"]
            before = data.get("payload_before_kg")
            shortest = data.get("shortest_feasible_duration_s")
            return cls(
                status=data["status"],
                message=data.get("message", ""),
                payload_kg=math.nan if payload is None else float(payload),
                payload_before_kg=math.nan if before is None else float(before),
                initial=data.get("initial", {}),
                history=data.get("history", []),
                iterates=data.get("iterates", []),
                verification=data.get("verification", {}),
                timing_s=data.get("timing_s", {}),
                task=data.get("task", {}),
                joint_names=data.get("joint_names", []),
                version=data.get("version", ""),
                shortest_feasible_duration_s=None if shortest is None else float(shortest),
                holding=data.get("holding", {}),
                grids=data.get("grids", []),
                starts=data.get("starts", {}),
                **arrays,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"not a loadcap result: {exc}") from None

    @classmethod
    def from_json(cls, source: str | os.PathLike) -> PayloadResult:
        """Read a result from a JSON file path (or from JSON text)."""
        text = None
        if isinstance(source, (str, os.PathLike)) and not str(source).lstrip().startswith("{"):
            path = Path(source)
            if not path.is_file():
                raise InputError(f"result file {str(path)!r} does not exist")
            text = path.read_text()
        else:
            text = str(source)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"not a JSON result file ({exc})") from None
        if not isinstance(data, dict):
            raise InputError("not a loadcap result: the JSON is not an object")
        return cls.from_dict(data)

    # ------------------------------------------------------------------ text
    def iterations_text(self) -> str:
        """``'18 subproblems (17 LPs, 1 interior-point phase)'``, or ``'31 LPs'``."""
        phases = [h.get("phase") for h in self.history]
        interior = phases.count("interior")
        second = phases.count("second-order")
        if not interior and not second:
            return _counted(self.iterations, "LP")
        parts = [_counted(len(phases) - interior - second, "LP")]
        if interior:
            parts.append(_counted(interior, "interior-point phase"))
        if second:
            parts.append(_counted(second, "second-order step"))
        return f"{_counted(self.iterations, 'subproblem')} ({', '.join(parts)})"

    def holding_lines(self) -> list[str]:
        """The summary's lines on holding the payload at rest at the ends."""
        held = self.holding or {}
        if not held:
            return []

        def phrase(end: dict) -> str:
            if not end.get("holds_itself", True):
                return (
                    f"cannot hold even zero payload (joint {end.get('joint')!r} "
                    f"{end.get('limit')} used at {end.get('use_without_payload', math.nan):.3g}x)"
                )
            kg = end.get("payload_kg")
            if kg is None:
                return "unbounded (no limit depends on the payload)"
            return f"{kg:.4f} kg (joint {end.get('joint')!r} {end.get('limit')})"

        free = held.get("ends") == "free"
        lines = [
            f"held at rest:    start {phrase(held.get('start', {}))}; "
            f"goal {phrase(held.get('goal', {}))}",
        ]
        if free:
            over = held.get("exceeds_holding_at") or []
            beyond = f"; the answer exceeds what the arm holds at the {' and '.join(over)}"
            lines.append(
                "ends:            free (classic formulation: the payload need not be held at "
                "rest at the ends)" + (beyond if over else "")
            )
        elif held.get("limited_by"):
            lines.append(f"limited by:      {held['limited_by']}")
        return lines

    def grid_lines(self) -> list[str]:
        """The summary's line on the grids solved (continuation, refinement)."""
        if not self.grids:
            return []

        def phrase(grid: dict) -> str:
            kg = grid.get("payload_kg")
            added = grid.get("check_points_added")
            points = f" + {added} check points" if added else ""
            return (
                f"{grid.get('nodes')} nodes{points} ({grid.get('purpose', '?')}: "
                f"{_counted(grid.get('subproblems'), 'subproblem')}, "
                f"{math.nan if kg is None else kg:.4f} kg, {grid.get('status')}, "
                f"{grid.get('time_s') or 0.0:.2f} s)"
            )

        return ["grids:           " + " -> ".join(phrase(g) for g in self.grids)]

    def summary(self) -> str:
        """Human-readable summary (what the CLI prints on stdout)."""
        v = self.verification or {}
        lines = [
            f"task:            {self.task.get('name', '?')}",
            f"status:          {self.status} ({self.message})",
            f"payload:         {self.payload_kg:.4f} kg",
            f"before optimisation (starting trajectory): {self.payload_before_kg:.4f} kg",
            f"iterations:      {self.iterations_text()}",
        ]
        lines += self.holding_lines()
        lines += self.grid_lines()
        if self.starts:
            from .multistart import starts_line

            lines.append(starts_line(self.starts))
        if self.shortest_feasible_duration_s is not None:
            lines.append(
                f"shortest duration feasible with zero payload: "
                f"{self.shortest_feasible_duration_s:.4g} s"
            )
        if v:
            tol = v.get("tolerances", {})
            lines.append("verification:")
            corr = v.get("correction_max")
            if corr is not None:
                lines.append(
                    f"  correction torques (RNEA vs LP):     {100 * corr:.3g} % of the torque "
                    f"limit (tolerance {100 * tol.get('correction', math.nan):.3g} %)"
                )
            if v.get("correction_rl_max") is not None:
                lines.append(
                    f"  correction torques (R-L model vs LP): "
                    f"{100 * v['correction_rl_max']:.3g} %; the two models differ by "
                    f"{v['model_discrepancy']:.2g} of the limit"
                )
            if v.get("cross_check_unavailable"):
                lines.append(
                    "  correction torques (R-L model): not computed, the Rodrigues-Lagrange "
                    f"model could not be built: {v['cross_check_unavailable']}"
                )
            if v.get("dense_use_max") is not None:
                lines.append(
                    f"  limit use at the nodes {v['node_use_max']:.6f}; on a "
                    f"{v['dense_factor']}x denser grid {v['dense_use_max']:.4f} "
                    f"(accepted up to {1 + tol.get('dense', math.nan):.4f})"
                )
            families = (v.get("dense_worst") or {}).get("families") or {}
            if families:  # a drive train's torque rate, power, RMS (loadcap.limits)
                lines.append(
                    "  drive-train limits on the dense grid: "
                    + ", ".join(f"{k} {d['use']:.4f} ({d['joint']})" for k, d in families.items())
                )
            sim = v.get("simulation") or {}
            if sim.get("position_defect_max") is not None:
                pw, vw = sim.get("position_worst") or {}, sim.get("velocity_worst") or {}
                lines.append(
                    f"  shooting defects (each interval under the LP torques, vs the next node): "
                    f"position {sim['position_defect_max']:.2e} of the motion's travel "
                    f"({pw.get('joint', '?')}, t = {pw.get('t_s', math.nan):.4g} s), rate "
                    f"{sim['velocity_defect_max']:.2e} of its peak ({vw.get('joint', '?')}, "
                    f"t = {vw.get('t_s', math.nan):.4g} s)"
                )
            elif sim.get("message") and not sim.get("success", True):
                lines.append(f"  shooting defects: {sim['message']}")
            if sim.get("terminal_position_error") is not None:  # results written before
                lines.append(
                    f"  forward simulation under the LP torques: terminal error "
                    f"{sim['terminal_position_error']:.3g} rad, "
                    f"{sim['terminal_velocity_error']:.3g} rad/s"
                )
            for reason in v.get("reasons", []):
                lines.append(f"  FAILED: {reason}")
        timing = self.timing_s or {}
        if timing:
            parts = ", ".join(
                f"{k} {timing[k]:.3f}"
                for k in ("linearisation", "assembly", "lp", "evaluation", "verification")
                if k in timing
            )
            lines.append(
                f"time:            {timing.get('total', math.nan):.3f} s"
                + (f" ({parts})" if parts else "")  # no phase ran: a boundary-state refusal
            )
        return "\n".join(lines)
