"""Numpy references of the compiled kinematics kernels (:mod:`collidability._kinematics_kernel`).

- :func:`update_pseudo_inverse`: ``RobotState``'s damped pseudo-inverse and manipulability;
- :func:`task_jacobian_derivative`: ``d J / d q`` of the task Jacobian (motion cross products);
- :func:`manipulability_gradient`: the manipulability measure's gradient contraction.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..vec3 import cross

if TYPE_CHECKING:
    from ..state import RobotState


def update_pseudo_inverse(state) -> None:
    """Numpy reference of :meth:`_update_pseudo_inverse` (the compiled kernel)."""
    JJt = state.J @ state.J.T
    det = float(np.linalg.det(JJt))
    state.manipulability = float(np.sqrt(max(det, 0.0)))
    policy = state.damping
    if state.manipulability < policy.threshold:
        ratio = state.manipulability / policy.threshold
        state.damping_lambda2 = policy.max_damping**2 * (1.0 - ratio * ratio)
        state.damped = True
    else:
        state.damping_lambda2 = 0.0
        state.damped = False
    state.JJt_inv[:] = np.linalg.inv(JJt + state.damping_lambda2 * state._eye_m)
    state.J_pinv[:] = state.J.T @ state.JJt_inv


def task_jacobian_derivative(state) -> np.ndarray:
    """Numpy reference of :meth:`task_jacobian_derivative` (motion cross products)."""
    hess = state.jacobian_hessian() * state._ee_mask[None, :, None]
    J = state.joint_jacobians * state._ee_mask[None, :]
    p = state.ee_position
    jpos = J[:3] + cross(J[3:], p[:, None], axis=0)  # (3, nv)
    dpos = (
        hess[:3]
        + cross(hess[3:], p[:, None, None], axis=0)
        + cross(J[3:, :, None], jpos[:, None, :], axis=0)
    )
    return np.concatenate([dpos, hess[3:]], axis=0)[state._task_rows]


def manipulability_gradient(state: RobotState, JJt_inv: np.ndarray) -> np.ndarray:
    """Numpy reference of the compiled gradient contraction."""
    return state.manipulability * np.einsum("rj,rjk->k", JJt_inv @ state.J, state.task_jacobian_derivative())
