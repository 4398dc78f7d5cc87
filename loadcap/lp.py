"""LP back-ends behind one function: :func:`solve_lp`.

The LP comes as a :class:`qpsolvers.Problem` with ``P = 0`` and is solved by the qpsolvers
back-end named by the settings (Clarabel by default, HiGHS and the others that qpsolvers
offers on request).  Back-end exceptions and warnings never leak: a failure is a
:class:`LPOutcome` with ``found = False`` and the back-end's words, or a
:class:`~loadcap.errors.SolverError` for a back-end that does not exist.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np
import qpsolvers
from qpsolvers import Problem

from .errors import SolverError


@dataclass
class LPOutcome:
    """Result of one LP.

    Attributes
    ----------
    found : bool
        The back-end reports an optimal solution.
    x : (N,) array or None
    objective : float
    status : str
        The back-end's status, in its words.
    solve_time_s : float
    """

    found: bool
    x: np.ndarray | None
    objective: float
    status: str
    solve_time_s: float


def available_lp_solvers() -> list[str]:
    """Names of the qpsolvers back-ends installed that take sparse problems."""
    return sorted(set(qpsolvers.available_solvers) & set(qpsolvers.sparse_solvers))


#: tight tolerances: the trust-region ratio test compares predicted and actual changes
_OPTIONS = {
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "max_iter": 200},
}


@contextlib.contextmanager
def _native_stdout_silenced():
    """Silence what native code writes on file descriptor 1 (HiGHS prints a banner when
    its first instance is created, before any option can turn logging off)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. captured): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


_BANNER_SHOWN: set[str] = set()


def check_solver(name: str) -> None:
    """Raise :class:`SolverError` unless ``name`` is an installed sparse back-end."""
    known = available_lp_solvers()
    if name not in known:
        raise SolverError(f"unknown LP solver {name!r}; installed back-ends: {', '.join(known)}")


def solve_lp(problem: Problem, solver: str = "clarabel") -> LPOutcome:
    """Solve ``min q^T x`` s.t. ``G x <= h, A x = b, lb <= x <= ub`` with back-end ``solver``."""
    check_solver(solver)
    start = time.perf_counter()
    quiet = _native_stdout_silenced() if solver not in _BANNER_SHOWN else contextlib.nullcontext()
    try:
        with warnings.catch_warnings(), quiet:
            warnings.simplefilter("ignore")
            solution = qpsolvers.solve_problem(problem, solver=solver, **_OPTIONS.get(solver, {}))
        _BANNER_SHOWN.add(solver)
    except Exception as exc:  # every back-end has its own exception types
        return LPOutcome(
            False,
            None,
            np.nan,
            f"{solver} failed: {type(exc).__name__}: {exc}",
            time.perf_counter() - start,
        )
    elapsed = time.perf_counter() - start
    status = str(solution.extras.get("status", "found" if solution.found else "not found"))
    x = solution.x
    if not solution.found or x is None or not np.all(np.isfinite(x)):
        return LPOutcome(False, None, np.nan, f"{solver}: {status}", elapsed)
    return LPOutcome(True, np.asarray(x, dtype=float), float(problem.q @ x), status, elapsed)
