"""The conventional measure of the paper's comparison: ``sum_ij 1 / d_ij`` with coal distances."""

from __future__ import annotations

from typing import Literal

import coal
import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError
from ..geometry.distance import polish_ellipsoid_sphere
from ..geometry.ellipsoid import Ellipsoid
from ..robot import Robot
from ..state import RobotState
from ._min_distance_kernel import value_and_gradient
from .base import Measure, MeasureResult, SceneSample
from .collidability import DEFAULT_DISTANCE_FLOOR, LinkEllipsoids


def distance_request(epa_tolerance: float = 1e-10) -> coal.DistanceRequest:
    """Signed distance with witness points, GJK/EPA tolerances tight enough for 1e-5 gradients."""
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = 1e-10
    req.epa_tolerance = epa_tolerance
    return req


FALLBACK_EPA_TOLERANCE = 1e-6  # coal's default
_EPA_FAILED = -1e100  # coal reports a failed EPA as -DBL_MAX


def signed_distance(shape: coal.CollisionGeometry, tf: coal.Transform3s, sphere: coal.Sphere,
                    sphere_tf: coal.Transform3s, request: coal.DistanceRequest, result: coal.DistanceResult,
                    fallback: coal.DistanceRequest) -> float:
    """coal's signed distance of one shape-sphere pair, witness points and normal in ``result``.

    With the tight EPA tolerance of :func:`distance_request`, EPA can run out of iterations on
    a penetrating pair and coal then returns ``-DBL_MAX``. Such a pair is computed again with
    coal's default EPA tolerance (1e-6), which gives the penetration depth to about 1e-6 m.
    """
    result.clear()
    d = coal.distance(shape, tf, sphere, sphere_tf, request, result)
    if not d > _EPA_FAILED:  # also NaN
        result.clear()
        d = coal.distance(shape, tf, sphere, sphere_tf, fallback, result)
        if not (d > _EPA_FAILED and np.isfinite(d)):
            raise CollidabilityError(f"coal could not compute the signed distance of a {type(shape).__name__} and "
                                     f"a sphere of radius {sphere.radius} at {np.asarray(sphere_tf.getTranslation())}")
    return d


def build_convex_hull(mesh: coal.BVHModelBase, what: str) -> None:
    """``mesh.convex``: its convex hull with triangle faces, or with polygon faces where a hull
    vertex would have more than coal's 255 triangle neighbours (dense near-convex meshes such as
    Centauro's pelvis: "Too many neighbors"). Both are the same hull; coal's GJK and EPA read only
    its support function."""
    try:
        mesh.buildConvexHull(True, "Qt")
    except RuntimeError as exc:
        try:
            mesh.buildConvexHull(False, "")
        except RuntimeError:
            raise CollidabilityError(f"coal cannot build the convex hull of {what} ({mesh.num_vertices} vertices): "
                                     f"{str(exc).splitlines()[-1]}; simplify the mesh, or leave the link out "
                                     "with ellipsoids.links") from None


def convex_collision_shapes(robot: Robot, link: str) -> list[tuple[coal.CollisionGeometry, pin.SE3]]:
    """The link's collision geometry as coal shapes with placements in the joint frame.

    Meshes are replaced by their convex hull, for which coal gives signed distances
    (:func:`build_convex_hull`).
    """
    shapes = []
    for gid in robot.link(link).geometry_ids:
        geom = robot.collision_model.geometryObjects[gid]
        shape = geom.geometry
        if isinstance(shape, coal.BVHModelBase):
            if shape.convex is None:  # built once per mesh, kept on the robot's geometry
                build_convex_hull(shape, f"link {link!r} mesh {geom.name!r}")
            shape = shape.convex
        shapes.append((shape, pin.SE3(geom.placement)))
    return shapes


