"""Exact distances between link ellipsoids and obstacle spheres, and their derivatives.

The ellipsoid-sphere solver serves the min-distance measure and the safety filter; the point
distance Hessian gives the safety filter's barrier curvature term.
"""

from __future__ import annotations

import numpy as np

from ._distance_kernel import MEDIAL_MARGIN
from ._distance_kernel import polish_ellipsoid_sphere as _polish_kernel

NEWTON_ITERATIONS = 40


def polish_ellipsoid_sphere(radii: np.ndarray, rotations: np.ndarray, centers: np.ndarray,
                            sphere_centers: np.ndarray, sphere_radii: np.ndarray):
    """:func:`polish_ellipsoid_sphere_reference` by the compiled kernel (same outputs)."""
    L, K = len(centers), len(sphere_radii)
    solved, distance = np.zeros((L, K), dtype=np.bool_), np.zeros((L, K))
    witness, normal = np.zeros((L, K, 3)), np.zeros((L, K, 3))
    _polish_kernel(np.ascontiguousarray(radii, dtype=float), np.ascontiguousarray(rotations, dtype=float),
                   np.ascontiguousarray(centers, dtype=float), np.ascontiguousarray(sphere_centers, dtype=float),
                   np.ascontiguousarray(sphere_radii, dtype=float), NEWTON_ITERATIONS, solved, distance, witness,
                   normal)
    return solved, distance, witness, normal


def polish_ellipsoid_sphere_reference(radii: np.ndarray, rotations: np.ndarray, centers: np.ndarray,
                                      sphere_centers: np.ndarray, sphere_radii: np.ndarray):
    """Exact signed distance, link witness and normal of ellipsoid-sphere pairs.

    The closest point of ellipsoid ``(a, R, x)`` to ``p`` is ``y_i = a_i^2 p_i / (a_i^2 + t)`` in
    its axes, with ``t`` the root of ``f(t) = sum (a_i p_i / (a_i^2 + t))^2 - 1`` on
    ``(-min a_i^2, inf)``, where ``f`` is convex and decreasing. Outside (``f(0) > 0``) the root
    is positive and Newton starts at ``t = 0``; inside it is negative and Newton starts at
    ``t_0 = max_i (a_i |p_i| - a_i^2)``, where the largest term alone equals 1, so
    ``f(t_0) >= 0``. From a start left of the root, Newton converges monotonically. This
    refines coal's GJK/EPA result (about 1e-6 on curved shapes, and EPA can fail inside) to
    round-off. A centre on the medial axis (``t_0`` at the pole ``-min a_i^2``, e.g. exactly on
    a spheroid's long axis) is left to coal: ``solved`` is False there.

    Shapes: radii, centers (L, 3); rotations (L, 3, 3); sphere_centers (K, 3); sphere_radii (K,).
    Returns ``(solved (L, K) bool, distance (L, K), witness (L, K, 3), normal (L, K, 3))``;
    ``normal`` is the outward unit normal at the witness (from link towards obstacle when apart).
    """
    local = np.einsum("lji,lkj->lki", rotations, sphere_centers[None] - centers[:, None])  # (L, K, 3)
    a = radii[:, None, :]
    a2 = a * a
    outside = np.sum(local**2 / a2, axis=-1) > 1.0
    t_inside = np.max(a * np.abs(local) - a2, axis=-1)
    pole = -np.min(a2, axis=-1)
    solved = outside | (t_inside > pole * (1.0 - MEDIAL_MARGIN))
    t = np.where(outside, 0.0, np.where(solved, t_inside, 0.0))
    for _ in range(NEWTON_ITERATIONS):
        q = local / (a2 + t[..., None])
        f = np.sum(a2 * q * q, axis=-1) - 1.0
        df = -2.0 * np.sum(a2 * q * q / (a2 + t[..., None]), axis=-1)
        t = np.where(solved & (df < 0.0), t - f / np.where(df < 0.0, df, -1.0), t)
    y = a2 * local / (a2 + t[..., None])
    gap = local - y
    norm = np.linalg.norm(gap, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):  # unsolved pairs only
        outward = y / a2  # the level set's gradient at y, for a centre on the surface
        outward /= np.linalg.norm(outward, axis=-1, keepdims=True)
    apart = (norm > 0)[..., None]
    unit_gap = gap / np.where(norm > 0, norm, 1.0)[..., None]  # inside, p - y points inwards
    normal_local = np.where(apart, np.where(outside[..., None], unit_gap, -unit_gap), outward)
    witness = centers[:, None] + np.einsum("lij,lkj->lki", rotations, y)
    normal = np.einsum("lij,lkj->lki", rotations, normal_local)
    signed = np.where(outside, norm, -norm)
    return solved, signed - sphere_radii[None, :], witness, normal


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
