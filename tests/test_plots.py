"""Figures of a result: every file written, readable formats, lazy matplotlib, odd results."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import loadcap
from loadcap import plots
from loadcap.errors import InputError, LoadcapError
from loadcap.result import PayloadResult

needs_matplotlib = pytest.mark.skipif(
    importlib.util.find_spec("matplotlib") is None, reason="matplotlib is not installed"
)

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return len(data) > 1000 and data.startswith(PNG_SIGNATURE)


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(ROBOTS / "yang3dof.toml")


@pytest.fixture(scope="module")
def seed_result(seed_task, tmp_path_factory):
    """The seed task on a coarse grid, read back from its JSON file."""
    result = loadcap.solve(seed_task, nodes=30)
    path = tmp_path_factory.mktemp("result") / "result.json"
    result.to_json(path)
    return PayloadResult.from_json(path)


@pytest.fixture(scope="module")
def infeasible_result(seed_task):
    """0.05 s for a 30 deg swing: beyond the motors even without payload (the restoration
    phase cannot succeed, so a few of its LPs are enough)."""
    result = loadcap.solve(seed_task, duration=0.05, nodes=30, max_iterations=20)
    assert result.status == "infeasible"
    return result


@pytest.fixture(scope="module")
def png_and_svg(seed_result, tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    return out, plots.plot_result(seed_result, out, formats=("png", "svg"))


def test_import_does_not_load_matplotlib():
    code = (
        "import sys, loadcap.plots\n"
        "loaded = [m for m in sys.modules if m == 'matplotlib' or m.startswith('matplotlib.')]\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@needs_matplotlib
def test_every_figure_in_every_format(png_and_svg):
    out, written = png_and_svg
    expected = [out / f"{name}.{fmt}" for name in plots.FIGURES for fmt in ("png", "svg")]
    assert written == expected
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in expected)
    for path in written:
        if path.suffix == ".png":
            assert _is_png(path), path
        else:
            text = path.read_text()
            assert text.lstrip().startswith("<?xml") and "<svg" in text, path


@needs_matplotlib
def test_figures_are_labelled(png_and_svg, seed_result):
    """Titles, joint names, units and legends (matplotlib's SVG keeps each text as a comment)."""
    out, _ = png_and_svg
    texts = {
        name: set(re.findall(r"<!-- (.*?) -->", (out / f"{name}.svg").read_text()))
        for name in plots.FIGURES
    }
    for name in ("torques", "torque_speed", "joints"):
        assert set(seed_result.joint_names) <= texts[name], name
    assert {"time (s)", "torque (N m)", "LP torque"} <= texts["torques"]
    assert any("correction torque" in t for t in texts["torques"])
    assert any("motor characteristic" in t for t in texts["torque_speed"])
    assert {"angle (deg)", "rate (deg/s)"} <= texts["joints"]
    assert {"x (m)", "y (m)", "z (m)"} <= texts["path3d"]
    assert "payload (kg)" in texts["payload_history"]
    assert any(f"status: {seed_result.status}" in t for t in texts["payload_history"])
    assert any("before optimisation" in t for t in texts["payload_history"])
    assert any(t.startswith("iteration 0") for t in texts["torque_iterations"])


@needs_matplotlib
def test_infeasible_result_in_png_by_default(infeasible_result, tmp_path):
    """No verification, a restoration history, huge torques: all figures, PNG only."""
    assert infeasible_result.verification == {}
    written = plots.plot_result(infeasible_result, tmp_path)
    assert [p.name for p in written] == [f"{name}.png" for name in plots.FIGURES]
    assert all(_is_png(p) for p in written)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in written)


@needs_matplotlib
def test_degraded_result(seed_result, tmp_path):
    """Robot not rebuildable, no history or iterates, box actuators, euler scheme."""
    data = json.loads(seed_result.to_json())
    data.update(history=[], iterates=[], verification={})
    data["task"]["robot"] = {"urdf": str(tmp_path / "gone.urdf"), "payload_frame": "tool"}
    data["task"]["actuators"] = {
        "model": "box",
        "effort": [500.0, 1000.0, 400.0],
        "velocity": [1.0, 1.0, 1.0],  # below the motion's speeds: empty envelope there
    }
    data["task"]["solver"]["scheme"] = "euler"
    with pytest.warns(UserWarning, match="path3d skipped"):
        written = plots.plot_result(PayloadResult.from_dict(data), tmp_path, formats=("svg",))
    assert [p.stem for p in written] == [n for n in plots.FIGURES if n != "path3d"]

    def texts(name):
        return set(re.findall(r"<!-- (.*?) -->", (tmp_path / f"{name}.svg").read_text()))

    assert "speed beyond the actuator's limit" in texts("torques")
    assert any(t.startswith("box limits") for t in texts("torque_speed"))
    assert "no LP was solved" in texts("payload_history")
    assert "no accepted iterate in this result" in texts("torque_iterations")


def test_missing_matplotlib_is_a_loadcap_error(seed_result, tmp_path, monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(LoadcapError, match=r"pip install loadcap\[plot\]") as info:
        plots.plot_result(seed_result, tmp_path)
    assert isinstance(info.value, ImportError)  # what loadcap.cli catches
    assert not list(tmp_path.iterdir())


@needs_matplotlib
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"formats": ("png", "gif")}, "format 'gif'"),
        ({"formats": ()}, "no plot format"),
        ({"torque_joint": "elbow"}, "joint1, joint2, joint3"),
        ({"torque_joint": 3}, r"0 \.\. 2"),
    ],
)
def test_bad_arguments(seed_result, tmp_path, kwargs, match):
    with pytest.raises(InputError, match=match):
        plots.plot_result(seed_result, tmp_path, **kwargs)
    assert not list(tmp_path.glob("*.png"))


@needs_matplotlib
def test_out_dir_that_is_a_file(seed_result, tmp_path):
    target = tmp_path / "file"
    target.write_text("")
    with pytest.raises(InputError, match="not a directory"):
        plots.plot_result(seed_result, target)


def test_spread_keeps_first_and_last():
    assert plots._spread(1) == [0]
    assert plots._spread(3) == [0, 1, 2]
    picked = plots._spread(22)
    assert picked[0] == 0 and picked[-1] == 21 and len(picked) == 5


@needs_matplotlib
def test_default_joint_is_the_most_used_torque_limit(seed_result, seed_task):
    ctx = plots._context(seed_result, seed_task.robot)
    fin = ctx.final
    c_tau, c_v, rhs = seed_task.actuators.inequalities()
    use = np.max((c_tau * fin.tau[:, None, :] + c_v * fin.v[:, None, :]) / rhs, axis=1)
    assert plots._select_joint(ctx, None) == int(np.argmax(use.mean(axis=0)))
    assert plots._select_joint(ctx, "joint1") == 0
