"""Compiled (numba) collidability pairs: the hot path of :class:`CollidabilityMeasure`.

One loop over link-obstacle pairs computes ``c_ij``, its branch, ``phi`` and the world-frame
gradient sums per link, with no allocation inside the loop. It is the same function as the
numpy :func:`collidability.reference.collidability.pair_values` (same branches, conventions and
rim blend), written per pair in real arithmetic. Its derivatives are exact forward-mode
derivatives (each intermediate carries its tangent along the six inputs ``X`` and ``V``), not
the complex step of the numpy reference; tests hold the two, and the literal reference,
against each other. No fastmath: with reassociation allowed, two specialisations of the
same kernel (say, for contiguous and strided inputs) may round differently, and a sweep's
tables must not depend on which process compiled what.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._kinematics_kernel import (
    desired_velocity_jacobian,
    link_point_kinematics,
    rigid_points_gradient,
)

ZERO, SPLINE, COLLISION, PENETRATION = 0, 1, 2, 3
_TINY = 1e-300

# Rows of the per-call workspace of scalar tangents (each (6,): d/dX then d/dV).
(_NX2, _SPEED, _A, _B, _DISC, _NX, _INV, _VU, _PN, _ROOT, _CU, _NB, _BD, _COS, _SIN, _PHI, _SQ, _TP,
 _DIST, _VAL, _R, _RIM, _TMP, _N_ROWS) = range(24)


@njit(cache=True, inline="always", error_model="numpy")
def _soft_inverse(d, floor):
    """``1/d`` above ``floor``, else its tangent line; and its derivative."""
    if d >= floor:
        return 1.0 / d, -1.0 / (d * d)
    return 2.0 / floor - d / (floor * floor), -1.0 / (floor * floor)


@njit(cache=True, inline="always", error_model="numpy")
def _dot_t(a, Ta, b, Tb, out):
    """``a . b`` for 3-vectors with (3, 6) tangents; writes the tangent to ``out``."""
    for k in range(6):
        out[k] = a[0] * Tb[0, k] + a[1] * Tb[1, k] + a[2] * Tb[2, k] + b[0] * Ta[0, k] + b[1] * Ta[1, k] \
            + b[2] * Ta[2, k]
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, error_model="numpy")
def pair_with_gradient(X, V, D, phi_max, floor, still_speed, eps, S, T3, grad):
    """``(c_ij, label, phi)`` and ``grad`` (6,) = ``(dc/dX, dc/dV)`` for one pair (unit-sphere X, V).

    ``S`` (_N_ROWS, 6) and ``T3`` (8, 3, 6) are workspaces. Same function as ``pair_values``.
    """
    for k in range(6):
        grad[k] = 0.0
    Tx, Tv, Tdv, Tu, Tp, Tw, Tdb, Tcr = T3[0], T3[1], T3[2], T3[3], T3[4], T3[5], T3[6], T3[7]
    for i in range(3):
        for k in range(6):
            Tx[i, k] = 0.0
            Tv[i, k] = 0.0
        Tx[i, i] = 1.0
        Tv[i, 3 + i] = 1.0
        for k in range(6):
            Tdv[i, k] = D[i] * Tv[i, k]
    x0, x1, x2 = X[0], X[1], X[2]
    nX2 = _dot_t(X, Tx, X, Tx, S[_NX2])
    nX = math.sqrt(nX2)
    if nX2 <= 1.0:  # penetration: continues the head-on collision branch, grows with depth
        d_min = min(D[0], min(D[1], D[2]))
        for k in range(6):
            grad[k] = -d_min / (floor * floor) * S[_NX2, k] / (2.0 * nX)
        return 2.0 / floor + (1.0 - nX) * d_min / (floor * floor), PENETRATION, 0.0
    dv = (D[0] * V[0], D[1] * V[1], D[2] * V[2])
    speed = math.sqrt(_dot_t(dv, Tdv, dv, Tdv, S[_SPEED]))
    if speed <= _TINY:
        return 0.0, ZERO, 0.0
    for k in range(6):
        S[_SPEED, k] /= 2.0 * speed
    a = _dot_t(V, Tv, V, Tv, S[_A])
    b = _dot_t(V, Tv, X, Tx, S[_B])
    c = nX2 - 1.0
    disc = b * b - a * c
    for k in range(6):
        S[_DISC, k] = 2.0 * b * S[_B, k] - c * S[_A, k] - a * S[_NX2, k]
        S[_NX, k] = S[_NX2, k] / (2.0 * nX)
    inv = 1.0 / nX
    for k in range(6):
        S[_INV, k] = -S[_NX, k] * inv * inv

    # Spline quantities, Eqs. 22-29.
    u = (-x0 * inv, -x1 * inv, -x2 * inv)
    for i in range(3):
        for k in range(6):
            Tu[i, k] = -(Tx[i, k] * inv + X[i] * S[_INV, k])
    vu = _dot_t(V, Tv, u, Tu, S[_VU])
    p = (V[0] - vu * u[0], V[1] - vu * u[1], V[2] - vu * u[2])
    for i in range(3):
        for k in range(6):
            Tp[i, k] = Tv[i, k] - S[_VU, k] * u[i] - vu * Tu[i, k]
    pn = math.sqrt(_dot_t(p, Tp, p, Tp, S[_PN]))
    if pn <= 1e-12 * math.sqrt(a):  # v_c along X: any axis perpendicular to X (held fixed)
        ax = (abs(u[0]), abs(u[1]), abs(u[2]))
        if ax[0] <= ax[1] and ax[0] <= ax[2]:
            h = (1.0, 0.0, 0.0)
        elif ax[1] <= ax[2]:
            h = (0.0, 1.0, 0.0)
        else:
            h = (0.0, 0.0, 1.0)
        q = (u[1] * h[2] - u[2] * h[1], u[2] * h[0] - u[0] * h[2], u[0] * h[1] - u[1] * h[0])
        qn = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
        w = (q[0] / qn, q[1] / qn, q[2] / qn)
        for i in range(3):
            for k in range(6):
                Tw[i, k] = 0.0
    else:
        for k in range(6):
            S[_PN, k] /= 2.0 * pn
        w = (p[0] / pn, p[1] / pn, p[2] / pn)
        for i in range(3):
            for k in range(6):
                Tw[i, k] = Tp[i, k] / pn - p[i] * S[_PN, k] / (pn * pn)
    root = math.sqrt(c)
    cu = root * inv
    for k in range(6):
        S[_ROOT, k] = S[_NX2, k] / (2.0 * root)
        S[_CU, k] = S[_ROOT, k] * inv + root * S[_INV, k]
    db = (D[0] * (cu * u[0] + inv * w[0]), D[1] * (cu * u[1] + inv * w[1]), D[2] * (cu * u[2] + inv * w[2]))
    for i in range(3):
        for k in range(6):
            Tdb[i, k] = D[i] * (S[_CU, k] * u[i] + cu * Tu[i, k] + S[_INV, k] * w[i] + inv * Tw[i, k])
    nb = math.sqrt(_dot_t(db, Tdb, db, Tdb, S[_NB]))
    bd = root * nb  # t_b |v_b|, Eq. 25
    for k in range(6):
        S[_NB, k] /= 2.0 * nb
        S[_BD, k] = S[_ROOT, k] * nb + root * S[_NB, k]
    cosp = _dot_t(dv, Tdv, db, Tdb, S[_COS])
    cr = (dv[1] * db[2] - dv[2] * db[1], dv[2] * db[0] - dv[0] * db[2], dv[0] * db[1] - dv[1] * db[0])
    for k in range(6):
        Tcr[0, k] = Tdv[1, k] * db[2] + dv[1] * Tdb[2, k] - Tdv[2, k] * db[1] - dv[2] * Tdb[1, k]
        Tcr[1, k] = Tdv[2, k] * db[0] + dv[2] * Tdb[0, k] - Tdv[0, k] * db[2] - dv[0] * Tdb[2, k]
        Tcr[2, k] = Tdv[0, k] * db[1] + dv[0] * Tdb[1, k] - Tdv[1, k] * db[0] - dv[1] * Tdb[0, k]
    sinp = math.sqrt(_dot_t(cr, Tcr, cr, Tcr, S[_SIN]))
    if sinp > 0.0:
        for k in range(6):
            S[_SIN, k] /= 2.0 * sinp
    phi = math.atan2(sinp, cosp)  # Eq. 29
    den = sinp * sinp + cosp * cosp
    for k in range(6):
        S[_PHI, k] = (cosp * S[_SIN, k] - sinp * S[_COS, k]) / den

    if b < 0 and disc >= 0:  # collision branch, Eqs. 16-21
        sq = math.sqrt(disc)
        tp = (-b - sq) / a
        for k in range(6):
            S[_SQ, k] = S[_DISC, k] / (2.0 * sq) if sq > 0.0 else 0.0
            S[_TP, k] = (-S[_B, k] - S[_SQ, k] - tp * S[_A, k]) / a
        dist = tp * speed
        value, dvalue = _soft_inverse(dist, floor)
        for k in range(6):
            S[_VAL, k] = dvalue * (S[_TP, k] * speed + tp * S[_SPEED, k])
        if eps > 0.0:  # rim blend
            r = disc / (a * eps)
            if r < 1.0:
                rim, drim = _soft_inverse(bd, floor)
                beta = r * r * (3.0 - 2.0 * r)
                for k in range(6):
                    Tr = S[_DISC, k] / (a * eps) - r * S[_A, k] / a
                    S[_VAL, k] = drim * S[_BD, k] * (1.0 - beta) + beta * S[_VAL, k] \
                        + 6.0 * r * (1.0 - r) * Tr * (value - rim)
                value = rim + beta * (value - rim)
        label = COLLISION
    elif phi < phi_max:  # spline branch, Eq. 32 with Eq. 31's term zero
        s = phi / phi_max
        g0, dg0 = _soft_inverse(bd, floor)
        shape = 1.0 - 3.0 * s * s + 2.0 * s * s * s
        dshape = (6.0 * s * s - 6.0 * s) / phi_max
        value = g0 * shape
        for k in range(6):
            S[_VAL, k] = dg0 * S[_BD, k] * shape + g0 * dshape * S[_PHI, k]
        label = SPLINE
    else:
        return 0.0, ZERO, phi
    if speed < still_speed:  # fade to 0 at rest, C1
        ratio = speed / still_speed
        weight = ratio * ratio * (3.0 - 2.0 * ratio)
        dweight = 6.0 * ratio * (1.0 - ratio) / still_speed
        for k in range(6):
            S[_VAL, k] = S[_VAL, k] * weight + value * dweight * S[_SPEED, k]
        value *= weight
    for k in range(6):
        grad[k] = S[_VAL, k]
    return value, label, phi


@njit(cache=True, error_model="numpy")
def collidability_pairs(centers, rotations, radii, link_velocity, obstacle_positions, obstacle_velocities,
                        obstacle_radii, phi_max, floor, still_speed, eps,
                        values, labels, phis, sum_gx, sum_gv, sum_rot):
    """All pairs: fills ``values``, ``labels``, ``phis`` (L, K) and per-link world sums (L, 3).

    ``sum_gx[l] = sum_j dc_lj/dx_c``, ``sum_gv[l] = sum_j dc_lj/dv_c`` and
    ``sum_rot[l] = sum_j (x_c x dc/dx_c + v_c x dc/dv_c)`` (the rotation of ``R_l``), with
    ``x_c = x_jc - x_ic`` and ``v_c = xdot_jc - xdot_ic`` (Eqs. 12-14). Returns the number of
    penetrating pairs.
    """
    penetrating = 0
    L, K = centers.shape[0], obstacle_positions.shape[0]
    S = np.empty((_N_ROWS, 6))
    T3 = np.empty((8, 3, 6))
    grad = np.empty(6)
    X = np.empty(3)
    V = np.empty(3)
    D = np.empty(3)
    xc = np.empty(3)
    vc = np.empty(3)
    gx = np.empty(3)
    gv = np.empty(3)
    for l in range(L):
        for i in range(3):
            sum_gx[l, i] = 0.0
            sum_gv[l, i] = 0.0
            sum_rot[l, i] = 0.0
        R = rotations[l]
        for j in range(K):
            for i in range(3):
                xc[i] = obstacle_positions[j, i] - centers[l, i]
                vc[i] = obstacle_velocities[j, i] - link_velocity[l, i]
            for i in range(3):  # X = Q x_c, V = Q v_c (Eq. 10), Q = D^-1 R^T
                D[i] = radii[l, i] + obstacle_radii[j]
                X[i] = (R[0, i] * xc[0] + R[1, i] * xc[1] + R[2, i] * xc[2]) / D[i]
                V[i] = (R[0, i] * vc[0] + R[1, i] * vc[1] + R[2, i] * vc[2]) / D[i]
            value, label, phi = pair_with_gradient(X, V, D, phi_max, floor, still_speed, eps, S, T3, grad)
            values[l, j] = value
            labels[l, j] = label
            phis[l, j] = phi
            if label == PENETRATION:
                penetrating += 1
            for i in range(3):  # world frame: dc/dx_c = R D^-1 dc/dX
                gx[i] = (R[i, 0] * grad[0] / D[0] + R[i, 1] * grad[1] / D[1] + R[i, 2] * grad[2] / D[2])
                gv[i] = (R[i, 0] * grad[3] / D[0] + R[i, 1] * grad[4] / D[1] + R[i, 2] * grad[5] / D[2])
                sum_gx[l, i] += gx[i]
                sum_gv[l, i] += gv[i]
            sum_rot[l, 0] += xc[1] * gx[2] - xc[2] * gx[1] + vc[1] * gv[2] - vc[2] * gv[1]
            sum_rot[l, 1] += xc[2] * gx[0] - xc[0] * gx[2] + vc[2] * gv[0] - vc[0] * gv[2]
            sum_rot[l, 2] += xc[0] * gx[1] - xc[1] * gx[0] + vc[0] * gv[1] - vc[1] * gv[0]
    return penetrating


@njit(cache=True, error_model="numpy")
def collidability_and_gradient(centers, rotations, radii, support, ancestor, J_world, J, J_pinv, JJt_inv, dJ,
                               task_velocity, obstacle_positions, obstacle_velocities, obstacle_radii, params,
                               values, labels, phis, sums, jac_p, jac_w, link_velocity, d_qdot, gradient):
    """``C`` (Eq. 34) pair by pair and ``dC/dtheta`` (nv,) in one call; returns ``(C, penetrating pairs)``.

    The chain of :func:`link_point_kinematics` (link centres' velocities under
    ``qdot_d = J^+ xdot_d``, Eq. 15), :func:`collidability_pairs`, ``d qdot_d / dq`` and
    :func:`rigid_points_gradient`. ``params = (phi_max, distance_floor, still_speed, rim_smoothing)``;
    ``sums`` (3, L, 3) receives the per-link sums of ``collidability_pairs``.
    """
    qdot_d = J_pinv @ task_velocity
    link_point_kinematics(J_world, support, centers, qdot_d, jac_p, jac_w, link_velocity)
    penetrating = collidability_pairs(centers, rotations, radii, link_velocity, obstacle_positions,
                                      obstacle_velocities, obstacle_radii, params[0], params[1], params[2],
                                      params[3], values, labels, phis, sums[0], sums[1], sums[2])
    desired_velocity_jacobian(dJ, J, J_pinv, JJt_inv, task_velocity, qdot_d, d_qdot)
    # x_c and v_c hold the link centre with a minus sign, hence the negated sums.
    rigid_points_gradient(J_world, support, ancestor, centers, qdot_d, jac_p, jac_w, d_qdot, sums[0], sums[2],
                          sums[1], gradient)
    for k in range(gradient.shape[0]):
        gradient[k] = -gradient[k]
    return values.sum(), penetrating
