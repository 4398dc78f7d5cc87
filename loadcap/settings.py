"""Solver settings: every tolerance and trust-region number in one documented place.

All trust-region radii are dimensionless: a radius ``r`` lets each variable move by ``r``
times the scale of its kind (see :mod:`loadcap.ilp`): joint positions by ``r * S_q``,
rates by ``r * S_q / T``, accelerations by ``r * S_q / T**2``, where ``S_q`` is the largest
joint displacement of the motion (1 rad if nothing moves) and ``T`` the duration.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from .errors import InputError, SolverError

SCHEMES = ("trapezoid", "euler")
TERMINALS = ("hard", "soft")
#: how the ends of the motion are treated (see :mod:`loadcap.holding`)
ENDS = ("held", "free")
#: largest number of nodes accepted (memory and time grow linearly; 2000 nodes of a 7-DOF
#: arm is an LP of ~42 000 variables, still a few seconds per LP)
MAX_NODES = 2000
#: largest number of starting trajectories (:mod:`loadcap.multistart`)
MAX_STARTS = 64


@dataclass
class SolverSettings:
    """Settings of the iterative LP, its stopping rule and the verification.

    Attributes
    ----------
    nodes : int
        Number of time points K (>= 2) of the transcription, start and goal included.
    scheme : {"trapezoid", "euler"}
        Transcription of ``qdot = v, vdot = a`` (see :mod:`loadcap.transcription`).
    terminal : {"hard", "soft"}
        ``hard``: the goal state is an equality. ``soft``: the seed's slacks
        ``e >= |Y(t_f) - Y_goal|`` priced in the objective ``-m + W.e``.
    ends : {"held", "free"}
        ``held`` (default): the payload must also be held at rest at the start and at the
        goal (``v = 0``, ``a = 0``: the holding torque within every actuator row), so the
        answer is a payload the arm can pick up and put down.  ``free``: the classic
        formulation of Wang & Ravani and the seed paper, positions and rates fixed at the
        ends and nothing asked of the arm before ``t = 0`` or after ``t_f``; its answer can
        exceed what the arm holds at rest.  An end with a non-zero rate is never held.
    position_weight : float, kg/rad (kg/m)
        ``W`` of the terminal position error (soft terminal), > 1.  It must outweigh what
        staying short of the goal would gain: on the seed task not moving at all carries
        ~890 kg instead of ~86 kg, i.e. ~1500 kg per rad of error, so the default is 1e4.
    velocity_weight : float, kg/(rad/s)
        ``W`` of the terminal velocity error (soft terminal), > 1; default 1e3.
    lp_solver : str
        qpsolvers back-end of the LPs: ``"clarabel"`` (default) or ``"highs"``, ...
    max_iterations : int
        Largest number of LPs (restoration phase included).
    time_limit_s : float, s
        Wall-clock budget of the loop; the best verified iterate so far is returned.
    initial_trust_radius, min_trust_radius, max_trust_radius : float, dimensionless
        Trust region on the step; the loop stops as ``stalled`` below the minimum.
    accept_ratio : float
        A step is taken when actual / predicted improvement >= this.
    grow_ratio, shrink_ratio : float
        Above ``grow_ratio`` (and with the step on the trust boundary) the radius doubles;
        below ``shrink_ratio`` it halves.
    step_damping : float, dimensionless
        Experimental, off (0) by default: an l1 price on the acceleration step, in units
        of ``max(1 kg, m) / (K n)`` per scaled acceleration.  Relaxed tenfold whenever the
        damped LP stalls and dropped before convergence is declared.  Measured: it
        changes which local optimum is reached (seed task 85.1 kg instead of 86.4 kg).
    proximal_weight : float, dimensionless
        Experimental, off (0) by default: a proximal term ``sigma/2 |d / S|^2`` with
        ``sigma = proximal_weight * max(1 kg, m)`` turns the LPs into QPs that avoid the
        trust-box corners; ``sigma`` adapts with the ratio test and is dropped (pure LPs)
        before convergence is declared.  Measured (UR5, 50 nodes): 1.0 converges in ~70
        subproblems to a local optimum of 47.4 kg where pure LPs need ~300 to reach
        47.8 kg; on the seed task it ends at the 85.0 kg optimum (pure LPs: 86.4 kg) and
        on the Panda its QPs are slow.  Kept for study, not the default.
    interior_point : bool
        The second-order phase (default on, :mod:`loadcap.interior`): once the LPs have
        found a feasible trajectory and their gain has fallen below ``interior_trigger``,
        primal-dual interior-point Newton steps with the exact Hessian of the Lagrangian
        finish the solve from there (every iterate strictly within the limits); its answer
        is taken when its closed-form payload beats the LPs'.  Measured on the seed task at
        100 nodes: from the 10th LP's 84.95 kg to 86.4728 kg (the optimum an independent
        IPOPT solve finds, to 6 digits) in ~45 Newton steps.
    interior_steps : int
        Largest number of Newton steps of the phase.
    interior_smoothing : float, dimensionless
        Weight ``w`` of the phase's proximal term on its steps' changes of the accelerations
        between consecutive nodes, ``w/2 max(1 kg, m) |Delta d_a / S_a|^2`` (see
        :class:`loadcap.interior.InteriorPoint`): it holds back a ringing of the node
        accelerations that the trapezoid leaves almost free, along which the Newton steps
        otherwise wander.  Measured, 1e-8 against 0: the phase's steps on classic 6- and
        7-DOF transfers 69 -> 45 (UR5), 80 (out of steps) -> 49 (xArm7), and no refinement
        where two were needed (Panda lift), at 0.01-0.3 % of the payload (the ringing the
        exact optimum of the transcription rides); 0 solves the transcription exactly, slower.
        Applied under the trapezoid only (explicit Euler has no such mode).
    interior_trigger : float, dimensionless
        The phase starts after an accepted LP that gained less than this fraction of the
        payload (or at LP stationarity), once at least three LPs of the payload phase were
        accepted.
    second_order : bool
        Experimental, off by default: after an accepted LP, take Newton steps on the KKT
        conditions of the LP's active set (an equality-constrained QP with the Hessian of the
        Lagrangian, :mod:`loadcap.eqp`), each shortened to the first linearised limit it
        would cross and judged by the true payload of its trial, like an LP's.  Measured:
        the steps' model is accurate (actual / predicted gain 0.99-1.00 on the seed task) but
        a new limit blocks each one after a small fraction, so the seed task takes 61
        subproblems (86.418 kg) instead of 31 (86.423 kg); see the closing note of issue 10.
    second_order_steps : int
        Largest number of consecutive second-order steps before the next LP.
    second_order_regularisation : float, dimensionless
        ``delta`` of the proximal term ``delta max(1 kg, m) |d / S|^2 / 2`` that keeps the
        second-order step out of directions in which the Lagrangian is flat.
    progress_window : int
        The progress rule: converged also when the payload gained less than
        ``progress_tolerance`` (relative) over the last ``progress_window`` subproblems of
        the payload phase (0: off).  Successive LP converges linearly at an optimum that is
        not a vertex, and its tail adds fractions of a percent over hundreds of LPs (a UR5
        transfer: 0.8 % over 220 LPs); the message of such a result names the rule.
    progress_tolerance : float, dimensionless
        See ``progress_window``.
    step_tolerance : float, dimensionless
        Converged when the scaled step (inf-norm) is below this ...
    improvement_tolerance : float, dimensionless
        ... or when the LP, over a trust region of radius 1, can gain less than
        ``improvement_tolerance * max(1 kg, m)`` (estimated as ``predicted / min(r, 1)``,
        an upper bound since the LP's gain is concave in the radius).  The default 1e-4
        (0.01 %) is far below the discretisation error of any practical grid.
    violation_tolerance : float, dimensionless
        Largest limit use above 1 at the nodes (and hard-goal error, rad, rad/s) accepted
        for ``converged``.
    midpoint_limits : bool
        Enforce the limits at the interval midpoints too (on the state the scheme
        interpolates there), not only at the nodes.  This removes the trapezoid's
        alternating-acceleration mode (``a_k = (-1)^k c`` leaves every node's q and v
        unchanged while it changes every node's torque, and an LP exploits it) and halves
        the excess of the limits between nodes; it doubles the actuator rows.
    torque_columns : bool
        Give the LP the torques as columns tied to the state by the linearised dynamics
        (equality rows), rather than substituting them into the actuator rows: the same
        LP, with far fewer nonzeros when a joint has several limit rows.
    dense_factor : int
        Verification grid is this many times denser than the nodes.
    dense_tolerance : float, dimensionless
        Largest limit use above 1 accepted on the dense grid.  A discretised optimum meets
        the limits between the points where they are enforced only to first order in the
        step: with the limits at the nodes only, the seed task (trapezoid) reaches
        1.029 / 1.016 / 1.007 / 1.003 at 50 / 100 / 200 / 400 nodes; with the midpoints
        enforced too (the default) 1.0006 at 25 nodes and 1.0009 at 100; explicit Euler is
        first order either way (1.022 at 100 nodes, 1.011 at 200).  The default 0.02 accepts
        the trapezoid at any practical grid and Euler from about 150 nodes; buy accuracy with
        ``nodes``.
    correction_tolerance : float, dimensionless
        Largest ``|tau_LP - tau_correction|`` relative to the torque limit accepted.
    grid_continuation : bool
        Solve on coarser grids first, each answer interpolated onto the next grid as its
        start, so that most subproblems are small (:mod:`loadcap.continuation`); the
        answer is always that of the requested ``nodes`` (or of a refinement of it).
    coarse_nodes : int
        Fewest nodes of a continuation grid (>= 5).
    grid_ratio : float, dimensionless
        Ratio of the interval counts of successive continuation grids (>= 2): 100 nodes with
        ratio 4 and ``coarse_nodes`` 25 solve on 26 then 100 nodes.
    coarse_improvement_tolerance : float, dimensionless
        ``improvement_tolerance`` of the coarse grids (the larger of the two is used): a
        coarse answer only has to be a good start.
    max_refinements : int
        When a converged answer fails the verification only on checks a finer grid can fix
        (dense grid, joint ranges between the check points), the grid is refined
        (``K -> 2 K - 1``) and the answer re-solved from the interpolated one, up to this many
        times (0: never); ``unverified`` only once the cap is reached.
    point_refinement : bool
        Before halving the grid, refine where the excess is: when at most a quarter of the
        intervals exceed half the tolerance on the dense grid, check points are added at
        the dense point of largest excess in each of them and the answer re-solved warm on
        the same grid, up to three rounds a grid (only when ``max_refinements >= 1``).
    max_nodes : int
        Largest grid a refinement goes to (<= MAX_NODES).
    simulate : bool
        Compute the shooting defects of the verification (check 3,
        :func:`loadcap.verify.shooting_defects`): each interval integrated from its node
        under the LP torques and compared with the next node, relative to the motion;
        reported, never required for ``converged``.
    cross_check : bool
        Also compute the correction torques with the Rodrigues-Lagrange model.
    starts : int
        Number of starting trajectories (:mod:`loadcap.multistart`): the default start, bumps
        of each joint (mirror images skipped), random perturbations; screened on the coarse
        grid, the best finished on the requested one, on a process pool.  The answer is the
        best; the result's ``starts`` lists the distinct local optima found.  Default 1 (see
        the module for the measurements behind it).
    """

    nodes: int = 100
    scheme: str = "trapezoid"
    terminal: str = "hard"
    ends: str = "held"
    position_weight: float = 1e4
    velocity_weight: float = 1e3
    lp_solver: str = "clarabel"
    max_iterations: int = 300
    time_limit_s: float = math.inf
    initial_trust_radius: float = 0.5
    min_trust_radius: float = 1e-7
    max_trust_radius: float = 4.0
    accept_ratio: float = 0.05
    grow_ratio: float = 0.75
    shrink_ratio: float = 0.25
    step_damping: float = 0.0
    proximal_weight: float = 0.0
    interior_point: bool = True
    interior_steps: int = 80
    interior_smoothing: float = 1e-8
    interior_trigger: float = 2e-3
    second_order: bool = False
    second_order_steps: int = 12
    second_order_regularisation: float = 1e-6
    progress_window: int = 10
    progress_tolerance: float = 5e-4
    step_tolerance: float = 1e-6
    improvement_tolerance: float = 1e-4
    violation_tolerance: float = 1e-6
    midpoint_limits: bool = True
    torque_columns: bool = True
    dense_factor: int = 10
    dense_tolerance: float = 0.02
    correction_tolerance: float = 0.02
    grid_continuation: bool = True
    coarse_nodes: int = 25
    grid_ratio: float = 4.0
    coarse_improvement_tolerance: float = 1e-3
    max_refinements: int = 2
    point_refinement: bool = True
    max_nodes: int = 400
    simulate: bool = True
    cross_check: bool = True
    starts: int = 1

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`InputError` naming the first bad setting."""
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int):
            raise InputError(f"nodes must be an integer, got {self.nodes!r}")
        if not 2 <= self.nodes <= MAX_NODES:
            raise InputError(f"nodes must be between 2 and {MAX_NODES}, got {self.nodes}")
        if self.scheme not in SCHEMES:
            raise InputError(f"scheme must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")
        if self.terminal not in TERMINALS:
            raise InputError(
                f"terminal must be one of {', '.join(TERMINALS)}, got {self.terminal!r}"
            )
        if self.ends not in ENDS:
            raise InputError(
                f"ends must be one of {', '.join(ENDS)} (held: the payload held at rest at the "
                f"start and goal; free: the classic formulation), got {self.ends!r}"
            )
        for name in ("position_weight", "velocity_weight"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 1):
                raise InputError(
                    f"{name} must be a finite number > 1 (the seed's W > 1), got {value!r}"
                )
        self._check_integer("max_iterations", 1, "a positive integer")
        if not (isinstance(self.time_limit_s, (int, float)) and self.time_limit_s > 0):
            raise InputError(f"time_limit_s must be > 0 s, got {self.time_limit_s!r}")
        positive = (
            "initial_trust_radius",
            "min_trust_radius",
            "max_trust_radius",
            "step_tolerance",
            "improvement_tolerance",
            "violation_tolerance",
            "dense_tolerance",
            "correction_tolerance",
            "progress_tolerance",
            "interior_trigger",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a finite number > 0, got {value!r}")
        self._check_integer("interior_steps", 1, "a positive integer")
        smoothing = self.interior_smoothing
        if not (
            isinstance(smoothing, (int, float))
            and not isinstance(smoothing, bool)
            and math.isfinite(smoothing)
            and smoothing >= 0
        ):
            raise InputError(
                f"interior_smoothing must be a finite number >= 0 (0: off), got {smoothing!r}"
            )
        self._check_integer("progress_window", 0, "a non-negative integer (0: off)")
        if not self.min_trust_radius <= self.initial_trust_radius <= self.max_trust_radius:
            raise InputError("trust radii must satisfy min <= initial <= max")
        if not 0 < self.accept_ratio < self.shrink_ratio < self.grow_ratio < 1:
            raise InputError("ratios must satisfy 0 < accept_ratio < shrink_ratio < grow_ratio < 1")
        self._check_integer("dense_factor", 1, "a positive integer")
        self._check_integer("starts", 1, "a positive integer (1: one start)")
        if self.starts > MAX_STARTS:
            raise InputError(f"starts must be at most {MAX_STARTS}, got {self.starts}")
        self._validate_grids()
        if not isinstance(self.lp_solver, str) or not self.lp_solver:
            raise InputError(f"lp_solver must be a back-end name, got {self.lp_solver!r}")
        from .lp import available_lp_solvers  # qpsolvers lists what is installed

        known = available_lp_solvers()
        if self.lp_solver not in known:
            raise SolverError(
                f"lp_solver {self.lp_solver!r} is not an installed LP back-end; installed: "
                f"{', '.join(known)}"
            )

    def _validate_grids(self) -> None:
        """The continuation and refinement settings (:mod:`loadcap.continuation`)."""
        if not isinstance(self.point_refinement, bool):
            raise InputError(
                f"point_refinement must be true or false, got {self.point_refinement!r}"
            )
        if not isinstance(self.grid_continuation, bool):
            raise InputError(
                f"grid_continuation must be true or false, got {self.grid_continuation!r}"
            )
        for name, least, most in (
            ("coarse_nodes", 5, MAX_NODES),
            ("max_refinements", 0, 20),
            ("max_nodes", 2, MAX_NODES),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
                raise InputError(
                    f"{name} must be an integer between {least} and {most}, got {value!r}"
                )
        ratio = self.grid_ratio
        if not (isinstance(ratio, (int, float)) and math.isfinite(ratio) and ratio >= 2):
            raise InputError(
                f"grid_ratio must be a number >= 2 (each coarser grid has at most half the "
                f"intervals), got {ratio!r}"
            )
        tol = self.coarse_improvement_tolerance
        if not (isinstance(tol, (int, float)) and math.isfinite(tol) and 0 < tol < 1):
            raise InputError(
                f"coarse_improvement_tolerance must be a number in (0, 1), got {tol!r}"
            )

    def _check_integer(self, name: str, minimum: int, words: str) -> None:
        """Raise :class:`InputError` unless setting ``name`` is an integer >= ``minimum``."""
        value = getattr(self, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise InputError(f"{name} must be {words}, got {value!r}")

    def replace(self, **overrides) -> SolverSettings:
        """A copy with some settings changed (unknown names are an :class:`InputError`)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise InputError(
                f"unknown solver setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        data = asdict(self)
        data.update(overrides)
        return SolverSettings(**data)

    def to_dict(self) -> dict:
        data = asdict(self)
        if math.isinf(data["time_limit_s"]):
            data["time_limit_s"] = None
        return data

    @classmethod
    def from_dict(cls, data: dict) -> SolverSettings:
        data = dict(data)
        if data.get("time_limit_s") is None:
            data.pop("time_limit_s", None)
        return cls().replace(**data)
