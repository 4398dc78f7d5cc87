"""Figures of a :class:`~loadcap.result.PayloadResult` (the seed paper's figures 3-13).

:func:`plot_result` writes one file per figure and format into a directory, named
``<figure>.<format>``:

``torques``
    Joint torques against time, one panel per joint: the LP torques ``tau`` (a line through
    the nodes) and the correction torques ``tau_check`` (RNEA with the payload on the final
    motion, open circles) over the actuator limit envelope ``torque_bounds(qdot(t))``,
    evaluated along the final motion between the nodes as the scheme implies (shaded band).
    The seed's figs. 3-5.
``torque_speed``
    Each joint in the torque-speed plane: the region the motor allows (the diamond
    ``|tau| <= K1 - K2 |qdot|`` of the linear model, the rectangle of the box model), and the
    path ``(qdot(t), tau(t))`` of the starting trajectory (before) and of the final one
    (after; torques from the nonlinear dynamics).
``joints``
    Joint angles (deg) and rates (deg/s) against time, before and after optimisation, with
    the joint ranges and speed limits shaded where they are finite (the seed's figs. 7-11).
    A limit far outside the motion is not drawn to scale but named in the panel.
``path3d``
    The path of the payload frame in 3-D, before and after, with the arm drawn at the start
    and goal configurations, and the path seen from above and from the side, to scale
    (fig. 12).  Needs the robot model: the ``robot`` argument, or one rebuilt from
    ``result.task["robot"]``; when neither works the figure is skipped with a warning.
``payload_history``
    The payload against the ILP iteration: the current iterate's payload after each LP,
    accepted steps marked, rejected ones at their trial payload, what each LP predicted, the
    before-optimisation payload as a line; below, the trust radius, the step taken and (in
    the restoration phase) the limit violation; beside, the status and the verification
    outcome: correction torques, limit use at the nodes and on the dense grid, forward
    simulation (fig. 13).
``torque_iterations``
    One joint's torque at up to five accepted iterates spread over the run (iteration 0 is
    the starting trajectory), over the limit envelope of the final motion (fig. 6).  Default
    joint: the one whose torque limits are most used on average along the final motion.

Units: SI (s, N m, rad/s in the torque-speed plane), except angles and rates against time
in degrees; prismatic joints in m, m/s and N.  Without the robot model every joint is taken
as revolute.

matplotlib is imported only when a figure is drawn (install it with
``pip install loadcap[plot]``).  Figures are drawn with matplotlib's object interface on an
Agg canvas, without pyplot: nothing global (backend, open figures) changes in the caller's
session.
"""

from __future__ import annotations

import math
import textwrap
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError, LoadcapError
from .limits.base import row_use

#: Figure names, in the order :func:`plot_result` writes them (file ``<name>.<format>``).
FIGURES = (
    "torques",
    "torque_speed",
    "joints",
    "path3d",
    "payload_history",
    "torque_iterations",
)

#: File formats :func:`plot_result` accepts.
FORMATS = ("png", "svg", "pdf")

_DPI = 150
_DENSE = 10  # points per node interval for curves drawn between nodes

_BEFORE = dict(color="0.45", ls="--", lw=1.4)
_AFTER = "C0"
_CHECK = "C1"
_LIMIT_FILL = dict(color="tab:green", alpha=0.14, lw=0)
_LIMIT_EDGE = dict(color="tab:green", lw=1.0)
_FORBIDDEN = dict(color="tab:red", alpha=0.10, lw=0)


class PlottingUnavailable(LoadcapError, ImportError):
    """matplotlib is not installed (``pip install loadcap[plot]``)."""


def _matplotlib():
    """``(Figure, FigureCanvasAgg)``, or :class:`PlottingUnavailable`."""
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise PlottingUnavailable(
            f"plotting needs matplotlib ({exc}); install it with: pip install loadcap[plot]"
        ) from None
    return Figure, FigureCanvasAgg


# --------------------------------------------------------------------------------------
# what the figures share
# --------------------------------------------------------------------------------------


