"""Compiled (numba) collidability pairs: the hot path of :class:`CollidabilityMeasure`.

One loop over link-obstacle pairs computes ``c_ij``, its branch, ``phi`` and the world-frame
gradient sums per link, with no allocation inside the loop. It is the same function as the
numpy :func:`collidability.reference.collidability.pair_values` (same branches, conventions and
rim blend), written per pair in real scalars. Its derivatives are exact reverse-mode
derivatives (a forward pass, then one adjoint sweep back through the branch taken), not the
complex step of the numpy reference; tests hold the two, and the literal reference, against
each other. No fastmath: with reassociation allowed, two specialisations of the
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
from ..geometry._distance_kernel import point_in_axes
from ..geometry._hull_kernel import HULL_WORK_ROWS, active_feature, hull_nearest_point
from ..geometry._primitive_kernel import BOX, CYLINDER, ELLIPSOID, HALF_SPACE, POLYTOPE, PRIMITIVE_ITERATIONS

ZERO, SPLINE, COLLISION, PENETRATION = 0, 1, 2, 3
SPHERES_ONLY, NEAREST_POINT = 0, 1  # the readings of shapes other than spheres (params[5]; docs/reading.md)
_TINY = 1e-300


@njit(cache=True, inline="always", error_model="numpy")
def _soft_inverse(d, floor):
    """``1/d`` above ``floor``, else its tangent line; and its derivative."""
    if d >= floor:
        return 1.0 / d, -1.0 / (d * d)
    return 2.0 / floor - d / (floor * floor), -1.0 / (floor * floor)


@njit(cache=True, inline="always", error_model="numpy")
def pair_with_gradient(X, V, D, phi_max, floor, still_speed, eps, grad):
    """``(c_ij, label, phi)`` and ``grad`` (6,) = ``(dc/dX, dc/dV)`` for one pair (unit-sphere X, V).

    Same function as ``pair_values`` (Eqs. 16-32, the rim blend and the fade at rest). The
    gradient is reverse mode: a forward pass of scalars, then one adjoint sweep back through
    the branch taken (``*_bar`` is d c_ij / d ``*``); the spline quantities' adjoints are
    skipped when the value does not depend on them (the collision branch off the rim band).
    """
    x0, x1, x2 = X[0], X[1], X[2]
    v0, v1, v2 = V[0], V[1], V[2]
    D0, D1, D2 = D[0], D[1], D[2]
    nX2 = x0 * x0 + x1 * x1 + x2 * x2
    nX = math.sqrt(nX2)
    if nX2 <= 1.0:  # penetration: continues the head-on collision branch, grows with depth
        d_min = min(D0, min(D1, D2))
        coef = -d_min / (floor * floor) / nX
        grad[0], grad[1], grad[2] = coef * x0, coef * x1, coef * x2
        grad[3] = grad[4] = grad[5] = 0.0
        return 2.0 / floor + (1.0 - nX) * d_min / (floor * floor), PENETRATION, 0.0
    dv0, dv1, dv2 = D0 * v0, D1 * v1, D2 * v2
    speed = math.sqrt(dv0 * dv0 + dv1 * dv1 + dv2 * dv2)
    if speed <= _TINY:
        for k in range(6):
            grad[k] = 0.0
        return 0.0, ZERO, 0.0
    a = v0 * v0 + v1 * v1 + v2 * v2
    b = v0 * x0 + v1 * x1 + v2 * x2
    c = nX2 - 1.0
    disc = b * b - a * c
    inv = 1.0 / nX

    # Spline quantities, Eqs. 22-29.
    u0, u1, u2 = -x0 * inv, -x1 * inv, -x2 * inv
    vu = v0 * u0 + v1 * u1 + v2 * u2
    p0, p1, p2 = v0 - vu * u0, v1 - vu * u1, v2 - vu * u2
    pn = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    degenerate = pn <= 1e-12 * math.sqrt(a)
    if degenerate:  # v_c along X: any axis perpendicular to X (held fixed)
        ax0, ax1, ax2 = abs(u0), abs(u1), abs(u2)
        if ax0 <= ax1 and ax0 <= ax2:
            h0, h1, h2 = 1.0, 0.0, 0.0
        elif ax1 <= ax2:
            h0, h1, h2 = 0.0, 1.0, 0.0
        else:
            h0, h1, h2 = 0.0, 0.0, 1.0
        q0, q1, q2 = u1 * h2 - u2 * h1, u2 * h0 - u0 * h2, u0 * h1 - u1 * h0
        qn = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        w0, w1, w2 = q0 / qn, q1 / qn, q2 / qn
    else:
        w0, w1, w2 = p0 / pn, p1 / pn, p2 / pn
    root = math.sqrt(c)
    cu = root * inv
    e0, e1, e2 = cu * u0 + inv * w0, cu * u1 + inv * w1, cu * u2 + inv * w2
    db0, db1, db2 = D0 * e0, D1 * e1, D2 * e2
    nb = math.sqrt(db0 * db0 + db1 * db1 + db2 * db2)
    bd = root * nb  # t_b |v_b|, Eq. 25
    cosp = dv0 * db0 + dv1 * db1 + dv2 * db2
    cr0, cr1, cr2 = dv1 * db2 - dv2 * db1, dv2 * db0 - dv0 * db2, dv0 * db1 - dv1 * db0
    sinp = math.sqrt(cr0 * cr0 + cr1 * cr1 + cr2 * cr2)
    phi = math.atan2(sinp, cosp)  # Eq. 29

    # The value, and the adjoints of the quantities it reads directly.
    a_bar = b_bar = disc_bar = bd_bar = phi_bar = 0.0
    sq = tp = dvalue = value_c_bar = 0.0
    if b < 0 and disc >= 0:  # collision branch, Eqs. 16-21
        sq = math.sqrt(disc)
        tp = (-b - sq) / a
        value_c, dvalue = _soft_inverse(tp * speed, floor)
        value, value_c_bar = value_c, 1.0  # value_c_bar, and the others below, are per unit of value
        if eps > 0.0:  # rim blend
            r = disc / (a * eps)
            if r < 1.0:
                rim, drim = _soft_inverse(bd, floor)
                beta = r * r * (3.0 - 2.0 * r)
                value = rim + beta * (value_c - rim)
                value_c_bar = beta
                r_bar = (value_c - rim) * 6.0 * r * (1.0 - r)
                disc_bar += r_bar / (a * eps)
                a_bar -= r_bar * r / a
                bd_bar = drim * (1.0 - beta)
        label = COLLISION
    elif phi < phi_max:  # spline branch, Eq. 32 with Eq. 31's term zero
        s = phi / phi_max
        g0, dg0 = _soft_inverse(bd, floor)
        shape = 1.0 - 3.0 * s * s + 2.0 * s * s * s
        value = g0 * shape
        bd_bar = dg0 * shape
        phi_bar = g0 * (6.0 * s * s - 6.0 * s) / phi_max
        label = SPLINE
    else:
        for k in range(6):
            grad[k] = 0.0
        return 0.0, ZERO, phi
    weight, speed_bar = 1.0, 0.0
    if speed < still_speed:  # fade to 0 at rest, C1
        ratio = speed / still_speed
        weight = ratio * ratio * (3.0 - 2.0 * ratio)
        speed_bar = value * 6.0 * ratio * (1.0 - ratio) / still_speed
    if label == COLLISION:
        dist_bar = dvalue * value_c_bar
        tp_bar = speed * dist_bar
        speed_bar += weight * tp * dist_bar
        b_bar -= tp_bar / a
        a_bar -= tp * tp_bar / a
        if sq > 0.0:
            disc_bar -= tp_bar / (a * 2.0 * sq)
    # every adjoint from here on is scaled by the fade's weight
    a_bar *= weight
    b_bar *= weight
    disc_bar *= weight
    bd_bar *= weight
    phi_bar *= weight
    b_bar += 2.0 * b * disc_bar
    a_bar -= c * disc_bar
    c_bar = -a * disc_bar
    X_bar0 = X_bar1 = X_bar2 = 0.0
    V_bar0 = V_bar1 = V_bar2 = 0.0
    dv_bar0 = dv_bar1 = dv_bar2 = 0.0
    nX_bar = 0.0
    if bd_bar != 0.0 or phi_bar != 0.0:  # back through the spline quantities
        den = sinp * sinp + cosp * cosp
        sinp_bar, cosp_bar = phi_bar * cosp / den, -phi_bar * sinp / den
        cr_bar0 = cr_bar1 = cr_bar2 = 0.0
        if sinp > 0.0:
            cr_bar0, cr_bar1, cr_bar2 = sinp_bar * cr0 / sinp, sinp_bar * cr1 / sinp, sinp_bar * cr2 / sinp
        # cr = dv x db: dv_bar += db x cr_bar, db_bar += cr_bar x dv; cosp = dv . db
        dv_bar0 = db1 * cr_bar2 - db2 * cr_bar1 + cosp_bar * db0
        dv_bar1 = db2 * cr_bar0 - db0 * cr_bar2 + cosp_bar * db1
        dv_bar2 = db0 * cr_bar1 - db1 * cr_bar0 + cosp_bar * db2
        nb_bar = root * bd_bar
        root_bar = nb * bd_bar
        db_bar0 = cr_bar1 * dv2 - cr_bar2 * dv1 + cosp_bar * dv0 + nb_bar * db0 / nb
        db_bar1 = cr_bar2 * dv0 - cr_bar0 * dv2 + cosp_bar * dv1 + nb_bar * db1 / nb
        db_bar2 = cr_bar0 * dv1 - cr_bar1 * dv0 + cosp_bar * dv2 + nb_bar * db2 / nb
        e_bar0, e_bar1, e_bar2 = D0 * db_bar0, D1 * db_bar1, D2 * db_bar2
        cu_bar = u0 * e_bar0 + u1 * e_bar1 + u2 * e_bar2
        inv_bar = w0 * e_bar0 + w1 * e_bar1 + w2 * e_bar2 + root * cu_bar
        root_bar += inv * cu_bar
        c_bar += root_bar / (2.0 * root)
        u_bar0, u_bar1, u_bar2 = cu * e_bar0, cu * e_bar1, cu * e_bar2
        if not degenerate:  # w = p / |p|
            w_bar0, w_bar1, w_bar2 = inv * e_bar0, inv * e_bar1, inv * e_bar2
            ww = w0 * w_bar0 + w1 * w_bar1 + w2 * w_bar2
            p_bar0, p_bar1, p_bar2 = (w_bar0 - w0 * ww) / pn, (w_bar1 - w1 * ww) / pn, (w_bar2 - w2 * ww) / pn
            # p = V - vu u, vu = V . u
            vu_bar = -(u0 * p_bar0 + u1 * p_bar1 + u2 * p_bar2)
            u_bar0 += vu_bar * v0 - vu * p_bar0
            u_bar1 += vu_bar * v1 - vu * p_bar1
            u_bar2 += vu_bar * v2 - vu * p_bar2
            V_bar0 += p_bar0 + vu_bar * u0
            V_bar1 += p_bar1 + vu_bar * u1
            V_bar2 += p_bar2 + vu_bar * u2
        # u = -X inv
        X_bar0, X_bar1, X_bar2 = -inv * u_bar0, -inv * u_bar1, -inv * u_bar2
        inv_bar -= x0 * u_bar0 + x1 * u_bar1 + x2 * u_bar2
        nX_bar = -inv * inv * inv_bar
    nX2_bar = nX_bar / (2.0 * nX) + c_bar
    speed_bar /= speed  # now per unit of dv along dv
    dv_bar0 += speed_bar * dv0
    dv_bar1 += speed_bar * dv1
    dv_bar2 += speed_bar * dv2
    grad[0] = X_bar0 + b_bar * v0 + 2.0 * nX2_bar * x0
    grad[1] = X_bar1 + b_bar * v1 + 2.0 * nX2_bar * x1
    grad[2] = X_bar2 + b_bar * v2 + 2.0 * nX2_bar * x2
    grad[3] = V_bar0 + b_bar * x0 + 2.0 * a_bar * v0 + D0 * dv_bar0
    grad[4] = V_bar1 + b_bar * x1 + 2.0 * a_bar * v1 + D1 * dv_bar1
    grad[5] = V_bar2 + b_bar * x2 + 2.0 * a_bar * v2 + D2 * dv_bar2
    return value * weight, label, phi


@njit(cache=True, error_model="numpy")
def _pair_scratch():
    """The scratch of a pair loop: ``grad`` (6,), then ``X``, ``V``, ``D``, ``x_c``, ``v_c``,
    ``gx``, ``gv`` (3,) each."""
    return (np.empty(6), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3),
            np.empty(3))


@njit(cache=True, inline="always", error_model="numpy")
def _pair_into_sums(l, R, radii, xc, vc, obstacle_radius, phi_max, floor, still_speed, eps, grad, X, V, D, gx, gv,
                    sum_gx, sum_gv, sum_rot):
    """One pair of link ``l`` (its rotation ``R``) and a sphere of ``obstacle_radius`` at ``x_c``
    from the link centre, moving at ``v_c``: ``(c_ij, label, phi)``, with ``gx``, ``gv`` the world
    gradients ``dc/dx_c``, ``dc/dv_c``, added to the link's sums."""
    for i in range(3):  # X = Q x_c, V = Q v_c (Eq. 10), Q = D^-1 R^T
        D[i] = radii[l, i] + obstacle_radius
        X[i] = (R[0, i] * xc[0] + R[1, i] * xc[1] + R[2, i] * xc[2]) / D[i]
        V[i] = (R[0, i] * vc[0] + R[1, i] * vc[1] + R[2, i] * vc[2]) / D[i]
    value, label, phi = pair_with_gradient(X, V, D, phi_max, floor, still_speed, eps, grad)
    for i in range(3):  # world frame: dc/dx_c = R D^-1 dc/dX
        gx[i] = (R[i, 0] * grad[0] / D[0] + R[i, 1] * grad[1] / D[1] + R[i, 2] * grad[2] / D[2])
        gv[i] = (R[i, 0] * grad[3] / D[0] + R[i, 1] * grad[4] / D[1] + R[i, 2] * grad[5] / D[2])
        sum_gx[l, i] += gx[i]
        sum_gv[l, i] += gv[i]
    sum_rot[l, 0] += xc[1] * gx[2] - xc[2] * gx[1] + vc[1] * gv[2] - vc[2] * gv[1]
    sum_rot[l, 1] += xc[2] * gx[0] - xc[0] * gx[2] + vc[2] * gv[0] - vc[0] * gv[2]
    sum_rot[l, 2] += xc[0] * gx[1] - xc[1] * gx[0] + vc[0] * gv[1] - vc[1] * gv[0]
    return value, label, phi


