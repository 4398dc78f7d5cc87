"""A disk cache of the Rodrigues-Lagrange cross-check model's parameters.

Why. The cross-check model is read from the URDF with yourdfpy, whose import (trimesh,
networkx, scipy.spatial) takes ~1.8 s on this project's 2-core machines: more than a held-ends
solve of a 7-DOF arm, so a short ``loadcap solve`` waits for it (0.6-0.8 s in the command
line's child process, ~2 s through the Python API, measured on robots/ur5.toml).  The model
itself is a handful of arrays (joint axes, fixed transforms, body inertias), so once built
for a URDF file and payload shape they are kept, and the next process builds the same model
from them with numpy alone.

What. One ``.npz`` file per model, named by a SHA-256 of the URDF file's bytes, the other
arguments of :meth:`RodriguesLagrangeModel.from_urdf`, loadcap's version and the model
module's source: a changed URDF, payload shape, locked joint or model code is a new entry,
never a stale one.  Only models that were built are kept (a URDF the model refuses is read
again, and refused again, every time).  Files are written atomically; a cache that cannot
be read or written is skipped silently (the model is then built from the URDF as before).

Where. ``$LOADCAP_CACHE_DIR`` when set (``off``, ``0`` or empty: no cache), else
``$XDG_CACHE_HOME/loadcap/hand-models``, else ``~/.cache/loadcap/hand-models``.  The test
suite turns it off, and tests it in a temporary folder.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .rodrigues_lagrange import RodriguesLagrangeModel

#: environment variable naming the cache folder (``off``, ``0`` or empty: no cache)
CACHE_ENV = "LOADCAP_CACHE_DIR"
#: layout of an entry; a new layout is a new key
FORMAT = 1
_ARRAYS = (
    "axes",
    "origins",
    "mass",
    "first_moment",
    "inertia_origin",
    "payload_com",
    "payload_unit_inertia",
    "gravity",
)


def cache_dir() -> Path | None:
    """The cache folder, or None when the cache is off."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen is not None:
        return None if chosen.strip().lower() in ("", "off", "0", "no") else Path(chosen)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "loadcap" / "hand-models"


def key(arguments: dict) -> str | None:
    """The entry's name for ``from_urdf``'s ``arguments``, None when the URDF cannot be read
    (the build then reports it)."""
    from .. import _version

    try:
        urdf = Path(os.fspath(arguments["path"])).read_bytes()
    except (OSError, KeyError, TypeError):
        return None
    source = Path(__file__).with_name("rodrigues_lagrange.py").read_bytes()
    inertia = arguments.get("payload_unit_inertia")
    try:
        described = _described(arguments, inertia)
    except (TypeError, ValueError, AttributeError):  # malformed: the build reports it
        return None
    described.update(
        format=FORMAT,
        version=_version.__version__,
        model_source=hashlib.sha256(source).hexdigest(),
        urdf=hashlib.sha256(urdf).hexdigest(),
    )
    text = json.dumps(described, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _described(arguments: dict, inertia) -> dict:
    return {
        "payload_frame": arguments.get("payload_frame"),
        "payload_com": _floats(arguments.get("payload_com", (0.0, 0.0, 0.0))),
        "payload_unit_inertia": None if inertia is None else _floats(inertia),
        "locked_joints": sorted(
            (str(k), float(v)) for k, v in (arguments.get("locked_joints") or {}).items()
        ),
        "gravity": _floats(arguments.get("gravity", (0.0, 0.0, -9.81))),
    }


def _floats(values) -> list:
    # repr-exact floats: 0.1 and 0.1 + 1e-17 are different payload shapes
    return [float(x).hex() for x in np.asarray(values, dtype=float).reshape(-1)]


def _entry(arguments: dict) -> Path | None:
    folder = cache_dir()
    name = None if folder is None else key(arguments)
    return None if name is None else folder / f"{name}.npz"


def has(arguments: dict) -> bool:
    """Whether the cache holds the model of ``arguments``."""
    entry = _entry(arguments)
    return entry is not None and entry.is_file()


def load(arguments: dict) -> RodriguesLagrangeModel | None:
    """The cached model of ``arguments``, None when there is none (or it cannot be read)."""
    entry = _entry(arguments)
    if entry is None or not entry.is_file():
        return None
    from .rodrigues_lagrange import RodriguesLagrangeModel

    try:
        with np.load(entry, allow_pickle=False) as data:
            names = json.loads(str(data["names"]))
            parameters = {name: np.array(data[name]) for name in _ARRAYS}
        return RodriguesLagrangeModel.from_parameters(
            joint_names=names["joint_names"],
            joint_types=names["joint_types"],
            payload_body=int(names["payload_body"]),
            **parameters,
        )
    except Exception:  # a damaged or foreign file: build the model again
        return None


def store(arguments: dict, model: RodriguesLagrangeModel) -> None:
    """Keep ``model``'s parameters for ``arguments`` (silently nothing when the cache is
    off or cannot be written)."""
    entry = _entry(arguments)
    if entry is None:
        return
    parameters = model.parameters()
    names = {k: parameters.pop(k) for k in ("joint_names", "joint_types", "payload_body")}
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=entry.parent, suffix=".npz.part")
        try:
            with os.fdopen(handle, "wb") as stream:
                np.savez(stream, names=json.dumps(names), **parameters)
            os.replace(temporary, entry)
        except BaseException:
            os.unlink(temporary)
            raise
    except OSError:
        return
