"""The safety filter's whole step, compiled: rows, selection, the transparency test, the QP and
its lexicographic solve, and the record (:meth:`collidability.control.safety.SafetyFilter.filter`
states the problem).

:func:`filter_step` is what every driver runs: ``SafetyFilter.filter`` (so
``ReactiveController.compute``) and the simulator's compiled loop
(:func:`collidability._loop_kernel.run_steps`). The link-obstacle rows are
:func:`~collidability.control._safety_kernel.obstacle_barrier_rows`; the link-link rows
(:func:`self_barrier_rows`) take their distances from
:func:`~collidability.geometry._distance_kernel.ellipsoid_pair_distance` in every path; the QP is
:func:`~collidability.control._qp_kernel.solve_qp`. The Python reference of the same step is the
filter with ``solver: quadprog`` or ``proxsuite`` (coal's link-link distances and
:class:`~collidability.control.safety_qp.SlotQP`); ``tests/test_filter_kernel.py`` holds the two
together.

Per call it allocates its small work arrays (the selected rows, the joint interval, the slack
caps, the second QP of the lexicographic solve); the rows' and the QP's own buffers are the
caller's (:meth:`SafetyFilter.kernel_bundles`).

The QP's time is the process's CPU time around the solves (libc's ``clock``, whose unit is
1 us on POSIX; numba has no wall clock): on the one thread that runs it, its wall time but for
preemption.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types

from .._kinematics_kernel import place_points
from ..engines._chain_kernel import integrate_configuration, joint_placements
from ..geometry._distance_kernel import ellipsoid_pair_distance
from ._qp_kernel import SOLVED, solve_qp
from ._safety_kernel import (
    SharedPairs,
    half_space_barrier_rows,
    obstacle_barrier_rows,
    point_bound_rows,
    primitive_barrier_rows,
    separating_axis_bounds,
    write_barrier_row,
)
from .barriers import OBSTACLE_KIND, POSITION_KIND, SELF_KIND, SPEED_KIND, TASK_KIND, TORQUE_KIND
from .safety_qp import ACTIVE_TOLERANCE, CAP_MARGIN, INFINITE_BOUND, SLACK_CURVATURE
from .safety_settings import RECORD_SLOTS, SLACK_TOLERANCE

TRANSPARENT, FILTERED, NEEDS_PYTHON = 0, 1, 2  # what filter_step returns
# the record's slots: SafetyRecord's scalar fields, in their order (RECORD_SLOTS)
INTERVENED, INFEASIBLE, SOLVER_FAILED, MAX_SLACK, TASK_SLACK, PAIR_ROWS, DROPPED_ROWS, MIN_OBSTACLE_DISTANCE, \
    MIN_SELF_DISTANCE, SOLVE_TIME_US = (RECORD_SLOTS.index(name) for name in (
        "intervened", "infeasible", "solver_failed", "max_slack", "task_slack", "pair_rows", "dropped_rows",
        "min_obstacle_distance", "min_self_distance", "solve_time_us"))
RECORD_SIZE = len(RECORD_SLOTS)
PARAMS_SIZE = 16  # SafetyFilter.kernel_params' length; the QP's constants are the Python QP's (safety_qp)
NEWTON_ITERATIONS_PARAM = 15  # its slot of the pair solver's iterations


class FilterLinks(NamedTuple):
    """The filter's links (owner: :class:`~collidability.control.safety.SafetyFilter`): the L
    links with an ellipsoid, and the Lm of them that move."""

    joints: np.ndarray  # (L,) int64, each link's joint
    center_joint: np.ndarray  # (L, 3) the ellipsoid's centre in its joint's frame [m]
    rotation_joint: np.ndarray  # (L, 3, 3) joint frame from the ellipsoid's axes
    radii: np.ndarray  # (L, 3) semi-axes [m]
    support: np.ndarray  # (L, nv) 0/1, the DoFs that move each link
    moving: np.ndarray  # (Lm,) int64, the moving links' indices into the L
    moving_support: np.ndarray  # (Lm, nv)
    moving_radii: np.ndarray  # (Lm, 3) [m]


class JointLimits(NamedTuple):
    """The joint rows' bounds (:class:`~collidability.control.safety.FilterConstants`), per DoF."""

    position_limited: np.ndarray  # (nv,) bool
    q_min: np.ndarray  # (nv,) [rad or m]
    q_max: np.ndarray
    v_max: np.ndarray  # (nv,) [rad/s or m/s]
    idx_q: np.ndarray  # (nv,) int64, each DoF's index into q
    torque_limits: np.ndarray  # (nv,) [N m or N]


