"""A dense strictly convex QP solver, compiled: Goldfarb and Idnani's dual active-set method.

It solves ``min 1/2 x^T H x + g^T x`` subject to ``lower <= C x <= upper`` (rows with a bound at
or past :data:`INFINITE` have no such side), with ``H`` symmetric positive definite. It is the
method quadprog implements (D. Goldfarb, A. Idnani, "A numerically stable dual method for solving
strictly convex quadratic programs", Math. Programming 27, 1983): start at the unconstrained
minimum, which is dual feasible; add the most violated constraint; take the step along the
primal direction ``z = J_2 J_2^T n`` and the dual one ``r = R^{-1} J_1^T n``, dropping a
constraint whose multiplier would turn negative; repeat until no constraint is violated. ``J`` is
``L^{-T}`` (``H = L L^T``) turned by Givens rotations so that ``J^T N = [R; 0]`` for the active
constraints' normals ``N``. Being an active-set method, it ends at the exact solution (up to
rounding) in a finite number of steps, as quadprog does; the solution of a strictly convex QP is
unique, so the two agree to rounding (``tests/test_qp_kernel.py``).

The safety filter (:class:`collidability.control.safety_qp.SlotQP`, solver ``active_set``) and the
compiled control step (:mod:`collidability.control._filter_kernel`) call :func:`solve_qp`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

INFINITE = 1e19  # a bound at or past this is no bound (the filter's infinite bound is 1e20)
SOLVED, INFEASIBLE, MAX_ITERATIONS, NOT_POSITIVE_DEFINITE = 0, 1, 2, 3
_EPS = 2.220446049250313e-16


@njit(cache=True, inline="always")
def _hypot(a, b):
    a, b = abs(a), abs(b)
    if a > b:
        return a * math.sqrt(1.0 + (b / a) ** 2)
    if b > 0.0:
        return b * math.sqrt(1.0 + (a / b) ** 2)
    return 0.0


@njit(cache=True, error_model="numpy")
def solve_qp(H, g, C, lower, upper, x, multipliers):
    """Solve the QP of the module docstring into ``x`` (n,); returns a status (:data:`SOLVED`, ...).

    ``multipliers`` (rows of C,) receives each row's multiplier with the sign convention of
    ``H x + g + C^T z = 0``: ``z_i < 0`` where row i is at ``lower_i``, ``> 0`` at ``upper_i``, 0
    where neither binds. ``H``, ``g``, ``C``, the bounds are not changed. On a status other than
    :data:`SOLVED`, ``x`` holds the last iterate.
    """
    n = g.shape[0]
    rows = C.shape[0]
    # the one-sided constraints a_c . x >= b_c: the lower sides, then the upper ones (as -C x >= -u)
    side_row = np.empty(2 * rows, np.int64)
    side_sign = np.empty(2 * rows)
    m = 0
    for i in range(rows):
        if lower[i] > -INFINITE:
            side_row[m], side_sign[m] = i, 1.0
            m += 1
    for i in range(rows):
        if upper[i] < INFINITE:
            side_row[m], side_sign[m] = i, -1.0
            m += 1
    side_row, side_sign = side_row[:m], side_sign[:m]
    b = np.empty(m)
    for c in range(m):
        i = side_row[c]
        b[c] = lower[i] if side_sign[c] > 0.0 else -upper[i]
    for i in range(rows):
        multipliers[i] = 0.0

    # H = L L^T; J = L^{-T}; x = -H^{-1} g
    L, J = np.zeros((n, n)), np.zeros((n, n))
    if not _factor(H, L, J):
        return NOT_POSITIVE_DEFINITE
    trace_h, trace_j = 0.0, 0.0
    for j in range(n):
        trace_h += H[j, j]
        trace_j += J[j, j]
    y = np.empty(n)  # L^{-1} g, then x = -L^{-T} y
    for i in range(n):
        acc = g[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]
    for i in range(n):
        x[i] = -x[i]

    R = np.zeros((n, n))
    active = np.empty(n, np.int64)  # active[k]: the constraint in column k of R
    u = np.zeros(n + 1)  # the active constraints' multipliers (>= 0)
    is_active = np.zeros(m, np.bool_)
    excluded = np.zeros(m, np.bool_)  # a constraint dependent on the active ones, skipped this round
    s = np.empty(m)
    d, z, r, normal = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    x_saved, u_saved, active_saved = np.empty(n), np.empty(n + 1), np.empty(n, np.int64)
    q = _start_at_bounds(H, g, C, side_row, side_sign, b, L, x, J, R, active, u, is_active)
    r_norm = 1.0
    for k in range(q):
        r_norm = max(r_norm, abs(R[k, k]))
    tolerance = m * _EPS * trace_h * trace_j * 100.0
    max_iterations = 50 * (m + n) + 100
    iterations = 0
    while True:  # step 1: the most violated constraint
        iterations += 1
        if iterations > max_iterations:
            return MAX_ITERATIONS
        infeasibility = 0.0
        for c in range(m):
            i = side_row[c]
            acc = 0.0
            for j in range(n):
                acc += C[i, j] * x[j]
            s[c] = side_sign[c] * acc - b[c]
            infeasibility += min(0.0, s[c])
            excluded[c] = False
        if abs(infeasibility) <= tolerance:
            break
        x_saved[:] = x
        u_saved[:q] = u[:q]
        active_saved[:q] = active[:q]
        q_saved = q
        added = False
        while not added:  # step 2: a violated constraint p to add
            p = -1
            worst = 0.0
            for c in range(m):
                if s[c] < worst and not is_active[c] and not excluded[c]:
                    worst, p = s[c], c
            if p < 0:
                _write_multipliers(u, active, q, side_row, side_sign, multipliers)
                return SOLVED
            i_p, sign_p = side_row[p], side_sign[p]
            for j in range(n):
                normal[j] = sign_p * C[i_p, j]
            u[q] = 0.0
            while True:  # steps 2a-2c
                for j in range(n):  # d = J^T n
                    acc = 0.0
                    for k in range(n):
                        acc += J[k, j] * normal[k]
                    d[j] = acc
                for k in range(n):  # z = J_2 d_2, the primal direction
                    acc = 0.0
                    for j in range(q, n):
                        acc += J[k, j] * d[j]
                    z[k] = acc
                for k in range(q - 1, -1, -1):  # r = R^{-1} d_1, the dual direction
                    acc = d[k]
                    for j in range(k + 1, q):
                        acc -= R[k, j] * r[j]
                    r[k] = acc / R[k, k]
                t_dual, drop = np.inf, -1
                for k in range(q):
                    if r[k] > 0.0 and u[k] / r[k] < t_dual:
                        t_dual, drop = u[k] / r[k], k
                zz, zn = 0.0, 0.0
                for k in range(n):
                    zz += z[k] * z[k]
                    zn += z[k] * normal[k]
                t_primal = -s[p] / zn if abs(zz) > _EPS else np.inf
                t = min(t_dual, t_primal)
                if t == np.inf:
                    return INFEASIBLE
                if t_primal == np.inf:  # a step in the dual space only: drop a constraint
                    for k in range(q):
                        u[k] -= t * r[k]
                    u[q] += t
                    q = _drop(R, J, active, u, is_active, q, drop, n)
                    continue
                for k in range(n):
                    x[k] += t * z[k]
                for k in range(q):
                    u[k] -= t * r[k]
                u[q] += t
                if t == t_primal:  # the full step: p joins the active set
                    if _add(R, J, d, q, n, r_norm):
                        active[q] = p
                        is_active[p] = True
                        r_norm = max(r_norm, abs(d[q]))
                        q += 1
                        added = True
                    else:  # dependent on the active set: back to the saved point, skip p
                        excluded[p] = True
                        for k in range(q):
                            is_active[active[k]] = False
                        q = q_saved
                        active[:q] = active_saved[:q]
                        u[:q] = u_saved[:q]
                        for k in range(q):
                            is_active[active[k]] = True
                        x[:] = x_saved
                        _refactor(L, C, side_row, side_sign, active, q, n, R, J)
                    break
                q = _drop(R, J, active, u, is_active, q, drop, n)  # a partial step
                acc = 0.0
                for j in range(n):
                    acc += C[i_p, j] * x[j]
                s[p] = sign_p * acc - b[p]
    _write_multipliers(u, active, q, side_row, side_sign, multipliers)
    return SOLVED


@njit(cache=True)
def _start_at_bounds(H, g, C, side_row, side_sign, b, L, x, J, R, active, u, is_active):
    """Start with the simple lower bounds active (the slacks' ``s >= 0``): returns how many.

    A lower-side constraint whose row of C has one nonzero, on a variable ``j`` that H couples
    with no other, starts active when its multiplier at the bound, ``(H_jj x_j + g_j) / C_ij``, is
    positive; ``x_j`` moves to the bound. Then ``x`` is still the minimum with those constraints
    as equalities (the variable is decoupled) and every multiplier is >= 0, which is the dual
    feasible start the method needs. ``J``'s columns are permuted so that those variables' come
    first (``J^T N = [R; 0]`` with ``R`` diagonal). Without such a bound it returns 0 and ``J``,
    ``x`` are unchanged.
    """
    n, m = x.shape[0], side_row.shape[0]
    taken = np.zeros(n, np.bool_)
    order = np.empty(n, np.int64)
    q = 0
    for c in range(m):
        if side_sign[c] < 0.0:
            continue
        i = side_row[c]
        j, nonzero = -1, 0
        for k in range(n):
            if C[i, k] != 0.0:
                j, nonzero = k, nonzero + 1
        if nonzero != 1 or taken[j]:
            continue
        decoupled = True
        for k in range(n):
            if k != j and (H[j, k] != 0.0 or H[k, j] != 0.0):
                decoupled = False
                break
        if not decoupled:
            continue
        bound = b[c] / C[i, j]
        multiplier = (H[j, j] * bound + g[j]) / C[i, j]
        if not multiplier > 0.0:
            continue
        x[j] = bound
        taken[j] = True
        order[q] = j
        active[q] = c
        u[q] = multiplier
        R[q, q] = C[i, j] / L[j, j]
        is_active[c] = True
        q += 1
    if q == 0:
        return 0
    position = q
    for j in range(n):
        if not taken[j]:
            order[position] = j
            position += 1
    permuted = J.copy()
    for k in range(n):
        for col in range(n):
            J[k, col] = permuted[k, order[col]]
    return q


@njit(cache=True, inline="always")
def _write_multipliers(u, active, q, side_row, side_sign, multipliers):
    for k in range(q):
        c = active[k]
        multipliers[side_row[c]] -= side_sign[c] * u[k]


@njit(cache=True)
def _add(R, J, d, q, n, r_norm):
    """Turn columns q..n-1 of ``J`` so that ``d = J^T n`` has zeros past q, and write column q
    of ``R``; False when the new normal depends on the active ones."""
    for j in range(n - 1, q, -1):
        a, c = d[j - 1], d[j]
        h = _hypot(a, c)
        if h == 0.0:
            continue
        d[j] = 0.0
        cos, sin = a / h, c / h
        if cos < 0.0:
            cos, sin = -cos, -sin
            d[j - 1] = -h
        else:
            d[j - 1] = h
        ratio = sin / (1.0 + cos)
        for k in range(n):
            t1, t2 = J[k, j - 1], J[k, j]
            J[k, j - 1] = t1 * cos + t2 * sin
            J[k, j] = ratio * (t1 + J[k, j - 1]) - t2
    for k in range(q + 1):
        R[k, q] = d[k]
    return abs(d[q]) > _EPS * r_norm


@njit(cache=True)
def _drop(R, J, active, u, is_active, q, position, n):
    """Remove the active constraint at ``position``; returns the new count."""
    is_active[active[position]] = False
    for k in range(position, q - 1):
        active[k] = active[k + 1]
        u[k] = u[k + 1]
        for i in range(n):
            R[i, k] = R[i, k + 1]
    u[q - 1] = u[q]
    u[q] = 0.0
    for i in range(n):
        R[i, q - 1] = 0.0
    q -= 1
    for j in range(position, q):  # R is upper Hessenberg from column ``position``: back to triangular
        a, c = R[j, j], R[j + 1, j]
        h = _hypot(a, c)
        if h == 0.0:
            continue
        cos, sin = a / h, c / h
        R[j + 1, j] = 0.0
        if cos < 0.0:
            R[j, j] = -h
            cos, sin = -cos, -sin
        else:
            R[j, j] = h
        ratio = sin / (1.0 + cos)
        for k in range(j + 1, q):
            t1, t2 = R[j, k], R[j + 1, k]
            R[j, k] = t1 * cos + t2 * sin
            R[j + 1, k] = ratio * (t1 + R[j, k]) - t2
        for k in range(n):
            t1, t2 = J[k, j], J[k, j + 1]
            J[k, j] = t1 * cos + t2 * sin
            J[k, j + 1] = ratio * (J[k, j] + t1) - t2
    return q


@njit(cache=True)
def _factor(H, L, J):
    """``H = L L^T`` (Cholesky) and ``J = L^{-T}``; False when ``H`` is not positive definite."""
    n = H.shape[0]
    for j in range(n):
        acc = H[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return False
        L[j, j] = math.sqrt(acc)
        for i in range(j + 1, n):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    _inverse_transpose(L, J)
    return True


@njit(cache=True)
def _inverse_transpose(L, J):
    """``J = L^{-T}`` for lower triangular ``L`` (upper triangular; solves ``L^T J = I``)."""
    n = L.shape[0]
    J[:, :] = 0.0
    for col in range(n):
        for i in range(col, -1, -1):
            acc = 1.0 if i == col else 0.0
            for k in range(i + 1, col + 1):
                acc -= L[k, i] * J[k, col]
            J[i, col] = acc / L[i, i]


@njit(cache=True)
def _refactor(L, C, side_row, side_sign, active, q, n, R, J):
    """``J`` and ``R`` for the active set ``active[:q]`` afresh (after a dependent constraint
    was skipped): ``J = L^{-T}``, then each active normal added in order."""
    _inverse_transpose(L, J)
    R[:, :] = 0.0
    d = np.empty(n)
    r_norm = 1.0
    for k in range(q):
        c = active[k]
        for j in range(n):
            acc = 0.0
            for i in range(n):
                acc += J[i, j] * side_sign[c] * C[side_row[c], i]
            d[j] = acc
        _add(R, J, d, k, n, r_norm)
        r_norm = max(r_norm, abs(d[k]))
