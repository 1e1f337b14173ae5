"""Joint position rows: a second-order exponential barrier on ``h = q_max - q`` and ``q - q_min``.

``-k^2 (q - q_min) - 2 k v <= qddot <= k^2 (q_max - q) - 2 k v`` with ``k = joint_limit_gain``;
one row per joint holds both bounds. The bounds are the URDF's, less ``joint_limit_margin``.
Continuous joints (``(cos, sin)`` in ``q``) and joints without finite limits get none.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..barrier_rows import INFINITE_BOUND
from .base import JointBoundBarrier

if TYPE_CHECKING:
    from ...state import RobotState
    from ..safety import SafetyFilter


class JointPositionBarrier(JointBoundBarrier):
    """The joint position rows (kind ``position``, level ``limit``).

    Attributes (after :meth:`bind`):
        limited: (nv,) joints with a position row.
        q_min, q_max: (nv,) their bounds, the margin taken [rad or m]; +-inf elsewhere.
        idx_q: (nv,) each velocity coordinate's configuration index.
    """

    kind = "position"

    def bind(self, filt: SafetyFilter) -> None:
        settings, model = filt.settings, filt.robot.model
        nv = model.nv
        lower, upper = np.asarray(model.lowerPositionLimit, float), np.asarray(model.upperPositionLimit, float)
        self.gain = settings.joint_limit_gain
        self.limited = np.zeros(nv, bool)
        self.q_min = np.full(nv, -np.inf)
        self.q_max = np.full(nv, np.inf)
        self.idx_q = np.zeros(nv, dtype=int)
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            self.idx_q[joint.idx_v] = joint.idx_q
            if not settings.joint_limits or joint.nq != 1:  # continuous joints (cos, sin): no position limit
                continue
            lo, hi = lower[joint.idx_q], upper[joint.idx_q]
            if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
                self.limited[joint.idx_v] = True
                self.q_min[joint.idx_v] = lo + settings.joint_limit_margin
                self.q_max[joint.idx_v] = hi - settings.joint_limit_margin

    def bounds(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        k, v = self.gain, state.v
        q = state.q[self.idx_q]
        lim = self.limited
        with np.errstate(invalid="ignore"):
            lo = np.where(lim, -k * k * (q - self.q_min) - 2.0 * k * v, -INFINITE_BOUND)
            hi = np.where(lim, k * k * (self.q_max - q) - 2.0 * k * v, INFINITE_BOUND)
        return lo, hi
