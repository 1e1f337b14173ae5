"""The conventional measure of the paper's comparison: ``sum_ij 1 / d_ij`` with coal distances."""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..errors import CollidabilityError
from ..geometry.ellipsoid import Ellipsoid
from ..proximity import LinkEllipsoids, ProximityPass
from ..robot import Robot
from ..state import RobotState
from ._min_distance_kernel import value_and_gradient
from .base import Measure, MeasureResult, SceneSample
from .collidability import DEFAULT_DISTANCE_FLOOR


class MinDistanceMeasure(Measure):
    """A sum of soft inverse distances over every link-obstacle pair, ``sum_ij soft_inverse(d_ij)``.

    This is how the paper's conventional baseline, "the inverse of the minimum distance"
    (Section 4), is computed here: summed over all pairs, not the inverse of one minimum, so that
    its gradient is continuous where the nearest pair changes.

    ``d_ij`` is the signed distance between link i's ellipsoid (the geometry the collidability
    measure sees) and obstacle sphere j, from the proximity pass
    (:class:`~collidability.proximity.ProximityPass`: exact to round-off inside and outside, coal
    only for a centre on the ellipsoid's medial axis); ``geometry="collision"``
    uses the link's real collision geometry instead (meshes as convex hulls, minimum over the
    link's shapes). Below ``distance_floor`` [m], and through penetration (``d <= 0``),
    ``1/d`` continues as its tangent line (finite, C1, growing with depth).

    Gradient: ``dd/dtheta = -n^T (J_v + [p]x^T J_w)`` at the link's witness point ``p``, with
    ``n`` the unit normal from link to obstacle (exact for smooth convex pairs).

    Args:
        robot: the arm.
        ellipsoids: link name -> :class:`~collidability.geometry.Ellipsoid` in the link frame.
        links: the links that take part; every link of ``ellipsoids`` by default.
        geometry: ``ellipsoid`` or ``collision`` (above).
        distance_floor: below it, ``1/d`` continues as its tangent [m].
    """

    name = "min_distance"

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], links: list[str] | None = None,
                 geometry: Literal["ellipsoid", "collision"] = "ellipsoid",
                 distance_floor: float = DEFAULT_DISTANCE_FLOOR) -> None:
        if geometry not in ("ellipsoid", "collision"):
            raise CollidabilityError(f"unknown geometry {geometry!r}; valid choices: 'ellipsoid', 'collision'")
        if not (np.isfinite(distance_floor) and distance_floor > 0):
            raise CollidabilityError(f"distance_floor must be > 0 m, got {distance_floor}")
        self.robot = robot
        self.links = LinkEllipsoids(robot, ellipsoids, links)
        self.geometry = geometry
        self.distance_floor = float(distance_floor)
        self.proximity = ProximityPass(robot, self.links, geometry)

    @property
    def distances(self) -> np.ndarray:
        """(L, K) the last :meth:`compute_distances`' signed distances [m]."""
        return self.proximity.result.distance

    @property
    def witness_link(self) -> np.ndarray:
        """(L, K, 3) their witness points on the links, world frame [m]."""
        return self.proximity.result.witness_link

    @property
    def normals(self) -> np.ndarray:
        """(L, K, 3) their unit normals from link to obstacle, world frame."""
        return self.proximity.result.normal

    def compute_distances(self, state: RobotState, scene: SceneSample) -> np.ndarray:
        """(L, K) signed distances, by the proximity pass (:class:`~collidability.proximity.ProximityPass`);
        fills witness points on the links and normals (world)."""
        return self.proximity.compute(state, scene.obstacles).distance

    def nearest(self, state: RobotState, scene: SceneSample, lower_bounds: np.ndarray) -> tuple[float, int, int]:
        """:meth:`ProximityPass.nearest <collidability.proximity.ProximityPass.nearest>`: the
        smallest signed distance, its link and its obstacle index, solving pairs in the order of their
        ``lower_bounds`` (L, K) [m] until a bound passes the best found."""
        return self.proximity.nearest(state, scene.obstacles, lower_bounds)

    def evaluate(self, state: RobotState, scene: SceneSample) -> MeasureResult:
        d = self.compute_distances(state, scene)
        self.penetration = bool(np.any(d <= 0.0))
        if d.size == 0:
            return MeasureResult(0.0, np.zeros(state.robot.nv))
        # compiled (collidability.measures._min_distance_kernel); its numpy reference is
        # collidability.reference.min_distance.value_and_gradient
        gradient = np.empty(state.robot.nv)
        value = value_and_gradient(d, self.witness_link, self.normals, state.joint_jacobians, self.links.support,
                                   self.distance_floor, gradient)
        return MeasureResult(value, gradient)
