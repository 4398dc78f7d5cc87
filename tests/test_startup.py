"""Start-up: ``import loadcap`` and the CLI's parser load none of the heavy libraries.

Each check runs in a fresh interpreter (this process has long imported everything) and reads
``sys.modules`` there: which modules got imported, never how long it took.  The lazy
re-exports of :mod:`loadcap` are checked against the submodules that define the names.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
import subprocess
import sys
import types
from pathlib import Path

import pytest

import loadcap

ROOT = Path(__file__).resolve().parents[1]

#: top-level packages that take tens to hundreds of milliseconds to import
HEAVY = (
    "pinocchio",
    "scipy",
    "qpsolvers",
    "clarabel",
    "highspy",
    "yourdfpy",
    "trimesh",
    "matplotlib",
    "dask",
    "distributed",
)

#: the public names ``from loadcap import X`` gave before the re-exports became lazy
PUBLIC = {
    "ActuatorModel",
    "BoxActuators",
    "CarriedPayload",
    "DriveTrain",
    "FrameNotFound",
    "InputError",
    "JointLimits",
    "LimitError",
    "LinearTorqueSpeed",
    "LoadcapError",
    "ModelError",
    "Payload",
    "PayloadResult",
    "PowerLimit",
    "RMSTorque",
    "Robot",
    "SolverError",
    "SolverSettings",
    "SweepTable",
    "Task",
    "TorqueRate",
    "Trajectory",
    "__version__",
    "actuators_from_dict",
    "boundary_state_problems",
    "is_feasible",
    "load_robot",
    "load_task",
    "make_task",
    "payload_along",
    "quintic",
    "shortest_duration",
    "shortest_feasible_duration",
    "solve",
    "sweep_com_offset",
    "sweep_duration",
    "sweep_goals",
    "task_from_dict",
    # added since: the static payload (issue 12)
    "StaticPayloads",
    "static_map",
    "static_payload",
    # added since: actuator sizing (issue 12)
    "JointSizing",
    "UniformSizing",
    "size_joints",
    "size_uniform",
}

REPORT = """
import json, sys
heavy = set(json.loads(sys.argv[1]))
print(json.dumps({
    "heavy": sorted(m for m in sys.modules if m.split(".")[0] in heavy),
    "loadcap": sorted(m for m in sys.modules if m.split(".")[0] == "loadcap"),
}))
"""


def fresh(code: str, *args: str, heavy: tuple[str, ...] = HEAVY) -> dict:
    """Run ``code`` in a new interpreter, then report the modules it imported.

    ``heavy``: the top-level packages reported under ``"heavy"``; ``args``: the script's
    ``sys.argv[2:]``.
    """
    script = "\n".join([code, REPORT])
    done = subprocess.run(
        [sys.executable, "-c", script, json.dumps(heavy), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_import_loadcap_imports_nothing_heavy():
    seen = fresh("import loadcap")
    assert seen["heavy"] == []
    assert seen["loadcap"] == ["loadcap", "loadcap._version"]


CLI = """
import contextlib, io, sys
from loadcap.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    status = main(sys.argv[2:])
assert status == 0, status
assert {expect!r} in out.getvalue(), out.getvalue()
"""


@pytest.mark.parametrize(
    "argv, expect",
    [
        (["--help"], "usage: loadcap"),
        (["--version"], loadcap.__version__),
        (["solve", "--help"], "--max-iterations"),
        (["plot", "--help"], "RESULT.json"),
        (["sweep", "goals", "--help"], "--grid"),
        (["static", "--help"], "--poses-deg"),
        (["size", "--help"], "--per-joint"),
    ],
)
def test_cli_help_imports_nothing_heavy(argv, expect):
    seen = fresh(CLI.format(expect=expect), *argv, heavy=(*HEAVY, "numpy"))
    assert seen["heavy"] == []  # not even numpy: the parser needs none of it
    # the parser is built from the light modules only
    assert {"loadcap.cli", "loadcap.settings"} <= set(seen["loadcap"])
    assert not {"loadcap.solve", "loadcap.robot", "loadcap.plots"} & set(seen["loadcap"])


def test_cli_robots_imports_no_plotting_and_no_solver():
    seen = fresh(CLI.format(expect="ur5"), "robots")
    assert "loadcap.plots" not in seen["loadcap"]
    assert "loadcap.solve" not in seen["loadcap"]
    imported = {m.split(".")[0] for m in seen["heavy"]}
    assert "pinocchio" in imported  # the report can see an import: the robot module's
    assert not imported & {"matplotlib", "scipy", "qpsolvers", "yourdfpy", "trimesh", "dask"}



def test_loading_a_task_imports_no_optimiser_plotting_or_mesh_stack():
    """Loading a task (the solver's modules, the limit families) needs scipy.sparse, not
    scipy.optimize (0.6 s), nor the plotting or URDF mesh stacks."""
    seen = fresh("import loadcap.task, loadcap.solve, loadcap.limits", heavy=("scipy", *HEAVY))
    assert "scipy.sparse" in seen["heavy"]  # the report can see scipy's submodules
    assert "scipy.optimize" not in seen["heavy"]
    top = {m.split(".")[0] for m in seen["heavy"]}
    assert not top & {"matplotlib", "yourdfpy", "trimesh", "dask"}

def test_cli_functions_that_use_numpy_import_it():
    """cli.py imports numpy only under TYPE_CHECKING: a function using ``np`` imports it."""
    tree = ast.parse((ROOT / "loadcap" / "cli.py").read_text())
    top = {
        alias.asname or alias.name
        for node in tree.body
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in node.names
    }
    assert "np" not in top  # else the test below has nothing to check
    missing = []
    for node in ast.walk(tree):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        body = [n for statement in node.body for n in ast.walk(statement)]
        uses = any(isinstance(n, ast.Name) and n.id == "np" for n in body)
        imports = any(
            isinstance(n, ast.Import) and any((a.asname or a.name) == "np" for a in n.names)
            for n in body
        )
        if uses and not imports:
            missing.append(node.name)
    # nested functions see their enclosing function's import
    nested = {
        inner.name
        for outer in ast.walk(tree)
        if isinstance(outer, ast.FunctionDef)
        for statement in outer.body
        for inner in ast.walk(statement)
        if isinstance(inner, ast.FunctionDef)
    }
    assert [name for name in missing if name not in nested] == []


def test_all_lists_the_public_names_of_before():
    assert set(loadcap.__all__) == PUBLIC
    assert len(loadcap.__all__) == len(PUBLIC)
    assert set(loadcap.__all__) == {*loadcap._EXPORTS, "__version__"}
    assert set(loadcap.__all__) <= set(dir(loadcap))
    namespace: dict = {}
    exec("from loadcap import *", namespace)
    assert PUBLIC <= set(namespace)


@pytest.mark.parametrize("name", sorted(PUBLIC - {"__version__"}))
def test_every_public_name_is_the_submodules_object(name):
    namespace: dict = {}
    exec(f"from loadcap import {name}", namespace)
    module = importlib.import_module(f"loadcap.{loadcap._EXPORTS[name]}")
    assert namespace[name] is getattr(module, name)
    assert getattr(loadcap, name) is getattr(module, name)


def test_submodules_are_attributes_and_unknown_names_are_not():
    for name in ("lp", "ilp", "robot", "sweeps", "verify", "transcription"):
        module = getattr(loadcap, name)
        assert isinstance(module, types.ModuleType)
        assert module is sys.modules[f"loadcap.{name}"]
    assert not hasattr(loadcap, "no_such_name")
    with pytest.raises(AttributeError, match="no_such_name"):
        loadcap.no_such_name  # noqa: B018


@pytest.mark.parametrize(
    "code",
    [
        "import loadcap.solve\nimport loadcap",  # the submodule first
        "import loadcap\nimport loadcap.sweeps.worker",  # imported by another module
        "import loadcap\nfrom loadcap import solve",
    ],
)
def test_loadcap_solve_stays_the_function(code):
    check = code + (
        "\nimport sys, types"
        "\nassert callable(loadcap.solve) and not isinstance(loadcap.solve, types.ModuleType)"
        "\nassert loadcap.solve is sys.modules['loadcap.solve'].solve"
    )
    seen = fresh(check)
    assert "loadcap.solve" in seen["loadcap"]


def test_startup_benchmark_prints_its_table(tmp_path, capsys):
    """``benchmarks/startup.py`` runs and prints the rows it promises (no time asserted)."""
    path = ROOT / "benchmarks" / "startup.py"
    spec = importlib.util.spec_from_file_location("benchmark_startup", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    rows = module.main(["--quick", "--runs", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    labels = [row["what"] for row in rows]
    assert labels == [
        "interpreter",
        "numpy",
        "pinocchio",
        "import loadcap",
        "loadcap --help",
        "first solve's imports",
    ]
    head = "| " + " | ".join(c.header for c in module.COLUMNS) + " |"
    assert head in out
    for row in rows:
        assert f"| {row['what']} |" in out
        assert row["wall_min_s"] <= row["wall_s"] <= row["wall_max_s"]
        assert row["wall_s"] > 0
    imports = {row["what"]: row["import_s"] for row in rows}
    assert imports["interpreter"] is None and imports["loadcap --help"] is None
    assert all(imports[k] > 0 for k in ("numpy", "pinocchio", "import loadcap"))
    assert (tmp_path / "startup-quick.md").read_text().count("| import loadcap |") == 1
    assert (tmp_path / "startup-quick.csv").is_file()
