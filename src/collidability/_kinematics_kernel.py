"""Compiled (numba) second-order kinematics for the control step.

Each function is the loop form of a numpy reference kept beside it (named in its docstring)
and tested against it. Frames: every Jacobian here is Pinocchio's WORLD-frame joint
Jacobian ``data.J`` (linear rows at the world origin, then angular rows), and points are
world positions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always", error_model="numpy")
def _motion_cross(v1x, v1y, v1z, w1x, w1y, w1z, v2x, v2y, v2z, w2x, w2y, w2z):
    """Spatial motion cross product ``(v1, w1) x (v2, w2) = (w1 x v2 + v1 x w2, w1 x w2)``, as 6 scalars."""
    return (w1y * v2z - w1z * v2y + v1y * w2z - v1z * w2y,
            w1z * v2x - w1x * v2z + v1z * w2x - v1x * w2z,
            w1x * v2y - w1y * v2x + v1x * w2y - v1y * w2x,
            w1y * w2z - w1z * w2y,
            w1z * w2x - w1x * w2z,
            w1x * w2y - w1y * w2x)


@njit(cache=True, error_model="numpy")
def task_jacobian_derivative(J, ancestor, ee_mask, p, rows, out):
    """``out[r, j, k] = d J_task[rows[r], j] / d q_k`` (LOCAL_WORLD_ALIGNED task Jacobian at ``p``).

    Reference: :meth:`RobotState.task_jacobian_derivative` (numpy). With ``H[:, j, k] = J_k x J_j``
    (motion cross) where DoF k supports DoF j: the angular rows are ``H_ang`` and the linear
    rows ``H_lin + H_ang x p + w_j x (v_k + w_k x p)``, for DoFs that support the end-effector.
    """
    nv = J.shape[1]
    full = np.zeros((6, nv, nv))
    for k in range(nv):
        if ee_mask[k] == 0.0:
            continue
        vk0, vk1, vk2 = J[0, k], J[1, k], J[2, k]
        wk0, wk1, wk2 = J[3, k], J[4, k], J[5, k]
        # velocity of the end-effector point under DoF k: v_k + w_k x p
        jp0 = vk0 + wk1 * p[2] - wk2 * p[1]
        jp1 = vk1 + wk2 * p[0] - wk0 * p[2]
        jp2 = vk2 + wk0 * p[1] - wk1 * p[0]
        for j in range(nv):
            if ee_mask[j] == 0.0:
                continue
            vj0, vj1, vj2 = J[0, j], J[1, j], J[2, j]
            wj0, wj1, wj2 = J[3, j], J[4, j], J[5, j]
            h0 = h1 = h2 = a0 = a1 = a2 = 0.0
            if ancestor[k, j] != 0.0:  # J_k x J_j
                h0, h1, h2, a0, a1, a2 = _motion_cross(vk0, vk1, vk2, wk0, wk1, wk2, vj0, vj1, vj2, wj0, wj1, wj2)
            full[0, j, k] = h0 + a1 * p[2] - a2 * p[1] + wj1 * jp2 - wj2 * jp1
            full[1, j, k] = h1 + a2 * p[0] - a0 * p[2] + wj2 * jp0 - wj0 * jp2
            full[2, j, k] = h2 + a0 * p[1] - a1 * p[0] + wj0 * jp1 - wj1 * jp0
            full[3, j, k] = a0
            full[4, j, k] = a1
            full[5, j, k] = a2
    for r in range(rows.shape[0]):
        out[r] = full[rows[r]]


@njit(cache=True, error_model="numpy")
def link_point_kinematics(J, support, points, qdot, jac_p, jac_w, velocity):
    """Point Jacobians and velocities of world points fixed to links, at joint velocity ``qdot``.

    ``support`` (L, nv) (0/1) marks the DoFs that move link l. Writes ``jac_p`` (L, 3, nv) with columns
    ``v_k + w_k x x_l``, ``jac_w`` (L, 3, nv) and ``velocity`` (L, 3) ``= jac_p qdot``.
    Reference: the numpy lines of ``CollidabilityMeasure.evaluate_detailed``.
    """
    L, nv = points.shape[0], J.shape[1]
    for l in range(L):
        x0, x1, x2 = points[l, 0], points[l, 1], points[l, 2]
        s0 = s1 = s2 = 0.0
        for k in range(nv):
            if support[l, k] != 0.0:
                w0, w1, w2 = J[3, k], J[4, k], J[5, k]
                c0 = J[0, k] + w1 * x2 - w2 * x1
                c1 = J[1, k] + w2 * x0 - w0 * x2
                c2 = J[2, k] + w0 * x1 - w1 * x0
            else:
                w0 = w1 = w2 = c0 = c1 = c2 = 0.0
            jac_p[l, 0, k], jac_p[l, 1, k], jac_p[l, 2, k] = c0, c1, c2
            jac_w[l, 0, k], jac_w[l, 1, k], jac_w[l, 2, k] = w0, w1, w2
            s0 += c0 * qdot[k]
            s1 += c1 * qdot[k]
            s2 += c2 * qdot[k]
        velocity[l, 0], velocity[l, 1], velocity[l, 2] = s0, s1, s2


@njit(cache=True, error_model="numpy")
def rigid_points_gradient(J, support, ancestor, points, qdot, jac_p, jac_w, d_qdot, w_position, w_rotation,
                          weights, out):
    """Gradient (nv,) of a function of link points, link rotations and the points' velocities.

    ``out[k] = sum_l w_position[l] . jac_p[l, :, k] + w_rotation[l] . jac_w[l, :, k]
    + weights[l] . d(J_p,l(q) qdot(q)) / dq_k``: ``w_position`` is the gradient with respect
    to the world point, ``w_rotation`` the one with respect to a rotation of the link
    (world axis-angle), ``weights`` the one with respect to the point's velocity.

    ``qdot(q)`` enters through ``d_qdot`` (nv, nv) ``= d qdot / dq``; the Jacobians' own
    dependence is ``d(J_l qdot)/dq_k = J_k x S_k`` (motion cross), ``S_k = sum_{j >= k} J_j qdot_j``
    over the DoFs on link l's chain at or after k, and the point moves with ``jac_p``.
    Reference: ``CollidabilityMeasure._link_velocity_jacobian`` and the gradient contraction
    of the numpy path of ``CollidabilityMeasure.evaluate_detailed``.
    """
    L, nv = points.shape[0], J.shape[1]
    for k in range(nv):
        out[k] = 0.0
    for l in range(L):
        x0, x1, x2 = points[l, 0], points[l, 1], points[l, 2]
        for k in range(nv):
            out[k] += w_position[l, 0] * jac_p[l, 0, k] + w_position[l, 1] * jac_p[l, 1, k] \
                + w_position[l, 2] * jac_p[l, 2, k] + w_rotation[l, 0] * jac_w[l, 0, k] \
                + w_rotation[l, 1] * jac_w[l, 1, k] + w_rotation[l, 2] * jac_w[l, 2, k]
        g0, g1, g2 = weights[l, 0], weights[l, 1], weights[l, 2]
        if g0 == 0.0 and g1 == 0.0 and g2 == 0.0:
            continue
        # the link's angular velocity omega = jac_w qdot
        o0 = o1 = o2 = 0.0
        for j in range(nv):
            o0 += jac_w[l, 0, j] * qdot[j]
            o1 += jac_w[l, 1, j] * qdot[j]
            o2 += jac_w[l, 2, j] * qdot[j]
        for k in range(nv):
            total = 0.0
            if support[l, k] != 0.0:
                # S_k: twist of the DoFs at or after k that move the link
                sv0 = sv1 = sv2 = sw0 = sw1 = sw2 = 0.0
                for j in range(nv):
                    if support[l, j] != 0.0 and ancestor[k, j] != 0.0:
                        qj = qdot[j]
                        sv0 += J[0, j] * qj
                        sv1 += J[1, j] * qj
                        sv2 += J[2, j] * qj
                        sw0 += J[3, j] * qj
                        sw1 += J[4, j] * qj
                        sw2 += J[5, j] * qj
                vk0, vk1, vk2 = J[0, k], J[1, k], J[2, k]
                wk0, wk1, wk2 = J[3, k], J[4, k], J[5, k]
                dl0, dl1, dl2, da0, da1, da2 = _motion_cross(vk0, vk1, vk2, wk0, wk1, wk2,  # J_k x S_k
                                                             sv0, sv1, sv2, sw0, sw1, sw2)
                # d(v + w x x)/dq_k = dl + da x x + omega x jac_p[:, k]
                p0, p1, p2 = jac_p[l, 0, k], jac_p[l, 1, k], jac_p[l, 2, k]
                e0 = dl0 + da1 * x2 - da2 * x1 + o1 * p2 - o2 * p1
                e1 = dl1 + da2 * x0 - da0 * x2 + o2 * p0 - o0 * p2
                e2 = dl2 + da0 * x1 - da1 * x0 + o0 * p1 - o1 * p0
                total = g0 * e0 + g1 * e1 + g2 * e2
            # through qdot(q): jac_p d_qdot[:, k]
            for j in range(nv):
                total += (g0 * jac_p[l, 0, j] + g1 * jac_p[l, 1, j] + g2 * jac_p[l, 2, j]) * d_qdot[j, k]
            out[k] += total


@njit(cache=True, error_model="numpy")
def desired_velocity_jacobian(dJ, J, J_pinv, JJt_inv, task_velocity, qdot, out):
    """``out`` (nv, nv) ``= d qdot / dq`` for ``qdot = J^+ xdot_d``, ``J^+ = J^T (J J^T + lambda^2)^-1``.

    ``d(J^+ y)/dq_k = dJ_k^T z - J^+ (dJ_k qdot + J dJ_k^T z)``, ``z = (J J^T + lambda^2)^-1 y``,
    at fixed ``lambda``. Reference: ``measures.collidability._desired_velocity_jacobian``.
    """
    m, nv = J.shape
    z = JJt_inv @ task_velocity
    u = np.zeros(m)
    for k in range(nv):
        for j in range(nv):
            t = 0.0
            for r in range(m):
                t += dJ[r, j, k] * z[r]
            out[j, k] = t
        for r in range(m):
            acc = 0.0
            for j in range(nv):
                acc += dJ[r, j, k] * qdot[j] + J[r, j] * out[j, k]
            u[r] = acc
        for j in range(nv):
            acc = 0.0
            for r in range(m):
                acc += J_pinv[j, r] * u[r]
            out[j, k] -= acc


@njit(cache=True, error_model="numpy")
def place_points(joint_poses, center_joint, rotation_joint, centers, rotations):
    """World centres ``R c + t`` (L, 3) and rotations ``R R_c`` (L, 3, 3) from (L, 4, 4) joint poses."""
    for l in range(joint_poses.shape[0]):
        for i in range(3):
            acc = joint_poses[l, i, 3]
            for j in range(3):
                acc += joint_poses[l, i, j] * center_joint[l, j]
            centers[l, i] = acc
            for c in range(3):
                acc = 0.0
                for j in range(3):
                    acc += joint_poses[l, i, j] * rotation_joint[l, j, c]
                rotations[l, i, c] = acc


@njit(cache=True, error_model="numpy")
def damped_pseudo_inverse(J, threshold, max_damping, JJt_inv, J_pinv):
    """``J^+ = J^T (J J^T + lambda^2 I)^-1`` into ``J_pinv``, ``(J J^T + lambda^2 I)^-1`` into ``JJt_inv``.

    ``H = sqrt(det(J J^T))``; ``lambda^2 = max_damping^2 (1 - (H / threshold)^2)`` below
    ``threshold``, else 0. Returns ``(H, lambda^2)``. Reference: the numpy lines of
    :func:`collidability.reference.kinematics.update_pseudo_inverse`.
    """
    m = J.shape[0]
    JJt = J @ J.T
    H = math.sqrt(max(np.linalg.det(JJt), 0.0))
    lambda2 = 0.0
    if H < threshold:
        ratio = H / threshold
        lambda2 = max_damping * max_damping * (1.0 - ratio * ratio)
    for i in range(m):
        JJt[i, i] += lambda2
    JJt_inv[:, :] = np.linalg.inv(JJt)
    J_pinv[:, :] = J.T @ JJt_inv
    return H, lambda2


@njit(cache=True, error_model="numpy")
def manipulability_gradient(JJt_inv, J, dJ, H, out):
    """``out[k] = H tr((J J^T)^-1 J dJ_k^T)`` (nv,). Reference: the einsum of ``ManipulabilityMeasure``."""
    m, nv = J.shape
    weights = JJt_inv @ J  # (m, nv)
    for k in range(nv):
        acc = 0.0
        for r in range(m):
            for j in range(nv):
                acc += weights[r, j] * dJ[r, j, k]
        out[k] = H * acc


@njit(cache=True)
def adopt_step(q_row, v_row, frame_pose, frame_drift, task_rows, q, v, ee_rotation, task_drift):
    """:meth:`RobotState.adopt_compiled_step`'s copies in one call: ``q``, ``v`` from the step's
    rows, the frame's rotation (world from frame) and the task rows' drift ``dJ v`` from its pass."""
    for i in range(q.shape[0]):
        q[i] = q_row[i]
    for i in range(v.shape[0]):
        v[i] = v_row[i]
    for r in range(3):
        for c in range(3):
            ee_rotation[r, c] = frame_pose[r, c]
    for r in range(task_rows.shape[0]):
        task_drift[r] = frame_drift[task_rows[r]]
