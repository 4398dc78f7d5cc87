"""The Rodrigues-Lagrange cross-check, built in a child process while the solve runs.

Why. The hand-derived model is read from the URDF with yourdfpy, whose import pulls in
trimesh, networkx and scipy.spatial: ~0.9 s of Python on this project's 2-core machines,
more than a held-ends solve of a 7-DOF arm takes.  Importing it in a thread of the solving
process only interleaves that work with the solve's (the import holds the interpreter
lock), so a short solve waited for it at the verification.  A forked child imports and
builds the model on the other core while the parent solves; the verification then sends
it the final states and gets the torques back (a few kilobytes through a pipe).

When. Only where it can help and is safe: a POSIX ``fork`` is available; the module is
not imported in this process yet (a process that has it builds the model in a few
milliseconds); no other Python thread runs (forking a threaded process can deadlock the
child); no child was started by this process before (a sweep in one process imports the
module once, in the parent: :func:`start` says no and the caller builds locally); and this
process is not itself a multiprocessing worker (a sweep's or several starts' workers keep
the cores for the solves).  Any failure of the child (it died, it did not answer within
:data:`ANSWER_TIMEOUT_S`) falls back to building the model in this process, so the
cross-check is never lost for it.

Measured (the ``loadcap solve`` process, wall time, single runs on a shared 2-core
machine): robots/panda.toml 1.82 / 2.45 s against 2.25 / 2.84 s with the import in a
thread; the Kinova quick-form task 2.18 / 2.03 s against 2.61 / 3.35 s.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

#: seconds the parent waits for the child's model or torques before building its own
ANSWER_TIMEOUT_S = 120.0
#: the module whose import the child takes off the parent
MODULE = f"{__package__}.rodrigues_lagrange"

_started_before = False
#: a child started ahead of the task (:func:`start_early`), waiting for its arguments
_early: ChildModel | None = None


def _serve(connection) -> None:
    """The child: import the model's module, build the model from the arguments the parent
    sends, answer torque requests until told to stop (any other request) or the parent is
    gone."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's Terminated handler
    try:
        import yourdfpy  # noqa: F401  (the slow import, before the task is known)

        from .rodrigues_lagrange import RodriguesLagrangeModel
    except BaseException as exc:
        failure: BaseException | None = _portable(exc)
    else:
        failure = None
    request = _receive(connection)
    if request is None or request[0] != "build":
        return
    try:
        if failure is not None:
            raise failure
        model = RodriguesLagrangeModel.from_urdf(**request[1])
        connection.send(("ok", model.nv))
    except BaseException as exc:  # the model's own refusal (a LoadcapError) or a breakdown
        connection.send(("error", _portable(exc)))
        return
    while (request := _receive(connection)) is not None and request[0] == "torques":
        _, armature, q, v, a, payload_kg = request
        try:
            used = model if armature is None else model.with_armature(armature)
            connection.send(("ok", used.inverse_dynamics(q, v, a, payload_kg)))
        except BaseException as exc:
            connection.send(("error", _portable(exc)))


