r"""The second-order step: an equality-constrained QP on the LP's active set (SLQP).

Successive LP converges linearly at an optimum that is not a vertex of the linearised
problem (the usual case: the optimal motion rides some limits and is free elsewhere).  Once
an LP has found which limits are active, this module takes Newton steps on the KKT
conditions of the problem restricted to that *active set* (Byrd, Gould, Nocedal & Waltz's
SLQP; Nocedal & Wright, ch. 18): with the step ``d`` in the LP's columns
``(m, q, v, a)`` (:class:`~loadcap.transcription.Layout` without torque columns),

.. math::

    \min_d\; -d_m + \tfrac12 d^T (H + \delta D) d
    \quad\text{s.t.}\quad A d = b,\quad G_{\mathcal A} d = h_{\mathcal A}

where ``A d = b`` are the scheme's and the boundary equations, ``G_A d = h_A`` the active
rows of the linearised limits (actuator rows at the check points, joint ranges, control
points, holding rows) and active bounds, each held *on* its limit, and ``H`` the Hessian of
the Lagrangian ``sum_c lam_c . tau_c(x_c; m)`` with ``lam_{c,i} = sum_r z_{c,r,i}
c_tau_{r,i} / rhs_{r,i}`` from the active actuator rows' multipliers ``z``
(:mod:`loadcap.dynamics.second_order`; the payload-state coupling ``d^2 L / dm dx`` included).
``delta D`` is a small proximal regularisation (``D`` the inverse squared trust scales), so
that directions in which the Lagrangian is flat get no step.  The KKT system is solved by a
sparse LU factorisation of

.. math::

    \begin{pmatrix} H + \delta D & A^T & G_{\mathcal A}^T \\ A & -\epsilon I & 0 \\
    G_{\mathcal A} & 0 & -\epsilon I \end{pmatrix}
    \begin{pmatrix} d \\ y \\ z \end{pmatrix} =
    \begin{pmatrix} e_m \\ b \\ h_{\mathcal A} \end{pmatrix}

(``epsilon`` tiny: dependent rows, such as a fixed start on a range limit, are solved in the
least-squares sense).  A row whose multiplier ``z`` comes out negative wants to leave its
limit: it is dropped and the system solved again.  :func:`build_eqp` assembles, :func:`solve_eqp`
solves; the loop in :mod:`loadcap.ilp` judges each step by the true payload of the trial.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .actuators import ActuatorModel
from .dynamics.second_order import lagrangian_hessian, payload_gradient, stencil_hessian
from .trajectory import CheckPoints, Trajectory
from .transcription import Boundary, Layout, TrustRegion, build_lp

#: a row is active when its slack (limit use below 1, or rad / rad/s for linear rows) is
#: at most this at the LP's solution
ACTIVE_TOLERANCE = 1e-7
#: dual regularisation of the KKT matrix (rows are normalised: 1 is the limit)
DUAL_REGULARISATION = 1e-11


@dataclass
class ActiveSet:
    """Rows of the linearised limits held on their limit, and bounds held at their value.

    Attributes
    ----------
    rows : (A,) int array
        Indices of the active rows of ``problem.G``.
    upper, lower : (B,) int arrays
        Columns at their upper / lower bound (joint ranges at the nodes, ``m >= 0``).
    """

    rows: np.ndarray
    upper: np.ndarray
    lower: np.ndarray

    def size(self) -> int:
        return int(self.rows.size + self.upper.size + self.lower.size)

    def union(self, other: ActiveSet) -> ActiveSet:
        return ActiveSet(
            np.union1d(self.rows, other.rows),
            np.union1d(self.upper, other.upper),
            np.setdiff1d(np.union1d(self.lower, other.lower), np.union1d(self.upper, other.upper)),
        )


def find_active(problem, d: np.ndarray, tolerance: float = ACTIVE_TOLERANCE) -> ActiveSet:
    """The rows and bounds of ``problem`` (an EQP system from :func:`build_eqp`) that ``d``
    holds on their limit.  ``d`` may be longer than the system (an LP's step with torque
    or slack columns after ``(m, q, v, a)``): only its first columns are read."""
    size = problem.q.size
    d = np.asarray(d[:size], dtype=float)
    slack = problem.h - problem.G @ d
    rows = np.flatnonzero(slack <= tolerance)
    finite_up = problem.ub < 0.5 * BIG
    finite_lo = problem.lb > -0.5 * BIG
    upper = np.flatnonzero(finite_up & (problem.ub - d <= tolerance * (1 + np.abs(problem.ub))))
    lower = np.flatnonzero(finite_lo & (d - problem.lb <= tolerance * (1 + np.abs(problem.lb))))
    lower = np.setdiff1d(lower, upper)  # a fixed column is held once
    return ActiveSet(rows, upper, lower)


def at_limit(problem, tolerance: float = 1e-9) -> ActiveSet:
    """The rows and bounds of ``problem`` on which ``d = 0`` (the iterate) sits."""
    return find_active(problem, np.zeros(problem.q.size), tolerance)


#: bound of the wide box of the EQP system (no trust region: the loop judges the step)
BIG = 1e9


@dataclass
class EQPStep:
    """The outcome of one equality-constrained QP.

    Attributes
    ----------
    d : (N,) array
        Newton step in the columns ``(m, q, v, a)`` (before the ratio test).
    predicted : float
        Payload gain of the full step, ``d_m`` (kg).
    z_rows : (A,) array
        Multipliers of the active rows of ``G`` (kg per unit of limit use), all >= 0.
    active : ActiveSet
        The set after dropping rows whose multiplier was negative.
    dropped : int
        Number of rows (and bounds) dropped.
    fraction : float
        Largest fraction of ``d`` within every other linearised limit.
    """

    d: np.ndarray
    predicted: float
    z_rows: np.ndarray
    active: ActiveSet
    dropped: int
    fraction: float


def torque_multipliers(
    z_rows: np.ndarray, rows: np.ndarray, actuator_rows: int, ct: np.ndarray, C: int
) -> np.ndarray:
    """``lam (C, n)`` from the multipliers of the active rows: the first ``actuator_rows``
    rows of ``G`` are the actuator rows in ``(c, r, i)`` order, ``ct = c_tau / rhs (R, n)``."""
    R, n = ct.shape
    z_full = np.zeros(actuator_rows)
    mine = rows < actuator_rows
    z_full[rows[mine]] = z_rows[mine]
    return (z_full.reshape(C, R, n) * ct[None]).sum(axis=1)


def lagrangian_hessian_columns(dynamics, layout, points, states, lam, payload_kg) -> sp.spmatrix:
    """``H`` of the module docstring in the layout's columns (sparse, symmetric)."""
    q, v, a = states
    blocks = lagrangian_hessian(dynamics, q, v, a, lam, payload_kg)
    coupling = payload_gradient(dynamics, q, v, a, lam)
    return stencil_hessian(layout, points, blocks, coupling)