class SelfPairs(NamedTuple):
    """The checked link-link pairs, as indices into :class:`FilterLinks`."""

    first: np.ndarray  # (P,) int64
    second: np.ndarray  # (P,) int64


class PointBoundArrays(NamedTuple):
    """B points fixed to joint frames and R bounds on them
    (:func:`~collidability.control._safety_kernel.point_bound_rows`); the last four are work arrays."""

    joint: np.ndarray  # (B,) int64
    local: np.ndarray  # (B, 3) the point in its joint's frame [m]
    mask: np.ndarray  # (B, nv) 0/1
    row_point: np.ndarray  # (R,) int64, the bound's point
    axis: np.ndarray  # (R,) int64, 0-2: the world axis it bounds
    sign: np.ndarray  # (R,) +1 a lower bound, -1 an upper one
    bound: np.ndarray  # (R,) [m]
    margin: np.ndarray  # (R,) [m]
    weight: np.ndarray  # (R,) the slack's weight
    kind: np.ndarray  # (R,) int64, the row kind's index
    position: np.ndarray  # (B, 3) world [m]
    velocity: np.ndarray  # (B, 3) world [m/s]
    drift: np.ndarray  # (B, 3) world [m/s^2]
    jacobian: np.ndarray  # (B, 3, nv)

    @staticmethod
    def empty(nv: int) -> PointBoundArrays:
        """No point bound, for ``nv`` DoFs."""
        return PointBoundArrays(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, nv)), np.zeros(0, np.int64),
                                np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0),
                                np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                                np.zeros((0, 3, nv)))


class UserRows(NamedTuple):
    """A user's barrier rows at this step, E of them (:meth:`SafetyFilter.user_rows`), stacked
    after the link-link rows; where ``points`` holds bounds, the compiled step computes those
    rows itself into these arrays."""

    jacobian: np.ndarray  # (E, nv)
    lower: np.ndarray  # (E,)
    h: np.ndarray  # (E,)
    hdot: np.ndarray  # (E,)
    weight: np.ndarray  # (E,)
    kind: np.ndarray  # (E,) int64
    points: PointBoundArrays

    @staticmethod
    def empty(nv: int) -> UserRows:
        """No row and no point bound, for ``nv`` DoFs."""
        return UserRows(np.zeros((0, nv)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64),
                        PointBoundArrays.empty(nv))


class FilterChain(NamedTuple):
    """The compiled chain (:mod:`collidability.engines._chain_kernel`), for the link-link drift."""

    model_int: np.ndarray
    model_float: np.ndarray
    work: np.ndarray