@njit(cache=True, error_model="numpy")
def collidability_pairs(centers, rotations, radii, link_velocity, obstacle_positions, obstacle_velocities,
                        obstacle_radii, phi_max, floor, still_speed, eps, influence,
                        values, labels, phis, sum_gx, sum_gv, sum_rot):
    """All pairs: fills ``values``, ``labels``, ``phis`` (L, K) and per-link world sums (L, 3).

    A pair whose distance bound (centre distance less the largest semi-axis and the radius)
    exceeds ``influence`` [m] (``inf``: none) is left out: value 0, branch ``ZERO``.

    ``sum_gx[l] = sum_j dc_lj/dx_c``, ``sum_gv[l] = sum_j dc_lj/dv_c`` and
    ``sum_rot[l] = sum_j (x_c x dc/dx_c + v_c x dc/dv_c)`` (the rotation of ``R_l``), with
    ``x_c = x_jc - x_ic`` and ``v_c = xdot_jc - xdot_ic`` (Eqs. 12-14). Returns the number of
    penetrating pairs.
    """
    penetrating = 0
    L, K = centers.shape[0], obstacle_positions.shape[0]
    grad, X, V, D, xc, vc, gx, gv = _pair_scratch()
    for l in range(L):
        for i in range(3):
            sum_gx[l, i] = 0.0
            sum_gv[l, i] = 0.0
            sum_rot[l, i] = 0.0
        R = rotations[l]
        reach = max(radii[l, 0], max(radii[l, 1], radii[l, 2]))
        for j in range(K):
            for i in range(3):
                xc[i] = obstacle_positions[j, i] - centers[l, i]
                vc[i] = obstacle_velocities[j, i] - link_velocity[l, i]
            if influence < math.inf and \
                    math.sqrt(xc[0] * xc[0] + xc[1] * xc[1] + xc[2] * xc[2]) - reach - obstacle_radii[j] > influence:
                values[l, j] = 0.0
                labels[l, j] = ZERO
                phis[l, j] = 0.0
                continue
            value, label, phi = _pair_into_sums(l, R, radii, xc, vc, obstacle_radii[j], phi_max, floor, still_speed,
                                                eps, grad, X, V, D, gx, gv, sum_gx, sum_gv, sum_rot)
            values[l, j] = value
            labels[l, j] = label
            phis[l, j] = phi
            if label == PENETRATION:
                penetrating += 1
    return penetrating


