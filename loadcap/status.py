"""How a run ended: one enumeration, each status with the sentence a user reads.

:class:`Status` is a ``str`` enumeration: a member *is* its name string, so
``result.status == "converged"``, JSON files and CSV tables keep working with plain strings,
and ``Status(s).text`` words any status read back from a file.

=====================  ==================================================================
``converged``          the only success: converged, every limit met, and verified
``unverified``         converged, but the verification failed
``max_iterations``     the iteration limit came first
``time_limit``         the time limit came first
``stalled``            the trust region collapsed
``lp_failure``         the LP back-end failed (after its fallback)
``numerical_failure``  the loop raised (a numerical breakdown)
``interrupted``        Ctrl-C or SIGTERM
``infeasible``         no trajectory found that carries even zero payload
``unreachable``        (sweeps only) no joint configuration reaches the goal point
``error``              (sweeps only) the point's solve raised, or its worker was lost
=====================  ==================================================================

Every status but ``converged`` (and ``infeasible``, whose payload is 0) returns the best
iterate found: a trajectory that carries its payload within every limit at the check
points, but not a converged answer.  The message of a result starts from the status's
sentence and adds the reason where one is known (the blocking limit, the back-end's words,
the failed checks).
"""

from __future__ import annotations

import enum

_BEST = "the payload is that of the best iterate found, not a converged answer"


class Status(str, enum.Enum):
    """How a solve (or a sweep point) ended; the value is the name, :attr:`text` the words.

    Attributes
    ----------
    text : str
        The sentence a user reads (the default message of a result with this status).
    """

    text: str

    def __new__(cls, value: str, text: str) -> Status:
        member = str.__new__(cls, value)
        member._value_ = value
        member.text = text
        return member

    def __str__(self) -> str:  # the name, as in the JSON file (not "Status.CONVERGED")
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    CONVERGED = (
        "converged",
        "converged: the LP can no longer improve the payload and every limit holds at the "
        "check points",
    )
    UNVERIFIED = (
        "unverified",
        "the iteration converged but the verification failed (see verification.reasons)",
    )
    MAX_ITERATIONS = (
        "max_iterations",
        f"stopped at the iteration limit before convergence; {_BEST}",
    )
    TIME_LIMIT = ("time_limit", f"stopped at the time limit before convergence; {_BEST}")
    STALLED = (
        "stalled",
        "the trust region collapsed before convergence: the LP's linear model kept "
        f"disagreeing with the nonlinear evaluation; {_BEST}. Try another start (a slightly "
        "different duration or number of nodes, solve(task, initial=...) with a trajectory "
        "of your own), the other LP back-end (--solver highs), or report the task with its "
        "--out file",
    )
    LP_FAILURE = ("lp_failure", f"the LP back-end failed; {_BEST}")
    NUMERICAL_FAILURE = (
        "numerical_failure",
        "the iteration broke down; the payload is that of the best iterate found before, or "
        "of the starting trajectory",
    )
    INTERRUPTED = ("interrupted", f"interrupted by the user; {_BEST}")
    INFEASIBLE = ("infeasible", "no trajectory found that carries even zero payload")
    UNREACHABLE = ("unreachable", "no joint configuration reaches the goal (sweep point)")
    ERROR = ("error", "the point's solve raised an error, or its worker was lost (sweep point)")

    @property
    def success(self) -> bool:
        """True only for ``converged`` (iteration converged *and* verified)."""
        return self is Status.CONVERGED

    @property
    def sweep_only(self) -> bool:
        """A status of a sweep's row that :func:`loadcap.solve` never returns."""
        return self in (Status.UNREACHABLE, Status.ERROR)

    @classmethod
    def of_solve(cls) -> tuple[Status, ...]:
        """The statuses :func:`loadcap.solve` can return."""
        return tuple(s for s in cls if not s.sweep_only)


def status_text(status: str) -> str:
    """The sentence of ``status`` (a :class:`Status` or its name); the name itself for a
    status this version does not know (a file written by another version)."""
    try:
        return Status(status).text
    except ValueError:
        return str(status)
