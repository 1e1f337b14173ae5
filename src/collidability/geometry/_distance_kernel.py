"""Compiled (numba) distance solvers; each is the loop form of a numpy reference in ``distance.py``."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MEDIAL_MARGIN = 1e-9  # inside starts this close (relative) to f's pole are left to coal (ellipsoid polish)


@njit(cache=True, error_model="numpy")
def polish_ellipsoid_sphere(radii, rotations, centers, sphere_centers, sphere_radii, iterations,
                            solved, distance, witness, normal):
    """Loop form of :func:`collidability.reference.geometry.polish_ellipsoid_sphere`.

    Newton on ``sum (a_i p_i / (a_i^2 + t))^2 = 1`` per pair, from ``t = 0`` outside and from
    ``max_i (a_i |p_i| - a_i^2)`` inside (the same iteration), stopping early once the step is
    below round-off. Fills ``solved`` (L, K), ``distance`` (L, K), ``witness`` (L, K, 3) and
    ``normal`` (L, K, 3), world frame; medial-axis centres are left unsolved.
    """
    L, K = centers.shape[0], sphere_centers.shape[0]
    p = np.empty(3)
    a2 = np.empty(3)
    y = np.empty(3)
    n = np.empty(3)
    for l in range(L):
        R = rotations[l]
        for i in range(3):
            a2[i] = radii[l, i] * radii[l, i]
        pole = -min(a2[0], min(a2[1], a2[2]))  # f's pole nearest the inside roots
        for k in range(K):
            for i in range(3):  # sphere centre in the ellipsoid's axes
                p[i] = (R[0, i] * (sphere_centers[k, 0] - centers[l, 0]) + R[1, i] * (sphere_centers[k, 1] - centers[l, 1])
                        + R[2, i] * (sphere_centers[k, 2] - centers[l, 2]))
            level = p[0] * p[0] / a2[0] + p[1] * p[1] / a2[1] + p[2] * p[2] / a2[2]
            outside = level > 1.0
            t = 0.0
            if not outside:
                t = radii[l, 0] * abs(p[0]) - a2[0]
                for i in range(1, 3):
                    t = max(t, radii[l, i] * abs(p[i]) - a2[i])
            ok = outside or t > pole * (1.0 - MEDIAL_MARGIN)
            solved[l, k] = ok
            if not ok:
                continue
            for _ in range(iterations):
                f = -1.0
                df = 0.0
                for i in range(3):
                    q = p[i] / (a2[i] + t)
                    f += a2[i] * q * q
                    df -= 2.0 * a2[i] * q * q / (a2[i] + t)
                if not df < 0.0:
                    break
                step = f / df
                t -= step
                if abs(step) <= 1e-16 * (1.0 + abs(t)):
                    break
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
            for i in range(3):
                witness[l, k, i] = centers[l, i] + R[i, 0] * y[0] + R[i, 1] * y[1] + R[i, 2] * y[2]
                normal[l, k, i] = R[i, 0] * n[0] + R[i, 1] * n[1] + R[i, 2] * n[2]
            distance[l, k] = (norm if outside else -norm) - sphere_radii[k]
