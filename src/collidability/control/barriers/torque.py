"""Torque bounds, hard: ``-tau_max - N <= M qddot <= tau_max - N``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import TorqueBoundBarrier

if TYPE_CHECKING:
    from ...state import RobotState
    from ..safety import SafetyFilter


class TorqueBarrier(TorqueBoundBarrier):
    """The torque rows (kind ``torque``, level ``hard``): the filter's ``torque_limits``."""

    kind = "torque"

    def bind(self, filt: SafetyFilter) -> None:
        self.limits = filt.torque_limits

    def bounds(self, state: RobotState) -> np.ndarray:
        return self.limits
