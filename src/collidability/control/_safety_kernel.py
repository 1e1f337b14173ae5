"""Compiled (numba) link-obstacle barrier rows: the loop form of ``collidability.reference.safety.obstacle_rows``."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..geometry._distance_kernel import distance_hessian_form, polish_pair
from ..geometry._primitive_kernel import (
    CIRCLE,
    DISTANCE,
    FEATURE,
    FEATURE_AXIS,
    FEATURE_POINT,
    FEATURE_RADIUS,
    LINE,
    NORMAL,
    PAIR_SIZE,
    POINT,
    SURFACE,
    WITNESS,
    hessian_form,
    support_curvature,
    tangent_basis,
    wanted_primitive_pairs,
)


class SharedPairs(NamedTuple):
    """The step's proximity pass, where the min-distance measure solved it this step: the filter's
    sphere and primitive rows read its pairs in place of solving them again, so each pair is
    solved once per step (:func:`obstacle_barrier_rows`,
    :func:`primitive_barrier_rows`). The pass holds the
    measure's L_s links; the half-spaces' closed form is evaluated where it is read."""

    link: np.ndarray  # (Lm,) int64: each moving filter link's row in the pass (the same ellipsoid), or -1
    fresh: np.ndarray  # (1,) bool: the pass holds this step's pairs (the step sets it)
    solved: np.ndarray  # (L_s, K_all) bool, the spheres' columns first
    distance: np.ndarray  # (L_s, K_all) [m]
    witness: np.ndarray  # (L_s, K_all, 3) the link's witness point, world [m]
    normal: np.ndarray  # (L_s, K_all, 3) unit, link to obstacle, world
    records: np.ndarray  # (L_s, K_p, PAIR_SIZE) the primitives' pair records (geometry._primitive_kernel)

    @staticmethod
    def none(Lm: int) -> SharedPairs:
        """No pass to read: every pair is solved where its row is built."""
        return SharedPairs(np.full(Lm, -1, np.int64), np.zeros(1, np.bool_), np.zeros((0, 0), np.bool_),
                           np.zeros((0, 0)), np.zeros((0, 0, 3)), np.zeros((0, 0, 3)), np.zeros((0, 0, PAIR_SIZE)))


@njit(cache=True, inline="always", error_model="numpy")
def masked_twist(J, dJ, v, mask, twist, bias):
    """A link's WORLD spatial velocity ``J (mask * v)`` and its bias acceleration ``dJ (mask * v)`` (6,)."""
    for r in range(6):
        acc_v = 0.0
        acc_b = 0.0
        for j in range(J.shape[1]):
            s = mask[j] * v[j]
            acc_v += J[r, j] * s
            acc_b += dJ[r, j] * s
        twist[r] = acc_v
        bias[r] = acc_b


@njit(cache=True, inline="always", error_model="numpy")
def point_velocity(twist, px, py, pz):
    """The velocity ``v_0 + w x p`` of the link point at ``p`` from its WORLD twist (6,)."""
    wx, wy, wz = twist[3], twist[4], twist[5]
    return twist[0] + wy * pz - wz * py, twist[1] + wz * px - wx * pz, twist[2] + wx * py - wy * px


@njit(cache=True, inline="always", error_model="numpy")
def point_drift(twist, bias, px, py, pz, vx, vy, vz):
    """The drift acceleration ``A_lin + A_ang x p + w x v(p)`` at ``qddot = 0`` of the link point
    at ``p`` moving at ``v(p)``, from the twist and its bias ``dJ v`` (6,)."""
    wx, wy, wz = twist[3], twist[4], twist[5]
    return (bias[0] + bias[4] * pz - bias[5] * py + wy * vz - wz * vy,
            bias[1] + bias[5] * px - bias[3] * pz + wz * vx - wx * vz,
            bias[2] + bias[3] * py - bias[4] * px + wx * vy - wy * vx)


@njit(cache=True, inline="always", error_model="numpy")
def sphere_centre_bounds(R, radii, center, cx, cy, cz):
    """Bounds of the signed distance from the ellipsoid (rotation ``R``, semi-axes ``radii``,
    ``center``) to the point ``c``, with no root solve: ``(low, high)`` [m].

    With ``p`` the point in the ellipsoid's axes, ``|p|`` its distance, ``s = |A^-1 p|`` its
    level (``A = diag(radii)``) and ``r = |p| (1 - 1/s)`` the signed distance to the surface
    point ``p / s`` on its ray: ``low`` is the largest of ``|p| - h(p / |p|)`` (``h`` the support
    function: the ellipsoid lies behind its support plane), and outside (``s > 1``) ``a_min (s -
    1)`` (``A^-1`` shrinks lengths by at most ``1 / a_min``), inside ``r``; ``high`` is the least
    of ``|p| - a_min`` (the ball of the smallest semi-axis lies inside), and outside ``r``,
    inside ``a_min (s - 1)``. Outside, each is exact for a point on an axis; 1e-12 m of slack
    covers rounding. They replace ``|p| - a_max`` and ``|p| - a_min``: among a point cloud's
    spheres far fewer pairs are left to the solve (``tests/test_filter_kernel.py``)."""
    ex, ey, ez = cx - center[0], cy - center[1], cz - center[2]
    centre_distance = math.sqrt(ex * ex + ey * ey + ez * ez)
    a_min = min(radii[0], min(radii[1], radii[2]))
    a_max = max(radii[0], max(radii[1], radii[2]))
    low, high = centre_distance - a_max, centre_distance - a_min
    if centre_distance > 1e-9 * a_min:
        support2 = 0.0
        level2 = 0.0
        for i in range(3):
            p = R[0, i] * ex + R[1, i] * ey + R[2, i] * ez
            support2 += radii[i] * radii[i] * p * p
            level2 += p * p / (radii[i] * radii[i])
        level = math.sqrt(level2)
        low = max(low, centre_distance - math.sqrt(support2) / centre_distance)
        radial = centre_distance * (1.0 - 1.0 / level)  # signed: the surface point on the ray
        if level > 1.0:
            low = max(low, a_min * (level - 1.0))
            high = min(high, radial)
        else:
            low = max(low, radial)
            high = min(high, a_min * (level - 1.0))
    return low - 1e-12, high + 1e-12


