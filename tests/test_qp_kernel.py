"""The compiled Goldfarb-Idnani solver (collidability.control._qp_kernel) against quadprog and the
KKT conditions, on random strictly convex QPs and on the safety filter's problem shape."""

from __future__ import annotations

import numpy as np
import pytest
import quadprog

from collidability.control._qp_kernel import INFEASIBLE, NOT_POSITIVE_DEFINITE, SOLVED, solve_qp

BIG = 1e20


def _quadprog(H, g, C, lower, upper):
    lo, hi = lower > -1e19, upper < 1e19
    rows, bounds = np.concatenate([C[lo], -C[hi]]), np.concatenate([lower[lo], -upper[hi]])
    return quadprog.solve_qp(H, -g, rows.T, bounds, 0)[0]


def _kkt(H, g, C, lower, upper, x, z, tol):
    scale = 1.0 + np.abs(g).max() + np.abs(H).max() * (1.0 + np.abs(x).max())
    assert np.abs(H @ x + g + C.T @ z).max() <= tol * scale
    values = C @ x
    assert np.all(values >= lower - tol * (1 + np.abs(lower))) and np.all(values <= upper + tol * (1 + np.abs(upper)))
    at_lower = np.abs(values - lower) <= 1e-7 * (1 + np.abs(lower))
    at_upper = np.abs(upper - values) <= 1e-7 * (1 + np.abs(upper))
    assert np.all(z[~at_upper] <= tol * scale) and np.all(z[~at_lower] >= -tol * scale)


def _random_problem(rng):
    n, rows = int(rng.integers(2, 30)), int(rng.integers(1, 60))
    A = rng.normal(size=(n, n))
    H = A @ A.T + 0.1 * np.eye(n)
    g = rng.normal(size=n) * 10.0
    C = rng.normal(size=(rows, n))
    lower = rng.normal(size=rows) - 0.5
    upper = lower + rng.uniform(0.0, 3.0, rows)
    lower[rng.random(rows) < 0.3] = -BIG
    upper[rng.random(rows) < 0.3] = BIG
    values = C @ (rng.normal(size=n) * 0.1)  # a strictly feasible point
    return H, g, C, np.minimum(lower, values - 0.05), np.maximum(upper, values + 0.05)


def test_random_problems_match_quadprog_and_kkt():
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(400):
        H, g, C, lower, upper = _random_problem(rng)
        x, z = np.empty(len(g)), np.empty(len(lower))
        assert solve_qp(H, g, C, lower, upper, x, z) == SOLVED
        _kkt(H, g, C, lower, upper, x, z, 1e-9)
        if (lower > -1e19).any() or (upper < 1e19).any():
            expected = _quadprog(H, g, C, lower, upper)
            worst = max(worst, np.abs(x - expected).max() / (1 + np.abs(expected).max()))
    assert worst < 1e-10


def _slack_problem(rng, nv=7, pairs=10):
    """The filter's shape (SlotQP): [qddot, joint slacks, pair slacks], linear slack weights,
    slacks >= 0 (which the solver starts active), rows that force some slack."""
    n = 2 * nv + pairs
    A = rng.normal(size=(nv, nv))
    H = np.eye(n)
    H[:nv, :nv] = A @ A.T + 0.5 * np.eye(nv)
    g = np.concatenate([rng.normal(size=nv) * 5.0, np.full(nv, 1e6), np.full(pairs, 1e4)])
    rows = []
    lower, upper = [], []
    for i in range(nv):  # qddot - s_j <= hi, qddot + s_j >= lo
        r = np.zeros(n)
        r[i], r[nv + i] = 1.0, -1.0
        rows.append(r), lower.append(-BIG), upper.append(rng.uniform(-1, 3))
        r = np.zeros(n)
        r[i], r[nv + i] = 1.0, 1.0
        rows.append(r), lower.append(rng.uniform(-3, 1)), upper.append(BIG)
    for p in range(pairs):  # jacobian qddot + s_p >= lower, some out of reach of the joint box
        r = np.zeros(n)
        r[:nv], r[2 * nv + p] = rng.normal(size=nv), 1.0
        rows.append(r), lower.append(rng.normal() * 20.0), upper.append(BIG)
    for j in range(nv, n):
        r = np.zeros(n)
        r[j] = 1.0
        rows.append(r), lower.append(0.0), upper.append(BIG)
    return H, g, np.array(rows), np.array(lower), np.array(upper)


