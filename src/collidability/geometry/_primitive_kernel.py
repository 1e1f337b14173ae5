"""Compiled (numba) signed distances from link ellipsoids to boxes, capsules, cylinders, ellipsoids
and convex meshes, with the witness feature the barrier rows need.

Every pair is solved in the obstacle's frame. A convex obstacle's nearest point to a separated
ellipsoid lies on one feature: a box's face (a plane), edge (a line) or corner (a point); a
capsule's axis segment inside (a line) or at an end (a point), less its radius; a cylinder's
side (its axis line, less its radius), cap (a plane) or rim (a circle); a convex polytope's (a
convex mesh's hull) face, edge or corner; an ellipsoid's smooth surface. Each feature has an exact solve:

- plane ``m . x <= b``: closed form, the ellipsoid's deepest point ``q = c - Sigma m / s``,
  ``s = sqrt(m^T Sigma m)``, ``d = m . c - s - b``;
- line along axis ``k``: the 2-D distance of the line's trace to the ellipsoid's shadow on the
  plane normal to ``k`` (the ellipse of the ``Sigma`` block off ``k``), by the monotone Newton
  iteration of the point-ellipsoid solve;
- point: the point-ellipsoid solve (:func:`collidability.geometry._distance_kernel.point_in_axes`);
- circle: Newton's method on the angle of the circle's point and the point solve's multiplier
  together (:func:`_circle`);
- surface (an ellipsoid): Newton's method on the unit sphere for the normal that maximises the
  two supports' gap (:func:`ellipsoid_support_solve`; the two ellipsoids' KKT solve where it fails).

An active set picks the feature: start from the ellipsoid's centre, take the feature its
nearest box point lies on (a polytope's: by Gilbert's algorithm,
:func:`collidability.geometry._hull_kernel.hull_nearest_point`, and the faces active there),
solve it, and take the feature of the new witness, until a certificate closes. The certificate is duality: for the unit normal ``n`` (ellipsoid to
obstacle) the gap ``min_O n . x - max_E n . x`` is a lower bound of the distance and the
witness pair's separation an upper bound; a pair is exact when they agree to
:data:`CERTIFICATE_TOLERANCE`. After :data:`ACTIVE_SET_ROUNDS` the solve tries every feature.
A pair no feature certifies (penetration, the rare numerical edge) gets the best such lower
bound with its plane (a box's or polytope's face, or the plane normal to the centre's push-out
direction for a capsule) and ``exact = 0``: a conservative distance and a plane row the filter can push
against; :class:`collidability.proximity.ProximityPass` gives those pairs coal's value.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._distance_kernel import distance_hessian_form, ellipsoid_pair_distance, nearest_at_root, point_in_axes
from ._hull_kernel import (
    HULL_WORK_ROWS,
    active_feature,
    edge_vertices,
    hull_counts,
    hull_nearest_point,
    plane_base,
    support_min,
    vertex_base,
)

# primitive kinds (PrimitiveBlock.kinds); sizes: a box's half extents, a capsule's (radius, half length, 0),
# a polytope's packed row (collidability.geometry._hull_kernel), a cylinder's (radius, half length, 0), an
# ellipsoid's semi-axes, a turning half-space's outward unit normal (its frame; the plane through the origin)
BOX, CAPSULE, POLYTOPE, CYLINDER, ELLIPSOID, HALF_SPACE = 0, 1, 2, 3, 4, 5
PLANE, LINE, POINT, CIRCLE, SURFACE = 0, 1, 2, 3, 4  # witness features
# a pair's record (PAIR_SIZE,): its distance, exact flag, feature, link witness and normal (link to
# obstacle), the feature's point, axis (a plane's outward normal, a line's direction, a circle's normal) and
# radius (a capsule's or a cylinder's, off its axis line; a circle's), world frame; a circle's point is its centre,
# a surface's (an ellipsoid's) the obstacle's own witness
DISTANCE, EXACT, FEATURE, WITNESS, NORMAL, FEATURE_POINT, FEATURE_AXIS, FEATURE_RADIUS = 0, 1, 2, 3, 6, 9, 12, 15
PAIR_SIZE = 16
CERTIFICATE_TOLERANCE = 1e-10  # [m, relative to 1 + d]: the duality gap of an exact pair
ACTIVE_SET_ROUNDS = 6
PRIMITIVE_ITERATIONS = 40
ELLIPSOID_SUPPORT_ITERATIONS = 60  # Newton steps of ellipsoid_support_solve (4 at the median, 11 at most: docs/shapes.md)
CIRCLE_STEP = 0.5  # [rad] the largest step of the circle's Newton iteration on its angle
CIRCLE_STARTS = 4  # the angles, evenly spaced, the all-features round starts a circle from
# the scratch ``vec`` (VEC_ROWS, 4) of _primitive_pair: rows 0-8 the solves' 3-vectors; a polytope's nearest
# point (9), a line frame's Sigma (10-12) and axes (13-15), the centre, witness and normal there (16-18), and
# the hull solve's own scratch (HULL_ROWS on)
NEAR, LINE_SIGMA, LINE_AXES, LINE_CENTER, LINE_WITNESS, LINE_NORMAL, HULL_ROWS = 9, 10, 13, 16, 17, 18, 20
TANGENT = NEAR  # a circle's centre or tangent in the ellipsoid's axes (a cylinder has no hull)
VEC_ROWS = HULL_ROWS + HULL_WORK_ROWS


@njit(cache=True, inline="always", error_model="numpy")
def tangent_basis(ex, ey, ez):
    """Two unit vectors normal to the unit ``e`` and to each other: ``u = e x`` (the axis least
    along ``e``), normalised, and ``e x u``."""
    if abs(ex) <= abs(ey) and abs(ex) <= abs(ez):
        ux, uy, uz = 0.0, ez, -ey
    elif abs(ey) <= abs(ez):
        ux, uy, uz = -ez, 0.0, ex
    else:
        ux, uy, uz = ey, -ex, 0.0
    length = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / length, uy / length, uz / length
    return ux, uy, uz, ey * uz - ez * uy, ez * ux - ex * uz, ex * uy - ey * ux


@njit(cache=True, inline="always", error_model="numpy")
def _plane(sigma, c, axis, sign, offset, q, n):
    """The face ``sign x_axis <= offset``'s plane: ``(True, d)``; ``q`` the ellipsoid's deepest
    point, ``n`` the unit normal from ellipsoid to plane (obstacle frame)."""
    s = math.sqrt(sigma[axis, axis])
    for i in range(3):
        q[i] = c[i] - sign * sigma[i, axis] / s
        n[i] = 0.0
    n[axis] = -sign
    return True, sign * c[axis] - s - offset


@njit(cache=True, inline="always", error_model="numpy")
def _line(sigma, c, axis, a_i, a_j, iterations, q, n):
    """The line along ``axis`` through ``(a_i, a_j)`` on the other two axes (in cyclic order):
    ``(separated, d)``; ``q`` the ellipsoid's nearest point, ``n`` the unit normal from
    ellipsoid to line (obstacle frame). False where the line pierces the ellipsoid."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    sii, sij, sjj = sigma[i, i], sigma[i, j], sigma[j, j]
    half = 0.5 * (sii - sjj)  # the shadow ellipse's axes: the 2 x 2 block's eigenvectors, in closed form
    spread = math.sqrt(half * half + sij * sij)
    l1, l2 = 0.5 * (sii + sjj) + spread, 0.5 * (sii + sjj) - spread
    co, si = (half + spread, sij) if half >= 0.0 else (sij, spread - half)  # the major axis (l1's)
    length = math.sqrt(co * co + si * si)
    co, si = (co / length, si / length) if length > 0.0 else (1.0, 0.0)
    z0, z1 = a_i - c[i], a_j - c[j]
    w1, w2 = co * z0 + si * z1, -si * z0 + co * z1
    if not w1 * w1 / l1 + w2 * w2 / l2 > 1.0:
        return False, 0.0
    # a lower bound of the root, as root_lower_bound's for a point outside
    t = max(0.0, math.sqrt(l1 * w1 * w1 + l2 * w2 * w2) - l1)
    t = max(t, max(math.sqrt(l1) * abs(w1) - l1, math.sqrt(l2) * abs(w2) - l2))
    for _ in range(iterations):
        e1, e2 = w1 / (l1 + t), w2 / (l2 + t)
        f = l1 * e1 * e1 + l2 * e2 * e2 - 1.0
        df = -2.0 * (l1 * e1 * e1 / (l1 + t) + l2 * e2 * e2 / (l2 + t))
        if not df < 0.0:
            break
        step = f / df
        t -= step
        if abs(step) <= 1e-16 * (1.0 + abs(t)):
            break
    g1, g2 = w1 - l1 * w1 / (l1 + t), w2 - l2 * w2 / (l2 + t)
    d = math.sqrt(g1 * g1 + g2 * g2)
    g1, g2 = g1 / d, g2 / d
    n[i], n[j], n[axis] = co * g1 - si * g2, si * g1 + co * g2, 0.0
    spread = 0.0
    for r in range(3):
        spread += n[r] * (sigma[r, 0] * n[0] + sigma[r, 1] * n[1] + sigma[r, 2] * n[2])
    spread = math.sqrt(spread)
    for r in range(3):
        q[r] = c[r] + (sigma[r, 0] * n[0] + sigma[r, 1] * n[1] + sigma[r, 2] * n[2]) / spread
    return True, d