@njit(cache=True, error_model="numpy")
def nearest_shape_point(center, kind, normal, offset, size, position, frame, point, projector, work):
    """The point of a half-space, box, capsule, cylinder, ellipsoid or convex mesh nearest the link
    centre ``center``, as a sphere.

    ``kind`` -1: the half-space ``normal . x <= offset``; ``BOX`` (half extents ``size``),
    ``CAPSULE`` or ``CYLINDER`` (``size = (radius, half length, 0)``, along its frame's z),
    ``ELLIPSOID`` (``size`` its semi-axes), ``HALF_SPACE`` (a turning one: ``size`` its normal in
    its frame) or ``POLYTOPE`` (``size`` its packed row, :mod:`collidability.geometry._hull_kernel`) at
    ``position`` with axes ``frame`` (columns, world). Writes ``point`` (3,), the centre of the
    sphere that stands for the shape (the nearest point of the solid, or of a capsule's axis), and
    ``projector`` (3, 3), ``d point / d center`` (symmetric: the projection on the free
    directions: on a polytope's face its plane, on an edge its line, at a corner none; on a
    cylinder's side, ``r / rho`` times the projection on the tangent plane, with ``rho`` the
    centre's distance from the axis; outside an ellipsoid, ``W - z z^T / sum_k z_k y_k / b_k^2`` in
    its axes, ``y = W p`` the surface point, ``W = diag(b^2 / (b^2 + t))``, ``z = y / (b^2 + t)``,
    ``t`` the normal's multiplier: the implicit function's derivative). Returns the sphere's radius (a
    capsule's; else 0). Projection on a convex set is continuous and 1-Lipschitz, so the reading
    is continuous in the link's pose. ``work`` (:data:`HULL_WORK_ROWS` + 3, 4) is scratch.
    """
    if kind < 0:
        s = normal[0] * center[0] + normal[1] * center[1] + normal[2] * center[2] - offset
        inside = s <= 0.0
        for i in range(3):
            point[i] = center[i] if inside else center[i] - s * normal[i]
            for j in range(3):
                projector[i, j] = (1.0 if i == j else 0.0) - (0.0 if inside else normal[i] * normal[j])
        return 0.0
    f0 = frame[0, 0] * (center[0] - position[0]) + frame[1, 0] * (center[1] - position[1]) \
        + frame[2, 0] * (center[2] - position[2])
    f1 = frame[0, 1] * (center[0] - position[0]) + frame[1, 1] * (center[1] - position[1]) \
        + frame[2, 1] * (center[2] - position[2])
    f2 = frame[0, 2] * (center[0] - position[0]) + frame[1, 2] * (center[1] - position[1]) \
        + frame[2, 2] * (center[2] - position[2])
    radius = 0.0
    if kind == HALF_SPACE:  # a turning half-space: its normal in its frame, the plane through its origin
        h = size[0] * f0 + size[1] * f1 + size[2] * f2
        nx = frame[0, 0] * size[0] + frame[0, 1] * size[1] + frame[0, 2] * size[2]
        ny = frame[1, 0] * size[0] + frame[1, 1] * size[1] + frame[1, 2] * size[2]
        nz = frame[2, 0] * size[0] + frame[2, 1] * size[1] + frame[2, 2] * size[2]
        inside = h <= 0.0
        for i in range(3):
            ni = nx if i == 0 else (ny if i == 1 else nz)
            point[i] = center[i] if inside else center[i] - h * ni
            for j in range(3):
                nj = nx if j == 0 else (ny if j == 1 else nz)
                projector[i, j] = (1.0 if i == j else 0.0) - (0.0 if inside else ni * nj)
        return 0.0
    if kind == CYLINDER:  # the radial and the axial clamps; on the side, d point / d center shrinks by r / rho
        rho = math.sqrt(f0 * f0 + f1 * f1)
        scale = 1.0 if rho <= size[0] else size[0] / rho
        e0, e1 = (f0 / rho, f1 / rho) if rho > size[0] else (0.0, 0.0)
        free2 = 1.0 if abs(f2) < size[1] else 0.0
        f0, f1, f2 = scale * f0, scale * f1, min(size[1], max(-size[1], f2))
        for i in range(3):
            point[i] = position[i] + frame[i, 0] * f0 + frame[i, 1] * f1 + frame[i, 2] * f2
        for i in range(3):
            for j in range(3):
                # frame (scale (I2 - e e^T) on x, y; free2 on z) frame^T
                xi, yi = frame[i, 0], frame[i, 1]
                xj, yj = frame[j, 0], frame[j, 1]
                ei, ej = xi * e0 + yi * e1, xj * e0 + yj * e1
                projector[i, j] = scale * (xi * xj + yi * yj - ei * ej) + free2 * frame[i, 2] * frame[j, 2]
        return 0.0
    if kind == ELLIPSOID:  # the surface point nearest the centre, and d y / d p = W - z z^T / (z . y / b^2)
        local, y, normal_local = work[HULL_WORK_ROWS, :3], work[HULL_WORK_ROWS + 1, :3], work[HULL_WORK_ROWS + 2, :3]
        local[0], local[1], local[2] = f0, f1, f2
        b2 = work[0, :3]
        for i in range(3):
            b2[i] = size[i] * size[i]
        ok, signed = point_in_axes(size[:3], b2, local, PRIMITIVE_ITERATIONS, y, normal_local)
        if not (ok and signed > 0.0):  # inside: the centre itself
            for i in range(3):
                point[i] = center[i]
                for j in range(3):
                    projector[i, j] = 1.0 if i == j else 0.0
            return 0.0
        # p - y = t y / b^2 (the normal's multiplier t > 0), y_i = w_i p_i with w_i = b_i^2 / (b_i^2 + t)
        gy0, gy1, gy2 = y[0] / b2[0], y[1] / b2[1], y[2] / b2[2]
        t = ((f0 - y[0]) * gy0 + (f1 - y[1]) * gy1 + (f2 - y[2]) * gy2) / (gy0 * gy0 + gy1 * gy1 + gy2 * gy2)
        z0, z1, z2 = y[0] / (b2[0] + t), y[1] / (b2[1] + t), y[2] / (b2[2] + t)
        yz = y[0] * z0 / b2[0] + y[1] * z1 / b2[1] + y[2] * z2 / b2[2]
        for i in range(3):
            point[i] = position[i] + frame[i, 0] * y[0] + frame[i, 1] * y[1] + frame[i, 2] * y[2]
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for a in range(3):
                    za = z0 if a == 0 else (z1 if a == 1 else z2)
                    for c in range(3):
                        zc = z0 if c == 0 else (z1 if c == 1 else z2)
                        local_ac = (b2[a] / (b2[a] + t) if a == c else 0.0) - za * zc / yz
                        acc += frame[i, a] * local_ac * frame[j, c]
                projector[i, j] = acc
        return 0.0
    if kind == POLYTOPE:  # a polytope: Gilbert's nearest point, and the faces active there
        local, near, axis = work[HULL_WORK_ROWS], work[HULL_WORK_ROWS + 1], work[HULL_WORK_ROWS + 2]
        local[0], local[1], local[2] = f0, f1, f2
        inside = not hull_nearest_point(size, local, work, near) > 0.0
        feature, _ = active_feature(size, near, axis)
        for i in range(3):
            point[i] = position[i] + frame[i, 0] * near[0] + frame[i, 1] * near[1] + frame[i, 2] * near[2]
        ax = frame[0, 0] * axis[0] + frame[0, 1] * axis[1] + frame[0, 2] * axis[2]
        ay = frame[1, 0] * axis[0] + frame[1, 1] * axis[1] + frame[1, 2] * axis[2]
        az = frame[2, 0] * axis[0] + frame[2, 1] * axis[1] + frame[2, 2] * axis[2]
        for i in range(3):
            ai = ax if i == 0 else (ay if i == 1 else az)
            for j in range(3):
                aj = ax if j == 0 else (ay if j == 1 else az)
                if inside:
                    projector[i, j] = 1.0 if i == j else 0.0
                elif feature == 0:  # a face: its plane
                    projector[i, j] = (1.0 if i == j else 0.0) - ai * aj
                elif feature == 1:  # an edge: its line
                    projector[i, j] = ai * aj
                else:
                    projector[i, j] = 0.0
        return 0.0
    if kind == BOX:  # clamp to the box, axis by axis (its frame)
        free0 = 1.0 if abs(f0) < size[0] else 0.0
        free1 = 1.0 if abs(f1) < size[1] else 0.0
        free2 = 1.0 if abs(f2) < size[2] else 0.0
        f0, f1, f2 = min(size[0], max(-size[0], f0)), min(size[1], max(-size[1], f1)), min(size[2], max(-size[2], f2))
    else:  # CAPSULE: the sphere of its axis nearest the centre
        radius = size[0]
        free0, free1, free2 = 0.0, 0.0, 1.0 if abs(f2) < size[1] else 0.0
        f0, f1, f2 = 0.0, 0.0, min(size[1], max(-size[1], f2))
    for i in range(3):
        point[i] = position[i] + frame[i, 0] * f0 + frame[i, 1] * f1 + frame[i, 2] * f2
        for j in range(3):
            projector[i, j] = frame[i, 0] * free0 * frame[j, 0] + frame[i, 1] * free1 * frame[j, 1] \
                + frame[i, 2] * free2 * frame[j, 2]
    return radius