@njit(cache=True, error_model="numpy")
def obstacle_barrier_rows(J, dJ, v, support, centers, rotations, radii, obstacle_positions, obstacle_velocities,
                          obstacle_accelerations, obstacle_radii, params, iterations, solved, distance, witness,
                          normal, jacobian, lower, h_out, hdot_out, drift_out, link_out, obstacle_out, shared):
    """Every pair's distance, then the rows of the pairs that enter: ``(rows built, pairs that
    entered)``.

    With ``select``, a broad phase first bounds each pair: :func:`sphere_centre_bounds` less the
    sphere's radius bounds ``d`` below and above, and ``|v_o - v(c)|`` bounds ``|hdot|``; a pair
    that these keep out of both entry tests is not solved, and its
    ``distance`` holds the lower bound. The rows are exact; ``distance.min()`` is exact where it
    is at most ``activation_distance + margin`` (the nearest pair is then always solved), and
    beyond that a lower bound of the least distance.

    ``params = (margin, gain k, activation_distance, horizon, select, cap)``: of more than
    ``cap`` entering pairs only the ``cap`` most urgent (least ``h + min(hdot, 0) horizon``, ties
    in pair order, as the filter's stable sort) get their rows, in pair order: the filter keeps
    at most ``max_pair_rows`` rows of all kinds by that order, so no other pair's row could be
    kept (a point cloud's spheres enter by the hundred). Nor is such a pair solved where bounds
    show it: ``h`` lies between those bounds less the sphere's radius and the margin,
    ``h_low`` and ``h_high``, so the urgency lies between ``h_low - |u| horizon`` and ``h_high``; a pair
    with ``h_high <= activation`` enters, and one whose lower urgency bound exceeds the
    ``cap``-th least upper bound of those is counted as entered, not solved, and holds ``h_low +
    margin``. The least distance is still exact: where it is such a bound, that pair is solved.
    Shapes: J, dJ (6, nv);
    support (L, nv); centers, radii (L, 3); rotations (L, 3, 3); obstacles (K, 3) and (K,);
    buffers solved, distance (L, K), witness, normal (L, K, 3); rows jacobian (L K, nv), the
    rest (L K,). A pair's row: ``jacobian qddot >= lower``, with ``hddot = drift + jacobian qddot``.

    ``shared`` (:class:`SharedPairs`): where it is fresh,
    a link it holds (``shared.link[l] >= 0``) takes its pairs from it, the same solver's result,
    with no broad phase and no solve (its distances are then exact at every range).
    """
    margin, k, activation, horizon, select = params[0], params[1], params[2], params[3], params[4] > 0.5
    cap = int(params[5])
    L, K = centers.shape[0], obstacle_positions.shape[0]
    twists = np.zeros((L, 6))
    biases = np.zeros((L, 6))
    scratch = np.empty((4, 3))
    use_shared = shared.fresh[0]
    for l in range(L):
        masked_twist(J, dJ, v, support[l], twists[l], biases[l])
    # broad phase, once per pair: h's bounds and |u|, and the cap-th least upper urgency bound of
    # the pairs that surely enter (inf: no pair is left unsolved)
    threshold = np.inf
    h_low = np.empty((L, K))
    h_high = np.empty((L, K))
    speeds = np.empty((L, K))
    if select:
        upper = np.empty(L * K)
        sure = 0
        for l in range(L):
            if use_shared and shared.link[l] >= 0:
                continue
            twist = twists[l]
            wx, wy, wz = twist[3], twist[4], twist[5]
            reach = max(radii[l, 0], max(radii[l, 1], radii[l, 2]))
            for o in range(K):
                cx, cy, cz = obstacle_positions[o, 0], obstacle_positions[o, 1], obstacle_positions[o, 2]
                ux = obstacle_velocities[o, 0] - (twist[0] + wy * cz - wz * cy)
                uy = obstacle_velocities[o, 1] - (twist[1] + wz * cx - wx * cz)
                uz = obstacle_velocities[o, 2] - (twist[2] + wx * cy - wy * cx)
                speed = math.sqrt(ux * ux + uy * uy + uz * uz)
                ex, ey, ez = cx - centers[l, 0], cy - centers[l, 1], cz - centers[l, 2]
                # first the centre distance less the largest semi-axis: most far pairs end here
                low = math.sqrt(ex * ex + ey * ey + ez * ez) - reach - obstacle_radii[o] - margin
                if not (low > activation and low > speed * horizon):
                    low, high = sphere_centre_bounds(rotations[l], radii[l], centers[l], cx, cy, cz)
                    low -= obstacle_radii[o] + margin
                    h_high[l, o] = high - obstacle_radii[o] - margin
                    if h_high[l, o] <= activation:
                        upper[sure] = h_high[l, o]
                        sure += 1
                else:
                    h_high[l, o] = np.inf
                h_low[l, o], speeds[l, o] = low, speed
        if cap < L * K and sure >= cap:
            threshold = np.sort(upper[:sure])[cap - 1]
    bounded = np.zeros((L, K), dtype=np.bool_)  # holds h_low + margin, not its solve
    entered = 0  # the entering pairs: (h, hdot, link, obstacle) in the row buffers, in pair order
    skipped = 0
    for l in range(L):
        twist = twists[l]
        wx, wy, wz = twist[3], twist[4], twist[5]
        row = shared.link[l] if use_shared else -1
        for o in range(K):
            cx, cy, cz = obstacle_positions[o, 0], obstacle_positions[o, 1], obstacle_positions[o, 2]
            if row >= 0:  # the step's pass solved it
                solved[l, o], distance[l, o] = shared.solved[row, o], shared.distance[row, o]
                for i in range(3):
                    witness[l, o, i], normal[l, o, i] = shared.witness[row, o, i], shared.normal[row, o, i]
                if not solved[l, o]:
                    _push_out(radii, centers, obstacle_positions, obstacle_radii, l, o, distance, witness, normal)
            else:
                if select:  # a pair whose bounds keep it out costs no Newton solve
                    if h_low[l, o] > activation and h_low[l, o] > speeds[l, o] * horizon:  # |hdot| <= |u|
                        solved[l, o] = True
                        distance[l, o] = h_low[l, o] + margin  # a lower bound of the distance
                        continue
                    if h_high[l, o] <= activation and h_low[l, o] - speeds[l, o] * horizon > threshold:
                        solved[l, o], bounded[l, o] = True, True  # it enters, behind cap more urgent ones
                        distance[l, o] = h_low[l, o] + margin
                        skipped += 1
                        continue
                _solve_pair(radii, rotations, centers, obstacle_positions, obstacle_radii, iterations, l, o, scratch,
                            solved, distance, witness, normal)
            nx, ny, nz = normal[l, o, 0], normal[l, o, 1], normal[l, o, 2]
            # u = v_o - v(c), v(c) the velocity of the link point at c
            ux = obstacle_velocities[o, 0] - (twist[0] + wy * cz - wz * cy)
            uy = obstacle_velocities[o, 1] - (twist[1] + wz * cx - wx * cz)
            uz = obstacle_velocities[o, 2] - (twist[2] + wx * cy - wy * cx)
            h = distance[l, o] - margin
            hdot = nx * ux + ny * uy + nz * uz
            if select and not enters(h, hdot, activation, horizon):
                continue
            h_out[entered], hdot_out[entered], link_out[entered], obstacle_out[entered] = h, hdot, l, o
            entered += 1
    while skipped > 0:  # the least distance exact: solve a bound that is the least
        best_l, best_o, best = 0, 0, np.inf
        for l in range(L):
            for o in range(K):
                if distance[l, o] < best:
                    best_l, best_o, best = l, o, distance[l, o]
        if not bounded[best_l, best_o]:
            break
        bounded[best_l, best_o] = False
        _solve_pair(radii, rotations, centers, obstacle_positions, obstacle_radii, iterations, best_l, best_o, scratch,
                    solved, distance, witness, normal)
    keep = np.ones(entered, dtype=np.bool_)
    if entered > cap:  # only the cap most urgent can be kept (the filter's stable sort)
        urgency = np.empty(entered)
        for r in range(entered):
            urgency[r] = h_out[r] + min(hdot_out[r], 0.0) * horizon
        keep[:] = False
        keep[np.argsort(urgency, kind="mergesort")[:cap]] = True
    p_local = np.zeros(3)
    y_local = np.zeros(3)
    u_local = np.zeros(3)
    count = 0
    for r in range(entered):  # row count <= r: candidate r is read before its slot is written
        if not keep[r]:
            continue
        l, o, h, hdot = link_out[r], obstacle_out[r], h_out[r], hdot_out[r]
        twist, bias = twists[l], biases[l]
        wx, wy, wz = twist[3], twist[4], twist[5]
        cx, cy, cz = obstacle_positions[o, 0], obstacle_positions[o, 1], obstacle_positions[o, 2]
        nx, ny, nz = normal[l, o, 0], normal[l, o, 1], normal[l, o, 2]
        pvx = twist[0] + wy * cz - wz * cy
        pvy = twist[1] + wz * cx - wx * cz
        pvz = twist[2] + wx * cy - wy * cx
        ux, uy, uz = obstacle_velocities[o, 0] - pvx, obstacle_velocities[o, 1] - pvy, obstacle_velocities[o, 2] - pvz
        # drift acceleration of the link point at c: A_lin + A_ang x c + w x v(c)
        dx = bias[0] + bias[4] * cz - bias[5] * cy + wy * pvz - wz * pvy
        dy = bias[1] + bias[5] * cx - bias[3] * cz + wz * pvx - wx * pvz
        dz = bias[2] + bias[3] * cy - bias[4] * cx + wx * pvy - wy * pvx
        # curvature u^T H u in the ellipsoid's axes (geometry.distance.point_distance_hessian)
        curvature = 0.0
        if solved[l, o]:
            curvature = point_curvature(rotations[l], radii[l], centers[l], cx, cy, cz, witness[l, o], ux, uy, uz,
                                        p_local, y_local, u_local)
        # n . (a_o - drift - 2 w x u)
        cwx = wy * uz - wz * uy
        cwy = wz * ux - wx * uz
        cwz = wx * uy - wy * ux
        drift = curvature + (nx * (obstacle_accelerations[o, 0] - dx - 2.0 * cwx)
                             + ny * (obstacle_accelerations[o, 1] - dy - 2.0 * cwy)
                             + nz * (obstacle_accelerations[o, 2] - dz - 2.0 * cwz))
        # -n^T J_c: J_lin column plus J_ang column x c, on the link's supporting joints
        write_pair_row(J, support, l, o, count, nx, ny, nz, cx, cy, cz, h, hdot, drift, k, jacobian, lower,
                       h_out, hdot_out, drift_out, link_out, obstacle_out)
        count += 1
    return count, entered + skipped