def solve_eqp(
    problem,
    active: ActiveSet,
    H: sp.spmatrix,
    regularisation: np.ndarray,
    max_drops: int = 4,
) -> EQPStep | None:
    """Solve the KKT system of the module docstring on ``active``, dropping the rows whose
    multiplier comes out negative (they want to leave their limit), then shorten the step
    to the largest fraction that keeps every other linearised limit (the ratio test of an
    active-set method: the first limit the step would cross stops it).

    Parameters
    ----------
    problem : qpsolvers.Problem
        The EQP system (:func:`build_eqp`): ``q`` the objective, ``A, b`` equalities,
        ``G, h`` the linearised limits, ``lb, ub`` bounds.
    active : ActiveSet
    H : sparse (N, N)
        Hessian of the Lagrangian (without regularisation).
    regularisation : (N,) array
        ``delta D`` (diagonal).
    max_drops : int
        Rounds of dropping negative multipliers.

    Returns
    -------
    EQPStep, or None when the KKT matrix is singular or no round left every multiplier
    non-negative.
    """
    N = problem.q.size
    eye = sp.identity(N, format="csr")
    Hreg = (H + sp.diags(regularisation)).tocsc()
    n_eq = problem.A.shape[0]
    dropped = 0
    for _ in range(max_drops + 1):
        bounds = sp.vstack([eye[active.upper], -eye[active.lower]], format="csr")
        J = sp.vstack([problem.A, problem.G[active.rows], bounds], format="csc")
        rhs_c = np.concatenate(
            [problem.b, problem.h[active.rows], problem.ub[active.upper], -problem.lb[active.lower]]
        )
        K = sp.bmat(
            [[Hreg, J.T], [J, -DUAL_REGULARISATION * sp.identity(J.shape[0])]], format="csc"
        )
        try:
            solution = spla.splu(K, permc_spec="COLAMD").solve(
                np.concatenate([-problem.q, rhs_c])
            )
        except RuntimeError:  # exactly singular
            return None
        if not np.all(np.isfinite(solution)):
            return None
        d = solution[:N]
        z = solution[N + n_eq :]
        z_rows, z_bounds = z[: active.rows.size], z[active.rows.size :]
        floor = -1e-9 * max(1.0, float(np.abs(z).max(initial=0.0)))
        keep_rows, keep_bounds = z_rows >= floor, z_bounds >= floor
        if keep_rows.all() and keep_bounds.all():
            return EQPStep(d, float(d[0]), z_rows, active, dropped, _fraction(problem, d, active))
        dropped += int((~keep_rows).sum() + (~keep_bounds).sum())
        nu = active.upper.size
        active = ActiveSet(
            active.rows[keep_rows], active.upper[keep_bounds[:nu]], active.lower[keep_bounds[nu:]]
        )
    return None


