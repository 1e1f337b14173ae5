"""Link-obstacle clearance rows: every moving link's ellipsoid against every obstacle.

``h = d - clearance_margin`` with ``d`` the signed distance of the link ellipsoid to the obstacle:
a sphere (:func:`~collidability.control._safety_kernel.obstacle_barrier_rows`, its numpy reference
:func:`~collidability.control._safety_numpy.obstacle_rows`), a half-space
(:mod:`~collidability.control.half_space_barrier`) or a box, capsule, cylinder or convex mesh
(:mod:`~collidability.control.primitive_barrier`). The derivatives are in
:mod:`collidability.control.safety`'s docstring.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...geometry.distance import NEWTON_ITERATIONS
from .._safety_kernel import SharedPairs, obstacle_barrier_rows
from ..barrier_rows import BarrierRows, empty_rows, stack_rows
from ..half_space_barrier import half_space_rows
from ..primitive_barrier import primitive_rows
from .base import RowBarrier

if TYPE_CHECKING:
    from ...measures.base import SceneSample
    from ...state import RobotState
    from ..safety import SafetyFilter


class LinkObstacleBarrier(RowBarrier):
    """The link-obstacle rows (kind ``obstacle``, level ``clearance``); ``least_distance`` is the
    smallest link-obstacle distance ``d`` the last :meth:`rows` saw [m] (``inf`` with no pair)."""

    kind = "obstacle"
    level = "clearance"

    def bind(self, filt: SafetyFilter) -> None:
        self.filt = filt
        self.least_distance = np.inf
        self._buffers: tuple | None = None

    def rows(self, state: RobotState, scene: SceneSample, select: bool = True) -> BarrierRows:
        """The rows of the pairs that enter (every moving pair with ``select=False``), spheres, then
        half-spaces, then the other shapes; the links as the filter last placed them."""
        rows = self.sphere_rows(state, scene, select)
        for shape_rows, block in ((half_space_rows, scene.half_spaces), (primitive_rows, scene.primitives)):
            if len(block.indices):
                more, least = shape_rows(self.filt, state, scene, select)
                rows = stack_rows(rows, more)
                self.least_distance = min(self.least_distance, least)
        return rows

    def sphere_rows(self, state: RobotState, scene: SceneSample, select: bool = True) -> BarrierRows:
        """The spheres' rows alone: compiled, or with the filter's ``backend="numpy"`` the reference."""
        filt = self.filt
        if filt.backend == "numpy":
            from .._safety_numpy import obstacle_rows as reference_obstacle_rows

            rows, self.least_distance = reference_obstacle_rows(filt, state, scene, select, update_links=False)
            return rows
        s = filt.settings
        links, constants = filt.links, filt.constants
        moving = constants.moving
        K, Lm, nv = len(scene.spheres.radii), len(moving), filt.robot.nv
        self.least_distance = np.inf
        if K == 0 or Lm == 0:
            return empty_rows(nv)
        buffers = self._buffers
        if buffers is None or buffers[1].shape != (Lm, K):
            P = Lm * K
            buffers = self._buffers = (
                np.zeros((Lm, K), dtype=np.bool_), np.zeros((Lm, K)), np.zeros((Lm, K, 3)), np.zeros((Lm, K, 3)),
                np.zeros((P, nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P),
                np.zeros(P, dtype=np.int64), np.zeros(P, dtype=np.int64), SharedPairs.none(Lm))
        spheres = scene.spheres
        params = np.array([s.clearance_margin, s.barrier_gain, s.activation_distance, s.horizon, float(select),
                           float(Lm * K)])  # every entering pair's row: the filter selects
        count, _ = obstacle_barrier_rows(
            state.joint_jacobians, state.joint_jacobians_dot, state.v, constants.moving_support,
            np.ascontiguousarray(links.centers[moving]), np.ascontiguousarray(links.rotations[moving]),
            constants.moving_radii, np.ascontiguousarray(spheres.positions, dtype=float),
            np.ascontiguousarray(spheres.velocities, dtype=float),
            np.ascontiguousarray(spheres.accelerations, dtype=float), np.ascontiguousarray(spheres.radii, dtype=float),
            params, NEWTON_ITERATIONS, *buffers)
        self.least_distance = float(buffers[1].min())
        jac, lower, h, hdot, drift, li, ki = (b[:count] for b in buffers[4:11])
        return BarrierRows(jac.copy(), lower.copy(), h.copy(), hdot.copy(), drift.copy(), np.zeros(count, dtype=int),
                           np.stack([li, spheres.indices[ki]], axis=1))
