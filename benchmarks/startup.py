"""Start-up time: ``import loadcap`` and ``loadcap --help``, each in a fresh process.

Every row runs its command ``--runs`` times (default 5; 3 with ``--quick``) in a new
interpreter and reports the median and the range of the process wall time (start to exit,
interpreter start-up included).  For the ``import`` rows the median of the in-process import
time that ``python -X importtime`` reports for the top-level module is printed as well.  The
rows above the rule are the references: the bare interpreter and the libraries loadcap
builds on.  The last row is what the first solve pays: ``import loadcap.solve`` (Pinocchio,
SciPy, qpsolvers and the LP back-ends).

Run ``python benchmarks/startup.py [--quick] [--runs N] [--out DIR]`` from the repository
root.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS, ROOT, Column, Report, command, fmt_g  # noqa: E402

COLUMNS = [
    Column("what", "what"),
    Column("command", "command", "`{}`"),
    Column("median wall, s", "wall_s", fmt_g(3)),
    Column("min wall, s", "wall_min_s", fmt_g(3)),
    Column("max wall, s", "wall_max_s", fmt_g(3)),
    Column("median import, s", "import_s", fmt_g(3)),
]

#: (label, module imported with -X importtime, or None for a command line)
REFERENCES = [
    ("interpreter", None),
    ("numpy", "numpy"),
    ("pinocchio", "pinocchio"),
]


def loadcap_command() -> list[str]:
    """The installed ``loadcap`` script next to this interpreter, else ``python -m``."""
    script = Path(sys.executable).parent / "loadcap"
    if script.is_file():
        return [str(script)]
    found = shutil.which("loadcap")
    return [found] if found else [sys.executable, "-m", "loadcap.cli"]


def import_time_s(stderr: str, module: str) -> float:
    """The cumulative import time of ``module`` in ``python -X importtime`` output, s."""
    for line in reversed(stderr.splitlines()):
        parts = [p.strip() for p in line.removeprefix("import time:").split("|")]
        if len(parts) == 3 and parts[2] == module:
            return int(parts[1]) * 1e-6
    raise RuntimeError(f"no import time of {module!r} in:\n{stderr[-2000:]}")


def measure(argv: list[str], runs: int, module: str | None = None) -> dict:
    """Run ``argv`` ``runs`` times: median, min and max wall time; median import time."""
    walls, imports = [], []
    for _ in range(runs):
        start = time.perf_counter()
        done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
        walls.append(time.perf_counter() - start)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}):\n{done.stderr}")
        if module is not None:
            imports.append(import_time_s(done.stderr, module))
    return {
        "wall_s": statistics.median(walls),
        "wall_min_s": min(walls),
        "wall_max_s": max(walls),
        "import_s": statistics.median(imports) if imports else None,
    }


def python_import(module: str, then: str = "") -> tuple[list[str], str]:
    code = f"import {module}" + (f"; {then}" if then else "")
    return [sys.executable, "-X", "importtime", "-c", code], f'python -X importtime -c "{code}"'


def main(argv: Sequence[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 runs a row (the tests run it)")
    parser.add_argument("--runs", type=int, help="runs a row (default 5, 3 with --quick)")
    parser.add_argument(
        "--out", type=Path, default=RESULTS, help="directory of the result files (%(default)s)"
    )
    args = parser.parse_args(list(argv) if argv is not None else None)
    runs = args.runs if args.runs is not None else (3 if args.quick else 5)
    if runs < 1:
        parser.error("--runs: at least 1")
    report = Report("startup", args.out, args.quick)

    rows = []
    for label, module in REFERENCES:
        if module is None:
            cmd, shown = [sys.executable, "-c", "pass"], 'python -c "pass"'
            rows.append({"what": label, "command": shown, **measure(cmd, runs)})
        else:
            cmd, shown = python_import(module)
            rows.append({"what": label, "command": shown, **measure(cmd, runs, module)})
    cmd, shown = python_import("loadcap")
    rows.append({"what": "import loadcap", "command": shown, **measure(cmd, runs, "loadcap")})
    cli = loadcap_command()
    rows.append(
        {"what": "loadcap --help", "command": "loadcap --help", **measure([*cli, "--help"], runs)}
    )
    cmd, shown = python_import("loadcap.solve")
    rows.append(
        {"what": "first solve's imports", "command": shown, **measure(cmd, runs, "loadcap.solve")}
    )

    report.add("## Start-up time")
    report.add()
    report.add(
        f"Median of {runs} runs a row, each in a new process; wall = process start to exit "
        "(interpreter start-up included); import = the cumulative time `-X importtime` reports "
        "for the module named. `import loadcap` and `loadcap --help` load neither Pinocchio "
        "nor SciPy nor the LP back-ends; the first use of a name that needs them (such as "
        "`loadcap.solve`) pays for them: the last row."
    )
    report.add()
    report.table(COLUMNS, rows)
    report.finish(command("startup.py", argv))
    return rows


if __name__ == "__main__":
    main()