def _receive(connection):
    """The parent's next request, or None when the parent is gone."""
    try:
        return connection.recv()
    except (EOFError, OSError):
        return None


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a ModelError (for loadcap's own errors) or a
    RuntimeError with its words."""
    import pickle

    from ..errors import LoadcapError, ModelError

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        kind = ModelError if isinstance(exc, LoadcapError) else RuntimeError
        return kind(str(exc))


def can_start() -> bool:
    """Whether a child can be forked now (see the module docstring)."""
    import multiprocessing
    import threading

    return (
        not _started_before
        and MODULE not in sys.modules
        and "fork" in multiprocessing.get_all_start_methods()
        and threading.active_count() == 1
        and multiprocessing.parent_process() is None
    )


def _fork() -> ChildModel | None:
    global _started_before
    if not can_start():
        return None
    import multiprocessing

    context = multiprocessing.get_context("fork")
    try:
        parent_end, child_end = context.Pipe()
        process = context.Process(
            target=_serve, args=(child_end,), name="loadcap-cross-check", daemon=True
        )
        process.start()
    except Exception:  # no fork here after all (resource limits, sandboxes)
        return None
    _started_before = True
    child_end.close()
    return ChildModel(process, parent_end)


def start_early() -> None:
    """Fork the child now, before the task is known, so that its imports overlap the
    parent's own (the command line calls this first thing; :func:`start` takes it)."""
    global _early
    if _early is None:
        _early = _fork()


def start(arguments: dict) -> ChildModel | None:
    """A child building ``RodriguesLagrangeModel.from_urdf(**arguments)``: the one
    :func:`start_early` forked, else a new one; None when none can be started (then build
    the model in this process).  ``arguments`` must pickle (paths, strings, arrays)."""
    global _early
    from . import hand_cache

    if hand_cache.has(arguments):  # built here from the cache in milliseconds
        if _early is not None:
            _early.close(grace_s=0.0)
            _early = None
        return None
    child, _early = (_early, None) if _early is not None else (_fork(), None)
    if child is not None and not child.build(arguments):
        return None
    return child


class ChildModel:
    """The parent's handle on the child's model: :meth:`inverse_dynamics` and
    :meth:`with_armature` as :class:`~loadcap.dynamics.rodrigues_lagrange.RodriguesLagrangeModel`
    has them, answered by the child.

    Raises the model's own exceptions (sent back by the child); :class:`ChildGone` when the
    child died or did not answer in time (the caller then builds the model itself).
    """

    def __init__(self, process, connection, armature: np.ndarray | None = None) -> None:
        self._process = process
        self._connection = connection
        self._armature = armature
        self.nv: int | None = None

    def build(self, arguments: dict) -> bool:
        """Send the model's arguments; False (and the child stopped) if it is gone."""
        try:
            self._connection.send(("build", arguments))
            return True
        except (OSError, ValueError, TypeError):
            self.close()
            return False

    def ready(self) -> None:
        """Wait for the child's model; raises its build error or :class:`ChildGone`."""
        if self.nv is None:
            self.nv = int(self._answer())

    def with_armature(self, armature) -> ChildModel:
        """The same child, asked for torques with the rotor inertia ``armature`` (n,), kg m^2."""
        import numpy as np

        twin = ChildModel(self._process, self._connection, np.asarray(armature, dtype=float))
        twin.nv = self.nv
        return twin

    def inverse_dynamics(self, q, v, a, payload_kg: float = 0.0) -> np.ndarray:
        """Joint torques of the child's model, for ``(n,)`` or ``(K, n)`` states; N m."""
        import numpy as np

        self.ready()
        try:
            self._connection.send(
                ("torques", self._armature, np.asarray(q), np.asarray(v), np.asarray(a),
                 float(payload_kg))
            )
        except (OSError, ValueError) as exc:
            raise ChildGone(f"the cross-check process is gone ({exc})") from exc
        return np.asarray(self._answer(), dtype=float)

    def _answer(self):
        try:
            if not self._connection.poll(ANSWER_TIMEOUT_S):
                raise ChildGone(f"the cross-check process gave no answer in {ANSWER_TIMEOUT_S} s")
            kind, value = self._connection.recv()
        except (EOFError, OSError) as exc:
            raise ChildGone(f"the cross-check process is gone ({exc})") from exc
        if kind == "error":
            raise value
        return value

    def close(self, grace_s: float = 0.2) -> None:
        """Stop the child (after ``grace_s`` seconds if it is still busy: it holds nothing
        of value)."""
        try:
            self._connection.send(("close",))
        except (OSError, ValueError):
            pass
        self._process.join(grace_s)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(1.0)
        self._connection.close()


class ChildGone(RuntimeError):
    """The cross-check process died or did not answer."""
