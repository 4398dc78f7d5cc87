"""Robot loading: a URDF or an example-robot-data name -> a Pinocchio serial-arm model.

:func:`load_robot` is the single entry point.  It checks the description before Pinocchio
sees it (so that a bad file gets a message naming the file, link or joint), builds the
Pinocchio model, locks the joints that take no part in the motion (``locked_joints``, e.g.
the Panda's fingers), checks that what moves is one serial chain carrying the payload frame,
and reads the joint limits.

Joint coordinates
-----------------
loadcap uses one coordinate per degree of freedom everywhere (``theta``: radians for
revolute and continuous joints, metres for prismatic ones).  Pinocchio stores a continuous
joint as ``(cos, sin)``; :meth:`Robot.configuration` and :meth:`Robot.coordinates` convert.
The tangent space is the same for both, so Pinocchio's derivatives are derivatives with
respect to ``theta``.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import FrameNotFound, InputError, LimitError, ModelError

#: A limit at or beyond this magnitude is treated as "not given" (URDF writers use 1e308,
#: 1e30, 1e10 or inf for "no limit").
ABSURD_LIMIT = 1e9

JOINT_KINDS = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Joint limits, one entry per degree of freedom.

    Attributes
    ----------
    lower, upper : (n,) arrays
        Position range (rad or m); ``-inf``/``inf`` for continuous joints.
    velocity : (n,) array
        Largest speed (rad/s or m/s).
    effort : (n,) array
        Largest torque or force (N m or N).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    _FIELDS = ("lower", "upper", "velocity", "effort")

    def __post_init__(self) -> None:
        n = None
        for name in self._FIELDS:
            try:
                arr = np.array(getattr(self, name), dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise InputError(
                    f"joint {name} limits: {getattr(self, name)!r} is not numbers"
                ) from None
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise InputError(
                    f"joint {name} limits: expected {n} values (one per degree of freedom), "
                    f"got {arr.size}"
                )
            object.__setattr__(self, name, arr)

    # numpy arrays make the generated __eq__ ambiguous; compare values instead
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, JointLimits):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in self._FIELDS)

    __hash__ = None  # type: ignore[assignment]  # mutable arrays inside

    def to_dict(self) -> dict:
        """``{"lower": [...], "upper": [...], "velocity": [...], "effort": [...]}``."""
        return {k: [float(x) for x in getattr(self, k)] for k in self._FIELDS}


@dataclass
class Robot:
    """A serial arm ready for dynamics.

    Attributes
    ----------
    name : str
        The robot's name (URDF ``<robot name>`` or the example-robot-data name).
    urdf_path : Path
        The URDF file it was built from.
    model : pinocchio.Model
        The reduced model (locked joints removed), *without* any payload.
    joint_names : list of str
        The moving joints, root to tip; one degree of freedom each.
    joint_kinds : list of str
        ``"revolute"``, ``"continuous"`` or ``"prismatic"`` for each moving joint.
    payload_frame : str
        Name of the Pinocchio frame that carries the payload.
    limits : JointLimits
        Limits read from the URDF, replaced by the ones given to :func:`load_robot`.
    limit_problems : list of str
        Limits that are missing or absurd (0, inf, 1e308); the actuator models refuse to
        use them and say which.
    locked_joints : dict
        Joint name -> value (rad or m) of the joints removed from the motion.
    source : str
        What :func:`load_robot` was given (a path or a name), to rebuild the robot elsewhere.
    note : str
        How the URDF was chosen when it is not the obvious one (an example-robot-data
        loader that names another robot's file, :func:`example_robot`); "" otherwise.
    """

    name: str
    urdf_path: Path
    model: pin.Model
    joint_names: list[str]
    joint_kinds: list[str]
    payload_frame: str
    limits: JointLimits
    limit_problems: list[str] = field(default_factory=list)
    locked_joints: dict[str, float] = field(default_factory=dict)
    source: str = ""
    note: str = ""
    #: the position ranges were given to :func:`load_robot` (not the URDF's)
    ranges_given: bool = False

    def __post_init__(self) -> None:
        self.data = self.model.createData()
        self.payload_frame_id = find_frame(self.model, self.payload_frame, "payload frame")
        frame = self.model.frames[self.payload_frame_id]
        self.payload_joint_id = int(frame.parentJoint)
        if self.payload_joint_id == 0:
            first = self.model.names[1] if self.model.njoints > 1 else "the first joint"
            raise InputError(
                f"payload frame {self.payload_frame!r} is fixed to the base, not on the moved "
                f"chain; pick a frame after joint {first!r}"
            )
        #: placement of the payload frame in its parent joint's frame
        self.payload_placement = frame.placement.copy()
        joints = [self.model.joints[j] for j in range(1, self.model.njoints)]
        #: ``(q, v)`` indices of the one-coordinate joints and of the continuous ones (cos at
        #: ``q``, sin at ``q + 1``): :meth:`configuration` runs ~10^5 times a solve
        self._plain_q, self._plain_v, self._cont_q, self._cont_v = (
            np.array(
                [int(jm.idx_q if k == 0 else jm.idx_v) for jm in joints if jm.nq == nq],
                dtype=np.intp,
            )
            for nq in (1, 2)
            for k in (0, 1)
        )
        self._continuous = self._cont_q.size > 0

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return int(self.model.nv)

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio configuration ``(nq,)`` of joint coordinates ``theta`` ``(n,)``."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.model.nv,):
            raise InputError(
                f"joint coordinates: expected {self.model.nv} values (one per degree of freedom "
                f"of {self.name!r}), got shape {theta.shape}"
            )
        return self.configurations(theta[None])[0]

    def configurations(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio configurations ``(K, nq)`` of joint coordinates ``theta`` ``(K, n)``:
        each continuous joint's angle becomes ``(cos, sin)``, the other coordinates are
        copied (:meth:`configuration` is the one-state case)."""
        theta = np.asarray(theta, dtype=float)
        if theta.ndim != 2 or theta.shape[1] != self.model.nv:
            raise InputError(
                f"joint coordinates: expected shape (K, {self.model.nv}) (one row per state, "
                f"one column per degree of freedom of {self.name!r}), got shape {theta.shape}"
            )
        if not self._continuous:
            return theta.copy()
        q = np.empty((theta.shape[0], self.model.nq))
        q[:, self._plain_q] = theta[:, self._plain_v]
        q[:, self._cont_q] = np.cos(theta[:, self._cont_v])
        q[:, self._cont_q + 1] = np.sin(theta[:, self._cont_v])
        return q

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Joint coordinates ``(n,)`` of a Pinocchio configuration ``q`` ``(nq,)``.

        Continuous joints' angles come back in ``(-pi, pi]``.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise InputError(
                f"Pinocchio configuration: expected {self.model.nq} values for {self.name!r}, "
                f"got shape {q.shape}"
            )
        if not self._continuous:
            return q.copy()
        theta = np.empty(self.nv)
        theta[self._plain_v] = q[self._plain_q]
        # math.atan2, not numpy's (whose vector loop differs by an ulp now and then)
        theta[self._cont_v] = [math.atan2(q[i + 1], q[i]) for i in self._cont_q]
        return theta

    def frame_position(self, theta: np.ndarray, frame: str | None = None) -> np.ndarray:
        """World position ``(3,)`` in m of ``frame`` (default: the payload frame)."""
        fid = self.payload_frame_id if frame is None else self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self.configuration(theta))
        return self.data.oMf[fid].translation.copy()

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name`` (:func:`find_frame`); :class:`FrameNotFound`
        lists the frames."""
        return find_frame(self.model, name)

    def check_within_range(self, theta: np.ndarray, what: str, tolerance: float = 1e-9) -> None:
        """Raise :class:`InputError` when ``theta`` leaves the joint ranges."""
        theta = np.asarray(theta, dtype=float)
        for i, name in enumerate(self.joint_names):
            lo, hi = self.limits.lower[i], self.limits.upper[i]
            if not (lo - tolerance <= theta[i] <= hi + tolerance):
                if self.joint_kinds[i] == "prismatic":
                    where, span = f"{theta[i]:.6g} m", f"[{lo:.6g}, {hi:.6g}] m"
                else:  # radians, and the degrees most inputs were given in
                    where = f"{theta[i]:.6g} rad ({math.degrees(theta[i]):.6g} deg)"
                    span = (
                        f"[{lo:.6g}, {hi:.6g}] rad ([{math.degrees(lo):.6g}, "
                        f"{math.degrees(hi):.6g}] deg)"
                    )
                raise InputError(f"{what}: joint {name!r} at {where} is outside its range {span}")

    def summary(self, payload_frame: bool = True) -> str:
        """A few lines naming the joints, their kinds and limits (ranges in rad and deg),
        and any limit problem; ``payload_frame=False`` leaves the payload frame out."""
        lines = [
            f"robot {self.name!r} ({self.urdf_path}), {self.nv} DOF"
            + (f", payload at {self.payload_frame!r}" if payload_frame else "")
        ]
        if self.note:
            lines.append(f"  note: {self.note}")
        for i, name in enumerate(self.joint_names):
            lo, hi = self.limits.lower[i], self.limits.upper[i]
            if self.joint_kinds[i] == "prismatic":
                span, units = f"[{lo: .4g}, {hi: .4g}] m", ("m/s", "N")
            elif not (math.isfinite(lo) or math.isfinite(hi)):
                span, units = "unbounded", ("rad/s", "N m")
            else:
                span = (
                    f"[{lo: .4g}, {hi: .4g}] rad = "
                    f"[{math.degrees(lo): .4g}, {math.degrees(hi): .4g}] deg"
                )
                units = ("rad/s", "N m")
            lines.append(
                f"  {name:>20s} {self.joint_kinds[i]:10s} range {span}  velocity "
                f"{self.limits.velocity[i]:.4g} {units[0]}  "
                f"effort {self.limits.effort[i]:.4g} {units[1]}"
            )
        if self.limit_problems:
            lines.append("  limit problems: " + "; ".join(self.limit_problems))
        return "\n".join(lines)

    def frames_summary(self, payload_frame: bool = True) -> str:
        """The frames on the moved chain, one a line: name, Pinocchio type(s), the joint it
        moves with; the tips of the chain (:func:`tip_frames`) and the payload frame marked.
        Fixed joints' frames are left out unless a link shares their name."""
        tips = {name for group in tip_frames(self.model) for name in group}
        count: dict[str, int] = {}
        for f in self.model.frames:
            count[f.name] = count.get(f.name, 0) + 1
        entries: dict[str, tuple[list[str], str]] = {}
        for f in self.model.frames:
            kind = _frame_type(f)
            if (
                f.parentJoint == 0
                or kind == "JOINT"
                or (kind == "FIXED_JOINT" and count[f.name] == 1)
            ):
                continue
            types, _ = entries.setdefault(f.name, ([], self.model.names[f.parentJoint]))
            types.append(_frame_type(f))
        lines = ["frames on the moved chain (name: type, the joint it moves with):"]
        for name, (types, joint) in entries.items():
            marks = [
                m
                for m, on in (
                    ("tip", name in tips),
                    ("payload frame", payload_frame and name == self.payload_frame),
                )
                if on
            ]
            lines.append(
                f"  {name}: {', '.join(types)}, {joint}"
                + (f"  <- {', '.join(marks)}" if marks else "")
            )
        return "\n".join(lines)