@njit(cache=True, inline="always", error_model="numpy")
def _point(Q, radii, a2, c, px, py, pz, iterations, local, y, ny, q, n):
    """The point ``(px, py, pz)``: ``(outside, d)``; ``q`` the ellipsoid's nearest point, ``n`` the
    unit normal from ellipsoid to point (obstacle frame); ``Q`` the ellipsoid's axes there."""
    for i in range(3):
        local[i] = Q[0, i] * (px - c[0]) + Q[1, i] * (py - c[1]) + Q[2, i] * (pz - c[2])
    ok, signed = point_in_axes(radii, a2, local, iterations, y, ny)
    if not (ok and signed > 0.0):
        return False, 0.0
    _from_axes(Q, c, y, ny, q, n)
    return True, signed


@njit(cache=True, inline="always", error_model="numpy")
def _from_axes(Q, c, y, ny, q, n):
    """The nearest point ``y`` and normal ``ny`` in the ellipsoid's axes into the obstacle frame, ``q`` and ``n``."""
    for i in range(3):
        q[i] = c[i] + Q[i, 0] * y[0] + Q[i, 1] * y[1] + Q[i, 2] * y[2]
        n[i] = Q[i, 0] * ny[0] + Q[i, 1] * ny[1] + Q[i, 2] * ny[2]


@njit(cache=True, inline="always", error_model="numpy")
def _quadratic_form(sigma, n):
    """``n^T Sigma n`` (:func:`_form`)."""
    return _form(sigma, n[0], n[1], n[2], n[0], n[1], n[2])


@njit(cache=True, inline="always", error_model="numpy")
def _support(sigma, c, n):
    """``max_E n . x = n . c + sqrt(n^T Sigma n)``."""
    s = 0.0
    for r in range(3):
        s += n[r] * (sigma[r, 0] * n[0] + sigma[r, 1] * n[1] + sigma[r, 2] * n[2])
    return n[0] * c[0] + n[1] * c[1] + n[2] * c[2] + math.sqrt(s)


@njit(cache=True, inline="always", error_model="numpy")
def _box_gap(sigma, c, h, q, n):
    """The duality gap of the box candidate ``(q, n)``: ``|q - clamp(q)| - (min_B n . x - max_E n . x)``."""
    upper = 0.0
    for i in range(3):
        e = q[i] - min(h[i], max(-h[i], q[i]))
        upper += e * e
    lower = -(h[0] * abs(n[0]) + h[1] * abs(n[1]) + h[2] * abs(n[2])) - _support(sigma, c, n)
    return math.sqrt(upper) - lower


@njit(cache=True, inline="always", error_model="numpy")
def _capsule_gap(sigma, c, half_length, q, n):
    """The duality gap of the capsule-axis candidate ``(q, n)`` (the segment, radius aside)."""
    z = min(half_length, max(-half_length, q[2]))
    upper = math.sqrt(q[0] * q[0] + q[1] * q[1] + (q[2] - z) ** 2)
    return upper - (-half_length * abs(n[2]) - _support(sigma, c, n))


@njit(cache=True, inline="always", error_model="numpy")
def _box_feature(sigma, Q, radii, a2, c, h, sx, sy, sz, iterations, local, y, ny, q, n, point, axis_out):
    """Solve the box feature of sign pattern ``(sx, sy, sz)`` (-1, 0, 1 per axis: the clamped
    coordinates): ``(ok, d, feature)``, its point and axis in ``point``, ``axis_out``."""
    signs = (sx, sy, sz)
    count = abs(sx) + abs(sy) + abs(sz)
    for i in range(3):
        point[i] = signs[i] * h[i]
        axis_out[i] = 0.0
    if count == 1:
        a = 0 if sx != 0 else (1 if sy != 0 else 2)
        axis_out[a] = signs[a]
        ok, d = _plane(sigma, c, a, float(signs[a]), h[a], q, n)
        return ok and d > 0.0, d, PLANE
    if count == 2:
        k = 0 if sx == 0 else (1 if sy == 0 else 2)
        axis_out[k] = 1.0
        ok, d = _line(sigma, c, k, point[(k + 1) % 3], point[(k + 2) % 3], iterations, q, n)
        return ok, d, LINE
    ok, d = _point(Q, radii, a2, c, point[0], point[1], point[2], iterations, local, y, ny, q, n)
    return ok, d, POINT


@njit(cache=True, inline="always", error_model="numpy")
def _capsule_feature(sigma, Q, radii, a2, c, half_length, side, iterations, local, y, ny, q, n, point, axis_out):
    """Solve the capsule axis's feature ``side`` (0: the line inside, -1 or 1: that end):
    ``(ok, d, feature)``, radius aside; its point and axis in ``point``, ``axis_out``."""
    for i in range(3):
        point[i], axis_out[i] = 0.0, 0.0
    if side == 0:
        axis_out[2] = 1.0
        ok, d = _line(sigma, c, 2, 0.0, 0.0, iterations, q, n)
        return ok, d, LINE
    point[2] = side * half_length
    ok, d = _point(Q, radii, a2, c, 0.0, 0.0, point[2], iterations, local, y, ny, q, n)
    return ok, d, POINT


@njit(cache=True, inline="always", error_model="numpy")
def _pattern(value, bound):
    return 1 if value > bound else (-1 if value < -bound else 0)


