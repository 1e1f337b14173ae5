"""Exact distances between link ellipsoids and obstacle spheres, and their derivatives.

The ellipsoid-sphere solver serves the min-distance measure and the safety filter; the point
distance Hessian gives the safety filter's barrier curvature term.
"""

from __future__ import annotations

import numpy as np

from ._distance_kernel import polish_ellipsoid_sphere as _polish_kernel

NEWTON_ITERATIONS = 40


def polish_ellipsoid_sphere(radii: np.ndarray, rotations: np.ndarray, centers: np.ndarray,
                            sphere_centers: np.ndarray, sphere_radii: np.ndarray):
    """Exact signed distance, link witness and normal of ellipsoid-sphere pairs, by the compiled
    kernel; :func:`collidability.reference.geometry.polish_ellipsoid_sphere` is its numpy form and
    documents the method.

    Shapes: radii, centers (L, 3); rotations (L, 3, 3); sphere_centers (K, 3); sphere_radii (K,).
    Returns ``(solved (L, K) bool, distance (L, K), witness (L, K, 3), normal (L, K, 3))``.
    """
    L, K = len(centers), len(sphere_radii)
    solved, distance = np.zeros((L, K), dtype=np.bool_), np.zeros((L, K))
    witness, normal = np.zeros((L, K, 3)), np.zeros((L, K, 3))
    _polish_kernel(np.ascontiguousarray(radii, dtype=float), np.ascontiguousarray(rotations, dtype=float),
                   np.ascontiguousarray(centers, dtype=float), np.ascontiguousarray(sphere_centers, dtype=float),
                   np.ascontiguousarray(sphere_radii, dtype=float), NEWTON_ITERATIONS, solved, distance, witness,
                   normal)
    return solved, distance, witness, normal


def point_distance_hessian(radii: np.ndarray, point_local: np.ndarray, witness_local: np.ndarray) -> np.ndarray:
    """(P, 3, 3) Hessian of the signed distance from a point to an ellipsoid, in the ellipsoid's axes.

    With ``y(p)`` the closest surface point, ``y_i = a_i^2 p_i / (a_i^2 + t)``, the signed distance
    ``f`` has gradient ``n = (p - y) / f`` and Hessian ``(I - dy/dp - n n^T) / f``, where implicit
    differentiation of ``sum y_i^2 / a_i^2 = 1`` gives ``dy/dp = diag(a^2 / (a^2 + t)) - u u^T / S``,
    ``u_i = y_i / (a_i^2 + t)``, ``S = sum u_i y_i / a_i^2``. For a sphere of radius ``R`` this
    is ``(I - n n^T) / |p|``. Exact inside and outside; pairs with ``|f|`` below 1e-9 (a point on
    the surface, where the closed form loses its digits) get a zero Hessian.

    Shapes: radii, point_local, witness_local (P, 3), the latter two in the ellipsoid's axes with
    its centre at the origin (``witness_local`` from :func:`polish_ellipsoid_sphere`).
    """
    a2 = radii * radii
    gap = point_local - witness_local
    scaled = witness_local / a2  # the outward level-set gradient at y (up to a factor)
    t = np.einsum("pi,pi->p", gap, scaled) / np.einsum("pi,pi->p", scaled, scaled)  # p - y = t y / a^2
    f = np.where(t >= 0.0, 1.0, -1.0) * np.linalg.norm(gap, axis=1)
    ok = np.abs(f) > 1e-9
    safe_f = np.where(ok, f, 1.0)
    n = gap / safe_f[:, None]
    denom = a2 + t[:, None]
    u = witness_local / denom
    S = np.einsum("pi,pi->p", u, witness_local / a2)
    hessian = np.einsum("pi,pj->pij", u, u) / S[:, None, None]
    hessian[:, [0, 1, 2], [0, 1, 2]] += 1.0 - a2 / denom
    hessian -= np.einsum("pi,pj->pij", n, n)
    hessian /= safe_f[:, None, None]
    hessian[~ok] = 0.0
    return hessian


def half_space_deepest(centers: np.ndarray, rotations: np.ndarray, radii: np.ndarray,
                       normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each link ellipsoid's (L) deepest point along each unit normal (K): ``(s (L, K), p (L, K, 3))``.

    With ``Sigma = R diag(a^2) R^T``, the ellipsoid's support along ``-n`` is ``p = c - Sigma n / s``,
    ``s = sqrt(n^T Sigma n)``; its signed distance to the half-space ``n . x <= b`` is ``n . p - b``
    (the half-space rows and the numpy reference of the compiled distance read it).
    """
    local = np.einsum("lji,kj->lki", rotations, normals)  # R^T n
    scaled = radii[:, None, :] ** 2 * local
    spread = np.sqrt(np.einsum("lki,lki->lk", local, scaled))
    deepest = centers[:, None, :] - np.einsum("lij,lkj->lki", rotations, scaled) / spread[..., None]
    return spread, deepest
