"""What the robot looks like: its URDF's visual meshes and shapes, or simple shapes per link.

:func:`robot_visuals` turns a :class:`~loadcap.robot.Robot` into :class:`Visuals`: the
bodies to draw, each fixed to one joint of the *full* URDF model (locked joints included,
held at their locked values), and a function that gives every such joint's world placement
for joint coordinates of the robot.  The URDF's ``<visual>`` elements are read by
Pinocchio (``buildGeomFromUrdf``), which resolves ``package://`` names in the folders above
the URDF (where example-robot-data keeps its meshes); mesh files are embedded as they are
(``.dae``, ``.stl``, ``.obj``: the formats MeshCat's three.js loaders read).  Where the
URDF has no visual for a moving body (the seed arm has none at all), a cylinder from the
joint to the next one (or to the farthest frame of the body) and a sphere at the joint
stand for it.  Missing or unreadable meshes are replaced by those shapes, with a warning.
"""

from __future__ import annotations

import base64
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ModelError

#: mesh formats the viewer's loaders read, by file suffix
MESH_FORMATS = {".dae": "dae", ".stl": "stl", ".obj": "obj"}

_LINK_GREY = (0.72, 0.74, 0.78, 1.0)
_JOINT_ORANGE = (0.95, 0.55, 0.15, 1.0)


class MeshesMissing(UserWarning):
    """A URDF's meshes could not be found or read; simple shapes stand in for them."""


@dataclass
class Visual:
    """One body drawn on a link.

    Attributes
    ----------
    link : int
        Index into :attr:`Visuals.links` of the joint it is fixed to.
    kind : {"mesh", "box", "cylinder", "sphere"}
    placement : (4, 4) array
        Pose in the joint's frame (m).
    colour : (4,) array
        RGBA in 0..1 (for a mesh whose file carries its own materials, those win).
    size : (3,) array, m
        Box edges; cylinder (radius, length, 0) along its z axis; sphere (radius, 0, 0).
    mesh_format : str
        ``dae``, ``stl`` or ``obj`` for a mesh.
    mesh_data : str
        The mesh file: its text (dae, obj) or base64 of its bytes (stl).
    mesh_file : str
        Where the mesh was read from.
    scale : (3,) array
        Mesh scale of the URDF.
    """

    link: int
    kind: str
    placement: np.ndarray
    colour: np.ndarray
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mesh_format: str = ""
    mesh_data: str = ""
    mesh_file: str = ""
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))


@dataclass
class Visuals:
    """The robot's bodies, and how to place them.

    Attributes
    ----------
    links : list of str
        Names of the full model's joints that carry a visual (``universe`` is the base).
    visuals : list of Visual
    source : {"urdf", "shapes", "urdf and shapes"}
        Where the bodies came from.
    problems : list of str
        Meshes that were missing or unreadable (each replaced by shapes).
    """

    links: list[str]
    visuals: list[Visual]
    source: str
    problems: list[str]
    _model: pin.Model
    _joint_ids: list[int]
    _robot: object

    def placements(self, theta: np.ndarray) -> np.ndarray:
        """World placement of each link at joint coordinates ``theta`` ``(n,)``:
        ``(L, 4, 4)``, m."""
        data = self._model.createData()
        pin.forwardKinematics(self._model, data, self._configuration(theta))
        return np.array([data.oMi[j].homogeneous for j in self._joint_ids])

    def _configuration(self, theta: np.ndarray) -> np.ndarray:
        robot = self._robot
        theta = np.asarray(theta, dtype=float)
        q = pin.neutral(self._model)
        for j in range(1, self._model.njoints):
            name = self._model.names[j]
            if name in robot.joint_names:
                x = float(theta[robot.joint_names.index(name)])
            else:
                x = float(robot.locked_joints.get(name, 0.0))
            joint = self._model.joints[j]
            if joint.nq == 2:
                q[joint.idx_q : joint.idx_q + 2] = (math.cos(x), math.sin(x))
            elif joint.nq == 1:
                q[joint.idx_q] = x
        return q


