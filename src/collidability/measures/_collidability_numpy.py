"""The numpy form of the collidability pair function (Eqs. 10-33), vectorised over pairs.

This is what ``CollidabilityMeasure(..., backend="numpy")`` runs, and the reference that the
compiled kernel (:mod:`collidability.measures._collidability_kernel`) is held against. Gradients
are exact to round-off by the complex step (``f'(x) = Im f(x + i h) / h``, ``h = 1e-20``), in one
vectorised complex evaluation of all pairs and all 6 input directions. The branches, the cases
the paper leaves open and the rim blend are described in :mod:`collidability.measures.collidability`.
"""

from __future__ import annotations

import numpy as np

from ..geometry._hull_kernel import HULL_HEADER
from ..geometry._primitive_kernel import BOX, CAPSULE, CYLINDER, ELLIPSOID, HALF_SPACE, POLYTOPE
from .base import soft_inverse

ZERO, SPLINE, COLLISION, PENETRATION = 0, 1, 2, 3
BRANCH_NAMES = ("zero", "spline", "collision", "penetration")
_COMPLEX_STEP = 1e-20
_TINY = 1e-300
#: Defaults of the measure (phi_max pi/2; rim_smoothing 1: blend across the whole cone).
_PHI_MAX, _RIM_SMOOTHING = np.pi / 2, 1.0


def _dot(a, b):
    """Dot product of component tuples ``(x, y, z)``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _split(arr):
    """Contiguous (x, y, z) components of a (..., 3) array; tuples pass through."""
    if isinstance(arr, tuple):
        return arr
    return tuple(arr[..., i].copy() for i in range(3))


def _perpendicular(u_real: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each (..., 3) unit vector."""
    helper = np.zeros_like(u_real)
    idx = np.argmin(np.abs(u_real), axis=-1)
    np.put_along_axis(helper, idx[..., None], 1.0, axis=-1)
    w = np.cross(u_real, helper)
    return w / np.linalg.norm(w, axis=-1, keepdims=True)


def classify(nX2, b, disc, speed, phi, phi_max: float = _PHI_MAX) -> np.ndarray:
    """Branch labels from real per-pair scalars: ZERO, SPLINE, COLLISION, PENETRATION."""
    labels = np.full(np.shape(nX2), SPLINE, dtype=np.int8)
    labels[(b < 0) & (disc >= 0)] = COLLISION
    labels[(labels == SPLINE) & (phi >= phi_max)] = ZERO
    labels[speed <= _TINY] = ZERO
    labels[nX2 <= 1.0] = PENETRATION
    return labels


