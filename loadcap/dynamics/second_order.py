r"""Second derivatives of the inverse dynamics, for a second-order (SQP / SLQP) step.

Pinocchio's Python bindings expose first-order RNEA derivatives only
(``computeRNEADerivatives``); the second derivatives here are built from them, using the
structure of the inverse dynamics to make most blocks exact:

.. math::

    \tau(q, v, a; m) = M(q) a + b(q, v) + g(q), \qquad b \text{ quadratic in } v,

and the torques are affine in the payload mass, ``tau = tau_robot + m w``.

For one check point with state ``x = (q, v, a)`` (``3n``) and multipliers ``lam`` (``n``),
the Lagrangian term is ``L(x) = lam . tau(x; m)``.  ``computeRNEADerivatives`` returns
``X = (D_q, D_v, M)`` (``dtau/dq``, ``dtau/dv``, ``dtau/da``); one sweep of central
differences of ``X`` in each joint coordinate ``theta_i`` (step :data:`Q_STEP`, through
``robot.configurations`` so continuous joints, ``nq = 2``, work) gives every block, with
``dM[j, k, i] = d M_jk / d theta_i``:

``q-q``
    ``H_qq[i, :] = lam^T d D_q / d theta_i``, symmetrised.
``q-v``
    ``H_qv[i, j] = (lam^T d D_v / d theta_i)_j``.
``q-a``
    ``H_qa[i, j] = P[i, j] = (lam^T d M / d theta_i)_j``, i.e. ``d (M lam)_j / d theta_i``.
``v-v``
    ``lam . b(q, v)`` is a quadratic form in ``v`` whose matrix is the Christoffel form
    ``H_vv[j, k] = sum_r lam_r (dM[r, j, k] + dM[r, k, j] - dM[j, k, r])
    = P[k, j] + P[j, k] - sum_r lam_r dM[j, k, r]``: no call of its own.
``a-a``, ``v-a``
    zero: ``tau`` is affine in ``a`` and ``M`` does not depend on ``v``.  Exact.
armature
    ``diag(armature) a`` (reflected rotor inertia, Pinocchio's ``model.armature``) is
    linear in ``a`` and constant in ``q``: it cancels in every difference, and adds
    nothing to the payload's (its unit model has none).

Truncation ``O(h^2)`` and rounding ``O(eps / h)``: about ``1e-11``-``1e-10`` of the Hessian's
largest entry on the seed arm, a UR5 and a Panda (``tests/test_second_order.py`` asserts
``1e-8`` for q-q, ``1e-9`` for the rest, against fourth-order differences of the first
derivatives).  For a continuous joint Pinocchio works on ``(cos theta, sin theta)``; every
joint's group (SO(2) or R) is abelian, so the derivative along its tangent is the partial
derivative in ``theta``, and all blocks are the Hessian in the one-per-DOF coordinates
``theta`` that the LP's columns hold.

Cost per check point: ``2 n`` calls of ``computeRNEADerivatives`` (the earlier design took
``4 n + 1``: exact polarisation in ``v`` for q-v and v-v, a call for q-a, then the q-q
sweep), the contractions done for all check points at once; :func:`payload_gradient`
needs one.  Measured on 144 random check points (one run, a shared 2-core machine): UR5
74 -> 27 ms, Panda with fingers locked 92 -> 47 ms, Kinova 93 -> 25 ms a Hessian, the
blocks agreeing with the earlier design to 2e-11 of the largest entry.  The forward
differences (``forward=True``) take ``n + 1``, or ``n`` when the caller passes the
linearisation it has at the same states (``at=``, the interior-point phase's: its derivatives
are the base point, bit-identical).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from ..errors import InputError
from ..trajectory import CheckPoints
from .pinocchio_ import Linearisation, PinocchioDynamics, _as_nodes, symmetric_from_upper

if TYPE_CHECKING:  # transcription imports the dynamics: no import at run time
    from ..transcription import Layout

#: Step of the central differences of the q-q block, rad (m for prismatic joints).
#: Truncation ``h^2 / 6 |d^3 L|`` and rounding ``eps |dL| / h`` balance near
#: ``eps^(1/3) ~ 6e-6``; 1e-5 keeps both near 1e-10 of the block's scale.
Q_STEP = 1e-5
#: Step of the forward differences (``forward=True``), rad (m): truncation ``h / 2 |d^3 L|``
#: and rounding ``2 eps |dL| / h`` leave ~1e-7 of the block's scale at 1e-7 (measured on a
#: UR5: tests/test_second_order.py), against ~1e-10 for the central ones.
FORWARD_STEP = 1e-7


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


def lagrangian_hessian(
    dynamics: PinocchioDynamics,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    lam: np.ndarray,
    payload_kg: float,
    forward: bool = False,
    at: Linearisation | None = None,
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
    forward : bool
        The position derivatives by forward differences (``n + 1`` RNEA-derivative calls a
        check point instead of ``2 n``; ~1e-7 of the block's scale instead of ~1e-10).
    at : Linearisation, optional
        ``dynamics.linearise(q, v, a, payload_kg)`` when the caller has it: its derivatives
        are the forward differences' base point (``n`` calls a check point, not ``n + 1``).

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
    if forward:
        base = None if at is None else dynamics.rnea_derivatives_of(at)
        derivatives = _forward_sweep(model, dynamics.robot, q, v, a, base)
    else:
        derivatives = _position_sweep(model, dynamics.robot, q, v, a)
    # derivatives[c, i, (D_q, D_v, M)]
    # P[c, i, j] = d (M lam)_j / dq_i, and the rest of each block, contracted with lam
    h_qq = np.einsum("cr,cirj->cij", lam, derivatives[:, :, 0])
    h_qv = np.einsum("cr,cirj->cij", lam, derivatives[:, :, 1])
    p = np.einsum("cr,cirj->cij", lam, derivatives[:, :, 2])
    # Christoffel form: d^2 (lam . b) / dv_j dv_k = P[k, j] + P[j, k] - lam . dM[j, k] / dq
    h_vv = p + p.transpose(0, 2, 1) - np.einsum("cr,crjk->cjk", lam, derivatives[:, :, 2])
    H = np.empty((C, 3 * n, 3 * n))
    qs, vs, as_ = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    H[:, qs, qs] = 0.5 * (h_qq + h_qq.transpose(0, 2, 1))
    H[:, qs, vs] = h_qv
    H[:, vs, qs] = h_qv.transpose(0, 2, 1)
    H[:, qs, as_] = p
    H[:, as_, qs] = p.transpose(0, 2, 1)
    H[:, vs, vs] = 0.5 * (h_vv + h_vv.transpose(0, 2, 1))
    H[:, vs, as_] = 0.0
    H[:, as_, vs] = 0.0
    H[:, as_, as_] = 0.0
    return H


def _position_sweep(model: pin.Model, robot, q, v, a) -> np.ndarray:
    """Central differences in each joint coordinate of ``(D_q, D_v, M)``.

    Returns
    -------
    (C, n, 3, n, n) array
        ``[c, i, k] = (X_k(theta_c + h e_i) - X_k(theta_c - h e_i)) / (2 h)`` with
        ``X = (dtau/dq, dtau/dv, M)`` from ``computeRNEADerivatives`` at ``(v_c, a_c)``,
        ``h =`` :data:`Q_STEP`; ``M`` symmetrised.  ``2 n`` calls a check point.
    """
    n = q.shape[1]
    offsets = Q_STEP * np.concatenate([np.eye(n), -np.eye(n)])  # (2n, n): +h e_i, -h e_i
    raw = _derivatives_at(model, robot, q, v, a, offsets)
    return (raw[:, :n] - raw[:, n:]) / (2 * Q_STEP)


def _forward_sweep(model: pin.Model, robot, q, v, a, base=None) -> np.ndarray:
    """:func:`_position_sweep` by forward differences: ``[c, i, k] = (X_k(theta_c + h e_i)
    - X_k(theta_c)) / h``, ``h =`` :data:`FORWARD_STEP`; ``n + 1`` calls a check point, ``n``
    when ``base`` ``(C, 3, n, n)`` holds ``X(theta_c)`` (as :func:`_derivatives_at` gives it)."""
    n = q.shape[1]
    if base is None:
        offsets = FORWARD_STEP * np.concatenate([np.eye(n), np.zeros((1, n))])  # +h e_i, base
        raw = _derivatives_at(model, robot, q, v, a, offsets)
        return (raw[:, :n] - raw[:, n:]) / FORWARD_STEP
    raw = _derivatives_at(model, robot, q, v, a, FORWARD_STEP * np.eye(n))
    return (raw - base[:, None]) / FORWARD_STEP


def _derivatives_at(model: pin.Model, robot, q, v, a, offsets) -> np.ndarray:
    """``(D_q, D_v, M)`` from ``computeRNEADerivatives`` at each check point's joint
    coordinates moved by each row of ``offsets`` ``(k, n)``, at its ``(v_c, a_c)``:
    ``(C, k, 3, n, n)``, ``M`` symmetrised."""
    C, n = q.shape
    k_count = offsets.shape[0]
    theta = (q[:, None, :] + offsets[None]).reshape(-1, n)
    configs = robot.configurations(theta).reshape(C, k_count, -1)
    data = model.createData()
    rnea_derivatives = pin.computeRNEADerivatives
    raw = np.empty((C, k_count, 3, n, n))
    for c in range(C):
        vc, ac, out, cfg = v[c], a[c], raw[c], configs[c]
        for k in range(k_count):
            out[k] = rnea_derivatives(model, data, cfg[k], vc, ac)
    raw[:, :, 2] = symmetric_from_upper(raw[:, :, 2])
    return raw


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
    (``PinocchioDynamics.unit_model``).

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
    model = dynamics.unit_model
    data = model.createData()
    configs = dynamics.robot.configurations(q)
    raw = np.empty((C, 3, n, n))  # [c, (dw/dq, dw/dv, dw/da)]
    for c in range(C):
        raw[c] = pin.computeRNEADerivatives(model, data, configs[c], v[c], a[c])
    raw[:, 2] = symmetric_from_upper(raw[:, 2])
    return np.einsum("cr,ckrj->ckj", lam, raw).reshape(C, 3 * n)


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
