r"""The interior-point phase's Newton matrix, assembled on one fixed pattern.

:mod:`loadcap.interior` solves, every step, with

.. math::

    K = \begin{pmatrix} H_L + J^T \Sigma J + \operatorname{diag}(\cdot) & A^T \\
    A & -\varepsilon I \end{pmatrix}

Every term is a sum over the check points of a small dense block in the check point's
*extended state* ``y_c = (m, q_c, v_c, a_c)`` (``L = 3 n + 1``; ``y_c = E_c z`` through the
scheme's stencil, :class:`loadcap.trajectory.CheckPoints`), plus the linear rows' part:

.. math::

    H_L + J^T \Sigma J = \sum_c E_c^T B_c E_c + G^T \operatorname{diag}(\sigma_G) G,
    \qquad
    B_c = \begin{pmatrix} 0 & h_{m,c}^T \\ h_{m,c} & H_c \end{pmatrix}
    + \sum_{r, i} \sigma_{c r i}\, g_{c r i} g_{c r i}^T

with ``H_c`` and ``h_{m,c}`` the Lagrangian's blocks (:mod:`loadcap.dynamics.second_order`)
and ``g_{cri} = (ct_{ri} u_{ci} + cv_{ri} e_{v_i})`` the gradient of actuator row
``(r, i)`` in ``y_c`` (``u_{ci} = (w_i, d tau_i / d(q, v, a))``, ``ct = c_tau / rhs``,
``cv = c_v / rhs``).  So ``K``'s entries are *linear* in the blocks ``B`` and in
``sigma_G``: :class:`NewtonPattern` builds, once per phase, the pattern of ``K`` and the two
sparse maps from ``B`` and ``sigma_G`` to its entries, and each step is two sparse
matrix-vector products and one scatter into the band storage of
:class:`loadcap.kkt.KKTFactor` (measured on a UR5 transfer at 100 nodes, 3,013 rows: the
assembly with scipy's sparse products and ``bmat`` and the conversion to the band took
~65 ms a step, against the band factorisation's 11 ms).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .dynamics.second_order import stencil_matrix
from .kkt import BandMap, KKTFactor


def extended_stencil(layout, points) -> sp.csr_matrix:
    """``E`` ``(C L, layout.size)``: row ``L c + l`` is entry ``l`` of ``y_c = (m, q_c,
    v_c, a_c)`` as a combination of the layout's columns (``L = 3 n + 1``)."""
    n, C = layout.n, points.count
    L = 3 * n + 1
    S = stencil_matrix(layout, points).tocoo()  # rows 3 n c + j
    c, j = np.divmod(S.row, 3 * n)
    rows = np.concatenate([L * np.arange(C), L * c + 1 + j])
    cols = np.concatenate([np.zeros(C, dtype=np.int64), S.col])
    vals = np.concatenate([np.ones(C), S.data])
    return sp.csr_matrix((vals, (rows, cols)), shape=(C * L, layout.size))