class FilterRows(NamedTuple):
    """Work arrays: the links placed, the link-sphere pairs (Lm, K), and the stacked rows (P:
    ``Lm (K + K_h + K_p)`` obstacle rows, then the link-link pairs')."""

    centers: np.ndarray  # (L, 3) world [m]
    rotations: np.ndarray  # (L, 3, 3) world from the ellipsoid's axes
    moving_centers: np.ndarray  # (Lm, 3)
    moving_rotations: np.ndarray  # (Lm, 3, 3)
    solved: np.ndarray  # (Lm, K) bool
    distance: np.ndarray  # (Lm, K) [m]
    witness: np.ndarray  # (Lm, K, 3) the link's witness point, world [m]
    normal: np.ndarray  # (Lm, K, 3) unit, link to obstacle, world
    jacobian: np.ndarray  # (P, nv)
    lower: np.ndarray  # (P,)
    h: np.ndarray  # (P,)
    hdot: np.ndarray  # (P,)
    drift: np.ndarray  # (P,)
    link: np.ndarray  # (P,) int64
    obstacle: np.ndarray  # (P,) int64
    kind: np.ndarray  # (P,) int64

    @staticmethod
    def zeros(L: int, Lm: int, K: int, P: int, nv: int) -> FilterRows:
        """The arrays for these counts, zero."""
        return FilterRows(np.zeros((L, 3)), np.zeros((L, 3, 3)), np.zeros((Lm, 3)), np.zeros((Lm, 3, 3)),
                          np.zeros((Lm, K), np.bool_), np.zeros((Lm, K)), np.zeros((Lm, K, 3)), np.zeros((Lm, K, 3)),
                          np.zeros((P, nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P, np.int64),
                          np.zeros(P, np.int64), np.zeros(P, np.int64))


class QPBuffers(NamedTuple):
    """The last QP solved, in :func:`~collidability.control._qp_kernel.solve_qp`'s form
    (:meth:`SafetyFilter.qp_problem` reads it): ``min 1/2 x^T H x + g^T x``, ``l <= C x <= u``."""

    H: np.ndarray  # (n, n)
    g: np.ndarray  # (n,)
    C: np.ndarray  # (n_in, n)
    l: np.ndarray  # noqa: E741  (n_in,)
    u: np.ndarray  # (n_in,)
    x: np.ndarray  # (n,) the solution
    z: np.ndarray  # (n_in,) the multipliers
    sizes: np.ndarray  # (2,) int64: n, n_in of the last solve

    @staticmethod
    def zeros(n: int, n_in: int) -> QPBuffers:
        """The buffers for up to ``n`` variables and ``n_in`` constraints, zero."""
        return QPBuffers(np.zeros((n, n)), np.zeros(n), np.zeros((n_in, n)), np.zeros(n_in), np.zeros(n_in),
                         np.zeros(n), np.zeros(n_in), np.zeros(2, np.int64))


class FilterBundles(NamedTuple):
    """Everything :func:`filter_step` reads and writes but the state and the scene
    (:meth:`SafetyFilter.kernel_bundles`); the compiled loop's ``safety`` bundle."""

    links: FilterLinks
    joints: JointLimits
    pairs: SelfPairs
    user: UserRows
    chain: FilterChain
    params: np.ndarray  # SafetyFilter.kernel_params
    rows: FilterRows
    qp: QPBuffers
    record: np.ndarray  # (RECORD_SIZE,) the record's scalars, at RECORD_SLOTS' indices
    active_rows: np.ndarray  # (R,) int64, binding rows per kind
    filtered: np.ndarray  # (nv,) the filtered torque
    shared: SharedPairs  # the step's pass, where the compiled step shares it (SharedPairs.none: not)

    def reading(self, shared: SharedPairs) -> FilterBundles:
        """The same bundles, their rows reading the step's pass ``shared``."""
        return self._replace(shared=shared)

    @staticmethod
    def empty(kinds: int, params: int) -> FilterBundles:
        """No filter: empty arrays of the same types (the compiled loop's bundle without a filter)."""
        return FilterBundles(
            FilterLinks(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)),
                        np.zeros((0, 0)), np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 3))),
            JointLimits(np.zeros(0, np.bool_), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64),
                        np.zeros(0)),
            SelfPairs(np.zeros(0, np.int64), np.zeros(0, np.int64)), UserRows.empty(0),
            FilterChain(np.zeros((3, 0), np.int64), np.zeros((0, 0)), np.zeros((0, 0))), np.zeros(params),
            FilterRows.zeros(0, 0, 0, 0, 0), QPBuffers.zeros(0, 0), np.zeros(RECORD_SIZE), np.zeros(kinds, np.int64),
            np.zeros(0), SharedPairs.none(0))


_clock = types.ExternalFunction("clock", types.int64())  # libc; CLOCKS_PER_SEC is 1e6 on POSIX


@njit(cache=True, inline="always")
def _now_us():
    """The process's CPU time [us]."""
    return float(_clock())


@njit(cache=True, inline="always", error_model="numpy")
def _point_row(J, support, n, p, j):
    """``n . (J_v + J_w x p)`` of DoF j for a point p on a link with DoF mask ``support``."""
    if support[j] == 0.0:
        return 0.0
    return (n[0] * (J[0, j] + J[4, j] * p[2] - J[5, j] * p[1]) + n[1] * (J[1, j] + J[5, j] * p[0] - J[3, j] * p[2])
            + n[2] * (J[2, j] + J[3, j] * p[1] - J[4, j] * p[0]))


@njit(cache=True, inline="always", error_model="numpy")
def _shifted_twist(poses, kinds, model_float, support, v, out):
    """A link's WORLD spatial velocity (linear at the origin, angular) ``sum_j J_j v_j`` over its
    DoFs, from the joints' placements ``poses`` (DoF j is joint j + 1's, as the chain kernel's)."""
    for r in range(6):
        out[r] = 0.0
    for j in range(v.shape[0]):
        if support[j] == 0.0:
            continue
        i = j + 1
        ax = poses[i, 0, 0] * model_float[i, 12] + poses[i, 0, 1] * model_float[i, 13] + poses[i, 0, 2] * model_float[i, 14]
        ay = poses[i, 1, 0] * model_float[i, 12] + poses[i, 1, 1] * model_float[i, 13] + poses[i, 1, 2] * model_float[i, 14]
        az = poses[i, 2, 0] * model_float[i, 12] + poses[i, 2, 1] * model_float[i, 13] + poses[i, 2, 2] * model_float[i, 14]
        if kinds[i] == 1:  # prismatic
            out[0] += ax * v[j]
            out[1] += ay * v[j]
            out[2] += az * v[j]
        else:
            px, py, pz = poses[i, 0, 3], poses[i, 1, 3], poses[i, 2, 3]
            out[0] += (py * az - pz * ay) * v[j]
            out[1] += (pz * ax - px * az) * v[j]
            out[2] += (px * ay - py * ax) * v[j]
            out[3] += ax * v[j]
            out[4] += ay * v[j]
            out[5] += az * v[j]