def _homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def _segment(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Placement of a z-axis cylinder from ``a`` to ``b`` (its centre, z along b - a)."""
    d = b - a
    length = float(np.linalg.norm(d))
    z = d / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return _homogeneous(np.column_stack([x, y, z]), 0.5 * (a + b)), length


def _package_dirs(urdf_path: Path) -> list[str]:
    """Folders in which ``package://NAME/...`` is looked up: those above the URDF."""
    return [str(p) for p in urdf_path.resolve().parents]


def _mesh_visual(obj, link: int) -> Visual:
    """A :class:`Visual` of Pinocchio geometry object ``obj`` (a mesh file); raises
    OSError or ValueError when the file is unusable."""
    path = Path(obj.meshPath)
    fmt = MESH_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise ValueError(f"{path.name}: format {path.suffix!r} is not one of dae, stl, obj")
    raw = path.read_bytes()
    data = base64.b64encode(raw).decode("ascii") if fmt == "stl" else raw.decode("utf-8")
    return Visual(
        link=link,
        kind="mesh",
        placement=obj.placement.homogeneous,
        colour=np.asarray(obj.meshColor, dtype=float),
        mesh_format=fmt,
        mesh_data=data,
        mesh_file=str(path),
        scale=np.asarray(obj.meshScale, dtype=float),
    )


def _primitive_visual(obj, link: int) -> Visual | None:
    """A box, cylinder or sphere of the URDF; None for another kind of geometry."""
    geometry = obj.geometry
    kind = type(geometry).__name__
    colour = np.asarray(obj.meshColor, dtype=float)
    placement = obj.placement.homogeneous
    if kind == "Box":
        size = 2.0 * np.asarray(geometry.halfSide, dtype=float)
        return Visual(link, "box", placement, colour, size)
    if kind in ("Cylinder", "Capsule"):
        size = np.array([geometry.radius, 2.0 * geometry.halfLength, 0.0])
        return Visual(link, "cylinder", placement, colour, size)
    if kind == "Sphere":
        return Visual(link, "sphere", placement, colour, np.array([geometry.radius, 0.0, 0.0]))
    return None


def _urdf_visuals(model: pin.Model, urdf_path: Path) -> tuple[list, list[str]]:
    """``[(joint id, Visual)]`` of the URDF's ``<visual>`` elements, and the problems."""
    try:
        geom = pin.buildGeomFromUrdf(
            model, str(urdf_path), pin.GeometryType.VISUAL, package_dirs=_package_dirs(urdf_path)
        )
    except (ValueError, RuntimeError) as exc:  # a mesh file not found (C++ text)
        return [], [" ".join(str(exc).split())]
    found, problems = [], []
    for obj in geom.geometryObjects:
        joint = int(obj.parentJoint)
        try:
            # a URDF box, cylinder or sphere has a meshPath too ("BOX", ...)
            visual = _primitive_visual(obj, -1)
            if visual is None and obj.meshPath:
                visual = _mesh_visual(obj, -1)
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            problems.append(f"{obj.name}: {exc}")
            continue
        if visual is not None:
            found.append((joint, visual))
    return found, problems


def _shape_visuals(model: pin.Model, joint: int, scale: float) -> list[Visual]:
    """A sphere at joint ``joint`` and cylinders to its child joints (or, at a tip, to the
    farthest frame fixed to it), all in the joint's frame."""
    ends = [
        np.asarray(model.jointPlacements[c].translation)
        for c in range(1, model.njoints)
        if model.parents[c] == joint
    ]
    if not ends:
        frames = [
            np.asarray(f.placement.translation)
            for f in model.frames
            if int(f.parentJoint) == joint and f.type != pin.FrameType.JOINT
        ]
        if frames:
            ends = [max(frames, key=lambda p: float(np.linalg.norm(p)))]
    radius = 0.022 * scale
    out = []
    if joint > 0:
        out.append(
            Visual(-1, "sphere", np.eye(4), np.array(_JOINT_ORANGE), np.array([1.7 * radius, 0, 0]))
        )
    else:
        base = np.array([3.0 * radius, 3.0 * radius, 0.6 * radius])
        out.append(Visual(-1, "box", np.eye(4), np.array(_LINK_GREY), base))
    for end in ends:
        if np.linalg.norm(end) < 1e-6:
            continue
        placement, length = _segment(np.zeros(3), end)
        out.append(
            Visual(-1, "cylinder", placement, np.array(_LINK_GREY), np.array([radius, length, 0]))
        )
    return out


def _reach(model: pin.Model) -> float:
    """Sum of the joint offsets (m): the size of the arm, for the shapes' thickness."""
    total = sum(float(np.linalg.norm(p.translation)) for p in model.jointPlacements)
    tips = [float(np.linalg.norm(f.placement.translation)) for f in model.frames]
    return max(total + max(tips, default=0.0), 0.1)


def robot_visuals(robot, meshes: bool = True) -> Visuals:
    """The bodies to draw for ``robot`` (:class:`~loadcap.robot.Robot`).

    Parameters
    ----------
    robot : Robot
    meshes : bool
        Read the URDF's visuals (default); False draws shapes only.

    Returns
    -------
    Visuals
        ``source`` says whether the URDF's visuals, shapes, or both are drawn.

    Raises
    ------
    ModelError
        The URDF does not give a Pinocchio model (nothing can be drawn).

    Warns
    -----
    MeshesMissing
        When meshes the URDF names are missing or unreadable (shapes stand in).
    """
    try:
        model = pin.buildModelFromUrdf(str(robot.urdf_path))
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with C++ text
        raise ModelError(f"{robot.urdf_path}: cannot build the model to draw ({exc})") from None
    found, problems = _urdf_visuals(model, Path(robot.urdf_path)) if meshes else ([], [])
    if problems:
        warnings.warn(
            f"robot {robot.name!r}: {len(problems)} visual mesh(es) missing or unreadable "
            f"({problems[0]}); simple shapes stand in for the links without a visual",
            MeshesMissing,
            stacklevel=3,
        )
    by_joint: dict[int, list[Visual]] = {}
    for joint, visual in found:
        by_joint.setdefault(joint, []).append(visual)
    # a body without a visual of its own gets shapes; so does the base when nothing is drawn
    scale = _reach(model)
    shaped = False
    for joint in range(model.njoints):
        if joint not in by_joint and (joint > 0 or not found):
            shapes = _shape_visuals(model, joint, scale)
            if shapes:
                by_joint[joint] = shapes
                shaped = True
    joint_ids = sorted(by_joint)
    visuals = []
    for index, joint in enumerate(joint_ids):
        for visual in by_joint[joint]:
            visual.link = index
            visuals.append(visual)
    source = "urdf and shapes" if found and shaped else ("urdf" if found else "shapes")
    return Visuals(
        links=[model.names[j] for j in joint_ids],
        visuals=visuals,
        source=source,
        problems=problems,
        _model=model,
        _joint_ids=joint_ids,
        _robot=robot,
    )
