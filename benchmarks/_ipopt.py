r"""The yardstick: an independent CasADi + IPOPT transcription of loadcap's problem.

Written apart from loadcap's LP code (nothing of ``loadcap.transcription``, ``ilp``,
``capacity`` or ``dynamics`` is used): it reads the problem's data only (the Pinocchio model
of the robot, the payload frame's placement and the payload's shape, the actuator rows
``c_tau tau + c_v v <= rhs``, the joint ranges, the boundary states, the duration) and
builds the nonlinear programme in CasADi, which IPOPT solves with the exact Hessian.

The NLP
-------
Variables: the payload mass ``m`` (kg) and, at ``K`` nodes ``t_k = k h``, ``h = T/(K-1)``,
the joint coordinates ``q_k``, rates ``v_k`` and accelerations ``a_k`` (``n`` each; one angle
per continuous joint, as loadcap)::

    max m   subject to
    q_{k+1} = q_k + h/2 (v_k + v_{k+1}),  v_{k+1} = v_k + h/2 (a_k + a_{k+1})   (trapezoid)
    q_0 = q_start, v_0 = v_start, q_{K-1} = q_goal, v_{K-1} = v_goal, m >= 0
    lower <= q_k <= upper                                               (finite ranges)
    (c_tau tau_c + c_v v_c) / rhs <= 1,   tau_c = RNEA(q_c, v_c, a_c; m)   at check points c

The check points are the nodes, and (``midpoints=True``, what loadcap enforces) the interval
midpoints ``t_k + h/2``, whose state the trapezoid interpolates as ``q_k + h (3 v_k +
v_{k+1})/8``, ``v_k + h (3 a_k + a_{k+1})/8``, ``(a_k + a_{k+1})/2``; the ranges hold there
too.  Options:

``speed_control_points``
    the rows that bound the speed alone (``c_tau = 0``, e.g. the box model's
    ``|qdot| <= velocity``) also at each interval's Bernstein control point of the quadratic
    rate, ``v_k + h a_k / 2`` (linear): with the nodes this bounds the whole curve.
``range_control_points``
    the finite joint ranges also at each interval's middle control point of the quadratic
    position, ``q_k + h v_k / 2``.  loadcap enforces both control-point families with the
    trapezoid (since add92d3).
``held_ends``
    the payload is held still at the start and at the goal: the static torque
    ``RNEA(q_end, 0, 0; m)`` (gravity of arm and payload) satisfies every row with ``v = 0``,
    at each end whose rate is zero (an end in motion is never held, as in loadcap).
    ``False`` is the classic formulation (free end accelerations, no static check).

Dynamics
--------
:class:`CasadiRNEA` is a recursive Newton-Euler algorithm written here in CasADi from the
model's data (``jointPlacements``, joint axes and types, ``inertias``, ``gravity``), in each
joint's frame with Pinocchio's (linear, angular) ordering.  The payload of mass ``m`` adds
``m`` times the one-kilogram payload's inertia, placed in the payload frame's parent joint,
to that joint's body: a body's dynamic parameters (mass, first moment ``m c``, rotational
inertia about the joint origin) are linear in the mass for a fixed shape, so ``m`` enters
the body as ``phi = phi_body + m phi_unit``.  ``tests/test_vs_ipopt.py`` checks it against
``pinocchio.rnea``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

#: IPOPT options of every solve (the exact Hessian is IPOPT's default; stated anyway)
IPOPT_OPTIONS = {
    "tol": 1e-8,
    "linear_solver": "mumps",
    "print_level": 0,
    "hessian_approximation": "exact",
    "max_iter": 3000,
    "sb": "yes",
}
#: a solution counts as found when IPOPT says so and no constraint is off by more than this
#: (rows normalised by their right-hand side: 1 is the limit; rad and rad/s elsewhere)
FEASIBILITY_TOLERANCE = 1e-6

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


# ---------------------------------------------------------------------- model data
@dataclass
class Body:
    """Dynamic parameters of one body in its joint's frame (linear in the mass).

    Attributes
    ----------
    mass : float, kg
    first_moment : (3,) array, kg m
        ``mass * com``.
    inertia : (3, 3) array, kg m^2
        Rotational inertia about the joint frame's origin.
    """

    mass: float
    first_moment: np.ndarray
    inertia: np.ndarray

    @classmethod
    def of(cls, mass: float, com: np.ndarray, inertia_about_com: np.ndarray) -> Body:
        c = np.asarray(com, dtype=float)
        skew = _skew_np(c)
        return cls(float(mass), mass * c, np.asarray(inertia_about_com) - mass * skew @ skew)

    def placed(self, rotation: np.ndarray, translation: np.ndarray) -> Body:
        """The body seen from a frame in which its frame sits at ``(rotation, translation)``."""
        mass, c = self.mass, self.first_moment
        inertia_com = self.inertia + (_skew_np(c) @ _skew_np(c) / mass if mass else 0.0)
        com = rotation @ (c / mass if mass else np.zeros(3)) + translation
        return Body.of(mass, com, rotation @ inertia_com @ rotation.T)


def _skew_np(x: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


@dataclass
class Joint:
    """One joint of the chain: parent index (0 = base), placement in the parent joint's frame
    at zero coordinate, ``kind`` (``"revolute"`` (continuous included) or ``"prismatic"``) and
    unit ``axis`` in the joint's frame."""

    parent: int
    rotation: np.ndarray
    translation: np.ndarray
    kind: str
    axis: np.ndarray