# --------------------------------------------------------------------------------------
# example-robot-data
# --------------------------------------------------------------------------------------


def example_robot_names() -> list[str]:
    """Names that example-robot-data can load."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def _tokens(text: str) -> set[str]:
    """``"ur10_joint_limited_robot"`` -> ``{"ur10", "joint", "limited", "robot"}``."""
    return {tok for tok in re.split(r"[^a-z0-9]+", text.lower()) if tok}


def urdf_robot_name(path: str | os.PathLike) -> str | None:
    """The ``name`` of a URDF's ``<robot>`` element (None when absent or unreadable)."""
    try:
        return ET.parse(path).getroot().get("name") or None
    except (ET.ParseError, OSError):
        return None


def _urdf_has_links(path: Path) -> bool:
    try:
        return ET.parse(path).getroot().find("link") is not None
    except (ET.ParseError, OSError):
        return False


@dataclass(frozen=True)
class ExampleRobot:
    """Where example-robot-data's robot ``name`` comes from, as loadcap loads it.

    Attributes
    ----------
    name : str
        The example-robot-data name.
    urdf_path : Path or None
        The URDF loadcap loads (None when there is none it can load; ``problem`` says why).
    note : str
        Set when loadcap loads another file than example-robot-data's loader names (the
        loader's URDF describes another robot), saying which and why.
    problem : str
        Why loadcap cannot load the robot (floating base, no URDF, wrong URDF); "" if it can.
    floating_base : bool
        example-robot-data loads the robot with a free-flyer base.
    """

    name: str
    urdf_path: Path | None
    note: str = ""
    problem: str = ""
    floating_base: bool = False


