"""Link-ellipsoid to box, capsule, cylinder, ellipsoid and convex-mesh barrier rows, by the witness feature.

The distance from a link ellipsoid (centre ``c``, ``Sigma = R diag(a^2) R^T``) to a convex
obstacle is reached on one feature of it (:mod:`collidability.geometry._primitive_kernel`). With
``n`` the unit normal from link to obstacle, ``p`` the link's witness, ``v(x)``, ``a(x)`` the
velocity and acceleration of the link point at ``x``, ``w`` the link's angular velocity and
``v_o``, ``a_o`` the obstacle's (translating), every feature has

    ddot = n . (v_o - v(p))                                    (exact: the envelope theorem)

and its own second derivative, affine in ``qddot``:

- **plane** (a box face; the plane of the bound where a pair is not certified): the half-space
  rows' (:mod:`collidability.control.half_space_barrier`),
  ``dddot = n . (a_o - a(p)) - kappa``, ``kappa = (u^T Sigma u - (n^T Sigma u)^2 / s^2) / s``,
  ``u = n x w``, ``s^2 = n^T Sigma n``;
- **point** (a box corner, a capsule's end; its radius aside): the sphere rows' with the point
  as the centre (``collidability.reference.safety.obstacle_rows``): the point's distance
  Hessian ``H`` along ``u = v_o - v(x)``, ``dddot = u^T H u + n . (a_o - a(x) - 2 w x u)``;
- **line** (a box edge along ``e``, a capsule's axis): the distance is
  ``g(theta, t) = max over n normal to e of n . (x_line - c) - sqrt(n^T Sigma n)`` with ``n``
  turning by ``theta`` about ``e``. At fixed ``theta`` it is the plane case; the optimum moves
  at ``theta_dot = -g_theta_t / g_theta_theta``, with ``g_theta_theta = -(d_line + rho)``,
  ``rho = (m^T Sigma m - (m^T Sigma n)^2 / s^2) / s`` and ``m = e x n``, so

      dddot = n . (a_o - a(p)) - kappa + g_theta_t^2 / (d_line + rho),
      g_theta_t = m . r - (m . (w x Sigma n) - (Sigma m) . (w x n)) / s + (m^T Sigma n)(n . (w x Sigma n)) / s^3,

  ``r = v_o - v(c)``: the line's velocity relative to the link point at the ellipsoid's centre.
  A cylinder's side is this line (its axis) with the cylinder's radius, as a capsule's;
- **circle** (a cylinder's rim: centre ``o``, normal ``e``): the distance is
  ``g(phi, t) = min over phi of d_E(x(phi))``, the point distance of the rim point ``x(phi)``.
  At fixed ``phi`` that point is a point feature, whose row holds ``g_tt``; the witness slides at
  ``phi_dot = -g_phi_t / g_phi_phi``, so

      dddot = (the point row's, at x) - g_phi_t^2 / g_phi_phi,
      g_phi_phi = t^T H t - n . (x - o),    g_phi_t = t^T H u - n . (w x t),

  with the tangent ``t = e x (x - o)`` and ``u = v_o - v(x)`` (``d u / d phi = -w x t``). The
  witness minimises ``g``, so ``g_phi_phi >= 0``; where it is 0 (not a strict minimum, a
  measure-zero case) the term is left out.

- **surface** (an ellipsoid, semi-axes ``b`` on axes ``F``: ``Sigma_B = F diag(b^2) F^T``): the
  distance is ``max over unit n of phi(n, t) = n . (c_B - c) - s_A(n) - s_B(n)``, ``s_X(n) =
  sqrt(n^T Sigma_X n)`` the supports. At fixed ``n`` it is the plane case (in the obstacle's
  frame ``s_B`` does not move); the optimal ``n`` turns at ``n_dot = K^+ g``, with
  ``K = P (Hs_A + Hs_B + d I) P`` (``P = I - n n^T``, ``Hs_X = (Sigma_X - Sigma_X n n^T Sigma_X /
  s_X^2) / s_X`` the supports' Hessians; ``-K`` is ``phi``'s Hessian on the unit sphere, whose
  gradient there is ``d n``) and ``g = P d(grad phi)/dt = P u + Hs_A (w x n)``, ``u = v_o - v(p)``
  at the link witness ``p`` (the link's axes turn under ``n``), so

      dddot = n . (a_o - a(p)) - kappa + g^T K^+ g.

  With ``Sigma_B = 0`` (a point) and a sphere for the link, ``g^T K^+ g = |P u|^2 / (a + d)``: the
  sphere rows' centrifugal term.

**A turning obstacle** (angular velocity ``W``, constant: a turning ``UniformMotion``, about its
frame's origin ``x_o``) is still in its own frame. There the link moves with the relative
angular velocity ``w - W``, its points with ``u_rel(x) = v(x) - v_o - W x (x - x_o)``, and
their relative drift is ``a(x) - a_o - W x (W x (x - x_o)) - 2 W x u_rel(x)`` (the frame's
centripetal and Coriolis terms, its angular acceleration zero). The formulas above hold there
as they are, with ``v_o`` replaced by the obstacle's point velocity ``v_o + W x (x - x_o)``,
``w`` by ``w - W`` and ``a_o - a(x)`` by the negated relative drift; the normal, the feature
and the distance do not depend on the frame. With ``W = 0`` the rows are bit for bit the
translating ones.

A box's edges and corners are where its surface is not smooth. The distance stays
differentiable across them while the pair is apart (the nearest point moves continuously from
a face onto an edge), but its second derivative jumps there: a row's ``hddot`` is exact on each
feature, and at the switch the barrier's bound changes by the jump of the curvature term (a
face has none; an edge's and a corner's are positive), so the filter is at most more cautious
there, never less. The margin stays positive on every feature. ``tests/test_primitives.py``
checks ``hdot`` and ``hddot`` against central differences on every feature, and the compiled
rows (:func:`collidability.control._safety_kernel.primitive_barrier_rows`) against these.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry._primitive_kernel import (
    CIRCLE,
    DISTANCE,
    FEATURE,
    FEATURE_AXIS,
    FEATURE_POINT,
    FEATURE_RADIUS,
    LINE,
    NORMAL,
    PAIR_SIZE,
    POINT,
    PRIMITIVE_ITERATIONS,
    SURFACE,
    WITNESS,
    primitive_pairs,
)
from ..geometry.distance import point_distance_hessian
from ..vec3 import cross
from ._safety_numpy import entering, moving_twists, point_kinematics
from .barrier_rows import BarrierRows, empty_rows

if TYPE_CHECKING:
    from ..measures.base import SceneSample
    from ..state import RobotState
    from .safety import SafetyFilter


def _quadratic(sigma: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("pi,pij,pj->p", x, sigma, y)


def plane_kappa(sigma: np.ndarray, n: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(P,) ``kappa`` of the plane rows for (P, 3, 3) ``Sigma``, unit normals and angular velocities."""
    u = cross(n, omega)
    spread2 = _quadratic(sigma, n, n)
    return (_quadratic(sigma, u, u) - _quadratic(sigma, n, u) ** 2 / spread2) / np.sqrt(spread2)


