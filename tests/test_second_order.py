"""Second derivatives (loadcap.dynamics.second_order) against finite differences.

References
----------
* Every Hessian block: fourth-order central differences (step 1e-3 in rad, rad/s, rad/s^2,
  m) of the first-order analytic gradient ``lam^T (D_q, D_v, D_a)`` of
  :meth:`PinocchioDynamics.linearise` (``computeRNEADerivatives``), q stepped through the
  joint coordinates.  The reference's own error is ~1e-11 of the Hessian's scale.
* The q-q block also against second differences (step 2e-4) of the scalar ``lam . rnea``.
* The q-a block also against central differences of ``M(q) lam`` (CRBA); the v-v and q-v
  blocks also against their structure (``H_vv`` independent of the state's rates and
  accelerations, ``H_qv`` linear in the rates).
* The payload coupling against central differences in ``m`` of the analytic gradient
  (exact: the torques are affine in ``m``) and fourth-order differences in ``x`` of
  ``lam . w`` from the joint-torque regressor (:meth:`PinocchioDynamics.split`).
* :func:`stencil_hessian` against second differences of ``z -> sum_c lam_c . tau_c`` over
  the LP's columns ``z`` (K = 4 nodes, the seed arm, both schemes, midpoints).

Tolerances, relative to the largest entry of the reference (scale ``S``)
------------------------------------------------------------------------
* q-a, q-v, v-v blocks (central differences in q of ``D_v`` and ``M``, the v-v block from
  the Christoffel form of ``dM/dq``) vs the fourth-order reference: 1e-9 S; vs their
  structure: 1e-9 S (measured <= 4e-11: rounding ``eps / h`` of the differences); the
  payload coupling (exact) vs the fourth-order reference: 1e-9 S; the a-a block is zero
  exactly.
* q-q vs the fourth-order reference: 1e-8 S (measured <= 2e-10).
* q-q vs second differences of ``lam . rnea``: 1e-5 S (truncation h^2, rounding
  eps |L| / h^2; measured <= 2e-7).
* stencil_hessian vs second differences of the sum (step 1e-3): 1e-5 S (measured 3e-7).
* the forward-difference sweep (``forward=True``) vs the fourth-order reference: 1e-6 S.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import random_state
from random_chain import random_chain_urdf

from loadcap.dynamics.pinocchio_ import PinocchioDynamics
from loadcap.dynamics.second_order import (
    convexify,
    lagrangian_hessian,
    payload_gradient,
    stencil_hessian,
    stencil_matrix,
)
from loadcap.errors import InputError
from loadcap.payload import Payload
from loadcap.robot import load_robot
from loadcap.trajectory import Trajectory, check_points
from loadcap.transcription import Layout

ROBOTS = ["seed", "ur5", "panda", "rcp3"]
PAYLOAD = Payload.box((0.1, 0.2, 0.3), (0.05, -0.02, 0.1))
MASS = 2.5  # kg
STATES = 2  # check points per robot


@pytest.fixture(scope="module")
def chain_robot(tmp_path_factory):
    """A random 4-joint chain with two continuous joints among them."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        text = random_chain_urdf(rng, 4, prismatic_probability=0.2, continuous_probability=0.5)
        if text.count('type="continuous"') >= 2:
            break
    path = tmp_path_factory.mktemp("chain") / "chain.urdf"
    path.write_text(text)
    robot = load_robot(path, "tool")
    assert robot.joint_kinds.count("continuous") >= 2
    return robot


@pytest.fixture(params=ROBOTS + ["chain"])
def robot(request, robots, chain_robot):
    return chain_robot if request.param == "chain" else robots[request.param]


def random_states(robot, rng, count):
    """``count`` random states ``(q, v, a)``, (C, n) each."""
    draws = [random_state(robot, rng) for _ in range(count)]
    return tuple(np.array([d[k] for d in draws]) for k in range(3))


def states(robot, rng, count=STATES):
    """``count`` random states and multipliers, (C, n) each."""
    q, v, a = random_states(robot, rng, count)
    lam = rng.normal(size=q.shape)
    return q, v, a, lam


def gradient(dynamics, x, lam, mass):
    """``lam^T (D_q, D_v, D_a)`` at one state ``x`` (3n,), from the first-order derivatives."""
    n = dynamics.n
    lin = dynamics.linearise(x[:n], x[n : 2 * n], x[2 * n :], mass)
    return np.concatenate([lam @ lin.dtau_dq[0], lam @ lin.dtau_dv[0], lam @ lin.dtau_da[0]])


