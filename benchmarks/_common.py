"""Shared helpers of the benchmark scripts: arguments, markdown tables, result files.

Every script prints its table(s) as markdown on stdout, writes the same text to
``benchmarks/results/<name>.md`` and one CSV per table next to it, and prints the command
that regenerates them.  ``--quick`` runs a reduced set (what the test suite exercises) and
writes ``<name>-quick.*`` so that it never overwrites the committed full results.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent
ROOT = BENCHMARKS.parent
RESULTS = BENCHMARKS / "results"
ROBOTS = ROOT / "robots"
SEED_TASK = ROBOTS / "yang3dof.toml"
UR5_TASK = ROBOTS / "ur5.toml"
PANDA_TASK = ROBOTS / "panda.toml"


def parse_args(
    description: str,
    argv: Sequence[str] | None,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """``--quick`` and ``--out DIR`` (default ``benchmarks/results``); ``extra`` adds a
    script's own options to the parser."""
    parser = argparse.ArgumentParser(description=description)
    if extra is not None:
        extra(parser)
    parser.add_argument(
        "--quick", action="store_true", help="a reduced set, well under 30 s (the tests run it)"
    )
    parser.add_argument(
        "--out", type=Path, default=RESULTS, help="directory of the result files (%(default)s)"
    )
    return parser.parse_args(list(argv) if argv is not None else None)


def command(script: str, argv: Sequence[str] | None) -> str:
    """The command line that regenerates the results, relative to the repository root."""
    args = list(sys.argv[1:] if argv is None else argv)
    return " ".join(["python", f"benchmarks/{script}", *args])


@dataclass
class Column:
    """One column of a table: its header, the row key and how a value is printed."""

    header: str
    key: str
    fmt: str | Callable[[object], str] = "{}"

    def text(self, row: dict) -> str:
        value = row.get(self.key)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "-"
        if callable(self.fmt):
            return self.fmt(value)
        return self.fmt.format(value)


def markdown_table(columns: Sequence[Column], rows: Sequence[dict]) -> str:
    """A GitHub markdown table, numbers right-aligned."""
    head = "| " + " | ".join(c.header for c in columns) + " |"
    rule = "|" + "|".join("---:" if _numeric(c, rows) else "---" for c in columns) + "|"
    body = ["| " + " | ".join(c.text(r) for c in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def _numeric(column: Column, rows: Sequence[dict]) -> bool:
    values = [r.get(column.key) for r in rows if r.get(column.key) is not None]
    return bool(values) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
    )


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are for everyone to read
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _csv_text(columns: Sequence[str], rows: Sequence[dict]) -> str:
    import io

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(row.get(k)) for k in columns})
    return buffer.getvalue()


def _csv_value(value):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


@dataclass
class Report:
    """What a script writes: markdown text, and one CSV per table."""

    name: str
    out: Path
    quick: bool

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.stem = f"{self.name}-quick" if self.quick else self.name
        self.parts: list[str] = []
        self.csv_files: list[Path] = []

    def add(self, text: str = "") -> None:
        """Print ``text`` and keep it for the markdown file."""
        print(text, flush=True)
        self.parts.append(text)

    def table(
        self,
        columns: Sequence[Column],
        rows: Sequence[dict],
        csv_name: str | None = None,
        csv_keys: Sequence[str] | None = None,
    ) -> str:
        """Print and keep a markdown table; write its rows (full precision) as a CSV."""
        text = markdown_table(columns, rows)
        self.add(text)
        keys = list(csv_keys) if csv_keys is not None else [c.key for c in columns]
        suffix = f"-{csv_name}" if csv_name else ""
        path = self.out / f"{self.stem}{suffix}.csv"
        self.out.mkdir(parents=True, exist_ok=True)
        _atomic_write(path, _csv_text(keys, rows))
        self.csv_files.append(path)
        return text

    def finish(self, regenerate: str) -> Path:
        """Write the markdown file and print where it went and how to regenerate it."""
        self.out.mkdir(parents=True, exist_ok=True)
        footer = f"Regenerate with: `{regenerate}`"
        self.add()
        self.add(f"Measured on: {machine()}.")
        self.add()
        self.add(footer)
        path = self.out / f"{self.stem}.md"
        _atomic_write(path, "\n".join(self.parts) + "\n")
        written = ", ".join(str(relative(p)) for p in [path, *self.csv_files])
        print(f"written: {written}", flush=True)
        return path


def relative(path: Path) -> Path:
    """``path`` relative to the repository root when it lies inside it."""
    try:
        return path.resolve().relative_to(ROOT)
    except ValueError:
        return path


def machine() -> str:
    """CPUs, load average and versions: what the times were measured on."""
    import platform

    import numpy as np

    import loadcap

    try:
        load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except (OSError, AttributeError):
        load = "load average unknown"
    return (
        f"{platform.machine()}, {os.cpu_count()} CPUs, {load}; Python "
        f"{platform.python_version()}, numpy {np.__version__}, loadcap {loadcap.__version__} "
        f"at {source_state()}"
    )


def source_state() -> str:
    """The commit of the code that ran, and whether ``loadcap/`` differed from it."""
    import subprocess

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.rstrip("\n")

    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--", "loadcap")
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit"
    if not dirty:
        return f"commit {commit}"
    files = ", ".join(line[3:] for line in dirty.splitlines())
    return f"commit {commit} with uncommitted changes to {files}"


def fmt_g(digits: int = 3) -> Callable[[object], str]:
    """``{:.<digits>g}`` for floats, ``str`` for anything else."""

    def fmt(value) -> str:
        return f"{value:.{digits}g}" if isinstance(value, (int, float)) else str(value)

    return fmt


def fmt_e(digits: int = 2) -> Callable[[object], str]:
    def fmt(value) -> str:
        return f"{value:.{digits}e}" if isinstance(value, (int, float)) else str(value)

    return fmt


def log_log_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of ``log y`` against ``log x`` (nan with fewer than two points)."""
    import numpy as np

    pairs = [(a, b) for a, b in zip(x, y, strict=True) if a > 0 and b > 0 and math.isfinite(b)]
    if len(pairs) < 2:
        return math.nan
    lx, ly = np.log([p[0] for p in pairs]), np.log([p[1] for p in pairs])
    return float(np.polyfit(lx, ly, 1)[0])
