"""The simulated control loop in one compiled call: state update, measures, the paper's law,
logging and integration, for a chunk of steps.

It chains the kernels that the per-step Python path calls one at a time, in the same order and
on the same arrays: :func:`~collidability.engines._chain_kernel.state_terms` (CRBA, RNEA, the
Jacobians and their time variation), :func:`~collidability._kinematics_kernel.damped_pseudo_inverse`,
the subtask gradients (:func:`~collidability.measures._collidability_kernel.collidability_and_gradient`,
Eqs. 10-34; :func:`~collidability._kinematics_kernel.manipulability_gradient`), ``gdot``,
:func:`~collidability.control._control_kernel.control_torque` (Eqs. 41-47), the safety filter's step
(:func:`~collidability.control._filter_kernel.filter_step`) and
:func:`~collidability.engines._chain_kernel.integrate_chain`. Each step's record goes straight
into the log's preallocated arrays. :mod:`collidability.compiled_loop` drives it and
``tests/test_compiled_loop.py`` holds it to the Python path (``Simulator(loop="python")``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from numba import literal_unroll, njit, types
from numba.experimental import structref

from ._kinematics_kernel import damped_pseudo_inverse, manipulability_gradient, place_points, task_jacobian_derivative
from .control import _filter_kernel
from .control._control_kernel import control_torque
from .control.safety_settings import RECORD_SLOTS
from .engines._chain_kernel import integrate_chain, state_offsets, state_terms
from .geometry._distance_kernel import half_space_pairs, polish_ellipsoid_sphere
from .geometry._primitive_kernel import DISTANCE, EXACT, NORMAL, WITNESS, primitive_pairs
from .measures._collidability_kernel import collidability_and_gradient
from .measures._min_distance_kernel import value_and_gradient

COLLIDABILITY, MANIPULABILITY, MIN_DISTANCE = 0, 1, 2  # subtask kinds
# the safety filter: none, solved here, its QP in Python, or all of it in Python (a user's barriers)
NO_FILTER, SOLVE_FILTER, TEST_FILTER, PYTHON_FILTER = 0, 1, 2, 3
# what run_steps returns with the step index
RUNNING, DONE, BAD_TORQUE, DIVERGED, PYTHON_STEP, FILTER_STEP, ENGINE_STEP = 0, 1, 2, 3, 4, 5, 6
# run_steps' integrator: the chain's semi-implicit Euler or RK4 step, or the caller's engine (MuJoCo)
EULER, RK4, EXTERNAL = 0, 1, 2


class ChainArrays(NamedTuple):
    """The compiled chain and the state's buffers (owners: :class:`~collidability.engines.chain.ChainDynamics`,
    :class:`~collidability.state.RobotState`'s ``kernel_buffers``); ``terms`` gets the state pass."""

    model_int: np.ndarray
    model_float: np.ndarray
    work: np.ndarray
    scratch: np.ndarray
    frame: np.ndarray
    terms: np.ndarray


class TaskTerms(NamedTuple):
    """The task's rows and the pseudo-inverse's damping (owners: the robot and the state)."""

    task_rows: np.ndarray
    ee_mask: np.ndarray
    ancestor: np.ndarray
    threshold: float
    max_damping: float
    singular_manipulability: float