@njit(cache=True, inline="always", error_model="numpy")
def _box_start(sigma, c, h, q, n):
    """Where the box's active set starts, ``q``: the ellipsoid's support point along ``m``, from its
    centre ``c`` to the box's point nearest it (the deepest point of :func:`_general_plane` for the
    normal ``-m``; ``n`` its scratch); ``c`` itself where that point is the centre (inside the box)
    or the support point lies in the box. Its feature is the witness's in 111 of the 120
    moving-link pairs of ``benchmarks/bench_shapes.py``'s 20 boxes, the centre's in 97 (one scratch
    count, not kept)."""
    m0, m1, m2 = (min(h[0], max(-h[0], c[0])) - c[0], min(h[1], max(-h[1], c[1])) - c[1],
                  min(h[2], max(-h[2], c[2])) - c[2])
    if m0 != 0.0 or m1 != 0.0 or m2 != 0.0:
        _general_plane(sigma, c, -m0, -m1, -m2, 0.0, q, n)
        if not (abs(q[0]) <= h[0] and abs(q[1]) <= h[1] and abs(q[2]) <= h[2]):
            return
    for i in range(3):
        q[i] = c[i]


@njit(cache=True, inline="always", error_model="numpy")
def _box(sigma, Q, radii, a2, c, h, iterations, vec, out):
    """A box of half extents ``h``: the pair record in the obstacle frame (see :func:`_primitive_pair`)."""
    local, y, ny, q, n, point, axis = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6]
    _box_start(sigma, c, h, q, n)
    for _ in range(ACTIVE_SET_ROUNDS):
        sx, sy, sz = _pattern(q[0], h[0]), _pattern(q[1], h[1]), _pattern(q[2], h[2])
        if sx == 0 and sy == 0 and sz == 0:
            break
        ok, d, feature = _box_feature(sigma, Q, radii, a2, c, h, sx, sy, sz, iterations, local, y, ny, q, n, point,
                                      axis)
        if not ok:
            break
        if _box_gap(sigma, c, h, q, n) <= CERTIFICATE_TOLERANCE * (1.0 + d):
            _record(out, d, 1.0, feature, q, n, point, axis, 0.0)
            return
    best = math.inf
    for code in range(27):  # every feature; the one that certifies
        sx, sy, sz = code % 3 - 1, (code // 3) % 3 - 1, code // 9 - 1
        if sx == 0 and sy == 0 and sz == 0:
            continue
        ok, d, feature = _box_feature(sigma, Q, radii, a2, c, h, sx, sy, sz, iterations, local, y, ny, q, n, point,
                                      axis)
        if ok:
            gap = _box_gap(sigma, c, h, q, n)
            if gap < best and gap <= 1e2 * CERTIFICATE_TOLERANCE * (1.0 + d):
                best = gap
                _record(out, d, 1.0, feature, q, n, point, axis, 0.0)
    if best < math.inf:
        return
    best = -math.inf
    for a in range(3):  # not certified: the best face-plane bound
        for sign in (-1.0, 1.0):
            _, d = _plane(sigma, c, a, sign, h[a], q, n)
            if d > best:
                best = d
                for i in range(3):
                    point[i] = 0.0
                    axis[i] = 0.0
                point[a], axis[a] = sign * h[a], sign
                _record(out, d, 0.0, PLANE, q, n, point, axis, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _axes_support(b, n0, n1, n2):
    """``sqrt(n^T diag(b^2) n)``: the support of the ellipsoid of semi-axes ``b`` on its own axes."""
    return math.sqrt(b[0] * b[0] * n0 * n0 + b[1] * b[1] * n1 * n1 + b[2] * b[2] * n2 * n2)


@njit(cache=True, inline="always", error_model="numpy")
def _support_gap(sigma, c, sigma_b, n0, n1, n2):
    """The support gap along the unit ``n`` from the link ellipsoid (centre ``c``, ``sigma``) to
    the obstacle's (``sigma_b``, centred on the frame's origin): ``(g, s_A, s_B)``,
    ``g = min_B n . x - max_E n . x = -n . c - s_A - s_B``, ``s_X = sqrt(n^T Sigma_X n)``."""
    sa = math.sqrt(_form(sigma, n0, n1, n2, n0, n1, n2))
    sb = math.sqrt(_form(sigma_b, n0, n1, n2, n0, n1, n2))
    return -(n0 * c[0] + n1 * c[1] + n2 * c[2]) - sa - sb, sa, sb


@njit(cache=True, inline="always", error_model="numpy")
def _form(sigma, x0, x1, x2, y0, y1, y2):
    """``x^T Sigma y``."""
    return (x0 * (sigma[0, 0] * y0 + sigma[0, 1] * y1 + sigma[0, 2] * y2)
            + x1 * (sigma[1, 0] * y0 + sigma[1, 1] * y1 + sigma[1, 2] * y2)
            + x2 * (sigma[2, 0] * y0 + sigma[2, 1] * y1 + sigma[2, 2] * y2))


@njit(cache=True, inline="always", error_model="numpy")
def hessian_form(sigma, s, sn0, sn1, sn2, x0, x1, x2, y0, y1, y2):
    """``x^T (Sigma - Sigma n n^T Sigma / s^2) y / s``: the support ``s(n)``'s Hessian, with
    ``sn = Sigma n``."""
    sx0 = sigma[0, 0] * x0 + sigma[0, 1] * x1 + sigma[0, 2] * x2
    sx1 = sigma[1, 0] * x0 + sigma[1, 1] * x1 + sigma[1, 2] * x2
    sx2 = sigma[2, 0] * x0 + sigma[2, 1] * x1 + sigma[2, 2] * x2
    return (sx0 * y0 + sx1 * y1 + sx2 * y2 - (sn0 * x0 + sn1 * x1 + sn2 * x2) * (sn0 * y0 + sn1 * y1 + sn2 * y2)
            / (s * s)) / s


@njit(cache=True, inline="always", error_model="numpy")
def support_curvature(sigma_a, sa, sna0, sna1, sna2, sigma_b, sb, snb0, snb1, snb2, t0, t1, t2, r0, r1, r2, shift):
    """``(k11, k12, k22)``: ``K = P (Hs_A + Hs_B) P + shift P`` on the tangent basis ``(t, r)`` of
    the plane normal to ``n`` (:func:`hessian_form`, each ellipsoid's support Hessian at ``n``;
    ``sn = Sigma n``, ``s = sqrt(n^T Sigma n)``): the support gap's curvature across ``n``, which
    the ellipsoid solve steps with and the surface rows' sliding term reads."""
    k11 = (hessian_form(sigma_a, sa, sna0, sna1, sna2, t0, t1, t2, t0, t1, t2)
           + hessian_form(sigma_b, sb, snb0, snb1, snb2, t0, t1, t2, t0, t1, t2) + shift)
    k12 = (hessian_form(sigma_a, sa, sna0, sna1, sna2, t0, t1, t2, r0, r1, r2)
           + hessian_form(sigma_b, sb, snb0, snb1, snb2, t0, t1, t2, r0, r1, r2))
    k22 = (hessian_form(sigma_a, sa, sna0, sna1, sna2, r0, r1, r2, r0, r1, r2)
           + hessian_form(sigma_b, sb, snb0, snb1, snb2, r0, r1, r2, r0, r1, r2) + shift)
    return k11, k12, k22


@njit(cache=True, error_model="numpy")
def ellipsoid_support_solve(sigma, c, sigma_b, n):
    """The link ellipsoid (centre ``c``, ``sigma``) and the obstacle ellipsoid (``sigma_b``,
    centred on the frame's origin), separated: the unit normal ``n`` (3,) that maximises the
    support gap ``g(n)`` (:func:`_support_gap`), which is then their distance (strong duality);
    returns ``(g, steps)``, ``g`` -1 where the solve ends with ``g <= 0`` (not separated, or not
    found), ``steps`` the Newton steps taken.

    ``g`` is concave and positively homogeneous, so its positive superlevel sets on the unit
    sphere are geodesically convex: no local maximum but the distance. Newton's method on the
    sphere: the step solves ``K delta = P grad g`` on the tangent plane, ``K = P (Hs_A + Hs_B)
    P + max(g, 0) P`` (``-K`` is ``g``'s Hessian on the sphere where ``g > 0``; positive definite,
    so an ascent direction), halved until ``g`` does not fall. It starts along the centres' line
    and takes one step more once the tangent gradient is below 1e-8 (Newton's quadratic convergence
    takes it to round-off there), then stops; the caller's certificate checks the pair. Until
    session 22 it stopped one step after 1e-13: one step more for the same distances to 4.4e-16 m
    (``benchmarks/bench_shapes.py`` counts the steps; ``benchmarks/README.md``)."""
    length = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    if length == 0.0:
        return -1.0, 0
    n0, n1, n2 = -c[0] / length, -c[1] / length, -c[2] / length
    g, sa, sb = _support_gap(sigma, c, sigma_b, n0, n1, n2)
    done = False
    steps = 0
    for _ in range(ELLIPSOID_SUPPORT_ITERATIONS):
        sn0 = sigma[0, 0] * n0 + sigma[0, 1] * n1 + sigma[0, 2] * n2
        sn1 = sigma[1, 0] * n0 + sigma[1, 1] * n1 + sigma[1, 2] * n2
        sn2 = sigma[2, 0] * n0 + sigma[2, 1] * n1 + sigma[2, 2] * n2
        bn0 = sigma_b[0, 0] * n0 + sigma_b[0, 1] * n1 + sigma_b[0, 2] * n2
        bn1 = sigma_b[1, 0] * n0 + sigma_b[1, 1] * n1 + sigma_b[1, 2] * n2
        bn2 = sigma_b[2, 0] * n0 + sigma_b[2, 1] * n1 + sigma_b[2, 2] * n2
        grad0 = -c[0] - sn0 / sa - bn0 / sb  # the obstacle's support point less the link's
        grad1 = -c[1] - sn1 / sa - bn1 / sb
        grad2 = -c[2] - sn2 / sa - bn2 / sb
        t0, t1, t2, r0, r1, r2 = tangent_basis(n0, n1, n2)
        G1 = t0 * grad0 + t1 * grad1 + t2 * grad2
        G2 = r0 * grad0 + r1 * grad1 + r2 * grad2
        if done:
            break
        if math.sqrt(G1 * G1 + G2 * G2) <= 1e-8 * (1.0 + length):
            done = True  # one step more (quadratic: to round-off), then stop
        k11, k12, k22 = support_curvature(sigma, sa, sn0, sn1, sn2, sigma_b, sb, bn0, bn1, bn2, t0, t1, t2, r0, r1, r2,
                                          max(g, 0.0))
        det = k11 * k22 - k12 * k12
        if not det > 0.0:
            return -1.0, steps
        d1, d2 = (k22 * G1 - k12 * G2) / det, (k11 * G2 - k12 * G1) / det
        step0, step1, step2 = d1 * t0 + d2 * r0, d1 * t1 + d2 * r1, d1 * t2 + d2 * r2
        alpha = 1.0
        for _ in range(40):
            m0, m1, m2 = n0 + alpha * step0, n1 + alpha * step1, n2 + alpha * step2
            norm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
            m0, m1, m2 = m0 / norm, m1 / norm, m2 / norm
            g_try, sa_try, sb_try = _support_gap(sigma, c, sigma_b, m0, m1, m2)
            if g_try >= g - 1e-15 * (1.0 + abs(g)):
                break
            alpha *= 0.5
        else:
            break  # no rise along the step: at the optimum to rounding
        n0, n1, n2, g, sa, sb = m0, m1, m2, g_try, sa_try, sb_try
        steps += 1
    n[0], n[1], n[2] = n0, n1, n2
    return (g if g > 0.0 else -1.0), steps


@njit(cache=True, inline="always", error_model="numpy")
def _half_space(sigma, c, m, vec, out):
    """The half-space ``m . x <= 0`` (``m`` its outward unit normal, obstacle frame): the pair
    record in closed form, exact separated or not (see :func:`_primitive_pair`): the link's deepest
    point ``q = c - Sigma m / s``, ``s = sqrt(m^T Sigma m)``, ``d = m . c - s``, feature
    :data:`PLANE` with the foot of ``q`` as its point."""
    q, n, point, axis = vec[3], vec[4], vec[5], vec[6]
    s = math.sqrt(_quadratic_form(sigma, m))
    d = m[0] * c[0] + m[1] * c[1] + m[2] * c[2] - s
    for i in range(3):
        q[i] = c[i] - (sigma[i, 0] * m[0] + sigma[i, 1] * m[1] + sigma[i, 2] * m[2]) / s
        n[i], axis[i] = -m[i], m[i]
    height = m[0] * q[0] + m[1] * q[1] + m[2] * q[2]
    for i in range(3):
        point[i] = q[i] - height * m[i]
    _record(out, d, 1.0, PLANE, q, n, point, axis, 0.0)


@njit(cache=True, error_model="numpy")
def _ellipsoid(sigma, Q, radii, c, b, vec, out):
    """An ellipsoid of semi-axes ``b`` on the frame's axes: the pair record in the obstacle frame
    (see :func:`_primitive_pair`). The normal comes from :func:`ellipsoid_support_solve`, the
    witnesses from it (each ellipsoid's support point); where it fails, from the two ellipsoids'
    KKT solve (:func:`collidability.geometry._distance_kernel.ellipsoid_pair_distance`). The pair
    is exact when the support gap along the normal closes on the witnesses' distance. Feature
    :data:`SURFACE`, its point the obstacle's witness."""
    q, n, point, axis = vec[3], vec[4], vec[5], vec[6]
    sigma_b = vec[LINE_AXES: LINE_AXES + 3, :3]  # diag(b^2): the obstacle on its own axes
    for i in range(3):
        for j in range(3):
            sigma_b[i, j] = b[i] * b[i] if i == j else 0.0
    g, _ = ellipsoid_support_solve(sigma, c, sigma_b, n)
    if g > 0.0:
        sa, sb = math.sqrt(_quadratic_form(sigma, n)), _axes_support(b, n[0], n[1], n[2])
        for i in range(3):
            q[i] = c[i] + (sigma[i, 0] * n[0] + sigma[i, 1] * n[1] + sigma[i, 2] * n[2]) / sa
            point[i] = -b[i] * b[i] * n[i] / sb
        d = math.sqrt((point[0] - q[0]) ** 2 + (point[1] - q[1]) ** 2 + (point[2] - q[2]) ** 2)
        if d - g <= CERTIFICATE_TOLERANCE * (1.0 + d):
            for i in range(3):
                axis[i] = -n[i]  # the obstacle's outward normal at its witness
            _record(out, g, 1.0, SURFACE, q, n, point, axis, 0.0)
            return
    z = vec[HULL_ROWS: HULL_ROWS + 2].reshape(8)
    origin, identity = vec[0, :3], vec[LINE_SIGMA: LINE_SIGMA + 3, :3]
    for i in range(3):
        origin[i] = 0.0
        for j in range(3):
            identity[i, j] = 1.0 if i == j else 0.0
    d = ellipsoid_pair_distance(c[:3], Q, radii, origin, identity, b, z, False)
    if d > 0.0:
        for i in range(3):
            q[i], point[i], n[i] = z[i], z[3 + i], (z[3 + i] - z[i]) / d
        lower = -_axes_support(b, n[0], n[1], n[2]) - _support(sigma, c, n)
        if d - lower <= CERTIFICATE_TOLERANCE * (1.0 + d):
            for i in range(3):
                axis[i] = -n[i]
            _record(out, d, 1.0, SURFACE, q, n, point, axis, 0.0)
            return
    # not solved, or not certified (penetration): the plane normal to the centres' line
    length = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    if length > 0.0:
        m0, m1, m2 = c[0] / length, c[1] / length, c[2] / length
    else:
        m0, m1, m2 = 1.0, 0.0, 0.0
    offset = _axes_support(b, m0, m1, m2)  # max over the obstacle of m . x
    n[0], n[1], n[2] = -m0, -m1, -m2
    s = math.sqrt(_quadratic_form(sigma, n))
    for i in range(3):
        q[i] = c[i] + (sigma[i, 0] * n[0] + sigma[i, 1] * n[1] + sigma[i, 2] * n[2]) / s
    point[0], point[1], point[2] = b[0] * b[0] * m0 / offset, b[1] * b[1] * m1 / offset, b[2] * b[2] * m2 / offset
    axis[0], axis[1], axis[2] = m0, m1, m2
    _record(out, m0 * c[0] + m1 * c[1] + m2 * c[2] - s - offset, 0.0, PLANE, q, n, point, axis, 0.0)


@njit(cache=True, error_model="numpy")
def _capsule(sigma, Q, radii, a2, c, radius, half_length, iterations, vec, out):
    """A capsule along z: the pair record in the obstacle frame (see :func:`_primitive_pair`)."""
    local, y, ny, q, n, point, axis = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6]
    for i in range(3):
        q[i] = c[i]
        point[i] = 0.0
        axis[i] = 0.0
    for _ in range(3):
        side = _pattern(q[2], half_length)
        ok, d, feature = _capsule_feature(sigma, Q, radii, a2, c, half_length, side, iterations, local, y, ny, q, n,
                                          point, axis)
        if not ok:
            break
        if _capsule_gap(sigma, c, half_length, q, n) <= CERTIFICATE_TOLERANCE * (1.0 + d):
            _record(out, d - radius, 1.0, feature, q, n, point, axis, radius)
            return
    for side in (-1, 0, 1):  # every feature; the one that certifies
        ok, d, feature = _capsule_feature(sigma, Q, radii, a2, c, half_length, side, iterations, local, y, ny, q, n,
                                          point, axis)
        if ok and _capsule_gap(sigma, c, half_length, q, n) <= 1e2 * CERTIFICATE_TOLERANCE * (1.0 + d):
            _record(out, d - radius, 1.0, feature, q, n, point, axis, radius)
            return
    # not certified: the plane normal to the push-out direction from the centre's axis point
    z = min(half_length, max(-half_length, c[2]))
    length = math.sqrt(c[0] * c[0] + c[1] * c[1] + (c[2] - z) ** 2)
    if length > 0.0:
        m0, m1, m2 = c[0] / length, c[1] / length, (c[2] - z) / length
    else:
        m0, m1, m2 = 1.0, 0.0, 0.0
    offset = half_length * abs(m2) + radius  # max over the capsule of m . x
    for i in range(3):
        n[i] = 0.0
    n[0], n[1], n[2] = -m0, -m1, -m2
    s = math.sqrt(_quadratic_form(sigma, n))
    for i in range(3):
        q[i] = c[i] + (sigma[i, 0] * n[0] + sigma[i, 1] * n[1] + sigma[i, 2] * n[2]) / s
    point[0], point[1], point[2] = offset * m0, offset * m1, offset * m2
    axis[0], axis[1], axis[2] = m0, m1, m2
    _record(out, m0 * c[0] + m1 * c[1] + m2 * c[2] - s - offset, 0.0, PLANE, q, n, point, axis, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _general_plane(sigma, c, mx, my, mz, offset, q, n):
    """The plane ``m . x <= offset`` (``m`` a unit normal): its distance; ``q`` the ellipsoid's
    deepest point, ``n = -m`` (the :func:`_plane` solve for any normal)."""
    s0 = sigma[0, 0] * mx + sigma[0, 1] * my + sigma[0, 2] * mz
    s1 = sigma[1, 0] * mx + sigma[1, 1] * my + sigma[1, 2] * mz
    s2 = sigma[2, 0] * mx + sigma[2, 1] * my + sigma[2, 2] * mz
    s = math.sqrt(mx * s0 + my * s1 + mz * s2)
    q[0], q[1], q[2] = c[0] - s0 / s, c[1] - s1 / s, c[2] - s2 / s
    n[0], n[1], n[2] = -mx, -my, -mz
    return mx * c[0] + my * c[1] + mz * c[2] - s - offset


@njit(cache=True, error_model="numpy")
def _general_line(sigma, c, point, axis, iterations, vec, q, n):
    """The line through ``point`` along the unit ``axis``: ``(separated, d)``, ``q`` and ``n`` as
    :func:`_line`'s, solved in a frame whose z is the axis."""
    B, S, cl, ql, nl = vec[LINE_AXES:LINE_AXES + 3], vec[LINE_SIGMA:LINE_SIGMA + 3], vec[LINE_CENTER], \
        vec[LINE_WITNESS], vec[LINE_NORMAL]
    ex, ey, ez = axis[0], axis[1], axis[2]
    ux, uy, uz, vx, vy, vz = tangent_basis(ex, ey, ez)
    B[0, 0], B[1, 0], B[2, 0] = ux, uy, uz
    B[0, 1], B[1, 1], B[2, 1] = vx, vy, vz
    B[0, 2], B[1, 2], B[2, 2] = ex, ey, ez
    for i in range(3):
        cl[i] = B[0, i] * (c[0] - point[0]) + B[1, i] * (c[1] - point[1]) + B[2, i] * (c[2] - point[2])
        for j in range(3):
            acc = 0.0
            for r in range(3):
                acc += B[r, i] * (sigma[r, 0] * B[0, j] + sigma[r, 1] * B[1, j] + sigma[r, 2] * B[2, j])
            S[i, j] = acc
    ok, d = _line(S, cl, 2, 0.0, 0.0, iterations, ql, nl)
    if ok:
        for i in range(3):
            q[i] = point[i] + B[i, 0] * ql[0] + B[i, 1] * ql[1] + B[i, 2] * ql[2]
            n[i] = B[i, 0] * nl[0] + B[i, 1] * nl[1] + B[i, 2] * nl[2]
    return ok, d


@njit(cache=True, error_model="numpy")
def _hull_feature(sigma, Q, radii, a2, c, row, feature, index, iterations, vec, q, n, point, axis):
    """Solve a polytope feature: a face (``index`` its plane), an edge (through ``point`` along
    ``axis``, set by the caller) or a corner (``index`` its vertex): ``(ok, d)``, with the
    feature's point and axis in ``point``, ``axis``."""
    local, y, ny = vec[0], vec[1], vec[2]
    if feature == PLANE:
        b = plane_base(row, index)
        for i in range(3):
            axis[i] = row[b + i]
            point[i] = row[b + 3] * row[b + i]
        d = _general_plane(sigma, c, row[b], row[b + 1], row[b + 2], row[b + 3], q, n)
        return d > 0.0, d
    if feature == LINE:
        return _general_line(sigma, c, point, axis, iterations, vec, q, n)
    b = vertex_base(index)
    for i in range(3):
        point[i] = row[b + i]
        axis[i] = 0.0
    return _point(Q, radii, a2, c, point[0], point[1], point[2], iterations, local, y, ny, q, n)


@njit(cache=True, error_model="numpy")
def _hull_gap(sigma, c, row, q, n, vec):
    """The duality gap of the polytope candidate ``(q, n)``: ``|q - P(q)| - (min_P n . x - max_E n . x)``."""
    upper = hull_nearest_point(row, q, vec[HULL_ROWS:], vec[NEAR])
    return upper - (support_min(row, n[0], n[1], n[2]) - _support(sigma, c, n))


@njit(cache=True, inline="always", error_model="numpy")
def _inside_ellipsoid(Q, radii, c, x):
    """Whether ``x`` lies strictly inside the ellipsoid of centre ``c`` and axes ``Q`` (columns)."""
    level = 0.0
    for j in range(3):
        local = Q[0, j] * (x[0] - c[0]) + Q[1, j] * (x[1] - c[1]) + Q[2, j] * (x[2] - c[2])
        level += (local / radii[j]) ** 2
    return level < 1.0


@njit(cache=True, error_model="numpy")
def _polytope(sigma, Q, radii, a2, c, row, iterations, vec, out):
    """A convex polytope (a packed row, :mod:`collidability.geometry._hull_kernel`): the pair
    record in the obstacle frame (see :func:`_primitive_pair`). A pair known to penetrate (the
    centre inside the polytope, or the polytope's point nearest the centre inside the ellipsoid)
    goes straight to the face-plane bound: trying every feature there would find none. A corner's
    certificate needs no nearest point of the polytope: the corner is in it, so ``d`` bounds the
    distance above; a face's or an edge's takes ``|q - P(q)|``, which the next round starts from."""
    q, n, point, axis, near = vec[3], vec[4], vec[5], vec[6], vec[NEAR]
    work = vec[HULL_ROWS:]
    for i in range(3):
        q[i] = c[i]
    penetrating = False
    separation = hull_nearest_point(row, q, work, near)  # near = P(q), each round's start
    for round_ in range(ACTIVE_SET_ROUNDS):
        if not separation > 0.0:
            penetrating = round_ == 0  # the centre inside the polytope
            break
        if round_ == 0 and _inside_ellipsoid(Q, radii, c, near):
            penetrating = True  # the polytope's point nearest the centre is inside the ellipsoid
            break
        feature, index = active_feature(row, near, axis)
        for i in range(3):
            point[i] = near[i]
        ok, d = _hull_feature(sigma, Q, radii, a2, c, row, feature, index, iterations, vec, q, n, point, axis)
        if not ok:
            break
        lower = support_min(row, n[0], n[1], n[2]) - _support(sigma, c, n)
        if feature == POINT and d - lower <= CERTIFICATE_TOLERANCE * (1.0 + d):
            _record(out, d, 1.0, feature, q, n, point, axis, 0.0)  # the corner is in P: d bounds above
            return
        separation = hull_nearest_point(row, q, work, near)  # the gap's upper bound |q - P(q)|
        if separation - lower <= CERTIFICATE_TOLERANCE * (1.0 + d):
            _record(out, d, 1.0, feature, q, n, point, axis, 0.0)
            return
    n_vertices, n_planes, n_edges = hull_counts(row)
    best = math.inf
    for code in range(0 if penetrating else n_planes + n_edges + n_vertices):  # every feature; the one that certifies
        if code < n_planes:
            feature, index = PLANE, code
        elif code < n_planes + n_edges:
            feature, index = LINE, -1
            i0, i1 = edge_vertices(row, code - n_planes)
            b0, b1 = vertex_base(i0), vertex_base(i1)
            length = math.sqrt((row[b1] - row[b0]) ** 2 + (row[b1 + 1] - row[b0 + 1]) ** 2
                               + (row[b1 + 2] - row[b0 + 2]) ** 2)
            for i in range(3):
                point[i] = row[b0 + i]
                axis[i] = (row[b1 + i] - row[b0 + i]) / length
        else:
            feature, index = POINT, code - n_planes - n_edges
        ok, d = _hull_feature(sigma, Q, radii, a2, c, row, feature, index, iterations, vec, q, n, point, axis)
        if not ok:
            continue
        tolerance = 1e2 * CERTIFICATE_TOLERANCE * (1.0 + d)
        if d - (support_min(row, n[0], n[1], n[2]) - _support(sigma, c, n)) > tolerance:
            continue  # the cheap half of the certificate first
        gap = _hull_gap(sigma, c, row, q, n, vec)
        if gap < best and gap <= tolerance:
            best = gap
            _record(out, d, 1.0, feature, q, n, point, axis, 0.0)
    if best < math.inf:
        return
    best = -math.inf
    for f in range(n_planes):  # not certified: the best face-plane bound
        b = plane_base(row, f)
        d = _general_plane(sigma, c, row[b], row[b + 1], row[b + 2], row[b + 3], q, n)
        if d > best:
            best = d
            for i in range(3):
                axis[i] = row[b + i]
                point[i] = row[b + 3] * row[b + i]
            _record(out, d, 0.0, PLANE, q, n, point, axis, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _point_from_multiplier(Q, a2, centre, radius, co, si, t, c, local, y, ny, q, n):
    """The circle's point at ``(co, si)`` against the ellipsoid, from the converged multiplier ``t > 0``
    of :func:`_circle`, with no point solve: ``y_i = a_i^2 p_i / (a_i^2 + t)`` is its nearest
    point (F = 0 puts it on the surface; ``t > 0`` makes it the outside root); ``(outside, d)``,
    ``q``, ``n`` as :func:`_point` gives them. The caller's certificate checks the pair."""
    for i in range(3):
        local[i] = centre[i] + radius * (co * Q[0, i] + si * Q[1, i])
    d = nearest_at_root(a2, local, t, True, y, ny)
    if not d > 0.0:
        return False, 0.0
    _from_axes(Q, c, y, ny, q, n)
    return True, d


@njit(cache=True, error_model="numpy")
def _circle(Q, radii, a2, c, radius, height, phi, iterations, vec):
    """The circle of ``radius`` about the frame's z axis at ``z = height``, from the angle ``phi``:
    ``(outside, d, phi)``, ``q`` (``vec[3]``) the ellipsoid's nearest point and ``n``
    (``vec[4]``) the unit normal from ellipsoid to circle (obstacle frame).

    In the ellipsoid's axes, the circle's point ``p(phi)`` and the point solve's multiplier ``t``
    (the nearest point ``y_i = a_i^2 p_i / (a_i^2 + t)``) solve together, by Newton's method on

        F = sum a_i^2 p_i^2 / (a_i^2 + t)^2 - 1 = 0       (y on the ellipsoid),
        G = sum p_i p'_i / (a_i^2 + t) = 0                 ((p - y) . p' = 0: stationary in phi),

    from the point solve at ``phi``; the converged multiplier gives the record (the nearest point
    in closed form, :func:`_point_from_multiplier`), a point solve where the iteration ran out. Where that iteration
    leaves its bounds (a step over :data:`CIRCLE_STEP`, ``t <= 0``) or ends farther than it
    started (a stationary point that is no minimum), :func:`_circle_by_angle` takes over from
    ``phi``. A local minimum: the caller's certificate decides."""
    local, y, ny, q, n = vec[0], vec[1], vec[2], vec[3], vec[4]
    start = phi
    co, si = math.cos(phi), math.sin(phi)
    ok, d = _point(Q, radii, a2, c, radius * co, radius * si, height, iterations, local, y, ny, q, n)
    if not ok:
        return False, 0.0, phi
    d_start = d
    gs = 0.0
    ss = 0.0
    for i in range(3):
        gs += (local[i] - y[i]) * y[i] / a2[i]
        ss += (y[i] / a2[i]) ** 2
    t = gs / ss
    centre = vec[TANGENT]  # the circle's centre in the axes
    for i in range(3):
        centre[i] = Q[0, i] * (0.0 - c[0]) + Q[1, i] * (0.0 - c[1]) + Q[2, i] * (height - c[2])
    for _ in range(iterations):
        F, G, F_phi, F_t, G_phi, G_t = -1.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(3):  # p, p' and p'' in the axes: the circle's centre plus r (cos, sin) on its x and y
            spoke = radius * (co * Q[0, i] + si * Q[1, i])
            p = centre[i] + spoke
            dp = radius * (-si * Q[0, i] + co * Q[1, i])
            k = 1.0 / (a2[i] + t)
            F += a2[i] * p * p * k * k
            G += p * dp * k
            F_phi += 2.0 * a2[i] * p * dp * k * k
            F_t -= 2.0 * a2[i] * p * p * k * k * k
            G_phi += (dp * dp - p * spoke) * k
            G_t -= p * dp * k * k
        det = F_phi * G_t - F_t * G_phi
        if not abs(det) > 0.0:
            return _circle_by_angle(Q, radii, a2, c, radius, height, start, iterations, vec)
        step_phi = (-F * G_t + F_t * G) / det
        step_t = (-F_phi * G + G_phi * F) / det
        if not (abs(step_phi) <= CIRCLE_STEP and t + step_t > 0.0):
            return _circle_by_angle(Q, radii, a2, c, radius, height, start, iterations, vec)
        phi += step_phi
        t += step_t
        co, si = math.cos(phi), math.sin(phi)
        if abs(step_phi) <= 1e-15 and abs(step_t) <= 1e-15 * (1.0 + t):
            ok, d = _point_from_multiplier(Q, a2, centre, radius, co, si, t, c, local, y, ny, q, n)
            break
    else:
        ok, d = _point(Q, radii, a2, c, radius * co, radius * si, height, iterations, local, y, ny, q, n)
    if not (ok and d <= d_start):  # uphill: a stationary point that is no minimum
        return _circle_by_angle(Q, radii, a2, c, radius, height, start, iterations, vec)
    return ok, d, phi


@njit(cache=True, error_model="numpy")
def _circle_by_angle(Q, radii, a2, c, radius, height, phi, iterations, vec):
    """:func:`_circle`, by Newton's method on the angle alone, each point by the point solve:
    ``g(phi) = d_E(x(phi))``, ``x(phi) = (r cos phi, r sin phi, height)``, ``g' = n . t`` with the
    tangent ``t = (-r sin phi, r cos phi, 0)``, ``g'' = t^T H t - n . (x - centre)`` with ``H`` the
    point distance's Hessian; steps at most :data:`CIRCLE_STEP`, and down the slope where ``g''``
    is not positive."""
    local, y, ny, q, n, tangent = vec[0], vec[1], vec[2], vec[3], vec[4], vec[TANGENT]
    for _ in range(iterations):
        co, si = math.cos(phi), math.sin(phi)
        ok, d = _point(Q, radii, a2, c, radius * co, radius * si, height, iterations, local, y, ny, q, n)
        if not ok:
            return False, 0.0, phi
        tx, ty = -radius * si, radius * co
        slope = n[0] * tx + n[1] * ty
        for i in range(3):
            tangent[i] = Q[0, i] * tx + Q[1, i] * ty
        curvature = distance_hessian_form(radii, local, y, tangent, tangent) - radius * (n[0] * co + n[1] * si)
        if curvature > 0.0:
            step = slope / curvature
        else:
            step = CIRCLE_STEP if slope > 0.0 else -CIRCLE_STEP
        step = min(CIRCLE_STEP, max(-CIRCLE_STEP, step))
        phi -= step
        if abs(step) <= 1e-15:
            break
    co, si = math.cos(phi), math.sin(phi)
    ok, d = _point(Q, radii, a2, c, radius * co, radius * si, height, iterations, local, y, ny, q, n)
    return ok, d, phi


@njit(cache=True, inline="always", error_model="numpy")
def _cylinder_gap(sigma, c, radius, half_length, q, n, d):
    """The duality gap of the cylinder candidate ``(q, n, d)``: ``d + |P - proj(P)| - (min_C n . x
    - max_E n . x)`` with ``P = q + d n`` the feature's point. ``d`` and that distance of ``P``
    from the cylinder bound the true distance above, so the gap bounds ``d``'s error: a feature
    that is only stationary (a circle's farthest point) does not certify."""
    px, py, pz = q[0] + d * n[0], q[1] + d * n[1], q[2] + d * n[2]
    e_r = max(0.0, math.sqrt(px * px + py * py) - radius)
    e_z = max(0.0, abs(pz) - half_length)
    lower = -half_length * abs(n[2]) - radius * math.sqrt(n[0] * n[0] + n[1] * n[1]) - _support(sigma, c, n)
    return d + math.sqrt(e_r * e_r + e_z * e_z) - lower


@njit(cache=True, error_model="numpy")
def _cylinder_feature(sigma, Q, radii, a2, c, radius, half_length, side, rim, phi, iterations, vec):
    """Solve the cylinder's feature: its side (``side = 0``: the axis line, less the radius), the
    cap ``side`` (-1 or 1) or, with ``rim``, that cap's circle from the angle ``phi``:
    ``(ok, d, feature, record radius)``; its point and axis in ``vec[5]``, ``vec[6]``."""
    q, n, point, axis = vec[3], vec[4], vec[5], vec[6]
    for i in range(3):
        point[i], axis[i] = 0.0, 0.0
    if side == 0:
        axis[2] = 1.0
        ok, d = _line(sigma, c, 2, 0.0, 0.0, iterations, q, n)
        return ok and d > radius, d - radius, LINE, radius
    point[2] = side * half_length
    if not rim:
        axis[2] = float(side)
        ok, d = _plane(sigma, c, 2, float(side), half_length, q, n)
        return ok and d > 0.0, d, PLANE, 0.0
    axis[2] = 1.0
    ok, d, _ = _circle(Q, radii, a2, c, radius, side * half_length, phi, iterations, vec)
    return ok, d, CIRCLE, radius


@njit(cache=True, error_model="numpy")
def _cylinder(sigma, Q, radii, a2, c, radius, half_length, iterations, vec, out):
    """A cylinder of ``radius`` along z from ``-half_length`` to ``half_length``: the pair record
    in the obstacle frame (see :func:`_primitive_pair`). Its features: the side (the axis line
    with the radius, as a capsule's), the caps (planes) and their rims (circles)."""
    q, n, point, axis = vec[3], vec[4], vec[5], vec[6]
    for i in range(3):
        q[i] = c[i]
    for _ in range(ACTIVE_SET_ROUNDS):
        side = _pattern(q[2], half_length)
        rim = q[0] * q[0] + q[1] * q[1] > radius * radius
        if side == 0 and not rim:
            break
        ok, d, feature, size = _cylinder_feature(sigma, Q, radii, a2, c, radius, half_length, side, rim,
                                                 math.atan2(q[1], q[0]), iterations, vec)
        if not ok:
            break
        if _cylinder_gap(sigma, c, radius, half_length, q, n, d) <= CERTIFICATE_TOLERANCE * (1.0 + d):
            _record(out, d, 1.0, feature, q, n, point, axis, size)
            return
    best = math.inf
    for code in range(3 + 2 * CIRCLE_STARTS):  # every feature; the one that certifies
        if code < 3:
            side, rim, phi = code - 1, False, 0.0
        else:
            side, rim = 1 if code % 2 == 0 else -1, True
            phi = 2.0 * math.pi * ((code - 3) // 2) / CIRCLE_STARTS
        ok, d, feature, size = _cylinder_feature(sigma, Q, radii, a2, c, radius, half_length, side, rim, phi,
                                                 iterations, vec)
        if ok:
            gap = _cylinder_gap(sigma, c, radius, half_length, q, n, d)
            if gap < best and gap <= 1e2 * CERTIFICATE_TOLERANCE * (1.0 + d):
                best = gap
                _record(out, d, 1.0, feature, q, n, point, axis, size)
    if best < math.inf:
        return
    # not certified: the best bound of three planes that hold the cylinder: the caps' and the side's
    # tangent plane facing the centre
    rho = math.sqrt(c[0] * c[0] + c[1] * c[1])
    ex, ey = (c[0] / rho, c[1] / rho) if rho > 0.0 else (1.0, 0.0)
    best = -math.inf
    for code in range(3):
        mx, my, mz = (ex, ey, 0.0) if code == 0 else (0.0, 0.0, 1.0 if code == 1 else -1.0)
        offset = radius if code == 0 else half_length
        d = _general_plane(sigma, c, mx, my, mz, offset, q, n)
        if d > best:
            best = d
            axis[0], axis[1], axis[2] = mx, my, mz
            point[0], point[1], point[2] = offset * mx, offset * my, offset * mz
            _record(out, d, 0.0, PLANE, q, n, point, axis, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _record(out, d, exact, feature, q, n, point, axis, radius):
    out[DISTANCE], out[EXACT], out[FEATURE], out[FEATURE_RADIUS] = d, exact, feature, radius
    for i in range(3):
        out[WITNESS + i] = q[i]
        out[NORMAL + i] = n[i]
        out[FEATURE_POINT + i] = point[i]
        out[FEATURE_AXIS + i] = axis[i]


@njit(cache=True, inline="always", error_model="numpy")
def _primitive_pair(center, R, radii, kind, size, position, frame, iterations, Q, sigma, vec, out):
    """One link ellipsoid (centre (3,), world from ellipsoid axes ``R`` (3, 3), semi-axes (3,))
    and one primitive (``kind``, ``size`` (a row of the block's sizes), frame origin ``position``
    and world from frame ``frame``): its record ``out`` (:data:`PAIR_SIZE`,), world frame. Work:
    ``Q``, ``sigma`` (3, 3), ``vec`` (:data:`VEC_ROWS`, 4)."""
    c, a2 = vec[7], vec[8]
    for i in range(3):
        c[i] = (frame[0, i] * (center[0] - position[0]) + frame[1, i] * (center[1] - position[1])
                + frame[2, i] * (center[2] - position[2]))
        a2[i] = radii[i] * radii[i]
    for i in range(3):
        for j in range(3):
            Q[i, j] = frame[0, i] * R[0, j] + frame[1, i] * R[1, j] + frame[2, i] * R[2, j]
    for i in range(3):
        for j in range(3):
            sigma[i, j] = Q[i, 0] * a2[0] * Q[j, 0] + Q[i, 1] * a2[1] * Q[j, 1] + Q[i, 2] * a2[2] * Q[j, 2]
    if kind == BOX:
        _box(sigma, Q, radii, a2, c, size, iterations, vec, out)
    elif kind == CAPSULE:
        _capsule(sigma, Q, radii, a2, c, size[0], size[1], iterations, vec, out)
    elif kind == CYLINDER:
        _cylinder(sigma, Q, radii, a2, c, size[0], size[1], iterations, vec, out)
    elif kind == ELLIPSOID:
        _ellipsoid(sigma, Q, radii, c, size[:3], vec, out)
    elif kind == HALF_SPACE:
        _half_space(sigma, c, size[:3], vec, out)
    else:
        _polytope(sigma, Q, radii, a2, c, size, iterations, vec, out)
    _to_world(out, WITNESS, frame, position, 1.0)
    _to_world(out, FEATURE_POINT, frame, position, 1.0)
    _to_world(out, NORMAL, frame, position, 0.0)
    _to_world(out, FEATURE_AXIS, frame, position, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _to_world(out, base, frame, position, shift):
    """``out[base:base + 3]`` from the obstacle frame to the world (a point with ``shift = 1``)."""
    x0, x1, x2 = out[base], out[base + 1], out[base + 2]
    for i in range(3):
        out[base + i] = frame[i, 0] * x0 + frame[i, 1] * x1 + frame[i, 2] * x2 + shift * position[i]


@njit(cache=True, error_model="numpy")
def primitive_pairs(centers, rotations, radii, joint_ids, kinds, sizes, positions, frames, iterations, records):
    """Every (link, primitive) pair's record into ``records`` (L, K_p, :data:`PAIR_SIZE`): a link
    on the world (joint 0) and an obstacle other than a sphere are the robot's mount: distance
    ``inf``, exact, its centre as the witness (:func:`wanted_primitive_pairs` of every pair)."""
    wanted_primitive_pairs(centers, rotations, radii, joint_ids, kinds, sizes, positions, frames, iterations,
                           np.ones((centers.shape[0], kinds.shape[0]), dtype=np.bool_), records)


@njit(cache=True, error_model="numpy")
def wanted_primitive_pairs(centers, rotations, radii, joint_ids, kinds, sizes, positions, frames, iterations, wanted,
                           records):
    """:func:`primitive_pairs` of the pairs where ``wanted`` (L, K_p) is set (the filter's rows:
    those its broad phase keeps); the other records are left as they are. The one compiled copy
    of the pair: it inlines :func:`_primitive_pair`, which saves handing its ten arrays over per
    pair (``benchmarks/README.md``, session 22), and a second copy cost about 30 s of the first
    run's compile (session 23)."""
    L, K = centers.shape[0], kinds.shape[0]
    Q, sigma, vec = np.empty((3, 3)), np.empty((3, 3)), np.empty((VEC_ROWS, 4))
    for l in range(L):
        for k in range(K):
            if not wanted[l, k]:
                continue
            out = records[l, k]
            if joint_ids[l] == 0:
                out[:] = 0.0
                out[DISTANCE], out[EXACT] = math.inf, 1.0
                for i in range(3):
                    out[WITNESS + i] = centers[l, i]
                continue
            _primitive_pair(centers[l], rotations[l], radii[l], kinds[k], sizes[k], positions[k], frames[k],
                            iterations, Q, sigma, vec, out)


@njit(cache=True, error_model="numpy")
def scatter_records(records, columns, distance, witness_link, witness_obstacle, normal, exact):
    """The records (L, K_p, :data:`PAIR_SIZE`) into a pass's columns ``columns`` (K_p,) of
    ``distance``, ``exact`` (L, K) and ``witness_link``, ``witness_obstacle``, ``normal`` (L, K, 3):
    the obstacle's witness is the link's moved by the distance along the normal (none for a pair
    left out, distance ``inf``). Whether every pair is exact."""
    every = True
    for l in range(records.shape[0]):
        for k in range(records.shape[1]):
            record, column = records[l, k], columns[k]
            d = record[DISTANCE]
            depth = d if math.isfinite(d) else 0.0
            distance[l, column] = d
            exact[l, column] = record[EXACT] > 0.5
            every = every and exact[l, column]
            for i in range(3):
                witness_link[l, column, i] = record[WITNESS + i]
                normal[l, column, i] = record[NORMAL + i]
                witness_obstacle[l, column, i] = record[WITNESS + i] + depth * record[NORMAL + i]
    return every