def jacobian_4th(f, x, h=1e-3):
    """Fourth-order central differences of ``f`` ``(N,) -> (M,)``; ``[:, j] = df / dx_j``."""
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        cols.append((-f(x + 2 * e) + 8 * f(x + e) - 8 * f(x - e) + f(x - 2 * e)) / (12 * h))
    return np.stack(cols, axis=1)


def blocks(n):
    q, v, a = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    return {"q-q": (q, q), "q-v": (q, v), "v-v": (v, v), "q-a": (q, a), "v-a": (v, a)}


def test_hessian_blocks_against_differences_of_the_first_derivatives(robot, rng):
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    n = robot.nv
    q, v, a, lam = states(robot, rng)
    H = lagrangian_hessian(dynamics, q, v, a, lam, MASS)
    assert H.shape == (STATES, 3 * n, 3 * n)
    for c in range(STATES):
        x = np.concatenate([q[c], v[c], a[c]])
        ref = jacobian_4th(lambda y, c=c: gradient(dynamics, y, lam[c], MASS), x)
        scale = np.abs(ref).max()
        np.testing.assert_allclose(H[c], H[c].T, rtol=0, atol=1e-14 * scale)
        for name, (r, s) in blocks(n).items():
            tol = 1e-8 if name == "q-q" else 1e-9
            err = np.abs(H[c][r, s] - ref[r, s]).max()
            assert err <= tol * scale, f"{name}: error {err / scale:.1e} of the scale"
        # tau is affine in a: the a-a block is zero, exactly
        assert not H[c, 2 * n :, 2 * n :].any()


def test_forward_difference_hessian_against_the_same_reference(robot, rng):
    """``forward=True`` (the interior-point phase's sweep): every block
    against the fourth-order reference within 1e-6 of its scale (measured ~1e-7), and the
    blocks that do not come from the position sweep (a-a) as exact as the central ones."""
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    n = robot.nv
    q, v, a, lam = states(robot, rng)
    H = lagrangian_hessian(dynamics, q, v, a, lam, MASS, forward=True)
    central = lagrangian_hessian(dynamics, q, v, a, lam, MASS)
    assert H.shape == central.shape
    worst = 0.0
    for c in range(STATES):
        x = np.concatenate([q[c], v[c], a[c]])
        ref = jacobian_4th(lambda y, c=c: gradient(dynamics, y, lam[c], MASS), x)
        scale = np.abs(ref).max()
        np.testing.assert_allclose(H[c], H[c].T, rtol=0, atol=1e-14 * scale)
        worst = max(worst, np.abs(H[c] - ref).max() / scale)
        assert not H[c, 2 * n :, 2 * n :].any()
    assert worst <= 1e-6, f"forward differences: error {worst:.1e} of the scale"
    assert np.abs(H - central).max() > 0  # a different sweep, not the central one again


def test_forward_sweep_from_the_callers_linearisation_is_the_same(robot, rng):
    """``at=`` (the linearisation at the same states and payload, as the interior-point
    phase has it) is the forward sweep's base point instead of a call of its own: the same
    Hessian, to 1e-12 of its scale (the same Pinocchio calls on the same model)."""
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    q, v, a, lam = states(robot, rng)
    own = lagrangian_hessian(dynamics, q, v, a, lam, MASS, forward=True)
    lin = dynamics.linearise(q, v, a, MASS)
    given = lagrangian_hessian(dynamics, q, v, a, lam, MASS, forward=True, at=lin)
    scale = np.abs(own).max()
    assert np.abs(given - own).max() <= 1e-12 * scale
    # a linearisation elsewhere is a different base point: the result moves (not ignored)
    far = dynamics.linearise(q + 0.1, v, a, MASS)
    moved = lagrangian_hessian(dynamics, q, v, a, lam, MASS, forward=True, at=far)
    assert np.abs(moved - own).max() > 1e-3 * scale


def test_q_a_block_is_the_derivative_of_mass_matrix_times_lambda(robot, rng):
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    n = robot.nv
    q, v, a, lam = states(robot, rng)
    H = lagrangian_hessian(dynamics, q, v, a, lam, MASS)
    for c in range(STATES):
        ref = jacobian_4th(lambda t, c=c: dynamics.mass_matrix(t, MASS) @ lam[c], q[c])
        scale = np.abs(ref).max()
        assert np.abs(H[c, 2 * n :, :n] - ref).max() <= 1e-9 * scale


