"""The motion page (``loadcap view``): its structure, its numbers, bad input, a real browser.

The structural tests read the scene back out of the HTML and compare it with quantities
computed here independently: the nodes and limit use of the result (the linear motor
model's rows written out by hand), forward kinematics of a Pinocchio model built straight
from the URDF (``conftest.reference_model``), the mesh files the URDF names (parsed with
ElementTree).  The browser tests open the page in headless Chromium (Debian's ``chromium``:
``apt-get install -y chromium``), play it, take screenshots at the start and the end, and
check that the pixels change where the payload was and went, that they do not change far
from the robot, and that no script error was recorded.  They skip when Chromium is absent,
unless ``LOADCAP_REQUIRE_BROWSER`` is set (as ``.ci/run`` does), where they fail instead.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import CASES, ROOT, reference_configuration, reference_model

import loadcap
from loadcap.cli import main
from loadcap.errors import InputError, LoadcapError, ModelError
from loadcap.result import PayloadResult
from loadcap.view import build_scene, page, read_result, render_html, scene_of_html, write_html
from loadcap.view.visuals import MeshesMissing

ROBOTS = ROOT / "robots"
NODES = 20


@pytest.fixture(scope="module")
def seed_result(tmp_path_factory) -> PayloadResult:
    """The seed task on a coarse grid (well under a second), read back from its file."""
    result = loadcap.solve(loadcap.load_task(ROBOTS / "yang3dof.toml"), nodes=NODES)
    path = tmp_path_factory.mktemp("seed") / "seed.json"
    result.to_json(path)
    return PayloadResult.from_json(path)


@pytest.fixture(scope="module")
def ur5_result() -> PayloadResult:
    return loadcap.solve(loadcap.load_task(ROBOTS / "ur5.toml"), nodes=NODES)


@pytest.fixture(scope="module")
def seed_page(seed_result, tmp_path_factory) -> tuple[Path, dict]:
    path = write_html(seed_result, tmp_path_factory.mktemp("page") / "seed.html")
    return path, scene_of_html(path.read_text())


@pytest.fixture(scope="module")
def ur5_page(ur5_result, tmp_path_factory) -> tuple[Path, dict]:
    path = write_html(ur5_result, tmp_path_factory.mktemp("page") / "ur5.html")
    return path, scene_of_html(path.read_text())


def _matrix(column_major) -> np.ndarray:
    return np.asarray(column_major, dtype=float).reshape(4, 4).T


# --------------------------------------------------------------------------------------
# structure and numbers
# --------------------------------------------------------------------------------------


def test_page_fetches_nothing(seed_page):
    text = seed_page[0].read_text()
    assert "<script src" not in text.lower()
    assert "<link" not in text.lower()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text, re.I)
    # every script is inline: as many openings as closings, and MeshCat's viewer is one
    assert text.count("<script") == text.count("</script>") == 4
    assert "MeshCat" in text and text.index("MeshCat") < text.index("loadcap's motion page")


def test_nodes_and_times_are_the_results(seed_page, seed_result):
    scene = seed_page[1]
    after, before = scene["trajectories"]["after"], scene["trajectories"]["before"]
    K, n = seed_result.q.shape
    assert (K, n) == (NODES, 3)
    np.testing.assert_allclose(after["t"], seed_result.t, atol=1e-6)
    np.testing.assert_allclose(after["q"], seed_result.q, atol=1e-6)
    np.testing.assert_allclose(before["t"], seed_result.initial["t"], atol=1e-6)
    np.testing.assert_allclose(before["q"], seed_result.initial["q"], atol=1e-6)
    L = len(scene["links"])
    for traj in (after, before):
        assert np.shape(traj["links"]) == (K, L, 16)
        assert np.shape(traj["payload"]) == (K, 16)
        assert np.shape(traj["path"]) == (K, 3)
        assert np.shape(traj["use"]) == (K, n)
    assert scene["joints"] == ["joint1", "joint2", "joint3"]
    assert after["payload_kg"] == pytest.approx(seed_result.payload_kg)
    assert before["payload_kg"] == pytest.approx(seed_result.payload_before_kg)


def _linear_use(task: dict, tau, v) -> np.ndarray:
    """|tau| <= K1 - (K1 / w0) |qdot|, written as a use: (|tau| + K1 |qdot| / w0) / K1."""
    k1 = np.asarray(task["actuators"]["stall_torque"], dtype=float)
    w0 = np.asarray(task["actuators"]["no_load_speed"], dtype=float)
    tau, v = np.asarray(tau, dtype=float), np.asarray(v, dtype=float)
    return (np.abs(tau) + k1 * np.abs(v) / w0) / k1


def test_limit_use_is_the_results(seed_page, seed_result):
    scene = seed_page[1]
    after = np.asarray(scene["trajectories"]["after"]["use"])
    before = np.asarray(scene["trajectories"]["before"]["use"])
    expected = _linear_use(seed_result.task, seed_result.tau_check, seed_result.v)
    np.testing.assert_allclose(after, expected, atol=2e-6)
    # the largest is the verification's limit use at the nodes
    assert after.max() == pytest.approx(seed_result.verification["node_use_max"], abs=2e-6)
    initial = seed_result.initial
    np.testing.assert_allclose(
        before, _linear_use(seed_result.task, initial["tau"], initial["v"]), atol=2e-6
    )
    # each touches a limit (the payload before is the most the start can carry), but the
    # optimum runs on its motor limits nearly all the time
    assert after.max() > 0.99 and before.max() > 0.99
    assert after.mean() > 0.8 > before.mean()


def test_payload_frame_follows_an_independent_model(seed_page, seed_result):
    """The payload's pose at each node against forward kinematics of Pinocchio's model built
    straight from the URDF."""
    model = reference_model(CASES["seed"])
    data = model.createData()
    frame = model.getFrameId("tool")
    traj = seed_page[1]["trajectories"]["after"]
    for k, theta in enumerate(seed_result.q):
        pin.framesForwardKinematics(model, data, reference_configuration(model, theta))
        np.testing.assert_allclose(
            _matrix(traj["payload"][k]), data.oMf[frame].homogeneous, atol=2e-6
        )
        np.testing.assert_allclose(traj["path"][k], data.oMf[frame].translation, atol=2e-6)
    # the motion goes somewhere: the payload travels tens of centimetres
    assert np.linalg.norm(np.ptp(np.asarray(traj["path"]), axis=0)) > 0.2


def test_seed_arm_is_drawn_with_shapes(seed_page):
    """The seed URDF has no <visual>: a sphere at each joint and a cylinder to the next."""
    scene = seed_page[1]
    assert scene["visual_source"] == "shapes"
    assert scene["links"] == ["universe", "joint1", "joint2", "joint3"]
    kinds = {(v["link"], v["kind"]) for v in scene["visuals"]}
    for link in (1, 2, 3):
        assert (link, "sphere") in kinds and (link, "cylinder") in kinds
    assert not any(v["kind"] == "mesh" for v in scene["visuals"])
    # the cylinders' lengths are the DH offsets: d1 = 0.75, a2 = 0.5, a3 = 0.35 m
    lengths = sorted(v["size"][1] for v in scene["visuals"] if v["kind"] == "cylinder")
    np.testing.assert_allclose(lengths, [0.35, 0.5, 0.75], atol=1e-6)
    # a point mass: drawn as a sphere at the payload frame
    assert scene["payload"]["kind"] == "sphere" and scene["payload"]["frame"] == "tool"


def _urdf_visual_meshes(urdf: Path) -> list[str]:
    names = []
    for visual in ET.parse(urdf).getroot().iter("visual"):
        mesh = visual.find("geometry/mesh")
        if mesh is not None:
            names.append(mesh.get("filename").rsplit("/", 1)[-1])
    return names


def test_ur5_meshes_are_embedded(ur5_page):
    scene = ur5_page[1]
    assert scene["visual_source"] == "urdf"
    meshes = [v for v in scene["visuals"] if v["kind"] == "mesh"]
    urdf = CASES["ur5"].urdf_path()
    assert sorted(Path(v["file"]).name for v in meshes) == sorted(_urdf_visual_meshes(urdf))
    for v in meshes:
        assert v["format"] == "dae"
        assert v["data"] == Path(v["file"]).read_text()  # the file itself, inline
    assert scene["mesh_problems"] == []


def test_ur5_links_follow_an_independent_model(ur5_page, ur5_result):
    model = reference_model(CASES["ur5"])
    data = model.createData()
    scene = ur5_page[1]
    traj = scene["trajectories"]["after"]
    for k in (0, NODES // 2, NODES - 1):
        pin.forwardKinematics(model, data, reference_configuration(model, ur5_result.q[k]))
        for index, name in enumerate(scene["links"]):
            expected = (
                data.oMi[model.getJointId(name)] if name != "universe" else pin.SE3.Identity()
            )
            np.testing.assert_allclose(
                _matrix(traj["links"][k][index]), expected.homogeneous, atol=2e-6
            )


def test_ur5_payload_is_its_box(ur5_page):
    """The UR5 task's payload is a 10 cm cube 5 cm out along the tool axis."""
    payload = ur5_page[1]["payload"]
    assert payload["kind"] == "box"
    np.testing.assert_allclose(payload["size"], [0.1, 0.1, 0.1], atol=1e-6)
    np.testing.assert_allclose(_matrix(payload["matrix"])[:3, 3], [0, 0, 0.05], atol=1e-9)


