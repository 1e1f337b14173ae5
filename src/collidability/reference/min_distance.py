"""The numpy reference of :mod:`collidability.measures._min_distance_kernel`."""

from __future__ import annotations

import numpy as np

from ..measures.base import soft_inverse, soft_inverse_derivative
from ..vec3 import cross


def value_and_gradient(distances, witness, normals, link_jacobians, floor) -> tuple[float, np.ndarray]:
    """``sum_ij soft_inverse(d_ij)`` and its gradient (nv,), ``link_jacobians`` (L, 6, nv) WORLD frame.

    ``dd/dtheta = -(n . J_v + (p x n) . J_w)`` at the link's witness point ``p``, with ``n`` the
    unit normal from link to obstacle, summed over obstacles with the weights ``dvalue/dd``.
    """
    weights = soft_inverse_derivative(distances, floor)  # (L, K)
    lin = np.einsum("lk,lki->li", weights, normals)
    ang = np.einsum("lk,lki->li", weights, cross(witness, normals))
    gradient = -(np.einsum("li,lik->k", lin, link_jacobians[:, :3]) + np.einsum("li,lik->k", ang, link_jacobians[:, 3:]))
    return float(np.sum(soft_inverse(distances, floor))), gradient