@dataclass
class _Motion:
    """A trajectory at the nodes, and between them as its scheme implies."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray | None
    dense_t: np.ndarray
    dense_q: np.ndarray
    dense_v: np.ndarray
    payload_kg: float


def _scheme_named(name: str):
    """The :class:`~loadcap.schemes.Scheme` a result names; the trapezoid when it names none
    this version knows (an older or hand-made file)."""
    from .schemes import TRAPEZOID, get_scheme

    try:
        return get_scheme(name)
    except InputError:
        return TRAPEZOID


def _motion(data: dict, tau, scheme, payload_kg: float) -> _Motion | None:
    from .trajectory import Trajectory

    try:
        t = np.asarray(data["t"], dtype=float).reshape(-1)
        q = np.atleast_2d(np.asarray(data["q"], dtype=float))
        v = np.atleast_2d(np.asarray(data["v"], dtype=float))
        a = np.atleast_2d(np.asarray(data["a"], dtype=float))
    except (KeyError, TypeError, ValueError):
        return None
    if t.size < 2 or q.shape != (t.size, q.shape[1]) or v.shape != q.shape or a.shape != q.shape:
        return None
    tau = None if tau is None else np.asarray(tau, dtype=float)
    if tau is not None and tau.shape != q.shape:
        tau = None
    dense = Trajectory(t, q, v, a, scheme.name).dense(_DENSE)
    return _Motion(t, q, v, tau, dense.t, dense.q, dense.v, payload_kg)


@dataclass
class _Context:
    result: object
    n: int
    names: list
    prismatic: np.ndarray
    actuators: object  # ActuatorModel or None
    robot: object  # Robot or None
    robot_problem: str
    scheme: object  # Scheme
    final: _Motion
    initial: _Motion | None

    @property
    def after_label(self) -> str:
        if self.result.status == "infeasible":
            return "returned trajectory (no feasible motion found)"
        return "after optimisation"

    def torque_unit(self, i: int) -> str:
        return "N" if self.prismatic[i] else "N m"

    def headline(self) -> str:
        r = self.result
        name = (r.task or {}).get("name", "")
        return (
            f"{name + ': ' if name else ''}payload {_kg(r.payload_kg)} "
            f"(before optimisation {_kg(r.payload_before_kg)}), status {r.status}"
        )

    def envelope(self, motion: _Motion) -> tuple[np.ndarray, np.ndarray] | None:
        """Torque bounds ``(lower, upper)`` on ``motion``'s dense grid, NaN where empty."""
        if self.actuators is None:
            return None
        lo, hi = self.actuators.torque_bounds(motion.dense_v)
        lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
        bad = ~(np.isfinite(lo) & np.isfinite(hi) & (lo <= hi))
        lo[bad] = np.nan
        hi[bad] = np.nan
        return lo, hi


def _kg(x) -> str:
    return f"{x:.2f} kg" if x is not None and math.isfinite(x) else "n/a"


def _load_robot_of(result):
    """The robot of ``result.task``, or ``(None, why)``."""
    from .robot import load_robot

    entry = (result.task or {}).get("robot") or {}
    source = entry.get("urdf") or entry.get("name")
    if not source:
        return None, "the result's task names no robot (task.robot.urdf or task.robot.name)"
    try:
        robot = load_robot(source, entry.get("payload_frame"), entry.get("locked_joints"))
    except Exception as exc:  # any failure only costs the 3-D figure
        return None, f"cannot rebuild robot {source!r}: {exc}"
    return robot, ""


def _context(result, robot) -> _Context:
    from .actuators import actuators_from_dict

    q = np.atleast_2d(np.asarray(result.q, dtype=float))
    n = q.shape[1]
    names = list(result.joint_names or [])
    if len(names) != n:
        names = [f"joint {i + 1}" for i in range(n)]
    task = result.task or {}
    problem = ""
    if robot is None:
        robot, problem = _load_robot_of(result)
    if robot is not None and robot.nv != n:
        problem = f"robot {robot.name!r} has {robot.nv} joints, the result {n}"
        robot = None
    prismatic = np.zeros(n, dtype=bool)
    if robot is not None:
        prismatic = np.array([k == "prismatic" for k in robot.joint_kinds])
    initial = result.initial or {}
    try:
        actuators = actuators_from_dict(task["actuators"])
        if actuators.n != n:
            raise InputError(f"the actuators describe {actuators.n} joints, the result {n}")
    except (KeyError, TypeError, LoadcapError) as exc:
        actuators = None
        warnings.warn(
            f"the result's task has no usable actuator model ({exc}): no limits drawn",
            stacklevel=3,
        )
    scheme = _scheme_named((task.get("solver") or {}).get("scheme") or initial.get("scheme", ""))
    final = _motion(
        {"t": result.t, "q": result.q, "v": result.v, "a": result.a},
        result.tau_check,
        scheme,
        result.payload_kg,
    )
    if final is None:
        raise InputError("result: the final trajectory (t, q, v, a) is missing or malformed")
    initial = _motion(initial, initial.get("tau"), scheme, result.payload_before_kg)
    return _Context(result, n, names, prismatic, actuators, robot, problem, scheme, final, initial)


def _new_figure(Figure, width: float, height: float):
    return Figure(figsize=(width, height), layout="constrained")


def _placeholder(fig, title: str, text: str) -> None:
    ax = fig.subplots()
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=12, wrap=True)
    fig.suptitle(title)


def _legend_entries(axes) -> tuple[list, list]:
    """Handles and labels of all ``axes``, each label once (first occurrence)."""
    handles, labels = [], []
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    return handles, labels


def _angle_scale(ctx: _Context, i: int) -> tuple[float, str, str]:
    """Factor to display joint ``i``'s position, its unit and its rate's unit."""
    if ctx.prismatic[i]:
        return 1.0, "m", "m/s"
    return 180.0 / math.pi, "deg", "deg/s"


# --------------------------------------------------------------------------------------
# 1. torques against time
# --------------------------------------------------------------------------------------


