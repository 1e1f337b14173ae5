"""A plain, per-pair implementation of Eqs. 10-33, written as the paper writes them.

It follows the paper's own construction (the rotation of Eqs. 22-24 by Rodrigues' formula,
the points ``x_ip, x_jp, x_ib, x_jb`` of Eqs. 20-21 and 27-28, the angle of Eq. 29) and shares
no code with the vectorised :mod:`collidability.reference.collidability` or the compiled kernel,
so tests can hold both against it. The undefined cases follow the same documented conventions.
"""

from __future__ import annotations

import math

import numpy as np

from ..measures.collidability import (
    DEFAULT_DISTANCE_FLOOR,
    DEFAULT_PHI_MAX,
    DEFAULT_RIM_SMOOTHING,
    DEFAULT_STILL_SPEED,
)


def _soft_inverse(d: float, floor: float) -> float:
    return 1.0 / d if d >= floor else 2.0 / floor - d / floor**2


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def boundary_points(x_c, v_c, Q, Qi_inv, R_i, x_ic, x_jc):
    """``(t_b, v_b, x_ib, x_jb)`` of Eqs. 22-28 for a non-colliding pair."""
    Qv, Qx = Q @ v_c, Q @ x_c
    k = np.cross(Qv, -Qx)
    if np.linalg.norm(k) < 1e-12 * np.linalg.norm(Qv) * np.linalg.norm(Qx):
        helper = np.eye(3)[int(np.argmin(np.abs(Qx)))]
        k = np.cross(Qx, helper)
    k = k / np.linalg.norm(k)  # Eq. 22
    nQx = np.linalg.norm(Qx)
    cos_a = float(np.dot(Qv, -Qx) / (np.linalg.norm(Qv) * nQx))
    phi_hat = math.acos(max(-1.0, min(1.0, cos_a))) - math.acos(math.sqrt(nQx**2 - 1) / nQx)  # Eq. 23
    v_b = np.linalg.solve(Q, _rodrigues(k, phi_hat) @ Qv)  # Eq. 24
    Qvb = Q @ v_b
    t_b = float(np.dot(Qvb, -Qx) / np.dot(Qvb, Qvb))  # Eq. 25
    x_b = x_c + t_b * v_b  # Eq. 26
    M = R_i @ Qi_inv @ Q
    x_ib = x_ic + M @ x_b  # Eq. 27
    x_jb = x_jc + (M - np.eye(3)) @ x_b  # Eq. 28
    return t_b, v_b, x_ib, x_jb


def reference_pair_collidability(link_center, link_rotation, link_radii, obstacle_center, obstacle_radius,
                                 relative_velocity, phi_max=DEFAULT_PHI_MAX,
                                 distance_floor=DEFAULT_DISTANCE_FLOOR, still_speed=DEFAULT_STILL_SPEED,
                                 rim_smoothing=DEFAULT_RIM_SMOOTHING):
    """``(c_ij, branch_name)`` for one pair by the paper's equations; world-frame inputs."""
    x_ic = np.asarray(link_center, float)
    R_i = np.asarray(link_rotation, float)
    r = np.asarray(link_radii, float)
    x_jc = np.asarray(obstacle_center, float)
    v_c = np.asarray(relative_velocity, float)
    Qi_inv = np.diag(r)
    S_inv = np.eye(3) * float(obstacle_radius)
    Q = np.linalg.inv(Qi_inv + S_inv) @ R_i.T  # Eq. 10
    x_c = x_jc - x_ic  # Eq. 12
    Qx, Qv = Q @ x_c, Q @ v_c
    if np.dot(Qx, Qx) <= 1.0:
        depth = 1.0 - np.linalg.norm(Qx)
        return 2.0 / distance_floor + depth * float(np.min(r + obstacle_radius)) / distance_floor**2, "penetration"
    speed = float(np.linalg.norm(v_c))
    if speed == 0.0:
        return 0.0, "zero"
    weight = 1.0 if speed >= still_speed else 3 * (speed / still_speed) ** 2 - 2 * (speed / still_speed) ** 3
    a, b, c = float(Qv @ Qv), float(Qv @ Qx), float(Qx @ Qx - 1.0)
    if b < 0 and b * b - a * c >= 0:  # Eq. 16
        t_p = (-b - math.sqrt(b * b - a * c)) / a  # Eq. 18
        x_p = x_c + t_p * v_c  # Eq. 19
        M = R_i @ Qi_inv @ Q
        x_ip = x_ic + M @ x_p  # Eq. 20
        x_jp = x_jc + (M - np.eye(3)) @ x_p  # Eq. 21
        value = _soft_inverse(float(np.linalg.norm(x_ip - x_jp)), distance_floor)
        p = np.linalg.norm(np.cross(Qx, Qv)) / np.linalg.norm(Qv)  # the ray's miss distance from the centre
        r = (1 - p * p) / rim_smoothing if rim_smoothing > 0 else 1.0
        if r < 1.0:  # the rim blend: towards the grazing value, rotating v_c out to the rim
            _, _, x_ib, x_jb = boundary_points(x_c, v_c, Q, Qi_inv, R_i, x_ic, x_jc)
            rim = _soft_inverse(float(np.linalg.norm(x_ib - x_jb)), distance_floor)
            value = rim + r * r * (3 - 2 * r) * (value - rim)
        return weight * value, "collision"
    _, _, x_ib, x_jb = boundary_points(x_c, v_c, Q, Qi_inv, R_i, x_ic, x_jc)
    gap = x_ib - x_jb
    cos_phi = float(np.dot(v_c, gap) / (np.linalg.norm(v_c) * np.linalg.norm(gap)))
    phi = math.acos(max(-1.0, min(1.0, cos_phi)))  # Eq. 29
    if phi > phi_max:
        return 0.0, "zero"
    g0 = _soft_inverse(float(np.linalg.norm(gap)), distance_floor)  # Eq. 31, with gdot(0) = 0
    s = phi / phi_max
    return weight * g0 * (1 - 3 * s**2 + 2 * s**3), "spline"  # Eq. 32