@njit(cache=True, inline="always", error_model="numpy")
def _solve_pair(radii, rotations, centers, obstacle_positions, obstacle_radii, iterations, l, o, scratch, solved,
                distance, witness, normal):
    """Pair ``(l, o)``'s distance, witness and normal by the point solve (``polish_pair``), or
    :func:`_push_out` where it does not solve."""
    polish_pair(radii, rotations, centers, obstacle_positions, obstacle_radii, iterations, l, o, scratch, solved,
                distance, witness, normal)
    if not solved[l, o]:
        _push_out(radii, centers, obstacle_positions, obstacle_radii, l, o, distance, witness, normal)


@njit(cache=True, inline="always", error_model="numpy")
def _push_out(radii, centers, obstacle_positions, obstacle_radii, l, o, distance, witness, normal):
    """A sphere centre on the medial axis, deep inside link ``l``: pushed straight out from the
    centre, at the depth of the smallest semi-axis."""
    dx, dy, dz = (obstacle_positions[o, 0] - centers[l, 0], obstacle_positions[o, 1] - centers[l, 1],
                  obstacle_positions[o, 2] - centers[l, 2])
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if length > 0.0:
        normal[l, o, 0], normal[l, o, 1], normal[l, o, 2] = dx / length, dy / length, dz / length
    else:
        normal[l, o, 0], normal[l, o, 1], normal[l, o, 2] = 1.0, 0.0, 0.0
    distance[l, o] = -(min(radii[l, 0], min(radii[l, 1], radii[l, 2])) + obstacle_radii[o])
    for i in range(3):
        witness[l, o, i] = centers[l, i]