def _draw_envelope(ax, t, lower, upper, label: str) -> None:
    """Shade the allowed torques ``lower .. upper`` (NaN: none) against time ``t``."""
    ax.fill_between(t, lower, upper, label=label, **_LIMIT_FILL)
    ax.plot(t, upper, label="limit along the motion", **_LIMIT_EDGE)
    ax.plot(t, lower, **_LIMIT_EDGE)
    # beyond the speed limit no torque is allowed at all: shade each such run of samples
    # out to its neighbours, which the band above leaves blank
    empty = np.concatenate([[False], ~np.isfinite(lower), [False]])
    starts = np.flatnonzero(~empty[:-1] & empty[1:])
    ends = np.flatnonzero(empty[:-1] & ~empty[1:]) - 1
    for rank, (a, b) in enumerate(zip(starts, ends, strict=True)):
        ax.axvspan(
            t[max(a - 1, 0)],
            t[min(b + 1, t.size - 1)],
            label="speed beyond the actuator's limit" if rank == 0 else None,
            **_FORBIDDEN,
        )


def _fig_torques(ctx: _Context, Figure):
    r, fin = ctx.result, ctx.final
    fig = _new_figure(Figure, 9.5, 1.3 + 2.3 * ctx.n)
    axes = fig.subplots(ctx.n, 1, sharex=True, squeeze=False)[:, 0]
    tau = np.asarray(r.tau, dtype=float)
    tau_ok = tau.shape == fin.q.shape
    env = ctx.envelope(fin)
    step = "steps-post" if ctx.scheme.holds_torque else "default"
    for i, ax in enumerate(axes):
        if env is not None:
            _draw_envelope(ax, fin.dense_t, env[0][:, i], env[1][:, i], "allowed by the actuator")
        if tau_ok:
            ax.plot(fin.t, tau[:, i], color=_AFTER, lw=1.8, drawstyle=step, label="LP torque")
        if fin.tau is not None:
            ax.plot(
                fin.t,
                fin.tau[:, i],
                ls="none",
                marker="o",
                ms=4,
                mfc="none",
                color=_CHECK,
                label="correction torque (RNEA on the final motion)",
            )
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(f"{ctx.names[i]}\ntorque ({ctx.torque_unit(i)})")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(fin.t[0], fin.t[-1])
    handles, labels = _legend_entries(axes)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)), fontsize=8)
    corr = (r.verification or {}).get("correction_max")
    extra = (
        f"\nlargest |LP - correction| torque: {100 * corr:.3g} % of the limit"
        if corr is not None
        else ""
    )
    fig.suptitle(f"Joint torques against time\n{ctx.headline()}{extra}", fontsize=11)
    return fig


# --------------------------------------------------------------------------------------
# 2. torque-speed plane
# --------------------------------------------------------------------------------------


def _allowed_region(actuators, i: int, n: int):
    """Closed outline ``(qdot, tau)`` of joint ``i``'s allowed torque-speed region."""
    speed = float(actuators.speed_limits[i])
    if not math.isfinite(speed) or speed <= 0:
        return None
    qd = np.linspace(-speed, speed, 401)
    grid = np.zeros((qd.size, n))
    grid[:, i] = qd
    lo, hi = actuators.torque_bounds(grid)
    lo, hi = lo[:, i], hi[:, i]
    ok = np.isfinite(lo) & np.isfinite(hi) & (lo <= hi)
    qd, lo, hi = qd[ok], lo[ok], hi[ok]
    if qd.size < 2:
        return None
    x = np.concatenate([qd, qd[::-1], qd[:1]])
    y = np.concatenate([hi, lo[::-1], hi[:1]])
    return x, y


def _fig_torque_speed(ctx: _Context, Figure):
    cols = min(ctx.n, 3)
    rows = math.ceil(ctx.n / cols)
    fig = _new_figure(Figure, 4.4 * cols, 1.2 + 3.9 * rows)
    axes = fig.subplots(rows, cols, squeeze=False).reshape(-1)
    act = ctx.actuators
    kind = getattr(act, "kind", "")
    region = {
        "linear": r"motor characteristic $|\tau| \leq K_1 - K_2|\dot q|$",
        "box": r"box limits $|\tau| \leq$ effort, $|\dot q| \leq$ velocity",
    }.get(kind, "actuator limits")
    ini, fin = ctx.initial, ctx.final
    for i, ax in enumerate(axes[: ctx.n]):
        outline = None if act is None else _allowed_region(act, i, ctx.n)
        if outline is not None:
            ax.fill(*outline, label=region, **_LIMIT_FILL)
            ax.plot(*outline, **_LIMIT_EDGE)
        if ini is not None and ini.tau is not None:
            ax.plot(
                ini.v[:, i],
                ini.tau[:, i],
                marker=".",
                ms=4,
                label=f"before (starting trajectory, {_kg(ini.payload_kg)})",
                **_BEFORE,
            )
        if fin.tau is not None:
            ax.plot(
                fin.v[:, i],
                fin.tau[:, i],
                color=_AFTER,
                lw=1.6,
                marker=".",
                ms=5,
                label=f"{ctx.after_label} ({_kg(fin.payload_kg)})",
            )
            ax.plot(fin.v[0, i], fin.tau[0, i], "k^", ms=7, label="start (after)")
            ax.plot(fin.v[-1, i], fin.tau[-1, i], "ks", ms=6, mfc="none", label="end (after)")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.axvline(0.0, color="0.6", lw=0.6)
        rate = "m/s" if ctx.prismatic[i] else "rad/s"
        ax.set_xlabel(rf"joint rate $\dot q$ ({rate})")
        ax.set_ylabel(rf"torque $\tau$ ({ctx.torque_unit(i)})")
        ax.set_title(ctx.names[i])
        ax.grid(alpha=0.3)
    for ax in axes[ctx.n :]:
        ax.set_axis_off()
    handles, labels = _legend_entries(axes)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(3, len(labels)), fontsize=8)
    fig.suptitle(f"Torque-speed plane\n{ctx.headline()}", fontsize=11)
    return fig