def _fraction(problem, d: np.ndarray, active: ActiveSet) -> float:
    """Largest ``alpha`` in [0, 1] with ``alpha d`` within every linearised row and bound
    outside ``active`` (``d = 0`` is within them: the iterate is feasible; the active ones
    the step keeps on their limit)."""
    alpha = 1.0
    Gd = problem.G @ d
    Gd[active.rows] = 0.0
    h = np.maximum(problem.h, 0.0)
    cross = Gd > h + 1e-10
    if cross.any():
        alpha = min(alpha, float((h[cross] / Gd[cross]).min()))
    for bound, sign, held in ((problem.ub, 1.0, active.upper), (problem.lb, -1.0, active.lower)):
        room = sign * bound
        step = sign * d
        step[held] = 0.0
        cross = step > np.maximum(room, 0.0) + 1e-10
        if cross.any():
            alpha = min(alpha, float((np.maximum(room[cross], 0.0) / step[cross]).min()))
    return max(alpha, 0.0)


def build_eqp(
    trajectory: Trajectory,
    payload_kg: float,
    lin,
    actuators: ActuatorModel,
    boundary: Boundary,
    points: CheckPoints,
    holding=None,
    exact_rhs: bool = False,
):
    """The linearised problem about ``(trajectory, payload_kg)`` without a trust region:
    the LP of :func:`~loadcap.transcription.build_lp` in the columns ``(m, q, v, a)``
    (torques substituted), its bounds only the joint ranges and ``m >= 0``.  With
    ``exact_rhs`` the linear rows keep right-hand sides below 0 where the iterate exceeds
    them (:attr:`Layout.exact_rhs`; an infeasible start of the interior-point phase).

    Returns
    -------
    problem : qpsolvers.Problem
        ``G``'s first ``C r n`` rows are the actuator rows in ``(c, r, i)`` order.
    layout : Layout
    """
    K, n = trajectory.nodes, trajectory.n
    layout = Layout(K, n, checks=points.count, exact_rhs=exact_rhs)
    unit = TrustRegion(1.0, 1.0, 1.0, 1.0, 1.0)
    problem = build_lp(
        layout, trajectory, payload_kg, lin, actuators, boundary, unit, points=points,
        holding=holding,
    )
    sl = layout.slices()
    x0 = layout.pack(trajectory, payload_kg)
    lb = np.full(layout.size, -BIG)
    ub = np.full(layout.size, BIG)
    lb[0] = -payload_kg
    lo = np.tile(boundary.lower, K) - x0[sl["q"]]
    hi = np.tile(boundary.upper, K) - x0[sl["q"]]
    lb[sl["q"]] = np.where(np.isfinite(lo), lo, -BIG)
    ub[sl["q"]] = np.maximum(np.where(np.isfinite(hi), hi, BIG), lb[sl["q"]])
    problem.lb, problem.ub = lb, ub
    return problem, layout
