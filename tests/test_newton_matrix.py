"""The interior-point phase's Newton matrix on its fixed pattern (loadcap.newton_matrix)
against the same matrix assembled term by term with scipy's sparse products.

Reference: ``H_L`` from :func:`loadcap.eqp.lagrangian_hessian_columns` (the stencil's
``S^T H S``, tested against second differences in test_second_order), ``J^T Sigma J`` with
``J`` the LP's actuator rows (:func:`loadcap.transcription.actuator_rows`) stacked on the
linear rows, the diagonal, and ``[[W, A^T], [A, -eps I]]`` by ``bmat``; at random
positive slacks and multipliers about an LP iterate of the seed arm (3 DOF, trapezoid with
midpoints) and a UR5 (6 DOF).  Tolerance: 1e-12 of the matrix's largest entry (the two
differ by the order of the floating-point sums only).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from loadcap import interior
from loadcap.eqp import lagrangian_hessian_columns, torque_multipliers
from loadcap.newton_matrix import actuator_blocks, extended_stencil, torque_gradients
from loadcap.transcription import actuator_rows
from tests.test_interior import _lp_start, _new_phase

TASKS = [("robots/yang3dof.toml", 12), ("robots/ur5.toml", 8)]


def _phase_at_random_duals(path: str, nodes: int, seed: int = 0):
    task, ilp, traj, current = _lp_start(path, nodes, 2, ends="free")
    phase = _new_phase(task, ilp, traj)
    phase._setup(traj, current.payload_kg, exact_rhs=False)
    rng = np.random.default_rng(seed)
    N = phase.layout.size
    d = 1e-3 * rng.normal(size=N) * np.sqrt(1.0 / phase.inv_scale2)
    _, lin, states, m = phase.jacobian(d)
    G_act = actuator_rows(phase.layout, lin, states[1], phase.actuators, phase.points)[0]
    J = sp.vstack([G_act, phase.G_lin], format="csr")  # the reference rows
    rows = J.shape[0]
    z = rng.uniform(0.1, 10.0, rows)
    s = rng.uniform(0.01, 1.0, rows)
    return phase, d, J, lin, states, m, z, s


def _smoothing_hessian(layout) -> sp.csr_matrix:
    """``Delta^T Delta`` with ``Delta`` the accelerations' differences between consecutive
    nodes, built here from the layout's node-major acceleration columns."""
    K, n = layout.nodes, layout.n
    index = np.arange(layout.size)[layout.slices()["a"]].reshape(K, n)
    rows = np.arange((K - 1) * n)
    delta = sp.csr_matrix(
        (
            np.r_[np.ones(rows.size), -np.ones(rows.size)],
            (np.r_[rows, rows], np.r_[index[1:].ravel(), index[:-1].ravel()]),
        ),
        shape=((K - 1) * n, layout.size),
    )
    return (delta.T @ delta).tocsr()


def _reference_matrix(phase, J, states, m, z, s, diagonal):
    lam = torque_multipliers(
        z[: phase.n_act], np.arange(phase.n_act), phase.n_act, phase.ct, phase.points.count
    )
    H = lagrangian_hessian_columns(phase.dynamics, phase.layout, phase.points, states, lam, m)
    W = H + J.T @ sp.diags(z / s) @ J + sp.diags(diagonal)
    W = W + phase.smoothing_weight * _smoothing_hessian(phase.layout)
    n_eq = phase.A.shape[0]
    return sp.bmat([[W, phase.A.T], [phase.A, -1e-12 * sp.identity(n_eq)]], format="csr")


@pytest.mark.parametrize("path, nodes", TASKS)
def test_pattern_values_equal_the_sparse_assembly(path, nodes, monkeypatch):
    # the reference's Hessian takes central differences; so does the phase here (its
    # default, forward differences, differs by ~1e-7 of the block: not what is tested)
    monkeypatch.setattr(interior, "FORWARD_HESSIAN", False)
    phase, d, J, lin, states, m, z, s = _phase_at_random_duals(path, nodes)

    class Iterate:
        pass

    it = Iterate()
    it.z, it.s = z, s
    it.mu, it.scale_m = 0.0, 1.0
    sigma = z / s
    diagonal = 1e-3 * phase.inv_scale2
    assert phase.smoothing_weight > 0  # the default setting: its term is in the matrix
    linear = np.concatenate([sigma[phase.n_act :], phase.sigma_smoothing])
    values = phase.newton.values(
        phase._blocks(it, torque_gradients(lin), states, m, sigma, lin), linear, diagonal
    )
    mine = phase.newton.matrix(values).toarray()
    reference = _reference_matrix(phase, J, states, m, z, s, diagonal).toarray()
    scale = np.max(np.abs(reference))
    assert np.max(np.abs(mine - reference)) <= 1e-12 * scale
    # the pattern holds every entry of the reference (nothing dropped, nothing invented)
    assert np.all((reference != 0) <= (phase.newton.matrix(np.ones_like(values)).toarray() != 0))


