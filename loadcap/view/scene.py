"""The scene of a result: what the page animates, as plain data (:func:`build_scene`).

The scene is a dict, embedded as JSON in the page (:mod:`loadcap.view.page`) and read back
by the tests:

``title``, ``robot``, ``status``, ``message``
    Words for the page's header.
``joints``
    The moving joints' names, ``(n,)``.
``links``
    Names of the joints that carry bodies (``universe`` is the base), ``(L,)``.
``visuals``
    One entry per body: ``link`` (index into ``links``), ``kind`` (``mesh``, ``box``,
    ``cylinder`` along z, ``sphere``), ``matrix`` (pose in the link's frame, 16 numbers,
    column-major as three.js reads them), ``colour`` (RGBA), ``size`` (m), and for a mesh
    ``format``, ``data`` (file text, or base64 for STL), ``file`` and ``scale``.
``visual_source``
    ``urdf``, ``shapes`` or ``urdf and shapes``; ``mesh_problems`` lists missing meshes.
``payload``
    ``kind`` (``box`` of the payload's inertia, or ``sphere`` for a point mass), ``size``
    (m), ``matrix`` (pose in the payload frame: the centre-of-mass offset), ``frame``.
``trajectories``
    ``after`` (the answer) and, when the result holds it, ``before`` (the starting
    trajectory), each with ``label``, ``payload_kg``, ``t`` ``(K,)`` s, ``q`` ``(K, n)``,
    ``links`` ``(K, L, 16)`` the world pose of every link at every node, ``payload``
    ``(K, 16)`` the payload frame's world pose, ``path`` ``(K, 3)`` m its position, and
    ``use`` ``(K, n)`` (or null without an actuator model): each joint's largest limit use
    at each node, ``max_r (c_tau tau + c_v qdot) / rhs`` of :meth:`ActuatorModel.usage
    <loadcap.actuators.ActuatorModel.usage>` (1 = on the limit), with the correction torques
    ``tau_check`` for ``after`` (as the verification's ``node_use_max``) and the starting
    trajectory's ``tau`` for ``before``.
``camera``
    ``target`` and ``position`` (m, world frame) that frame every link and path.

World frame: the URDF's, z up (MeshCat's own convention too).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import InputError, LoadcapError
from .visuals import Visuals, robot_visuals

_DIGITS = 6  # 1 micrometre / microradian: far below what a screen shows


def _round(x) -> list:
    return np.round(np.asarray(x, dtype=float), _DIGITS).tolist()


def _column_major(m: np.ndarray) -> list:
    """A ``(..., 4, 4)`` stack as ``(..., 16)`` column-major lists (three.js Matrix4)."""
    m = np.asarray(m, dtype=float)
    return _round(np.swapaxes(m, -1, -2).reshape(*m.shape[:-2], 16))


def _load_robot_of(result):
    """The robot named by the result's task (loaded as the solve loaded it)."""
    from ..robot import load_robot

    entry = (result.task or {}).get("robot") or {}
    source = entry.get("urdf") or entry.get("name")
    if not source:
        raise InputError(
            "the result's task names no robot (task.robot.urdf or task.robot.name): nothing "
            "to draw; pass the robot to write_html(result, path, robot=...)"
        )
    return load_robot(source, entry.get("payload_frame"), entry.get("locked_joints"))


def _actuators_of(result, n: int):
    from ..actuators import actuators_from_dict

    try:
        actuators = actuators_from_dict((result.task or {})["actuators"])
    except (KeyError, TypeError, LoadcapError) as exc:
        warnings.warn(
            f"the result's task has no usable actuator model ({exc}): no limit use shown",
            stacklevel=4,
        )
        return None
    if actuators.n != n:
        warnings.warn(
            f"the actuators describe {actuators.n} joints, the result {n}: no limit use shown",
            stacklevel=4,
        )
        return None
    return actuators


def _payload_body(result, reach: float) -> dict:
    """The payload drawn as the box with its inertia (a point mass: a small sphere)."""
    payload = (result.task or {}).get("payload") or {}
    com = np.asarray(payload.get("com_offset_m", (0.0, 0.0, 0.0)), dtype=float).reshape(3)
    unit = np.asarray(payload.get("unit_inertia_m2", np.zeros((3, 3))), dtype=float)
    matrix = np.eye(4)
    matrix[:3, 3] = com
    body = {"kind": "sphere", "size": [0.04 * reach, 0.0, 0.0]}
    if unit.shape == (3, 3) and np.abs(unit).max() > 0:
        moments, axes = np.linalg.eigh(0.5 * (unit + unit.T))
        # a box of edges (a, b, c) has I_x = (b^2 + c^2) / 12 per kg, and so on
        edges_sq = 6.0 * (moments.sum() - 2.0 * moments)
        if np.all(edges_sq > 0):
            if np.linalg.det(axes) < 0:
                axes[:, 0] = -axes[:, 0]
            matrix[:3, :3] = axes
            body = {"kind": "box", "size": _round(np.sqrt(edges_sq))}
    body["matrix"] = _column_major(matrix)
    return body


