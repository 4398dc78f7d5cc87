"""The table a sweep returns: one row per point, its CSV file, a text summary.

Columns, in this order (the CSV header)::

    point                 position of the point in the sweep (0, 1, ...)
    <parameters>          what the sweep varies: duration_s | axis, offset_m | x_m ... or
                          goal_<joint>_rad ...  (the row's key: resume matches on these)
    payload_kg            largest payload found (kg); 0 when there is none
    status                converged (the only success), unverified, max_iterations,
                          time_limit, stalled, lp_failure, infeasible, unreachable, error
    iterations            LPs solved for the point
    correction_max        verification: largest |tau_LP - tau_RNEA| / torque limit
    dense_use_max         verification: largest limit use on the dense grid
    time_s                wall-clock time of the point in its worker, s
    warm_from             the point whose solution started this one (empty: cold start)
    holding_kg            the smallest static payload of the ends held at rest (kg): what the
                          arm can hold still at the start and goal (empty: no end at rest)
    limited_by            what caps the payload: "the motion" or "holding at the goal", ...
    <info>                what follows from the parameters: com_x_m ... or the goal's joint
                          coordinates goal_<joint>_rad and ik_error_m
    message               the status in words (why a point failed)

Empty cells are "not available" (NaN).  The parameters are the columns between ``point``
and ``payload_kg``, the info columns those between ``warm_from`` and ``message``, so that
:meth:`SweepTable.from_csv` reads back what :meth:`SweepTable.to_csv` wrote without any
other file.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

#: columns every table has, between the parameters and the info columns
RESULT_COLUMNS = (
    "payload_kg",
    "status",
    "iterations",
    "correction_max",
    "dense_use_max",
    "time_s",
    "warm_from",
    "holding_kg",
    "limited_by",
)
#: statuses of points that were never solved
NOT_SOLVED = ("unreachable", "error")
_TEXT_COLUMNS = {"status", "message", "axis", "limited_by"}
_INT_COLUMNS = {"point", "iterations", "warm_from"}
KINDS = ("duration", "com_offset", "goals")


def kind_of(parameters: Sequence[str]) -> str:
    """The kind of sweep whose key columns are ``parameters``."""
    params = list(parameters)
    if params == ["duration_s"]:
        return "duration"
    if params == ["axis", "offset_m"]:
        return "com_offset"
    return "goals"


def key_of(row: dict, parameters: Sequence[str]) -> tuple:
    """The row's key: its parameter values, floats rounded to 12 significant digits (so a
    value read back from the CSV matches the value the sweep computed)."""
    key = []
    for name in parameters:
        value = row.get(name)
        if isinstance(value, (float, int, np.floating)) and not isinstance(value, bool):
            value = float(f"{float(value):.12g}")
        key.append(value)
    return tuple(key)


@dataclass
class SweepTable:
    """Rows of a sweep, one per point.

    Attributes
    ----------
    kind : {"duration", "com_offset", "goals"}
    parameters : list of str
        The swept columns (the key of a row).
    info : list of str
        Columns derived from the parameters (centre of mass, goal joint coordinates, ...).
    rows : list of dict
        One dict per point, keys the columns (see the module docstring), sorted by ``point``.
    task_name : str
    trajectories : dict
        Point index -> :class:`~loadcap.trajectory.Trajectory` of the points solved in this
        run (kept in memory only, for warm starts of later solves; not in the CSV).
    wall_time_s : float
        Wall-clock time of the sweep (NaN for a table read from a file).
    second_pass : SecondPass or None
        What the second pass of a duration sweep did (:mod:`loadcap.sweeps.second_pass`).
    """

    kind: str
    parameters: list[str]
    info: list[str] = field(default_factory=list)
    rows: list[dict] = field(default_factory=list)
    task_name: str = ""
    trajectories: dict = field(default_factory=dict, repr=False)
    wall_time_s: float = math.nan
    second_pass: object = field(default=None, repr=False)

    # ------------------------------------------------------------------ access
    @property
    def columns(self) -> list[str]:
        return ["point", *self.parameters, *RESULT_COLUMNS, *self.info, "message"]

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[dict]:
        return iter(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One column over the rows (floats, NaN where empty; objects for text columns)."""
        if name not in self.columns:
            raise InputError(f"no column {name!r}; the table has: {', '.join(self.columns)}")
        values = [row.get(name) for row in self.rows]
        if name in _TEXT_COLUMNS:
            return np.array(values, dtype=object)
        return np.array([math.nan if v is None else float(v) for v in values])

    def key(self, row: dict) -> tuple:
        return key_of(row, self.parameters)

    def by_key(self) -> dict[tuple, dict]:
        return {self.key(row): row for row in self.rows}

    def sort(self) -> None:
        self.rows.sort(key=lambda row: row["point"])

    @property
    def converged(self) -> list[dict]:
        return [row for row in self.rows if row["status"] == "converged"]

    @property
    def failures(self) -> list[dict]:
        """Rows whose status is not ``converged``."""
        return [row for row in self.rows if row["status"] != "converged"]

    # ------------------------------------------------------------------ LPs
    def lp_counts(self) -> dict:
        """LPs of the solved points, split by cold and warm starts.

        Cold and warm points are different points (the anchors are often the hard ones), so
        their means do not tell what the warm starts saved; ``benchmarks/sweep.py`` measures
        that by running the sweep both ways.
        """
        solved = [r for r in self.rows if r["status"] not in NOT_SOLVED]
        cold = [r["iterations"] for r in solved if r.get("warm_from") is None]
        warm = [r["iterations"] for r in solved if r.get("warm_from") is not None]
        mean_cold = float(np.mean(cold)) if cold else math.nan
        mean_warm = float(np.mean(warm)) if warm else math.nan
        return {
            "total": int(sum(cold) + sum(warm)),
            "cold_points": len(cold),
            "warm_points": len(warm),
            "mean_cold": mean_cold,
            "mean_warm": mean_warm,
        }

    # ------------------------------------------------------------------ text
    def summary(self) -> str:
        """Counts of the statuses, LPs (cold and warm starts) and time."""
        counts: dict[str, int] = {}
        for row in self.rows:
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        statuses = ", ".join(f"{n} {s}" for s, n in sorted(counts.items(), key=lambda x: -x[1]))
        lps = self.lp_counts()
        lines = [f"{len(self.rows)} points: {statuses or 'none'}"]
        if lps["cold_points"] or lps["warm_points"]:
            text = (
                f"LPs: {lps['total']} in all; {lps['cold_points']} cold starts "
                f"({_mean(lps['mean_cold'])} LPs each), {lps['warm_points']} warm starts "
                f"({_mean(lps['mean_warm'])} LPs each)"
            )
            lines.append(text)
        if self.kind == "duration":
            lines.append(self.knee_line())
        if math.isfinite(self.wall_time_s):
            cpu = sum(r["time_s"] for r in self.rows if _finite(r.get("time_s")))
            lines.append(
                f"time: {self.wall_time_s:.1f} s wall clock, {cpu:.1f} s summed over the points"
            )
        return "\n".join(lines)

    def knee(self) -> tuple[float, float]:
        """The knee of a payload-duration curve: the shortest swept duration (s) that moves
        the full holding payload (converged, capped by holding rather than by the motion),
        and that payload (kg); NaNs when no swept duration reaches it."""
        reached = [
            row
            for row in self.converged
            if str(row.get("limited_by") or "").startswith("holding")
            and _finite(row.get("duration_s"))
        ]
        if not reached:
            return math.nan, math.nan
        first = min(reached, key=lambda row: float(row["duration_s"]))
        return float(first["duration_s"]), float(first["payload_kg"])

    def knee_line(self) -> str:
        """The summary's sentence on the knee (see :meth:`knee`)."""
        duration, payload = self.knee()
        if math.isnan(duration):
            return (
                "knee: no swept duration moves the full holding payload (every answer is "
                "capped by the motion); sweep longer durations"
            )
        shorter = [
            float(row["duration_s"])
            for row in self.converged
            if _finite(row.get("duration_s")) and float(row["duration_s"]) < duration
        ]
        below = f", {max(shorter):.4g} s does not" if shorter else ""
        return (
            f"knee: {duration:.4g} s is the shortest swept duration that moves the full holding "
            f"payload ({payload:.4g} kg){below}"
        )

    def to_text(self) -> str:
        """The table as aligned text (parameters, payload, status, LPs, time), for stdout."""
        extra = ["ik_error_m"] if "ik_error_m" in self.info else []
        columns = ["point", *self.parameters, *extra, "payload_kg", "status", "iterations"]
        columns.append("time_s")
        cells = [[_cell(row.get(c), c) for c in columns] for row in self.rows]
        widths = [max([len(c), *(len(r[i]) for r in cells)]) for i, c in enumerate(columns)]
        lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=True))]
        for r in cells:
            lines.append("  ".join(x.rjust(w) for x, w in zip(r, widths, strict=True)))
        return "\n".join(lines)

    # ------------------------------------------------------------------ CSV
    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the table (header, one row per point) to ``path`` atomically."""
        path = Path(path)
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.columns)
        for row in sorted(self.rows, key=lambda r: r["point"]):
            writer.writerow([_csv_value(row.get(c)) for c in self.columns])
        atomic_write(path, buffer.getvalue())
        return path

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> SweepTable:
        """Read a table that :meth:`to_csv` wrote."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"sweep table {str(path)!r} does not exist")
        with path.open(newline="") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                raise InputError(f"{path}: empty file, not a sweep table") from None
            records = [r for r in reader if r]
        parameters, info = split_header(header, str(path))
        rows = []
        for number, record in enumerate(records, start=2):
            if len(record) != len(header):
                raise InputError(
                    f"{path}, line {number}: {len(record)} cells, the header has {len(header)}"
                )
            try:
                rows.append({c: _parse(c, v) for c, v in zip(header, record, strict=True)})
            except ValueError as exc:
                raise InputError(f"{path}, line {number}: {exc}") from None
        table = cls(kind_of(parameters), parameters, info, rows)
        table.sort()
        return table

    # ------------------------------------------------------------------ figures
    def plot(self, out_dir: str | os.PathLike, formats: Sequence[str] = ("png",)) -> list[Path]:
        """Draw the sweep's figure(s) into ``out_dir`` (curve, chart or heat map).

        matplotlib is imported here, not before (``pip install loadcap[plot]``).
        """
        from .plots import plot_table

        return plot_table(self, out_dir, formats)


