"""LP back-ends behind one function: :func:`solve_lp`.

The LP comes as a :class:`qpsolvers.Problem` with ``P = 0`` and is solved by the qpsolvers
back-end named by the settings (Clarabel by default, HiGHS and the others that qpsolvers
offers on request).  Back-end exceptions and warnings never leak: a failure is a
:class:`LPOutcome` with ``found = False`` and the back-end's words, or a
:class:`~loadcap.errors.SolverError` for a back-end that does not exist.
"""

from __future__ import annotations

import contextlib
import math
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
        The back-end's status, in its words (both back-ends' when the fallback answered).
    solve_time_s : float
        Time of every back-end tried, s.
    solver : str
        The back-end whose ``x`` this is (the requested one, or the fallback).
    residual : float
        Primal residual of ``x`` (see the module docstring); NaN without ``x``.
    z : (rows of G,) array or None
        Multipliers of the inequality rows ``G x <= h`` (>= 0), when the back-end gives them.
    """

    found: bool
    x: np.ndarray | None
    objective: float
    status: str
    solve_time_s: float
    solver: str = ""
    residual: float = math.nan
    z: np.ndarray | None = None


def available_lp_solvers() -> list[str]:
    """Names of the qpsolvers back-ends installed that take sparse problems."""
    return sorted(set(qpsolvers.available_solvers) & set(qpsolvers.sparse_solvers))


#: largest primal residual (relative to ``1 + max |rhs|``) of an accepted LP solution
RESIDUAL_TOLERANCE = 1e-7
#: back-end tried when the requested one fails (if installed and different)
FALLBACK = "highs"
#: statuses, other than the back-end's "found", whose solution is used (after the residual
#: check): Clarabel met its reduced tolerances
_ALMOST = {"AlmostSolved"}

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


def primal_residual(problem: Problem, x: np.ndarray) -> float:
    """Largest violation of ``G x <= h``, ``A x = b``, ``lb <= x <= ub`` by ``x``, relative
    to ``1 + max |rhs|`` (dimensionless)."""
    worst, scale = 0.0, 0.0
    for rows, rhs, equality in ((problem.G, problem.h, False), (problem.A, problem.b, True)):
        if rows is None or rhs is None or np.size(rhs) == 0:
            continue
        gap = rows @ x - rhs
        worst = max(worst, float(np.max(np.abs(gap) if equality else gap)))
        scale = max(scale, float(np.max(np.abs(rhs))))
    for bound, sign in ((problem.lb, 1.0), (problem.ub, -1.0)):
        if bound is None:
            continue
        finite = np.isfinite(bound)
        if np.any(finite):
            worst = max(worst, float(np.max(sign * (bound[finite] - x[finite]))))
            scale = max(scale, float(np.max(np.abs(bound[finite]))))
    return worst / (1.0 + scale)


def _solve_once(problem: Problem, solver: str) -> LPOutcome:
    """One back-end on one LP; every failure becomes ``found = False``."""
    start = time.perf_counter()
    quiet = _native_stdout_silenced() if solver not in _BANNER_SHOWN else contextlib.nullcontext()
    try:
        with warnings.catch_warnings(), quiet:
            warnings.simplefilter("ignore")
            solution = qpsolvers.solve_problem(problem, solver=solver, **_OPTIONS.get(solver, {}))
        _BANNER_SHOWN.add(solver)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # each back-end has its own types; Rust panics are BaseException
        return LPOutcome(
            False,
            None,
            np.nan,
            f"{solver} failed: {type(exc).__name__}: {exc}",
            time.perf_counter() - start,
            solver,
        )
    elapsed = time.perf_counter() - start
    extras = getattr(solution, "extras", None) or {}
    status = str(extras.get("status", "found" if solution.found else "not found"))
    x = solution.x
    usable = bool(solution.found) or status in _ALMOST
    if not usable or x is None:
        return LPOutcome(False, None, np.nan, f"{solver}: {status}", elapsed, solver)
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != problem.q.shape or not np.all(np.isfinite(x)):
        return LPOutcome(
            False, None, np.nan, f"{solver}: {status}, but x is not finite", elapsed, solver
        )
    residual = primal_residual(problem, x)
    if not residual <= RESIDUAL_TOLERANCE:
        return LPOutcome(
            False,
            None,
            np.nan,
            f"{solver}: {status}, but the constraints are violated by {residual:.2g}",
            elapsed,
            solver,
            residual,
        )
    z = getattr(solution, "z", None)
    z = None if z is None else np.asarray(z, dtype=float).reshape(-1)
    return LPOutcome(True, x, float(problem.q @ x), status, elapsed, solver, residual, z)


def solve_lp(
    problem: Problem, solver: str = "clarabel", fallback: str | None = FALLBACK
) -> LPOutcome:
    """Solve ``min q^T x`` s.t. ``G x <= h, A x = b, lb <= x <= ub`` with back-end ``solver``.

    Parameters
    ----------
    problem : qpsolvers.Problem
        The LP (``P`` zero or None).
    solver : str
        Installed sparse qpsolvers back-end.
    fallback : str or None
        Back-end tried when ``solver`` fails (skipped when None, not installed, or the same
        as ``solver``).

    Returns
    -------
    LPOutcome
        Never raises for a failing back-end.

    Raises
    ------
    SolverError
        ``solver`` is not an installed back-end.
    """
    check_solver(solver)
    first = _solve_once(problem, solver)
    if first.found or fallback is None or fallback == solver:
        return first
    if fallback not in available_lp_solvers():
        return first
    second = _solve_once(problem, fallback)
    second.status = f"{first.status}; then {second.status}"
    second.solve_time_s += first.solve_time_s
    return second