@njit(cache=True, error_model="numpy")
def self_barrier_rows(q, v, J_world, chain, links, first, second, margin, gain, drift_step, activation, select,
                      centers, rotations, jacobian, lower, h_out, hdot_out, drift_out, pair_out, offset, self_out):
    """:meth:`SafetyFilter.self_rows` compiled: the rows of the link-link pairs that enter (every
    checked pair without ``select``), written from row ``offset`` on; returns how many, or -1
    where a pair's ellipsoids overlap (the Newton solve's case that coal handles, in Python).

    The distance and witness points are :func:`ellipsoid_pair_distance`'s; ``hdot`` and the
    row's ``qddot`` part are exact; its part at ``qddot = 0`` is the central difference of
    ``hdot`` along ``v`` over ``+-drift_step`` (the links at ``q +- v drift_step``, the same v).
    ``self_out[0]`` gets the smallest distance of the pairs that entered (inf without one).
    ``links = (joints, center_joint, rotation_joint, radii, support)``; ``centers``,
    ``rotations`` are the links placed at ``q``; ``chain = (model_int, model_float, work)``.
    """
    model_int, model_float, work = chain
    joints, center_joint, rotation_joint, radii, support = links
    nv, L, P = v.shape[0], joints.shape[0], first.shape[0]
    self_out[0] = np.inf
    if P == 0:
        return 0
    bounds = np.empty(P)
    near = 0
    if select:
        separating_axis_bounds(centers, rotations, radii, first, second, bounds)
        for p in range(P):
            if bounds[p] <= activation:
                near += 1
    else:
        near = P
    if near == 0:
        return 0
    kinds = model_int[1]
    link_poses = np.empty((L, 4, 4))
    shifted_poses = np.empty((model_int.shape[1], 4, 4))
    shifted_centers, shifted_rotations = np.empty((2, L, 3)), np.empty((2, L, 3, 3))
    twists = np.empty((2, L, 6))
    q_shift, dq = np.empty(q.shape[0]), np.empty(nv)
    for side in range(2):  # placed once per side
        sign = 1.0 if side == 0 else -1.0
        for j in range(nv):
            dq[j] = sign * drift_step * v[j]
        integrate_configuration(kinds, model_int[2], q, dq, q_shift)  # pin.integrate
        joint_placements(model_int, model_float, work, q_shift, shifted_poses)
        for li in range(L):
            link_poses[li] = shifted_poses[joints[li]]
            _shifted_twist(shifted_poses, kinds, model_float, support[li], v, twists[side, li])
        place_points(link_poses, center_joint, rotation_joint, shifted_centers[side], shifted_rotations[side])
    z, zs, n, rates = np.empty(8), np.empty(8), np.empty(3), np.empty(2)
    count = 0
    for p in range(P):
        if select and bounds[p] > activation:
            continue
        a, b = first[p], second[p]
        d = ellipsoid_pair_distance(centers[a], rotations[a], radii[a], centers[b], rotations[b], radii[b], z, False)
        if not d > 0.0:
            return -1
        self_out[0] = min(self_out[0], d)
        for i in range(3):
            n[i] = (z[3 + i] - z[i]) / d
        row = offset + count
        hdot = 0.0
        for j in range(nv):
            r = _point_row(J_world, support[b], n, z[3:6], j) - _point_row(J_world, support[a], n, z[:3], j)
            jacobian[row, j] = r
            hdot += r * v[j]
        for side in range(2):
            for i in range(8):
                zs[i] = z[i]
            sc, sr = shifted_centers[side], shifted_rotations[side]
            ds = ellipsoid_pair_distance(sc[a], sr[a], radii[a], sc[b], sr[b], radii[b], zs, True)
            if not ds > 0.0:
                return -1
            ta, tb = twists[side, a], twists[side, b]
            rate = 0.0
            for i in range(3):
                j1, j2 = (i + 1) % 3, (i + 2) % 3
                va = ta[i] + ta[3 + j1] * zs[j2] - ta[3 + j2] * zs[j1]
                vb = tb[i] + tb[3 + j1] * zs[3 + j2] - tb[3 + j2] * zs[3 + j1]
                rate += (zs[3 + i] - zs[i]) / ds * (vb - va)
            rates[side] = rate
        drift = (rates[0] - rates[1]) / (2.0 * drift_step)
        write_barrier_row(row, d - margin, hdot, drift, gain, lower, h_out, hdot_out, drift_out)
        pair_out[row] = p
        count += 1
    return count