def joint_of(model, j: int) -> Joint:
    """Read joint ``j`` of a Pinocchio model: its type from the short name, its axis."""
    jm = model.joints[j]
    short = jm.shortname()
    name = short.removeprefix("JointModel")
    if name in ("RevoluteUnaligned", "RevoluteUnboundedUnaligned", "PrismaticUnaligned"):
        kind = "prismatic" if name.startswith("Prismatic") else "revolute"
        # the joint's motion subspace (linear, angular) at its neutral coordinate holds the
        # axis (the unbounded joint's binding exposes no ``axis``)
        jdata = jm.createData()
        jm.calc(jdata, np.array([1.0, 0.0]) if jm.nq == 2 else np.zeros(1))
        S = np.array(jdata.S, dtype=float).reshape(-1)
        axis = S[:3] if kind == "prismatic" else S[3:]
    elif name[:3] == "RUB" and name[3:] in _AXES:
        kind, axis = "revolute", np.array(_AXES[name[3:]])
    elif name[:1] in "RP" and name[1:] in _AXES:
        kind = "revolute" if name[0] == "R" else "prismatic"
        axis = np.array(_AXES[name[1:]])
    else:
        raise ValueError(f"joint {model.names[j]!r}: type {short} is not handled by CasadiRNEA")
    placement = model.jointPlacements[j]
    return Joint(
        int(model.parents[j]),
        np.array(placement.rotation),
        np.array(placement.translation),
        kind,
        axis / np.linalg.norm(axis),
    )


def unit_payload(robot, payload) -> Body:
    """One kilogram of ``payload`` (loadcap ``Payload``: com offset, inertia per kg) in the
    frame of the joint that carries the payload frame."""
    placement = robot.payload_placement
    local = Body.of(1.0, np.asarray(payload.com_offset), np.asarray(payload.unit_inertia))
    return local.placed(np.array(placement.rotation), np.array(placement.translation))


# ---------------------------------------------------------------------- RNEA in CasADi
def _rotation(axis: np.ndarray, angle):
    """Rodrigues' rotation about a unit ``axis`` by a symbolic ``angle``."""
    k = ca.DM(_skew_np(axis))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