def test_a_script_end_in_a_name_cannot_break_the_page(seed_result):
    odd = PayloadResult.from_dict(seed_result.to_dict())
    odd.task = dict(odd.task, name="</script><b>arm")
    text = render_html(build_scene(odd))
    assert text.count("</script>") == 4
    assert scene_of_html(text)["title"].startswith("</script><b>arm")


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


def test_missing_meshes_fall_back_to_shapes(ur5_result, tmp_path):
    """A copy of the UR5 URDF away from example-robot-data: its package:// meshes cannot be
    found, so shapes stand in, with a warning."""
    urdf = tmp_path / "ur5_copy.urdf"
    shutil.copy(CASES["ur5"].urdf_path(), urdf)
    robot = loadcap.load_robot(urdf, "tool0")
    with pytest.warns(MeshesMissing, match="missing or unreadable"):
        scene = build_scene(ur5_result, robot)
    assert scene["visual_source"] == "shapes" and scene["mesh_problems"]
    assert not any(v["kind"] == "mesh" for v in scene["visuals"])
    assert len(scene["trajectories"]["after"]["t"]) == NODES


def test_not_a_result(tmp_path):
    path = tmp_path / "task.json"
    path.write_text(json.dumps({"name": "ur5", "robot": {"name": "ur5"}}))
    with pytest.raises(InputError, match=r"not a loadcap result file \(no 'status'"):
        read_result(path)
    garbage = tmp_path / "garbage.json"
    garbage.write_text("payload: 3 kg")
    with pytest.raises(InputError, match="not JSON"):
        write_html(garbage, tmp_path / "x.html")
    with pytest.raises(InputError, match="does not exist"):
        write_html(tmp_path / "absent.json", tmp_path / "x.html")
    with pytest.raises(InputError, match="expected a loadcap PayloadResult"):
        build_scene({"t": [0, 1]})


