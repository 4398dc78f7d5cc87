"""See the motion: one self-contained HTML page that animates a result in 3-D.

>>> from loadcap.view import write_html
>>> write_html(result, "motion.html")                      # doctest: +SKIP

The page opens offline in any browser (nothing is fetched): the robot's meshes from its
URDF (simple shapes where it has none), the payload as a body at its frame, the path of
the payload frame before and after optimisation, play/pause, a time slider and a speed
choice, the trajectory shown (after or before optimisation), and each joint's limit use at
the current node as a bar.  The files:

``visuals.py``  the robot's bodies (URDF meshes and shapes, Pinocchio kinematics)
``scene.py``    :func:`build_scene`: result -> plain data (poses at every node, limit use)
``page.py``     the HTML: MeshCat's three.js viewer bundle, the scene JSON, ``page.js``

The viewer is the static bundle of the ``meshcat`` package (``pip install loadcap[view]``);
neither it nor Pinocchio is imported by ``import loadcap``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..errors import InputError
from .page import ViewerUnavailable, render_html, scene_of_html
from .scene import build_scene

__all__ = [
    "ViewerUnavailable",
    "build_scene",
    "read_result",
    "render_html",
    "scene_of_html",
    "write_html",
]


#: keys every result file has (:meth:`loadcap.result.PayloadResult.to_dict`)
RESULT_KEYS = ("status", "payload_kg", "t", "q", "v", "a", "tau", "tau_check")


def read_result(path: str | os.PathLike):
    """The :class:`~loadcap.result.PayloadResult` in JSON file ``path``.

    Raises
    ------
    InputError
        The file is missing, not JSON, or not a loadcap result (the message names the keys
        it lacks).
    """
    from ..result import PayloadResult

    source = Path(path)
    if not source.is_file():
        raise InputError(f"result file {str(source)!r} does not exist")
    try:
        data = json.loads(source.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{source}: not a loadcap result file (not JSON: {exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{source}: not a loadcap result file (the JSON is not an object)")
    missing = [k for k in RESULT_KEYS if k not in data]
    if missing:
        raise InputError(
            f"{source}: not a loadcap result file (no {', '.join(repr(k) for k in missing)}); "
            "a result file is what `loadcap solve --out FILE` writes"
        )
    try:
        return PayloadResult.from_dict(data)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


def write_html(result, path: str | os.PathLike, robot=None, *, meshes: bool = True) -> Path:
    """Write the motion page of ``result`` to ``path``.

    Parameters
    ----------
    result : PayloadResult or str or path
        A result, or the path of its JSON file.
    path : str or path
        The HTML file to write (its folder must exist).
    robot : Robot, optional
        Default: the robot the result's task names, loaded again.
    meshes : bool
        Draw the URDF's meshes (default); False: simple shapes only (a smaller page).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InputError
        Not a loadcap result, a result without a usable trajectory, or a bad ``path``.
    ModelError
        The robot cannot be loaded or drawn.
    ViewerUnavailable
        The ``meshcat`` package is not installed.

    Warns
    -----
    loadcap.view.visuals.MeshesMissing
        The URDF's meshes are missing: shapes are drawn instead.
    """
    if isinstance(result, (str, os.PathLike)):
        result = read_result(result)
    out = Path(path)
    if out.is_dir():
        raise InputError(f"HTML output {str(out)!r} is a directory; give a file name (motion.html)")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"HTML output: directory {str(parent)!r} does not exist")
    text = render_html(build_scene(result, robot, meshes=meshes))
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out
