"""Compiled (numba) pieces of a convex polytope (a convex mesh's hull) packed in one flat row.

A polytope packs into one row of floats (:func:`collidability.obstacles.meshes.ConvexMesh.packed`),
in its own frame:

``[n_vertices, n_planes, n_edges, scale, vertices (3 n_vertices), planes (4 n_planes), edges (2 n_edges)]``

- ``vertices``: the hull's corners;
- ``planes``: each face as ``(m, b)``, the solid ``m . x <= b`` with ``m`` the outward unit
  normal (coplanar triangles merged into one face);
- ``edges``: the vertex pairs of each edge between two faces;
- ``scale``: the largest vertex norm [m] (the tolerances are relative to it).

The nearest point of the polytope to a point is Gilbert's algorithm (GJK with the point as the
other shape) over the vertices; its sub-problem, the point of a simplex (at most 4 points)
nearest the origin, is solved over every face of the simplex, each by its normal equations, and
the nearest one with non-negative barycentric weights wins. For a polytope the iteration ends
in finitely many steps, when the support vertex is already in the simplex.
"""

from __future__ import annotations

import math

from numba import njit

HULL_HEADER = 4  # n_vertices, n_planes, n_edges, scale
GJK_ITERATIONS = 64
ACTIVE_TOLERANCE = 1e-9  # [relative to 1 + scale]: a face is active at a point this close to its plane
# the rows of the scratch ``work`` (HULL_WORK_ROWS, 4): the simplex's points (4 rows), their weights and
# vertex ids, the normal equations' differences (3 rows), the search direction, a trial's members and weights
SIMPLEX, WEIGHTS, IDS, DIFFERENCES, DIRECTION, MEMBERS, BEST_MEMBERS, TRIAL_WEIGHTS, BEST_WEIGHTS = (
    0, 4, 5, 6, 9, 10, 11, 12, 13)
HULL_WORK_ROWS = 14


@njit(cache=True, inline="always")
def hull_counts(row):
    """``(n_vertices, n_planes, n_edges)`` of a packed polytope row."""
    return int(row[0]), int(row[1]), int(row[2])


@njit(cache=True, inline="always")
def vertex_base(i):
    """The offset of vertex ``i`` in the row."""
    return HULL_HEADER + 3 * i


@njit(cache=True, inline="always")
def plane_base(row, f):
    """The offset of plane ``f`` (``m``, then ``b``) in the row."""
    return HULL_HEADER + 3 * int(row[0]) + 4 * f


@njit(cache=True, inline="always")
def edge_vertices(row, e):
    """The two vertex indices of edge ``e``."""
    base = HULL_HEADER + 3 * int(row[0]) + 4 * int(row[1]) + 2 * e
    return int(row[base]), int(row[base + 1])


@njit(cache=True, inline="always")
def support_min(row, nx, ny, nz):
    """``min over the vertices of n . v``."""
    best = math.inf
    for i in range(int(row[0])):
        b = vertex_base(i)
        best = min(best, nx * row[b] + ny * row[b + 1] + nz * row[b + 2])
    return best


@njit(cache=True, inline="always")
def plane_excess(row, x0, x1, x2):
    """``max over the faces of m . x - b``: <= 0 inside the polytope."""
    excess = -math.inf
    for f in range(int(row[1])):
        b = plane_base(row, f)
        excess = max(excess, row[b] * x0 + row[b + 1] * x1 + row[b + 2] * x2 - row[b + 3])
    return excess