# --------------------------------------------------------------------------------------
# 3. joint angles and rates against time
# --------------------------------------------------------------------------------------


def _limited_view(ax, values, lower, upper, minimum_span, unit):
    """Y limits: the data, and each finite limit near enough to matter (shaded beyond).

    A limit farther than the data's own span from the data is not drawn to scale (it would
    squash the curves) but named above the panel.
    """
    data = np.concatenate([np.asarray(x, dtype=float).reshape(-1) for x in values])
    data = data[np.isfinite(data)]
    lo, hi = (float(data.min()), float(data.max())) if data.size else (0.0, 0.0)
    span = max(hi - lo, minimum_span)
    mid = 0.5 * (lo + hi)
    lo, hi = min(lo, mid - span / 2), max(hi, mid + span / 2)
    view_lo, view_hi = lo, hi
    far = []
    for limit, side in ((lower, -1), (upper, 1)):
        if limit is None or not math.isfinite(limit):
            continue
        distance = (limit - hi) if side > 0 else (lo - limit)
        if distance <= span:
            if side > 0:
                view_hi = max(view_hi, limit)
            else:
                view_lo = min(view_lo, limit)
        else:
            far.append(f"{'max' if side > 0 else 'min'} {limit:.4g} {unit}")
    pad = 0.08 * (view_hi - view_lo)
    view_lo, view_hi = view_lo - pad, view_hi + pad
    big = 10 * (view_hi - view_lo) + abs(view_lo) + abs(view_hi)
    if lower is not None and math.isfinite(lower) and lower >= view_lo:
        ax.axhspan(lower - big, lower, **_FORBIDDEN)
        ax.axhline(lower, color="tab:red", lw=0.9)
    if upper is not None and math.isfinite(upper) and upper <= view_hi:
        ax.axhspan(upper, upper + big, **_FORBIDDEN)
        ax.axhline(upper, color="tab:red", lw=0.9)
    if far:
        ax.text(
            1.0,
            1.01,
            "off scale: limit " + ", ".join(far),
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="tab:red",
        )
    ax.set_ylim(view_lo, view_hi)


def _fig_joints(ctx: _Context, Figure):
    from matplotlib.patches import Patch

    ini, fin = ctx.initial, ctx.final
    fig = _new_figure(Figure, 11.0, 1.3 + 2.2 * ctx.n)
    axes = fig.subplots(ctx.n, 2, sharex=True, squeeze=False)
    limits = ctx.robot.limits if ctx.robot is not None else None
    speeds = ctx.actuators.speed_limits if ctx.actuators is not None else None
    for i in range(ctx.n):
        scale, unit, rate_unit = _angle_scale(ctx, i)
        for col, (attr, dense_attr, u) in enumerate(
            (("q", "dense_q", unit), ("v", "dense_v", rate_unit))
        ):
            ax = axes[i, col]
            shown = []
            if ini is not None:
                y = getattr(ini, dense_attr)[:, i] * scale
                ax.plot(ini.dense_t, y, label="before (starting trajectory)", **_BEFORE)
                shown.append(y)
            y = getattr(fin, dense_attr)[:, i] * scale
            ax.plot(fin.dense_t, y, color=_AFTER, lw=1.8, label=ctx.after_label)
            ax.plot(fin.t, getattr(fin, attr)[:, i] * scale, ".", color=_AFTER, ms=3)
            shown.append(y)
            if col == 0:
                lower = limits.lower[i] * scale if limits is not None else None
                upper = limits.upper[i] * scale if limits is not None else None
                ax.set_ylabel(
                    f"{ctx.names[i]}\nangle ({u})"
                    if not ctx.prismatic[i]
                    else f"{ctx.names[i]}\nposition ({u})"
                )
            else:
                s = speeds[i] * scale if speeds is not None else None
                lower, upper = (-s, s) if s is not None else (None, None)
                ax.set_ylabel(f"rate ({u})")
            _limited_view(ax, shown, lower, upper, 1.0 if not ctx.prismatic[i] else 0.01, u)
            ax.grid(alpha=0.3)
    for col in range(2):
        axes[-1, col].set_xlabel("time (s)")
        axes[-1, col].set_xlim(fin.t[0], fin.t[-1])
    handles, labels = _legend_entries(axes[0, 0])
    handles.append(Patch(**_FORBIDDEN))
    what = "joint range" if limits is not None else "no joint ranges (robot model unavailable)"
    speed_what = {"linear": "no-load speed", "box": "velocity limit"}.get(
        getattr(ctx.actuators, "kind", ""), "speed limit"
    )
    labels.append(f"beyond the {what} / {speed_what}")
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=8)
    fig.suptitle(
        f"Joint angles and rates, before and after optimisation\n{ctx.headline()}", fontsize=11
    )
    return fig


