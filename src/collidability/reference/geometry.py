"""Numpy references of the compiled distance solvers (:mod:`collidability.geometry._distance_kernel`):
ellipsoid-sphere and ellipsoid-half-space."""

from __future__ import annotations

import numpy as np

from ..geometry._distance_kernel import MEDIAL_MARGIN
from ..geometry.distance import NEWTON_ITERATIONS, half_space_deepest


def polish_ellipsoid_sphere(radii: np.ndarray, rotations: np.ndarray, centers: np.ndarray,
                                      sphere_centers: np.ndarray, sphere_radii: np.ndarray):
    """Exact signed distance, link witness and normal of ellipsoid-sphere pairs.

    The closest point of ellipsoid ``(a, R, x)`` to ``p`` is ``y_i = a_i^2 p_i / (a_i^2 + t)`` in
    its axes, with ``t`` the root of ``f(t) = sum (a_i p_i / (a_i^2 + t))^2 - 1`` on
    ``(-min a_i^2, inf)``, where ``f`` is convex and decreasing. Newton starts at
    ``t_0 = max_i (a_i |p_i| - a_i^2)``, where the largest term alone equals 1, so
    ``f(t_0) >= 0``; outside (``f(0) > 0``, a positive root) at the largest of 0, that and
    ``sqrt(sum a_i^2 p_i^2) - max a_i^2`` (where ``f >= 0`` too: every denominator is at most
    ``max a_i^2 + t``). From a start left of the root, Newton converges monotonically. This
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
    spread = np.sqrt(np.sum(a2 * local**2, axis=-1)) - np.max(a2, axis=-1)
    t_outside = np.maximum(np.maximum(t_inside, spread), 0.0)
    t = np.where(outside, t_outside, np.where(solved, t_inside, 0.0))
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


def half_space_pairs(centers: np.ndarray, rotations: np.ndarray, radii: np.ndarray, fixed: np.ndarray,
                     normals: np.ndarray, offsets: np.ndarray):
    """Signed distance, link witness and normal of link ellipsoids (L) to half-spaces
    ``n . x <= b`` (K): ``(distance (L, K), witness (L, K, 3), normal (L, K, 3))``, world frame.

    With ``Sigma = R diag(a^2) R^T`` and ``s = sqrt(n^T Sigma n)`` (the support of the ellipsoid
    along ``n``), the deepest point is ``p = c - Sigma n / s`` and ``d = n . p - b``; the normal
    from link to obstacle is ``-n``. ``fixed`` links (on the world) get ``d = inf``: the mount.
    """
    _, witness = half_space_deepest(centers, rotations, radii, normals)
    distance = np.einsum("ki,lki->lk", normals, witness) - offsets[None, :]
    witness[fixed] = centers[fixed][:, None, :]
    distance[fixed] = np.inf
    normal = np.broadcast_to(-normals[None], witness.shape).copy()
    return distance, witness, normal