@njit(cache=True, inline="always")
def _gram_solve(work, m):
    """The affine combination of the simplex points ``work[MEMBERS, :m]`` nearest the origin: its
    weights into ``work[TRIAL_WEIGHTS, :m]``; False where the points are affinely dependent."""
    members, out_weights = work[MEMBERS], work[TRIAL_WEIGHTS]
    b0 = int(members[0])
    p0x, p0y, p0z = work[SIMPLEX + b0, 0], work[SIMPLEX + b0, 1], work[SIMPLEX + b0, 2]
    if m == 1:
        out_weights[0] = 1.0
        return True
    # D_j = w_j - w_0 (j = 1..m-1); G mu = -D^T w_0
    d = work[DIFFERENCES:DIFFERENCES + 3]
    for j in range(1, m):
        bj = int(members[j])
        d[j - 1, 0] = work[SIMPLEX + bj, 0] - p0x
        d[j - 1, 1] = work[SIMPLEX + bj, 1] - p0y
        d[j - 1, 2] = work[SIMPLEX + bj, 2] - p0z
    k = m - 1
    g00 = d[0, 0] * d[0, 0] + d[0, 1] * d[0, 1] + d[0, 2] * d[0, 2]
    r0 = -(d[0, 0] * p0x + d[0, 1] * p0y + d[0, 2] * p0z)
    if k == 1:
        if not g00 > 0.0:
            return False
        mu0 = r0 / g00
        out_weights[0], out_weights[1] = 1.0 - mu0, mu0
        return True
    g01 = d[0, 0] * d[1, 0] + d[0, 1] * d[1, 1] + d[0, 2] * d[1, 2]
    g11 = d[1, 0] * d[1, 0] + d[1, 1] * d[1, 1] + d[1, 2] * d[1, 2]
    r1 = -(d[1, 0] * p0x + d[1, 1] * p0y + d[1, 2] * p0z)
    if k == 2:
        det = g00 * g11 - g01 * g01
        if not det > 1e-12 * g00 * g11:
            return False
        mu0, mu1 = (r0 * g11 - r1 * g01) / det, (g00 * r1 - g01 * r0) / det
        out_weights[0], out_weights[1], out_weights[2] = 1.0 - mu0 - mu1, mu0, mu1
        return True
    g02 = d[0, 0] * d[2, 0] + d[0, 1] * d[2, 1] + d[0, 2] * d[2, 2]
    g12 = d[1, 0] * d[2, 0] + d[1, 1] * d[2, 1] + d[1, 2] * d[2, 2]
    g22 = d[2, 0] * d[2, 0] + d[2, 1] * d[2, 1] + d[2, 2] * d[2, 2]
    r2 = -(d[2, 0] * p0x + d[2, 1] * p0y + d[2, 2] * p0z)
    c00, c01, c02 = g11 * g22 - g12 * g12, g02 * g12 - g01 * g22, g01 * g12 - g02 * g11
    det = g00 * c00 + g01 * c01 + g02 * c02
    if not det > 1e-12 * g00 * g11 * g22:
        return False
    c11, c12, c22 = g00 * g22 - g02 * g02, g01 * g02 - g00 * g12, g00 * g11 - g01 * g01
    mu0 = (c00 * r0 + c01 * r1 + c02 * r2) / det
    mu1 = (c01 * r0 + c11 * r1 + c12 * r2) / det
    mu2 = (c02 * r0 + c12 * r1 + c22 * r2) / det
    out_weights[0], out_weights[1], out_weights[2], out_weights[3] = 1.0 - mu0 - mu1 - mu2, mu0, mu1, mu2
    return True


@njit(cache=True)
def _nearest_in_simplex(work, count, v):
    """The point of the simplex ``work[SIMPLEX:SIMPLEX + count]`` nearest the origin into ``v`` (3,);
    the simplex shrinks to the points that carry it (in place); returns the new count."""
    members, best_members = work[MEMBERS], work[BEST_MEMBERS]
    weights, best_weights = work[TRIAL_WEIGHTS], work[BEST_WEIGHTS]
    best, best_m = math.inf, 0
    for mask in range(1, 1 << count):
        m = 0
        for i in range(count):
            if mask & (1 << i):
                members[m] = i
                m += 1
        if not _gram_solve(work, m):
            continue
        valid = True
        for j in range(m):
            if weights[j] < 0.0:
                valid = False
        if not valid:
            continue
        x0 = x1 = x2 = 0.0
        for j in range(m):
            r = SIMPLEX + int(members[j])
            x0 += weights[j] * work[r, 0]
            x1 += weights[j] * work[r, 1]
            x2 += weights[j] * work[r, 2]
        n2 = x0 * x0 + x1 * x1 + x2 * x2
        if n2 < best * (1.0 - 1e-14) or (n2 <= best and m < best_m):
            best, best_m = n2, m
            v[0], v[1], v[2] = x0, x1, x2
            for j in range(m):
                best_members[j], best_weights[j] = members[j], weights[j]
    for j in range(best_m):  # shrink: members are increasing, so the copy never overwrites a later source
        src = int(best_members[j])
        for i in range(3):
            work[SIMPLEX + j, i] = work[SIMPLEX + src, i]
        work[WEIGHTS, j] = best_weights[j]
        work[IDS, j] = work[IDS, src]
    return best_m