# --------------------------------------------------------------------------------------
# 4. end-effector path in 3-D
# --------------------------------------------------------------------------------------


def _skeleton(robot, theta) -> np.ndarray | None:
    """Points base, each joint, payload frame ``(n + 2, 3)`` at ``theta``; None on failure."""
    try:
        points = [np.zeros(3)]
        points += [robot.frame_position(theta, frame=name) for name in robot.joint_names]
        points.append(robot.frame_position(theta))
    except LoadcapError:
        return None
    return np.array(points)


def _equal_view(ax, points: np.ndarray) -> None:
    """Equal scales on the 3-D ``ax`` around ``points`` ``(N, 3)``."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    half = 0.55 * max(float(np.ptp(points, axis=0).max()), 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def _fig_path3d(ctx: _Context, Figure):
    robot, ini, fin = ctx.robot, ctx.initial, ctx.final
    fig = _new_figure(Figure, 13.0, 7.5)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.5, 1.0))
    ax = fig.add_subplot(grid[:, 0], projection="3d")
    top = fig.add_subplot(grid[0, 1])
    side = fig.add_subplot(grid[1, 1])
    paths = []
    for motion, label, style in (
        (ini, "before (starting trajectory)", _BEFORE),
        (fin, ctx.after_label, dict(color=_AFTER, lw=2.0)),
    ):
        if motion is None:
            continue
        path = np.array([robot.frame_position(q) for q in motion.dense_q])
        ax.plot(path[:, 0], path[:, 1], path[:, 2], label=label, **style)
        top.plot(path[:, 0], path[:, 1], **style)
        side.plot(path[:, 0], path[:, 2], **style)
        paths.append(path)
    arm = []
    for theta, label, colour in (
        (fin.q[0], "arm at the start", "0.25"),
        (fin.q[-1], "arm at the goal", "tab:purple"),
    ):
        bones = _skeleton(robot, theta)
        if bones is not None:
            style = dict(color=colour, marker="o", ms=4, lw=2.5, alpha=0.6)
            ax.plot(bones[:, 0], bones[:, 1], bones[:, 2], label=label, **style)
            arm.append(bones)
    ends = np.array([robot.frame_position(fin.q[0]), robot.frame_position(fin.q[-1])])
    for axis, cols in ((ax, (0, 1, 2)), (top, (0, 1)), (side, (0, 2))):
        coords = [ends[:, c] for c in cols]
        axis.plot(*[c[:1] for c in coords], "k^", ms=8, label="start" if axis is ax else None)
        axis.plot(
            *[c[1:] for c in coords],
            "s",
            color="tab:red",
            ms=7,
            label="goal" if axis is ax else None,
        )
    _equal_view(ax, np.vstack(paths + arm + [ends]))
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("3-D view, with the arm at the start and goal", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    near = np.vstack(paths + [ends])
    for axis, cols, title, (xl, yl) in (
        (top, [0, 1], "path seen from above (x-y)", ("x (m)", "y (m)")),
        (side, [0, 2], "path seen from the side (x-z)", ("x (m)", "z (m)")),
    ):
        # to scale, but a flat path still gets a panel a quarter as tall as it is wide
        pts = near[:, cols]
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        span = np.ptp(pts, axis=0)
        span = np.maximum(span, max(0.25 * float(span.max()), 1e-3)) * 1.16
        axis.set_xlim(centre[0] - span[0] / 2, centre[0] + span[0] / 2)
        axis.set_ylim(centre[1] - span[1] / 2, centre[1] + span[1] / 2)
        axis.set_aspect("equal", adjustable="box")
        axis.set_xlabel(xl)
        axis.set_ylabel(yl)
        axis.set_title(title, fontsize=10)
        axis.grid(alpha=0.3)
    fig.suptitle(
        f"Path of the payload frame {robot.payload_frame!r}, before and after optimisation\n"
        f"{ctx.headline()}",
        fontsize=11,
    )
    return fig


# --------------------------------------------------------------------------------------
# 5. payload against iteration
# --------------------------------------------------------------------------------------


def _verification_text(ctx: _Context) -> str:
    r = ctx.result
    v = r.verification or {}
    lines = [f"status: {r.status}"]
    reasons = v.get("reasons") or []
    if r.message and not any(reason in r.message for reason in reasons):
        lines += textwrap.wrap(r.message, 44, initial_indent="  ", subsequent_indent="  ")
    lines += [
        f"payload: {_kg(r.payload_kg)}",
        f"before optimisation: {_kg(r.payload_before_kg)}",
        f"LPs solved: {len(r.history)}",
        "",
    ]
    if not v:
        lines.append("verification: not run")
        return "\n".join(lines)
    tol = v.get("tolerances") or {}
    lines.append("verification: " + ("passed" if v.get("passed") else "FAILED"))
    corr = v.get("correction_max")
    if corr is not None:
        t = tol.get("correction")
        lines.append(
            f"  correction torque: {100 * corr:.3g} % of limit"
            + (f" (tol. {100 * t:.3g} %)" if t is not None else "")
        )
    if v.get("correction_rl_max") is not None:
        lines.append(f"  same, Rodrigues-Lagrange: {100 * v['correction_rl_max']:.3g} %")
    if v.get("node_use_max") is not None:
        lines.append(f"  limit use at the nodes: {v['node_use_max']:.4f}")
    if v.get("dense_use_max") is not None:
        t = tol.get("dense")
        lines.append(
            f"  limit use, {v.get('dense_factor', '?')}x denser grid: {v['dense_use_max']:.4f}"
            + (f" (max {1 + t:.4g})" if t is not None else "")
        )
        worst = v.get("dense_worst") or {}
        if worst:
            lines.append(
                f"    worst: {worst.get('joint', '?')}, t = {worst.get('t_s', math.nan):.3g} s"
            )
    sim = v.get("simulation") or {}
    if sim.get("position_defect_max") is not None:
        lines.append(
            f"  shooting defects (of the motion):\n    position {sim['position_defect_max']:.2e}, "
            f"rate {sim['velocity_defect_max']:.2e}"
        )
    if sim.get("terminal_position_error") is not None:  # results written before
        lines.append(
            f"  forward simulation, terminal error:\n    {sim['terminal_position_error']:.3g} rad, "
            f"{sim['terminal_velocity_error']:.3g} rad/s"
        )
    for reason in reasons:
        lines += textwrap.wrap("FAILED: " + reason, 44, subsequent_indent="  ")
    return "\n".join(lines)


def _num(x) -> float:
    return math.nan if x is None else float(x)


def _history_panels(ctx: _Context, hist: list, ax, ax_tr) -> None:
    """Markers per LP on ``ax`` (payload) and the trust region on ``ax_tr``."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    solver = (ctx.result.task or {}).get("solver") or {}
    it = np.array([h.get("iteration", k + 1) for k, h in enumerate(hist)], dtype=float)
    kept = np.array([_num(h.get("payload_kg")) for h in hist])
    accepted = np.array([bool(h.get("accepted")) for h in hist], dtype=bool)
    restore = np.array([h.get("phase") == "restore" for h in hist], dtype=bool)
    predicted = np.array([_num(h.get("predicted")) for h in hist])
    actual = np.array([_num(h.get("actual")) for h in hist])
    # the payload of the iterate each LP started from; with a hard terminal the merit of
    # the payload phase is the payload, so the trial's payload is that plus the actual gain
    start = np.concatenate([[_num(ctx.result.payload_before_kg)], kept[:-1]])
    merit_is_payload = ~restore & (solver.get("terminal", "hard") == "hard")
    trial = np.where(merit_is_payload, start + actual, np.nan)
    model = np.where(merit_is_payload, start + predicted, np.nan)
    ax.plot(it[accepted], kept[accepted], "o", color="tab:green", ms=6, label="accepted step")
    shown = ~accepted & np.isfinite(trial)
    if shown.any():
        ax.plot(
            it[shown],
            trial[shown],
            "x",
            color="tab:red",
            ms=8,
            mew=2,
            label="rejected step (its trial payload)",
        )
    failed = ~accepted & ~np.isfinite(actual)
    if failed.any():
        ax.plot(
            it[failed],
            kept[failed],
            "X",
            color="k",
            ms=7,
            mfc="none",
            label="LP failed (no step)",
        )
    if np.isfinite(model).any():
        ax.plot(
            it,
            model,
            "_",
            color="0.2",
            ms=11,
            mew=1.5,
            label="payload the LP predicted",
        )
    for axis in (ax, ax_tr):
        for rank, j in enumerate(np.flatnonzero(restore)):
            axis.axvspan(
                it[j] - 0.5,
                it[j] + 0.5,
                color="tab:orange",
                alpha=0.12,
                lw=0,
                label="restoration phase (seeking a motion feasible at zero payload)"
                if rank == 0 and axis is ax
                else None,
            )
    # a record holds the radius after its LP's update, but a failed LP's record holds the
    # radius that LP used (and the next one is then unknown here)
    recorded = np.array([_num(h.get("trust_radius")) for h in hist])
    radius = np.concatenate([[_num(solver.get("initial_trust_radius"))], recorded[:-1]])
    radius[failed] = recorded[failed]
    radius[1:][failed[:-1] & ~failed[1:]] = np.nan
    step = np.array([_num(h.get("step")) for h in hist])
    violation = np.array([_num(h.get("violation")) for h in hist])
    ok = np.isfinite(radius) & (radius > 0)
    ax_tr.step(it[ok], radius[ok], where="mid", color="0.3", lw=1.2, label="trust radius of the LP")
    ok = np.isfinite(step) & (step > 0)
    ax_tr.plot(it[ok], step[ok], "d", color="tab:blue", ms=4, label="step taken (scaled)")
    ok = np.isfinite(violation) & (violation > 0)
    if ok.any():
        ax_tr.plot(
            it[ok],
            violation[ok],
            "v",
            color="tab:orange",
            ms=5,
            label="limit violation of the trial (excess use; restoration: mean at m = 0)",
        )
    ax_tr.set_yscale("log")
    low, high = ax_tr.get_ylim()
    if high < 100 * low:  # within two decades: label 1, 2, 4 of each
        ax_tr.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 4.0)))
    else:
        ax_tr.yaxis.set_major_locator(LogLocator(numticks=8))
    ax_tr.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
    ax_tr.yaxis.set_minor_formatter(NullFormatter())
    ax_tr.legend(fontsize=7, loc="best")