@njit(cache=True, inline="always", error_model="numpy")
def point_curvature(R, radii, center, cx, cy, cz, witness, ux, uy, uz, p_local, y_local, u_local):
    """``u^T H u``: the point ``c``'s distance Hessian to the ellipsoid (semi-axes ``radii``,
    world from axes ``R``, centre ``center``; nearest point ``witness``) along the relative
    velocity ``u``, in the ellipsoid's axes (:func:`collidability.geometry.distance.point_distance_hessian`);
    0 for a point within 1e-9 m of the surface. Work: ``p_local``, ``y_local``, ``u_local`` (3,)."""
    for i in range(3):
        p_local[i] = R[0, i] * (cx - center[0]) + R[1, i] * (cy - center[1]) + R[2, i] * (cz - center[2])
        y_local[i] = (R[0, i] * (witness[0] - center[0]) + R[1, i] * (witness[1] - center[1])
                      + R[2, i] * (witness[2] - center[2]))
        u_local[i] = R[0, i] * ux + R[1, i] * uy + R[2, i] * uz
    return distance_hessian_form(radii, p_local, y_local, u_local, u_local)


@njit(cache=True, inline="always", error_model="numpy")
def plane_kappa(R, radii, nx, ny, nz, wx, wy, wz):
    """``kappa = (u^T Sigma u - (n^T Sigma u)^2 / s^2) / s`` with ``u = n x w``, ``s^2 = n^T Sigma n``:
    the rate at which the ellipsoid's deepest point along the unit ``n`` slides as it turns at
    ``w`` (:mod:`collidability.control.half_space_barrier`); even in ``n``."""
    ux, uy, uz = ny * wz - nz * wy, nz * wx - nx * wz, nx * wy - ny * wx
    usu = 0.0
    nsu = 0.0
    s2 = 0.0
    for i in range(3):
        local = R[0, i] * nx + R[1, i] * ny + R[2, i] * nz
        ui = R[0, i] * ux + R[1, i] * uy + R[2, i] * uz
        a2 = radii[i] * radii[i]
        scaled = a2 * local
        s2 += local * scaled
        usu += a2 * ui * ui
        nsu += a2 * local * ui
    return (usu - nsu * nsu / s2) / math.sqrt(s2)


@njit(cache=True, inline="always", error_model="numpy")
def write_pair_row(J, support, link, obstacle, row, nx, ny, nz, px, py, pz, h, hdot, drift, gain, jacobian, lower,
                   h_out, hdot_out, drift_out, link_out, obstacle_out):
    """Row ``row`` of a link-obstacle pair: its Jacobian ``-n^T J_p`` at the link point ``p`` (the
    linear column plus the angular column x p, on the link's DoFs ``support[link]``) for the unit
    normal ``n`` from link to obstacle, its barrier bound (:func:`write_barrier_row`) and its pair."""
    pnx, pny, pnz = py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx  # p x n
    for j in range(J.shape[1]):
        if support[link, j] != 0.0:
            jacobian[row, j] = -(nx * J[0, j] + ny * J[1, j] + nz * J[2, j]
                                 + pnx * J[3, j] + pny * J[4, j] + pnz * J[5, j])
        else:
            jacobian[row, j] = 0.0
    write_barrier_row(row, h, hdot, drift, gain, lower, h_out, hdot_out, drift_out)
    link_out[row] = link
    obstacle_out[row] = obstacle


@njit(cache=True, inline="always", error_model="numpy")
def enters(h, hdot, activation, horizon):
    """Whether a row enters: ``h`` within ``activation``, or closing to 0 within ``horizon``
    (the compiled form of ``_safety_numpy.entering_mask``)."""
    return h <= activation or (hdot < 0.0 and h <= -hdot * horizon)


@njit(cache=True, inline="always", error_model="numpy")
def barrier_lower(h, hdot, drift, gain):
    """The bound of ``jacobian qddot >= lower`` for the exponential barrier ``hddot + 2 k hdot +
    k^2 h >= 0`` with ``hddot = drift + jacobian qddot``."""
    return -drift - 2.0 * gain * hdot - gain * gain * h


@njit(cache=True, inline="always", error_model="numpy")
def write_barrier_row(row, h, hdot, drift, gain, lower, h_out, hdot_out, drift_out):
    """Row ``row`` of the exponential barrier ``hddot + 2 k hdot + k^2 h >= 0`` with
    ``hddot = drift + jacobian qddot``: its bound ``jacobian qddot >= lower`` and its terms."""
    lower[row] = barrier_lower(h, hdot, drift, gain)
    h_out[row] = h
    hdot_out[row] = hdot
    drift_out[row] = drift


@njit(cache=True, error_model="numpy")
def point_kinematics(J, dJ, v, support, points, velocity, drift, jacobian):
    """For world points (P, 3) fixed to links with DoF masks ``support`` (P, nv): their velocity
    ``v_0 + w x p``, drift acceleration ``A_0 + A_w x p + w x v(p)`` at ``qddot = 0`` (with
    ``A = dJ v`` on the masked DoFs) and Jacobian ``J_lin + J_ang x p`` (P, 3, nv), world frame.
    Reference: ``collidability.reference.safety.point_kinematics``."""
    P, nv = points.shape[0], J.shape[1]
    twist = np.zeros(6)
    bias = np.zeros(6)
    for p in range(P):
        masked_twist(J, dJ, v, support[p], twist, bias)
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        wx, wy, wz = twist[3], twist[4], twist[5]
        vx = twist[0] + wy * pz - wz * py
        vy = twist[1] + wz * px - wx * pz
        vz = twist[2] + wx * py - wy * px
        velocity[p, 0], velocity[p, 1], velocity[p, 2] = vx, vy, vz
        drift[p, 0] = bias[0] + bias[4] * pz - bias[5] * py + wy * vz - wz * vy
        drift[p, 1] = bias[1] + bias[5] * px - bias[3] * pz + wz * vx - wx * vz
        drift[p, 2] = bias[2] + bias[3] * py - bias[4] * px + wx * vy - wy * vx
        for j in range(nv):
            m = support[p, j]
            jacobian[p, 0, j] = m * (J[0, j] + J[4, j] * pz - J[5, j] * py)
            jacobian[p, 1, j] = m * (J[1, j] + J[5, j] * px - J[3, j] * pz)
            jacobian[p, 2, j] = m * (J[2, j] + J[3, j] * py - J[4, j] * px)