@njit(cache=True)
def hull_nearest_point(row, q, work, p):
    """The point ``p`` (3,) of the packed polytope ``row`` nearest ``q`` (3,), both in its frame,
    by Gilbert's algorithm; returns the distance (0 with ``p = q`` where ``q`` is inside).
    ``work`` (:data:`HULL_WORK_ROWS`, 4) is scratch."""
    if plane_excess(row, q[0], q[1], q[2]) <= 0.0:
        for i in range(3):
            p[i] = q[i]
        return 0.0
    v = work[DIRECTION]
    b = vertex_base(0)
    for i in range(3):
        work[SIMPLEX, i] = row[b + i] - q[i]
        v[i] = work[SIMPLEX, i]
    work[IDS, 0] = 0.0
    count = 1
    n_vertices = int(row[0])
    for _ in range(GJK_ITERATIONS):
        best, best_i = math.inf, 0
        for i in range(n_vertices):  # support of (P - q) along -v
            b = vertex_base(i)
            s = v[0] * row[b] + v[1] * row[b + 1] + v[2] * row[b + 2]
            if s < best:
                best, best_i = s, i
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        vq = v[0] * q[0] + v[1] * q[1] + v[2] * q[2]
        if vv - (best - vq) <= 1e-14 * vv:
            break
        known = False
        for j in range(count):
            if int(work[IDS, j]) == best_i:
                known = True
        if known or count == 4:
            break
        b = vertex_base(best_i)
        for i in range(3):
            work[SIMPLEX + count, i] = row[b + i] - q[i]
        work[IDS, count] = float(best_i)
        count = _nearest_in_simplex(work, count + 1, v)
        if count == 4:  # the origin inside the tetrahedron: q inside (the plane test said not; rounding)
            break
    for i in range(3):
        p[i] = q[i] + v[i]
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@njit(cache=True)
def active_feature(row, p, axis):
    """The feature of the polytope's surface point ``p``: ``(feature, index)``, with feature 0
    (a face: ``index`` the plane, ``axis`` its outward normal), 1 (an edge: ``axis`` its
    direction, ``index`` -1) or 2 (a corner: ``index`` the vertex nearest ``p``); the
    faces whose plane lies within :data:`ACTIVE_TOLERANCE` of ``p`` decide."""
    tolerance = ACTIVE_TOLERANCE * (1.0 + row[3])
    count, first, second = 0, -1, -1
    for f in range(int(row[1])):
        b = plane_base(row, f)
        if abs(row[b] * p[0] + row[b + 1] * p[1] + row[b + 2] * p[2] - row[b + 3]) <= tolerance:
            if count == 0:
                first = f
            elif count == 1:
                second = f
            count += 1
    if count <= 1:
        f = max(first, 0)
        b = plane_base(row, f)
        axis[0], axis[1], axis[2] = row[b], row[b + 1], row[b + 2]
        return 0, f
    if count == 2:
        b1, b2 = plane_base(row, first), plane_base(row, second)
        ex = row[b1 + 1] * row[b2 + 2] - row[b1 + 2] * row[b2 + 1]
        ey = row[b1 + 2] * row[b2] - row[b1] * row[b2 + 2]
        ez = row[b1] * row[b2 + 1] - row[b1 + 1] * row[b2]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        axis[0], axis[1], axis[2] = ex / length, ey / length, ez / length
        return 1, -1
    best, best_i = math.inf, 0
    for i in range(int(row[0])):
        b = vertex_base(i)
        e = (row[b] - p[0]) ** 2 + (row[b + 1] - p[1]) ** 2 + (row[b + 2] - p[2]) ** 2
        if e < best:
            best, best_i = e, i
    return 2, best_i