def test_the_filters_problem_shape_matches_quadprog():
    """Decoupled slacks with bounds start active: the warm start must not change the solution."""
    rng = np.random.default_rng(8)
    slack_used = 0
    for _ in range(200):
        H, g, C, lower, upper = _slack_problem(rng)
        x, z = np.empty(len(g)), np.empty(len(lower))
        assert solve_qp(H, g, C, lower, upper, x, z) == SOLVED
        _kkt(H, g, C, lower, upper, x, z, 1e-10)
        expected = _quadprog(H, g, C, lower, upper)
        assert np.abs(x - expected).max() <= 1e-9 * (1 + np.abs(expected).max())
        slack_used += int(x[7:].max() > 1e-6)
    assert slack_used > 20  # the case where slacks leave their bound is exercised


def test_known_answer_and_bad_inputs():
    # min 1/2 |x|^2 - x0 s.t. x0 + x1 >= 2, x1 <= 0.5: x = (1.5, 0.5)
    H, g = np.eye(2), np.array([-1.0, 0.0])
    C = np.array([[1.0, 1.0], [0.0, 1.0]])
    x, z = np.empty(2), np.empty(2)
    assert solve_qp(H, g, C, np.array([2.0, -BIG]), np.array([BIG, 0.5]), x, z) == SOLVED
    assert np.allclose(x, [1.5, 0.5], atol=1e-15)
    assert np.allclose(z, [-0.5, 0.0], atol=1e-14)  # row 1 holds at x with no force (degenerate)
    # x0 + x1 >= 2 and x0 + x1 <= 1: infeasible
    C2 = np.array([[1.0, 1.0], [1.0, 1.0]])
    assert solve_qp(H, g, C2, np.array([2.0, -BIG]), np.array([BIG, 1.0]), x, z) == INFEASIBLE
    assert solve_qp(-H, g, C, np.array([2.0, -BIG]), np.array([BIG, 0.5]), x, z) == NOT_POSITIVE_DEFINITE


@pytest.mark.parametrize("seed", [0, 1])
def test_degenerate_rows_are_solved(seed):
    """Duplicated and dependent rows (several active at one point): still the KKT point."""
    rng = np.random.default_rng(seed)
    for _ in range(50):
        H, g, C, lower, upper = _random_problem(rng)
        C = np.concatenate([C, C[:1], C[:1], 2.0 * C[:1]])  # the same row thrice, and a multiple
        lower = np.concatenate([lower, lower[:1], lower[:1], 2.0 * lower[:1]])
        upper = np.concatenate([upper, upper[:1], upper[:1], 2.0 * upper[:1]])
        x, z = np.empty(len(g)), np.empty(len(lower))
        assert solve_qp(H, g, C, lower, upper, x, z) == SOLVED
        _kkt(H, g, C, lower, upper, x, z, 1e-9)


def test_refactor_restores_the_factorisation():
    """The path taken when a constraint depends on the active set rebuilds J and R: J^T H J = I
    and J^T N = [R; 0] for the active normals N."""
    from collidability.control._qp_kernel import _factor, _refactor

    rng = np.random.default_rng(9)
    n = 6
    A = rng.normal(size=(n, n))
    H = A @ A.T + np.eye(n)
    C = rng.normal(size=(4, n))
    L, J, R = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    assert _factor(H, L, J)
    side_row, side_sign = np.array([0, 1, 2, 3]), np.array([1.0, -1.0, 1.0, -1.0])
    active = np.array([2, 0, 3, 0, 0, 0])
    _refactor(L, C, side_row, side_sign, active, 3, n, R, J)
    assert np.allclose(J.T @ H @ J, np.eye(n), atol=1e-12)
    normals = (side_sign[:, None] * C)[active[:3]].T
    top = J.T @ normals
    assert np.allclose(top[:3], np.triu(R[:3, :3]), atol=1e-12) and np.allclose(top[3:], 0.0, atol=1e-12)