def pair_values(X, V, D, phi_max: float, distance_floor: float, still_speed: float,
                rim_smoothing: float = _RIM_SMOOTHING):
    """``c_ij`` from unit-sphere coordinates; (..., 3) ``X``, ``V`` (real or complex), ``D`` real.

    ``X``, ``V``, ``D`` may also be tuples of (x, y, z) component arrays.

    Returns ``(values, labels, phi)``; labels and phi come from the real parts. Vectors are
    handled as (x, y, z) component arrays, which keeps the number of numpy calls small.
    """
    with np.errstate(all="ignore"):
        x, v, d = _split(X), _split(V), _split(D)
        dv = (d[0] * v[0], d[1] * v[1], d[2] * v[2])
        speed = np.sqrt(_dot(dv, dv))  # |v_c| [m/s]
        still = np.real(speed) <= _TINY
        if np.any(still):  # keep the formulas finite on pairs at rest (their value is 0)
            v = tuple(np.where(still, -xi, vi) for xi, vi in zip(x, v))
            dv = (d[0] * v[0], d[1] * v[1], d[2] * v[2])
        nX2 = _dot(x, x)
        nX = np.sqrt(nX2)
        a = _dot(v, v)
        b = _dot(v, x)
        c = nX2 - 1.0
        disc = b * b - a * c

        # Collision branch, Eqs. 16-21.
        t_p = (-b - np.sqrt(disc)) / a
        collision_value = soft_inverse(t_p * np.sqrt(_dot(dv, dv)), distance_floor)

        # Spline branch, Eqs. 22-32.
        inv_nX = 1.0 / nX
        u = (-x[0] * inv_nX, -x[1] * inv_nX, -x[2] * inv_nX)
        vu = _dot(v, u)
        perp = (v[0] - vu * u[0], v[1] - vu * u[1], v[2] - vu * u[2])
        perp_norm = np.sqrt(_dot(perp, perp))
        parallel = np.real(perp_norm) <= 1e-12 * np.real(np.sqrt(a))
        if np.any(parallel):
            fallback = _split(_perpendicular(np.real(np.stack(u, axis=-1))))
            safe = np.where(parallel, 1.0, perp_norm)
            w = tuple(np.where(parallel, f, p / safe) for f, p in zip(fallback, perp))
        else:
            w = (perp[0] / perp_norm, perp[1] / perp_norm, perp[2] / perp_norm)
        root = np.sqrt(c)
        cu, cw = root * inv_nX, inv_nX  # V_b / |V| = cos(beta) u + sin(beta) w
        db = tuple(di * (cu * ui + cw * wi) for di, ui, wi in zip(d, u, w))
        boundary_distance = root * np.sqrt(_dot(db, db))  # t_b |v_b|, Eq. 25
        cos_part = _dot(dv, db)
        cr = _cross(dv, db)
        sin_part = np.sqrt(_dot(cr, cr))
        phi = np.where(np.real(cos_part) > 0, np.arctan(sin_part / cos_part),
                       np.pi / 2 - np.arctan(cos_part / sin_part))
        s = phi / phi_max
        spline_value = np.where(np.real(phi) < phi_max,
                                soft_inverse(boundary_distance, distance_floor) * (1 - 3 * s * s + 2 * s * s * s), 0.0)

        if rim_smoothing > 0.0:  # the rim blend (module doc)
            r = disc / (a * rim_smoothing)
            beta = np.where(np.real(r) >= 1.0, 1.0, r * r * (3.0 - 2.0 * r))
            rim_value = soft_inverse(boundary_distance, distance_floor)
            collision_value = rim_value + beta * (collision_value - rim_value)

        phi_real = np.real(phi)
        labels = classify(np.real(nX2), np.real(b), np.real(disc), np.real(speed), phi_real, phi_max)
        moving = np.where(labels == COLLISION, collision_value, spline_value)
        ratio = speed / still_speed
        weight = np.where(np.real(speed) >= still_speed, 1.0, ratio * ratio * (3 - 2 * ratio))
        moving = np.where(still, 0.0, moving * weight)
        d_min = np.minimum(np.minimum(d[0], d[1]), d[2])
        penetration_value = 2.0 / distance_floor + (1.0 - nX) * d_min / distance_floor**2
        values = np.where(labels == PENETRATION, penetration_value, moving)
    return values, labels, phi_real


def _to_unit_sphere(link_rotation, link_radii, obstacle_radius, x_c, v_c):
    D = np.asarray(link_radii, dtype=float) + np.asarray(obstacle_radius, dtype=float)[..., None]
    R = np.asarray(link_rotation, dtype=float)
    X = np.einsum("...ji,...j->...i", R, x_c) / D
    V = np.einsum("...ji,...j->...i", R, v_c) / D
    return X, V, D


def pair_values_and_gradients(X, V, D, phi_max, distance_floor, still_speed,
                              rim_smoothing: float = _RIM_SMOOTHING):
    """Values (P,), labels, phi, and gradients ``dc/dX``, ``dc/dV`` (P, 3) by the complex step.

    Column 0 of the (P, 7) complex evaluation is unperturbed; columns 1-3 perturb X and
    columns 4-6 perturb V by ``i h`` along each axis.
    """
    P = X.shape[0]
    xs, vs, ds = [], [], []
    for axis in range(3):
        xc = np.repeat(X[:, axis : axis + 1].astype(complex), 7, axis=1)
        vc = np.repeat(V[:, axis : axis + 1].astype(complex), 7, axis=1)
        xc[:, 1 + axis] += 1j * _COMPLEX_STEP
        vc[:, 4 + axis] += 1j * _COMPLEX_STEP
        xs.append(xc)
        vs.append(vc)
        ds.append(np.ascontiguousarray(D[:, axis : axis + 1]))
    values, labels, phi = pair_values(tuple(xs), tuple(vs), tuple(ds), phi_max, distance_floor, still_speed,
                                       rim_smoothing)
    grads = np.imag(values[:, 1:]) / _COMPLEX_STEP  # (P, 6)
    return np.real(values[:, 0]), labels[:, 0], phi[:, 0], grads[:, :3].reshape(P, 3), grads[:, 3:].reshape(P, 3)


