"""The proximity stage of a step: link geometry placed once from the state, and one pass over
every link-obstacle pair.

Second in a step's data flow (state, proximity, measures, controller, filter, engine,
recorder). :class:`LinkEllipsoids` places the chosen links' ellipsoids from a
:class:`~collidability.state.RobotState`; :class:`ProximityPass` gives, for every link and every
obstacle of a scene's sample (:class:`~collidability.obstacles.ObstacleSample`), the signed
distance, the witness points on both and the unit normal from link to obstacle, as one
:class:`Proximity`. The min-distance baseline, the safety filter's Python rows, the look-ahead's
fallback and the clearance metrics read it.

Per shape kind: an ellipsoid-sphere pair is solved exactly by the compiled Newton iteration
(:func:`collidability.geometry.distance.polish_ellipsoid_sphere`); the rare pair it leaves (a
sphere centre on the ellipsoid's medial axis, deep inside) goes to coal, or is pushed straight
out (the safety filter's choice, as its compiled kernel does). A half-space is closed form. A
box or a capsule is solved by the compiled active-set iteration with a duality certificate
(:mod:`collidability.geometry._primitive_kernel`); a pair it does not certify (penetration)
goes to coal, at coal's default EPA tolerance (the tight one returns wrong depths for boxes
without failing), or keeps the kernel's conservative plane bound with ``push_out``. The links'
real collision geometry (meshes as convex hulls) is always coal's. The compiled step and the filter kernel call
the same per-pair solver (:func:`collidability.geometry._distance_kernel.polish_pair`), and in
the compiled step the min-distance measure's pairs serve the filter's rows
(:class:`collidability.control._safety_kernel.SharedPairs`): one solve per pair and step.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ._kinematics_kernel import place_points
from .errors import CollidabilityError, InvalidFrame
from .geometry._distance_kernel import half_space_pairs
from .geometry._primitive_kernel import (
    PAIR_SIZE,
    PRIMITIVE_ITERATIONS,
    primitive_pairs,
    scatter_records,
)
from .geometry.distance import polish_ellipsoid_sphere
from .geometry.ellipsoid import Ellipsoid
from .obstacles import ObstacleSample
from .obstacles.scene import primitive_shape
from .robot import Robot
from .state import RobotState

#: What a pair the exact solver leaves gets: ``coal``'s signed distance, or ``push_out``: the
#: centre-to-centre direction and a depth of the link's smallest semi-axis plus the radius.
MEDIAL_AXIS_CHOICES = ("coal", "push_out")
FALLBACK_EPA_TOLERANCE = 1e-6  # coal's default
_EPA_FAILED = -1e100  # coal reports a failed EPA as -DBL_MAX


class LinkEllipsoids:
    """Ellipsoids of the chosen links, in their joints' frames, and their world poses per state.

    Args:
        robot: the arm.
        ellipsoids: link name -> :class:`~collidability.geometry.Ellipsoid` in the link frame.
        links: the links that take part (each must have an ellipsoid); by default every moving
            link with one.

    Attributes:
        names: the links, in the order of every (L, ...) array; ``joint_ids`` (L,) their joints;
        support: (L, nv) 0/1, the DoFs that move each link; ``radii`` (L, 3) semi-axes [m];
        centers: (L, 3) world centres ``x_ic`` and ``rotations`` (L, 3, 3) world from
            ellipsoid axes, as the last :meth:`update` placed them.
    """

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], links: list[str] | None = None) -> None:
        names = [n for n in (links or [link.name for link in robot.moving_links]) if n in ellipsoids]
        missing = [n for n in (links or []) if n not in ellipsoids]
        if missing:
            raise InvalidFrame(missing[0], sorted(ellipsoids), what="link with a fitted ellipsoid")
        self.robot = robot
        self.names = names
        infos = [robot.link(n) for n in names]
        self.joint_ids = np.array([i.joint_id for i in infos], dtype=int)
        self.support = np.ascontiguousarray(robot.joint_support[self.joint_ids].reshape(-1, robot.nv))  # (L, nv) 0/1
        joint_frame = [ellipsoids[n].transformed(i.joint_from_link.rotation, i.joint_from_link.translation)
                       for n, i in zip(names, infos)]
        self.center_joint = np.array([e.center for e in joint_frame]).reshape(-1, 3)  # (L, 3)
        self.rotation_joint = np.array([e.rotation for e in joint_frame]).reshape(-1, 3, 3)
        self.radii = np.array([e.radii for e in joint_frame]).reshape(-1, 3)
        L = len(names)
        self.centers = np.zeros((L, 3))
        self.rotations = np.zeros((L, 3, 3))
        self._joint_id_list = [int(j) for j in self.joint_ids]

    def __len__(self) -> int:
        return len(self.names)

    def update(self, state: RobotState) -> None:
        """World centres (L, 3) ``x_ic`` and rotations (L, 3, 3) ``R_i`` at the state's q."""
        place_points(state.joint_poses[self.joint_ids], self.center_joint, self.rotation_joint, self.centers,
                     self.rotations)

    def placed(self, oMi, indices) -> tuple[np.ndarray, np.ndarray]:
        """World centres (L, 3) and rotations (L, 3, 3) from ``data.oMi``, filled for the links
        ``indices`` only (the other rows are zero); the stored poses are left as they are."""
        indices = np.asarray(indices, dtype=int)
        poses = np.array([oMi[self._joint_id_list[i]].homogeneous for i in indices]).reshape(-1, 4, 4)
        centers, rotations = np.zeros_like(self.centers), np.zeros_like(self.rotations)
        sub_c, sub_r = np.zeros((len(indices), 3)), np.zeros((len(indices), 3, 3))
        place_points(poses, self.center_joint[indices], self.rotation_joint[indices], sub_c, sub_r)
        centers[indices], rotations[indices] = sub_c, sub_r
        return centers, rotations

    def placed_at(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """World centres (L, 3) and rotations (L, 3, 3) at the state's joint poses, as new arrays
        (the stored poses are left as they are)."""
        centers, rotations = np.zeros_like(self.centers), np.zeros_like(self.rotations)
        place_points(state.joint_poses[self.joint_ids], self.center_joint, self.rotation_joint, centers, rotations)
        return centers, rotations

    def update_from_placements(self, oMi) -> None:
        """World centres and rotations from Pinocchio's joint placements ``data.oMi``."""
        poses = np.array([oMi[jid].homogeneous for jid in self._joint_id_list]).reshape(-1, 4, 4)  # world from joint
        place_points(poses, self.center_joint, self.rotation_joint, self.centers, self.rotations)


def reach_radius(robot: Robot, joint_ids: np.ndarray, centers_joint: np.ndarray, radii: np.ndarray) -> float:
    """An upper bound [m] of how far link ellipsoids reach from the base origin at any
    configuration: for each link (its joint ``joint_ids``, its ellipsoid's centre ``centers_joint``
    (L, 3) in that joint's frame and semi-axes ``radii`` (L, 3)), the sum of the joint placements'
    translations along the chain, plus the centre's offset and the largest semi-axis (the triangle
    inequality). A prismatic joint adds its largest travel; ``inf`` if that is unbounded."""
    model = robot.model
    depth = np.zeros(model.njoints)
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        travel = 0.0
        if "JointModelP" in joint.shortname():  # prismatic: its travel
            idx = joint.idx_q
            travel = float(max(abs(model.lowerPositionLimit[idx]), abs(model.upperPositionLimit[idx])))
            if not np.isfinite(travel):
                return float("inf")
        depth[jid] = depth[model.parents[jid]] + float(np.linalg.norm(model.jointPlacements[jid].translation)) + travel
    offsets = np.linalg.norm(np.asarray(centers_joint, dtype=float), axis=1) + np.max(radii, axis=1)
    return float(np.max(depth[np.asarray(joint_ids, dtype=int)] + offsets)) if len(offsets) else 0.0


def distance_request(epa_tolerance: float = 1e-10) -> coal.DistanceRequest:
    """Signed distance with witness points, GJK/EPA tolerances tight enough for 1e-5 gradients."""
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = 1e-10
    req.epa_tolerance = epa_tolerance
    return req


def signed_distance(shape: coal.CollisionGeometry, tf: coal.Transform3s, obstacle: coal.CollisionGeometry,
                    obstacle_tf: coal.Transform3s, request: coal.DistanceRequest, result: coal.DistanceResult,
                    fallback: coal.DistanceRequest) -> float:
    """coal's signed distance of a link shape and an obstacle shape (a sphere, a half-space),
    witness points and normal (link to obstacle) in ``result``.

    With the tight EPA tolerance of :func:`distance_request`, EPA can run out of iterations on
    a penetrating pair and coal then returns ``-DBL_MAX``. Such a pair is computed again with
    coal's default EPA tolerance (1e-6), which gives the penetration depth to about 1e-6 m.
    """
    result.clear()
    d = coal.distance(shape, tf, obstacle, obstacle_tf, request, result)
    if not d > _EPA_FAILED:  # also NaN
        result.clear()
        d = coal.distance(shape, tf, obstacle, obstacle_tf, fallback, result)
        if not (d > _EPA_FAILED and np.isfinite(d)):
            what = f"a sphere of radius {obstacle.radius}" if isinstance(obstacle, coal.Sphere) else \
                f"a {type(obstacle).__name__}"
            raise CollidabilityError(f"coal could not compute the signed distance of a {type(shape).__name__} and "
                                     f"{what} at {np.asarray(obstacle_tf.getTranslation())}")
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


class Proximity(NamedTuple):
    """Every (link, obstacle) pair of one pass, world frame; obstacles in the scene's order.

    Attributes:
        distance: (L, K) signed distances [m] (negative: penetration depth).
        witness_link: (L, K, 3) the link's nearest point [m].
        witness_obstacle: (L, K, 3) the obstacle's nearest point [m].
        normal: (L, K, 3) the unit normal from link to obstacle (the distance's gradient in the
            obstacle's position).
        exact: (L, K) True where the exact compiled solver gave the pair (False: the medial-axis
            choice, or the collision geometry's coal).
        primitive_records: (L, K_p, ``PAIR_SIZE``) the boxes' and capsules' pair records with
            their witness features (:mod:`collidability.geometry._primitive_kernel`), the
            primitive block's order; the filter's rows read them.
    """

    distance: np.ndarray
    witness_link: np.ndarray
    witness_obstacle: np.ndarray
    normal: np.ndarray
    exact: np.ndarray
    primitive_records: np.ndarray


class ProximityPass:
    """One pass of signed distances, witness points and normals from links to obstacles.

    Args:
        robot: the arm.
        links: the :class:`LinkEllipsoids` whose links take part (their ellipsoids, or with
            ``geometry="collision"`` their real collision geometry).
        geometry: ``ellipsoid`` (the fitted ellipsoids, exact compiled solver) or ``collision``
            (the URDF's collision shapes, meshes as convex hulls, coal; the minimum over a
            link's shapes).
        medial_axis: what a pair the exact solver leaves gets (:data:`MEDIAL_AXIS_CHOICES`).

    :meth:`compute` fills this object's buffers (the next call overwrites them). A link fixed
    to the world (the base) and an obstacle other than a sphere (a half-space, a box, a capsule)
    are the robot's mount: their pair is left out (distance ``inf``), so a base standing on its
    table is not a collision.
    """

    def __init__(self, robot: Robot, links: LinkEllipsoids, geometry: Literal["ellipsoid", "collision"] = "ellipsoid",
                 medial_axis: Literal["coal", "push_out"] = "coal") -> None:
        if geometry not in ("ellipsoid", "collision"):
            raise CollidabilityError(f"unknown geometry {geometry!r}; valid choices: 'ellipsoid', 'collision'")
        if medial_axis not in MEDIAL_AXIS_CHOICES:
            raise CollidabilityError(f"unknown medial_axis {medial_axis!r}; valid choices: {list(MEDIAL_AXIS_CHOICES)}")
        self.robot, self.links, self.geometry, self.medial_axis = robot, links, geometry, medial_axis
        self._request = distance_request()
        self._fallback_request = distance_request(FALLBACK_EPA_TOLERANCE)
        self._coal_primitives: dict = {}
        self._result = coal.DistanceResult()
        if geometry == "ellipsoid":
            self._shapes = [[(coal.Ellipsoid(*r), None)] for r in links.radii]
        else:
            self._shapes = [convex_collision_shapes(robot, n) for n in links.names]
        self._spheres: dict[float, coal.Sphere] = {}
        self._joint_ids = np.ascontiguousarray(links.joint_ids, dtype=np.int64)
        self._fixed = self._joint_ids == 0  # links on the world: the mount's
        self.result = self._allocate(0)

    def _allocate(self, K: int, K_p: int = 0) -> Proximity:
        L = len(self.links)
        return Proximity(np.zeros((L, K)), np.zeros((L, K, 3)), np.zeros((L, K, 3)), np.zeros((L, K, 3)),
                         np.zeros((L, K), dtype=bool), np.zeros((L, K_p, PAIR_SIZE)))

    def _sphere(self, radius: float) -> coal.Sphere:
        if radius not in self._spheres:
            self._spheres[radius] = coal.Sphere(radius)
        return self._spheres[radius]

    def link_transforms(self, state: RobotState, li: int) -> list[coal.Transform3s]:
        """World placements of link ``li``'s shapes at the state's poses."""
        links = self.links
        if self.geometry == "ellipsoid":
            return [coal.Transform3s(links.rotations[li], links.centers[li])]
        oMi = state.joint_placement(int(links.joint_ids[li]))
        return [coal.Transform3s(oMg.rotation, oMg.translation)
                for oMg in (oMi * placement for _, placement in self._shapes[li])]

    def compute(self, state: RobotState, obstacles: ObstacleSample, update_links: bool = True) -> Proximity:
        """Every pair at the state's placements (``update_links=False``: the links as last placed).

        Raises :class:`CollidabilityError` where coal cannot compute a pair it is asked for.
        """
        links = self.links
        if update_links:
            links.update(state)
        spheres, planes, boxes = obstacles.spheres, obstacles.half_spaces, obstacles.primitives
        K, K_p = len(obstacles.poses), len(boxes.indices)
        out = self.result
        if out.distance.shape != (len(links), K) or out.primitive_records.shape[1] != K_p:
            out = self.result = self._allocate(K, K_p)
        if not (len(links) and K):
            return out
        if self.geometry == "collision":
            mount = self._mount(obstacles, K)
            out.exact[:] = False
            self._coal_pairs(state, obstacles, ~mount)
            out.distance[mount] = np.inf
            out.exact[mount] = True
            return out
        index = spheres.indices
        if len(index):
            exact, d, witness, normal = polish_ellipsoid_sphere(links.radii, links.rotations, links.centers,
                                                                spheres.positions, spheres.radii)
            out.distance[:, index], out.witness_link[:, index], out.normal[:, index] = d, witness, normal
            out.exact[:, index] = exact
            if not exact.all():
                left = np.zeros((len(links), K), dtype=bool)
                left[:, index] = ~exact
                if self.medial_axis == "push_out":
                    self._push_out(spheres.positions, spheres.radii, index, ~exact)
                else:
                    self._coal_pairs(state, obstacles, left)
            out.witness_obstacle[:, index] = (spheres.positions[None]
                                              - spheres.radii[None, :, None] * out.normal[:, index])
        if len(planes.indices):
            self._half_space_pairs(planes)
        if K_p:
            self._primitive_pairs(state, obstacles)
        return out  # the compiled solvers leave the mount's pairs out themselves

    def _mount(self, obstacles: ObstacleSample, K: int) -> np.ndarray:
        """(L, K) the pairs of a link fixed to the world and an obstacle other than a sphere: the
        robot's mount (a base on its table, beside its wall), which no motion of the arm
        changes; left out."""
        mount = np.zeros((len(self.links), K), dtype=bool)
        mount[np.ix_(self._fixed, obstacles.half_spaces.indices)] = True
        mount[np.ix_(self._fixed, obstacles.primitives.indices)] = True
        return mount

    def _half_space_pairs(self, planes) -> None:
        """Ellipsoid to half-space in closed form, compiled
        (:func:`collidability.geometry._distance_kernel.half_space_pairs`; numpy reference:
        :func:`collidability.reference.geometry.half_space_pairs`): the link's deepest point
        ``p = c - Sigma n / s`` with ``Sigma = R diag(a^2) R^T``, ``s = sqrt(n^T Sigma n)``, and
        ``d = n . c - s - b`` (signed: negative is the depth below the plane); the mount's pairs
        ``inf``."""
        links, out, index = self.links, self.result, planes.indices
        L, K_h = len(links), len(index)
        distance, witness, normal = np.empty((L, K_h)), np.empty((L, K_h, 3)), np.empty((L, K_h, 3))
        half_space_pairs(links.centers, links.rotations, links.radii, self._joint_ids,
                         np.ascontiguousarray(planes.normals, dtype=float),
                         np.ascontiguousarray(planes.offsets, dtype=float), 0, distance, witness, normal)
        out.distance[:, index], out.witness_link[:, index], out.normal[:, index] = distance, witness, normal
        depth = np.where(np.isfinite(distance), distance, 0.0)
        out.witness_obstacle[:, index] = witness - depth[..., None] * planes.normals[None]
        out.exact[:, index] = True

    def _primitive_pairs(self, state: RobotState, obstacles: ObstacleSample) -> None:
        """Boxes and capsules: the compiled active set with its certificate
        (:func:`collidability.geometry._primitive_kernel.primitive_pairs`; coal is the reference),
        and coal, or the kernel's plane bound with ``push_out``, where it does not certify."""
        links, out, boxes = self.links, self.result, obstacles.primitives
        records = out.primitive_records
        primitive_pairs(links.centers, links.rotations, links.radii, self._joint_ids, boxes.kinds,
                        np.ascontiguousarray(boxes.sizes, dtype=float), np.ascontiguousarray(boxes.positions, dtype=float),
                        np.ascontiguousarray(boxes.frames, dtype=float), PRIMITIVE_ITERATIONS, records)
        index = boxes.indices
        if not scatter_records(records, index, out.distance, out.witness_link, out.witness_obstacle, out.normal,
                               out.exact) and self.medial_axis == "coal":
            left = np.zeros(out.distance.shape, dtype=bool)
            left[:, index] = ~out.exact[:, index]
            self._coal_pairs(state, obstacles, left)

    def _push_out(self, positions: np.ndarray, radii: np.ndarray, index: np.ndarray, left: np.ndarray) -> None:
        """The medial-axis pairs ``left`` (L, K_s): the centre-to-centre normal and a depth of
        the link's smallest semi-axis plus the radius (the filter's compiled kernel does the same)."""
        links, out = self.links, self.result
        for li, ks in zip(*np.nonzero(left)):
            k = index[ks]
            direction = positions[ks] - links.centers[li]
            length = np.linalg.norm(direction)
            out.normal[li, k] = direction / length if length > 0 else np.array([1.0, 0.0, 0.0])
            out.distance[li, k] = -(links.radii[li].min() + radii[ks])
            out.witness_link[li, k] = links.centers[li]

    def _coal_obstacles(self, obstacles: ObstacleSample) -> list:
        """``(coal shape, its world transform)`` per obstacle, the scene's order."""
        eye = np.eye(3)
        placed: list = [None] * len(obstacles.poses)
        spheres, planes = obstacles.spheres, obstacles.half_spaces
        for row, k in enumerate(spheres.indices):
            placed[k] = (self._sphere(float(spheres.radii[row])), coal.Transform3s(eye, spheres.positions[row]))
        for row, k in enumerate(planes.indices):
            placed[k] = (coal.Halfspace(planes.normals[row], float(planes.offsets[row])), coal.Transform3s())
        boxes = obstacles.primitives
        for row, k in enumerate(boxes.indices):
            placed[k] = (self._coal_primitive(int(boxes.kinds[row]), boxes.sizes[row]),
                         coal.Transform3s(boxes.frames[row], boxes.positions[row]))
        return placed

    def _coal_pairs(self, state: RobotState, obstacles: ObstacleSample, left: np.ndarray) -> None:
        """coal's signed distance for the pairs ``left`` (L, K): the minimum over each link's shapes."""
        out = self.result
        res, fallback = self._result, self._fallback_request
        placed = self._coal_obstacles(obstacles)
        for li in np.nonzero(left.any(axis=1))[0]:
            tfs = self.link_transforms(state, int(li))
            for k in np.nonzero(left[li])[0]:
                shape_o, tf_o = placed[k]
                req = self._request_for(shape_o)
                best = np.inf
                for (shape, _), tf in zip(self._shapes[li], tfs):
                    d = signed_distance(shape, tf, shape_o, tf_o, req, res, fallback)
                    if d < best:
                        best = d
                        out.witness_link[li, k] = res.getNearestPoint1()
                        out.witness_obstacle[li, k] = res.getNearestPoint2()
                        out.normal[li, k] = res.normal
                out.distance[li, k] = best

    def _coal_primitive(self, kind: int, size: np.ndarray) -> coal.CollisionGeometry:
        """coal's shape of a primitive block's row (a mesh's hull built once, then kept)."""
        key = (kind, size.tobytes())
        shape = self._coal_primitives.get(key)
        if shape is None:
            shape = self._coal_primitives[key] = primitive_shape(kind, size).coal_shape()
        return shape

    def _request_for(self, shape: coal.CollisionGeometry) -> coal.DistanceRequest:
        """The tight request for a sphere or a half-space; for every convex primitive (a box, a
        capsule, a cylinder, an ellipsoid, a convex mesh) coal's default EPA tolerance: the tight
        one returns wrong penetration depths for them without failing (``tests/test_primitives.py``)."""
        return self._request if isinstance(shape, (coal.Sphere, coal.Halfspace)) else self._fallback_request

    def nearest(self, state: RobotState, obstacles: ObstacleSample,
                lower_bounds: np.ndarray) -> tuple[float, int, int]:
        """The smallest signed distance over every (link, obstacle) pair, its link and its obstacle index, at
        the state's placements, given ``lower_bounds`` (L, K) of every pair's distance [m].

        Pairs are solved in increasing order of their bound until the bound reaches the best
        distance found, so the result is :meth:`compute`'s minimum (and its link) with fewer
        coal calls. ``(inf, -1, -1)`` without pairs. The buffers are left as they were. The mount's
        pairs are left out, as :meth:`compute` leaves them.
        """
        L, K = len(self.links), len(obstacles.poses)
        if not (L and K):
            return float("inf"), -1, -1
        res, fallback = self._result, self._fallback_request
        placed_obstacles = self._coal_obstacles(obstacles)
        lower_bounds = np.where(self._mount(obstacles, K), np.inf, lower_bounds)
        best, best_link, best_obstacle = np.inf, -1, -1
        placed: dict[int, list] = {}
        for flat in np.argsort(lower_bounds, axis=None):
            li, k = divmod(int(flat), K)
            if lower_bounds[li, k] >= best:
                break
            tfs = placed.get(li)
            if tfs is None:
                tfs = placed[li] = self.link_transforms(state, li)
            shape_o, tf_o = placed_obstacles[k]
            for (shape, _), tf in zip(self._shapes[li], tfs):
                d = signed_distance(shape, tf, shape_o, tf_o, self._request_for(shape_o), res, fallback)
                if d < best:
                    best, best_link, best_obstacle = d, li, k
        return float(best), best_link, best_obstacle