def _other_robot_named(name: str, texts: Sequence[str], robots) -> str | None:
    """Another example-robot-data name that ``texts`` (file name, robot name) spell out."""
    words = set().union(*(_tokens(t) for t in texts))
    for other in sorted(robots, key=len, reverse=True):
        if other != name and _tokens(other) <= words:
            return other
    return None


def example_robot(name: str) -> ExampleRobot:
    """What loadcap loads for example-robot-data's ``name`` (see :class:`ExampleRobot`).

    example-robot-data's loaders are classes that name a URDF file; a few load the file of
    another robot (5.0.0 maps ``ur3`` to ``ur5_robot.urdf``).  A loader is taken to point
    at another robot's description when neither its file path nor the URDF's
    ``<robot name>`` contains the words of ``name`` while they do spell another
    example-robot-data name; loadcap then loads ``NAME_robot.urdf`` or ``NAME.urdf`` from the
    same directory when one is installed whose ``<robot name>`` is ``name``, and refuses the
    robot otherwise.
    """
    from example_robot_data.robots_loader import ROBOTS, getModelPath

    if name not in ROBOTS:
        raise InputError(
            f"unknown robot {name!r}: not a URDF file and not an example-robot-data name; "
            f"known names: {', '.join(sorted(ROBOTS))}"
        )
    loader = ROBOTS[name]
    floating = bool(getattr(loader, "free_flyer", False))
    if not getattr(loader, "urdf_filename", None):
        return ExampleRobot(
            name, None, problem="it has no URDF description", floating_base=floating
        )
    rel = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        root = getModelPath(rel)
    except OSError as exc:
        return ExampleRobot(
            name, None, problem=f"its URDF {rel!r} is not installed ({exc})", floating_base=floating
        )
    path = (Path(root) / rel).resolve()
    problem = "it has a floating base" if floating else ""
    wanted = _tokens(name)
    if wanted <= _tokens(rel):  # the file's path names the robot: no need to read it
        return ExampleRobot(name, path, problem=problem, floating_base=floating)
    described = urdf_robot_name(path) or ""
    if wanted <= _tokens(described):
        return ExampleRobot(name, path, problem=problem, floating_base=floating)
    other = _other_robot_named(name, (path.stem, described), ROBOTS)
    if other is None:
        return ExampleRobot(name, path, problem=problem, floating_base=floating)
    loaded = f"{path.name}" + (f" (<robot name={described!r}>)" if described else "")
    for candidate in (path.parent / f"{name}_robot.urdf", path.parent / f"{name}.urdf"):
        if (
            candidate.is_file()
            and urdf_robot_name(candidate) == name
            and _urdf_has_links(candidate)
        ):
            note = (
                f"example-robot-data's loader for {name!r} names {loaded}, the {other} "
                f"description; loaded {candidate.name} instead"
            )
            return ExampleRobot(
                name, candidate.resolve(), note=note, problem=problem, floating_base=floating
            )
    problem = problem or (
        f"example-robot-data's loader for {name!r} names {loaded}, the {other} description, "
        f"and no {name}_robot.urdf or {name}.urdf with <robot name={name!r}> is installed next "
        f"to it; give a {name} URDF with --urdf (or load_robot(path))"
    )
    return ExampleRobot(name, None, problem=problem, floating_base=floating)