def test_velocity_blocks_have_the_structure_of_a_quadratic(robot, rng):
    """H_vv does not depend on v or a; H_qv is linear in v and does not depend on a."""
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    n = robot.nv
    q, v, a, lam = states(robot, rng)
    H = lagrangian_hessian(dynamics, q, v, a, lam, MASS)
    rest = lagrangian_hessian(dynamics, q, 0 * v, 0 * a, lam, MASS)
    fast = lagrangian_hessian(dynamics, q, 3 * v, -a, lam, MASS)
    vv, qv = (slice(n, 2 * n), slice(n, 2 * n)), (slice(0, n), slice(n, 2 * n))
    scale = np.abs(H).max()
    for c in range(STATES):
        assert np.abs(rest[c][vv] - H[c][vv]).max() <= 1e-9 * scale
        assert np.abs(fast[c][vv] - H[c][vv]).max() <= 1e-9 * scale
        assert np.abs(rest[c][qv]).max() <= 1e-9 * scale
        assert np.abs(fast[c][qv] - 3 * H[c][qv]).max() <= 1e-9 * scale
        assert np.abs(H[c][qv]).max() > 1e-6 * scale  # not trivially zero


def test_q_q_block_against_second_differences_of_the_torques(robot, rng):
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    n = robot.nv
    q, v, a, lam = states(robot, rng)
    H = lagrangian_hessian(dynamics, q, v, a, lam, MASS)
    h = 2e-4
    eye = h * np.eye(n)
    for c in range(STATES):

        def f(t, c=c):
            return lam[c] @ dynamics.inverse_dynamics(t, v[c], a[c], MASS)

        ref = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                ei, ej = eye[i], eye[j]
                ref[i, j] = (
                    f(q[c] + ei + ej) - f(q[c] + ei - ej) - f(q[c] - ei + ej) + f(q[c] - ei - ej)
                ) / (4 * h * h)
        scale = np.abs(ref).max()
        assert np.abs(H[c, :n, :n] - ref).max() <= 1e-5 * scale


def test_continuous_joint_across_the_branch_cut(robots, rng):
    """A continuous joint at theta ~ pi (cos, sin stepping across atan2's cut) and beyond."""
    robot = robots["rcp3"]
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    j = robot.joint_kinds.index("continuous")
    q, v, a, lam = states(robot, rng)
    q[0, j] = np.pi - 1e-6
    q[1, j] = 7.0  # more than a turn
    H = lagrangian_hessian(dynamics, q, v, a, lam, MASS)
    for c in range(STATES):
        x = np.concatenate([q[c], v[c], a[c]])
        ref = jacobian_4th(lambda y, c=c: gradient(dynamics, y, lam[c], MASS), x)
        assert np.abs(H[c] - ref).max() <= 1e-8 * np.abs(ref).max()
    shifted = q.copy()
    shifted[:, j] -= 2 * np.pi
    again = lagrangian_hessian(dynamics, shifted, v, a, lam, MASS)
    assert np.abs(again - H).max() <= 1e-8 * np.abs(H).max()


def test_payload_gradient_against_differences_in_mass_and_state(robot, rng):
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    n = robot.nv
    q, v, a, lam = states(robot, rng)
    Hm = payload_gradient(dynamics, q, v, a, lam)
    assert Hm.shape == (STATES, 3 * n)
    for c in range(STATES):
        x = np.concatenate([q[c], v[c], a[c]])
        # in m: the gradient is affine in the mass, so the central difference is exact
        by_mass = 0.5 * (
            gradient(dynamics, x, lam[c], MASS + 1) - gradient(dynamics, x, lam[c], MASS - 1)
        )
        scale = np.abs(by_mass).max()
        assert np.abs(Hm[c] - by_mass).max() <= 1e-9 * scale

        # in x: lam . w from the regressor
        def lam_w(y, c=c):
            return np.atleast_1d(lam[c] @ dynamics.split(y[:n], y[n : 2 * n], y[2 * n :])[1][0])

        by_state = jacobian_4th(lam_w, x)[0]
        assert np.abs(Hm[c] - by_state).max() <= 1e-9 * scale


def trajectory_of(layout, z, t, scheme):
    m, q, v, a = layout.unpack_step(z)
    return m, Trajectory(t, q, v, a, scheme)


