"""The ``loadcap`` command line.

Subcommands
-----------
``loadcap solve TASK.toml [options]``
    Solve a task file; or, with no task file, the quick form::

        loadcap solve --robot ur5 --frame tool0 --start-deg=0,-100,100,-90,-90,0 \\
            --goal-deg=45,-80,80,-90,-90,0 --duration 1.0

    (``--urdf FILE`` instead of ``--robot NAME``; vectors comma-separated, one value per
    degree of freedom; write a vector that starts with a minus sign as ``--opt=-10,20``;
    ``--effort``, ``--velocity``, ``--lower-deg/--upper-deg`` replace the URDF's limits).
    Progress (one line per LP) goes to stderr, the summary to stdout.
``loadcap plot RESULT.json --out DIR [--svg]``
    Figures of a result file.
``loadcap size TASK.toml --payload KG [--per-joint [--weights W,...]]``
    Actuator sizing (:mod:`loadcap.sizing`): the smallest scale of the rated torques that
    carries the payload, its motion and verification; ``--per-joint``: then the per-joint
    peak torques minimising ``sum w_i T_i`` from that motion.  Exit 1 when not converged.
``loadcap robots``
    The example-robot-data names ``--robot`` and ``[robot] name`` accept; floating-base
    robots (refused) and loaders that name another robot's URDF are marked.
``loadcap show TASK.toml`` / ``loadcap show --robot NAME [--frame F] [--lock J=V]``
    The robot (joints, kinds, limits, frames) and the task as loadcap read it; with
    ``--robot NAME`` or ``--urdf FILE``, the robot alone (no task file needed).
``loadcap sweep duration|com-offset|goals TASK.toml [options]``
    A family of solves in parallel (:mod:`loadcap.sweeps`)::

        loadcap sweep duration TASK.toml --from 0.4 --to 2.0 --steps 17 [--payload KG]
        loadcap sweep com-offset TASK.toml --axis z --axis x --max 0.3 --steps 13
        loadcap sweep goals TASK.toml --grid x=0.3:0.6:7 --grid y=-0.2:0.2:5

    The table on stdout (``--out FILE.csv`` writes it as points finish; ``--resume``
    continues it), progress on stderr, the figure with ``--plot DIR``; a process pool by
    default, ``--workers N``, ``--dask-local N`` or ``--scheduler tcp://host:8786``.

Exit status
-----------
===  ==========================================================================
0    ``solve``: status ``converged`` (verified); ``sweep``: every point converged;
     other subcommands: done
1    ``solve``: a result that is not a success (``infeasible``, ``unverified``,
     ``max_iterations``, ``time_limit``, ``stalled``, ``lp_failure``,
     ``numerical_failure``, ``interrupted``); the summary is printed and ``--out``
     written all the same.
     ``sweep``: some point did not converge (its row says why); the table is printed
     and ``--out`` written all the same.
     ``plot``: plotting is not available (``loadcap.plots`` or matplotlib missing)
2    bad input: one line ``loadcap: error: <message>`` on stderr
3    a bug in loadcap: one line ``loadcap: internal error: ...`` (set
     ``LOADCAP_DEBUG=1`` for the traceback)
130  Ctrl-C before any result existed (nothing to write); ``sweep``: Ctrl-C (the
     finished points are in ``--out``)
===  ==========================================================================

SIGTERM (``timeout``, ``kill``, batch schedulers) is handled as Ctrl-C: a solve stops
with status ``interrupted`` (its message says SIGTERM), the summary printed and ``--out``
written, exit status 1; a sweep stops with the finished points in ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ._version import __version__
from .errors import InputError, LoadcapError

if TYPE_CHECKING:  # numpy is imported by the functions that use it (start-up time)
    import numpy as np

EXIT_OK = 0
EXIT_NOT_SUCCESS = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130

#: options that only make sense without a task file
_QUICK_OPTIONS = (
    ("robot", "--robot"),
    ("urdf", "--urdf"),
    ("frame", "--frame"),
    ("start_deg", "--start-deg"),
    ("start_rad", "--start-rad"),
    ("goal_deg", "--goal-deg"),
    ("goal_rad", "--goal-rad"),
    ("lock", "--lock"),
    ("stall_torque", "--stall-torque"),
    ("no_load_speed", "--no-load-speed"),
    ("effort", "--effort"),
    ("velocity", "--velocity"),
    ("lower_deg", "--lower-deg"),
    ("lower_rad", "--lower-rad"),
    ("upper_deg", "--upper-deg"),
    ("upper_rad", "--upper-rad"),
)


class _UsageError(Exception):
    """An argparse usage error, turned into one line and exit status 2."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no multi-line usage block)."""

    def error(self, message: str):  # noqa: D401 - argparse's name
        hint = ""
        if "expected one argument" in message:
            hint = " (write a vector starting with a minus sign as --option=-10,20)"
        elif "unrecognized arguments" in message and any(
            w.split("=")[0] in ("--start", "--goal") for w in message.split()
        ):
            hint = " (angles need a unit: --start-deg/--start-rad, --goal-deg/--goal-rad)"
        raise _UsageError(f"{message}{hint}; see '{self.prog} --help'")


# --------------------------------------------------------------------------------------
# parsing helpers
# --------------------------------------------------------------------------------------


def parse_vector(text: str, option: str) -> np.ndarray:
    """``"0,30,30"`` -> ``array([0., 30., 30.])``; a bad token names ``option`` and itself."""
    import numpy as np

    tokens = [tok.strip() for tok in str(text).split(",")]
    values = []
    for tok in tokens:
        try:
            value = float(tok)
        except ValueError:
            raise InputError(
                f"{option}: {tok!r} is not a number (give comma-separated numbers, e.g. "
                f"{option}=0,30,30)"
            ) from None
        if not math.isfinite(value):
            raise InputError(f"{option}: {tok!r} is not a finite number")
        values.append(value)
    return np.array(values)


def _per_joint(values: np.ndarray, robot, option: str) -> np.ndarray:
    if values.size != robot.nv:
        raise InputError(
            f"{option}: expected {robot.nv} values, one per joint "
            f"({', '.join(robot.joint_names)}), got {values.size}"
        )
    return values


def _angles(args, side: str, robot) -> np.ndarray:
    import numpy as np

    deg, rad = getattr(args, f"{side}_deg"), getattr(args, f"{side}_rad")
    if deg is None and rad is None:
        raise InputError(f"the quick form needs --{side}-deg or --{side}-rad")
    if rad is not None:
        return _per_joint(parse_vector(rad, f"--{side}-rad"), robot, f"--{side}-rad")
    values = _per_joint(parse_vector(deg, f"--{side}-deg"), robot, f"--{side}-deg")
    # prismatic coordinates are metres whatever the option's unit (as in task files)
    rotary = np.array([kind != "prismatic" for kind in robot.joint_kinds])
    return np.where(rotary, np.radians(values), values)


def _joint_values(text: str, robot, option: str) -> np.ndarray:
    """One value per joint, or one value for every joint."""
    import numpy as np

    values = parse_vector(text, option)
    if values.size == 1:
        return np.full(robot.nv, values[0])
    if values.size != robot.nv:
        raise InputError(
            f"{option}: expected {robot.nv} values, one per joint "
            f"({', '.join(robot.joint_names)}), or one for all, got {values.size}"
        )
    return values