class MinDistanceMeasure(Measure):
    """A sum of soft inverse distances over every link-obstacle pair, ``sum_ij soft_inverse(d_ij)``.

    This is how the paper's conventional baseline, "the inverse of the minimum distance"
    (Section 4), is computed here: summed over all pairs, not the inverse of one minimum, so that
    its gradient is continuous where the nearest pair changes.

    ``d_ij`` is coal's signed distance between link i's ellipsoid (``coal.Ellipsoid``, the
    geometry the collidability measure sees) and obstacle sphere j, polished to round-off by
    :func:`polish_ellipsoid_sphere` (inside and outside; coal's value stands only for a centre on
    the ellipsoid's medial axis); ``geometry="collision"``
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
        self._request = distance_request()
        self._fallback_request = distance_request(FALLBACK_EPA_TOLERANCE)
        self._result = coal.DistanceResult()
        if geometry == "ellipsoid":
            self._shapes = [[(coal.Ellipsoid(*r), None)] for r in self.links.radii]
        else:
            self._shapes = [convex_collision_shapes(robot, n) for n in self.links.names]
        self._spheres: dict[float, coal.Sphere] = {}
        self.distances = np.zeros((0, 0))
        self.witness_link = np.zeros((0, 0, 3))
        self.normals = np.zeros((0, 0, 3))

    def _sphere(self, radius: float) -> coal.Sphere:
        if radius not in self._spheres:
            self._spheres[radius] = coal.Sphere(radius)
        return self._spheres[radius]

    def compute_distances(self, state: RobotState, scene: SceneSample) -> np.ndarray:
        """(L, K) signed distances; fills witness points on the links and normals (world)."""
        links = self.links
        links.update(state)
        L, K = len(links), len(scene.spheres.radii)
        if self.distances.shape != (L, K):
            self.distances = np.zeros((L, K))
            self.witness_link = np.zeros((L, K, 3))
            self.normals = np.zeros((L, K, 3))
        if not K:
            return self.distances
        solved = np.zeros((L, K), dtype=bool)
        if self.geometry == "ellipsoid":  # the exact solver first; coal only where it leaves a pair
            solved, d, witness, normal = polish_ellipsoid_sphere(
                links.radii, links.rotations, links.centers, scene.spheres.positions, scene.spheres.radii)
            self.distances[solved] = d[solved]
            self.witness_link[solved] = witness[solved]
            self.normals[solved] = normal[solved]
            if solved.all():
                return self.distances
        eye = np.eye(3)
        sphere_tf = [coal.Transform3s(eye, scene.spheres.positions[k]) for k in range(K)]
        spheres = [self._sphere(float(r)) for r in scene.spheres.radii]
        res, req, fallback = self._result, self._request, self._fallback_request
        for li in range(L):
            if solved[li].all():
                continue
            tfs = self._link_transforms(state, li)
            for k in range(K):
                if solved[li, k]:
                    continue
                best = np.inf
                for (shape, _), tf in zip(self._shapes[li], tfs):
                    d = signed_distance(shape, tf, spheres[k], sphere_tf[k], req, res, fallback)
                    if d < best:
                        best = d
                        self.witness_link[li, k] = res.getNearestPoint1()
                        self.normals[li, k] = res.normal
                self.distances[li, k] = best
        return self.distances

    def _link_transforms(self, state: RobotState, li: int) -> list[coal.Transform3s]:
        """World placements of link ``li``'s shapes (``self._shapes[li]``) at the state's poses."""
        links = self.links
        if self.geometry == "ellipsoid":
            return [coal.Transform3s(links.rotations[li], links.centers[li])]
        oMi = state.joint_placement(int(links.joint_ids[li]))
        return [coal.Transform3s(oMg.rotation, oMg.translation)
                for oMg in (oMi * placement for _, placement in self._shapes[li])]

    def nearest(self, state: RobotState, scene: SceneSample, lower_bounds: np.ndarray) -> tuple[float, int]:
        """The smallest signed distance over every (link, obstacle) pair and its link index, at
        the state's placements, given ``lower_bounds`` (L, K) of every pair's distance [m].

        Pairs are solved in increasing order of their bound until the bound reaches the best
        distance found, so the result is :meth:`compute_distances`' minimum (and its link) with
        fewer coal calls. ``(inf, -1)`` without pairs. ``distances`` is left as it was.
        """
        L, K = len(self.links), len(scene.spheres.radii)
        if not (L and K):
            return float("inf"), -1
        eye = np.eye(3)
        res, req, fallback = self._result, self._request, self._fallback_request
        best, best_link = np.inf, -1
        placed: dict[int, list] = {}
        for flat in np.argsort(lower_bounds, axis=None):
            li, k = divmod(int(flat), K)
            if lower_bounds[li, k] >= best:
                break
            tfs = placed.get(li)
            if tfs is None:
                tfs = placed[li] = self._link_transforms(state, li)
            sphere_tf = coal.Transform3s(eye, scene.spheres.positions[k])
            sphere = self._sphere(float(scene.spheres.radii[k]))
            for (shape, _), tf in zip(self._shapes[li], tfs):
                d = signed_distance(shape, tf, sphere, sphere_tf, req, res, fallback)
                if d < best:
                    best, best_link = d, li
        return float(best), best_link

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