def line_turning(sigma: np.ndarray, n: np.ndarray, direction: np.ndarray, relative: np.ndarray, omega: np.ndarray,
                 line_distance: np.ndarray) -> np.ndarray:
    """(P,) the line rows' ``g_theta_t^2 / (d_line + rho)`` (the module docstring's terms)."""
    m = cross(direction, n)
    spread2 = _quadratic(sigma, n, n)
    spread = np.sqrt(spread2)
    sigma_n, sigma_m = np.einsum("pij,pj->pi", sigma, n), np.einsum("pij,pj->pi", sigma, m)
    m_sigma_n = np.einsum("pi,pi->p", m, sigma_n)
    rho = (np.einsum("pi,pi->p", m, sigma_m) - m_sigma_n ** 2 / spread2) / spread
    w_sigma_n = cross(omega, sigma_n)
    g = (np.einsum("pi,pi->p", m, relative)
         - (np.einsum("pi,pi->p", m, w_sigma_n) - np.einsum("pi,pi->p", sigma_m, cross(omega, n))) / spread
         + m_sigma_n * np.einsum("pi,pi->p", n, w_sigma_n) / (spread2 * spread))
    return g * g / (line_distance + rho)


def circle_sliding(R: np.ndarray, hessian: np.ndarray, n: np.ndarray, spoke: np.ndarray, axis: np.ndarray,
                   u: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(P,) the circle rows' ``g_phi_t^2 / g_phi_phi`` (the module docstring's terms): ``R`` the
    ellipsoids' axes, ``hessian`` (P, 3, 3) the witness's distance Hessian in them, ``spoke`` the
    witness less the circle's centre, ``axis`` the circle's normal, ``u`` the witness's relative
    velocity, ``omega`` the link's angular velocity relative to the shape (world frame)."""
    tangent = cross(axis, spoke)
    tangent_local = np.einsum("pji,pj->pi", R, tangent)
    u_local = np.einsum("pji,pj->pi", R, u)
    curvature = np.einsum("pi,pij,pj->p", tangent_local, hessian, tangent_local) - np.einsum("pi,pi->p", n, spoke)
    rate = (np.einsum("pi,pij,pj->p", tangent_local, hessian, u_local)
            - np.einsum("pi,pi->p", n, cross(omega, tangent)))
    return np.where(curvature > 0.0, rate * rate / np.where(curvature > 0.0, curvature, 1.0), 0.0)