@njit(cache=True, error_model="numpy")
def joint_interval(q, v, joints, params, lo, hi, speed_lo, speed_hi):
    """:meth:`SafetyFilter.joint_interval` and the speed rows (``speed_lo``, ``speed_hi``) on qddot;
    ``joints = (position_limited, q_min, q_max, v_max, idx_q, torque limits)``."""
    position_limited, q_min, q_max, v_max, idx_q, _ = joints
    k, gain = params[6], params[7]
    for j in range(v.shape[0]):
        s_lo, s_hi = -INFINITE_BOUND, INFINITE_BOUND
        if math.isfinite(v_max[j]):
            s_lo, s_hi = (-v_max[j] - v[j]) * gain, (v_max[j] - v[j]) * gain
        speed_lo[j], speed_hi[j] = s_lo, s_hi
        lo[j], hi[j] = s_lo, s_hi
        if position_limited[j]:
            qj = q[idx_q[j]]
            p_lo = -k * k * (qj - q_min[j]) - 2.0 * k * v[j]
            p_hi = k * k * (q_max[j] - qj) - 2.0 * k * v[j]
            if max(s_lo, p_lo) <= min(s_hi, p_hi):  # where they conflict the speed row holds alone
                lo[j], hi[j] = max(s_lo, p_lo), min(s_hi, p_hi)


@njit(cache=True, error_model="numpy")
def _fill_qp(M, J_task, use_task, task_weight, a_nom, N, limit, lo, hi, jacobian, lower, weights, P, joint_weight,
             caps, H, g, C, l, u):
    """:meth:`SlotQP.solve`'s arrays for ``P`` pair rows (slots = P), into ``H``, ``g``, ``C``,
    ``l``, ``u`` (sized for them); ``caps`` (nv + P,) caps the slacks where finite."""
    nv = M.shape[0]
    n, n_in = 2 * nv + P, 4 * nv + 2 * P
    for i in range(n):
        for j in range(n):
            H[i, j] = 0.0
    for i in range(nv):
        for j in range(nv):
            acc = M[i, j]
            if use_task:
                tt = 0.0
                for r in range(J_task.shape[0]):
                    tt += J_task[r, i] * J_task[r, j]
                acc += task_weight * tt
            H[i, j] = acc
    for i in range(nv, n):
        H[i, i] = SLACK_CURVATURE
    for i in range(nv):
        acc = 0.0
        for j in range(nv):
            acc += H[i, j] * a_nom[j]
        g[i] = -acc
        g[nv + i] = joint_weight
    for p in range(P):
        g[2 * nv + p] = weights[p]
    for i in range(n_in):
        for j in range(n):
            C[i, j] = 0.0
        l[i], u[i] = -INFINITE_BOUND, INFINITE_BOUND
    for i in range(nv):
        for j in range(nv):
            C[i, j] = M[i, j]
        l[i], u[i] = -limit[i] - N[i], limit[i] - N[i]
        C[nv + i, i], C[nv + i, nv + i] = 1.0, -1.0
        u[nv + i] = hi[i]
        C[2 * nv + i, i], C[2 * nv + i, nv + i] = 1.0, 1.0
        l[2 * nv + i] = lo[i]
    for p in range(P):
        for j in range(nv):
            C[3 * nv + p, j] = jacobian[p, j]
        C[3 * nv + p, 2 * nv + p] = 1.0
        l[3 * nv + p] = lower[p]
    for i in range(nv + P):
        C[3 * nv + P + i, nv + i] = 1.0
        l[3 * nv + P + i] = 0.0
        u[3 * nv + P + i] = caps[i]


@njit(cache=True, error_model="numpy")
def _solve(M, J_task, use_task, task_weight, a_nom, N, limit, lo, hi, jacobian, lower, weights, P, joint_weight,
           caps, H, g, C, l, u, x, z):
    """Fill and solve one QP; returns whether it failed (``x`` is then ``[a_nom, 0]`` where its
    iterate is not finite)."""
    _fill_qp(M, J_task, use_task, task_weight, a_nom, N, limit, lo, hi, jacobian, lower, weights, P, joint_weight,
             caps, H, g, C, l, u)
    n, n_in = 2 * M.shape[0] + P, 4 * M.shape[0] + 2 * P
    status = solve_qp(H[:n, :n], g[:n], C[:n_in, :n], l[:n_in], u[:n_in], x[:n], z[:n_in])
    failed = status != SOLVED
    if failed:
        finite = True
        for i in range(n):
            if not math.isfinite(x[i]):
                finite = False
        if not finite:
            for i in range(n):
                x[i] = a_nom[i] if i < M.shape[0] else 0.0
    return failed


