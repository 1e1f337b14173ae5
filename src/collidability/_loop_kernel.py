"""The simulated control loop in one compiled call: state update, measures, the paper's law,
logging and integration, for a chunk of steps.

It chains the kernels that the per-step Python path calls one at a time, in the same order and
on the same arrays: :func:`~collidability.engines._chain_kernel.state_terms` (CRBA, RNEA, the
Jacobians and their time variation), :func:`~collidability._kinematics_kernel.damped_pseudo_inverse`,
the subtask gradients (:func:`~collidability.measures._collidability_kernel.collidability_and_gradient`,
Eqs. 10-34; :func:`~collidability._kinematics_kernel.manipulability_gradient`), ``gdot``,
:func:`~collidability.control._control_kernel.control_torque` (Eqs. 41-47) and
:func:`~collidability.engines._chain_kernel.integrate_chain`. Each step's record goes straight
into the log's preallocated arrays. :mod:`collidability.compiled_loop` drives it and
``tests/test_compiled_loop.py`` holds it to the Python path (``Simulator(loop="python")``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kinematics_kernel import damped_pseudo_inverse, manipulability_gradient, place_points, task_jacobian_derivative
from .control._control_kernel import control_torque
from .control._safety_kernel import obstacle_barrier_rows, separating_axis_bounds
from .engines._chain_kernel import (
    integrate_chain,
    integrate_configuration,
    joint_placements,
    state_offsets,
    state_terms,
)
from .geometry._distance_kernel import ellipsoid_pair_distance, polish_ellipsoid_sphere
from .measures._collidability_kernel import collidability_and_gradient
from .measures._min_distance_kernel import value_and_gradient

COLLIDABILITY, MANIPULABILITY, MIN_DISTANCE = 0, 1, 2  # subtask kinds
# what run_steps returns with the step index
RUNNING, DONE, BAD_TORQUE, DIVERGED, PYTHON_STEP, FILTER_STEP = 0, 1, 2, 3, 4, 5


@njit(cache=True, error_model="numpy")
def run_steps(k_start, k_stop, n_steps, dt, rk4, divergence_speed,
              model_int, model_float, work, scratch, frame, terms,
              task_rows, ee_mask, ancestor, threshold, max_damping, singular_manipulability,
              xd, xd_dot, xd_ddot, obstacle_positions, obstacle_velocities, obstacle_radii,
              link_joints, center_joint, rotation_joint, link_radii, link_support, measure_params,
              kinds, gains, kp, kv, kn, tau_max, filter_time, speed_limits, hold_damping, newton_iterations, python_at,
              safety_on, safety_links, safety_arrays, obstacle_accelerations, safety_params, self_first, self_second,
              safety_buffers, row_buffers,
              q, v, g_prev, memory,
              J, J_pinv, JJt_inv, dJ_task, ee_position, task_velocity, link_poses, centers, rotations,
              values, labels, phis, sums, jac_p, jac_w, link_velocity, d_qdot, gradient,
              solved, witness, normals,
              g, gdot, xddot_ref, tau_R, edot_N, tau_N, tau, q_next, v_next,
              log_t, log_q, log_dq, log_tau, log_tau_R, log_tau_N, log_tau_N_applied, log_x_e, log_x_d,
              log_error, log_edot_N, log_g, log_gdot, log_alpha, log_scale, log_manipulability, log_measures,
              log_saturated, log_infeasible, log_damped, log_penetration, log_speed_limited, log_tau_nominal,
              log_pair_rows, log_min_self_distance):
    """Steps ``k_start`` to ``k_stop - 1`` of :meth:`collidability.simulation.Simulator.run`'s loop.

    Returns ``(k, status)``: :data:`RUNNING` with ``k = k_stop`` (call again from there),
    :data:`PYTHON_STEP` when step k needs the Python path (a min-distance pair that only coal
    solves, or ``python_at[k]``; nothing of step k is logged or kept, and ``g_prev``, ``memory``
    are as before it), :data:`FILTER_STEP` when the safety filter must run at step k (the
    nominal's row is logged, ``terms`` and the task buffers hold the state; the caller filters,
    integrates and calls again from k + 1),
    :data:`DONE` once step ``n_steps`` is logged, :data:`BAD_TORQUE` when the torque at step k is
    not finite (rows before k logged; ``tau`` holds it), or :data:`DIVERGED` when the integration
    after step k left ``q`` non-finite or ``|v|`` above ``divergence_speed`` (row k logged; ``q_next``
    and ``v_next`` hold the state). ``q``, ``v`` are the state at ``k_start`` and are advanced in
    place; ``g_prev`` and ``memory = (has g_prev, t_prev)`` carry ``gdot``'s history across calls.
    ``hold_damping >= 0`` runs :class:`~collidability.control.hold.HoldController`'s law instead of
    the paper's (no subtasks then); -1 runs the paper's.
    """
    n = model_int.shape[1]
    nq, nv = q.shape[0], v.shape[0]
    m = task_rows.shape[0]
    L = link_joints.shape[0]
    K = obstacle_radii.shape[0]
    o_pose, o_M, o_N, o_J, o_dJ, o_fpose, o_fJ, o_fd, _ = state_offsets(n, nv)
    poses = terms[o_pose: o_M].reshape((n, 4, 4))
    M = terms[o_M: o_N].reshape((nv, nv))
    N = terms[o_N: o_J]
    J_world = terms[o_J: o_dJ].reshape((6, nv))
    frame_J = terms[o_fJ: o_fd].reshape((6, nv))
    S = kinds.shape[0]
    needs_hessian = S > 0
    for k in range(k_start, k_stop):
        t = k * dt
        if python_at[k]:
            return k, PYTHON_STEP
        state_terms(model_int, model_float, work, scratch, q, v, frame, terms)
        for r in range(m):
            for j in range(nv):
                J[r, j] = frame_J[task_rows[r], j]
        H, lambda2 = damped_pseudo_inverse(J, threshold, max_damping, JJt_inv, J_pinv)
        for r in range(3):
            ee_position[r] = terms[o_fpose + 4 * r + 3]
        # Eq. 41's reference acceleration, as RedundancyController.compute forms it
        for r in range(m):
            row = task_rows[r]
            e = xd[k, row] - ee_position[row]
            jv = 0.0
            for j in range(nv):
                jv += J[r, j] * v[j]
            task_velocity[r] = xd_dot[k, row]
            edot = task_velocity[r] - jv
            xddot_ref[r] = xd_ddot[k, row] + kv[r] * edot + kp[r] * e - terms[o_fd + row]
            log_error[k, r] = e
        # g = sum_s alpha_s grad m_s (Section 4); the hold law has no subtasks
        for j in range(nv):
            g[j] = 0.0
        penetrating = 0
        speed_limited = False
        if hold_damping >= 0.0:  # as HoldController: no g, no gdot; the paper's law resumes afresh
            for j in range(nv):
                gdot[j] = 0.0
            for s in range(S):
                log_measures[s, k] = 0.0
            memory[0] = 0.0
        else:
            if needs_hessian:
                task_jacobian_derivative(J_world, ancestor, ee_mask, ee_position, task_rows, dJ_task)
            for s in range(S):
                value = 0.0
                if kinds[s] == COLLIDABILITY:
                    if L > 0 and K > 0:
                        for li in range(L):
                            link_poses[li] = poses[link_joints[li]]
                        place_points(link_poses, center_joint, rotation_joint, centers, rotations)
                        value, pen = collidability_and_gradient(
                            centers, rotations, link_radii, link_support, ancestor, J_world, J, J_pinv, JJt_inv, dJ_task,
                            task_velocity, obstacle_positions[k], obstacle_velocities[k],
                            obstacle_radii, measure_params, values, labels, phis, sums, jac_p, jac_w, link_velocity,
                            d_qdot, gradient)
                        penetrating += pen
                    else:
                        for j in range(nv):
                            gradient[j] = 0.0
                elif kinds[s] == MIN_DISTANCE:  # MinDistanceMeasure.evaluate with its ellipsoid geometry
                    for j in range(nv):
                        gradient[j] = 0.0
                    if L > 0 and K > 0:
                        for li in range(L):
                            link_poses[li] = poses[link_joints[li]]
                        place_points(link_poses, center_joint, rotation_joint, centers, rotations)
                        polish_ellipsoid_sphere(link_radii, rotations, centers, obstacle_positions[k], obstacle_radii,
                                                newton_iterations, solved, values, witness, normals)
                        for li in range(L):
                            for o in range(K):
                                if not solved[li, o]:  # a centre on the medial axis: coal's case, in Python
                                    return k, PYTHON_STEP
                                if values[li, o] <= 0.0:
                                    penetrating += 1
                        value = value_and_gradient(values, witness, normals, J_world, link_support, measure_params[1],
                                                   gradient)
                else:  # MANIPULABILITY, as ManipulabilityMeasure.evaluate
                    value = H
                    if lambda2 == 0.0 or H < singular_manipulability:
                        manipulability_gradient(JJt_inv, J, dJ_task, H, gradient)
                    else:
                        manipulability_gradient(np.linalg.inv(J @ J.T), J, dJ_task, H, gradient)
                for j in range(nv):
                    g[j] += gains[s] * gradient[j]
                log_measures[s, k] = value
            if speed_limits.shape[0] > 0:
                ratio = 0.0
                for j in range(nv):
                    ratio = max(ratio, abs(g[j]) / speed_limits[j])
                if ratio > 1.0:
                    for j in range(nv):
                        g[j] /= ratio
                    speed_limited = True
            if memory[0] == 0.0 or t <= memory[1]:
                for j in range(nv):
                    gdot[j] = 0.0
                    g_prev[j] = g[j]
                memory[0] = 1.0
            else:
                step = t - memory[1]
                for j in range(nv):
                    target = g[j] if filter_time == 0.0 else g_prev[j] + step / (filter_time + step) * (g[j] - g_prev[j])
                    gdot[j] = (target - g_prev[j]) / step
                    g_prev[j] = target
            memory[1] = t
        if hold_damping >= 0.0:  # HoldController: tau = clip(N - M K_d v), no task, no null space
            scale, alpha, infeasible = 1.0, 1.0, False
            for i in range(nv):
                acc = N[i]
                for j in range(nv):
                    acc -= M[i, j] * (hold_damping * v[j])
                tau[i] = min(tau_max[i], max(-tau_max[i], acc))
                tau_R[i] = tau[i]
                tau_N[i] = 0.0
                edot_N[i] = 0.0
        else:
            scale, alpha, infeasible = control_torque(M, N, J, J_pinv, v, xddot_ref, g, gdot, kn, tau_max, tau_R,
                                                      edot_N, tau_N, tau)
        total = 0.0
        for j in range(nv):
            total += tau[j]
        if not math.isfinite(total):
            return k, BAD_TORQUE
        pair_rows = 0
        if safety_on:
            pair_rows = filter_is_transparent(
                M, N, tau, q, v, J_world, terms[o_dJ: o_fpose].reshape((6, nv)), poses, obstacle_positions[k],
                obstacle_velocities[k], obstacle_accelerations[k], obstacle_radii, newton_iterations, model_int,
                model_float, work, *safety_links, *safety_arrays, safety_params, self_first, self_second,
                *safety_buffers, *row_buffers)
            log_min_self_distance[k] = safety_buffers[-1][0]
        # the log row (SimulationLog.record)
        log_t[k] = t
        for j in range(nq):
            log_q[k, j] = q[j]
        for j in range(nv):
            log_dq[k, j] = v[j]
            log_tau[k, j] = tau[j]
            log_tau_nominal[k, j] = tau[j]
            log_tau_R[k, j] = tau_R[j]
            log_tau_N[k, j] = tau_N[j]
            log_tau_N_applied[k, j] = scale * tau_N[j]
            log_edot_N[k, j] = edot_N[j]
            log_g[k, j] = g[j]
            log_gdot[k, j] = gdot[j]
        for r in range(3):
            log_x_e[k, r] = ee_position[r]
            log_x_d[k, r] = xd[k, r]
        log_alpha[k] = alpha
        log_scale[k] = scale
        log_manipulability[k] = H
        log_saturated[k] = scale < 1.0
        log_infeasible[k] = infeasible
        log_damped[k] = H < threshold
        log_penetration[k] = penetrating > 0
        log_speed_limited[k] = speed_limited
        log_pair_rows[k] = pair_rows
        if pair_rows < 0:  # the filter changes the torque, or needs coal's link-link rows: its QP in Python
            return k, FILTER_STEP
        if k == n_steps:
            return k, DONE
        integrate_chain(model_int, model_float, work, scratch, q, v, tau, dt, rk4, q_next, v_next)
        speed2 = 0.0
        qsum = 0.0
        for j in range(nv):
            speed2 += v_next[j] * v_next[j]
        for j in range(nq):
            qsum += q_next[j]
        if not (speed2 <= divergence_speed * divergence_speed and math.isfinite(qsum)):
            fast = False
            finite = True
            for j in range(nv):
                if not abs(v_next[j]) <= divergence_speed:
                    fast = True
            for j in range(nq):
                if not math.isfinite(q_next[j]):
                    finite = False
            if fast or not finite:
                return k, DIVERGED
        for j in range(nq):
            q[j] = q_next[j]
        for j in range(nv):
            v[j] = v_next[j]
    return k_stop, RUNNING



@njit(cache=True, error_model="numpy")
def filter_is_transparent(M, N, tau_nom, q, v, J_world, dJ_world, poses, obstacle_positions, obstacle_velocities,
                          obstacle_accelerations, obstacle_radii, newton_iterations, model_int, model_float, work,
                          joints, center_joint, rotation_joint, radii, support, moving, moving_support, moving_radii,
                          position_limited, q_min, q_max, v_max, idx_q, limit,
                          params, self_first, self_second,
                          link_poses, centers, rotations, moving_centers, moving_rotations, bounds, shifted_poses,
                          self_out,
                          solved, distance, witness, normal, jacobian, lower, h, hdot, drift, link_out, obstacle_out):
    """:meth:`SafetyFilter.filter`'s transparency test at one step: the number of pair rows that
    entered if the nominal torque ``tau_nom`` keeps every row (the filter then returns it
    unchanged), else -1. Also -1 where the Python filter must run: a link-link pair near enough
    for its rows (coal's distances), or more rows than ``max_pair_rows`` (the filter's choice).

    ``params = (clearance margin, barrier gain, activation distance, horizon, max pair rows,
    self activation distance, joint-limit gain, speed gain 0.5 / dt, link-link margin, drift
    step, link-link test margin)``; the link arrays are the filter's links (all with geometry)
    and ``moving`` the ones a joint moves. ``self_out[0]`` receives the smallest link-link
    distance of the pairs that entered (inf without one), as the filter's record has it.

    The link-link rows are :meth:`SafetyFilter.self_rows` with :func:`ellipsoid_pair_distance`
    for coal's distances. The two agree to coal's accuracy (1e-8 m, witness points 4e-6 m), and
    the rows' drift, a central difference over 1 ms, magnifies that; so a link-link row counts
    as kept only with ``params[10]`` to spare, and a pair the Newton solve leaves (overlap) goes
    to Python.
    """
    L, nv = joints.shape[0], v.shape[0]
    for li in range(L):
        link_poses[li] = poses[joints[li]]
    place_points(link_poses, center_joint, rotation_joint, centers, rotations)
    count = 0
    if obstacle_radii.shape[0] > 0 and moving.shape[0] > 0:
        for i in range(moving.shape[0]):
            moving_centers[i] = centers[moving[i]]
            moving_rotations[i] = rotations[moving[i]]
        row_params = np.array([params[0], params[1], params[2], params[3], 1.0])
        count = obstacle_barrier_rows(J_world, dJ_world, v, moving_support, moving_centers, moving_rotations,
                                      moving_radii, obstacle_positions, obstacle_velocities, obstacle_accelerations,
                                      obstacle_radii, row_params, newton_iterations, solved, distance, witness,
                                      normal, jacobian, lower, h, hdot, drift, link_out, obstacle_out)
    near = 0
    self_out[0] = np.inf
    if self_first.shape[0] > 0:
        separating_axis_bounds(centers, rotations, radii, self_first, self_second, bounds)
        for p in range(self_first.shape[0]):
            if bounds[p] <= params[5]:
                near += 1
    if count + near > params[4]:
        return -1
    tol = 1e-12
    for j in range(nv):
        if not abs(tau_nom[j]) <= limit[j] * (1 + tol):
            return -1
    a_nom = np.linalg.solve(M, tau_nom - N)
    k, gain = params[6], params[7]
    for j in range(nv):
        lo, hi = -1e20, 1e20
        if math.isfinite(v_max[j]):
            lo, hi = (-v_max[j] - v[j]) * gain, (v_max[j] - v[j]) * gain
        if position_limited[j]:
            qj = q[idx_q[j]]
            p_lo = -k * k * (qj - q_min[j]) - 2.0 * k * v[j]
            p_hi = k * k * (q_max[j] - qj) - 2.0 * k * v[j]
            if max(lo, p_lo) <= min(hi, p_hi):  # where they conflict the speed row holds alone
                lo, hi = max(lo, p_lo), min(hi, p_hi)
        if not (a_nom[j] >= lo - tol and a_nom[j] <= hi + tol):
            return -1
    for r in range(count):
        acc = 0.0
        for j in range(nv):
            acc += jacobian[r, j] * a_nom[j]
        if not acc >= lower[r] - tol:
            return -1
    if near and not self_rows_kept(q, v, a_nom, J_world, model_int, model_float, work, joints, center_joint,
                                   rotation_joint, radii, support, self_first, self_second, bounds, params,
                                   centers, rotations, shifted_poses, self_out):
        return -1
    return count + near


@njit(cache=True, inline="always", error_model="numpy")
def _point_row(J, support, n, p, j):
    """``n . (J_v + J_w x p)`` of DoF j for a point p on a link with DoF mask ``support``."""
    if support[j] == 0.0:
        return 0.0
    return (n[0] * (J[0, j] + J[4, j] * p[2] - J[5, j] * p[1]) + n[1] * (J[1, j] + J[5, j] * p[0] - J[3, j] * p[2])
            + n[2] * (J[2, j] + J[3, j] * p[1] - J[4, j] * p[0]))


@njit(cache=True, error_model="numpy")
def self_rows_kept(q, v, a_nom, J_world, model_int, model_float, work, joints, center_joint, rotation_joint, radii,
                   support, first, second, bounds, params, centers, rotations, shifted_poses, self_out):
    """Whether ``a_nom`` keeps every link-link row that enters (see :func:`filter_is_transparent`);
    ``self_out[0]`` gets the pairs' smallest distance. False where a solve fails."""
    nv, L = v.shape[0], joints.shape[0]
    kinds = model_int[1]
    margin, k, step, spare = params[8], params[1], params[9], params[10]
    # the links at q +- v step, the same v (SafetyFilter.self_rows' drift): placed once per side
    link_poses = np.empty((L, 4, 4))
    shifted_centers, shifted_rotations = np.empty((2, L, 3)), np.empty((2, L, 3, 3))
    twists = np.empty((2, L, 6))
    q_shift, dq = np.empty(q.shape[0]), np.empty(nv)
    for side in range(2):
        sign = 1.0 if side == 0 else -1.0
        for j in range(nv):
            dq[j] = sign * step * v[j]
        integrate_configuration(kinds, model_int[2], q, dq, q_shift)  # pin.integrate, as the filter
        joint_placements(model_int, model_float, work, q_shift, shifted_poses)
        for li in range(L):
            link_poses[li] = shifted_poses[joints[li]]
            _shifted_twist(shifted_poses, kinds, model_float, support[li], v, twists[side, li])
        place_points(link_poses, center_joint, rotation_joint, shifted_centers[side], shifted_rotations[side])
    z = np.empty(8)
    zs = np.empty(8)
    n = np.empty(3)
    for p in range(first.shape[0]):
        if bounds[p] > params[5]:
            continue
        a, b = first[p], second[p]
        d = ellipsoid_pair_distance(centers[a], rotations[a], radii[a], centers[b], rotations[b], radii[b], z, False)
        if d <= 0.0:
            return False
        self_out[0] = min(self_out[0], d)
        for i in range(3):
            n[i] = (z[3 + i] - z[i]) / d
        row_a = 0.0
        hdot = 0.0
        for j in range(nv):
            r = _point_row(J_world, support[b], n, z[3:6], j) - _point_row(J_world, support[a], n, z[:3], j)
            row_a += r * a_nom[j]
            hdot += r * v[j]
        rates = np.empty(2)
        for side in range(2):
            for i in range(8):
                zs[i] = z[i]
            sc, sr = shifted_centers[side], shifted_rotations[side]
            ds = ellipsoid_pair_distance(sc[a], sr[a], radii[a], sc[b], sr[b], radii[b], zs, True)
            if ds <= 0.0:
                return False
            ta, tb = twists[side, a], twists[side, b]
            rate = 0.0
            for i in range(3):
                j1, j2 = (i + 1) % 3, (i + 2) % 3
                va = ta[i] + ta[3 + j1] * zs[j2] - ta[3 + j2] * zs[j1]
                vb = tb[i] + tb[3 + j1] * zs[3 + j2] - tb[3 + j2] * zs[3 + j1]
                rate += (zs[3 + i] - zs[i]) / ds * (vb - va)
            rates[side] = rate
        hddot0 = (rates[0] - rates[1]) / (2.0 * step)
        h = d - margin
        lower = -hddot0 - 2.0 * k * hdot - k * k * h
        if not row_a >= lower + spare:
            return False
    return True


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
