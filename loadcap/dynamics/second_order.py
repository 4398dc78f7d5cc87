r"""Second derivatives of the inverse dynamics, for a second-order (SQP / SLQP) step.

Pinocchio's Python bindings expose first-order RNEA derivatives only
(``computeRNEADerivatives``); the second derivatives here are built from them, using the
structure of the inverse dynamics to make most blocks exact:

.. math::

    \tau(q, v, a; m) = M(q) a + b(q, v) + g(q), \qquad b \text{ quadratic in } v,

and the torques are affine in the payload mass, ``tau = tau_robot + m w``.

For one check point with state ``x = (q, v, a)`` (``3n``) and multipliers ``lam`` (``n``),
the Lagrangian term is ``L(x) = lam . tau(x; m)``.  Its Hessian blocks
(``D_q, D_v`` are Pinocchio's ``dtau/dq, dtau/dv``; ``e_j`` the j-th unit vector):

``a-a``
    zero: ``tau`` is affine in ``a``.  Exact.
``q-a``
    ``d^2 L / dq_i da_j = d (M(q) lam)_j / dq_i``, i.e. ``H_aq = D_q(q, 0, lam)`` of the
    model *without gravity* (RNEA at zero rate and acceleration ``lam`` is ``M(q) lam``).
    Exact (to rounding).
``v-v``
    ``lam . b`` is a quadratic form in ``v``, ``lam . b = v^T B v / 2`` with ``B = H_vv``,
    so ``lam^T D_v(q, v) = (B v)^T`` is linear in ``v`` and
    ``B[j, :] = lam^T D_v(q, e_j, 0) = lam^T (D_v(q, v + s e_j) - D_v(q, v - s e_j)) / (2 s)``
    for any ``s`` (the second form reuses the calls of the q-v block).  Exact.
``q-v``
    ``G(v) = lam^T D_q(q, v, 0)`` of the model without gravity is quadratic in ``v``, so
    its central difference is exact (polarisation):
    ``H_qv[:, j] = (G(v + s e_j) - G(v - s e_j)) / (2 s)``, ``s = max(1, |v|_inf)``.  Exact.
armature
    ``diag(armature) a`` (reflected rotor inertia, Pinocchio's ``model.armature``) is
    linear in ``a`` and constant in ``q``: it adds nothing to any block (the loaded
    model's derivatives carry it unchanged), and nothing to the payload's (its unit model
    has none).
``q-q``
    central differences of the analytic gradient ``lam^T D_q(q, v, a)`` of the loaded model
    (with gravity) in the joint coordinates ``theta``, stepping through
    ``robot.configuration`` so continuous joints (``nq = 2``) work, step
    :data:`Q_STEP` (rad or m); symmetrised.  Truncation ``O(h^2)`` and rounding
    ``O(eps / h)``: about ``1e-10`` relative to the block's largest entry on the seed arm, a
    UR5 and a Panda (measured in ``tests/test_second_order.py``, asserted at ``1e-8``).

"Exact" means to rounding: against fourth-order differences of the first derivatives the
tests find <= 3e-12 of the Hessian's largest entry.  For a continuous joint Pinocchio works
on ``(cos theta, sin theta)``; every joint's group (SO(2) or R) is abelian, so the
derivative along its tangent is the partial derivative in ``theta``, and all blocks are the
Hessian in the one-per-DOF coordinates ``theta`` that the LP's columns hold.

Cost per check point: ``4 n + 1`` calls of ``computeRNEADerivatives`` (``2 n`` for q-q,
``2 n`` for q-v and v-v, one for q-a); :func:`payload_gradient` needs one.  Measured (CPU
time, min of 7 runs over 100 random check points, a shared 2-core machine, two sessions):
seed arm (n = 3) 64-66 us, UR5 (n = 6) 147-154 us, Panda with fingers locked (n = 7)
186-193 us per check point for :func:`lagrangian_hessian`; 16-22 us for
:func:`payload_gradient`, against 17-23 us for :meth:`PinocchioDynamics.linearise`.  A UR5
grid of 100 nodes with midpoints (199 check points) thus costs ~30 ms a Hessian, a Panda
one ~38 ms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from ..errors import InputError
from ..trajectory import CheckPoints
from .pinocchio_ import PinocchioDynamics, _as_nodes

if TYPE_CHECKING:  # transcription imports the dynamics: no import at run time
    from ..transcription import Layout

#: Step of the central differences of the q-q block, rad (m for prismatic joints).
#: Truncation ``h^2 / 6 |d^3 L|`` and rounding ``eps |dL| / h`` balance near
#: ``eps^(1/3) ~ 6e-6``; 1e-5 keeps both near 1e-10 of the block's scale.
Q_STEP = 1e-5


def _states(dynamics: PinocchioDynamics, q, v, a, lam=None):
    """Validate ``(C, n)`` states (and multipliers) with one node count."""
    n = dynamics.n
    arrays = [
        _as_nodes(q, n, "q (joint coordinates)"),
        _as_nodes(v, n, "v (joint rates)"),
        _as_nodes(a, n, "a (joint accelerations)"),
    ]
    if lam is not None:
        arrays.append(_as_nodes(lam, n, "lam (multipliers of the torques)"))
    counts = {x.shape[0] for x in arrays}
    if len(counts) != 1:
        shapes = ", ".join(str(x.shape) for x in arrays)
        raise InputError(f"q, v, a, lam must have one row per check point each; got {shapes}")
    return arrays


def _without_gravity(model: pin.Model) -> pin.Model:
    model = pin.Model(model)
    model.gravity = pin.Motion.Zero()
    return model


def unit_payload_model(dynamics: PinocchioDynamics) -> pin.Model:
    """The arm's kinematics with one kilogram of payload as its only mass.

    RNEA is linear in the bodies' inertias, so the RNEA of this model is exactly the torque
    per kilogram ``w(q, v, a)`` (gravity included) and its RNEA derivatives are ``dw/dx``.
    """
    robot = dynamics.robot
    model = pin.Model(robot.model)
    model.armature[:] = 0.0  # the rotor inertia does not grow with the payload
    for j in range(len(model.inertias)):
        model.inertias[j] = pin.Inertia.Zero()
    model.inertias[robot.payload_joint_id] = robot.payload_placement.act(
        dynamics.payload.inertia(1.0)
    )
    return model


def _symmetric(m: np.ndarray) -> np.ndarray:
    """Pinocchio fills the upper triangle of the mass matrix only."""
    return np.triu(m) + np.triu(m, 1).T


class _Evaluator:
    """``computeRNEADerivatives`` of one model, its results copied into given arrays."""

    def __init__(self, model: pin.Model, configuration) -> None:
        self.model = model
        self.data = model.createData()
        self.configuration = configuration  # theta (n,) -> Pinocchio configuration (nq,)
        self.n = model.nv

    def __call__(self, config, v, a, out: np.ndarray) -> None:
        """``out[0] = D_q``, and ``out[1] = D_v`` when ``out`` holds two, at a configuration."""
        # the derivatives are views of self.data, overwritten by the next call: copy
        derivatives = pin.computeRNEADerivatives(self.model, self.data, config, v, a)
        out[:] = derivatives[: out.shape[0]]


def _mass_block(flat: _Evaluator, config, lam) -> np.ndarray:
    """``H_aq[j, i] = d (M lam)_j / dq_i``: RNEA at zero rate, acceleration ``lam``, no
    gravity, is ``M(q) lam``."""
    out = np.empty((1, flat.n, flat.n))
    flat(config, np.zeros(flat.n), lam, out)
    return out[0]


def _rate_blocks(flat: _Evaluator, config, v, lam) -> tuple[np.ndarray, np.ndarray]:
    """``(H_qv, H_vv)`` by polarisation in ``v``: exact, the dynamics are quadratic in v."""
    n = flat.n
    s = max(1.0, float(np.abs(v).max()))
    zero = np.zeros(n)
    d = np.empty((2, n, 2, n, n))  # [sign, j, (D_q, D_v)] at v +- s e_j
    for j in range(n):
        step = np.zeros(n)
        step[j] = s
        flat(config, v + step, zero, d[0, j])
        flat(config, v - step, zero, d[1, j])
    g = lam @ d  # [sign, j, 0, i] = (lam^T D_q)_i, [sign, j, 1, i] = (lam^T D_v)_i
    h_qv = (g[0, :, 0] - g[1, :, 0]).T / (2 * s)
    h_vv = (g[0, :, 1] - g[1, :, 1]) / (2 * s)
    return h_qv, 0.5 * (h_vv + h_vv.T)


def _position_block(full: _Evaluator, theta, v, a, lam) -> np.ndarray:
    """``H_qq`` by central differences of ``lam^T D_q`` in ``theta``, symmetrised."""
    n = full.n
    cfg = full.configuration
    d = np.empty((2, n, 1, n, n))  # [sign, i, 0] = D_q at theta +- h e_i
    for i in range(n):
        step = np.zeros(n)
        step[i] = Q_STEP
        full(cfg(theta + step), v, a, d[0, i])
        full(cfg(theta - step), v, a, d[1, i])
    g = lam @ d[:, :, 0]  # [sign, i, o] = (lam^T D_q(theta +- h e_i))_o
    h = (g[0] - g[1]) / (2 * Q_STEP)
    return 0.5 * (h + h.T)


def lagrangian_hessian(
    dynamics: PinocchioDynamics,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    lam: np.ndarray,
    payload_kg: float,
) -> np.ndarray:
    """Hessian of ``lam_c . tau(q_c, v_c, a_c; m)`` in the state, per check point.

    Parameters
    ----------
    dynamics : PinocchioDynamics
    q, v, a : (C, n) arrays
        Joint coordinates ``theta`` (rad, m), rates (rad/s, m/s), accelerations
        (rad/s^2, m/s^2) at C check points.
    lam : (C, n) array
        Multipliers of the torques, per N m (N) of joint torque (force).
    payload_kg : float
        Payload mass, kg: the loaded model, as in :meth:`PinocchioDynamics.linearise`.

    Returns
    -------
    H : (C, 3n, 3n) array
        Symmetric; rows and columns ordered ``(q, v, a)``, ``H[c, i, j] = d^2 L_c /
        dx_i dx_j``, units ``[lam] N m / ([x_i] [x_j])``.  See the module docstring for each
        block and its accuracy.
    """
    q, v, a, lam = _states(dynamics, q, v, a, lam)
    C, n = q.shape
    model = dynamics.loaded_model(float(payload_kg))
    flat = _Evaluator(_without_gravity(model), dynamics.robot.configuration)
    full = _Evaluator(model, dynamics.robot.configuration)
    H = np.zeros((C, 3 * n, 3 * n))
    qs, vs, as_ = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    for c in range(C):
        config = flat.configuration(q[c])
        h_aq = _mass_block(flat, config, lam[c])
        h_qv, h_vv = _rate_blocks(flat, config, v[c], lam[c])
        H[c, as_, qs] = h_aq
        H[c, qs, as_] = h_aq.T
        H[c, qs, vs] = h_qv
        H[c, vs, qs] = h_qv.T
        H[c, vs, vs] = h_vv
        H[c, qs, qs] = _position_block(full, q[c], v[c], a[c], lam[c])
    return H


def payload_gradient(
    dynamics: PinocchioDynamics,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    lam: np.ndarray,
) -> np.ndarray:
    """Gradient of ``lam_c . w(q_c, v_c, a_c)`` in the state: the m-x Hessian block.

    ``w`` is the torque per kilogram of payload (``tau = tau_robot + m w``), so this is
    ``d^2 L / dm dx`` of ``L = sum_c lam_c . tau_c``, independent of ``m``.  Exact (to
    rounding): the RNEA derivatives of a model whose only mass is one kilogram of payload
    (:func:`unit_payload_model`).

    Parameters
    ----------
    dynamics : PinocchioDynamics
    q, v, a : (C, n) arrays
        Joint coordinates ``theta``, rates and accelerations at C check points.
    lam : (C, n) array
        Multipliers of the torques.

    Returns
    -------
    (C, 3n) array
        ``[c, :] = (lam_c^T dw/dq, lam_c^T dw/dv, lam_c^T dw/da)``, units
        ``[lam] N m / (kg [x])``.
    """
    q, v, a, lam = _states(dynamics, q, v, a, lam)
    C, n = q.shape
    model = unit_payload_model(dynamics)
    data = model.createData()
    cfg = dynamics.robot.configuration
    out = np.empty((C, 3 * n))
    for c in range(C):
        dq, dv, m = pin.computeRNEADerivatives(model, data, cfg(q[c]), v[c], a[c])
        out[c, :n] = lam[c] @ dq
        out[c, n : 2 * n] = lam[c] @ dv
        out[c, 2 * n :] = _symmetric(m) @ lam[c]
    return out


def stencil_matrix(layout: Layout, points: CheckPoints) -> sp.csr_matrix:
    """``S`` ``(3 n C, layout.size)``: the check points' states from the LP's columns.

    Row ``3 n c + (kind) n + i`` is ``q, v`` or ``a`` (kind 0, 1, 2) of joint ``i`` at check
    point ``c``, as ``points.stencil`` combines the node columns of ``layout``.
    """
    n, C = layout.n, points.count
    column_of = {"q": layout.q, "v": layout.v, "a": layout.a}
    rows, cols, vals = [], [], []
    joints = np.arange(n)
    for kind_index, kind in enumerate(("q", "v", "a")):
        for src, idx, weight in points.stencil[kind]:
            idx = np.asarray(idx)
            weight = np.asarray(weight, dtype=float)
            r = 3 * n * np.arange(C)[:, None] + kind_index * n + joints[None, :]
            rows.append(r.reshape(-1))
            cols.append(column_of[src](idx[:, None], joints[None, :]).reshape(-1))
            vals.append(np.repeat(weight, n))
    r, c_, w = (np.concatenate(x) for x in (rows, cols, vals))
    keep = w != 0.0
    return sp.csr_matrix((w[keep], (r[keep], c_[keep])), shape=(3 * n * C, layout.size))


def stencil_hessian(
    layout: Layout,
    points: CheckPoints,
    H: np.ndarray,
    Hm: np.ndarray | None = None,
) -> sp.csc_matrix:
    """The Hessian of ``sum_c lam_c . tau_c`` in the LP's columns.

    Each check point's state is ``x_c = S_c z`` for the LP's column vector ``z`` (the stencil
    of ``points``), so the state block is ``sum_c S_c^T H_c S_c``; the mass column 0 gets
    the coupling ``sum_c S_c^T Hm_c`` in its row and column (``d^2 / dm^2 = 0``: the
    torques are affine in the mass).  Columns other than ``m, q, v, a`` stay empty.

    Parameters
    ----------
    layout : loadcap.transcription.Layout
    points : CheckPoints
        The C check points of ``H``.
    H : (C, 3n, 3n) array
        Per check point Hessians (:func:`lagrangian_hessian`); symmetrised here.
    Hm : (C, 3n) array, optional
        Per check point m-x coupling (:func:`payload_gradient`); default none.

    Returns
    -------
    scipy.sparse.csc_matrix ``(layout.size, layout.size)``
        Symmetric, banded in the node columns.
    """
    n, C = layout.n, points.count
    H = np.asarray(H, dtype=float)
    if H.shape != (C, 3 * n, 3 * n):
        raise InputError(
            f"H: expected shape ({C}, {3 * n}, {3 * n}) (check points, 3n, 3n), got {H.shape}"
        )
    S = stencil_matrix(layout, points)
    N = 3 * n
    r = (np.arange(C)[:, None, None] * N + np.arange(N)[None, :, None]).repeat(N, axis=2)
    c_ = (np.arange(C)[:, None, None] * N + np.arange(N)[None, None, :]).repeat(N, axis=1)
    blocks = sp.csr_matrix(
        (0.5 * (H + H.transpose(0, 2, 1)).reshape(-1), (r.reshape(-1), c_.reshape(-1))),
        shape=(C * N, C * N),
    )
    out = S.T @ blocks @ S
    out = (0.5 * (out + out.T)).tocsc()  # S^T (B S) is symmetric only to rounding
    if Hm is not None:
        Hm = np.asarray(Hm, dtype=float)
        if Hm.shape != (C, N):
            raise InputError(f"Hm: expected shape ({C}, {N}) (check points, 3n), got {Hm.shape}")
        g = S.T @ Hm.reshape(-1)  # (size,)
        j = np.flatnonzero(g)
        zeros = np.zeros(j.size, dtype=int)
        coupling = sp.csc_matrix(
            (
                np.concatenate([g[j], g[j]]),
                (np.concatenate([zeros, j]), np.concatenate([j, zeros])),
            ),
            shape=out.shape,
        )
        out = (out + coupling).tocsc()
    return out


def convexify(H_blocks: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Each block projected onto ``{X = X^T, X >= floor I}``: eigenvalues clipped at ``floor``.

    Parameters
    ----------
    H_blocks : (C, N, N) array
        Per check point Hessians (symmetrised first).
    floor : float
        Smallest eigenvalue kept, in the blocks' units (>= 0 for a convex QP).

    Returns
    -------
    (C, N, N) array
        The nearest (Frobenius norm) symmetric matrices with spectra ``>= floor``.
    """
    H = np.asarray(H_blocks, dtype=float)
    if H.ndim != 3 or H.shape[1] != H.shape[2]:
        raise InputError(f"H_blocks: expected shape (C, N, N), got {H.shape}")
    if not np.isfinite(floor):
        raise InputError(f"floor must be a finite number, got {floor!r}")
    w, V = np.linalg.eigh(0.5 * (H + H.transpose(0, 2, 1)))
    return np.einsum("cij,cj,ckj->cik", V, np.maximum(w, floor), V)