def _fig_payload_history(ctx: _Context, Figure):
    r = ctx.result
    fig = _new_figure(Figure, 12.5, 6.8)
    grid = fig.add_gridspec(2, 2, width_ratios=(2.3, 1.0), height_ratios=(2.0, 1.0))
    ax = fig.add_subplot(grid[0, 0])
    ax_tr = fig.add_subplot(grid[1, 0], sharex=ax)
    ax_txt = fig.add_subplot(grid[:, 1])
    ax_txt.set_axis_off()
    ax_txt.text(
        0.0,
        1.0,
        _verification_text(ctx),
        va="top",
        ha="left",
        family="monospace",
        fontsize=8,
        transform=ax_txt.transAxes,
        bbox=dict(boxstyle="round", facecolor="0.96", edgecolor="0.7"),
    )
    hist = r.history or []
    before = r.payload_before_kg
    if before is not None and math.isfinite(before):
        ax.axhline(before, label=f"before optimisation: {_kg(before)}", **_BEFORE)
    if r.iterates:
        k = [d["iteration"] for d in r.iterates]
        m = [_num(d.get("payload_kg")) for d in r.iterates]
        k, m = k + [max(k[-1], len(hist))], m + [m[-1]]
        ax.step(k, m, where="post", color=_AFTER, lw=1.5, label="payload of the current iterate")
        ax.annotate(
            _kg(m[-1]),
            (k[-1], m[-1]),
            xytext=(0, 6),
            textcoords="offset points",
            ha="right",
            va="bottom",
            fontsize=9,
            color=_AFTER,
        )
    if hist:
        _history_panels(ctx, hist, ax, ax_tr)
    else:
        ax.text(0.5, 0.5, "no LP was solved", transform=ax.transAxes, ha="center", fontsize=12)
    ax.margins(y=0.1)
    low, high = ax.get_ylim()
    if high - low < 1.0:  # e.g. a restoration that never reached a payload
        ax.set_ylim(min(low, -0.05), max(high, 1.0))
    ax.set_ylabel("payload (kg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.tick_params(labelbottom=False)
    ax_tr.set_xlabel("ILP iteration (LP number)")
    ax_tr.set_ylabel("scaled (dimensionless)")
    ax_tr.grid(alpha=0.3, which="both")
    fig.suptitle(f"Payload against the ILP iteration\n{ctx.headline()}", fontsize=11)
    return fig


# --------------------------------------------------------------------------------------
# 6. one joint's torque over the iterations
# --------------------------------------------------------------------------------------


def _select_joint(ctx: _Context, joint) -> int:
    if joint is not None:
        if isinstance(joint, str):
            if joint not in ctx.names:
                raise InputError(f"torque_joint {joint!r}: the joints are {', '.join(ctx.names)}")
            return ctx.names.index(joint)
        j = int(joint)
        if not 0 <= j < ctx.n:
            raise InputError(f"torque_joint {joint}: expected 0 .. {ctx.n - 1}")
        return j
    fin = ctx.final
    if ctx.actuators is None or fin.tau is None:
        return ctx.n - 1
    # use of the rows that bound the torque (not the box model's pure speed rows)
    c_tau, c_v, rhs = ctx.actuators.inequalities()
    rows = row_use(c_tau, c_v, rhs, fin.tau, fin.v)  # (K, r, n)
    rows = np.where(c_tau != 0, rows, -np.inf)
    return int(np.argmax(rows.max(axis=1).mean(axis=0)))


def _spread(count: int, pick: int = 5) -> list[int]:
    """Up to ``pick`` indices of ``range(count)`` spread evenly, first and last included."""
    return sorted(set(np.linspace(0, count - 1, min(pick, count)).round().astype(int).tolist()))


def _fig_torque_iterations(ctx: _Context, Figure, j: int):
    from matplotlib import colormaps

    r, fin = ctx.result, ctx.final
    iterates = [d for d in (r.iterates or []) if d.get("tau") is not None]
    fig = _new_figure(Figure, 9.5, 5.2)
    title = f"Torque of {ctx.names[j]} over the ILP iterations\n{ctx.headline()}"
    if not iterates:
        _placeholder(fig, title, "no accepted iterate in this result")
        return fig
    ax = fig.subplots()
    env = ctx.envelope(fin)
    if env is not None:
        _draw_envelope(
            ax, fin.dense_t, env[0][:, j], env[1][:, j], "allowed along the final motion"
        )
    if ctx.actuators is not None:
        stall = ctx.actuators.torque_bounds(np.zeros(ctx.n))[1][j]
        ax.axhline(stall, color="tab:green", ls=":", lw=1.0, label="limit at rest")
        ax.axhline(-stall, color="tab:green", ls=":", lw=1.0)
    chosen = _spread(len(iterates))
    cmap = colormaps["viridis"]
    step = "steps-post" if ctx.scheme.holds_torque else "default"
    for rank, k in enumerate(chosen):
        d = iterates[k]
        tau = np.atleast_2d(np.asarray(d["tau"], dtype=float))
        t = fin.t if tau.shape[0] == fin.t.size else np.linspace(fin.t[0], fin.t[-1], tau.shape[0])
        last = k == len(iterates) - 1
        ax.plot(
            t,
            tau[:, j],
            color=cmap(0.85 * rank / max(1, len(chosen) - 1)),
            lw=2.2 if last else 1.3,
            drawstyle=step,
            label=f"iteration {d.get('iteration', k)}: {_kg(_num(d.get('payload_kg')))}"
            + (" (final)" if last else " (start)" if d.get("iteration") == 0 else ""),
        )
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"torque of {ctx.names[j]} ({ctx.torque_unit(j)})")
    ax.set_xlim(fin.t[0], fin.t[-1])
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="outside lower center", ncols=3)
    fig.suptitle(title, fontsize=11)
    return fig