class DesiredGrid(NamedTuple):
    """The desired end-effector position, velocity and acceleration on the step grid (n, 3) (owner:
    the trajectory)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class SphereGrid(NamedTuple):
    """The scene's spheres on the step grid: positions, velocities, accelerations (n, K, 3) and radii
    (K,) (owner: the scene's sample)."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    radii: np.ndarray


class SubtaskArrays(NamedTuple):
    """The subtasks' kinds and gains and the obstacle measure's links and parameters (owners: the
    controller and its measures)."""

    link_joints: np.ndarray
    center_joint: np.ndarray
    rotation_joint: np.ndarray
    link_radii: np.ndarray
    link_support: np.ndarray
    measure_params: np.ndarray
    kinds: np.ndarray
    gains: np.ndarray
    newton_iterations: int


class LawGains(NamedTuple):
    """The law's gains and limits (owner: the controller); ``hold_damping >= 0`` runs the hold law."""

    kp: np.ndarray
    kv: np.ndarray
    kn: np.ndarray
    tau_max: np.ndarray
    filter_time: float
    speed_limits: np.ndarray
    hold_damping: float


class CarriedState(NamedTuple):
    """What one call hands the next: ``q``, ``v`` (advanced in place), and ``gdot``'s history
    ``g_prev`` and ``memory = (has g_prev, t_prev)``."""

    q: np.ndarray
    v: np.ndarray
    g_prev: np.ndarray
    memory: np.ndarray


class StepBuffers(NamedTuple):
    """The step's work arrays (owner: :class:`~collidability.compiled_loop.StepKernel`)."""

    J: np.ndarray
    J_pinv: np.ndarray
    JJt_inv: np.ndarray
    dJ_task: np.ndarray
    ee_position: np.ndarray
    task_velocity: np.ndarray
    link_poses: np.ndarray
    centers: np.ndarray
    rotations: np.ndarray
    values: np.ndarray
    labels: np.ndarray
    phis: np.ndarray
    sums: np.ndarray
    jac_p: np.ndarray
    jac_w: np.ndarray
    link_velocity: np.ndarray
    d_qdot: np.ndarray
    gradient: np.ndarray
    solved: np.ndarray
    witness: np.ndarray
    normals: np.ndarray
    distances: np.ndarray
    g: np.ndarray
    gdot: np.ndarray
    xddot_ref: np.ndarray
    tau_R: np.ndarray
    edot_N: np.ndarray
    tau_N: np.ndarray
    tau: np.ndarray
    q_next: np.ndarray
    v_next: np.ndarray


class LogRows(NamedTuple):
    """The log's per-step arrays the kernel writes, named as their
    :class:`~collidability.simulation_log.SimulationLog` fields (the owner builds the bundle by
    these names; ``measures`` (S, n) the subtasks' values)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_R: np.ndarray
    tau_N: np.ndarray
    tau_N_applied: np.ndarray
    x_e: np.ndarray
    x_d: np.ndarray
    error: np.ndarray
    edot_N: np.ndarray
    g: np.ndarray
    gdot: np.ndarray
    alpha_tau: np.ndarray
    scale: np.ndarray
    manipulability: np.ndarray
    measures: np.ndarray
    saturated: np.ndarray
    infeasible: np.ndarray
    damped: np.ndarray
    penetration: np.ndarray
    speed_limited: np.ndarray
    tau_nominal: np.ndarray


class FilterLog(NamedTuple):
    """The log's ``safety_*`` arrays the kernel copies the filter's record into (:func:`_log_filter`):
    ``active_rows`` (n, R), and per logged scalar of the record, ``(slot, array)``: its slot in
    the kernel's record (``control.safety_settings.RECORD_SLOTS``) and its ``safety_<name>`` array
    (n,) of any dtype. The owner builds it by name (:func:`filter_log`), so a new logged field of
    the record needs no change here."""

    active_rows: np.ndarray
    fields: tuple


#: The names :class:`LogRows` is built by, in their order.
LOG_ROW_FIELDS = tuple(LogRows.__annotations__)


def filter_log(arrays: Mapping[str, np.ndarray], logged: Sequence[str]) -> FilterLog:
    """:class:`FilterLog` on ``arrays`` (the log's arrays by name) for the record fields ``logged``
    (each with a ``safety_<name>`` array)."""
    return FilterLog(arrays["safety_active_rows"],
                     tuple((RECORD_SLOTS.index(name), arrays["safety_" + name]) for name in logged
                           if name in RECORD_SLOTS))


@njit(cache=True, error_model="numpy", inline="always")  # inlined in run_bundled: no call across ~150 arrays
def run_steps(k_start, k_stop, n_steps, dt, integrator, divergence_speed, chain, task, desired, spheres, half_spaces,
              primitives, subtasks, law, python_at, safety_mode, safety, keep_task, stop_when_filtered, carried,
              buffers, log, safety_log):
    """Steps ``k_start`` to ``k_stop - 1`` of :meth:`collidability.simulation.Simulator.run`'s loop.

    Returns ``(k, status)``: :data:`RUNNING` with ``k = k_stop``, or earlier with
    ``stop_when_filtered`` (call again from there),
    :data:`PYTHON_STEP` when step k needs the Python path (a min-distance pair that only coal
    solves, or ``python_at[k]``; nothing of step k is logged or kept, and ``g_prev``, ``memory``
    are as before it), :data:`FILTER_STEP` when the safety filter must run at step k in Python
    (``filter_step`` returned ``NEEDS_PYTHON``; the nominal's row is logged, ``terms`` and the
    task buffers hold the state; the caller filters, integrates and calls again from k + 1),
    :data:`ENGINE_STEP` after step k is logged with ``integrator`` :data:`EXTERNAL` (the caller's
    engine integrates, sets ``q``, ``v`` and calls again from k + 1),
    :data:`DONE` once step ``n_steps`` is logged, :data:`BAD_TORQUE` when the torque at step k is
    not finite (rows before k logged; ``tau`` holds it), or :data:`DIVERGED` when the integration
    after step k left ``q`` non-finite or ``|v|`` above ``divergence_speed`` (row k logged; ``q_next``
    and ``v_next`` hold the state). ``q``, ``v`` are the state at ``k_start`` and are advanced in
    place; ``g_prev`` and ``memory = (has g_prev, t_prev)`` carry ``gdot``'s history across calls.
    ``integrator``: :data:`EULER`, :data:`RK4` or :data:`EXTERNAL`.
    ``hold_damping >= 0`` runs :class:`~collidability.control.hold.HoldController`'s law instead of
    the paper's (no subtasks then); -1 runs the paper's. ``safety_mode``: :data:`NO_FILTER`,
    :data:`SOLVE_FILTER` (the filter's whole step here), :data:`TEST_FILTER` (its QP in Python) or
    :data:`PYTHON_FILTER` (all of it in Python: the filter has a user's barriers; every step then
    returns :data:`FILTER_STEP`);
    ``safety``: the filter's :class:`~collidability.control._filter_kernel.FilterBundles`
    (:meth:`SafetyFilter.kernel_bundles`);
    ``half_spaces = (normals (K_h, 3), offsets (n, K_h), velocities (n, K_h, 3), accelerations
    (n, K_h, 3))``: the scene's half-spaces on the grid (the min-distance measure, the filter
    and, in its nearest-point reading, the collidability measure read them); ``primitives = (kinds (K_p,), sizes
    (K_p, W), positions (n, K_p, 3), frames (n, K_p, 3, 3), velocities (n, K_p, 3), accelerations
    (n, K_p, 3), bounding (K_p,), angular velocities (n, K_p, 3), records (L, K_p, PAIR_SIZE))``:
    the boxes, capsules and meshes on the grid (:class:`~collidability.obstacles.PrimitiveBlock`) and the min-distance measure's pair
    records; ``distances`` (L, K + K_h + K_p): the min-distance measure's pair distances,
    spheres, then half-spaces, then primitives;
    ``keep_task``: the controller has a task (the hold law keeps none); ``stop_when_filtered``:
    return :data:`RUNNING` after the first step where the filter changed the torque (integrated;
    the look-ahead's check is armed by it); ``safety_log``: the log's ``safety_*`` arrays (:class:`FilterLog`).

    The other arguments are named bundles, one per owner: ``chain`` (:class:`ChainArrays`), ``task``
    (:class:`TaskTerms`), ``desired`` (:class:`DesiredGrid`), ``spheres`` (:class:`SphereGrid`),
    ``subtasks`` (:class:`SubtaskArrays`), ``law`` (:class:`LawGains`), ``carried``
    (:class:`CarriedState`), ``buffers`` (:class:`StepBuffers`) and ``log`` (:class:`LogRows`);
    ``python_at`` (n,) marks the steps that must run in Python.
    """
    model_int, model_float, work, scratch, frame, terms = chain
    task_rows, ee_mask, ancestor, threshold, max_damping, singular_manipulability = task
    xd, xd_dot, xd_ddot = desired
    obstacle_positions, obstacle_velocities, obstacle_accelerations, obstacle_radii = spheres
    link_joints, center_joint, rotation_joint, link_radii, link_support, measure_params, kinds, gains, \
        newton_iterations = subtasks
    kp, kv, kn, tau_max, filter_time, speed_limits, hold_damping = law
    q, v, g_prev, memory = carried
    (J, J_pinv, JJt_inv, dJ_task, ee_position, task_velocity, link_poses, centers, rotations, values, labels, phis,
     sums, jac_p, jac_w, link_velocity, d_qdot, gradient, solved, witness, normals, distances, g, gdot, xddot_ref,
     tau_R, edot_N, tau_N, tau, q_next, v_next) = buffers
    (log_t, log_q, log_dq, log_tau, log_tau_R, log_tau_N, log_tau_N_applied, log_x_e, log_x_d, log_error, log_edot_N,
     log_g, log_gdot, log_alpha, log_scale, log_manipulability, log_measures, log_saturated, log_infeasible,
     log_damped, log_penetration, log_speed_limited, log_tau_nominal) = log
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
    plane_normals, plane_offsets, plane_velocities, plane_accelerations = half_spaces
    K_h = plane_offsets.shape[1]
    (box_kinds, box_sizes, box_positions, box_frames, box_velocities, box_accelerations, box_bounding, box_spins,
     records) = primitives
    K_p = box_kinds.shape[0]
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
        shared_fresh = safety.shared.fresh
        shared_fresh[0] = False  # the min-distance measure's pass, once solved this step, serves the filter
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
                    if L > 0 and values.shape[1] > 0:  # spheres, or shapes it reads (params[5])
                        for li in range(L):
                            link_poses[li] = poses[link_joints[li]]
                        place_points(link_poses, center_joint, rotation_joint, centers, rotations)
                        value, pen = collidability_and_gradient(
                            centers, rotations, link_radii, link_support, ancestor, J_world, J, J_pinv, JJt_inv, dJ_task,
                            task_velocity, obstacle_positions[k], obstacle_velocities[k], obstacle_radii,
                            (link_joints, plane_normals, plane_offsets[k], plane_velocities[k], box_kinds, box_sizes,
                             box_positions[k], box_frames[k], box_velocities[k], box_spins[k]),
                            measure_params, values, labels, phis, sums, jac_p, jac_w, link_velocity,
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
                                                newton_iterations, solved, distances, witness, normals)
                        for li in range(L):
                            for o in range(K):
                                if not solved[li, o]:  # a centre on the medial axis: coal's case, in Python
                                    return k, PYTHON_STEP
                    if L > 0 and K == 0 and K_h + K_p > 0:
                        for li in range(L):
                            link_poses[li] = poses[link_joints[li]]
                        place_points(link_poses, center_joint, rotation_joint, centers, rotations)
                    if L > 0 and K_h > 0:
                        half_space_pairs(centers, rotations, link_radii, link_joints, plane_normals, plane_offsets[k], K,
                                         distances, witness, normals)
                    if L > 0 and K_p > 0:
                        primitive_pairs(centers, rotations, link_radii, link_joints, box_kinds, box_sizes,
                                        box_positions[k], box_frames[k], newton_iterations, records)
                        for li in range(L):
                            for o in range(K_p):
                                if records[li, o, EXACT] < 0.5:  # not certified (penetration): coal's, in Python
                                    return k, PYTHON_STEP
                                col = K + K_h + o
                                distances[li, col] = records[li, o, DISTANCE]
                                for i in range(3):
                                    witness[li, col, i] = records[li, o, WITNESS + i]
                                    normals[li, col, i] = records[li, o, NORMAL + i]
                    if L > 0 and K + K_h + K_p > 0:
                        shared_fresh[0] = True
                        for li in range(L):
                            for o in range(K + K_h + K_p):
                                if distances[li, o] <= 0.0:
                                    penetrating += 1
                        value = value_and_gradient(distances, witness, normals, J_world, link_support,
                                                   measure_params[1], gradient)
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
        filter_status = _filter_kernel.TRANSPARENT
        links, joints, pairs, user, chain, params, rows, qp, out, active, filtered, shared = safety
        if safety_mode != NO_FILTER:
            for j in range(nv):
                log_tau_nominal[k, j] = tau[j]
        if safety_mode == PYTHON_FILTER:  # the user's rows are Python's: the filter runs there
            filter_status = _filter_kernel.NEEDS_PYTHON
        elif safety_mode != NO_FILTER:
            filter_status = _filter_kernel.filter_step(
                (M, N, q, v, J_world, terms[o_dJ: o_fpose].reshape((6, nv)), poses, J),
                ((obstacle_positions[k], obstacle_velocities[k], obstacle_accelerations[k], obstacle_radii),
                 (plane_normals, plane_offsets[k], plane_velocities[k], plane_accelerations[k]),
                 (box_kinds, box_sizes, box_positions[k], box_frames[k], box_velocities[k], box_accelerations[k],
                  box_bounding, box_spins[k])), links,
                joints, pairs, user, chain, params, log_tau_nominal[k], keep_task and hold_damping < 0.0,
                safety_mode == SOLVE_FILTER, rows, qp, filtered, out, active, shared)
            _log_filter(safety_log, k, out, active)
            if filter_status == _filter_kernel.FILTERED:
                for j in range(nv):
                    tau[j] = filtered[j]
        # the log row (SimulationLog.record)
        log_t[k] = t
        for j in range(nq):
            log_q[k, j] = q[j]
        for j in range(nv):
            log_dq[k, j] = v[j]
            log_tau[k, j] = tau[j]
            if safety_mode == NO_FILTER:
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
        if filter_status == _filter_kernel.NEEDS_PYTHON:  # coal's link-link rows, or a QP solved in Python
            return k, FILTER_STEP
        if k == n_steps:
            return k, DONE
        if integrator == EXTERNAL:  # the caller's engine integrates from the logged row
            return k, ENGINE_STEP
        integrate_chain(model_int, model_float, work, scratch, q, v, tau, dt, integrator == RK4, q_next, v_next)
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
        if stop_when_filtered and filter_status == _filter_kernel.FILTERED:
            return k + 1, RUNNING
    return k_stop, RUNNING


@njit(cache=True, error_model="numpy")
def _log_filter(safety_log, k, out, active):
    """The filter's record at step k (:meth:`SimulationLog.record_safety` but ``tau``): each
    logged slot into its array (a bool array takes ``slot != 0``, an int array the integer)."""
    for i in range(active.shape[0]):
        safety_log.active_rows[k, i] = active[i]
    for entry in literal_unroll(safety_log.fields):
        entry[1][k] = out[entry[0]]


@njit(cache=True)
def load_step(q, v, positions, velocities, accelerations, radii, q_row, v_row, grid, radii_row):
    """:class:`~collidability.compiled_loop.CompiledStep`'s inputs in one call: ``q`` (nq,) and
    ``v`` (nv,) into ``q_row`` and ``v_row``, and the spheres' (K_s, 3) positions, velocities,
    accelerations and (K_s,) radii into row 1 of ``grid`` (3, 2, K_s, 3) and ``radii_row``.
    Returns whether every entry of ``q`` and ``v`` is finite."""
    finite = True
    for i in range(q.shape[0]):
        q_row[i] = q[i]
        finite = finite and math.isfinite(q[i])
    for i in range(v.shape[0]):
        v_row[i] = v[i]
        finite = finite and math.isfinite(v[i])
    for k in range(radii.shape[0]):
        radii_row[k] = radii[k]
        for j in range(3):
            grid[0, 1, k, j] = positions[k, j]
            grid[1, 1, k, j] = velocities[k, j]
            grid[2, 1, k, j] = accelerations[k, j]
    return finite


@structref.register
class StepBundlesType(types.StructRef):
    """numba's type of :class:`StepBundles`."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class StepBundles(structref.StructRefProxy):
    """:func:`run_steps`' bundles (:data:`BUNDLE_FIELDS`) held as one native object, built once:
    :func:`run_bundled` takes it where ``run_steps`` takes 14 bundles of about 90 arrays, and
    numba reads one object in place of each array at every call (:class:`~collidability.compiled_loop.CompiledStep`
    calls it once per control step). It holds the arrays, not copies: writes into them show."""


#: The :class:`StepBundles` fields, in ``run_steps``' order.
BUNDLE_FIELDS = ("chain", "task", "desired", "spheres", "half_spaces", "primitives", "subtasks", "law", "python_at",
                 "safety", "carried", "buffers", "log", "safety_log")
structref.define_proxy(StepBundles, StepBundlesType, list(BUNDLE_FIELDS))


@njit(cache=True, error_model="numpy")
def run_bundled(k_start, k_stop, n_steps, dt, integrator, divergence_speed, safety_mode, keep_task, stop_when_filtered,
                bundles):
    """:func:`run_steps` on the bundles of ``bundles`` (:class:`StepBundles`) and these scalars."""
    b = bundles
    return run_steps(k_start, k_stop, n_steps, dt, integrator, divergence_speed, b.chain, b.task, b.desired, b.spheres,
                     b.half_spaces, b.primitives, b.subtasks, b.law, b.python_at, safety_mode, b.safety, keep_task,
                     stop_when_filtered, b.carried, b.buffers, b.log, b.safety_log)
