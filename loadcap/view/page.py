"""The page: one HTML file holding the viewer, the scene and the controls.

The 3-D scene is drawn by MeshCat's viewer (three.js with its DAE, STL and OBJ loaders,
orbit controls), the static bundle that the ``meshcat`` package ships
(``meshcat/viewer/dist/main.min.js``); it is inlined, as are the scene's JSON
(:mod:`loadcap.view.scene`, meshes included) and loadcap's own script (``page.js``: the
scene built from the JSON, playback, the slider, the limit-use bars) and style
(``page.css``).  Nothing is fetched when the page opens.

The first script of the page records every script error (uncaught exceptions, rejected
promises, ``console.error``) in ``#loadcap-errors``, in ``<body data-errors>`` and in the
title, so that a headless browser's dump of the page shows them.
"""

from __future__ import annotations

import html
import importlib.util
import json
from pathlib import Path

from ..errors import LoadcapError

_HERE = Path(__file__).resolve().parent

#: the MeshCat bundle, inside the installed ``meshcat`` package
MESHCAT_BUNDLE = ("viewer", "dist", "main.min.js")

#: scripts are inlined in <script> elements: their text must not close one
_SCRIPT_END = "</script"


class ViewerUnavailable(LoadcapError, ImportError):
    """The ``meshcat`` package (the viewer's three.js bundle) is not installed."""


def meshcat_bundle() -> Path:
    """Path of MeshCat's static viewer bundle, found without importing ``meshcat`` (whose
    package imports ZeroMQ and IPython, which the page does not need).

    Raises
    ------
    ViewerUnavailable
        The ``meshcat`` package is not installed, or has no bundle.
    """
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise ViewerUnavailable(
            "the 3-D view needs the meshcat package (its three.js viewer); install it with: "
            "pip install loadcap[view]"
        )
    for folder in spec.submodule_search_locations:
        bundle = Path(folder).joinpath(*MESHCAT_BUNDLE)
        if bundle.is_file():
            return bundle
    raise ViewerUnavailable(
        f"the meshcat package has no viewer bundle ({'/'.join(MESHCAT_BUNDLE)}); reinstall it "
        "with: pip install --force-reinstall meshcat"
    )


_ERROR_HOOK = """
(function () {
  "use strict";
  const errors = [];
  window.loadcapErrors = errors;
  window.loadcapReport = function (message) {
    errors.push(String(message));
    const el = document.getElementById("loadcap-errors");
    el.textContent = errors.join("\\n");
    el.hidden = false;
    document.body.dataset.errors = String(errors.length);
    document.title = "loadcap: ERROR: " + errors[0];
  };
  window.addEventListener("error", function (e) {
    const where = e.filename ? " (" + e.filename + ":" + e.lineno + ")" : "";
    window.loadcapReport("script error: " + e.message + where);
  });
  window.addEventListener("unhandledrejection", function (e) {
    window.loadcapReport("unhandled rejection: " + e.reason);
  });
  const consoleError = console.error;
  console.error = function () {
    window.loadcapReport("console.error: " + Array.from(arguments).map(String).join(" "));
    return consoleError.apply(console, arguments);
  };
  document.body.dataset.errors = "0";
})();
"""

_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>loadcap: {title}</title>
<meta name="generator" content="loadcap {version}">
<style>
{css}
</style>
</head>
<body data-state="loading">
<div id="loadcap-pane"></div>
<div id="loadcap-panel">
  <div id="loadcap-title"></div>
  <div id="loadcap-status"></div>
  <div class="loadcap-row">
    <select id="loadcap-trajectory" aria-label="trajectory"></select>
    <span id="loadcap-payload"></span>
  </div>
  <div class="loadcap-row">
    <button id="loadcap-play" type="button">Play</button>
    <input id="loadcap-slider" type="range" min="0" max="1" step="1" value="0"
      aria-label="time">
  </div>
  <div class="loadcap-row">
    <span id="loadcap-time"></span>
    <label>speed <select id="loadcap-speed">
      <option value="0.1">0.1x</option>
      <option value="0.25" selected>0.25x</option>
      <option value="0.5">0.5x</option>
      <option value="1">1x</option>
    </select></label>
  </div>
  <div class="loadcap-row"><b>limit use at this time</b> (1 = on the limit)</div>
  <div id="loadcap-bars"></div>
  <div id="loadcap-legend">blue tube: path of the payload frame after optimisation; grey:
    before; black and red balls: start and goal; gold: the payload</div>
  <pre id="loadcap-errors" hidden></pre>
</div>
<script>{error_hook}</script>
<script type="application/json" id="loadcap-scene">{scene}</script>
<script>{meshcat}</script>
<script>{page}</script>
</body>
</html>
"""


def _inline(text: str, what: str) -> str:
    if _SCRIPT_END in text.lower():
        raise LoadcapError(f"{what} contains '</script' and cannot be inlined in the page")
    return text


def scene_json(scene: dict) -> str:
    """The scene as JSON safe inside a ``<script>`` element (``</`` written ``<\\/``)."""
    return json.dumps(scene, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def render_html(scene: dict) -> str:
    """The whole page of ``scene`` (:func:`loadcap.view.scene.build_scene`), as text."""
    from .._version import __version__

    bundle = meshcat_bundle()
    return _TEMPLATE.format(
        title=html.escape(scene.get("title", "")),
        version=html.escape(__version__),
        css=(_HERE / "page.css").read_text(),
        error_hook=_ERROR_HOOK,
        scene=scene_json(scene),
        meshcat=_inline(bundle.read_text(encoding="utf-8"), str(bundle)),
        page=_inline((_HERE / "page.js").read_text(), "page.js"),
    )


def scene_of_html(text: str) -> dict:
    """The scene embedded in a page :func:`render_html` wrote (for tests and tools)."""
    start_tag = '<script type="application/json" id="loadcap-scene">'
    start = text.find(start_tag)
    if start < 0:
        raise LoadcapError("not a loadcap motion page: it embeds no loadcap scene")
    start += len(start_tag)
    end = text.find("</script>", start)
    return json.loads(text[start:end])
