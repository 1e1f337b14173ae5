"""Yoshikawa's manipulability ``H = sqrt(det(J J^T))`` (Section 4's second subtask)."""

from __future__ import annotations

import numpy as np

from .._kinematics_kernel import manipulability_gradient
from ..state import RobotState
from .base import Measure, MeasureResult, SceneSample

SINGULAR_MANIPULABILITY = 1e-10


class ManipulabilityMeasure(Measure):
    """``H = sqrt(det(J J^T))`` of the task Jacobian and its exact gradient.

    ``dH/dq_k = H tr((J J^T)^{-1} J dJ_k^T)``, with ``dJ_k = dJ/dq_k`` from the kinematic
    Hessian of :meth:`RobotState.task_jacobian_derivative`. Near a singularity
    (``H < SINGULAR_MANIPULABILITY``) ``(J J^T)^{-1}`` is replaced by the state's damped
    inverse, which keeps the gradient finite (it is then a regularised direction, not the
    exact gradient).
    """

    name = "manipulability"

    def evaluate(self, state: RobotState, scene: SceneSample | None = None) -> MeasureResult:
        J = state.J
        H = state.manipulability
        if state.damping_lambda2 == 0.0:
            JJt_inv = state.JJt_inv  # undamped: the exact (J J^T)^-1, already computed
        else:
            JJt_inv = np.linalg.inv(J @ J.T) if H >= SINGULAR_MANIPULABILITY else state.JJt_inv
        gradient = np.empty(state.robot.nv)
        manipulability_gradient(JJt_inv, J, state.task_jacobian_derivative(), H, gradient)
        return MeasureResult(H, gradient)