def example_robot_urdf(name: str) -> Path:
    """Path of the installed URDF of example-robot-data's robot ``name``.

    Raises
    ------
    InputError
        ``name`` is not an example-robot-data name.
    ModelError
        The robot has no URDF, a floating base, or a loader that names another robot's
        URDF with no file of its own installed (:func:`example_robot`).
    """
    return _loadable_example_robot(name).urdf_path


def _loadable_example_robot(name: str) -> ExampleRobot:
    """:func:`example_robot`, raising unless loadcap can load it (see
    :func:`example_robot_urdf`)."""
    found = example_robot(name)
    if found.floating_base:
        raise ModelError(
            f"example-robot-data robot {name!r} has a floating base; loadcap handles fixed-base "
            "serial arms only: use a fixed-base variant, or give its URDF with --urdf (the root "
            "link is then fixed; lock the joints off the arm)"
            + (f": {found.urdf_path}" if found.urdf_path is not None else "")
        )
    if found.urdf_path is None:
        raise ModelError(f"example-robot-data robot {name!r}: {found.problem}")
    return found


# --------------------------------------------------------------------------------------
# URDF checks made before Pinocchio sees the file
# --------------------------------------------------------------------------------------


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        raise ModelError(f"{where}: {text!r} is not a list of numbers") from None
    if len(values) != n:
        raise ModelError(f"{where}: expected {n} numbers, got {text!r}")
    return np.array(values)


def check_inertia(mass: float, inertia: np.ndarray, where: str) -> None:
    """Raise :class:`ModelError` unless (mass, inertia) is a physical rigid body.

    The mass must be >= 0 and the rotational inertia about the centre of mass symmetric,
    positive semidefinite (a point mass, zero inertia, is allowed) and satisfy the triangle
    inequalities ``I_xx + I_yy >= I_zz`` (and permutations) of its principal moments.
    """
    if not math.isfinite(mass) or mass < 0:
        raise ModelError(f"{where}: mass {mass!r} kg is negative or not finite")
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        raise ModelError(f"{where}: inertia has non-finite entries")
    if np.abs(inertia - inertia.T).max() > 1e-12 * max(1.0, np.abs(inertia).max()):
        raise ModelError(f"{where}: inertia matrix is not symmetric")
    moments = np.linalg.eigvalsh(inertia)
    scale = max(1e-12, np.abs(moments).max())
    if moments.min() < -1e-9 * scale:
        raise ModelError(
            f"{where}: inertia is not positive semidefinite (principal moments "
            f"{', '.join(f'{x:.4g}' for x in moments)} kg m^2)"
        )
    if moments[0] + moments[1] < moments[2] - 1e-9 * scale:
        raise ModelError(
            f"{where}: inertia violates the triangle inequality (principal moments "
            f"{', '.join(f'{x:.4g}' for x in moments)} kg m^2); no rigid body has it"
        )


@dataclass
class _UrdfCheck:
    """What :func:`_check_urdf` learnt about a file."""

    root: ET.Element
    #: moving joint name -> its child link
    child_link: dict[str, str]
    #: (joint name, "effort" or "velocity") whose attribute (or whole <limit>) is absent
    missing_limits: set[tuple[str, str]]
    #: True when ``root`` was completed (absent limits filled in) and differs from the file
    patched: bool


def _number(element: ET.Element, key: str, default: str | None, where: str) -> float:
    text = element.get(key, default)
    if text is None:
        raise ModelError(f"{where}: attribute {key!r} is missing")
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"{where}: {key}={text!r} is not a number") from None