def nearest_shape_points(centers: np.ndarray, half_spaces, primitives):
    """The nearest-point reading's spheres (docs/reading.md), the numpy reference of
    ``_collidability_kernel.nearest_shape_point``, for L link centres and the sample's
    half-spaces then primitives (S = K_h + K_p).

    Returns ``points`` (L, S, 3), each shape's point nearest each centre (of a capsule: of its
    axis); ``projectors`` (L, S, 3, 3), ``d point / d center``; ``radii`` (S,), a capsule's radius,
    else 0; ``velocities`` (L, S, 3), the shapes' velocities at those points [m/s] (a turning
    shape's point velocity); ``spins`` (S, 3), the shapes' angular velocities [rad/s]. World frame.
    """
    centers = np.asarray(centers, dtype=float)
    L, eye = centers.shape[0], np.eye(3)
    normals = half_spaces.normals
    s = centers @ normals.T - half_spaces.offsets[None, :]  # (L, K_h)
    outside = (s > 0.0)[..., None]
    points_h = centers[:, None, :] - np.where(outside, s[..., None], 0.0) * normals[None]
    projectors_h = eye - outside[..., None] * np.einsum("ki,kj->kij", normals, normals)[None]
    frames, sizes = primitives.frames, primitives.sizes[:, :3]
    local = np.einsum("kia,lki->lka", frames, centers[:, None, :] - primitives.positions[None])  # (L, K_p, 3)
    box = (primitives.kinds == BOX)[None, :, None]
    box_half = sizes[None]
    capsule_half = np.stack([np.zeros_like(sizes[:, 0]), np.zeros_like(sizes[:, 0]), sizes[:, 1]], axis=1)[None]
    half = np.where(box, box_half, capsule_half)
    free = (np.abs(local) < half).astype(float)
    raw_local, local = local, np.clip(local, -half, half)
    free_p = np.einsum("lka,lkab->lkab", free, np.broadcast_to(np.eye(3), (L, len(frames), 3, 3))).copy()
    for k in np.nonzero(primitives.kinds == POLYTOPE)[0]:  # convex meshes: every feature, plainly
        for li in range(L):
            local[li, k], free_p[li, k] = nearest_hull_point(primitives.sizes[k], raw_local[li, k])
    for k in np.nonzero(primitives.kinds == CYLINDER)[0]:
        local[:, k], free_p[:, k] = nearest_cylinder_points(sizes[k, 0], sizes[k, 1], raw_local[:, k])
    for k in np.nonzero(primitives.kinds == ELLIPSOID)[0]:
        local[:, k], free_p[:, k] = nearest_ellipsoid_points(sizes[k], raw_local[:, k])
    for k in np.nonzero(primitives.kinds == HALF_SPACE)[0]:  # a turning half-space: the foot on its plane
        m = sizes[k]
        height = raw_local[:, k] @ m
        above = height > 0.0
        local[:, k] = raw_local[:, k] - np.where(above, height, 0.0)[:, None] * m
        free_p[:, k] = np.eye(3) - above[:, None, None] * np.outer(m, m)[None]
    points_p = primitives.positions[None] + np.einsum("kia,lka->lki", frames, local)
    projectors_p = np.einsum("kia,lkab,kjb->lkij", frames, free_p, frames)
    radii = np.concatenate([np.zeros(len(normals)), np.where(primitives.kinds == CAPSULE, sizes[:, 0], 0.0)])
    spins_p = primitives.angular_velocities
    velocities_p = primitives.velocities[None] + np.cross(spins_p[None], points_p - primitives.positions[None])
    velocities = np.concatenate([np.broadcast_to(half_spaces.velocities, (L, len(normals), 3)), velocities_p], axis=1)
    return (np.concatenate([points_h, points_p], axis=1).reshape(L, -1, 3),
            np.concatenate([np.broadcast_to(projectors_h, (L, len(normals), 3, 3)), projectors_p], axis=1),
            radii, velocities, np.concatenate([np.zeros((len(normals), 3)), spins_p]))