@pytest.mark.parametrize("scheme", ["trapezoid", "euler"])
def test_stencil_hessian_against_second_differences_of_the_sum(seed_robot, rng, scheme):
    robot = seed_robot
    dynamics = PinocchioDynamics(robot, PAYLOAD)
    K, n, T = 4, robot.nv, 0.65
    layout = Layout(nodes=K, n=n, soft=True)
    points = check_points(K, T, scheme, midpoints=True)
    t = np.linspace(0.0, T, K)
    C = points.count
    assert C == 2 * K - 1
    lam = rng.normal(size=(C, n))
    q, v, a = random_states(robot, rng, K)
    z0 = layout.pack(Trajectory(t, q, v, a, scheme), MASS)

    def total(z):
        m, traj = trajectory_of(layout, z, t, scheme)
        qc, vc, ac = points.states(traj)
        return float(np.sum(lam * dynamics.inverse_dynamics(qc, vc, ac, m)))

    qc, vc, ac = points.states(trajectory_of(layout, z0, t, scheme)[1])
    H = lagrangian_hessian(dynamics, qc, vc, ac, lam, MASS)
    Hm = payload_gradient(dynamics, qc, vc, ac, lam)
    P = stencil_hessian(layout, points, H, Hm)
    assert sp.issparse(P) and P.shape == (layout.size, layout.size)
    dense = P.toarray()
    np.testing.assert_array_equal(dense, dense.T)

    cols = np.arange(1 + 3 * K * n)  # m, q, v, a; the soft slacks have no curvature
    assert not dense[cols.size :].any() and not dense[:, cols.size :].any()
    h = 1e-3
    f0 = total(z0)
    ref = np.zeros((cols.size, cols.size))
    for i in cols:
        for j in cols[: i + 1]:
            ei = np.zeros(layout.size)
            ej = np.zeros(layout.size)
            ei[i] = h
            ej[j] = h
            if i == j:
                ref[i, i] = (total(z0 + ei) - 2 * f0 + total(z0 - ei)) / (h * h)
            else:
                ref[i, j] = ref[j, i] = (
                    total(z0 + ei + ej)
                    - total(z0 + ei - ej)
                    - total(z0 - ei + ej)
                    + total(z0 - ei - ej)
                ) / (4 * h * h)
    scale = np.abs(ref).max()
    err = np.abs(dense[np.ix_(cols, cols)] - ref).max()
    assert err <= 1e-5 * scale, f"error {err / scale:.1e} of the scale"
    assert abs(dense[0, 0]) == 0.0  # affine in the mass


def test_stencil_hessian_is_banded(seed_robot, rng):
    """Columns of nodes more than one interval apart never meet."""
    K, n = 6, seed_robot.nv
    layout = Layout(nodes=K, n=n)
    points = check_points(K, 1.0, "trapezoid", midpoints=True)
    H = rng.normal(size=(points.count, 3 * n, 3 * n))
    P = stencil_hessian(layout, points, H).toarray()
    node = np.full(layout.size, -10)
    for k in range(K):
        for column in (layout.q, layout.v, layout.a):
            node[column(k)] = k
    far = np.abs(node[:, None] - node[None, :]) > 1
    assert not P[far].any()
    assert np.abs(P).sum() > 0 and not P[0].any()  # no coupling given
    S = stencil_matrix(layout, points)
    blocks = sp.block_diag([0.5 * (h + h.T) for h in H])
    np.testing.assert_allclose(P, (S.T @ blocks @ S).toarray(), rtol=0, atol=1e-12)


def test_shapes_are_checked(seed_robot, rng):
    dynamics = PinocchioDynamics(seed_robot)
    q, v, a, lam = states(seed_robot, rng)
    with pytest.raises(InputError, match="one row per check point"):
        lagrangian_hessian(dynamics, q, v, a, lam[:1], 0.0)
    with pytest.raises(InputError, match="lam"):
        payload_gradient(dynamics, q, v, a, lam[:, :2])
    layout = Layout(nodes=3, n=3)
    points = check_points(3, 1.0, "trapezoid", midpoints=False)
    with pytest.raises(InputError, match="H: expected shape"):
        stencil_hessian(layout, points, np.zeros((2, 9, 9)))
    with pytest.raises(InputError, match="Hm: expected shape"):
        stencil_hessian(layout, points, np.zeros((3, 9, 9)), np.zeros((3, 8)))


def test_convexify_clips_the_spectrum(rng):
    A = rng.normal(size=(3, 5, 5))
    H = A + A.transpose(0, 2, 1)
    out = convexify(H, floor=0.1)
    np.testing.assert_allclose(out, out.transpose(0, 2, 1), atol=1e-12)
    assert np.linalg.eigvalsh(out).min() >= 0.1 - 1e-12
    # eigenvalues above the floor and their eigenvectors are kept
    w, V = np.linalg.eigh(H)
    w_out = np.linalg.eigvalsh(out)
    np.testing.assert_allclose(w_out, np.sort(np.maximum(w, 0.1), axis=1), atol=1e-12)
    # a matrix already above the floor is its own projection
    psd = np.einsum("cij,ckj->cik", A, A) + 0.2 * np.eye(5)
    np.testing.assert_allclose(convexify(psd, 0.1), psd, atol=1e-12)
    np.testing.assert_allclose(
        convexify(np.diag([-1.0, 2.0])[None], 0.0), np.diag([0.0, 2.0])[None], atol=1e-15
    )
