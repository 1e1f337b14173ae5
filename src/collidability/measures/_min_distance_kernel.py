"""Compiled value and gradient of the min-distance baseline from its pair distances.

:func:`collidability.reference.min_distance.value_and_gradient` is the numpy version it is
tested against (``tests/test_kernels.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._kinematics_kernel import place_points
from ..engines._chain_kernel import joint_placements
from ..geometry._distance_kernel import polish_ellipsoid_sphere
from ..geometry._primitive_kernel import DISTANCE, EXACT, PAIR_SIZE, primitive_pairs


@njit(cache=True, error_model="numpy")
def value_and_gradient(distances, witness, normals, joint_jacobians, support, floor, gradient):
    """``sum_ij soft_inverse(d_ij)`` and its gradient (nv,) into ``gradient``.

    ``distances`` (L, K) [m]; ``witness`` (L, K, 3) the link's witness points and ``normals``
    (L, K, 3) the unit normals from link to obstacle, world frame; ``joint_jacobians`` (6, nv) the
    WORLD-frame joint Jacobian; ``support`` (L, nv) 0/1, the DoFs that move each link.
    ``dd/dtheta = -(n . J_v + (p x n) . J_w)`` on the link's DoFs; below ``floor`` (and through
    penetration) ``1/d`` continues as its tangent line (``collidability.measures.base.soft_inverse``).
    """
    L, K = distances.shape
    nv = gradient.shape[0]
    for j in range(nv):
        gradient[j] = 0.0
    value = 0.0
    for li in range(L):
        lx = ly = lz = ax = ay = az = 0.0  # sum_k w_k n_k and sum_k w_k (p_k x n_k)
        for k in range(K):
            d = distances[li, k]
            if d >= floor:
                value += 1.0 / d
                weight = -1.0 / (d * d)
            else:
                value += 2.0 / floor - d / (floor * floor)
                weight = -1.0 / (floor * floor)
            nx, ny, nz = normals[li, k, 0], normals[li, k, 1], normals[li, k, 2]
            px, py, pz = witness[li, k, 0], witness[li, k, 1], witness[li, k, 2]
            lx += weight * nx
            ly += weight * ny
            lz += weight * nz
            ax += weight * (py * nz - pz * ny)
            ay += weight * (pz * nx - px * nz)
            az += weight * (px * ny - py * nx)
        for j in range(nv):
            if support[li, j] != 0.0:
                gradient[j] -= (lx * joint_jacobians[0, j] + ly * joint_jacobians[1, j] + lz * joint_jacobians[2, j]
                                + ax * joint_jacobians[3, j] + ay * joint_jacobians[4, j] + az * joint_jacobians[5, j])
    return value


@njit(cache=True, error_model="numpy")
def place_links_at(model_int, model_float, work, q, joints, center_joint, rotation_joint, poses, link_poses, centers,
                   rotations):
    """The link ellipsoids' centres (L, 3) and rotations (L, 3, 3), world frame, at configuration
    ``q``: the chain kernel's forward kinematics into ``poses`` (n, 4, 4), each link's joint pose
    into ``link_poses`` (L, 4, 4), then the ellipsoids placed on them."""
    joint_placements(model_int, model_float, work, q, poses)
    for li in range(joints.shape[0]):
        link_poses[li] = poses[joints[li]]
    place_points(link_poses, center_joint, rotation_joint, centers, rotations)


@njit(cache=True, error_model="numpy")
def distances_along(model_int, model_float, work, qs, joints, center_joint, rotation_joint, radii, sphere_centers,
                    sphere_radii, iterations, distances):
    """The link-ellipsoid to obstacle-sphere signed distances at each configuration of ``qs``
    (S, nq), with the spheres at ``sphere_centers`` (S, K, 3), into ``distances`` (S, L, K):
    :meth:`MinDistanceMeasure.compute_distances` (its ellipsoid geometry) at S poses in one call
    (the chain kernel's forward kinematics, then the exact ellipsoid-sphere solve). Returns False
    where the solve leaves a pair (a centre on an ellipsoid's medial axis: coal's case), and the
    caller then computes those poses in Python."""
    n, L = model_int.shape[1], joints.shape[0]
    K = sphere_radii.shape[0]
    poses = np.empty((n, 4, 4))
    link_poses = np.empty((L, 4, 4))
    centers, rotations = np.empty((L, 3)), np.empty((L, 3, 3))
    solved = np.empty((L, K), np.bool_)
    witness, normal = np.empty((L, K, 3)), np.empty((L, K, 3))
    for s in range(qs.shape[0]):
        place_links_at(model_int, model_float, work, qs[s], joints, center_joint, rotation_joint, poses, link_poses,
                       centers, rotations)
        polish_ellipsoid_sphere(radii, rotations, centers, sphere_centers[s], sphere_radii, iterations, solved,
                                distances[s], witness, normal)
        for li in range(L):
            for k in range(K):
                if not solved[li, k]:
                    return False
    return True


@njit(cache=True, error_model="numpy")
def primitive_distances_along(model_int, model_float, work, qs, joints, center_joint, rotation_joint, radii,
                              link_joints, kinds, sizes, positions, frames, iterations, distances):
    """The link-ellipsoid to primitive (box, capsule, convex mesh) signed distances at each
    configuration of ``qs`` (S, nq), the primitives at ``positions`` (S, K, 3) with ``frames``
    (S, K, 3, 3), into ``distances`` (S, L, K): :func:`distances_along` for the primitive block (the
    exact solve of :func:`collidability.geometry._primitive_kernel.primitive_pairs`; a link on
    joint 0 is the mount, ``inf``). Returns False where a pair does not certify (a penetration:
    coal's depth), and the caller then computes those poses in Python."""
    n, L = model_int.shape[1], joints.shape[0]
    K = kinds.shape[0]
    poses = np.empty((n, 4, 4))
    link_poses = np.empty((L, 4, 4))
    centers, rotations = np.empty((L, 3)), np.empty((L, 3, 3))
    records = np.empty((L, K, PAIR_SIZE))
    for s in range(qs.shape[0]):
        place_links_at(model_int, model_float, work, qs[s], joints, center_joint, rotation_joint, poses, link_poses,
                       centers, rotations)
        primitive_pairs(centers, rotations, radii, link_joints, kinds, sizes, positions[s], frames[s], iterations,
                        records)
        for li in range(L):
            for k in range(K):
                if records[li, k, EXACT] < 0.5:
                    return False
                distances[s, li, k] = records[li, k, DISTANCE]
    return True
