"""Joint speed rows, first order: ``v`` closes at most a share of its gap to the limit per step.

``(-v_max - v) g <= qddot <= (v_max - v) g`` with ``g = SPEED_GAP_PER_STEP / dt`` and ``v_max``
the URDF's velocity limit times ``speed_limit_scale``. Speed is the hard limit: where the position
rows ask for more braking than these allow, these hold alone.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..barrier_rows import INFINITE_BOUND
from .base import JointBoundBarrier

if TYPE_CHECKING:
    from ...state import RobotState
    from ..safety import SafetyFilter

# The speed rows close at most this share of the gap to the limit per control step: with 1 (reach
# the limit in one step), RK4 at dt = 2 ms overshot a Panda joint by 8e-4 of its limit.
SPEED_GAP_PER_STEP = 0.5


class JointSpeedBarrier(JointBoundBarrier):
    """The joint speed rows (kind ``velocity``, level ``limit``, holding alone in a conflict);
    ``v_max`` (nv,) after :meth:`bind`, inf where a joint has no limit or ``joint_limits`` is off."""

    kind = "velocity"
    holds_alone = True

    def bind(self, filt: SafetyFilter) -> None:
        settings = filt.settings
        speed = np.asarray(filt.robot.model.velocityLimit, float)
        self.v_max = np.where(np.isfinite(speed) & (speed > 0), speed * settings.speed_limit_scale, np.inf)
        if not settings.joint_limits:
            self.v_max[:] = np.inf
        self.gain = SPEED_GAP_PER_STEP / filt.dt

    def bounds(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        v, finite = state.v, np.isfinite(self.v_max)
        with np.errstate(invalid="ignore"):
            lo = np.where(finite, (-self.v_max - v) * self.gain, -INFINITE_BOUND)
            hi = np.where(finite, (self.v_max - v) * self.gain, INFINITE_BOUND)
        return lo, hi