@njit(cache=True, error_model="numpy")
def point_bound_rows(J, dJ, v, poses, points, gain, activation, horizon, out_jacobian, out_lower, out_h, out_hdot,
                     out_weight, out_kind):
    """The rows of compiled point bounds (:class:`~collidability.control.barriers.PointBounds`)
    that enter, written into the first E rows of the ``out_*`` arrays; returns E.

    ``points = (joint (B,), local (B, 3), mask (B, nv), row_point (R,), axis (R,), sign (R,),
    bound (R,), margin (R,), weight (R,), kind (R,), position (B, 3), velocity (B, 3), drift (B, 3),
    jacobian (B, 3, nv))``: B points, each fixed to a joint's frame, and R bounds on them; the
    last four are work arrays. A row is ``h = sign (p[axis] - bound) - margin``, entering as
    ``entering_mask`` says (within ``activation``, or closing to 0 within ``horizon``), with
    ``lower = -sign drift[axis] - 2 gain hdot - gain^2 h`` and ``jacobian = sign J_p[axis]``:
    ``PointBounds.rows``, the reference (``tests/test_barriers.py``)."""
    point_joint, local, mask, row_point, axis, sign, bound, margin, weight, kind, position, velocity, drift, \
        jacobian = points
    nv = v.shape[0]
    for b in range(point_joint.shape[0]):
        pose = poses[point_joint[b]]
        for i in range(3):
            position[b, i] = pose[i, 0] * local[b, 0] + pose[i, 1] * local[b, 1] + pose[i, 2] * local[b, 2] + pose[i, 3]
    point_kinematics(J, dJ, v, mask, position, velocity, drift, jacobian)
    E = 0
    for r in range(row_point.shape[0]):
        b, a, s = row_point[r], axis[r], sign[r]
        h = s * (position[b, a] - bound[r]) - margin[r]
        hdot = s * velocity[b, a]
        if not enters(h, hdot, activation, horizon):
            continue
        out_lower[E] = barrier_lower(h, hdot, s * drift[b, a], gain)
        out_h[E], out_hdot[E], out_weight[E], out_kind[E] = h, hdot, weight[r], kind[r]
        for j in range(nv):
            out_jacobian[E, j] = s * jacobian[b, a, j]
        E += 1
    return E