def split_header(header: Sequence[str], where: str) -> tuple[list[str], list[str]]:
    """Parameters and info columns of a CSV header; InputError if it is not a sweep table."""
    header = list(header)
    need = ["point", *RESULT_COLUMNS, "message"]
    missing = [c for c in need if c not in header]
    if missing or header[0] != "point" or header[-1] != "message":
        raise InputError(
            f"{where}: not a loadcap sweep table (the header needs point, ..., "
            f"{', '.join(RESULT_COLUMNS)}, ..., message; missing: {', '.join(missing) or '-'})"
        )
    first, last = header.index("payload_kg"), header.index(RESULT_COLUMNS[-1])
    if header[first : last + 1] != list(RESULT_COLUMNS):
        raise InputError(f"{where}: the columns {', '.join(RESULT_COLUMNS)} must follow each other")
    parameters = header[1:first]
    if not parameters:
        raise InputError(f"{where}: no parameter column between 'point' and 'payload_kg'")
    return parameters, header[last + 1 : -1]


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is private; a table is not
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _mean(x: float) -> str:
    return f"{x:.1f}" if math.isfinite(x) else "-"


def _csv_value(value):
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        return "" if math.isnan(value) else repr(float(value))
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return str(value)


def _parse(column: str, text: str):
    if column in _TEXT_COLUMNS:
        return text
    if text == "":
        return None if column in _INT_COLUMNS else math.nan
    if column in _INT_COLUMNS:
        return int(text)
    return float(text)


def _cell(value, column: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, str):
        return value
    if column == "payload_kg":
        return f"{value:.4f}"
    if column in ("time_s",):
        return f"{value:.2f}"
    if isinstance(value, int):
        return str(value)
    return f"{value:.6g}"