def test_nothing_to_draw(seed_result, tmp_path):
    nameless = PayloadResult.from_dict(seed_result.to_dict())
    nameless.task = {k: v for k, v in nameless.task.items() if k != "robot"}
    with pytest.raises(InputError, match="names no robot"):
        build_scene(nameless)
    with pytest.raises(ModelError, match="has 6 joints, the result's trajectory 3"):
        build_scene(seed_result, loadcap.load_robot("ur5", "tool0"))
    with pytest.raises(InputError, match="directory"):
        write_html(seed_result, tmp_path / "no" / "such" / "dir.html")
    assert not list(tmp_path.iterdir())


def test_without_meshcat_a_loadcap_error(seed_result, tmp_path, monkeypatch):
    monkeypatch.setattr(page.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(page.ViewerUnavailable, match=r"pip install loadcap\[view\]") as info:
        write_html(seed_result, tmp_path / "x.html")
    assert isinstance(info.value, LoadcapError)


def test_cli_view(seed_result, tmp_path, capsys):
    source = tmp_path / "seed.json"
    seed_result.to_json(source)
    out = tmp_path / "motion.html"
    assert main(["view", str(source), "--html", str(out)]) == 0
    assert len(scene_of_html(out.read_text())["trajectories"]["after"]["t"]) == NODES
    assert main(["view", str(source), "--html", str(tmp_path / "s.html"), "--shapes"]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"q": [[0.0]]}))
    assert main(["view", str(bad), "--html", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a loadcap result file" in err[0]
    assert main(["view", str(source), "--html", str(tmp_path / "none" / "x.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--html: directory" in err[0]


def test_cli_solve_view(tmp_path, capsys):
    out = tmp_path / "motion.html"
    argv = ["solve", str(ROBOTS / "yang3dof.toml"), "--nodes", str(NODES), "--quiet"]
    assert main([*argv, "--view", str(out)]) == 0
    scene = scene_of_html(out.read_text())
    assert scene["robot"] == "yang3dof" and len(scene["trajectories"]["after"]["t"]) == NODES
    capsys.readouterr()
    # a --view that cannot be written is refused before solving
    assert main([*argv, "--view", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "--view" in captured.err


def test_cli_missing_meshes_warn_on_one_line(ur5_result, tmp_path, capsys):
    urdf = tmp_path / "ur5_copy.urdf"
    shutil.copy(CASES["ur5"].urdf_path(), urdf)
    moved = PayloadResult.from_dict(ur5_result.to_dict())
    moved.task = dict(moved.task, robot={"urdf": str(urdf), "payload_frame": "tool0"})
    source = tmp_path / "moved.json"
    moved.to_json(source)
    assert main(["view", str(source), "--html", str(tmp_path / "m.html")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("loadcap: warning:") and "shapes" in err[0]


def test_import_loadcap_loads_no_viewer():
    code = (
        "import sys, loadcap; import loadcap.cli; loadcap.cli.build_parser(); "
        "print(sorted(m for m in ('loadcap.view', 'meshcat', 'zmq', 'IPython') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_writing_a_page_imports_no_meshcat_python(seed_result, tmp_path):
    """The bundle is read as a file: MeshCat's Python package (ZeroMQ, IPython) stays out."""
    source = tmp_path / "seed.json"
    seed_result.to_json(source)
    code = (
        "import sys; from loadcap.view import write_html; "
        f"write_html({str(source)!r}, {str(tmp_path / 'p.html')!r}); "
        "print(sorted(m for m in ('meshcat', 'zmq', 'IPython') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --------------------------------------------------------------------------------------
# a real browser
# --------------------------------------------------------------------------------------

WINDOW = (1000, 700)
PANE = "640x480"  # the 3-D pane's size, the same in a DOM dump and in a screenshot


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    if os.environ.get("LOADCAP_REQUIRE_BROWSER"):
        pytest.fail("LOADCAP_REQUIRE_BROWSER is set but chromium is not installed")
    pytest.skip("chromium is not installed (apt-get install -y chromium)")


@pytest.fixture(scope="module")
def chromium() -> str:
    return _chromium()


def open_page(
    chromium, page_path: Path, query: str, tmp: Path, screenshot: Path | None = None, budget=4000
):
    """Load the page headless, let it run ``budget`` ms of virtual time; its ``<body>``
    attributes, its title, its error box and Chromium's console log."""
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    argv = [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",  # WebGL in software (SwiftShader)
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--virtual-time-budget={budget}",
        "--enable-logging=stderr",
        "--v=0",
        "--dump-dom",
    ]
    if screenshot is not None:
        argv.append(f"--screenshot={screenshot}")
    argv.append(page_path.resolve().as_uri() + "?" + query)
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    body = re.search(r"<body([^>]*)>", proc.stdout)
    assert body, proc.stdout[:2000]
    attrs = dict(re.findall(r'data-([\w-]+)="([^"]*)"', body.group(1)))
    title = re.search(r"<title>([^<]*)</title>", proc.stdout).group(1)
    errors = re.search(r'<pre id="loadcap-errors"[^>]*>([^<]*)</pre>', proc.stdout).group(1)
    return attrs, title, errors, proc.stderr


def assert_no_script_error(attrs, title, errors, log):
    assert attrs.get("errors") == "0", errors
    assert errors == "" and not title.startswith("loadcap: ERROR")
    uncaught = [line for line in log.splitlines() if "CONSOLE" in line and "Uncaught" in line]
    assert not uncaught, uncaught


def test_browser_plays_the_motion(chromium, seed_page, tmp_path):
    attrs, title, errors, log = open_page(
        chromium, seed_page[0], f"play=1&speed=0.5&loop=0&pane={PANE}", tmp_path, budget=8000
    )
    assert_no_script_error(attrs, title, errors, log)
    assert attrs["state"] == "ready" and attrs["trajectory"] == "after"
    # it played: it left node 0 by itself, showing nodes one after the other and drawing
    # them; it is either still playing or it stopped at the end (loop=0). How far it got
    # depends on how often headless Chromium gives the page an animation frame (3 to 14
    # nodes seen in the same budget), so that is not asserted.
    frame = int(attrs["frame"])
    assert int(attrs["frames-shown"]) >= 2 and frame > 0
    assert attrs["playing"] == "1" or (attrs["playing"] == "0" and frame == NODES - 1)
    trajectory, drawn = attrs["rendered"].split(":")
    assert trajectory == "after" and 0 < int(drawn) <= frame


def _window(image: np.ndarray, xy: tuple[float, float], half: int = 10) -> np.ndarray:
    x, y = round(xy[0]), round(xy[1])
    return image[y - half : y + half + 1, x - half : x + half + 1].astype(float)


def test_browser_screenshots_change_where_the_robot_moved(chromium, seed_page, tmp_path):
    from PIL import Image

    scene = seed_page[1]
    end = scene["trajectories"]["after"]["t"][-1]
    shots, where = [], []
    for t in (0.0, end):
        png = tmp_path / f"t{t:.3f}.png"
        attrs, title, errors, log = open_page(
            chromium, seed_page[0], f"t={t}&pane={PANE}", tmp_path, screenshot=png
        )
        assert_no_script_error(attrs, title, errors, log)
        assert float(attrs["time"]) == pytest.approx(t, abs=1e-6)
        shots.append(np.asarray(Image.open(png).convert("RGB")))
        where.append(tuple(float(c) for c in attrs["payload-screen"].split(",")))
    assert shots[0].shape == shots[1].shape == (WINDOW[1], WINDOW[0], 3)
    # the payload moved on the screen, and the pixels changed where it was and where it went
    assert np.hypot(where[1][0] - where[0][0], where[1][1] - where[0][1]) > 20
    for xy in where:
        change = np.abs(_window(shots[0], xy) - _window(shots[1], xy)).mean()
        assert change > 8, (xy, change)
    # far from the arm (the pane's lower corners) nothing changed
    pane_left, (w, h) = 350, map(int, PANE.split("x"))
    for corner in ((pane_left + 20, h - 20), (pane_left + w - 20, h - 20)):
        assert np.abs(_window(shots[0], corner) - _window(shots[1], corner)).max() == 0
    # and the picture is a rendered scene, not a blank canvas
    pane = shots[0][:h, pane_left : pane_left + w]
    assert pane.reshape(-1, 3).std(axis=0).max() > 10


def test_browser_shows_the_ur5_meshes(chromium, ur5_page, tmp_path):
    attrs, title, errors, log = open_page(
        chromium, ur5_page[0], f"traj=before&t=0.35&pane={PANE}", tmp_path
    )
    assert_no_script_error(attrs, title, errors, log)
    assert attrs["state"] == "ready" and attrs["trajectory"] == "before"
    t = np.asarray(ur5_page[1]["trajectories"]["before"]["t"])
    assert attrs["frame"] == str(int(np.argmin(np.abs(t - 0.35))))


def test_browser_test_sees_script_errors(chromium, seed_result, tmp_path):
    """The check above could fail: a page whose scene lacks the joints reports the error."""
    scene = build_scene(seed_result)
    del scene["joints"]
    broken = tmp_path / "broken.html"
    broken.write_text(render_html(scene))
    attrs, title, errors, _ = open_page(chromium, broken, f"pane={PANE}", tmp_path)
    assert int(attrs["errors"]) >= 1 and title.startswith("loadcap: ERROR")
    assert "loadcap page" in errors and attrs["state"] != "ready"