def _positive(values: np.ndarray, robot, option: str) -> np.ndarray:
    import numpy as np

    bad = np.flatnonzero(values <= 0)
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{option}: the value of joint {robot.joint_names[i]!r} is {values[i]:g}; "
            "each must be positive"
        )
    return values


def _both_units(value: float, kind: str) -> str:
    """``0.174533 rad (10 deg)``; metres for a prismatic joint."""
    if kind == "prismatic":
        return f"{value:.6g} m"
    return f"{value:.6g} rad ({math.degrees(value):.6g} deg)"


def limit_overrides(args, robot) -> dict:
    """``load_robot`` keyword arguments of ``--effort``, ``--velocity`` and the range options
    (``--lower-deg/--lower-rad``, ``--upper-deg/--upper-rad``; the side left out keeps the
    URDF's range). Degrees are converted for revolute and continuous joints; prismatic
    joints take metres whatever the option's unit."""
    import numpy as np

    out: dict = {}
    if args.effort is not None:
        out["effort_limits"] = _positive(
            _joint_values(args.effort, robot, "--effort"), robot, "--effort"
        )
    if args.velocity is not None:
        out["velocity_limits"] = _positive(
            _joint_values(args.velocity, robot, "--velocity"), robot, "--velocity"
        )
    rotary = np.array([kind != "prismatic" for kind in robot.joint_kinds])
    sides = {}
    for side in ("lower", "upper"):
        deg, rad = getattr(args, f"{side}_deg"), getattr(args, f"{side}_rad")
        if rad is not None:
            sides[side] = _joint_values(rad, robot, f"--{side}-rad")
        elif deg is not None:
            values = _joint_values(deg, robot, f"--{side}-deg")
            sides[side] = np.where(rotary, np.radians(values), values)
    if sides:
        lower = sides.get("lower", robot.limits.lower)
        upper = sides.get("upper", robot.limits.upper)
        for i, name in enumerate(robot.joint_names):
            if not lower[i] < upper[i]:
                kind = robot.joint_kinds[i]
                raise InputError(
                    f"--lower/--upper: joint {name!r} would have the range "
                    f"[{_both_units(lower[i], kind)}, {_both_units(upper[i], kind)}]; the "
                    "lower end must be below the upper"
                )
        out["position_limits"] = (lower, upper)
    return out


def _settings_overrides(args: argparse.Namespace) -> dict:
    """The solver settings given on the command line (those left out keep the task's)."""
    return {
        key: value
        for key, value in (
            ("nodes", args.nodes),
            ("scheme", args.scheme),
            ("terminal", args.terminal),
            ("ends", args.ends),
            ("lp_solver", args.solver),
            ("max_iterations", args.max_iterations),
            ("time_limit_s", args.time_limit),
            ("starts", getattr(args, "starts", None)),  # solve only
        )
        if value is not None
    }


def _check_duration(value: float) -> None:
    from .task import MAX_DURATION_S

    if not (math.isfinite(value) and 0 < value <= MAX_DURATION_S):
        raise InputError(
            f"--duration: {value:g} s is not a motion time (a positive finite number of "
            f"seconds, at most {MAX_DURATION_S:g} s)"
        )


def parse_locks(items: Sequence[str] | None) -> dict[str, float]:
    """``["j1=0", "j2=0.5"]`` -> ``{"j1": 0.0, "j2": 0.5}`` (rad or m)."""
    locked: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--lock: expected NAME=VALUE (rad or m), got {item!r}")
        try:
            number = float(value)
        except ValueError:
            raise InputError(f"--lock {name}: {value.strip()!r} is not a number") from None
        if not math.isfinite(number):
            raise InputError(f"--lock {name}: {value.strip()!r} is not a finite number")
        if name in locked:
            raise InputError(f"--lock: joint {name!r} is given twice")
        locked[name] = number
    return locked


# --------------------------------------------------------------------------------------
# building the task
# --------------------------------------------------------------------------------------


def _not_a_urdf(path: str, command: str) -> None:
    """A URDF where a task file is expected: say how to use it instead."""
    if Path(path).suffix.lower() == ".urdf":
        how = {
            "solve": f"loadcap solve --urdf {path} --frame NAME --start-deg=... --goal-deg=... "
            "--duration S",
            "show": f"loadcap show --urdf {path}",
            "sweep": "a task file whose [robot] table has urdf = ...",
        }[command]
        raise InputError(
            f"{path} is a URDF, not a task file (TOML); use {how}"
            + ("" if command == "sweep" else " (or a task file with [robot] urdf = ...)")
        )


def _urdf_source(option: str) -> str:
    path = Path(option)
    if not path.is_file():
        raise InputError(f"--urdf: file {option!r} does not exist")
    return str(path)


def quick_task(args):
    """The :class:`~loadcap.task.Task` of the quick form's options."""
    from .actuators import BoxActuators, actuators_from_dict
    from .robot import load_robot
    from .task import Task

    source = args.robot if args.urdf is None else _urdf_source(args.urdf)
    locks = parse_locks(args.lock) or None
    robot = load_robot(source, args.frame, locks)
    limits = limit_overrides(args, robot)
    if limits:
        robot = load_robot(source, robot.payload_frame, locks, **limits)
    start = _angles(args, "start", robot)
    goal = _angles(args, "goal", robot)
    if args.duration is None:
        raise InputError("the quick form needs --duration (seconds)")
    _check_duration(args.duration)
    if args.stall_torque is None and args.no_load_speed is None:
        actuators = BoxActuators.from_robot(robot)
    else:
        table: dict = {"model": "linear"}
        for key, option in (
            ("stall_torque", "--stall-torque"),
            ("no_load_speed", "--no-load-speed"),
        ):
            text = getattr(args, key)
            if text is None:  # the other one comes from the URDF
                continue
            values = _positive(_per_joint(parse_vector(text, option), robot, option), robot, option)
            table[key] = values.tolist()
        actuators = actuators_from_dict(table, robot)
    return Task(
        robot=robot,
        actuators=actuators,
        start=start,
        goal=goal,
        duration=args.duration,
        name=robot.name,
        description=f"quick form: {robot.name}, payload at {robot.payload_frame!r}",
    )


def task_of(args):
    """The task of ``loadcap solve``: the task file or the quick form, settings applied."""
    from .lp import check_solver
    from .task import load_task

    quick = [opt for key, opt in _QUICK_OPTIONS if getattr(args, key) not in (None, [])]
    if args.task is not None:
        if args.robot is not None or args.urdf is not None:
            raise InputError(
                f"give either a task file ({args.task}) or --robot/--urdf (the quick form), "
                "not both"
            )
        if quick:
            verb = "belongs" if len(quick) == 1 else "belong"
            raise InputError(
                f"{', '.join(quick)} {verb} to the quick form; with a task file ({args.task}) "
                "edit the file instead"
            )
        _not_a_urdf(args.task, "solve")
        if not Path(args.task).exists() and Path(args.task).suffix.lower() != ".toml":
            raise InputError(
                f"task file {args.task!r} does not exist (for a robot by name, use "
                f"--robot {args.task})"
            )
        task = load_task(args.task)
    else:
        if args.robot is None and args.urdf is None:
            raise InputError("give a task file, or --robot NAME / --urdf FILE (the quick form)")
        task = quick_task(args)

    overrides = _settings_overrides(args)
    if args.task is not None and args.duration is not None:
        _check_duration(args.duration)
        overrides["duration"] = args.duration
    if overrides:
        task = task.with_settings(**overrides)  # validates every setting
    check_solver(task.settings.lp_solver)
    return task