class CasadiRNEA:
    """Inverse dynamics of a Pinocchio model with a payload of symbolic mass, in CasADi.

    Parameters
    ----------
    model : pinocchio.Model
        A serial or tree model of 1-DOF joints (revolute, continuous, prismatic).
    payload_joint : int
        Index of the joint whose body carries the payload.
    payload_unit : Body
        One kilogram of payload in that joint's frame.
    """

    def __init__(self, model, payload_joint: int, payload_unit: Body) -> None:
        self.n = int(model.nv)
        if model.nv != model.njoints - 1:
            raise ValueError("CasadiRNEA handles one degree of freedom per joint only")
        self.joints = [joint_of(model, j) for j in range(1, model.njoints)]
        self.bodies = []
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            self.bodies.append(
                Body.of(float(inertia.mass), np.array(inertia.lever), np.array(inertia.inertia))
            )
        self.payload_joint = int(payload_joint)
        self.payload_unit = payload_unit
        self.gravity = np.array(model.gravity.linear, dtype=float)
        self.idx_v = [int(model.joints[j].idx_v) for j in range(1, model.njoints)]

    def __call__(self, q, v, a, m):
        """Torques ``(n, 1)`` for coordinates, rates and accelerations ``(n, 1)`` and mass ``m``
        (CasADi SX or MX, or numbers)."""
        n = len(self.joints)
        rot, trans, vel, acc, sub = [], [], [], [], []
        for i, jt in enumerate(self.joints):
            qi, vi, ai = (x[self.idx_v[i]] for x in (q, v, a))
            axis = ca.DM(jt.axis)
            R0, p0 = ca.DM(jt.rotation), ca.DM(jt.translation)
            if jt.kind == "revolute":
                R = R0 @ _rotation(jt.axis, qi)
                p = p0
                s_lin, s_ang = ca.DM.zeros(3), axis
            else:
                R = R0
                p = p0 + R0 @ (axis * qi)
                s_lin, s_ang = axis, ca.DM.zeros(3)
            # motion of the parent, seen in this joint's frame: X^{-1} (R, p)
            if jt.parent == 0:
                v_lin, v_ang = ca.DM.zeros(3), ca.DM.zeros(3)
                a_lin, a_ang = ca.DM(-self.gravity), ca.DM.zeros(3)
            else:
                v_lin, v_ang = vel[jt.parent - 1]
                a_lin, a_ang = acc[jt.parent - 1]
            Rt = R.T
            pv_lin = Rt @ (v_lin - ca.cross(p, v_ang))
            pv_ang = Rt @ v_ang
            pa_lin = Rt @ (a_lin - ca.cross(p, a_ang))
            pa_ang = Rt @ a_ang
            sv_lin, sv_ang = s_lin * vi, s_ang * vi
            w_lin, w_ang = pv_lin + sv_lin, pv_ang + sv_ang
            # a = X^{-1} a_parent + S qdd + v x (S qd)
            c_lin = ca.cross(w_ang, sv_lin) + ca.cross(w_lin, sv_ang)
            c_ang = ca.cross(w_ang, sv_ang)
            acc.append((pa_lin + s_lin * ai + c_lin, pa_ang + s_ang * ai + c_ang))
            vel.append((w_lin, w_ang))
            rot.append(R)
            trans.append(p)
            sub.append((s_lin, s_ang))
        forces = []
        for i in range(n):
            body = self.bodies[i]
            mass, h, inertia = body.mass, ca.DM(body.first_moment), ca.DM(body.inertia)
            if i + 1 == self.payload_joint:
                unit = self.payload_unit
                mass = mass + m * unit.mass
                h = h + m * ca.DM(unit.first_moment)
                inertia = inertia + m * ca.DM(unit.inertia)
            v_lin, v_ang = vel[i]
            a_lin, a_ang = acc[i]
            # f = I a + v x* (I v), with I (v, w) = (m v - h x w, J w + h x v)
            iv_lin = mass * v_lin - ca.cross(h, v_ang)
            iv_ang = inertia @ v_ang + ca.cross(h, v_lin)
            ia_lin = mass * a_lin - ca.cross(h, a_ang)
            ia_ang = inertia @ a_ang + ca.cross(h, a_lin)
            f_lin = ia_lin + ca.cross(v_ang, iv_lin)
            f_ang = ia_ang + ca.cross(v_ang, iv_ang) + ca.cross(v_lin, iv_lin)
            forces.append([f_lin, f_ang])
        tau = [None] * n
        for i in reversed(range(n)):
            f_lin, f_ang = forces[i]
            s_lin, s_ang = sub[i]
            tau[self.idx_v[i]] = ca.dot(s_lin, f_lin) + ca.dot(s_ang, f_ang)
            parent = self.joints[i].parent
            if parent:
                R, p = rot[i], trans[i]
                pf_lin = R @ f_lin
                forces[parent - 1][0] = forces[parent - 1][0] + pf_lin
                forces[parent - 1][1] = forces[parent - 1][1] + R @ f_ang + ca.cross(p, pf_lin)
        return ca.vertcat(*tau)

    def function(self) -> ca.Function:
        """``rnea(q, v, a, m) -> tau`` as a CasADi SX function."""
        q, v, a = (ca.SX.sym(s, self.n) for s in "qva")
        m = ca.SX.sym("m")
        return ca.Function("rnea", [q, v, a, m], [self(q, v, a, m)])

    @classmethod
    def of_task(cls, task) -> CasadiRNEA:
        """The arm and payload shape of a loadcap ``Task``."""
        robot = task.robot
        return cls(robot.model, robot.payload_joint_id, unit_payload(robot, task.payload))