@njit(cache=True, error_model="numpy")
def shape_collidability_pairs(centers, rotations, radii, link_joints, link_velocity, plane_normals, plane_offsets,
                              plane_velocities, kinds, sizes, positions, frames, primitive_velocities,
                              primitive_spins, phi_max, floor,
                              still_speed, eps, influence, column, values, labels, phis, sum_gx, sum_gv, sum_rot):
    """The nearest-point reading of the half-spaces, boxes, capsules and convex meshes (docs/reading.md).

    Each shape stands, for each link, as the sphere of :func:`nearest_shape_point` (its point
    nearest the link centre), moving with the shape's velocity; its ``c_ij`` is the sphere's of
    Eqs. 10-33. Columns ``column`` on of ``values``, ``labels``, ``phis`` receive the half-spaces
    then the primitives; the per-link sums are added to (as :func:`collidability_pairs` fills
    them), with ``dc/dx_c`` taken through the point's dependence on the centre:
    ``dx_c / dx_ic = P - I``; a turning shape (``primitive_spins``, its angular velocity ``W``)
    moves its point at ``v_o + W x (x_c - x_o)``, so ``dv_c / dx_ic = [W]x P`` too. A link on joint 0 and such a shape are the robot's mount: 0.
    Returns the number of penetrating pairs.
    """
    penetrating = 0
    L, K_h, K_p = centers.shape[0], plane_offsets.shape[0], kinds.shape[0]
    grad, X, V, D, xc, vc, gx, gv = _pair_scratch()
    point = np.empty(3)
    projector = np.empty((3, 3))
    work = np.empty((HULL_WORK_ROWS + 3, 4))
    turning = np.empty(3)
    no_vector = np.zeros(3)
    no_frame = np.zeros((3, 3))
    for l in range(L):
        R = rotations[l]
        reach = max(radii[l, 0], max(radii[l, 1], radii[l, 2]))
        for o in range(K_h + K_p):
            col = column + o
            values[l, col] = 0.0
            labels[l, col] = ZERO
            phis[l, col] = 0.0
            if link_joints[l] == 0:  # the mount
                continue
            if o < K_h:
                rho = nearest_shape_point(centers[l], -1, plane_normals[o], plane_offsets[o], no_vector, no_vector,
                                          no_frame, point, projector, work)
                velocity = plane_velocities[o]
            else:
                p = o - K_h
                rho = nearest_shape_point(centers[l], kinds[p], no_vector, 0.0, sizes[p], positions[p], frames[p],
                                          point, projector, work)
                Wx, Wy, Wz = primitive_spins[p, 0], primitive_spins[p, 1], primitive_spins[p, 2]
                rx, ry, rz = point[0] - positions[p, 0], point[1] - positions[p, 1], point[2] - positions[p, 2]
                turning[0] = primitive_velocities[p, 0] + Wy * rz - Wz * ry
                turning[1] = primitive_velocities[p, 1] + Wz * rx - Wx * rz
                turning[2] = primitive_velocities[p, 2] + Wx * ry - Wy * rx
                velocity = turning
            for i in range(3):
                xc[i] = point[i] - centers[l, i]
                vc[i] = velocity[i] - link_velocity[l, i]
            distance = math.sqrt(xc[0] * xc[0] + xc[1] * xc[1] + xc[2] * xc[2])
            if influence < math.inf and distance - reach - rho > influence:
                continue
            if distance == 0.0:  # the centre inside the solid: the deepest penetration value, flat
                values[l, col] = 2.0 / floor + (rho + min(radii[l, 0], min(radii[l, 1], radii[l, 2]))) / (floor * floor)
                labels[l, col] = PENETRATION
                penetrating += 1
                continue
            value, label, phi = _pair_into_sums(l, R, radii, xc, vc, rho, phi_max, floor, still_speed, eps, grad,
                                                X, V, D, gx, gv, sum_gx, sum_gv, sum_rot)
            values[l, col] = value
            labels[l, col] = label
            phis[l, col] = phi
            if label == PENETRATION:
                penetrating += 1
            for i in range(3):  # x_c = point(x_ic) - x_ic: the sums hold -dc/dx_ic, so subtract P dc/dx_c
                sum_gx[l, i] -= projector[i, 0] * gx[0] + projector[i, 1] * gx[1] + projector[i, 2] * gx[2]
            if o >= K_h:  # a turning shape's point velocity: add P (W x dc/dv_c)
                p = o - K_h
                Wx, Wy, Wz = primitive_spins[p, 0], primitive_spins[p, 1], primitive_spins[p, 2]
                if Wx != 0.0 or Wy != 0.0 or Wz != 0.0:
                    t0, t1, t2 = Wy * gv[2] - Wz * gv[1], Wz * gv[0] - Wx * gv[2], Wx * gv[1] - Wy * gv[0]
                    for i in range(3):
                        sum_gx[l, i] += projector[i, 0] * t0 + projector[i, 1] * t1 + projector[i, 2] * t2
    return penetrating