# --------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------


def _err(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def progress_line(record, tolerance: float | None = None) -> str:
    """One line of progress for an :class:`~loadcap.ilp.IterationRecord`.

    The payload is the current iterate's. With ``tolerance`` (the settings'
    ``violation_tolerance``), an accepted iterate that exceeds a limit by more is marked: it
    is not a candidate answer, and the result reports the best iterate that met the limits.
    """

    def num(x, fmt):
        return "nan" if x is None or not math.isfinite(x) else format(x, fmt)

    over = (
        tolerance is not None
        and record.accepted
        and record.phase == "payload"
        and record.violation is not None
        and math.isfinite(record.violation)
        and record.violation > tolerance
    )
    return (
        f"iteration {record.iteration:3d} ({record.phase})  payload "
        f"{num(record.payload_kg, '10.4f')} kg  gain predicted {num(record.predicted, '+.4g')} "
        f"actual {num(record.actual, '+.4g')}  {'accepted' if record.accepted else 'rejected'}  "
        f"trust radius {num(record.trust_radius, '.3g')}  violation {num(record.violation, '.2g')}"
        + ("  (over the limits: not a candidate answer)" if over else "")
    )


def last_payload_note(last, result, tolerance: float) -> str:
    """A line saying why the summary's payload differs from the last progress line's, or ""
    when they agree (to the 4 decimals both print).

    The progress shows each LP's current iterate; the result is the best iterate that met
    every limit (within ``tolerance``), which the last iterate need not be.
    """
    if last is None or not math.isfinite(last.payload_kg):
        return ""
    if f"{last.payload_kg:.4f}" == f"{result.payload_kg:.4f}":
        return ""
    found = [e.get("iteration") for e in result.history if e.get("payload_kg") == result.payload_kg]
    where = f" (iteration {found[-1]})" if found and found[-1] is not None else ""
    why = (
        f"; the last iterate's limit violation {last.violation:.2g} exceeds the tolerance "
        f"{tolerance:.2g}"
        if last.violation is not None
        and math.isfinite(last.violation)
        and last.violation > tolerance
        else ""
    )
    return (
        f"the payload reported, {result.payload_kg:.4f} kg, is the best iterate that met every "
        f"limit{where}, not the last iterate's {last.payload_kg:.4f} kg{why}"
    )


def robot_lines(robot) -> str:
    """The robot a solve used: its name, the URDF file and the payload frame (stdout)."""
    line = f"{'robot:':17s}{robot.name} ({robot.urdf_path})"
    if robot.note:
        line += f"\n{'':17s}note: {robot.note}"
    return f"{line}\n{'payload frame:':17s}{robot.payload_frame}"


def solve_summary(task, result) -> str:
    """What ``loadcap solve`` prints on stdout: the robot, then the result's summary."""
    return f"{robot_lines(task.robot)}\n{result.summary()}"


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C's KeyboardInterrupt is (:func:`_terminate_as_interrupt`)."""


#: the signal numbers received while :func:`_terminate_as_interrupt` was active
_terminations: list[int] = []


def _on_terminate(signum, frame) -> None:
    _terminations.append(signum)
    # a terminal's Ctrl-C reaches the whole foreground process group, the workers of a
    # sweep included; SIGTERM reaches this process only: pass it on as SIGINT to our own
    # children so that their solves stop the way Ctrl-C stops them
    multiprocessing = sys.modules.get("multiprocessing")  # not imported: no children
    for child in multiprocessing.active_children() if multiprocessing else ():
        with contextlib.suppress(OSError, ValueError, TypeError):
            os.kill(child.pid, signal.SIGINT)
    raise Terminated


@contextlib.contextmanager
def _terminate_as_interrupt():
    """Treat SIGTERM (``timeout``, ``kill``, batch schedulers) as Ctrl-C while a command runs:
    a solve stops with status ``interrupted``, its summary printed and ``--out`` written; a
    sweep stops with the finished points written. The main thread only."""
    _terminations.clear()
    try:
        previous = signal.signal(signal.SIGTERM, _on_terminate)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _no_interrupt():
    """Hold Ctrl-C and SIGTERM off while the result file is written (the main thread only)."""
    held = (signal.SIGINT, signal.SIGTERM)
    try:
        previous = [signal.signal(sig, signal.SIG_IGN) for sig in held]
    except ValueError:  # not the main thread: nothing to hold off
        yield
        return
    try:
        yield
    finally:
        for sig, handler in zip(held, previous, strict=True):
            signal.signal(sig, handler)


def _usual_permissions(path: str) -> None:
    """Give the file the mode a plain ``open`` would (``to_json``'s temporary file is 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def _check_out_path(out: str | None) -> None:
    if out is None:
        return
    path = Path(out)
    if path.is_dir():
        raise InputError(f"--out: {out!r} is a directory; give a file name (result.json)")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--out: directory {str(parent)!r} does not exist")


def _check_plot_dir(directory: str | None, option: str) -> None:
    if directory is not None and Path(directory).exists() and not Path(directory).is_dir():
        raise InputError(f"{option}: {directory!r} exists and is not a directory")


def plot(result, directory: str, formats: tuple[str, ...]) -> bool:
    """Figures of ``result`` in ``directory``; False (and one line on stderr) without plots."""
    try:
        from .plots import plot_result
    except ImportError as exc:
        _err(f"loadcap: plotting is not available ({exc}); no figures written")
        return False
    Path(directory).mkdir(parents=True, exist_ok=True)
    try:
        plot_result(result, directory, formats=formats)
    except ImportError as exc:  # matplotlib itself is imported lazily by plot_result
        _err(f"loadcap: plotting is not available ({exc}); no figures written")
        return False
    return True


# --------------------------------------------------------------------------------------
# subcommands
# --------------------------------------------------------------------------------------


def cmd_solve(args) -> int:
    from .dynamics import hand_process

    if (getattr(args, "starts", None) or 1) <= 1:  # several starts solve in other processes
        hand_process.start_early()  # the cross-check's imports overlap ours (another core)
    from .solve import solve

    _check_out_path(args.out)
    _check_plot_dir(args.plot, "--plot")
    _check_view_path(args.view, "--view")
    task = task_of(args)
    tolerance = task.settings.violation_tolerance
    records: list = []

    def callback(record) -> None:
        records.append(record)
        _err(progress_line(record, tolerance))

    try:
        if task.settings.starts > 1:  # on a process pool: one line per start, not per LP
            from .multistart import solve_starts

            result = solve_starts(task, progress=None if args.quiet else _err)
        else:
            result = solve(task, callback=None if args.quiet else callback)
    except KeyboardInterrupt:
        # solve() turns Ctrl-C inside its loop into status "interrupted"; this one came
        # before the loop or during the verification, when no result exists yet
        _err("loadcap: interrupted before a result existed; nothing written")
        return EXIT_INTERRUPTED
    if _terminations and result.status == "interrupted":
        said = "interrupted by the user"
        result.message = (
            result.message.replace(said, "interrupted by SIGTERM")
            if said in result.message
            else f"{result.message} (SIGTERM)"
        )
    if args.out is not None:  # first, so that nothing after it can lose the result
        with _no_interrupt():
            try:
                result.to_json(args.out)
                _usual_permissions(args.out)
            except OSError as exc:
                print(solve_summary(task, result))
                raise InputError(f"--out: cannot write {args.out!r}: {exc.strerror}") from None
    print(solve_summary(task, result), flush=True)
    note = last_payload_note(records[-1] if records else None, result, tolerance)
    if note:
        _err(f"loadcap: note: {note}")
    if args.out is not None and not args.quiet:
        _err(f"result written to {args.out}")
    if args.plot is not None:
        plot(result, args.plot, ("png",))
    if args.view is not None:
        view(result, args.view)
    return EXIT_OK if result.success else EXIT_NOT_SUCCESS


def cmd_plot(args) -> int:
    from .result import PayloadResult

    _check_plot_dir(args.out, "--out")
    result = PayloadResult.from_json(args.result)
    formats = ("png", "svg") if args.svg else ("png",)
    return EXIT_OK if plot(result, args.out, formats) else EXIT_NOT_SUCCESS


def _check_view_path(path: str | None, option: str) -> None:
    if path is None:
        return
    if Path(path).is_dir():
        raise InputError(f"{option}: {path!r} is a directory; give a file name (motion.html)")
    parent = Path(path).parent if str(Path(path).parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{option}: directory {str(parent)!r} does not exist")


def view(result, path: str, meshes: bool = True) -> None:
    """Write the motion page of ``result`` (:func:`loadcap.view.write_html`); its warnings
    (missing meshes) as one line each on stderr."""
    import warnings

    from .view import write_html

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        write_html(result, path, meshes=meshes)
    for w in caught:
        _err(f"loadcap: warning: {_one_line(w.message)}")


def cmd_view(args) -> int:
    from .view import read_result

    _check_view_path(args.html, "--html")
    view(read_result(args.result), args.html, meshes=not args.shapes)
    return EXIT_OK


def cmd_robots(args) -> int:
    """The example-robot-data names, each marked when ``--robot NAME`` would not load it
    as named (a floating base, no URDF, a loader that names another robot's file)."""
    from .robot import example_robot, example_robot_names

    names = example_robot_names()
    width = max(map(len, names))
    floating = False
    for name in names:
        found = example_robot(name)
        if found.floating_base:
            floating = True
            mark = "floating base: refused (see below)"
        elif found.problem:
            mark = f"refused: {found.problem}"
        elif found.note:
            mark = f"loads {found.urdf_path.name} (its loader names another robot's URDF)"
        else:
            mark = ""
        print(f"{name:{width}s}  {mark}".rstrip())
    if floating:
        print(
            "\nfloating base: example-robot-data loads these robots with a free-flyer base, "
            "which loadcap (fixed-base serial arms) refuses by name; use a fixed-base variant "
            "(e.g. talos_arm for talos), or give the URDF with --urdf FILE: its root link is "
            "then fixed, and the joints off the arm must be locked (--lock NAME=VALUE; "
            "'loadcap show --urdf FILE' lists them)"
        )
    return EXIT_OK


def _fmt(values, unit: str = "") -> str:
    text = "[" + ", ".join(f"{float(x):.6g}" for x in values) + "]"
    return f"{text} {unit}".rstrip()


def describe_task(task) -> str:
    """A few lines: the task as loadcap read it (SI units, and degrees for angles)."""
    import numpy as np

    robot = task.robot
    rotary = np.array([kind != "prismatic" for kind in robot.joint_kinds])
    lines = [f"task {task.name!r}" + (f": {task.description}" if task.description else "")]
    lines.append(robot.summary())
    if robot.locked_joints:
        locked = ", ".join(f"{k} = {v:g}" for k, v in robot.locked_joints.items())
        lines.append(f"locked joints: {locked}")
    act = task.actuators.to_dict()
    lines.append(
        f"actuators: {act.pop('model')}, "
        + ", ".join(f"{key} {_fmt(values)}" for key, values in act.items())
    )
    for what in ("start", "goal"):
        q = getattr(task, what)
        unit = "deg" if rotary.all() else "deg (prismatic: m)"
        lines.append(
            f"{what + ':':16s}{_fmt(q, 'rad' if rotary.all() else 'rad (prismatic: m)')}"
            f"  = {_fmt(np.where(rotary, np.degrees(q), q))} {unit}"
        )
        v = getattr(task, f"{what}_velocity")
        if np.any(v != 0):
            lines.append(f"{what + ' velocity:':16s}{_fmt(v, 'rad/s (m/s)')}")
    lines.append(f"{'duration:':16s}{task.duration:g} s")
    payload = task.payload.to_dict()
    lines.append(
        f"payload:        centre of mass {_fmt(payload['com_offset_m'], 'm')} in "
        f"{robot.payload_frame!r}, unit inertia "
        f"{_fmt(np.asarray(payload['unit_inertia_m2']).reshape(-1), 'm^2')}"
    )
    lines.append("solver settings:")
    lines.extend(f"  {key} = {value}" for key, value in task.settings.to_dict().items())
    return "\n".join(lines)


def describe_robot(robot, unset: str = "") -> str:
    """The robot as loadcap read it: joints (type, range in rad and deg, velocity, effort),
    limit problems, locked joints, the frames of the moved chain and the payload frame
    (``unset``: why none was chosen by default)."""
    lines = [robot.summary(payload_frame=not unset)]
    if robot.locked_joints:
        locked = ", ".join(f"{k} = {v:g}" for k, v in robot.locked_joints.items())
        lines.append(f"locked joints: {locked}")
    lines.append(robot.frames_summary(payload_frame=not unset))
    if unset:
        lines.append(f"payload frame: none chosen ({unset})")
    return "\n".join(lines)


def cmd_show(args) -> int:
    from .robot import PayloadFrameUnset, load_robot
    from .task import load_task

    quick = [
        opt
        for key, opt in (
            ("robot", "--robot"),
            ("urdf", "--urdf"),
            ("frame", "--frame"),
            ("lock", "--lock"),
        )
        if getattr(args, key) not in (None, [])
    ]
    if args.task is not None:
        if quick:
            raise InputError(
                f"{', '.join(quick)}: give either a task file ({args.task}) or --robot/--urdf, "
                "not both"
            )
        _not_a_urdf(args.task, "show")
        print(describe_task(load_task(args.task)))
        return EXIT_OK
    if args.robot is None and args.urdf is None:
        raise InputError("show needs a task file, or --robot NAME / --urdf FILE")
    source = args.robot if args.robot is not None else _urdf_source(args.urdf)
    locks = parse_locks(args.lock) or None
    unset = ""
    try:
        robot = load_robot(source, args.frame, locks)
    except PayloadFrameUnset as exc:  # show the robot all the same: its frames are the answer
        robot = load_robot(source, exc.candidates[-1], locks)
        unset = str(exc)
    print(describe_robot(robot, unset))
    return EXIT_OK


# --------------------------------------------------------------------------------------
# loadcap sweep
# --------------------------------------------------------------------------------------


def parse_range(text: str, option: str) -> tuple[float, float, int]:
    """``"0.3:0.6:7"`` -> ``(0.3, 0.6, 7)``: from, to (inclusive) and number of points."""
    parts = str(text).split(":")
    if len(parts) != 3:
        raise InputError(f"{option}: expected FROM:TO:STEPS (e.g. 0.3:0.6:7), got {text!r}")
    low, high = (parse_vector(p, option)[0] for p in parts[:2])
    return low, high, _steps(parts[2], option)


def _steps(text, option: str) -> int:
    try:
        steps = int(str(text).strip())
    except ValueError:
        raise InputError(f"{option}: the number of steps {text!r} is not an integer") from None
    if steps < 1:
        raise InputError(f"{option}: the number of steps must be at least 1, got {steps}")
    return steps


def _values(low: float, high: float, steps: int, option: str) -> np.ndarray:
    import numpy as np

    if steps > 1 and not low < high:
        raise InputError(f"{option}: FROM ({low:g}) must be below TO ({high:g})")
    return np.linspace(low, high, steps) if steps > 1 else np.array([low])


def parse_goal_grid(items: Sequence[str], robot) -> dict[str, np.ndarray]:
    """``["x=0.3:0.6:7", "y=-0.2:0.2:5"]`` -> ``{"x": [...], "y": [...]}`` (m); a joint name
    takes degrees (metres for a prismatic joint), returned in rad (m)."""
    import numpy as np

    grid: dict[str, np.ndarray] = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--grid: expected NAME=FROM:TO:STEPS, got {item!r}")
        if name in grid:
            raise InputError(f"--grid: {name!r} is given twice")
        low, high, steps = parse_range(spec, f"--grid {name}")
        values = _values(low, high, steps, f"--grid {name}")
        if name not in ("x", "y", "z"):
            if name not in robot.joint_names:
                raise InputError(
                    f"--grid: {name!r} is neither x, y, z (m) nor a joint of {robot.name!r} "
                    f"({', '.join(robot.joint_names)}; degrees)"
                )
            if robot.joint_kinds[robot.joint_names.index(name)] != "prismatic":
                values = np.radians(values)
        grid[name] = values
    kinds = {name in ("x", "y", "z") for name in grid}
    if len(kinds) > 1:
        raise InputError("--grid: give Cartesian axes (x, y, z) or joints, not both")
    return grid


def _sweep_task(args):
    from .lp import check_solver
    from .task import load_task

    _not_a_urdf(args.task, "sweep")
    if not Path(args.task).exists() and Path(args.task).suffix.lower() != ".toml":
        raise InputError(f"task file {args.task!r} does not exist")
    task = load_task(args.task)
    overrides = _settings_overrides(args)
    if getattr(args, "duration", None) is not None:
        _check_duration(args.duration)
        overrides["duration"] = args.duration
    if overrides:
        task = task.with_settings(**overrides)
    check_solver(task.settings.lp_solver)
    return task


@contextlib.contextmanager
def _sweep_executor(args):
    """The executor of the options: a Dask client, or None (the runner's process pool)."""
    if args.scheduler is not None:
        from .sweeps.dask_ import connect

        with connect(args.scheduler) as client:
            yield client
    elif args.dask_local is not None:
        from .sweeps.dask_ import local_cluster

        with local_cluster(args.dask_local) as client:
            yield client
    else:
        yield None


def cmd_sweep(args) -> int:
    from .sweeps import shortest_duration, sweep_com_offset, sweep_duration, sweep_goals

    if args.out is not None:
        out = Path(args.out)
        if out.is_dir():
            raise InputError(f"--out: {args.out!r} is a directory; give a file name (sweep.csv)")
        parent = out.parent if str(out.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"--out: directory {str(parent)!r} does not exist")
        if out.exists() and not (args.resume or args.overwrite):
            raise InputError(
                f"--out: {args.out!r} exists; --resume continues it, --overwrite replaces it"
            )
    elif args.resume:
        raise InputError("--resume needs --out FILE.csv (the table of the earlier run)")
    _check_plot_dir(args.plot, "--plot")
    for option, value in (("--workers", args.workers), ("--anchor-every", args.anchor_every)):
        if value is not None and value < 1:
            raise InputError(f"{option} must be a positive integer, got {value}")
    task = _sweep_task(args)
    run = {
        "workers": args.workers,
        "warm_start": not args.no_warm_start,
        "anchor_every": args.anchor_every,
        "out": args.out,
        "resume": args.resume and args.out is not None and Path(args.out).exists(),
        "progress": not args.quiet,
    }
    if args.kind == "duration":
        if args.payload is not None and not (math.isfinite(args.payload) and args.payload >= 0):
            raise InputError(f"--payload must be a number of kg >= 0, got {args.payload:g}")
        values = _values(args.start, args.stop, _steps(args.steps, "--steps"), "--from/--to")
        if values[0] <= 0:
            raise InputError(f"--from: {values[0]:g} s is not a motion time (give seconds > 0)")
        _check_duration(float(values[-1]))

        def sweep(executor):
            return sweep_duration(task, values, executor, args.second_pass, **run)

    elif args.kind == "com-offset":
        values = _values(args.min, args.max, _steps(args.steps, "--steps"), "--min/--max")
        axes = [a.strip() for item in args.axis or ["z"] for a in item.split(",") if a.strip()]

        def sweep(executor):
            return sweep_com_offset(task, axes, values, executor, **run)

    else:
        grid = parse_goal_grid(args.grid, task.robot)

        def sweep(executor):
            return sweep_goals(task, grid, executor, **run)

    try:
        with _sweep_executor(args) as executor:
            table = sweep(executor)
    except KeyboardInterrupt:
        where = f"; finished points are in {args.out} (--resume continues)" if args.out else ""
        _err(f"loadcap: {'terminated (SIGTERM)' if _terminations else 'interrupted'}{where}")
        return EXIT_INTERRUPTED
    print(table.to_text())
    print(table.summary(), flush=True)
    if table.second_pass is not None:
        print(table.second_pass.summary(), flush=True)
    if args.out is not None and not args.quiet:
        _err(f"table written to {args.out}")
    if args.kind == "duration" and args.payload is not None:
        found = shortest_duration(task, args.payload, table=table)
        print(found.summary(), flush=True)
    if args.plot is not None:
        try:
            paths = table.plot(args.plot)
        except ImportError as exc:
            _err(f"loadcap: plotting is not available ({exc}); no figures written")
            return EXIT_NOT_SUCCESS
        if not args.quiet:
            _err(f"figures written: {', '.join(str(p) for p in paths)}")
    return EXIT_OK if table.rows and not table.failures else EXIT_NOT_SUCCESS


# --------------------------------------------------------------------------------------
# loadcap static
# --------------------------------------------------------------------------------------


def read_poses(path: str, robot) -> np.ndarray:
    """Poses of a text file, one a line: joint values in degrees (m for prismatic joints),
    comma- or space-separated; ``#`` starts a comment; a first line of names is skipped."""
    import numpy as np

    file = Path(path)
    if not file.is_file():
        raise InputError(f"--poses-deg: file {path!r} does not exist")
    rotary = np.array([kind != "prismatic" for kind in robot.joint_kinds])
    poses = []
    for number, line in enumerate(file.read_text().splitlines(), start=1):
        text = line.split("#", 1)[0].replace(",", " ").split()
        if not text:
            continue
        if not poses and not _is_number(text[0]):
            continue  # a header of joint names
        where = f"--poses-deg {path}, line {number}"
        values = _per_joint(parse_vector(",".join(text), where), robot, where)
        poses.append(np.where(rotary, np.radians(values), values))
    if not poses:
        raise InputError(f"--poses-deg: {path!r} holds no pose (one line of joint values a pose)")
    return np.array(poses)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _static_inputs(args):
    """What ``loadcap static`` holds: the task (or robot), the robot with the payload frame
    asked for, and the poses (rad; None for a grid or the task's start and goal)."""
    import numpy as np

    from .robot import load_robot
    from .task import load_task

    given = [
        option
        for option, value in (
            ("--pose-deg/--pose-rad", args.pose_deg or args.pose_rad),
            ("--poses-deg", args.poses_deg),
            ("--grid", args.grid),
        )
        if value
    ]
    if len(given) > 1:
        raise InputError(f"give one of {', '.join(given)}, not several")
    if args.task is not None:
        if args.robot is not None or args.urdf is not None or args.lock:
            raise InputError(
                f"give either a task file ({args.task}) or --robot/--urdf/--lock, not both"
            )
        _not_a_urdf(args.task, "show")
        source = load_task(args.task)
        robot = source.robot
        locks = robot.locked_joints or None
    elif args.robot is None and args.urdf is None:
        raise InputError("static needs a task file, or --robot NAME / --urdf FILE")
    else:
        origin = args.robot if args.robot is not None else _urdf_source(args.urdf)
        locks = parse_locks(args.lock) or None
        source = robot = load_robot(origin, args.frame, locks)
    if args.frame is not None and args.frame != robot.payload_frame:
        robot = load_robot(robot.source, args.frame, locks)  # the frame's name checked here
    if not (given or args.task):
        raise InputError("give poses (--pose-deg, --poses-deg FILE) or a grid (--grid x=...)")
    rotary = np.array([kind != "prismatic" for kind in robot.joint_kinds])
    poses = None
    if args.pose_deg or args.pose_rad:
        deg = [
            _per_joint(parse_vector(t, "--pose-deg"), robot, "--pose-deg")
            for t in args.pose_deg or ()
        ]
        rad = [
            _per_joint(parse_vector(t, "--pose-rad"), robot, "--pose-rad")
            for t in args.pose_rad or ()
        ]
        poses = np.array([np.where(rotary, np.radians(v), v) for v in deg] + rad)
    elif args.poses_deg:
        poses = read_poses(args.poses_deg, robot)
    return source, robot, poses


def parse_static_grid(items: Sequence[str]) -> dict:
    """``["x=0.3:0.6:7", "z=0:1:11"]`` -> ``{"x": [...], "z": [...]}`` (m, Cartesian only)."""
    grid: dict = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--grid: expected x|y|z=FROM:TO:STEPS (m), got {item!r}")
        if name not in ("x", "y", "z"):
            raise InputError(
                f"--grid: {name!r} is not x, y or z (a Cartesian target of the payload frame, "
                "m); for joint poses use --pose-deg or --poses-deg FILE"
            )
        if name in grid:
            raise InputError(f"--grid: {name!r} is given twice")
        low, high, steps = parse_range(spec, f"--grid {name}")
        grid[name] = _values(low, high, steps, f"--grid {name}")
    return grid


def cmd_size(args) -> int:
    """``loadcap size``: uniform sizing, then (``--per-joint``) per-joint peak torques."""
    import json

    from .sizing import size_joints, size_uniform
    from .task import load_task
    from .trajectory import Trajectory

    if args.out is not None:
        _check_out_path(args.out)
    _not_a_urdf(args.task, "sweep")  # the same advice: a task file naming the URDF
    task = load_task(args.task)
    overrides = {
        key: value
        for key, value in (("nodes", args.nodes), ("ends", args.ends), ("lp_solver", args.solver))
        if value is not None
    }
    if overrides:
        task = task.with_settings(**overrides)
    weights = None
    if args.weights is not None:
        if not args.per_joint:
            raise InputError("--weights belongs to --per-joint (the per-joint peak torques)")
        weights = parse_vector(args.weights, "--weights")
    if args.per_joint:  # bad weights are refused before any solve
        from .sizing.peak import check_weights

        check_weights(weights, task.n, task.robot.joint_names)
    say = None if args.quiet else _err
    uniform = size_uniform(task, args.payload, rtol=args.rtol, max_solves=args.max_solves,
                           progress=say)  # fmt: skip
    print(uniform.summary(), flush=True)
    out = {"uniform": uniform.to_dict()}
    ok = uniform.status == "converged"
    if args.per_joint and uniform.result is not None and uniform.status != "not_found":
        r = uniform.result
        start = Trajectory(r.t, r.q, r.v, r.a, task.settings.scheme)
        joints = size_joints(task, args.payload, weights, initial=start)
        print(joints.summary(), flush=True)
        out["per_joint"] = joints.to_dict()
        ok = ok and joints.status == "converged"
    if args.out is not None:
        try:
            Path(args.out).write_text(json.dumps(out, indent=1, allow_nan=False))
        except OSError as exc:
            raise InputError(f"--out: cannot write {args.out!r}: {exc.strerror}") from None
        if not args.quiet:
            _err(f"result written to {args.out}")
    return EXIT_OK if ok else EXIT_NOT_SUCCESS


def cmd_static(args) -> int:
    from .static import static_map, static_payload

    if args.out is not None:
        _check_out_path(args.out)
    _check_plot_dir(args.plot, "--plot")
    source, robot, poses = _static_inputs(args)
    frame = args.frame
    if source is not robot and not hasattr(source, "robot"):
        source, frame = robot, None  # a robot reloaded with the frame asked for
    if args.grid:
        seed = None
        if args.seed_deg is not None:
            import numpy as np

            rotary = np.array([kind != "prismatic" for kind in robot.joint_kinds])
            values = _per_joint(parse_vector(args.seed_deg, "--seed-deg"), robot, "--seed-deg")
            seed = np.where(rotary, np.radians(values), values)
        found = static_map(source, parse_static_grid(args.grid), frame=frame, seed=seed)
    else:
        found = static_payload(source, poses, frame=frame)
    if not args.quiet:
        print(found.to_text())
    print(found.summary(), flush=True)
    if args.out is not None:
        try:
            found.to_csv(args.out)
        except OSError as exc:
            raise InputError(f"--out: cannot write {args.out!r}: {exc.strerror}") from None
        if not args.quiet:
            _err(f"table written to {args.out}")
    if args.plot is not None:
        try:
            paths = found.plot(args.plot)
        except ImportError as exc:
            _err(f"loadcap: plotting is not available ({exc}); no figures written")
            return EXIT_NOT_SUCCESS
        if not args.quiet:
            _err(f"figures written: {', '.join(str(p) for p in paths)}")
    held = all(s in ("held", "unbounded") for s in found.status)
    return EXIT_OK if held else EXIT_NOT_SUCCESS


# --------------------------------------------------------------------------------------
# the parser
# --------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``loadcap`` argument parser (its errors raise instead of exiting)."""
    from .settings import ENDS, MAX_NODES, SCHEMES, TERMINALS

    ends_help = (
        "held (default): the payload must also be held at rest at the start and goal; "
        "free: the classic formulation (Wang & Ravani, the seed paper), end accelerations free "
        "and nothing asked of the arm at rest"
    )

    parser = _Parser(
        prog="loadcap",
        description="Largest payload a robot arm can carry over a point-to-point motion.",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"loadcap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "solve",
        help="solve a task file, or the quick form (--robot/--urdf ...)",
        description="Solve a task file, or (no task file) the task the quick-form options "
        "describe. Progress on stderr, the summary on stdout.",
        allow_abbrev=False,
    )
    p.add_argument("task", nargs="?", metavar="TASK.toml", help="task file")
    g = p.add_argument_group("settings (override the task file's [solver] table)")
    g.add_argument("--nodes", type=int, help=f"time points, 2 to {MAX_NODES}")
    g.add_argument("--scheme", choices=SCHEMES)
    g.add_argument("--terminal", choices=TERMINALS)
    g.add_argument("--ends", choices=ENDS, help=ends_help)
    g.add_argument("--solver", metavar="NAME", help="LP back-end: clarabel (default), highs, ...")
    g.add_argument("--max-iterations", type=int, metavar="N", help="largest number of LPs")
    g.add_argument("--time-limit", type=float, metavar="S", help="wall-clock budget, s")
    g.add_argument(
        "--duration", type=float, metavar="S", help="motion time, s (overrides the task file's)"
    )
    g.add_argument(
        "--starts",
        type=int,
        metavar="N",
        help="solve from N starting trajectories on a process pool (default 1); the best "
        "answer, and the distinct local optima in the summary",
    )
    q = p.add_argument_group("quick form (instead of a task file)")
    src = q.add_mutually_exclusive_group()
    src.add_argument("--robot", metavar="NAME", help="example-robot-data name (loadcap robots)")
    src.add_argument("--urdf", metavar="FILE", help="URDF file")
    q.add_argument(
        "--frame",
        metavar="NAME",
        help="payload frame (default: the tip of the chain, when it has a single one)",
    )
    for side in ("start", "goal"):
        grp = q.add_mutually_exclusive_group()
        grp.add_argument(f"--{side}-deg", metavar="V,...", help=f"{side} angles, deg (m)")
        grp.add_argument(f"--{side}-rad", metavar="V,...", help=f"{side} angles, rad (m)")
    q.add_argument(
        "--lock",
        action="append",
        metavar="NAME=VALUE",
        help="lock a joint at VALUE (rad or m); repeatable",
    )
    q.add_argument(
        "--stall-torque", metavar="V,...", help="linear torque-speed model: stall torque, N m"
    )
    q.add_argument(
        "--effort",
        metavar="V,...",
        help="effort limits, N m (N), one per joint or one for all (default: the URDF's)",
    )
    q.add_argument(
        "--velocity",
        metavar="V,...",
        help="velocity limits, rad/s (m/s), one per joint or one for all (default: the URDF's)",
    )
    for side in ("lower", "upper"):
        grp = q.add_mutually_exclusive_group()
        grp.add_argument(
            f"--{side}-deg",
            metavar="V,...",
            help=f"{side} ends of the joint ranges, deg (m); one per joint or one for all",
        )
        grp.add_argument(f"--{side}-rad", metavar="V,...", help=f"{side} ends, rad (m)")
    q.add_argument(
        "--no-load-speed", metavar="V,...", help="linear torque-speed model: no-load speed, rad/s"
    )
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="FILE", help="write the result as JSON (also on Ctrl-C)")
    o.add_argument("--plot", metavar="DIR", help="write figures (PNG) into DIR")
    o.add_argument(
        "--view", metavar="FILE", help="write the 3-D animation of the motion (one HTML file)"
    )
    o.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser(
        "plot", help="figures of a result file", description="Figures of a result file."
    )
    p.add_argument("result", metavar="RESULT.json")
    p.add_argument("--out", required=True, metavar="DIR", help="directory of the figures")
    p.add_argument("--svg", action="store_true", help="SVG as well as PNG")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "view",
        help="3-D animation of a result file (one self-contained HTML file)",
        description="Write one HTML file that animates the result's motion in 3-D and opens "
        "offline in any browser: the robot's meshes (simple shapes where its URDF has none), "
        "the payload, the path, play/pause, a time slider, the limit use of each joint, the "
        "trajectory before or after optimisation.",
        allow_abbrev=False,
    )
    p.add_argument("result", metavar="RESULT.json")
    p.add_argument("--html", required=True, metavar="FILE", help="the HTML file to write")
    p.add_argument(
        "--shapes", action="store_true", help="simple shapes instead of the URDF's meshes"
    )
    p.set_defaults(func=cmd_view)

    p = sub.add_parser(
        "robots",
        help="list the example-robot-data names --robot accepts (floating bases marked)",
    )
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser(
        "show",
        help="print the robot and the task of a task file, or a robot (--robot/--urdf)",
        description="The robot and the task of a task file; or, with --robot NAME or --urdf "
        "FILE, the robot's joints (type, range, velocity, effort), its limit problems and "
        "the frames of its moved chain.",
        allow_abbrev=False,
    )
    p.add_argument("task", nargs="?", metavar="TASK.toml")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--robot", metavar="NAME", help="example-robot-data name (loadcap robots)")
    src.add_argument("--urdf", metavar="FILE", help="URDF file")
    p.add_argument("--frame", metavar="NAME", help="payload frame")
    p.add_argument(
        "--lock", action="append", metavar="NAME=VALUE", help="lock a joint (rad or m); repeatable"
    )
    p.set_defaults(func=cmd_show)

    p = sub.add_parser(
        "sweep",
        help="a family of solves: payload against duration, centre-of-mass offset or goal",
        description="Solve a task over a range of durations, payload centre-of-mass offsets "
        "or goals, in parallel; a table (stdout, --out CSV) and a figure (--plot).",
        allow_abbrev=False,
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True

    def sweep_options(k) -> None:
        """The options every kind of sweep takes."""
        k.add_argument("task", metavar="TASK.toml", help="task file")
        g = k.add_argument_group("settings of every point (override the task file's)")
        g.add_argument("--nodes", type=int, help=f"time points, 2 to {MAX_NODES}")
        g.add_argument("--scheme", choices=SCHEMES)
        g.add_argument("--terminal", choices=TERMINALS)
        g.add_argument("--ends", choices=ENDS, help=ends_help)
        g.add_argument(
            "--solver", metavar="NAME", help="LP back-end: clarabel (default), highs, ..."
        )
        g.add_argument("--max-iterations", type=int, metavar="N", help="largest number of LPs")
        g.add_argument("--time-limit", type=float, metavar="S", help="wall-clock budget a point, s")
        w = k.add_argument_group("where the points run (default: a process pool over the cores)")
        where = w.add_mutually_exclusive_group()
        where.add_argument("--workers", type=int, metavar="N", help="processes (1: this process)")
        where.add_argument(
            "--dask-local", type=int, metavar="N", help="a Dask LocalCluster of N worker processes"
        )
        where.add_argument(
            "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:8786)"
        )
        w.add_argument(
            "--no-warm-start", action="store_true", help="solve every point from the quintic"
        )
        w.add_argument(
            "--anchor-every",
            type=int,
            metavar="N",
            help="one cold start every N points, neighbours warm-start from them (default 8 "
            "along a line, 4 on a grid)",
        )
        o = k.add_argument_group("output")
        o.add_argument("--out", metavar="FILE.csv", help="the table, written as points finish")
        o.add_argument("--resume", action="store_true", help="keep the finished rows of --out")
        o.add_argument("--overwrite", action="store_true", help="replace an existing --out")
        o.add_argument("--plot", metavar="DIR", help="write the figure (PNG) into DIR")
        o.add_argument("--quiet", action="store_true", help="no progress on stderr")

    k = kinds.add_parser(
        "duration",
        help="payload against motion time",
        description="The largest payload for each motion time from --from to --to.",
        allow_abbrev=False,
    )
    sweep_options(k)
    k.add_argument(
        "--from", dest="start", type=float, required=True, metavar="S", help="first duration, s"
    )
    k.add_argument(
        "--to", dest="stop", type=float, required=True, metavar="S", help="last duration, s"
    )
    k.add_argument("--steps", required=True, metavar="N", help="number of durations")
    k.add_argument(
        "--payload", type=float, metavar="KG", help="also: the shortest time for this payload"
    )
    k.add_argument(
        "--second-pass",
        action="store_true",
        help="then solve each duration again from the next longer one's answer, keep the better",
    )
    k = kinds.add_parser(
        "com-offset",
        help="payload against the payload's centre-of-mass offset (a load chart)",
        description="The largest payload with its centre of mass at each offset from the "
        "payload frame along --axis (payload-frame axes).",
        allow_abbrev=False,
    )
    sweep_options(k)
    k.add_argument(
        "--axis", action="append", metavar="AXIS", help="x, y, z, -x, ... (repeatable; default z)"
    )
    k.add_argument("--min", type=float, default=0.0, metavar="M", help="first offset, m (0)")
    k.add_argument("--max", type=float, required=True, metavar="M", help="last offset, m")
    k.add_argument("--steps", required=True, metavar="N", help="number of offsets")
    k.add_argument("--duration", type=float, metavar="S", help="motion time, s (the task's)")
    k = kinds.add_parser(
        "goals",
        help="payload over a grid of goals (a workspace map)",
        description="The largest payload for each goal of a grid: Cartesian positions of "
        "the payload frame (x, y, z in m, world frame; reached by inverse kinematics from the "
        "task's goal) or joint values (degrees; m for prismatic joints).",
        allow_abbrev=False,
    )
    sweep_options(k)
    k.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="NAME=FROM:TO:STEPS",
        help="an axis of the grid: x, y, z (m) or a joint name (deg); repeatable",
    )
    k.add_argument("--duration", type=float, metavar="S", help="motion time, s (the task's)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        "static",
        help="static payload: the largest mass held still at poses or over a Cartesian grid",
        description="The largest payload the arm holds at rest (closed form, exact) at each "
        "pose, with the joint that limits it: the task's start and goal, --pose-deg, a file "
        "of poses, or a grid of Cartesian targets of the payload frame reached by inverse "
        "kinematics (a workspace map). Exit 1 when some pose is unreachable, out of range "
        "or cannot hold even zero payload (its row says which).",
        allow_abbrev=False,
    )
    p.add_argument("task", nargs="?", metavar="TASK.toml", help="task file (robot, actuators)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--robot", metavar="NAME", help="example-robot-data name (box limits)")
    src.add_argument("--urdf", metavar="FILE", help="URDF file (box limits)")
    p.add_argument("--frame", metavar="NAME", help="payload frame")
    p.add_argument(
        "--lock", action="append", metavar="NAME=VALUE", help="lock a joint (rad or m); repeatable"
    )
    w = p.add_argument_group("poses (default: the task's start and goal)")
    w.add_argument("--pose-deg", action="append", metavar="V,...", help="a pose, deg; repeatable")
    w.add_argument("--pose-rad", action="append", metavar="V,...", help="a pose, rad; repeatable")
    w.add_argument("--poses-deg", metavar="FILE", help="poses, one a line, deg (m if prismatic)")
    w.add_argument(
        "--grid",
        action="append",
        metavar="AXIS=FROM:TO:STEPS",
        help="a Cartesian axis of targets, x, y or z (m, world frame); repeatable",
    )
    w.add_argument("--seed-deg", metavar="V,...", help="first IK seed, deg (default: the goal)")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="FILE.csv", help="write the table as CSV")
    o.add_argument("--plot", metavar="DIR", help="write the figure (PNG) into DIR")
    o.add_argument("--quiet", action="store_true", help="only the summary line on stdout")
    p.set_defaults(func=cmd_static)

    p = sub.add_parser(
        "size",
        help="actuator sizing: the smallest motor torques that carry a payload over the motion",
        description="The smallest scale of the rated torques (box: effort; linear: stall "
        "torque and slope, no-load speed kept) at which the arm carries --payload over the "
        "task's motion, with that motion and its verification; --per-joint: then the "
        "per-joint peak torques T_i minimising sum w_i T_i from that motion. Exit 1 when not "
        "converged.",
        allow_abbrev=False,
    )
    p.add_argument("task", metavar="TASK.toml", help="task file (box or linear actuators)")
    p.add_argument("--payload", type=float, required=True, metavar="KG", help="payload, kg")
    p.add_argument("--per-joint", action="store_true", help="also per-joint peak torques")
    p.add_argument("--weights", metavar="W,...", help="per-joint weights w_i >= 0 (default 1)")
    g = p.add_argument_group("settings")
    g.add_argument("--nodes", type=int, help=f"time points, 2 to {MAX_NODES}")
    g.add_argument("--ends", choices=ENDS, help=ends_help)
    g.add_argument("--solver", metavar="NAME", help="LP back-end: clarabel (default), highs, ...")
    g.add_argument("--rtol", type=float, default=1e-3, help="relative tolerance (1e-3)")
    g.add_argument("--max-solves", type=int, default=12, metavar="N", help="largest solves (12)")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="FILE.json", help="write the answers as JSON")
    o.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cmd_size)
    return parser


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``loadcap`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # --help, --version
            return int(exc.code or 0)
        with _terminate_as_interrupt():
            return args.func(args)
    except _UsageError as exc:
        _err(f"loadcap: error: {_one_line(exc)}")
    except LoadcapError as exc:
        _err(f"loadcap: error: {_one_line(exc)}")
    except BrokenPipeError:  # the reader went away (loadcap robots | head): nothing to say
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - no flush error at exit
        return EXIT_OK
    except OSError as exc:  # unreadable files and the like
        where = f" {exc.filename!r}" if exc.filename else ""
        _err(f"loadcap: error: cannot use{where}: {exc.strerror or exc}")
    except KeyboardInterrupt as exc:
        _err(
            "loadcap: terminated (SIGTERM)"
            if isinstance(exc, Terminated)
            else "loadcap: interrupted"
        )
        return EXIT_INTERRUPTED
    except Exception as exc:
        if os.environ.get("LOADCAP_DEBUG"):
            raise
        _err(
            f"loadcap: internal error: {type(exc).__name__}: {_one_line(exc)} (a bug; set "
            "LOADCAP_DEBUG=1 for the traceback)"
        )
        return EXIT_INTERNAL
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
