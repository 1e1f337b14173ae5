"""Numpy references of the safety filter's compiled kernels (:mod:`collidability.control._safety_kernel`).

- :func:`obstacle_rows`: the link-obstacle barrier rows (``SafetyFilter.obstacle_rows``), and
  what ``SafetyFilter(..., backend="numpy")`` runs;
- :func:`point_kinematics`: velocity, drift and Jacobian of points on links;
- :func:`self_collision_lower_bounds`: the separating-axis lower bounds of link-link distances.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry.distance import point_distance_hessian, polish_ellipsoid_sphere
from ..vec3 import cross
from .barrier_rows import BarrierRows, empty_rows

if TYPE_CHECKING:
    from ..measures.base import SceneSample
    from ..state import RobotState
    from .safety import SafetyFilter
    from .safety_settings import SafetySettings
    from .self_collision import SelfCollisionPairs


def self_collision_lower_bounds(pairs: SelfCollisionPairs) -> np.ndarray:
    """(P,) a lower bound of each pair's distance at the current :attr:`links` poses [m].

    The gap of the two ellipsoids' projections on the line of their centres,
    ``|c_b - c_a| - sqrt(u^T S_a u) - sqrt(u^T S_b u)`` with ``S = R diag(a^2) R^T`` (each
    ellipsoid's support function along ``u``): a separating-axis bound, tight when the
    closest points lie on that line, and far tighter than bounding spheres for long links.
    """
    links = pairs.links
    a, b = pairs.first, pairs.second
    delta = links.centers[b] - links.centers[a]
    length = np.linalg.norm(delta, axis=1)
    u = delta / np.where(length > 0, length, 1.0)[:, None]
    ua = np.einsum("pji,pj->pi", links.rotations[a], u) * links.radii[a]  # axes of a, scaled
    ub = np.einsum("pji,pj->pi", links.rotations[b], u) * links.radii[b]
    return length - np.linalg.norm(ua, axis=1) - np.linalg.norm(ub, axis=1)


def point_kinematics(filt: SafetyFilter, state: RobotState, link_index: np.ndarray, points: np.ndarray):
    """Numpy reference of ``SafetyFilter.point_kinematics``."""
    masks = filt.constants.support[link_index]  # (P, nv)
    J = state.joint_jacobians[None, :, :] * masks[:, None, :]  # (P, 6, nv)
    twist = J @ state.v  # (P, 6)
    bias = (state.joint_jacobians_dot[None, :, :] * masks[:, None, :]) @ state.v
    omega = twist[:, 3:]
    velocity = twist[:, :3] + cross(omega, points)
    drift = bias[:, :3] + cross(bias[:, 3:], points) + cross(omega, velocity)
    jac = J[:, :3, :] + cross(J[:, 3:, :], points[:, :, None], axis=1)
    return velocity, drift, jac, omega


def moving_twists(filt: SafetyFilter, state: RobotState) -> np.ndarray:
    """(Lm, 6) the filter's moving links' WORLD spatial velocities ``[v, w]`` (their DoFs only)."""
    moving = filt.constants.moving
    return (state.joint_jacobians @ (filt.constants.support[moving] * state.v).T).T


def entering_mask(h: np.ndarray, hdot: np.ndarray, settings: SafetySettings, select: bool) -> np.ndarray:
    """Which rows enter: ``h`` within the activation distance, or closing to 0 within the horizon
    (every row with ``select=False``)."""
    if not select:
        return np.ones_like(h, dtype=bool)
    return (h <= settings.activation_distance) | ((hdot < 0) & (h <= -hdot * settings.horizon))


def entering(h: np.ndarray, hdot: np.ndarray, filt: SafetyFilter, select: bool) -> tuple[np.ndarray, np.ndarray]:
    """The (link, obstacle) indices of the pairs whose rows enter (:func:`entering_mask`)."""
    links, obstacles = np.nonzero(entering_mask(h, hdot, filt.settings, select))
    return links, obstacles


def obstacle_rows(filt: SafetyFilter, state: RobotState, scene: SceneSample, select: bool = True,
                  update_links: bool = True) -> tuple[BarrierRows, float]:
    """Numpy reference of ``SafetyFilter.obstacle_rows`` (the same rows, in the same order), and
    the least link-obstacle distance ``d`` it saw [m] (``inf`` with no pair)."""
    s = filt.settings
    links = filt.links
    nv = filt.robot.nv
    K = len(scene.spheres.radii)
    moving = filt.constants.moving
    if update_links:  # ``filter`` places the links once per step for both kinds of rows
        links.update(state)
    if K == 0 or len(moving) == 0:
        return empty_rows(nv), np.inf
    centers, rotations, radii = links.centers[moving], links.rotations[moving], links.radii[moving]
    solved, distance, witness, normal = polish_ellipsoid_sphere(
        radii, rotations, centers, scene.spheres.positions, scene.spheres.radii)
    if not solved.all():  # an obstacle centre on the medial axis: deep inside; push straight out
        bad = ~solved
        out = scene.spheres.positions[None] - centers[:, None]
        length = np.linalg.norm(out, axis=-1, keepdims=True)
        out = np.where(length > 0, out / np.where(length > 0, length, 1.0), np.array([1.0, 0.0, 0.0]))
        normal[bad] = out[bad]
        distance[bad] = -(radii.min(axis=1)[:, None] + scene.spheres.radii[None])[bad]
        witness[bad] = centers[:, None].repeat(K, axis=1)[bad]
    h_all = distance - s.clearance_margin  # (Lm, K)
    min_distance = float(distance.min())
    # hdot for every pair, from each link's spatial velocity
    twists = moving_twists(filt, state)  # (Lm, 6)
    obs_v = scene.spheres.velocities
    point_v = twists[:, None, :3] + cross(np.broadcast_to(twists[:, None, 3:], (len(moving), K, 3)),
                                          np.broadcast_to(scene.spheres.positions[None], (len(moving), K, 3)))
    hdot_all = np.einsum("lki,lki->lk", normal, obs_v[None] - point_v)
    li, ki = entering(h_all, hdot_all, filt, select)
    if len(li) == 0:
        return empty_rows(nv), min_distance
    link_index = moving[li]
    c = scene.spheres.positions[ki]
    n = normal[li, ki]
    velocity, drift, jac, omega = point_kinematics(filt, state, link_index, c)
    u = obs_v[ki] - velocity
    h, hdot = h_all[li, ki], np.einsum("pi,pi->p", n, u)
    R = rotations[li]
    local = np.einsum("pji,pj->pi", R, c - centers[li])
    witness_local = np.einsum("pji,pj->pi", R, witness[li, ki] - centers[li])
    hess = point_distance_hessian(radii[li], local, witness_local)  # ellipsoid axes
    u_local = np.einsum("pji,pj->pi", R, u)
    acc_o = scene.spheres.accelerations[ki]
    hddot0 = np.einsum("pi,pij,pj->p", u_local, hess, u_local) \
        + np.einsum("pi,pi->p", n, acc_o - drift - 2.0 * cross(omega, u))
    jacobian = -np.einsum("pi,pik->pk", n, jac)
    k = s.barrier_gain
    lower = -hddot0 - 2.0 * k * hdot - k * k * h
    return BarrierRows(jacobian, lower, h, hdot, hddot0, np.zeros(len(h), dtype=int),
                       np.stack([li, scene.spheres.indices[ki]], axis=1)), min_distance