# ---------------------------------------------------------------------- static payload
def static_payload(task, q: np.ndarray) -> float:
    """Largest payload (kg) held still at pose ``q``: every row of ``g(q) + m g_1(q)``
    (``v = 0``) within its limit, in closed form; 0 when the arm cannot hold itself there,
    ``inf`` when no row tightens with the mass."""
    rnea = CasadiRNEA.of_task(task).function()
    zero = np.zeros(task.n)
    g0 = np.array(rnea(q, zero, zero, 0.0)).reshape(-1)
    g1 = np.array(rnea(q, zero, zero, 1.0)).reshape(-1) - g0
    c_tau, _, rhs = (np.asarray(x, dtype=float) for x in task.actuators.inequalities())
    use0, slope = c_tau * g0 / rhs, c_tau * g1 / rhs  # (R, n)
    if np.any(use0 > 1):
        return 0.0
    rising = slope > 0
    return float(np.min((1 - use0[rising]) / slope[rising])) if rising.any() else np.inf


# ---------------------------------------------------------------------- the NLP
@dataclass
class Formulation:
    """Which constraints the NLP holds (see the module docstring)."""

    midpoints: bool = True
    held_ends: bool = True
    speed_control_points: bool = True
    range_control_points: bool = True

    @classmethod
    def nodes_only(cls, held_ends: bool = True) -> Formulation:
        """Every limit at the nodes only (no midpoints, no control points)."""
        return cls(False, held_ends, False, False)

    @property
    def label(self) -> str:
        where = "nodes+midpoints" if self.midpoints else "nodes"
        return f"{where}, {'held ends' if self.held_ends else 'classic'}"


@dataclass
class IpoptResult:
    """Outcome of :func:`solve_ipopt`.

    Attributes
    ----------
    payload_kg : float
    found : bool
        IPOPT reported success and every constraint holds within
        :data:`FEASIBILITY_TOLERANCE` at the answer.
    status : str
        IPOPT's return status.
    iterations : int
    build_s, solve_s : float, s
        Building the expressions and the solver (CasADi, ``expand``), and IPOPT's run.
    violation : float
        Largest constraint violation at the answer (normalised rows, rad, rad/s).
    q, v, a : (K, n) arrays
    """

    payload_kg: float
    found: bool
    status: str
    iterations: int
    build_s: float
    solve_s: float
    violation: float
    q: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    a: np.ndarray = field(repr=False)

    @property
    def wall_s(self) -> float:
        """Build and solve, s."""
        return self.build_s + self.solve_s