def _pairs_by_group(E: sp.csr_matrix, group_size: int):
    """For each group of ``group_size`` consecutive rows of ``E`` (one check point, or one
    row), every pair of its entries: ``(local row 1, local row 2, column 1, column 2,
    value 1 * value 2, group)``."""
    E = E.tocsr()
    E.sort_indices()
    counts = np.diff(E.indptr)
    row_of = np.repeat(np.arange(E.shape[0]), counts)
    group = row_of // group_size
    starts = np.searchsorted(group, np.arange(E.shape[0] // group_size + 1))
    sizes = np.diff(starts)
    # pairs (a, b) of entries within each group, vectorised over the groups
    pair_count = sizes**2
    owner = np.repeat(np.arange(sizes.size), pair_count)
    offset = np.arange(pair_count.sum()) - np.repeat(np.cumsum(pair_count) - pair_count, pair_count)
    size_of = sizes[owner]
    a = starts[owner] + offset // size_of
    b = starts[owner] + offset % size_of
    local = row_of % group_size
    return local[a], local[b], E.indices[a], E.indices[b], E.data[a] * E.data[b], owner


class NewtonPattern:
    """The phase's KKT matrix on a fixed pattern, with the maps of the module docstring.

    Parameters
    ----------
    layout : loadcap.transcription.Layout
        Columns ``(m, q, v, a)`` only (``layout.size == 1 + 3 K n``).
    points : CheckPoints
        The actuator rows' check points.
    G_linear : (R_G, N) sparse matrix
        The linear rows (constant over the phase).
    A : (E, N) sparse matrix
        The equalities.
    order : (N + E,) int array
        The band order (:func:`loadcap.kkt.time_order`).
    equation_regularisation : float
        ``epsilon`` of the lower right block.
    stencil : (C L, N) sparse matrix, optional
        :func:`extended_stencil` of ``layout`` and ``points`` (built when not given).
    """

    def __init__(
        self, layout, points, G_linear, A, order, equation_regularisation=1e-12, stencil=None
    ):
        N, E_rows = layout.size, A.shape[0]
        self.size = M = N + E_rows
        self.L = L = 3 * layout.n + 1
        self.C = C = points.count
        if stencil is None:
            stencil = extended_stencil(layout, points)
        l1, l2, p, q, val, c = _pairs_by_group(stencil, L)
        block_col = (c * L + l1) * L + l2
        _, _, gp, gq, gval, g_row = _pairs_by_group(sp.csr_matrix(G_linear), 1)
        A = sp.coo_matrix(A)
        diag = np.arange(M)
        rows = np.concatenate([p, gp, diag, N + A.row, A.col])
        cols = np.concatenate([q, gq, diag, A.col, N + A.row])
        keys, slot = np.unique(rows.astype(np.int64) * M + cols, return_inverse=True)
        slot = slot.reshape(-1)
        nnz = keys.size
        self.rows, self.cols = keys // M, keys % M
        n_b, n_g = p.size, gp.size
        self.block_map = sp.csr_matrix((val, (slot[:n_b], block_col)), shape=(nnz, C * L * L))
        self.linear_map = sp.csr_matrix(
            (gval, (slot[n_b : n_b + n_g], g_row)), shape=(nnz, G_linear.shape[0])
        )
        self.diagonal = slot[n_b + n_g : n_b + n_g + N]
        self.constant = np.zeros(nnz)
        self.constant[slot[n_b + n_g + N : n_b + n_g + M]] = -equation_regularisation
        np.add.at(self.constant, slot[n_b + n_g + M :], np.concatenate([A.data, A.data]))
        self.indptr = np.searchsorted(self.rows, np.arange(M + 1))
        self.band = BandMap(self.rows, self.cols, M, order)

    def values(self, blocks: np.ndarray, sigma_linear: np.ndarray, diagonal: np.ndarray):
        """The entries of ``K`` (in the pattern's order) for per check point blocks
        ``B`` ``(C, L, L)``, the linear rows' ``sigma_G`` ``(R_G,)`` and the diagonal
        ``(N,)`` added to the top left block."""
        out = self.block_map @ blocks.reshape(-1) + self.linear_map @ sigma_linear
        out += self.constant
        out[self.diagonal] += diagonal
        return out

    def with_diagonal(self, values: np.ndarray, extra: np.ndarray) -> np.ndarray:
        """``values`` with ``extra`` ``(N,)`` added to the top left block's diagonal."""
        out = values.copy()
        out[self.diagonal] += extra
        return out

    def matrix(self, values: np.ndarray) -> sp.csr_matrix:
        """``K`` as a sparse matrix."""
        return sp.csr_matrix((values, self.cols, self.indptr), shape=(self.size, self.size))

    def factor(self, values: np.ndarray) -> KKTFactor:
        """The factorisation of ``K`` (banded; SuperLU when the band is too wide)."""
        if self.band.banded:
            return KKTFactor.from_band(self.band, values)
        return KKTFactor(self.matrix(values).tocsc(), None)


def torque_gradients(lin) -> np.ndarray:
    """``u_ci = (w_i, d tau_i / d(q, v, a))`` per check point and joint, ``(C, n, L)``: the
    torques' gradients in the extended state ``y_c`` (module docstring)."""
    return np.concatenate([lin.w[:, :, None], lin.dtau_dq, lin.dtau_dv, lin.dtau_da], axis=2)


def actuator_blocks(U: np.ndarray, sigma: np.ndarray, ct: np.ndarray, cv: np.ndarray):
    """``sum_{r,i} sigma_cri g_cri g_cri^T`` per check point, ``(C, L, L)``.

    Parameters
    ----------
    U : (C, n, L) array
        :func:`torque_gradients` at the C check points.
    sigma : (C, R, n) array
        ``z / s`` of the actuator rows.
    ct, cv : (R, n) arrays
        ``c_tau / rhs`` and ``c_v / rhs``.
    """
    n = U.shape[1]
    alpha = np.einsum("cri,ri->ci", sigma, ct * ct)
    beta = np.einsum("cri,ri->ci", sigma, ct * cv)
    gamma = np.einsum("cri,ri->ci", sigma, cv * cv)
    out = np.einsum("ci,cix,ciy->cxy", alpha, U, U)
    v = 1 + n + np.arange(n)
    cross = beta[:, :, None] * U  # (C, n, L): beta_ci u_ci
    out[:, v, :] += cross
    out[:, :, v] += cross.transpose(0, 2, 1)
    out[:, v, v] += gamma
    return out


def lagrangian_blocks(H: np.ndarray, Hm: np.ndarray) -> np.ndarray:
    """The Lagrangian's blocks in ``y_c``: ``H`` ``(C, 3n, 3n)`` in ``(q, v, a)`` (symmetric,
    as :func:`~loadcap.dynamics.second_order.lagrangian_hessian` returns it) and the payload
    coupling ``Hm`` ``(C, 3n)`` as ``(C, L, L)`` (``d^2 / dm^2 = 0``)."""
    C, N, _ = H.shape
    out = np.zeros((C, N + 1, N + 1))
    out[:, 1:, 1:] = H
    out[:, 0, 1:] = Hm
    out[:, 1:, 0] = Hm
    return out


class RowJacobian:
    """The phase's rows' Jacobian ``J`` ``(C R n + R_G, N)`` as products, without the matrix.

    Actuator row ``(c, r, i)`` has the gradient ``g_cri = ct_ri u_ci + cv_ri e_{v_i}`` in
    ``y_c = E_c z`` (module docstring), so ``J z`` and ``J^T w`` are the stencil ``E``, one
    contraction with ``u`` per check point and the constant linear rows ``G``; the same
    numbers as the LP's actuator rows (:func:`loadcap.transcription.actuator_rows`) stacked
    on ``G``, at a tenth of the cost of building those (measured 7.5 ms a UR5 step at 100
    nodes for the sparse rows).

    Parameters
    ----------
    E : (C L, N) sparse matrix
        :func:`extended_stencil`.
    lin : Linearisation
        At the C check points.
    ct, cv : (R, n) arrays
    G_linear : (R_G, N) sparse matrix
    """

    def __init__(self, E, lin, ct, cv, G_linear):
        self.E, self.ct, self.cv, self.G = E, ct, cv, G_linear
        C, n = lin.w.shape
        self.C, self.n = C, n
        self.U = torque_gradients(lin)
        self.n_act = C * ct.size
        self.shape = (self.n_act + G_linear.shape[0], E.shape[1])

    def __matmul__(self, z: np.ndarray) -> np.ndarray:
        """``J z`` ``(rows,)`` for ``z`` ``(N,)``."""
        y = (self.E @ z).reshape(self.C, -1)
        du = np.einsum("cix,cx->ci", self.U, y)  # (C, n): u_ci . y_c
        dv = y[:, 1 + self.n : 1 + 2 * self.n]
        act = self.ct[None] * du[:, None, :] + self.cv[None] * dv[:, None, :]
        return np.concatenate([act.reshape(-1), self.G @ z])

    @property
    def T(self) -> _Transposed:
        return _Transposed(self)

    def rmatvec(self, w: np.ndarray) -> np.ndarray:
        """``J^T w`` ``(N,)`` for ``w`` ``(rows,)``."""
        w_act = w[: self.n_act].reshape(self.C, *self.ct.shape)
        a = np.einsum("cri,ri->ci", w_act, self.ct)
        b = np.einsum("cri,ri->ci", w_act, self.cv)
        y = np.einsum("ci,cix->cx", a, self.U)
        y[:, 1 + self.n : 1 + 2 * self.n] += b
        return self.E.T @ y.reshape(-1) + self.G.T @ w[self.n_act :]


class _Transposed:
    """``J.T`` of a :class:`RowJacobian`: ``J.T @ w`` is :meth:`RowJacobian.rmatvec`."""

    def __init__(self, jacobian: RowJacobian):
        self.jacobian = jacobian

    def __matmul__(self, w: np.ndarray) -> np.ndarray:
        return self.jacobian.rmatvec(w)
