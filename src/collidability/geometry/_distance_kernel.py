"""Compiled (numba) distance solvers; each is the loop form of a numpy reference in ``distance.py``."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MEDIAL_MARGIN = 1e-9  # inside starts this close (relative) to f's pole are left to coal (ellipsoid polish)
SOLVE_LANES = 4  # pairs whose Newton steps run in lockstep (polish_ellipsoid_sphere)


@njit(cache=True, error_model="numpy")
def polish_ellipsoid_sphere(radii, rotations, centers, sphere_centers, sphere_radii, iterations,
                            solved, distance, witness, normal):
    """Loop form of :func:`collidability.reference.geometry.polish_ellipsoid_sphere`.

    Newton on ``sum (a_i p_i / (a_i^2 + t))^2 = 1`` per pair, from a lower bound of the root
    (:func:`point_in_axes`), stopping early once the step is below round-off. Fills ``solved``
    (L, K), ``distance`` (L, K), ``witness`` (L, K, 3) and ``normal`` (L, K, 3), world frame;
    medial-axis centres are left unsolved.

    A link's spheres are solved :data:`SOLVE_LANES` at a time, their Newton steps in lockstep
    (each lane stops on its own test): one pair's steps wait on each other's divisions, several
    pairs' do not. Each pair's arithmetic is :func:`polish_pair`'s, so the records are its bits
    (``tests/test_kernels.py``); ``benchmarks/bench_sphere_solve.py`` times the two.
    """
    L, K = centers.shape[0], sphere_centers.shape[0]
    a2, y, n = np.empty(3), np.empty(3), np.empty(3)
    p = np.empty((SOLVE_LANES, 3))
    t = np.empty(SOLVE_LANES)
    active = np.zeros(SOLVE_LANES, dtype=np.bool_)
    outside = np.zeros(SOLVE_LANES, dtype=np.bool_)
    for l in range(L):
        R = rotations[l]
        for i in range(3):
            a2[i] = radii[l, i] * radii[l, i]
        for first in range(0, K, SOLVE_LANES):
            lanes = min(SOLVE_LANES, K - first)
            for j in range(lanes):
                k = first + j
                for i in range(3):  # sphere centre in the ellipsoid's axes
                    p[j, i] = (R[0, i] * (sphere_centers[k, 0] - centers[l, 0])
                               + R[1, i] * (sphere_centers[k, 1] - centers[l, 1])
                               + R[2, i] * (sphere_centers[k, 2] - centers[l, 2]))
                outside[j], t[j], active[j] = root_start(radii[l], a2, p[j])
                solved[l, k] = active[j]
            lockstep_roots(a2, p, t, active, lanes, iterations)
            for j in range(lanes):
                k = first + j
                if not solved[l, k]:
                    continue
                signed = nearest_at_root(a2, p[j], t[j], outside[j], y, n)
                for i in range(3):
                    witness[l, k, i] = centers[l, i] + R[i, 0] * y[0] + R[i, 1] * y[1] + R[i, 2] * y[2]
                    normal[l, k, i] = R[i, 0] * n[0] + R[i, 1] * n[1] + R[i, 2] * n[2]
                distance[l, k] = signed - sphere_radii[k]


@njit(cache=True, inline="always", error_model="numpy")
def polish_pair(radii, rotations, centers, sphere_centers, sphere_radii, iterations, l, k, scratch,
                solved, distance, witness, normal):
    """:func:`polish_ellipsoid_sphere` for the one pair (link ``l``, sphere ``k``); ``scratch`` (4, 3)."""
    p, a2, y, n = scratch[0], scratch[1], scratch[2], scratch[3]
    R = rotations[l]
    for i in range(3):
        a2[i] = radii[l, i] * radii[l, i]
    for i in range(3):  # sphere centre in the ellipsoid's axes
        p[i] = (R[0, i] * (sphere_centers[k, 0] - centers[l, 0]) + R[1, i] * (sphere_centers[k, 1] - centers[l, 1])
                + R[2, i] * (sphere_centers[k, 2] - centers[l, 2]))
    ok, signed = point_in_axes(radii[l], a2, p, iterations, y, n)
    solved[l, k] = ok
    if not ok:
        return
    for i in range(3):
        witness[l, k, i] = centers[l, i] + R[i, 0] * y[0] + R[i, 1] * y[1] + R[i, 2] * y[2]
        normal[l, k, i] = R[i, 0] * n[0] + R[i, 1] * n[1] + R[i, 2] * n[2]
    distance[l, k] = signed - sphere_radii[k]


@njit(cache=True, inline="always", error_model="numpy")
def root_lower_bound(radii, a2, p, outside):
    """Where :func:`point_in_axes` starts Newton: ``max_i (a_i |p_i| - a_i^2)``, and for a point
    ``outside`` the largest of that, 0 and ``sqrt(sum a_i^2 p_i^2) - max a_i^2``."""
    t = radii[0] * abs(p[0]) - a2[0]
    for i in range(1, 3):
        t = max(t, radii[i] * abs(p[i]) - a2[i])
    if outside:
        spread = math.sqrt(a2[0] * p[0] * p[0] + a2[1] * p[1] * p[1] + a2[2] * p[2] * p[2])
        t = max(t, max(0.0, spread - max(a2[0], max(a2[1], a2[2]))))
    return t


@njit(cache=True, inline="always", error_model="numpy")
def _secular(a2, p, t):
    """``f(t) = sum a_i^2 p_i^2 / (a_i^2 + t)^2 - 1`` and ``f'(t)``: one Newton step's terms of
    :func:`newton_root` and of :func:`lockstep_roots`."""
    f = -1.0
    df = 0.0
    for i in range(3):
        q = p[i] / (a2[i] + t)
        f += a2[i] * q * q
        df -= 2.0 * a2[i] * q * q / (a2[i] + t)
    return f, df


@njit(cache=True, inline="always", error_model="numpy")
def newton_root(a2, p, t, iterations):
    """Newton on ``f(t) = sum a_i^2 p_i^2 / (a_i^2 + t)^2 - 1`` from ``t`` (left of the root):
    ``(the root, the steps taken)``, stopping once a step is below round-off."""
    steps = 0
    for _ in range(iterations):
        f, df = _secular(a2, p, t)
        if not df < 0.0:
            break
        step = f / df
        t -= step
        steps += 1
        if abs(step) <= 1e-16 * (1.0 + abs(t)):
            break
    return t, steps


@njit(cache=True, inline="always", error_model="numpy")
def point_in_axes(radii, a2, p, iterations, y, n):
    """The point ``p`` (3,) against the ellipsoid of semi-axes ``radii`` (``a2`` their squares),
    in its axes: ``(solved, signed distance)``, with ``y`` the nearest surface point and ``n``
    the outward unit normal there (3,); the method of :func:`polish_ellipsoid_sphere`. Unsolved
    (a point deep inside, on the medial axis): ``y`` and ``n`` are not written.

    Newton starts at ``t_0 = max_i (a_i |p_i| - a_i^2)``, and outside at the largest of that, 0
    and ``sqrt(sum a_i^2 p_i^2) - max a_i^2``: each a lower bound of the root (there one term
    alone, or the sum with every denominator raised to ``max a^2 + t``, is at least 1), so the
    iteration stays monotone. For semi-axes of 6, 5 and 12 cm, points 0.3 m from the centre take
    5.6 steps on average from it where the start at 0 took 10.1, 0.8 m away 5.3 where it took
    12.7, 0.1 m away 5.8 where it took 7.0 (``benchmarks/bench_sphere_solve.py``)."""
    outside, t, ok = root_start(radii, a2, p)
    if not ok:
        return False, 0.0
    return True, nearest_at_root(a2, p, newton_root(a2, p, t, iterations)[0], outside, y, n)


@njit(cache=True, inline="always", error_model="numpy")
def root_start(radii, a2, p):
    """Where :func:`point_in_axes` starts Newton for the point ``p`` (ellipsoid axes):
    ``(outside, t_0, solvable)`` (:func:`root_lower_bound`); a start this close (relative,
    :data:`MEDIAL_MARGIN`) to ``f``'s pole nearest the inside roots (a point on the medial axis)
    is not solvable."""
    pole = -min(a2[0], min(a2[1], a2[2]))
    outside = p[0] * p[0] / a2[0] + p[1] * p[1] / a2[1] + p[2] * p[2] / a2[2] > 1.0
    t = root_lower_bound(radii, a2, p, outside)
    return outside, t, outside or t > pole * (1.0 - MEDIAL_MARGIN)


@njit(cache=True, inline="always", error_model="numpy")
def lockstep_roots(a2, p, t, active, lanes, iterations):
    """:func:`newton_root` for the points ``p[:lanes]`` (``SOLVE_LANES``, 3) of one ellipsoid, their
    Newton steps in lockstep: ``t`` holds the starts and is left holding the roots; a lane runs
    while ``active`` (cleared as each lane stops on :func:`newton_root`'s own test)."""
    for _ in range(iterations):
        going = False
        for j in range(lanes):
            if not active[j]:
                continue
            tj = t[j]
            f, df = _secular(a2, p[j], tj)
            if not df < 0.0:
                active[j] = False
                continue
            step = f / df
            tj -= step
            t[j] = tj
            active[j] = not abs(step) <= 1e-16 * (1.0 + abs(tj))
            going = going or active[j]
        if not going:
            break


@njit(cache=True, inline="always", error_model="numpy")
def nearest_at_root(a2, p, t, outside, y, n):
    """The signed distance of ``p`` (ellipsoid axes) from its root ``t`` of the point-ellipsoid
    equation (:func:`point_in_axes`): the nearest surface point ``y_i = a_i^2 p_i / (a_i^2 + t)``
    and the outward unit normal ``n`` there."""
    norm2 = 0.0
    for i in range(3):
        y[i] = a2[i] * p[i] / (a2[i] + t)
        norm2 += (p[i] - y[i]) ** 2
    norm = math.sqrt(norm2)
    if norm > 0.0:
        sign = 1.0 / norm if outside else -1.0 / norm  # inside, p - y points inwards
        for i in range(3):
            n[i] = sign * (p[i] - y[i])
    else:  # the centre on the surface: the level set's gradient
        g2 = 0.0
        for i in range(3):
            n[i] = y[i] / a2[i]
            g2 += n[i] * n[i]
        for i in range(3):
            n[i] /= math.sqrt(g2)
    return norm if outside else -norm


@njit(cache=True, inline="always", error_model="numpy")
def distance_hessian_form(radii, p, y, a, b):
    """``a^T H b``, with ``H`` the Hessian of the point-ellipsoid distance at the point ``p``
    (nearest surface point ``y``), all in the ellipsoid's axes
    (:func:`collidability.geometry.distance.point_distance_hessian`); 0 for a point within 1e-9 m
    of the surface."""
    gs = 0.0
    ss = 0.0
    gap2 = 0.0
    for i in range(3):
        a2 = radii[i] * radii[i]
        g = p[i] - y[i]
        gs += g * y[i] / a2
        ss += (y[i] / a2) ** 2
        gap2 += g * g
    t = gs / ss
    f = math.sqrt(gap2) if t >= 0.0 else -math.sqrt(gap2)
    if not abs(f) > 1e-9:
        return 0.0
    ua = 0.0
    ub = 0.0
    S = 0.0
    diag = 0.0
    na = 0.0
    nb = 0.0
    for i in range(3):
        a2 = radii[i] * radii[i]
        denom = a2 + t
        ui = y[i] / denom
        ua += ui * a[i]
        ub += ui * b[i]
        S += ui * y[i] / a2
        diag += (1.0 - a2 / denom) * a[i] * b[i]
        na += (p[i] - y[i]) / f * a[i]
        nb += (p[i] - y[i]) / f * b[i]
    return (ua * ub / S + diag - na * nb) / f


@njit(cache=True, inline="always", error_model="numpy")
def _ellipsoid_matrix(R, radii, out):
    """``A = R diag(1 / radii^2) R^T`` (3, 3): the ellipsoid is ``(x - c)^T A (x - c) <= 1``."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += R[i, k] * R[j, k] / (radii[k] * radii[k])
            out[i, j] = acc


@njit(cache=True, error_model="numpy")
def _solve_in_place(Mx, rhs, n):
    """``Mx z = rhs`` by Gaussian elimination with partial pivoting; ``rhs`` becomes z. False if singular."""
    for col in range(n):
        pivot = col
        for r in range(col + 1, n):
            if abs(Mx[r, col]) > abs(Mx[pivot, col]):
                pivot = r
        if Mx[pivot, col] == 0.0:
            return False
        if pivot != col:
            for c in range(n):
                Mx[col, c], Mx[pivot, c] = Mx[pivot, c], Mx[col, c]
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        for r in range(col + 1, n):
            f = Mx[r, col] / Mx[col, col]
            if f != 0.0:
                for c in range(col, n):
                    Mx[r, c] -= f * Mx[col, c]
                rhs[r] -= f * rhs[col]
    for r in range(n - 1, -1, -1):
        acc = rhs[r]
        for c in range(r + 1, n):
            acc -= Mx[r, c] * rhs[c]
        rhs[r] = acc / Mx[r, r]
    return True


ELLIPSOID_PAIR_ITERATIONS = 40


@njit(cache=True, error_model="numpy")
def ellipsoid_pair_distance(ca, Ra, ra, cb, Rb, rb, z, warm):
    """Distance of two separated ellipsoids and its witness points, by Newton on the KKT system
    of ``min |x - y|^2 / 2`` over ``x`` in ellipsoid a and ``y`` in b.

    ``z`` (8,) holds ``(x, y, alpha, beta)`` (the witness points, world frame, and the
    multipliers of ``g_a(x) = 0``, ``g_b(y) = 0``); with ``warm`` it is the start, else the start
    is where the line of the centres leaves each ellipsoid. Returns the distance, or -1 when the
    solve did not converge to a separated pair (the problem is convex, so a converged point
    with both multipliers positive is the global minimum; anything else is left to coal).
    """
    Aa = np.empty((3, 3))
    Ab = np.empty((3, 3))
    _ellipsoid_matrix(Ra, ra, Aa)
    _ellipsoid_matrix(Rb, rb, Ab)
    ga = np.empty(3)
    gb = np.empty(3)
    F = np.empty(8)
    Jm = np.empty((8, 8))
    if not warm:
        u = cb - ca
        sa = math.sqrt(u @ (Aa @ u))
        sb = math.sqrt(u @ (Ab @ u))
        if sa == 0.0 or sb == 0.0:
            return -1.0
        for i in range(3):
            z[i] = ca[i] + u[i] / sa
            z[3 + i] = cb[i] - u[i] / sb
        gap = math.sqrt((z[3] - z[0]) ** 2 + (z[4] - z[1]) ** 2 + (z[5] - z[2]) ** 2)
        ga0 = Aa @ (z[:3] - ca)
        gb0 = Ab @ (z[3:6] - cb)
        z[6] = max(gap, 1e-3) / (2.0 * math.sqrt(ga0 @ ga0))
        z[7] = max(gap, 1e-3) / (2.0 * math.sqrt(gb0 @ gb0))
    scale = 1.0 + max(ra.max(), rb.max())
    for _ in range(ELLIPSOID_PAIR_ITERATIONS):
        for i in range(3):
            ga[i] = Aa[i, 0] * (z[0] - ca[0]) + Aa[i, 1] * (z[1] - ca[1]) + Aa[i, 2] * (z[2] - ca[2])
            gb[i] = Ab[i, 0] * (z[3] - cb[0]) + Ab[i, 1] * (z[4] - cb[1]) + Ab[i, 2] * (z[5] - cb[2])
        norm = 0.0
        for i in range(3):
            F[i] = z[i] - z[3 + i] + 2.0 * z[6] * ga[i]
            F[3 + i] = z[3 + i] - z[i] + 2.0 * z[7] * gb[i]
        F[6] = (z[0] - ca[0]) * ga[0] + (z[1] - ca[1]) * ga[1] + (z[2] - ca[2]) * ga[2] - 1.0
        F[7] = (z[3] - cb[0]) * gb[0] + (z[4] - cb[1]) * gb[1] + (z[5] - cb[2]) * gb[2] - 1.0
        for i in range(8):
            norm = max(norm, abs(F[i]))
        if norm <= 1e-12 * scale:  # quadratic convergence: the error in z is then about 1e-24
            break
        for i in range(8):
            for j in range(8):
                Jm[i, j] = 0.0
        for i in range(3):
            for j in range(3):
                Jm[i, j] = 2.0 * z[6] * Aa[i, j]
                Jm[3 + i, 3 + j] = 2.0 * z[7] * Ab[i, j]
            Jm[i, i] += 1.0
            Jm[3 + i, 3 + i] += 1.0
            Jm[i, 3 + i] = -1.0
            Jm[3 + i, i] = -1.0
            Jm[i, 6] = 2.0 * ga[i]
            Jm[3 + i, 7] = 2.0 * gb[i]
            Jm[6, i] = 2.0 * ga[i]
            Jm[7, 3 + i] = 2.0 * gb[i]
        for i in range(8):
            F[i] = -F[i]
        if not _solve_in_place(Jm, F, 8):
            return -1.0
        for i in range(8):
            z[i] += F[i]
    else:
        return -1.0
    if not (z[6] > 0.0 and z[7] > 0.0):
        return -1.0
    d = math.sqrt((z[3] - z[0]) ** 2 + (z[4] - z[1]) ** 2 + (z[5] - z[2]) ** 2)
    return d if d > 0.0 else -1.0


@njit(cache=True, error_model="numpy")
def half_space_pairs(centers, rotations, radii, joint_ids, normals, offsets, start, distance, witness, normal):
    """Link ellipsoids to half-spaces ``n . x <= b``, closed form, into columns ``start`` to
    ``start + K_h`` of ``distance`` (L, .), ``witness`` and ``normal`` (L, ., 3), world frame;
    ``joint_ids`` (L,) the links' joints.

    With ``Sigma = R diag(a^2) R^T`` and ``s = sqrt(n^T Sigma n)``: the deepest point
    ``p = c - Sigma n / s``, ``d = n . c - s - b``, the normal from link to obstacle ``-n``. A
    link on the world (joint 0) and a half-space are the robot's mount: ``d = inf`` (left out).
    The loop form of :meth:`collidability.proximity.ProximityPass.compute` for half-spaces."""
    L, K = centers.shape[0], offsets.shape[0]
    for l in range(L):
        R = rotations[l]
        for k in range(K):
            col = start + k
            nx, ny, nz = normals[k, 0], normals[k, 1], normals[k, 2]
            normal[l, col, 0], normal[l, col, 1], normal[l, col, 2] = -nx, -ny, -nz
            if joint_ids[l] == 0:
                distance[l, col] = math.inf
                for i in range(3):
                    witness[l, col, i] = centers[l, i]
                continue
            s2 = 0.0
            r0 = r1 = r2 = 0.0
            for i in range(3):
                m = R[0, i] * nx + R[1, i] * ny + R[2, i] * nz  # R^T n
                scaled = radii[l, i] * radii[l, i] * m
                s2 += m * scaled
                r0 += R[0, i] * scaled
                r1 += R[1, i] * scaled
                r2 += R[2, i] * scaled
            s = math.sqrt(s2)
            px, py, pz = centers[l, 0] - r0 / s, centers[l, 1] - r1 / s, centers[l, 2] - r2 / s
            witness[l, col, 0], witness[l, col, 1], witness[l, col, 2] = px, py, pz
            distance[l, col] = nx * px + ny * py + nz * pz - offsets[k]