def _rows(rnea: ca.Function, c_tau: np.ndarray, c_v: np.ndarray, rhs: np.ndarray):
    """``rows(q, v, a, m)``: the normalised actuator rows ``(R n, 1)`` at one state."""
    n = c_tau.shape[1]
    q, v, a = (ca.SX.sym(s, n) for s in "qva")
    m = ca.SX.sym("m")
    tau = rnea(q, v, a, m)
    ct, cv = ca.DM(c_tau / rhs), ca.DM(c_v / rhs)  # (R, n)
    use = []
    for r in range(c_tau.shape[0]):
        use.append(ct[r, :].T * tau + cv[r, :].T * v)
    return ca.Function("rows", [q, v, a, m], [ca.vertcat(*use)])


def build_nlp(task, formulation: Formulation, nodes: int | None = None):
    """The NLP of ``task`` as ``(nlp dict, x0, lbx, ubx, lbg, ubg, unpack)``.

    ``nodes`` defaults to the task's; the initial point is the task's quintic (loadcap's own
    start) on those nodes with ``m = 0``.
    """
    K = int(nodes if nodes is not None else task.settings.nodes)
    n = task.robot.nv
    T = float(task.duration)
    h = T / (K - 1)
    rnea = CasadiRNEA.of_task(task).function()
    c_tau, c_v, rhs = (np.asarray(x, dtype=float) for x in task.actuators.inequalities())
    rows = _rows(rnea, c_tau, c_v, rhs)
    lower, upper = task.robot.limits.lower, task.robot.limits.upper

    m = ca.MX.sym("m")
    Q, V, A = (ca.MX.sym(s, n, K) for s in "QVA")
    x = ca.vertcat(m, ca.vec(Q), ca.vec(V), ca.vec(A))
    g, lbg, ubg = [], [], []

    def add(expr, lo, hi):
        size = expr.numel()
        g.append(ca.vec(expr))
        lbg.append(np.broadcast_to(lo, (size,)).astype(float))
        ubg.append(np.broadcast_to(hi, (size,)).astype(float))

    # trapezoid scheme
    add(Q[:, 1:] - Q[:, :-1] - h / 2 * (V[:, :-1] + V[:, 1:]), 0.0, 0.0)
    add(V[:, 1:] - V[:, :-1] - h / 2 * (A[:, :-1] + A[:, 1:]), 0.0, 0.0)
    # actuator rows at the nodes (and the midpoints)
    add(rows.map(K)(Q, V, A, ca.repmat(m, 1, K)), -np.inf, 1.0)
    finite = np.flatnonzero(np.isfinite(lower) & np.isfinite(upper))
    if formulation.midpoints and K > 1:
        Qm = Q[:, :-1] + h / 8 * (3 * V[:, :-1] + V[:, 1:])
        Vm = V[:, :-1] + h / 8 * (3 * A[:, :-1] + A[:, 1:])
        Am = (A[:, :-1] + A[:, 1:]) / 2
        add(rows.map(K - 1)(Qm, Vm, Am, ca.repmat(m, 1, K - 1)), -np.inf, 1.0)
        for i in finite:
            add(Qm[int(i), :], lower[i], upper[i])
    if formulation.speed_control_points and K > 1:
        speed_only = (c_tau == 0) & (c_v != 0)  # (R, n)
        Vb = V[:, :-1] + h / 2 * A[:, :-1]
        for r, i in zip(*np.nonzero(speed_only), strict=True):
            add(c_v[r, i] / rhs[r, i] * Vb[int(i), :], -np.inf, 1.0)
    if formulation.range_control_points and K > 1:
        Qb = Q[:, :-1] + h / 2 * V[:, :-1]
        for i in finite:
            add(Qb[int(i), :], lower[i], upper[i])
    if formulation.held_ends:
        zero = np.zeros(n)
        static_rows = np.flatnonzero((c_tau != 0).any(axis=1))
        ends = ((task.start, task.start_velocity), (task.goal, task.goal_velocity))
        for q_end, v_end in ends:
            if np.any(v_end != 0):
                continue
            use = rows(q_end, zero, zero, m)
            # row r of joint i sits at r n + i
            pick = np.concatenate([r * n + np.arange(n) for r in static_rows])
            add(use[pick.tolist()], -np.inf, 1.0)

    # bounds: boundary states, ranges at the nodes, m >= 0
    q_lo = np.tile(np.where(np.isfinite(lower), lower, -np.inf), (K, 1))
    q_hi = np.tile(np.where(np.isfinite(upper), upper, np.inf), (K, 1))
    v_lo = np.full((K, n), -np.inf)
    v_hi = np.full((K, n), np.inf)
    q_lo[0] = q_hi[0] = task.start
    q_lo[-1] = q_hi[-1] = task.goal
    v_lo[0] = v_hi[0] = task.start_velocity
    v_lo[-1] = v_hi[-1] = task.goal_velocity
    inf = np.full(K * n, np.inf)
    lbx = np.concatenate([[0.0], q_lo.reshape(-1), v_lo.reshape(-1), -inf])
    ubx = np.concatenate([[np.inf], q_hi.reshape(-1), v_hi.reshape(-1), inf])

    guess = task.with_settings(nodes=K).quintic()
    # vec() of an (n, K) matrix stacks its columns: node after node, as (K, n).reshape(-1)
    x0 = np.concatenate([[0.0], guess.q.reshape(-1), guess.v.reshape(-1), guess.a.reshape(-1)])

    def unpack(xs: np.ndarray):
        xs = np.asarray(xs, dtype=float).reshape(-1)
        b = K * n
        return (
            float(xs[0]),
            xs[1 : 1 + b].reshape(K, n),
            xs[1 + b : 1 + 2 * b].reshape(K, n),
            xs[1 + 2 * b : 1 + 3 * b].reshape(K, n),
        )

    nlp = {"x": x, "f": -m, "g": ca.vertcat(*g)}
    return nlp, x0, lbx, ubx, np.concatenate(lbg), np.concatenate(ubg), unpack


