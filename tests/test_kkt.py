"""The banded KKT factorisation (loadcap.kkt) against SuperLU on the same matrices.

Reference: scipy's SuperLU (``splu``, COLAMD) on the unpermuted matrix; a random KKT matrix
with the interior-point phase's structure (per-node blocks coupled to the neighbours, the
scheme's equations between nodes, a dense payload row and column), and the matrix of a
real interior-point step on the seed task.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from loadcap.kkt import KKTFactor, time_order


def _random_kkt(nodes: int, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    block = nodes * n
    size = 1 + 3 * block

    def col(kind: int, k: int, i: int) -> int:
        return 1 + kind * block + k * n + i

    rows, cols, vals = [], [], []
    for k in range(nodes - 1):  # a check point between node k and k + 1
        idx = [col(t, kk, i) for kk in (k, k + 1) for t in range(3) for i in range(n)] + [0]
        J = rng.normal(size=(2, len(idx)))
        local = J.T @ J
        for a, ia in enumerate(idx):
            for b, ib in enumerate(idx):
                rows.append(ia)
                cols.append(ib)
                vals.append(local[a, b])
    W = sp.coo_matrix((vals, (rows, cols)), shape=(size, size)).tocsr() + sp.identity(size)
    eq_rows, eq_cols, eq_vals = [], [], []
    r = 0
    for k in range(nodes - 1):  # q_{k+1} - q_k - h/2 (v_k + v_{k+1})
        for i in range(n):
            for c, v in (
                (col(0, k + 1, i), 1.0),
                (col(0, k, i), -1.0),
                (col(1, k, i), -0.05),
                (col(1, k + 1, i), -0.05),
            ):
                eq_rows.append(r)
                eq_cols.append(c)
                eq_vals.append(v)
            r += 1
    for i in range(n):  # boundary: q_0 and q_K fixed
        for c in (col(0, 0, i), col(0, nodes - 1, i)):
            eq_rows.append(r)
            eq_cols.append(c)
            eq_vals.append(1.0)
            r += 1
    A = sp.coo_matrix((eq_vals, (eq_rows, eq_cols)), shape=(r, size)).tocsr()
    K = sp.bmat([[W, A.T], [A, -1e-12 * sp.identity(r)]], format="csc")
    return K, A


@pytest.mark.parametrize("nodes, n", [(12, 3), (30, 6), (20, 7)])
def test_banded_solve_matches_superlu(nodes, n):
    K, A = _random_kkt(nodes, n)
    factor = KKTFactor(K, time_order(nodes, n, A))
    assert factor.banded
    assert factor.width <= 9 * n  # a band of a few nodes, not the whole matrix
    rhs = np.random.default_rng(1).normal(size=K.shape[0])
    reference = spla.splu(K, permc_spec="COLAMD").solve(rhs)
    x = factor.solve(rhs)
    assert np.max(np.abs(x - reference)) <= 1e-8 * np.max(np.abs(reference))
    assert np.max(np.abs(K @ x - rhs)) <= 1e-9 * np.max(np.abs(rhs))


def test_without_an_order_it_is_superlu():
    K, A = _random_kkt(10, 3)
    factor = KKTFactor(K, None)
    assert not factor.banded
    rhs = np.arange(K.shape[0], dtype=float)
    assert np.allclose(factor.solve(rhs), spla.splu(K, permc_spec="COLAMD").solve(rhs))


def test_singular_matrix_raises():
    K, A = _random_kkt(6, 2)
    K = K.tolil()
    K[0, :] = 0.0
    K[:, 0] = 0.0
    with pytest.raises(RuntimeError):
        KKTFactor(K.tocsc(), time_order(6, 2, A))


def test_interior_phase_matrix_on_the_seed_task():
    """The phase's own matrix: the banded solve equals SuperLU's on one Newton step."""
    import loadcap
    import loadcap.interior as interior

    seen = {}
    original = interior.InteriorPoint._newton

    def spy(self, values, rhs_x, rhs_y, it):
        if not seen:
            regularised = self.newton.with_diagonal(values, np.full(rhs_x.size, 1e-9))
            seen["K"] = self.newton.matrix(regularised).tocsc()
            seen["order"] = self.newton.band.perm
            seen["rhs"] = np.concatenate([rhs_x, rhs_y])
        return original(self, values, rhs_x, rhs_y, it)

    interior.InteriorPoint._newton = spy
    try:
        task = loadcap.load_task("robots/yang3dof.toml")
        loadcap.solve(task, nodes=20, grid_continuation=False, simulate=False, cross_check=False)
    finally:
        interior.InteriorPoint._newton = original
    assert seen, "the interior-point phase did not run"
    factor = KKTFactor(seen["K"], seen["order"])
    assert factor.banded
    reference = spla.splu(seen["K"], permc_spec="COLAMD").solve(seen["rhs"])
    x = factor.solve(seen["rhs"])
    assert np.max(np.abs(x - reference)) <= 1e-7 * np.max(np.abs(reference))