def _trajectory(label, kg, t, q, use, robot, visuals: Visuals) -> dict:
    import pinocchio as pin

    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if t.size < 2 or q.shape != (t.size, robot.nv):
        raise InputError(
            f"result: the {label} trajectory has {t.size} times and q of shape {q.shape}; "
            f"expected q of shape ({t.size}, {robot.nv}) for robot {robot.name!r}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise InputError(f"result: the {label} trajectory holds non-finite numbers")
    links = np.array([visuals.placements(theta) for theta in q])
    data = robot.model.createData()
    frames = []
    for theta in q:
        pin.framesForwardKinematics(robot.model, data, robot.configuration(theta))
        frames.append(data.oMf[robot.payload_frame_id].homogeneous)
    frames = np.array(frames)
    return {
        "label": label,
        "payload_kg": None if kg is None or not math.isfinite(kg) else float(kg),
        "t": _round(t),
        "q": _round(q),
        "links": _column_major(links),
        "payload": _column_major(frames),
        "path": _round(frames[:, :3, 3]),
        "use": None if use is None else _round(use),
    }


def _view_direction(path: np.ndarray) -> np.ndarray:
    """From the scene towards the camera: across the path's chord (the path seen from the
    side, in three-quarter view), from the side away from the base, a little from above."""
    chord = path[-1] - path[0]
    across = np.array([chord[1], -chord[0], 0.0])
    if np.linalg.norm(across) < 1e-3:  # a vertical or a closed path
        across = np.array([0.5, -1.0, 0.0])
    middle = 0.5 * (path[0] + path[-1])
    if np.dot(across[:2], middle[:2]) < 0:
        across = -across
    across /= np.linalg.norm(across)
    along = np.array([across[1], -across[0], 0.0])  # a three-quarter view, not face-on
    direction = across + 0.5 * along + np.array([0.0, 0.0, 0.5])
    return direction / np.linalg.norm(direction)


def _camera(trajectories: list[dict]) -> dict:
    points = []
    for traj in trajectories:
        links = np.asarray(traj["links"]).reshape(-1, 16)
        points.append(links[:, 12:15])  # column-major: translation at 12, 13, 14
        points.append(np.asarray(traj["path"]))
    points = np.vstack(points)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.2)
    direction = _view_direction(np.asarray(trajectories[0]["path"]))
    return {"target": _round(centre), "position": _round(centre + 2.4 * radius * direction)}


def build_scene(result, robot=None, *, meshes: bool = True) -> dict:
    """The scene of ``result``: bodies, link poses at every node, paths, limit use.

    Parameters
    ----------
    result : PayloadResult
    robot : Robot, optional
        Default: the robot the result's task names, loaded again.
    meshes : bool
        Draw the URDF's visual meshes (default); False: simple shapes only.

    Returns
    -------
    dict
        See the module docstring.

    Raises
    ------
    InputError
        A result without a usable trajectory, or that names no robot.
    ModelError
        The robot cannot be loaded, or has another number of joints than the result.
    """
    from ..result import PayloadResult

    if not isinstance(result, PayloadResult):
        raise InputError(
            f"expected a loadcap PayloadResult, got {type(result).__name__}; read a result "
            "file with loadcap.PayloadResult.from_json(path)"
        )
    if robot is None:
        robot = _load_robot_of(result)
    from ..errors import ModelError

    q = np.atleast_2d(np.asarray(result.q, dtype=float))
    if q.shape[1] != robot.nv:
        raise ModelError(
            f"robot {robot.name!r} has {robot.nv} joints, the result's trajectory {q.shape[1]}"
        )
    visuals = robot_visuals(robot, meshes=meshes)
    actuators = _actuators_of(result, robot.nv)
    use_after = None
    if actuators is not None and np.shape(result.tau_check) == q.shape:
        use_after = actuators.usage(result.tau_check, result.v)
    trajectories = {
        "after": _trajectory(
            "returned trajectory (no feasible motion found)"
            if result.status == "infeasible"
            else "after optimisation",
            result.payload_kg,
            result.t,
            q,
            use_after,
            robot,
            visuals,
        )
    }
    initial = result.initial or {}
    if initial.get("t") is not None and initial.get("q") is not None:
        use_before = None
        tau0, v0 = initial.get("tau"), initial.get("v")
        if actuators is not None and tau0 is not None and v0 is not None:
            tau0, v0 = np.asarray(tau0, dtype=float), np.asarray(v0, dtype=float)
            if tau0.shape == v0.shape == np.shape(initial["q"]):
                use_before = actuators.usage(tau0, v0)
        trajectories["before"] = _trajectory(
            "before optimisation (starting trajectory)",
            result.payload_before_kg,
            initial["t"],
            initial["q"],
            use_before,
            robot,
            visuals,
        )
    reach = max(
        float(np.ptp(np.asarray(trajectories["after"]["links"])[..., 12:15], axis=(0, 1)).max()),
        0.3,
    )
    payload = _payload_body(result, reach)
    payload["frame"] = robot.payload_frame
    name = (result.task or {}).get("name") or robot.name
    return {
        "title": f"{name}: payload {result.payload_kg:.3f} kg ({result.status})",
        "robot": robot.name,
        "status": result.status,
        "message": result.message,
        "joints": list(robot.joint_names),
        "links": visuals.links,
        "visuals": [_visual_dict(v) for v in visuals.visuals],
        "visual_source": visuals.source,
        "mesh_problems": visuals.problems,
        "payload": payload,
        "trajectories": trajectories,
        "camera": _camera(list(trajectories.values())),
    }


def _visual_dict(v) -> dict:
    out = {
        "link": v.link,
        "kind": v.kind,
        "matrix": _column_major(v.placement),
        "colour": _round(v.colour),
        "size": _round(v.size),
    }
    if v.kind == "mesh":
        out.update(format=v.mesh_format, data=v.mesh_data, file=v.mesh_file, scale=_round(v.scale))
    return out