def nearest_cylinder_points(radius: float, half_length: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points (N, 3) of a cylinder along z nearest ``x`` (N, 3), and ``d point / d x`` (N, 3, 3),
    in its frame: the radial distance clamped to the radius, the height to the half length."""
    rho = np.linalg.norm(x[:, :2], axis=1)
    outside = rho > radius
    scale = np.where(outside, radius / np.where(outside, rho, 1.0), 1.0)
    e = np.where(outside[:, None], x[:, :2] / np.where(outside, rho, 1.0)[:, None], 0.0)
    points = np.column_stack([scale[:, None] * x[:, :2], np.clip(x[:, 2], -half_length, half_length)])
    jacobians = np.zeros((len(x), 3, 3))
    jacobians[:, :2, :2] = scale[:, None, None] * (np.eye(2) - np.einsum("ni,nj->nij", e, e))
    jacobians[:, 2, 2] = (np.abs(x[:, 2]) < half_length).astype(float)
    return points, jacobians


def nearest_ellipsoid_points(semi_axes: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points (N, 3) of the solid ellipsoid of ``semi_axes`` (3,) nearest ``x`` (N, 3), and
    ``d point / d x`` (N, 3, 3), in its axes: outside, ``y_i = b_i^2 x_i / (b_i^2 + t)`` with ``t``
    the root of ``sum b_i^2 x_i^2 / (b_i^2 + t)^2 = 1`` by bisection (to rounding), and the implicit
    function's derivative; inside, ``x`` itself and the identity."""
    b2 = np.asarray(semi_axes, dtype=float)[:3] ** 2
    x = np.asarray(x, dtype=float)
    outside = np.sum(x * x / b2, axis=1) > 1.0
    low = np.zeros(len(x))
    high = np.where(outside, np.sqrt(np.sum(b2 * x * x, axis=1)), 0.0)  # f(high) <= 1
    for _ in range(200):
        middle = 0.5 * (low + high)
        above = np.sum(b2 * x * x / (b2 + middle[:, None]) ** 2, axis=1) > 1.0
        low, high = np.where(above, middle, low), np.where(above, high, middle)
    t = np.where(outside, 0.5 * (low + high), 0.0)
    weights = b2 / (b2 + t[:, None])
    y = weights * x
    z = y / (b2 + t[:, None])
    jacobians = np.einsum("ni,ij->nij", weights, np.eye(3)) - np.where(
        outside[:, None, None], np.einsum("ni,nj->nij", z, z) / np.maximum(np.sum(y * z / b2, axis=1), 1e-300)[:, None,
                                                                                                            None], 0.0)
    return np.where(outside[:, None], y, x), np.where(outside[:, None, None], jacobians, np.eye(3))


def nearest_hull_point(row: np.ndarray, x: np.ndarray, tolerance: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """The point of a packed polytope (:mod:`collidability.geometry._hull_kernel`) nearest ``x``,
    and its projector, in the polytope's frame: every face, edge and corner tried, the nearest
    one whose foot lies in the polytope kept (the reference of the compiled Gilbert solve)."""
    n_v, n_f, n_e = int(row[0]), int(row[1]), int(row[2])
    vertices = row[HULL_HEADER:HULL_HEADER + 3 * n_v].reshape(-1, 3)
    planes = row[HULL_HEADER + 3 * n_v:HULL_HEADER + 3 * n_v + 4 * n_f].reshape(-1, 4)
    edges = row[HULL_HEADER + 3 * n_v + 4 * n_f:HULL_HEADER + 3 * n_v + 4 * n_f + 2 * n_e].reshape(-1, 2).astype(int)
    scale = tolerance * (1.0 + row[3])
    if np.all(planes[:, :3] @ x - planes[:, 3] <= 0.0):
        return x.copy(), np.eye(3)
    candidates = [(np.linalg.norm(x - v), v, np.zeros((3, 3))) for v in vertices]
    for i, j in edges:
        e = vertices[j] - vertices[i]
        t = np.dot(x - vertices[i], e) / np.dot(e, e)
        if 0.0 < t < 1.0:
            foot = vertices[i] + t * e
            u = e / np.linalg.norm(e)
            candidates.append((np.linalg.norm(x - foot), foot, np.outer(u, u)))
    for m0, m1, m2, b in planes:
        m = np.array([m0, m1, m2])
        foot = x - (m @ x - b) * m
        if np.all(planes[:, :3] @ foot - planes[:, 3] <= scale):
            candidates.append((np.linalg.norm(x - foot), foot, np.eye(3) - np.outer(m, m)))
    _, point, projector = min(candidates, key=lambda c: c[0])
    return point, projector