# --------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------


def _formats(formats) -> list[str]:
    if isinstance(formats, str):
        formats = (formats,)
    out = []
    for f in formats:
        f = str(f).lower().lstrip(".")
        if f not in FORMATS:
            raise InputError(f"plot format {f!r} is not supported; use {', '.join(FORMATS)}")
        if f not in out:
            out.append(f)
    if not out:
        raise InputError(f"no plot format given; use one or more of {', '.join(FORMATS)}")
    return out


def plot_result(result, out_dir, formats=("png",), robot=None, *, torque_joint=None) -> list[Path]:
    """Write the figures of ``result`` into ``out_dir``.

    Parameters
    ----------
    result : PayloadResult
        Any result, including ``infeasible`` ones (figures without data say so).
    out_dir : str or path
        Directory, created when missing.
    formats : sequence of str
        Any of :data:`FORMATS`; one file per figure and format, ``<figure>.<format>``.
    robot : Robot, optional
        For ``path3d`` and the joint ranges; rebuilt from ``result.task["robot"]`` when None.
        If that fails, ``path3d`` is skipped with a warning.
    torque_joint : str or int, optional
        Joint of ``torque_iterations`` (name or index); default: the most used one.

    Returns
    -------
    list of Path
        The files written, figure by figure (in :data:`FIGURES` order), format by format.

    Raises
    ------
    PlottingUnavailable
        matplotlib is not installed (a :class:`~loadcap.errors.LoadcapError`).
    InputError
        Unknown format, ``out_dir`` is a file, a malformed result, unknown ``torque_joint``.
    """
    Figure, FigureCanvasAgg = _matplotlib()
    fmts = _formats(formats)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"plot directory {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    ctx = _context(result, robot)
    joint = _select_joint(ctx, torque_joint)
    if ctx.robot is None:
        warnings.warn(
            f"no robot model ({ctx.robot_problem}): figure path3d skipped, no joint ranges drawn",
            stacklevel=2,
        )
    builders = {
        "torques": _fig_torques,
        "torque_speed": _fig_torque_speed,
        "joints": _fig_joints,
        "path3d": _fig_path3d if ctx.robot is not None else None,
        "payload_history": _fig_payload_history,
        "torque_iterations": lambda c, F: _fig_torque_iterations(c, F, joint),
    }
    written = []
    for name in FIGURES:
        build = builders[name]
        if build is None:
            continue
        fig = build(ctx, Figure)
        FigureCanvasAgg(fig)
        try:
            for fmt in fmts:
                path = out / f"{name}.{fmt}"
                fig.savefig(path, dpi=_DPI)
                written.append(path)
        finally:
            fig.clear()
    return written
