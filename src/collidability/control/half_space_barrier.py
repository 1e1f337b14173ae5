"""Link-ellipsoid to half-space barrier rows (floors, walls, table tops), in closed form.

For a link ellipsoid (centre ``c``, rotation ``R``, semi-axes ``a``; ``Sigma = R diag(a^2) R^T``)
and the half-space ``{x : n . x <= b}`` with outward unit normal ``n``, the signed distance is

    d = n . c - s - b,   s = sqrt(n^T Sigma n),

reached at the link's deepest point ``p = c - Sigma n / s`` (a body-fixed point at this instant).
With the link's angular velocity ``w`` (world axes) and ``u = n x w``:

    ddot  = n . v(p) - n . v_o
    dddot = n . a(p) - kappa - n . a_o,   kappa = (u^T Sigma u - (n^T Sigma u)^2 / s^2) / s >= 0,

where ``v(p)``, ``a(p)`` are the velocity and acceleration of the link point at ``p`` and
``v_o``, ``a_o`` the plane's (it translates, it does not turn). ``kappa`` is the rate at which the
deepest point slides over the ellipsoid as it turns: the exact curvature term, so ``dddot`` is
affine in ``qddot`` with no approximation. The rows are the same exponential barrier as the
sphere rows (``hddot + 2 k hdot + k^2 h >= 0`` with ``h = d - margin``), of the link-obstacle
kind. ``tests/test_half_space.py`` checks ``hdot`` and ``hddot`` against central differences.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry.distance import half_space_deepest
from ._safety_numpy import entering, moving_twists, point_kinematics
from .barrier_rows import BarrierRows, empty_rows

if TYPE_CHECKING:
    from ..measures.base import SceneSample
    from ..state import RobotState
    from .safety import SafetyFilter


def half_space_rows(filt: SafetyFilter, state: RobotState, scene: SceneSample,
                    select: bool = True) -> tuple[BarrierRows, float]:
    """The barrier rows of the (moving link, half-space) pairs that enter (all with
    ``select=False``), and the least such distance [m] (``inf`` without a pair). Reads the
    links as the filter last placed them (``filt.links``)."""
    planes = scene.half_spaces
    moving = filt.constants.moving
    nv = filt.robot.nv
    if len(planes.indices) == 0 or len(moving) == 0:
        return empty_rows(nv), np.inf
    s = filt.settings
    links = filt.links
    n = planes.normals  # (K, 3)
    centers, rotations, radii = links.centers[moving], links.rotations[moving], links.radii[moving]
    spread, deepest = half_space_deepest(centers, rotations, radii, n)  # s = sqrt(n^T Sigma n), p = c - Sigma n / s
    distance = np.einsum("ki,lki->lk", n, deepest) - planes.offsets[None, :]
    h_all = distance - s.clearance_margin
    twists = moving_twists(filt, state)  # (Lm, 6) WORLD
    point_v = twists[:, None, :3] + np.cross(twists[:, None, 3:], deepest)
    hdot_all = np.einsum("ki,lki->lk", n, point_v) - np.einsum("ki,ki->k", n, planes.velocities)[None, :]
    li, ki = entering(h_all, hdot_all, filt, select)
    least = float(distance.min())
    if len(li) == 0:
        return empty_rows(nv), least
    normal = n[ki]
    velocity, drift_point, jac, omega = point_kinematics(filt, state, moving[li], deepest[li, ki])
    sigma = np.einsum("pij,pj,pkj->pik", rotations[li], radii[li] ** 2, rotations[li])
    u = np.cross(normal, omega)
    n_sigma_u = np.einsum("pi,pij,pj->p", normal, sigma, u)
    kappa = (np.einsum("pi,pij,pj->p", u, sigma, u) - n_sigma_u ** 2 / spread[li, ki] ** 2) / spread[li, ki]
    h, hdot = h_all[li, ki], hdot_all[li, ki]
    drift = (np.einsum("pi,pi->p", normal, drift_point) - kappa
             - np.einsum("pi,pi->p", normal, planes.accelerations[ki]))
    jacobian = np.einsum("pi,pik->pk", normal, jac)
    k = s.barrier_gain
    lower = -drift - 2.0 * k * hdot - k * k * h
    return BarrierRows(jacobian, lower, h, hdot, drift, np.zeros(len(h), dtype=int),
                       np.stack([li, planes.indices[ki]], axis=1)), least
