"""The task rows: ``J qddot = J qddot_nom``, the nominal's own task acceleration, as a heavily
weighted quadratic cost (the paper's ``xddot_d + K_v edot + K_p e - Jdot v`` wherever its torque was
feasible, Eq. 41)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import TaskCostBarrier

if TYPE_CHECKING:
    from ...state import RobotState
    from ..safety import SafetyFilter


class TaskBarrier(TaskCostBarrier):
    """The robot task's rows (kind ``task``, level ``task``); the record counts 1 where the task
    gave way (its slack is above the tolerance)."""

    kind = "task"

    def bind(self, filt: SafetyFilter) -> None:
        self.task = filt.robot.task

    def jacobian(self, state: RobotState) -> np.ndarray:
        return np.ascontiguousarray(self.task.jacobian(state))