def _check_urdf(path: Path) -> _UrdfCheck:
    """Structural checks: parses, tree (no loop), fixed base, physical inertias.

    Revolute and prismatic joints whose ``<limit>`` (or its ``effort``/``velocity``) is
    absent would make urdfdom refuse the whole file; they are filled in with 0 in the
    returned tree and reported as missing, so that the user can supply the limits.
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not a valid URDF (XML error: {exc})") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the URDF ({exc.strerror})") from None
    if root.tag != "robot":
        raise ModelError(f"{path}: not a URDF (root element is <{root.tag}>, not <robot>)")
    links: set[str] = set()
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ModelError(f"{path}: a <link> has no name")
        if name in links:
            raise ModelError(f"{path}: link {name!r} is defined twice")
        links.add(name)
    if not links:
        raise ModelError(f"{path}: the URDF defines no <link>")
    parent_of: dict[str, str] = {}  # child link -> joint
    child_to_parent: dict[str, str] = {}  # child link -> parent link
    child_link: dict[str, str] = {}
    missing: set[tuple[str, str]] = set()
    joint_names: set[str] = set()
    patched = False
    for joint in root.findall("joint"):
        jname = joint.get("name")
        jtype = joint.get("type")
        if not jname:
            raise ModelError(f"{path}: a <joint> has no name")
        if jname in joint_names:
            raise ModelError(f"{path}: joint {jname!r} is defined twice")
        joint_names.add(jname)
        if jtype in ("floating", "planar"):
            raise ModelError(
                f"{path}: joint {jname!r} is {jtype}; loadcap handles fixed-base serial arms "
                "(remove the floating/planar joint or make it fixed)"
            )
        if jtype not in ("fixed", *JOINT_KINDS):
            raise ModelError(
                f"{path}: joint {jname!r} has type {jtype!r}; loadcap handles fixed, revolute, "
                "continuous and prismatic joints"
            )
        parent = joint.find("parent")
        child = joint.find("child")
        if parent is None or child is None:
            raise ModelError(f"{path}: joint {jname!r} lacks a <parent> or <child>")
        p, c = parent.get("link"), child.get("link")
        for link in (p, c):
            if link not in links:
                raise ModelError(
                    f"{path}: joint {jname!r} names link {link!r}, which is not defined"
                )
        if c in parent_of:
            raise ModelError(
                f"{path}: link {c!r} is the child of two joints ({parent_of[c]!r} and {jname!r}): "
                "a closed loop; loadcap handles serial (tree) descriptions only"
            )
        parent_of[c] = jname
        child_to_parent[c] = p
        where = f"{path}: joint {jname!r}"
        origin = joint.find("origin")
        if origin is not None:
            _floats(origin.get("xyz"), 3, 0.0, f"{where} origin xyz")
            _floats(origin.get("rpy"), 3, 0.0, f"{where} origin rpy")
        if jtype == "fixed":
            continue
        child_link[jname] = c
        axis = joint.find("axis")
        if axis is not None:
            xyz = _floats(axis.get("xyz"), 3, 0.0, f"{where} axis xyz")
            if not np.linalg.norm(xyz) > 0:
                raise ModelError(f"{where}: axis xyz {axis.get('xyz')!r} is the zero vector")
        limit = joint.find("limit")
        if limit is None and jtype != "continuous":
            limit = ET.SubElement(joint, "limit")
            patched = True
        if limit is None:
            continue
        for key in ("lower", "upper", "effort", "velocity"):
            if key in limit.attrib:
                _number(limit, key, None, f"{where} <limit>")
        for key in ("effort", "velocity"):
            if key not in limit.attrib:
                missing.add((jname, key))
                limit.set(key, "0")
                patched = True
    roots = sorted(links - set(child_to_parent))
    if len(roots) != 1:
        raise ModelError(
            f"{path}: expected one root link, found {len(roots)}: {', '.join(map(repr, roots))}"
            + (" (a closed loop)" if not roots else " (links not connected by joints)")
        )
    for start in child_to_parent:
        seen = {start}
        node = start
        while node in child_to_parent:
            node = child_to_parent[node]
            if node in seen:
                raise ModelError(f"{path}: the joints form a closed loop through link {node!r}")
            seen.add(node)
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name")
        where = f"{path}: link {name!r}"
        mass_el = inertial.find("mass")
        if mass_el is None:
            raise ModelError(f"{where}: <inertial> has no <mass>")
        mass = _number(mass_el, "value", None, f"{where} <mass>")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            raise ModelError(f"{where}: <inertial> has no <inertia>")
        g = {
            k: _number(inertia_el, k, "0", f"{where} <inertia>")
            for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        }
        inertia = np.array(
            [
                [g["ixx"], g["ixy"], g["ixz"]],
                [g["ixy"], g["iyy"], g["iyz"]],
                [g["ixz"], g["iyz"], g["izz"]],
            ]
        )
        check_inertia(mass, inertia, where)
        origin = inertial.find("origin")
        if origin is not None:
            _floats(origin.get("xyz"), 3, 0.0, f"{where} inertial origin xyz")
            _floats(origin.get("rpy"), 3, 0.0, f"{where} inertial origin rpy")
    return _UrdfCheck(root=root, child_link=child_link, missing_limits=missing, patched=patched)


# --------------------------------------------------------------------------------------
# frames
# --------------------------------------------------------------------------------------


def _frame_type(frame) -> str:
    return str(frame.type).rsplit(".", 1)[-1]  # "BODY", "FIXED_JOINT", "JOINT", ...


def find_frame(model: pin.Model, name: str, what: str = "frame") -> int:
    """Index of the frame ``name`` in ``model``.

    A URDF link and a fixed joint may share a name (the Z1's ``gripperStator``), which
    gives two Pinocchio frames, a BODY and a FIXED_JOINT one.  Frames of one name at the
    same place (same parent joint and placement) are one frame for the payload: the BODY
    frame is taken.  Frames of one name at different places are resolved to the one BODY
    frame among them (a payload is carried by a link); with none or several, the name is
    ambiguous and refused.

    Raises
    ------
    FrameNotFound
        No frame has that name (the message lists the frames).
    InputError
        The name is ambiguous (the message lists each frame's type, joint and place).
    """
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        names = list(dict.fromkeys(f.name for f in model.frames))
        raise FrameNotFound(name, names, what=what)
    if len(ids) == 1:
        return ids[0]
    frames = [model.frames[i] for i in ids]
    bodies = [i for i in ids if _frame_type(model.frames[i]) == "BODY"]
    first = frames[0]
    same_place = all(
        f.parentJoint == first.parentJoint and f.placement.isApprox(first.placement, 1e-12)
        for f in frames[1:]
    )
    if same_place:
        return bodies[0] if bodies else ids[0]
    if len(bodies) == 1:
        return bodies[0]
    described = "; ".join(
        f"{_frame_type(f)} frame on joint {model.names[f.parentJoint]!r} at "
        f"xyz ({', '.join(f'{x:.4g}' for x in f.placement.translation)}) m"
        for f in frames
    )
    raise InputError(
        f"{what} {name!r} names {len(ids)} frames at different places ({described}); "
        "loadcap cannot tell which one is meant: rename one of them in the URDF, or give "
        "another frame"
    )


def tip_frames(model: pin.Model) -> list[list[str]]:
    """The tips of the chain: frames on the last joint that no other frame hangs from
    (leaves of the frame tree, joint frames excluded), grouped by position.

    Frames at the same position relative to the last joint (UR5's ``ee_link`` and
    ``tool0``) are one tip: a payload at their common origin loads the arm the same.
    Returns one list of names per position, in the model's frame order.
    """
    last = model.njoints - 1
    parents = {int(f.parentFrame) for f in model.frames}
    groups: list[tuple[np.ndarray, list[str]]] = []
    for i, f in enumerate(model.frames):
        if f.parentJoint != last or i in parents or _frame_type(f) == "JOINT":
            continue
        where = np.asarray(f.placement.translation, dtype=float)
        for position, names in groups:
            if np.allclose(position, where, rtol=0, atol=1e-9):
                names.append(f.name)
                break
        else:
            groups.append((where, [f.name]))
    return [names for _, names in groups]


class PayloadFrameUnset(InputError):
    """No payload frame was given and the chain has no single tip to take.

    Attributes
    ----------
    candidates : list of str
        The frames the message proposes (the tips, or the last frame).
    """

    def __init__(self, message: str, candidates: Sequence[str]) -> None:
        super().__init__(message)
        self.candidates = list(candidates)


def default_payload_frame(model: pin.Model, where: str = "the model") -> str:
    """The payload frame when none is given: the chain's single tip (:func:`tip_frames`).

    When several frames sit at that tip, the last of them in the model's order (UR5:
    ``tool0``).

    Raises
    ------
    PayloadFrameUnset
        The chain has several tips at different places (a hand with fingers: Kinova), or
        its only tip sits at the origin of the last joint, on its axis (an elbow: the double
        pendulum's last link frame; a gripper joint; a flange): the payload frame must be
        chosen.  The message lists the candidates.
    """
    last = model.njoints - 1
    tips = tip_frames(model)
    how = "give the payload frame (--frame NAME; payload_frame= in Python or a task file)"
    if len(tips) > 1:
        shown = ", ".join(
            names[0] + (f" (= {', '.join(names[1:])})" if len(names) > 1 else "") for names in tips
        )
        raise PayloadFrameUnset(
            f"{where}: no payload frame given, and the chain ends in {len(tips)} frames at "
            f"different places on the link of its last joint {model.names[last]!r}: {shown}; "
            f"{how}",
            [names[-1] for names in tips],
        )
    if tips:
        fid = find_frame(model, tips[0][-1])
        if np.linalg.norm(model.frames[fid].placement.translation) > 1e-9:
            return tips[0][-1]
    links = [f.name for f in model.frames if f.parentJoint > 0 and _frame_type(f) == "BODY"]
    last_frame = tips[0][-1] if tips else links[-1] if links else "?"
    raise PayloadFrameUnset(
        f"{where}: no payload frame given, and the chain has no frame beyond its last joint: "
        f"its last frame {last_frame!r} sits at the origin of the last joint "
        f"{model.names[last]!r}, on its axis (an elbow, a gripper joint or a flange: loadcap "
        f"cannot tell which); {how}; links of the moved chain: "
        f"{', '.join(dict.fromkeys(links))}",
        [last_frame],
    )


# --------------------------------------------------------------------------------------
# load_robot
# --------------------------------------------------------------------------------------


def _as_vector(values, n: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {values!r} is not a vector of numbers") from None
    if arr.size != n:
        raise InputError(f"{what}: expected {n} values (one per degree of freedom), got {arr.size}")
    return arr


def _joint_kind(jmodel, where: str = "joint") -> str:
    short = jmodel.shortname()
    unbounded = "RevoluteUnbounded" in short or short.startswith("JointModelRUB")
    if jmodel.nv == 1 and jmodel.nq == 2 and unbounded:
        return "continuous"
    if jmodel.nv == 1 and jmodel.nq == 1:
        if short.startswith(("JointModelPrismatic", "JointModelP")) and "Planar" not in short:
            return "prismatic"
        if short.startswith(("JointModelRevolute", "JointModelR")):
            return "revolute"
    raise ModelError(
        f"{where}: Pinocchio joint type {short} is not supported (revolute, continuous and "
        "prismatic only)"
    )


def _limit_problems(names, kinds, limits: JointLimits, missing=frozenset()) -> list[str]:
    """One sentence per missing or absurd limit; ``missing`` holds (joint, "effort"/"velocity")
    pairs that the URDF does not give at all."""
    problems = []
    for i, name in enumerate(names):
        for what, value, unit in (
            ("effort", limits.effort[i], "N m" if kinds[i] != "prismatic" else "N"),
            ("velocity", limits.velocity[i], "rad/s" if kinds[i] != "prismatic" else "m/s"),
        ):
            if (name, what) in missing:
                problems.append(f"joint {name!r} has {what} limit missing (not in the URDF)")
            elif not np.isfinite(value) or value <= 0 or value >= ABSURD_LIMIT:
                problems.append(
                    f"joint {name!r} has {what} limit {value:g} {unit} (missing or absurd)"
                )
        if kinds[i] != "continuous" and not limits.lower[i] < limits.upper[i]:
            problems.append(
                f"joint {name!r} has an empty position range "
                f"[{limits.lower[i]:g}, {limits.upper[i]:g}]"
            )
    return problems


def load_robot(
    source: str | os.PathLike,
    payload_frame: str | None = None,
    locked_joints: Mapping[str, float] | Sequence[str] | None = None,
    *,
    position_limits: tuple[Sequence[float], Sequence[float]] | None = None,
    velocity_limits: Sequence[float] | None = None,
    effort_limits: Sequence[float] | None = None,
) -> Robot:
    """Load a fixed-base serial arm.

    Parameters
    ----------
    source : str or path
        A URDF file, or an example-robot-data name (``"ur5"``, ``"panda"``, ...).
    payload_frame : str, optional
        Frame that carries the payload (a link or frame name of the URDF; a name that two
        frames share is resolved by :func:`find_frame`). Default: the tip of the chain,
        when it has exactly one (:func:`default_payload_frame`; otherwise an error says
        which frames are candidates).
    locked_joints : mapping name -> value, or list of names, optional
        Joints that take no part in the motion, held at the given value (rad or m; a list
        means 0).  Required for joints that branch off the arm (e.g. gripper fingers).
    position_limits : (lower, upper), optional
        Replace the URDF's joint ranges, ``(n,)`` each.
    velocity_limits, effort_limits : (n,) sequences, optional
        Replace the URDF's velocity and effort limits.

    Returns
    -------
    Robot
        Limits that are absent from the URDF (a revolute/prismatic joint without
        ``effort`` or ``velocity``, which urdfdom alone would refuse), 0, infinite or
        beyond ``ABSURD_LIMIT`` and not replaced are listed in ``limit_problems``.

    Raises
    ------
    InputError
        Unknown robot name, missing file, limits of the wrong length, unknown locked joint
        or a locked value that is not a finite number, payload frame fixed to the base.
    ModelError
        A URDF that does not parse, is not a serial fixed-base arm, or has unphysical links.
    FrameNotFound
        ``payload_frame`` is not a frame of the model (the message lists those that are).
    InputError
        ``payload_frame`` names several frames at different places, or is not given and
        the chain has no single tip.
    """
    src = os.fspath(source)
    path = Path(src)
    is_file = path.suffix.lower() == ".urdf" or path.exists()
    if is_file:
        if path.is_dir():
            raise InputError(f"URDF path {src!r} is a directory, not a file")
        if not path.is_file():
            raise InputError(f"URDF file {src!r} does not exist")
        urdf_path = path.resolve()
        note = ""
    else:
        found = _loadable_example_robot(src)
        urdf_path, note = found.urdf_path, found.note
    check = _check_urdf(urdf_path)
    try:
        if check.patched:  # absent limits filled in; reported below
            full = pin.buildModelFromXML(ET.tostring(check.root, encoding="unicode"))
        else:
            full = pin.buildModelFromUrdf(str(urdf_path))
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with C++ text
        raise ModelError(
            f"{urdf_path}: Pinocchio could not build a model ({exc}; urdfdom prints the "
            "details on stderr)"
        ) from None

    # locked joints
    if locked_joints is None:
        raw: dict = {}
    elif isinstance(locked_joints, str):
        raw = {locked_joints: 0.0}
    elif isinstance(locked_joints, Mapping):
        raw = dict(locked_joints)
    else:
        raw = {k: 0.0 for k in locked_joints}
    locked: dict[str, float] = {}
    for key, value in raw.items():
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not math.isfinite(number):
            raise InputError(
                f"locked joint {str(key)!r}: value {value!r} is not a finite number (rad or m)"
            )
        locked[str(key)] = number
    moving_names = [full.names[j] for j in range(1, full.njoints)]
    for name in locked:
        if name not in moving_names:
            raise InputError(
                f"locked joint {name!r} is not a moving joint of {urdf_path.name}; moving joints: "
                f"{', '.join(moving_names)}"
            )
    if locked:
        q_ref = pin.neutral(full)
        ids = []
        for name, value in locked.items():
            jid = full.getJointId(name)
            jm = full.joints[jid]
            if jm.nq == 2:
                q_ref[jm.idx_q : jm.idx_q + 2] = (math.cos(value), math.sin(value))
            else:
                q_ref[jm.idx_q] = value
            ids.append(jid)
        model = pin.buildReducedModel(full, sorted(ids), q_ref)
    else:
        model = full
    if model.nv == 0:
        raise ModelError(f"{urdf_path}: no moving joint is left")

    # one serial chain
    names = [model.names[j] for j in range(1, model.njoints)]
    for j in range(2, model.njoints):
        if model.parents[j] != j - 1:
            siblings = [
                model.names[k]
                for k in range(1, model.njoints)
                if model.parents[k] == model.parents[j]
            ]
            raise ModelError(
                f"{urdf_path}: joints {', '.join(repr(s) for s in siblings)} branch from the same "
                f"body; loadcap needs one serial chain: lock the joints that are not part of the "
                f"motion with locked_joints (e.g. gripper fingers)"
            )
    kinds = [
        _joint_kind(model.joints[j], f"{urdf_path}: joint {model.names[j]!r}")
        for j in range(1, model.njoints)
    ]
    for j in range(1, model.njoints):
        # the body includes the links welded to it by fixed (or locked) joints
        if model.inertias[j].mass <= 0 and np.abs(model.inertias[j].inertia).max() <= 0:
            link = check.child_link.get(model.names[j], "?")
            raise ModelError(
                f"{urdf_path}: link {link!r}, moved by joint {model.names[j]!r}, has no mass and "
                "no inertia (add an <inertial> element to the link)"
            )

    # payload frame
    if payload_frame is None:
        payload_frame = default_payload_frame(model, urdf_path.name)
    fid = find_frame(model, payload_frame, "payload frame")
    if model.frames[fid].parentJoint == 0:
        raise InputError(
            f"payload frame {payload_frame!r} is fixed to the base, not on the moved chain; pick a "
            f"frame after joint {names[0]!r}"
        )

    # limits, one per degree of freedom
    n = model.nv
    lower = np.full(n, -np.inf)
    upper = np.full(n, np.inf)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1:
            lower[jm.idx_v] = model.lowerPositionLimit[jm.idx_q]
            upper[jm.idx_v] = model.upperPositionLimit[jm.idx_q]
    velocity = np.array(model.velocityLimit, dtype=float).copy()
    effort = np.array(model.effortLimit, dtype=float).copy()
    if position_limits is not None:
        if len(position_limits) != 2:
            raise InputError("position_limits must be (lower, upper)")
        lower = _as_vector(position_limits[0], n, "position_limits lower")
        upper = _as_vector(position_limits[1], n, "position_limits upper")
    if velocity_limits is not None:
        velocity = _as_vector(velocity_limits, n, "velocity_limits")
    if effort_limits is not None:
        effort = _as_vector(effort_limits, n, "effort_limits")
    limits = JointLimits(lower=lower, upper=upper, velocity=velocity, effort=effort)
    # the URDF's absent limits matter only where no explicit value replaced them
    missing = {
        (j, w)
        for j, w in check.missing_limits
        if (w == "effort" and effort_limits is None)
        or (w == "velocity" and velocity_limits is None)
    }
    problems = _limit_problems(names, kinds, limits, missing)
    robot_name = model.name or urdf_path.stem
    return Robot(
        name=robot_name if is_file else src,
        urdf_path=urdf_path,
        model=model,
        joint_names=names,
        joint_kinds=kinds,
        payload_frame=payload_frame,
        limits=limits,
        limit_problems=problems,
        locked_joints=locked,
        source=src,
        note=note,
        ranges_given=position_limits is not None,
    )


def require_limits(robot: Robot, which: Sequence[str]) -> None:
    """Raise :class:`LimitError` if any of the ``which`` limits ("effort", "velocity") is bad.

    The message names each bad limit and, when the URDF's position ranges are empty as well
    (a URDF without ``<limit>`` values: the double pendulum), says so too, so that every
    limit to supply is named at once.
    """
    bad = [p for p in robot.limit_problems if any(f"has {w} limit" in p for w in which)]
    if bad:
        ranges = [p for p in robot.limit_problems if "empty position range" in p]
        also = ""
        if ranges:
            also = (
                "; its position ranges are empty too ("
                + "; ".join(p.removeprefix("joint ") for p in ranges)
                + ")"
            )
        raise LimitError(
            f"{robot.urdf_path.name}: " + "; ".join(bad) + also + ". Give the limits "
            "explicitly (on the command line --effort, --velocity"
            + (", --lower-deg/--upper-deg" if ranges else "")
            + "; in Python effort_limits=/velocity_limits="
            + ("/position_limits=" if ranges else "")
            + "; or the task file's [actuators] table)"
        )