def solve_ipopt(
    task, formulation: Formulation | None = None, nodes: int | None = None
) -> IpoptResult:
    """Largest payload of ``task`` under ``formulation`` by IPOPT (options :data:`IPOPT_OPTIONS`).

    Parameters
    ----------
    task : loadcap.Task
    formulation : Formulation, optional
        Default: nodes and midpoints, held ends, speed rows at the control points.
    nodes : int, optional
        Default: the task's.
    """
    formulation = formulation if formulation is not None else Formulation()
    clock = time.perf_counter()
    nlp, x0, lbx, ubx, lbg, ubg, unpack = build_nlp(task, formulation, nodes)
    solver = ca.nlpsol(
        "dlcc", "ipopt", nlp, {"expand": True, "print_time": False, "ipopt": IPOPT_OPTIONS}
    )
    build_s = time.perf_counter() - clock
    clock = time.perf_counter()
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    solve_s = time.perf_counter() - clock
    stats = solver.stats()
    xs = np.array(sol["x"]).reshape(-1)
    gs = np.array(sol["g"]).reshape(-1)
    violation = float(
        max(
            np.max(np.maximum(lbg - gs, 0.0), initial=0.0),
            np.max(np.maximum(gs - ubg, 0.0), initial=0.0),
            np.max(np.maximum(lbx - xs, 0.0), initial=0.0),
            np.max(np.maximum(xs - ubx, 0.0), initial=0.0),
        )
    )
    payload, q, v, a = unpack(xs)
    status = str(stats.get("return_status", "unknown"))
    found = bool(stats.get("success", False)) and violation <= FEASIBILITY_TOLERANCE
    return IpoptResult(
        payload_kg=payload,
        found=found,
        status=status,
        iterations=int(stats.get("iter_count", -1)),
        build_s=build_s,
        solve_s=solve_s,
        violation=violation,
        q=q,
        v=v,
        a=a,
    )
