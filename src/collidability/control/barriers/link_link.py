"""Link-link clearance rows: the checked pairs of link ellipsoids
(:class:`~collidability.control.self_collision.SelfCollisionPairs`).

``h = d - self_clearance_margin`` with ``d`` the two ellipsoids' distance (coal's GJK here, the
compiled :func:`~collidability.geometry._distance_kernel.ellipsoid_pair_distance` in the compiled
step). ``hdot`` and the Jacobian are exact; ``hddot``'s part at ``qddot = 0`` is a central
difference (:meth:`LinkLinkBarrier.rows`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .._safety_kernel import pair_rates
from ..barrier_rows import BarrierRows, empty_rows
from .base import RowBarrier

if TYPE_CHECKING:
    from ...measures.base import SceneSample
    from ...state import RobotState
    from ..safety import SafetyFilter

SELF_DRIFT_STEP = 1e-3  # [s] the central difference of link-link hdot


class LinkLinkBarrier(RowBarrier):
    """The link-link rows (kind ``self``, level ``limit``: they rank with the joint limits);
    ``least_distance`` is the smallest checked pair distance the last :meth:`rows` saw [m]."""

    kind = "self"
    level = "limit"

    def bind(self, filt: SafetyFilter) -> None:
        self.filt = filt
        self.least_distance = np.inf
        self._shift_data = filt.robot.model.createData()

    def rows(self, state: RobotState, scene: SceneSample | None = None, select: bool = True) -> BarrierRows:
        """The rows of the pairs that enter (every checked pair with ``select=False``); the links as
        the filter last placed them.

        ``hddot``'s part at ``qddot = 0`` (every curvature and witness-sliding term included) is
        the central difference of ``hdot`` along the current joint velocity,
        ``(hdot(q + v delta, v) - hdot(q - v delta, v)) / (2 delta)`` with ``delta = 1 ms``:
        an O(delta^2) approximation that costs two forward-kinematics passes per step with
        link-link rows.
        """
        filt = self.filt
        s = filt.settings
        pairs = filt.self_pairs
        nv = filt.robot.nv
        self.least_distance = np.inf
        if not len(pairs):
            return empty_rows(nv)
        near = pairs.near_pairs(s.self_activation_distance) if select else np.arange(len(pairs))
        if len(near) == 0:
            return empty_rows(nv)
        a_idx, b_idx = pairs.first[near], pairs.second[near]
        d, pa, pb, n = pairs.witnesses(near)
        self.least_distance = float(d.min())
        _, _, ja, _ = filt.point_kinematics(state, a_idx, pa)
        _, _, jb, _ = filt.point_kinematics(state, b_idx, pb)
        jacobian = np.einsum("pi,pik->pk", n, jb - ja)
        hdot = jacobian @ state.v
        rates = []
        involved = pairs.links_of(near)
        rate = np.empty(len(near))
        model = filt.robot.model
        for sign in (1.0, -1.0):  # hdot at q +- v delta, same v
            q_shift = pin.integrate(model, state.q, sign * SELF_DRIFT_STEP * state.v)
            pin.forwardKinematics(model, self._shift_data, q_shift, state.v)
            centers, rotations = filt.links.placed(self._shift_data.oMi, involved)
            _, qa, qb, m_ = pairs.witnesses(near, centers, rotations)
            pair_rates(self._world_twists(involved), a_idx, b_idx, qa, qb, m_, rate)
            rates.append(rate.copy())
        hddot0 = (rates[0] - rates[1]) / (2.0 * SELF_DRIFT_STEP)
        h = d - s.self_clearance_margin
        return self.exponential_rows(jacobian, h, hdot, hddot0, s.barrier_gain,
                                     np.stack([near, np.full(len(near), -1)], axis=1))

    def _world_twists(self, link_index: list[int]) -> np.ndarray:
        """(L, 6) WORLD-frame spatial velocities (linear at the origin, angular) of the joints of
        the links ``link_index`` from the shifted data (after ``forwardKinematics(q, v)``); the
        other rows are zero."""
        filt = self.filt
        model, data = filt.robot.model, self._shift_data
        out = np.zeros((len(filt.links), 6))
        for li in link_index:
            jid = int(filt.links.joint_ids[li])
            if jid:
                out[li] = pin.getVelocity(model, data, jid, pin.WORLD).vector
        return out
