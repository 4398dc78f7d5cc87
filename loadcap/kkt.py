r"""Banded factorisation of the interior-point phase's KKT matrix.

The Newton system of :mod:`loadcap.interior` couples the states of node ``k`` only with
those of nodes ``k - 1`` and ``k + 1`` (the scheme's equations, the check points between
two nodes), except through the payload column, which touches every row.  Ordered by time
(node ``k``'s ``q, v, a`` then the equations that end at node ``k``) with the payload last,
the matrix is a band of half-width ``~8 n`` bordered by one dense row and column.  This
module factors the band with LAPACK's ``gbtrf`` (partial pivoting: the matrix is symmetric
but indefinite) and eliminates the border by its Schur complement:

.. math::

    \begin{pmatrix} B & c \\ r^T & \beta \end{pmatrix}
    \begin{pmatrix} x \\ \xi \end{pmatrix} =
    \begin{pmatrix} f \\ \phi \end{pmatrix}, \qquad
    \xi = \frac{\phi - r^T B^{-1} f}{\beta - r^T B^{-1} c}, \qquad
    x = B^{-1} f - \xi B^{-1} c

Measured on a UR5 KKT matrix at 100 nodes (3,013 rows, half-width 48): 5 ms for the
factorisation and a solve, against 80-90 ms for SuperLU with COLAMD (fill 0.95 M).  When
the ordering does not give a narrow band (a layout this module does not know) the
factorisation falls back to SuperLU.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg.lapack as lapack
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: the band is used while its half-width is at most this fraction of the order
MAX_BAND_FRACTION = 0.2


def time_order(nodes: int, n: int, equations: sp.spmatrix) -> np.ndarray:
    """Permutation of the KKT indices ``[m, q (K n), v (K n), a (K n), equations]`` into
    time order: per node its ``q, v, a``, then each equation after the last node it
    involves, the payload ``m`` last.

    Parameters
    ----------
    nodes, n : int
        K and the degrees of freedom.
    equations : (E, 1 + 3 K n) sparse matrix
        The equality rows ``A``.

    Returns
    -------
    (1 + 3 K n + E,) int array
        ``perm`` such that ``M[perm][:, perm]`` is banded with a dense last row/column.
    """
    block = nodes * n
    size = 1 + 3 * block
    node_of = np.empty(size)
    node_of[0] = -1.0  # the payload: no node
    within = np.tile(np.arange(block) % n, 3) + np.repeat(np.arange(3) * n, block)
    node_of[1:] = np.tile(np.repeat(np.arange(nodes), n), 3)
    key = np.empty(size + equations.shape[0])
    key[0] = np.inf
    key[1:size] = node_of[1:] + 0.5 * within / (3 * n)
    coo = equations.tocoo()
    last = np.full(equations.shape[0], -1.0)
    np.maximum.at(last, coo.row, node_of[coo.col])
    key[size:] = last + 0.75
    return np.argsort(key, kind="stable")


class BandMap:
    """Where the entries of one sparsity pattern go in LAPACK's band storage.

    Built once for a pattern (rows, columns) and an order; :meth:`KKTFactor.from_band`
    then factors any values on that pattern with one scatter (the interior-point phase's
    matrix keeps its pattern for a whole phase: measured on a UR5 matrix at 100 nodes, 3,013
    rows, the conversion to the band took 30 ms a step, the factorisation 11 ms).

    Attributes
    ----------
    size : int
        Order of the matrix, M.
    width : int
        Half-width of the band (the border excluded).
    perm : (M,) int array
        The order (:func:`time_order`).
    core : (nnz,) bool array
        The entries inside the band (not in the border row or column).
    flat : (core.sum(),) int array
        Their places in the band storage ``(3 width + 1, M - 1)``, Fortran order, raveled.
    c_rows, r_cols : int arrays
        Band indices of the border column's and row's entries (``in_c``, ``in_r`` masks).
    in_c, in_r, corner : (nnz,) bool arrays
        The border column's, the border row's and the corner's entries.
    """

    def __init__(self, rows: np.ndarray, cols: np.ndarray, size: int, perm: np.ndarray):
        where = np.empty(size, dtype=np.int64)
        where[perm] = np.arange(size)
        rows, cols = where[np.asarray(rows)], where[np.asarray(cols)]
        last = size - 1
        self.size, self.perm = size, perm
        self.core = (rows < last) & (cols < last)
        self.width = int(np.max(np.abs(rows[self.core] - cols[self.core]), initial=0))
        height = 3 * self.width + 1
        self.flat = (2 * self.width + rows[self.core] - cols[self.core]) + height * cols[self.core]
        self.in_c = (cols == last) & (rows < last)
        self.in_r = (rows == last) & (cols < last)
        self.corner = (rows == last) & (cols == last)
        self.c_rows, self.r_cols = rows[self.in_c], cols[self.in_r]

    @property
    def banded(self) -> bool:
        """Whether the band is narrow enough to be worth it (:data:`MAX_BAND_FRACTION`)."""
        return self.width <= MAX_BAND_FRACTION * self.size


class KKTFactor:
    """Factorisation of a square KKT matrix in a given order (see the module docstring).

    Parameters
    ----------
    matrix : (M, M) sparse matrix
    perm : (M,) int array or None
        The order (:func:`time_order`); its last index is the dense border.  None: SuperLU
        with COLAMD.

    Raises
    ------
    RuntimeError
        When the matrix is singular (as SuperLU's ``splu``).
    """

    def __init__(self, matrix: sp.spmatrix, perm: np.ndarray | None):
        self.perm = perm
        if perm is not None:
            coo = sp.coo_matrix(matrix)
            coo.sum_duplicates()  # one entry per (row, column): plain assignment below
            band = BandMap(coo.row, coo.col, coo.shape[0], perm)
            if band.banded:
                self._factor_band(band, coo.data)
                return
        self.banded = False
        self._lu = spla.splu(sp.csc_matrix(matrix), permc_spec="COLAMD")

    @classmethod
    def from_band(cls, band: BandMap, data: np.ndarray) -> KKTFactor:
        """The factorisation of the matrix with ``data`` on ``band``'s pattern (one entry
        per (row, column), in the order ``band`` was built with); ``band.banded`` must hold."""
        factor = cls.__new__(cls)
        factor.perm = band.perm
        factor._factor_band(band, np.asarray(data, dtype=float))
        return factor

    def _factor_band(self, band: BandMap, data: np.ndarray) -> None:
        self.banded = True
        self.width = width = band.width
        last = band.size - 1
        # LAPACK's band storage with room for the pivoting's fill: (2 kl + ku + 1, M - 1)
        ab = np.zeros((3 * width + 1, last), order="F")
        ab.reshape(-1, order="F")[band.flat] = data[band.core]
        lu, piv, info = lapack.dgbtrf(ab, width, width, overwrite_ab=True)
        if info != 0:
            raise RuntimeError(f"singular KKT matrix (gbtrf info {info})")
        self._band = (lu, piv)
        self.c = np.zeros(last)
        self.r = np.zeros(last)
        self.c[band.c_rows] = data[band.in_c]
        self.r[band.r_cols] = data[band.in_r]
        self.beta = float(np.sum(data[band.corner]))
        self.inv_c = self._band_solve(self.c)
        schur = self.beta - float(self.r @ self.inv_c)
        if schur == 0.0 or not np.isfinite(schur):
            raise RuntimeError("singular KKT matrix (the payload's Schur complement)")
        self.schur = schur

    def _band_solve(self, rhs: np.ndarray) -> np.ndarray:
        lu, piv = self._band
        x, info = lapack.dgbtrs(lu, self.width, self.width, rhs, piv)
        if info != 0:
            raise RuntimeError(f"gbtrs failed (info {info})")
        return x

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``M^{-1} rhs`` for a vector ``rhs`` of shape ``(M,)``."""
        if not self.banded:
            return self._lu.solve(rhs)
        f = rhs[self.perm]
        inv_f = self._band_solve(f[:-1])
        xi = (f[-1] - float(self.r @ inv_f)) / self.schur
        x = np.empty_like(f)
        x[:-1] = inv_f - xi * self.inv_c
        x[-1] = xi
        out = np.empty_like(x)
        out[self.perm] = x
        return out