@njit(cache=True, error_model="numpy")
def filter_step(state, scene, links, joints, pairs, user, chain, params, tau_nom, keep_task, solve, rows, qp, tau,
                record, active_rows, shared):
    """One step of :meth:`SafetyFilter.filter`; returns :data:`TRANSPARENT` (``tau = tau_nom``),
    :data:`FILTERED` (the QP ran) or :data:`NEEDS_PYTHON` (a link-link pair overlaps: coal's case;
    nothing is written then but ``record``'s distances). Without ``solve`` (a filter whose QP
    runs in Python: ``solver: quadprog`` or ``proxsuite``) it only tests transparency, and returns
    :data:`NEEDS_PYTHON` where the QP must run or a link-link row entered (whose Python rows use
    coal's distances).

    Bundles: ``state = (M, N, q, v, J_world, dJ_world, joint_poses, J_task)``, :class:`RobotState`'s
    arrays at (q, v) (joint Jacobians (6, nv) and their rates, joint poses (njoints, 4, 4), the
    task Jacobian (m, nv)); ``scene = (spheres, half_spaces, primitives)``
    (:func:`collidability.control.safety.kernel_scene`): ``(positions, velocities, accelerations,
    radii)`` of the spheres (K, 3), (K,), ``(normals, offsets, velocities, accelerations)`` of the
    half-spaces (K_h, 3), (K_h,), ``(kinds, sizes, positions, frames, velocities, accelerations,
    bounding, angular velocities)`` of the primitives (:class:`collidability.obstacles.PrimitiveBlock`);
    then the fields of :class:`FilterBundles` (``links`` :class:`FilterLinks`, ``joints``
    :class:`JointLimits`, ``pairs`` :class:`SelfPairs`, ``user`` :class:`UserRows`, ``chain``
    :class:`FilterChain`, ``params`` :meth:`SafetyFilter.kernel_params`, ``rows``
    :class:`FilterRows`, ``qp`` :class:`QPBuffers`), ``tau_nom`` and ``tau`` (nv,), and
    ``shared`` (:class:`SharedPairs`): the step's pass, whose pairs the rows read where it is fresh.

    ``record`` (:data:`RECORD_SIZE`,) gets the record's scalars in their slots (:data:`INTERVENED`,
    ..., in ``RECORD_SLOTS``' order); ``active_rows`` the binding rows per kind (``SafetyFilter.row_kinds``: the registered
    kinds at their indices in ``ROW_KINDS``, then the user's).
    """
    M, N, q, v, J_world, dJ_world, poses, J_task = state
    (positions, velocities, accelerations, obstacle_radii), planes, primitives = scene
    normals, offsets, plane_velocities, plane_accelerations = planes
    box_kinds, box_sizes, box_positions, frames, box_velocities, box_accelerations, bounding, box_spins = primitives
    joint_ids, center_joint, rotation_joint, radii, support, moving, moving_support, moving_radii = links
    position_limited, q_min, q_max, v_max, idx_q, limit = joints
    first, second = pairs
    user_jacobian, user_lower, user_h, user_hdot, user_weight, user_kind, points = user
    (centers, rotations, moving_centers, moving_rotations, solved, distance, witness, normal, jacobian, lower,
     h, hdot, drift, link_out, obstacle_out, kind) = rows
    H, g, C, l, u, x, z, sizes = qp
    nv, K, Lm = v.shape[0], obstacle_radii.shape[0], moving.shape[0]
    margin, gain, activation, horizon, max_rows = params[0], params[1], params[2], params[3], int(params[4])
    task_weight, pair_weight, joint_weight, safety_first = params[11], params[12], params[13], params[14] > 0.5
    E = user_lower.shape[0]
    if points[3].shape[0] > 0:  # point bounds computed here, into the user rows' buffers
        E = point_bound_rows(J_world, dJ_world, v, poses, points, gain, activation, horizon, user_jacobian,
                             user_lower, user_h, user_hdot, user_weight, user_kind)
    for i in range(RECORD_SIZE):
        record[i] = 0.0
    for i in range(active_rows.shape[0]):
        active_rows[i] = 0
    record[MIN_OBSTACLE_DISTANCE] = np.inf
    record[MIN_SELF_DISTANCE] = np.inf
    for i in range(nv):
        tau[i] = tau_nom[i]

    link_poses = np.empty((joint_ids.shape[0], 4, 4))
    for li in range(joint_ids.shape[0]):
        link_poses[li] = poses[joint_ids[li]]
    place_points(link_poses, center_joint, rotation_joint, centers, rotations)
    count = 0
    for i in range(Lm):
        moving_centers[i] = centers[moving[i]]
        moving_rotations[i] = rotations[moving[i]]
    row_params = np.array([margin, gain, activation, horizon, 1.0, float(max_rows)])
    pruned = 0  # sphere pairs that entered but could not be among the max_rows most urgent: not built
    if K > 0 and Lm > 0:
        count, entered = obstacle_barrier_rows(J_world, dJ_world, v, moving_support, moving_centers, moving_rotations,
                                      moving_radii, positions, velocities, accelerations, obstacle_radii, row_params,
                                      int(params[NEWTON_ITERATIONS_PARAM]), solved, distance, witness, normal, jacobian, lower, h, hdot,
                                      drift, link_out, obstacle_out, shared)
        pruned = entered - count
        best = np.inf
        for i in range(Lm):
            for o in range(K):
                best = min(best, distance[i, o])
        record[MIN_OBSTACLE_DISTANCE] = best
    if offsets.shape[0] > 0 and Lm > 0:
        least = np.empty(1)
        count = half_space_barrier_rows(J_world, dJ_world, v, moving_support, moving_centers, moving_rotations,
                                        moving_radii, normals, offsets, plane_velocities, plane_accelerations,
                                        row_params, count, jacobian, lower, h, hdot, drift, link_out, obstacle_out,
                                        least)
        record[MIN_OBSTACLE_DISTANCE] = min(record[MIN_OBSTACLE_DISTANCE], least[0])
    if box_kinds.shape[0] > 0 and Lm > 0:
        least = np.empty(1)
        count = primitive_barrier_rows(J_world, dJ_world, v, moving_support, moving_centers, moving_rotations,
                                       moving_radii, box_kinds, box_sizes, box_positions, frames, box_velocities,
                                       box_accelerations, bounding, box_spins, row_params, int(params[NEWTON_ITERATIONS_PARAM]), count,
                                       jacobian, lower, h, hdot, drift, link_out, obstacle_out, least, shared)
        record[MIN_OBSTACLE_DISTANCE] = min(record[MIN_OBSTACLE_DISTANCE], least[0])
    for r in range(count):
        kind[r] = OBSTACLE_KIND
    self_out = np.empty(1)
    own = self_barrier_rows(q, v, J_world, chain, (joint_ids, center_joint, rotation_joint, radii, support), first,
                            second, params[8], gain, params[9], params[5], True, centers, rotations, jacobian, lower,
                            h, hdot, drift, link_out, count, self_out)
    record[MIN_SELF_DISTANCE] = self_out[0]
    if own < 0 or (own > 0 and not solve):
        return NEEDS_PYTHON
    for r in range(count, count + own):
        kind[r] = SELF_KIND
        obstacle_out[r] = -1
    built_in = count + own
    total = built_in + E
    selected = np.arange(total)
    if total + pruned > max_rows:  # the most urgent first (a stable sort, as the Python filter's)
        urgency = np.empty(total)
        for r in range(built_in):
            urgency[r] = h[r] + min(hdot[r], 0.0) * horizon
        for e in range(E):
            urgency[built_in + e] = user_h[e] + min(user_hdot[e], 0.0) * horizon
        selected = np.argsort(urgency, kind="mergesort")[:max_rows]
        record[DROPPED_ROWS] = total + pruned - max_rows
    P = selected.shape[0]
    record[PAIR_ROWS] = P
    jac = np.empty((P, nv))
    low = np.empty(P)
    weights = np.empty(P)
    kinds = np.empty(P, np.int64)
    for p in range(P):
        r = selected[p]
        if r >= built_in:  # a user's row, at its level's weight
            e = r - built_in
            for j in range(nv):
                jac[p, j] = user_jacobian[e, j]
            low[p] = user_lower[e]
            kinds[p] = user_kind[e]
            weights[p] = user_weight[e]
            continue
        for j in range(nv):
            jac[p, j] = jacobian[r, j]
        low[p] = lower[r]
        kinds[p] = kind[r]
        weights[p] = joint_weight if kind[r] == SELF_KIND else pair_weight  # link-link rows rank with the limits

    # the transparency test
    a_nom = np.linalg.solve(M, tau_nom - N)
    lo, hi, speed_lo, speed_hi = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
    joint_interval(q, v, joints, params, lo, hi, speed_lo, speed_hi)
    tol = 1e-12
    transparent = True
    for j in range(nv):
        if not (abs(tau_nom[j]) <= limit[j] * (1 + tol) and a_nom[j] >= lo[j] - tol and a_nom[j] <= hi[j] + tol):
            transparent = False
    for p in range(P):
        if not transparent:
            break
        acc = 0.0
        for j in range(nv):
            acc += jac[p, j] * a_nom[j]
        if not acc >= low[p] - tol:
            transparent = False
    if transparent:
        return TRANSPARENT
    if not solve:
        return NEEDS_PYTHON

    record[INTERVENED] = 1.0
    start = _now_us()
    use_task = keep_task and J_task.shape[0] > 0
    n, n_in = 2 * nv + P, 4 * nv + 2 * P
    caps = np.full(nv + P, INFINITE_BOUND)
    failed = _solve(M, J_task, use_task, task_weight, a_nom, N, limit, lo, hi, jac, low, weights, P, joint_weight, caps,
                    H, g, C, l, u, x, z)
    worst = 0.0
    for i in range(nv, 2 * nv + P):
        worst = max(worst, abs(x[i]))
    if use_task and safety_first and not failed and worst > SLACK_TOLERANCE:
        # the lexicographic solve (strict_safety): the least slack without the task, then the
        # task's cost with every slack capped at it
        H2, g2, C2, l2, u2 = np.empty((n, n)), np.empty(n), np.empty((n_in, n)), np.empty(n_in), np.empty(n_in)
        least, z2 = np.empty(n), np.empty(n_in)
        least_failed = _solve(M, J_task, False, task_weight, a_nom, N, limit, lo, hi, jac, low, weights, P,
                              joint_weight, caps, H2, g2, C2, l2, u2, least, z2)
        if not least_failed:
            needed = False
            for i in range(nv, 2 * nv + P):
                if x[i] > least[i] + SLACK_TOLERANCE:
                    needed = True
            if needed:
                for i in range(nv + P):
                    caps[i] = max(least[nv + i], 0.0) + CAP_MARGIN
                failed = _solve(M, J_task, True, task_weight, a_nom, N, limit, lo, hi, jac, low, weights, P,
                                joint_weight, caps, H, g, C, l, u, x, z)
                if failed:  # the capped problem unsolved: the least-slack solution, and flagged
                    for i in range(nv + P):
                        caps[i] = INFINITE_BOUND
                    _solve(M, J_task, False, task_weight, a_nom, N, limit, lo, hi, jac, low, weights, P, joint_weight,
                           caps, H, g, C, l, u, x, z)
    record[SOLVE_TIME_US] = _now_us() - start
    record[SOLVER_FAILED] = 1.0 if failed else 0.0
    sizes[0], sizes[1] = n, n_in
    for i in range(nv):
        acc = N[i]
        for j in range(nv):
            acc += M[i, j] * x[j]
        tau[i] = min(limit[i], max(-limit[i], acc))  # the bound exactly (the solver's tolerance aside)
    max_slack = 0.0
    for i in range(nv, 2 * nv + P):
        max_slack = max(max_slack, abs(x[i]))
    record[MAX_SLACK] = max_slack
    task_slack = 0.0
    if use_task:
        for r in range(J_task.shape[0]):
            acc = 0.0
            for j in range(nv):
                acc += J_task[r, j] * (x[j] - a_nom[j])
            task_slack = max(task_slack, abs(acc))
    record[TASK_SLACK] = task_slack
    record[INFEASIBLE] = 1.0 if max_slack > SLACK_TOLERANCE else 0.0
    # binding rows (SlotQP.row_values), per kind
    for i in range(n_in):
        acc = 0.0
        for j in range(n):
            acc += C[i, j] * x[j]
        binding = (acc - l[i] <= ACTIVE_TOLERANCE * (1 + abs(l[i]))) or (u[i] - acc <= ACTIVE_TOLERANCE * (1 + abs(u[i])))
        if not binding:
            continue
        if i < nv:
            active_rows[TORQUE_KIND] += 1
        elif i < 3 * nv:
            j = i - nv if i < 2 * nv else i - 2 * nv
            if i >= 2 * nv:  # a joint binds at most once (upper or lower), as row_values' "or"
                other = j + nv
                acc2 = 0.0
                for c in range(n):
                    acc2 += C[other, c] * x[c]
                if u[other] - acc2 <= ACTIVE_TOLERANCE * (1 + abs(u[other])):
                    continue
            nearest = speed_lo[j] if abs(x[j] - speed_lo[j]) < abs(x[j] - speed_hi[j]) else speed_hi[j]
            if abs(x[j] - nearest) <= 1e-9:
                active_rows[SPEED_KIND] += 1
            else:
                active_rows[POSITION_KIND] += 1
        elif i < 3 * nv + P:
            active_rows[kinds[i - 3 * nv]] += 1
    active_rows[TASK_KIND] = 1 if task_slack > SLACK_TOLERANCE else 0
    return FILTERED