def support_hessian(sigma: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(P, 3, 3) ``(Sigma - Sigma n n^T Sigma / s^2) / s``, ``s^2 = n^T Sigma n``: the Hessian of
    the support ``sqrt(n^T Sigma n)`` of the ellipsoids ``Sigma`` (P, 3, 3) at the unit ``n``."""
    sigma_n = np.einsum("pij,pj->pi", sigma, n)
    spread2 = np.einsum("pi,pi->p", n, sigma_n)
    return (sigma - np.einsum("pi,pj->pij", sigma_n, sigma_n) / spread2[:, None, None]) / np.sqrt(spread2)[:, None, None]


def surface_sliding(sigma: np.ndarray, obstacle_sigma: np.ndarray, n: np.ndarray, distance: np.ndarray,
                    u: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(P,) the surface rows' ``g^T K^+ g`` (the module docstring's terms): ``sigma`` the links'
    ellipsoids, ``obstacle_sigma`` the obstacles' (P, 3, 3), ``u`` the obstacle's point velocity
    less the link's at the link witness, ``omega`` the link's angular velocity relative to the
    obstacle (world frame). ``K + n n^T`` is solved, whose inverse on the tangent plane is ``K^+``."""
    hessian = support_hessian(sigma, n)
    g = u - n * np.einsum("pi,pi->p", n, u)[:, None] + np.einsum("pij,pj->pi", hessian, cross(omega, n))
    eye = np.eye(3)[None]
    projector = eye - np.einsum("pi,pj->pij", n, n)
    curvature = hessian + support_hessian(obstacle_sigma, n) + distance[:, None, None] * eye
    k = projector @ curvature @ projector + np.einsum("pi,pj->pij", n, n)
    return np.einsum("pi,pi->p", g, np.linalg.solve(k, g[..., None])[..., 0])


def primitive_records(filt: SafetyFilter, scene: SceneSample) -> np.ndarray:
    """(Lm, K_p, ``PAIR_SIZE``) the moving links' pair records with the scene's boxes and capsules,
    at the links as the filter last placed them."""
    boxes = scene.primitives
    moving = filt.constants.moving
    links = filt.links
    records = np.zeros((len(moving), len(boxes.indices), PAIR_SIZE))
    primitive_pairs(np.ascontiguousarray(links.centers[moving]), np.ascontiguousarray(links.rotations[moving]),
                    np.ascontiguousarray(links.radii[moving]), np.ones(len(moving), dtype=np.int64), boxes.kinds,
                    np.ascontiguousarray(boxes.sizes, dtype=float), np.ascontiguousarray(boxes.positions, dtype=float),
                    np.ascontiguousarray(boxes.frames, dtype=float), PRIMITIVE_ITERATIONS, records)
    return records


def primitive_rows(filt: SafetyFilter, state: RobotState, scene: SceneSample,
                   select: bool = True) -> tuple[BarrierRows, float]:
    """The barrier rows of the (moving link, box or capsule) pairs that enter (all with
    ``select=False``), and the least such distance [m] (``inf`` without a pair). Reads the links
    as the filter last placed them (``filt.links``); the numpy reference of the compiled rows."""
    boxes = scene.primitives
    moving = filt.constants.moving
    nv = filt.robot.nv
    if len(boxes.indices) == 0 or len(moving) == 0:
        return empty_rows(nv), np.inf
    s = filt.settings
    links = filt.links
    records = primitive_records(filt, scene)
    distance = records[..., DISTANCE]
    h_all = distance - s.clearance_margin
    feature = records[..., FEATURE].astype(int)
    normal = records[..., NORMAL:NORMAL + 3]
    witness = records[..., WITNESS:WITNESS + 3]
    anchor = np.where((feature == POINT)[..., None], records[..., FEATURE_POINT:FEATURE_POINT + 3],
                      np.where((feature == CIRCLE)[..., None], witness + distance[..., None] * normal,
                               witness))  # the link point the row follows
    twists = moving_twists(filt, state)  # (Lm, 6) WORLD
    anchor_v = twists[:, None, :3] + np.cross(twists[:, None, 3:], anchor)
    spins = boxes.angular_velocities
    shape_v = boxes.velocities[None] + np.cross(spins[None], anchor - boxes.positions[None])  # at the anchor
    hdot_all = np.einsum("lki,lki->lk", normal, shape_v - anchor_v)
    li, ki = entering(h_all, hdot_all, filt, select)
    least = float(distance.min())
    if len(li) == 0:
        return empty_rows(nv), least
    n, x, kind = normal[li, ki], anchor[li, ki], feature[li, ki]
    velocity, drift_point, jac, omega = point_kinematics(filt, state, moving[li], x)
    R, radii, centers = links.rotations[moving][li], links.radii[moving][li], links.centers[moving][li]
    sigma = np.einsum("pij,pj,pkj->pik", R, radii ** 2, R)
    spin, arm = spins[ki], x - boxes.positions[ki]
    u = boxes.velocities[ki] + cross(spin, arm) - velocity
    relative_drift = drift_point - boxes.accelerations[ki] - cross(spin, cross(spin, arm)) + 2.0 * cross(spin, u)
    drift = -np.einsum("pi,pi->p", n, relative_drift)
    omega = omega - spin  # relative to the shape
    smooth = (kind != POINT) & (kind != CIRCLE)
    drift[smooth] -= plane_kappa(sigma[smooth], n[smooth], omega[smooth])
    surface = kind == SURFACE
    if surface.any():
        frames, semi_axes = boxes.frames[ki[surface]], boxes.sizes[ki[surface], :3]
        obstacle_sigma = np.einsum("pij,pj,pkj->pik", frames, semi_axes ** 2, frames)
        drift[surface] += surface_sliding(sigma[surface], obstacle_sigma, n[surface], distance[li[surface], ki[surface]],
                                          u[surface], omega[surface])
    line = kind == LINE
    if line.any():
        centre_v = twists[li[line], :3] + np.cross(twists[li[line], 3:], centers[line])
        shape_centre_v = boxes.velocities[ki[line]] + cross(spin[line], centers[line] - boxes.positions[ki[line]])
        drift[line] += line_turning(sigma[line], n[line], records[li[line], ki[line], FEATURE_AXIS:FEATURE_AXIS + 3],
                                    shape_centre_v - centre_v, omega[line],
                                    distance[li[line], ki[line]] + records[li[line], ki[line], FEATURE_RADIUS])
    point = (kind == POINT) | (kind == CIRCLE)
    if point.any():
        local = np.einsum("pji,pj->pi", R[point], x[point] - centers[point])
        witness_local = np.einsum("pji,pj->pi", R[point], records[li[point], ki[point], WITNESS:WITNESS + 3]
                                  - centers[point])
        hessian = point_distance_hessian(radii[point], local, witness_local)
        u_local = np.einsum("pji,pj->pi", R[point], u[point])
        drift[point] += (np.einsum("pi,pij,pj->p", u_local, hessian, u_local)
                         - 2.0 * np.einsum("pi,pi->p", n[point], cross(omega[point], u[point])))
        circle = kind[point] == CIRCLE
        if circle.any():
            where = np.nonzero(point)[0][circle]
            drift[where] -= circle_sliding(R[where], hessian[circle], n[where], x[where] - records[
                li[where], ki[where], FEATURE_POINT:FEATURE_POINT + 3], records[li[where], ki[where],
                                                                        FEATURE_AXIS:FEATURE_AXIS + 3],
                u[where], omega[where])
    h, hdot = h_all[li, ki], hdot_all[li, ki]
    jacobian = -np.einsum("pi,pik->pk", n, jac)
    k = s.barrier_gain
    lower = -drift - 2.0 * k * hdot - k * k * h
    return BarrierRows(jacobian, lower, h, hdot, drift, np.zeros(len(h), dtype=int),
                       np.stack([li, boxes.indices[ki]], axis=1)), least
