"""The benchmark scripts run (``--quick``) and print the tables they promise.

Each script's ``main(argv)`` is called with ``--quick --out <tmp>``; the printed markdown
tables are parsed and their columns and rows checked, and the files written are checked
against what was printed.  No timing is asserted: the tests only keep the scripts from rotting.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load_script(name: str):
    """Import ``benchmarks/<name>.py`` under a name of its own (it is not a package)."""
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def markdown_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """Every markdown table in ``text``: (headers, rows of cells)."""
    tables, block = [], []
    for line in [*text.splitlines(), ""]:
        line = line.strip()
        if line.startswith("|"):
            block.append([cell.strip() for cell in line.strip("|").split("|")])
            continue
        if block:
            assert len(block) >= 2 and set("".join(block[1])) <= set("-:"), block[:2]
            tables.append((block[0], block[2:]))
            block = []
    return tables


def number(cell: str) -> float:
    return math.nan if cell == "-" else float(cell)


def run(name: str, tmp_path: Path, capsys) -> tuple[str, list]:
    module = load_script(name)
    module.main(["--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert f"Regenerate with: `python benchmarks/{name}.py --quick --out {tmp_path}`" in out
    md = (tmp_path / f"{name}-quick.md").read_text()
    # the file holds what was printed, tables included
    assert markdown_tables(md) == markdown_tables(out)
    return out, markdown_tables(out)


def column(table, header: str) -> list[str]:
    headers, rows = table
    i = headers.index(header)
    return [row[i] for row in rows]


# the script end to end (~25-45 s on 2 cores): run with -m slow; its parts have fast tests
@pytest.mark.slow
def test_seed_paper_quick(tmp_path, capsys):
    module = load_script("seed_paper")
    out, tables = run("seed_paper", tmp_path, capsys)
    main, tight = tables
    assert main[0] == [c.header for c in module.COLUMNS]
    assert main[0][:4] == ["nodes", "scheme", "payload (kg)", "before (kg)"]
    assert {"LPs", "status", "time (s)", "dense-grid limit use"} <= set(main[0])
    assert [(r[0], r[1]) for r in main[1]] == [
        (str(k), s) for s in module.SCHEMES for k in module.QUICK_NODES
    ]
    for payload, before in zip(
        column(main, "payload (kg)"), column(main, "before (kg)"), strict=True
    ):
        assert number(payload) > number(before) > 0
    assert column(tight, "nodes") == [str(k) for k in module.QUICK_TIGHT_NODES]
    assert "figures: skipped in --quick" in out
    for scheme in module.SCHEMES:
        assert f"- {scheme}: converged and verified" in out
    csv = (tmp_path / "seed_paper-quick.csv").read_text().splitlines()
    assert csv[0].startswith("nodes,scheme,payload_kg,payload_before_kg,lps,status")
    assert len(csv) == 1 + len(main[1])


def test_models_quick(tmp_path, capsys):
    module = load_script("models")
    out, tables = run("models", tmp_path, capsys)
    cross, payload = tables
    assert cross[0] == [c.header for c in module.MODEL_COLUMNS]
    expected = [(label, q) for label, _ in module.ROBOTS for q in module.QUANTITIES]
    assert [(r[0], r[1]) for r in cross[1]] == expected
    # the two models are the same physics: they agree to round-off on every quantity
    assert all(number(x) < 1e-9 for x in column(cross, "max abs(RL - pin) / max abs(pin)"))
    assert all(number(x) > 0 for x in column(cross, "RL / Pinocchio"))
    assert payload[0] == [c.header for c in module.PAYLOAD_COLUMNS]
    assert column(payload, "dynamics") == [
        "Pinocchio (analytic)",
        "Rodrigues-Lagrange (finite diff.)",
    ]
    assert all(number(x) > 0 for x in column(payload, "payload (kg)"))
    assert (tmp_path / "models-quick-cross_check.csv").is_file()
    assert (tmp_path / "models-quick-payload.csv").is_file()


def test_scaling_quick(tmp_path, capsys):
    module = load_script("scaling")
    out, tables = run("scaling", tmp_path, capsys)
    nodes, dof = tables
    assert nodes[0] == [c.header for c in module.NODE_COLUMNS]
    assert column(nodes, "nodes") == [str(k) for k in module.QUICK_NODES]
    for header in ("linearisation (s)", "assembly (s)", "LP (s)", "verification (s)"):
        assert header in nodes[0] and header in dof[0]
    assert dof[0] == [c.header for c in module.DOF_COLUMNS]
    assert column(dof, "robot") == [label for label, _ in module.DOF_ROBOTS]
    assert column(dof, "DOF") == ["3", "6", "7"]
    assert all(int(x) <= module.QUICK_MAX_ITERATIONS for x in column(dof, "LPs"))
    assert all(number(x) > 0 for x in column(nodes, "tracemalloc peak (MB)"))
    assert "log-log slope of time per iteration against nodes:" in out


@pytest.mark.parametrize("name", ["seed_paper", "models", "scaling"])
def test_scripts_have_a_main_and_a_docstring(name):
    module = load_script(name)
    assert callable(module.main)
    assert module.__doc__ and "--quick" in module.__doc__


def test_scaling_memory_probe_in_a_fresh_process():
    module = load_script("scaling")
    probe = module.probe_in_subprocess(module.SEED_TASK, {"nodes": 5, "max_iterations": 1})
    assert probe["tracemalloc_mb"] > 0
    assert probe["rss_growth_mb"] >= 0 and probe["rss_base_mb"] > 0


# the script end to end (~25-45 s on 2 cores): run with -m slow; its parts have fast tests
@pytest.mark.slow
def test_sweep_quick(tmp_path, capsys):
    """benchmarks/sweep.py --quick: serial, pool and Dask rows of the seed sweeps agree."""
    module = load_script("sweep")
    assert module.main(["--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    tables = markdown_tables(out)
    assert tables, out
    headers, rows = tables[0]
    for header in ("sweep", "run", "wall (s)", "speed-up", "LPs"):
        assert header in headers
    runs = {row[headers.index("run")] for row in rows}
    assert {"serial", "pool", "dask"} <= runs
    if "max |payload - serial| (kg)" in headers:
        differences = [row[headers.index("max |payload - serial| (kg)")] for row in rows]
        assert all(d in ("0", "-") or float(d) < 1e-9 for d in differences)
    assert "Regenerate with:" in out