@pytest.mark.parametrize("path, nodes", TASKS)
def test_smoothing_term_alone_is_its_hessian(path, nodes):
    """With no other term (zero blocks, linear rows' sigma and diagonal), the pattern's
    matrix is ``w max(1, m) / S_a^2 Delta^T Delta`` and zero elsewhere (1e-12 of ``w``): the
    term is too small beside the others for the full comparison to see it."""
    phase = _phase_at_random_duals(path, nodes)[0]
    C, L = phase.points.count, 3 * phase.layout.n + 1
    N = phase.layout.size
    linear = np.concatenate([np.zeros(phase.G_lin.shape[0]), phase.sigma_smoothing])
    values = phase.newton.values(np.zeros((C, L, L)), linear, np.zeros(N))
    matrix = phase.newton.matrix(values).toarray()
    w = phase.smoothing_weight
    reference = np.zeros_like(matrix)
    reference[:N, :N] = w * _smoothing_hessian(phase.layout).toarray()
    reference[N:, N:] = -1e-12 * np.eye(matrix.shape[0] - N)  # the equations' own entry
    reference[:N, N:] = phase.A.T.toarray()
    reference[N:, :N] = phase.A.toarray()
    assert w > 0
    assert np.max(np.abs(matrix[:N, :N] - reference[:N, :N])) <= 1e-12 * w
    assert np.array_equal(matrix[N:, :N], reference[N:, :N])


@pytest.mark.parametrize("path, nodes", TASKS)
def test_factor_on_the_pattern_solves_the_system(path, nodes):
    phase, d, J, lin, states, m, z, s = _phase_at_random_duals(path, nodes, seed=1)
    diagonal = 1e-2 * phase.inv_scale2  # positive curvature: a well-posed system
    K = _reference_matrix(phase, J, states, m, z, s, diagonal).tocsc()
    values = np.asarray(K.tocsr()[phase.newton.rows, phase.newton.cols]).reshape(-1)
    rhs = np.random.default_rng(2).normal(size=K.shape[0])
    x = phase.newton.factor(values).solve(rhs)
    reference = spla.splu(K, permc_spec="COLAMD").solve(rhs)
    assert np.max(np.abs(x - reference)) <= 1e-8 * np.max(np.abs(reference))


def test_actuator_blocks_are_the_rows_gauss_newton_term():
    """``E^T (sum_r sigma g g^T) E`` equals ``J_act^T diag(sigma) J_act`` with ``J_act`` the
    LP's actuator rows, with speed terms (a task whose rows have ``c_v != 0``)."""
    phase, d, J, lin, states, m, z, s = _phase_at_random_duals("robots/yang3dof.toml", 10, 3)
    assert np.any(phase.cv != 0), "the seed arm's motor rows have speed terms"
    C, L = phase.points.count, 3 * phase.layout.n + 1
    sigma = (z / s)[: phase.n_act]
    U = torque_gradients(lin)
    blocks = actuator_blocks(U, sigma.reshape(C, *phase.ct.shape), phase.ct, phase.cv)
    E = extended_stencil(phase.layout, phase.points)
    mine = (E.T @ sp.block_diag(list(blocks)) @ E).toarray()
    J_act = J[: phase.n_act]
    reference = (J_act.T @ sp.diags(sigma) @ J_act).toarray()
    assert np.max(np.abs(mine - reference)) <= 1e-12 * np.max(np.abs(reference))
    assert blocks.shape == (C, L, L)


@pytest.mark.parametrize("path, nodes", TASKS)
def test_row_jacobian_products_equal_the_sparse_rows(path, nodes):
    """``J z`` and ``J^T w`` of the phase's RowJacobian against the LP's actuator rows
    stacked on the linear rows, at random ``z`` and ``w``."""
    phase, d, J, lin, states, m, z, s = _phase_at_random_duals(path, nodes, seed=4)
    mine = phase.jacobian(d)[0]
    assert mine.shape == J.shape
    rng = np.random.default_rng(5)
    x = rng.normal(size=J.shape[1])
    w = rng.normal(size=J.shape[0])
    forward, reference = mine @ x, J @ x
    assert np.max(np.abs(forward - reference)) <= 1e-12 * np.max(np.abs(reference))
    back, reference = mine.T @ w, J.T @ w
    assert np.max(np.abs(back - reference)) <= 1e-12 * np.max(np.abs(reference))