@njit(cache=True, error_model="numpy")
def separating_axis_bounds(centers, rotations, radii, first, second, out):
    """``out[p]``: the ellipsoids' gap along the line of their centres, a lower bound of their
    distance (reference: ``collidability.reference.safety.self_collision_lower_bounds``)."""
    for p in range(first.shape[0]):
        a, b = first[p], second[p]
        dx, dy, dz = centers[b, 0] - centers[a, 0], centers[b, 1] - centers[a, 1], centers[b, 2] - centers[a, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length > 0.0:
            dx, dy, dz = dx / length, dy / length, dz / length
        ea = 0.0
        eb = 0.0
        for i in range(3):
            pa = (rotations[a, 0, i] * dx + rotations[a, 1, i] * dy + rotations[a, 2, i] * dz) * radii[a, i]
            pb = (rotations[b, 0, i] * dx + rotations[b, 1, i] * dy + rotations[b, 2, i] * dz) * radii[b, i]
            ea += pa * pa
            eb += pb * pb
        out[p] = length - math.sqrt(ea) - math.sqrt(eb)


@njit(cache=True, error_model="numpy")
def pair_rates(twists, first, second, witness_a, witness_b, normal, out):
    """``out[p] = n . (v_b(p_b) - v_a(p_a))`` with ``v(x) = v_0 + w x x`` from (L, 6) world twists."""
    for p in range(first.shape[0]):
        a, b = first[p], second[p]
        acc = 0.0
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            va = twists[a, i] + twists[a, 3 + j] * witness_a[p, k] - twists[a, 3 + k] * witness_a[p, j]
            vb = twists[b, i] + twists[b, 3 + j] * witness_b[p, k] - twists[b, 3 + k] * witness_b[p, j]
            acc += normal[p, i] * (vb - va)
        out[p] = acc


@njit(cache=True, error_model="numpy")
def half_space_barrier_rows(J, dJ, v, support, centers, rotations, radii, normals, offsets, plane_velocities,
                            plane_accelerations, params, start, jacobian, lower, h_out, hdot_out, drift_out, link_out,
                            obstacle_out, least):
    """The rows of the (moving link, half-space) pairs that enter, written from row ``start``;
    returns the row count after them, and ``least[0]`` the least such distance [m].

    The loop form of :func:`collidability.control.half_space_barrier.half_space_rows` (its
    docstring has the derivation): ``h = n . p - b - margin`` at the deepest point ``p``,
    ``hdot = n . (v(p) - v_o)``, ``hddot = n . a(p) - kappa - n . a_o``. ``params`` as
    :func:`obstacle_barrier_rows`'; ``obstacle_out`` gets the half-space's index in its block."""
    margin, k, activation, horizon, select = params[0], params[1], params[2], params[3], params[4] > 0.5
    L, K = centers.shape[0], offsets.shape[0]
    twist = np.zeros(6)
    bias = np.zeros(6)
    local = np.zeros(3)
    count = start
    least[0] = math.inf
    for l in range(L):
        masked_twist(J, dJ, v, support[l], twist, bias)
        wx, wy, wz = twist[3], twist[4], twist[5]
        R = rotations[l]
        for o in range(K):
            nx, ny, nz = normals[o, 0], normals[o, 1], normals[o, 2]
            s2 = 0.0
            r0 = r1 = r2 = 0.0
            for i in range(3):
                local[i] = R[0, i] * nx + R[1, i] * ny + R[2, i] * nz  # R^T n
                scaled = radii[l, i] * radii[l, i] * local[i]
                s2 += local[i] * scaled
                r0 += R[0, i] * scaled
                r1 += R[1, i] * scaled
                r2 += R[2, i] * scaled
            s = math.sqrt(s2)
            px, py, pz = centers[l, 0] - r0 / s, centers[l, 1] - r1 / s, centers[l, 2] - r2 / s
            d = nx * px + ny * py + nz * pz - offsets[o]
            least[0] = min(least[0], d)
            h = d - margin
            pvx, pvy, pvz = point_velocity(twist, px, py, pz)
            hdot = (nx * (pvx - plane_velocities[o, 0]) + ny * (pvy - plane_velocities[o, 1])
                    + nz * (pvz - plane_velocities[o, 2]))
            if select and not enters(h, hdot, activation, horizon):
                continue
            ax, ay, az = point_drift(twist, bias, px, py, pz, pvx, pvy, pvz)
            kappa = plane_kappa(R, radii[l], nx, ny, nz, wx, wy, wz)
            drift = (nx * (ax - plane_accelerations[o, 0]) + ny * (ay - plane_accelerations[o, 1])
                     + nz * (az - plane_accelerations[o, 2])) - kappa
            write_pair_row(J, support, l, o, count, -nx, -ny, -nz, px, py, pz, h, hdot, drift, k, jacobian, lower,
                           h_out, hdot_out, drift_out, link_out, obstacle_out)  # from link to obstacle: -n
            count += 1
    return count


@njit(cache=True, inline="always", error_model="numpy")
def _sigma_times(R, radii, x0, x1, x2):
    """``Sigma x = R diag(a^2) R^T x`` (world)."""
    l0 = radii[0] * radii[0] * (R[0, 0] * x0 + R[1, 0] * x1 + R[2, 0] * x2)
    l1 = radii[1] * radii[1] * (R[0, 1] * x0 + R[1, 1] * x1 + R[2, 1] * x2)
    l2 = radii[2] * radii[2] * (R[0, 2] * x0 + R[1, 2] * x1 + R[2, 2] * x2)
    return (R[0, 0] * l0 + R[0, 1] * l1 + R[0, 2] * l2, R[1, 0] * l0 + R[1, 1] * l1 + R[1, 2] * l2,
            R[2, 0] * l0 + R[2, 1] * l1 + R[2, 2] * l2)


@njit(cache=True, inline="always", error_model="numpy")
def line_turning(R, radii, nx, ny, nz, ex, ey, ez, rx, ry, rz, wx, wy, wz, line_distance):
    """The line feature's extra curvature ``g_theta_t^2 / (d_line + rho)`` (>= 0), world frame:
    :func:`collidability.control.primitive_barrier.primitive_rows` derives it. ``n`` the unit
    normal from ellipsoid to line, ``e`` the line's direction, ``r = v_o - v(c)`` the line's
    velocity relative to the link point at the ellipsoid's centre, ``w`` the link's angular
    velocity, ``line_distance`` the line's distance (before a capsule's radius)."""
    mx, my, mz = ey * nz - ez * ny, ez * nx - ex * nz, ex * ny - ey * nx  # e x n: dn/dtheta
    snx, sny, snz = _sigma_times(R, radii, nx, ny, nz)
    smx, smy, smz = _sigma_times(R, radii, mx, my, mz)
    s2 = nx * snx + ny * sny + nz * snz
    s = math.sqrt(s2)
    msn = mx * snx + my * sny + mz * snz
    rho = (mx * smx + my * smy + mz * smz - msn * msn / s2) / s
    ax, ay, az = wy * snz - wz * sny, wz * snx - wx * snz, wx * sny - wy * snx  # w x Sigma n
    bx, by, bz = wy * nz - wz * ny, wz * nx - wx * nz, wx * ny - wy * nx  # w x n
    g = (mx * rx + my * ry + mz * rz - (mx * ax + my * ay + mz * az - (smx * bx + smy * by + smz * bz)) / s
         + msn * (nx * ax + ny * ay + nz * az) / (s2 * s))
    return g * g / (line_distance + rho)


@njit(cache=True, inline="always", error_model="numpy")
def circle_sliding(R, radii, nx, ny, nz, sx, sy, sz, ex, ey, ez, ux, uy, uz, wx, wy, wz, p_local, y_local, u_local,
                   t_local):
    """The circle feature's term ``g_phi_t^2 / g_phi_phi`` (>= 0), world frame, taken off the
    point rows' ``hddot`` at the circle's witness: the witness slides along the circle
    (:func:`collidability.control.primitive_barrier.primitive_rows` derives it). ``n`` the unit
    normal from ellipsoid to circle, ``s`` the witness less the circle's centre, ``e`` the
    circle's normal, ``u`` the witness's velocity relative to the link point there, ``w`` the
    link's angular velocity relative to the shape; ``p_local``, ``y_local`` the witness and the
    link's nearest point in the ellipsoid's axes (as :func:`point_curvature` left them)."""
    tx, ty, tz = ey * sz - ez * sy, ez * sx - ex * sz, ex * sy - ey * sx  # e x s: d x / d phi
    for i in range(3):
        t_local[i] = R[0, i] * tx + R[1, i] * ty + R[2, i] * tz
    curvature = distance_hessian_form(radii, p_local, y_local, t_local, t_local) - (nx * sx + ny * sy + nz * sz)
    if not curvature > 0.0:  # not a strict minimum along the circle (a measure-zero case): no term
        return 0.0
    cx, cy, cz = wy * tz - wz * ty, wz * tx - wx * tz, wx * ty - wy * tx  # w x t
    rate = distance_hessian_form(radii, p_local, y_local, t_local, u_local) - (nx * cx + ny * cy + nz * cz)
    return rate * rate / curvature


@njit(cache=True, inline="always", error_model="numpy")
def _fill_sigma(R, radii, sigma):
    """``sigma = R diag(radii^2) R^T`` (3, 3): an ellipsoid's matrix, world frame."""
    for i in range(3):
        for j in range(3):
            sigma[i, j] = (R[i, 0] * radii[0] * radii[0] * R[j, 0] + R[i, 1] * radii[1] * radii[1] * R[j, 1]
                           + R[i, 2] * radii[2] * radii[2] * R[j, 2])


@njit(cache=True, inline="always", error_model="numpy")
def surface_sliding(R, radii, F, b, nx, ny, nz, d, ux, uy, uz, wx, wy, wz, sigma_a, sigma_b):
    """The surface feature's term ``g^T K^-1 g`` (>= 0), world frame, added to the plane rows'
    ``hddot`` at the normal ``n``: the normal turns as the two ellipsoids' witnesses slide
    (:func:`collidability.control.primitive_barrier.primitive_rows` derives it). ``g = P u + Hs_A
    (w x n)``, ``K = P (Hs_A + Hs_B + d I) P`` on the plane normal to ``n``
    (:func:`~collidability.geometry._primitive_kernel.support_curvature`; ``Hs_A`` the link's, axes
    ``R``, semi-axes ``radii``; ``Hs_B`` the obstacle's, axes ``F``, ``b``), ``u`` the obstacle's
    point velocity less the link's at the link witness, ``w`` the link's angular velocity relative
    to the obstacle. Work: ``sigma_a``, ``sigma_b`` (3, 3)."""
    _fill_sigma(R, radii, sigma_a)
    _fill_sigma(F, b, sigma_b)
    sa0, sa1, sa2 = _sigma_times(R, radii, nx, ny, nz)
    sb0, sb1, sb2 = _sigma_times(F, b, nx, ny, nz)
    sa, sb = math.sqrt(nx * sa0 + ny * sa1 + nz * sa2), math.sqrt(nx * sb0 + ny * sb1 + nz * sb2)
    t0, t1, t2, r0, r1, r2 = tangent_basis(nx, ny, nz)  # t and n x t span the plane normal to n
    mx, my, mz = wy * nz - wz * ny, wz * nx - wx * nz, wx * ny - wy * nx  # w x n
    g1 = t0 * ux + t1 * uy + t2 * uz + hessian_form(sigma_a, sa, sa0, sa1, sa2, t0, t1, t2, mx, my, mz)
    g2 = r0 * ux + r1 * uy + r2 * uz + hessian_form(sigma_a, sa, sa0, sa1, sa2, r0, r1, r2, mx, my, mz)
    k11, k12, k22 = support_curvature(sigma_a, sa, sa0, sa1, sa2, sigma_b, sb, sb0, sb1, sb2, t0, t1, t2, r0, r1, r2, d)
    det = k11 * k22 - k12 * k12
    if not det > 0.0:
        return 0.0
    return (k22 * g1 * g1 - 2.0 * k12 * g1 * g2 + k11 * g2 * g2) / det


@njit(cache=True, error_model="numpy")
def primitive_barrier_rows(J, dJ, v, support, centers, rotations, radii, kinds, sizes, positions, frames, velocities,
                           accelerations, bounding, spins, params, iterations, start, jacobian, lower, h_out, hdot_out,
                           drift_out, link_out, obstacle_out, least, shared):
    """The rows of the (moving link, box or capsule) pairs that enter, written from row
    ``start``; returns the row count after them, and ``least[0]`` the least distance [m] (a
    pair the broad phase keeps out counts with its lower bound).

    The loop form of :func:`collidability.control.primitive_barrier.primitive_rows` (its
    docstring has the derivation). The pairs its broad phase keeps are solved in one call of
    :func:`collidability.geometry._primitive_kernel.wanted_primitive_pairs`; a pair's witness feature picks
    the row: a plane's as the half-space rows, a point's as the sphere rows, a line's with its
    turning term, an ellipsoid's surface as a plane's with its sliding term. A turning shape (``spins``: its angular velocity ``W``, constant) is read in its
    own frame, where it is still: the link's twist relative to it (``w - W``, the point velocity
    ``v(x) - v_o - W x (x - x_o)``) and its relative drift (less ``W x (W x (x - x_o))`` and the
    Coriolis ``2 W x`` relative velocity) enter the same formulas (the numpy reference's
    docstring). With ``select``, a broad phase first bounds each pair: the centre distance less
    the link's largest semi-axis and the shape's bounding radius bounds ``d``, and ``|v_o - v(c)|
    + |w| a_max + |W| r_o`` bounds ``|hdot|``. ``params`` as :func:`obstacle_barrier_rows`';
    ``obstacle_out`` gets the primitive's index in its block. Where ``shared`` is fresh, a link it
    holds takes each pair's record from its ``records`` (:func:`obstacle_barrier_rows`)."""
    margin, k, activation, horizon, select = params[0], params[1], params[2], params[3], params[4] > 0.5
    L, K = centers.shape[0], kinds.shape[0]
    twists = np.zeros((L, 6))
    biases = np.zeros((L, 6))
    sigma_a, sigma_b = np.empty((3, 3)), np.empty((3, 3))  # the surface rows' ellipsoids, world frame
    p_local, y_local, u_local, witness, t_local = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    count = start
    least[0] = math.inf
    use_shared = shared.fresh[0]
    # the broad phase first, then one solve of the pairs it keeps (the pair's one compiled copy)
    wanted = np.zeros((L, K), dtype=np.bool_)
    for l in range(L):
        twist = twists[l]
        masked_twist(J, dJ, v, support[l], twist, biases[l])
        if use_shared and shared.link[l] >= 0:
            continue  # the step's pass solved its pairs
        wx, wy, wz = twist[3], twist[4], twist[5]
        reach = max(radii[l, 0], max(radii[l, 1], radii[l, 2]))
        cx, cy, cz = centers[l, 0], centers[l, 1], centers[l, 2]
        vcx = twist[0] + wy * cz - wz * cy  # the link point at the centre
        vcy = twist[1] + wz * cx - wx * cz
        vcz = twist[2] + wx * cy - wy * cx
        spin = math.sqrt(wx * wx + wy * wy + wz * wz)
        for o in range(K):
            if select:
                Wx, Wy, Wz = spins[o, 0], spins[o, 1], spins[o, 2]  # the shape's angular velocity
                ex, ey, ez = positions[o, 0] - cx, positions[o, 1] - cy, positions[o, 2] - cz
                bound = math.sqrt(ex * ex + ey * ey + ez * ez) - reach - bounding[o] - margin
                if bound > activation:
                    ux, uy, uz = velocities[o, 0] - vcx, velocities[o, 1] - vcy, velocities[o, 2] - vcz
                    turn = math.sqrt(Wx * Wx + Wy * Wy + Wz * Wz) * bounding[o]
                    if bound > (math.sqrt(ux * ux + uy * uy + uz * uz) + spin * reach + turn) * horizon:
                        least[0] = min(least[0], bound + margin)
                        continue
            wanted[l, o] = True
    records = np.empty((L, K, PAIR_SIZE))
    wanted_primitive_pairs(centers, rotations, radii, np.ones(L, dtype=np.int64), kinds, sizes, positions, frames,
                           iterations, wanted, records)
    for l in range(L):
        twist, bias = twists[l], biases[l]  # the first pass's
        wx, wy, wz = twist[3], twist[4], twist[5]
        R = rotations[l]
        cx, cy, cz = centers[l, 0], centers[l, 1], centers[l, 2]
        vcx = twist[0] + wy * cz - wz * cy  # the link point at the centre
        vcy = twist[1] + wz * cx - wx * cz
        vcz = twist[2] + wx * cy - wy * cx
        row = shared.link[l] if use_shared else -1
        for o in range(K):
            Wx, Wy, Wz = spins[o, 0], spins[o, 1], spins[o, 2]  # the shape's angular velocity
            if row >= 0:  # the step's pass solved it
                rec = shared.records[row, o]
            elif wanted[l, o]:
                rec = records[l, o]
            else:
                continue
            d = rec[DISTANCE]
            least[0] = min(least[0], d)
            feature = int(rec[FEATURE])
            nx, ny, nz = rec[NORMAL], rec[NORMAL + 1], rec[NORMAL + 2]
            if feature == POINT:  # the rows of a sphere at the feature point: the link point there
                px, py, pz = rec[FEATURE_POINT], rec[FEATURE_POINT + 1], rec[FEATURE_POINT + 2]
            elif feature == CIRCLE:  # the same at the circle's witness, which slides along it
                px, py, pz = rec[WITNESS] + d * nx, rec[WITNESS + 1] + d * ny, rec[WITNESS + 2] + d * nz
            else:
                px, py, pz = rec[WITNESS], rec[WITNESS + 1], rec[WITNESS + 2]
            pvx, pvy, pvz = point_velocity(twist, px, py, pz)
            rx, ry, rz = px - positions[o, 0], py - positions[o, 1], pz - positions[o, 2]  # from the shape's origin
            ux = velocities[o, 0] + Wy * rz - Wz * ry - pvx  # the shape's point velocity there, less the link's
            uy = velocities[o, 1] + Wz * rx - Wx * rz - pvy
            uz = velocities[o, 2] + Wx * ry - Wy * rx - pvz
            h = d - margin
            hdot = nx * ux + ny * uy + nz * uz
            if select and not enters(h, hdot, activation, horizon):
                continue
            ax, ay, az = point_drift(twist, bias, px, py, pz, pvx, pvy, pvz)
            # the link's drift relative to the turning frame, negated: a_o + W x (W x r) + 2 W x u_rel - a(p),
            # with u_rel = -u the link's velocity relative to it (all zero for a shape that does not turn)
            cx0, cy0, cz0 = Wy * rz - Wz * ry, Wz * rx - Wx * rz, Wx * ry - Wy * rx  # W x r
            ox = accelerations[o, 0] + (Wy * cz0 - Wz * cy0) - 2.0 * (Wy * uz - Wz * uy) - ax
            oy = accelerations[o, 1] + (Wz * cx0 - Wx * cz0) - 2.0 * (Wz * ux - Wx * uz) - ay
            oz = accelerations[o, 2] + (Wx * cy0 - Wy * cx0) - 2.0 * (Wx * uy - Wy * ux) - az
            rwx, rwy, rwz = wx - Wx, wy - Wy, wz - Wz  # the link's angular velocity relative to the shape
            if feature == POINT or feature == CIRCLE:
                for i in range(3):
                    witness[i] = rec[WITNESS + i]
                cwx, cwy, cwz = rwy * uz - rwz * uy, rwz * ux - rwx * uz, rwx * uy - rwy * ux
                drift = (point_curvature(R, radii[l], centers[l], px, py, pz, witness, ux, uy, uz, p_local, y_local,
                                         u_local)
                         + nx * (ox - 2.0 * cwx) + ny * (oy - 2.0 * cwy) + nz * (oz - 2.0 * cwz))
                if feature == CIRCLE:
                    drift -= circle_sliding(R, radii[l], nx, ny, nz, px - rec[FEATURE_POINT], py - rec[FEATURE_POINT + 1],
                                            pz - rec[FEATURE_POINT + 2], rec[FEATURE_AXIS], rec[FEATURE_AXIS + 1],
                                            rec[FEATURE_AXIS + 2], ux, uy, uz, rwx, rwy, rwz, p_local, y_local,
                                            u_local, t_local)
            else:
                drift = nx * ox + ny * oy + nz * oz - plane_kappa(R, radii[l], nx, ny, nz, rwx, rwy, rwz)
                if feature == SURFACE:
                    drift += surface_sliding(R, radii[l], frames[o], sizes[o], nx, ny, nz, d, ux, uy, uz, rwx, rwy,
                                             rwz, sigma_a, sigma_b)
                if feature == LINE:
                    qx, qy, qz = cx - positions[o, 0], cy - positions[o, 1], cz - positions[o, 2]
                    drift += line_turning(R, radii[l], nx, ny, nz, rec[FEATURE_AXIS], rec[FEATURE_AXIS + 1],
                                          rec[FEATURE_AXIS + 2], velocities[o, 0] + Wy * qz - Wz * qy - vcx,
                                          velocities[o, 1] + Wz * qx - Wx * qz - vcy,
                                          velocities[o, 2] + Wx * qy - Wy * qx - vcz, rwx, rwy, rwz,
                                          d + rec[FEATURE_RADIUS])
            write_pair_row(J, support, l, o, count, nx, ny, nz, px, py, pz, h, hdot, drift, k, jacobian, lower,
                           h_out, hdot_out, drift_out, link_out, obstacle_out)
            count += 1
    return count