@njit(cache=True, error_model="numpy")
def collidability_and_gradient(centers, rotations, radii, support, ancestor, J_world, J, J_pinv, JJt_inv, dJ,
                               task_velocity, obstacle_positions, obstacle_velocities, obstacle_radii, shapes,
                               params, values, labels, phis, sums, jac_p, jac_w, link_velocity, d_qdot, gradient):
    """``C`` (Eq. 34) pair by pair and ``dC/dtheta`` (nv,) in one call; returns ``(C, penetrating pairs)``.

    The chain of :func:`link_point_kinematics` (link centres' velocities under
    ``qdot_d = J^+ xdot_d``, Eq. 15), :func:`collidability_pairs`, then, when ``params[5]`` is
    :data:`NEAREST_POINT`, :func:`shape_collidability_pairs` into columns K on of ``values``,
    ``d qdot_d / dq`` and :func:`rigid_points_gradient`. ``params = (phi_max, distance_floor,
    still_speed, rim_smoothing, influence_distance, shape reading)``; ``shapes = (link_joints,
    half-space normals, offsets, velocities, primitive kinds, sizes, positions, frames,
    velocities, angular velocities)`` at this instant; ``sums`` (3, L, 3) receives the per-link sums.
    """
    qdot_d = J_pinv @ task_velocity
    link_point_kinematics(J_world, support, centers, qdot_d, jac_p, jac_w, link_velocity)
    penetrating = collidability_pairs(centers, rotations, radii, link_velocity, obstacle_positions,
                                      obstacle_velocities, obstacle_radii, params[0], params[1], params[2],
                                      params[3], params[4] if params.shape[0] > 4 else math.inf,
                                      values, labels, phis, sums[0], sums[1], sums[2])
    (link_joints, normals, offsets, plane_velocities, kinds, sizes, positions, frames, primitive_velocities,
     primitive_spins) = shapes
    if params.shape[0] > 5 and params[5] == NEAREST_POINT and offsets.shape[0] + kinds.shape[0] > 0:
        penetrating += shape_collidability_pairs(
            centers, rotations, radii, link_joints, link_velocity, normals, offsets, plane_velocities, kinds, sizes,
            positions, frames, primitive_velocities, primitive_spins, params[0], params[1], params[2], params[3], params[4],
            obstacle_positions.shape[0], values, labels, phis, sums[0], sums[1], sums[2])
    desired_velocity_jacobian(dJ, J, J_pinv, JJt_inv, task_velocity, qdot_d, d_qdot)
    # x_c and v_c hold the link centre with a minus sign, hence the negated sums.
    rigid_points_gradient(J_world, support, ancestor, centers, qdot_d, jac_p, jac_w, d_qdot, sums[0], sums[2],
                          sums[1], gradient)
    for k in range(gradient.shape[0]):
        gradient[k] = -gradient[k]
    return values.sum(), penetrating
