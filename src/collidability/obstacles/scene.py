"""Obstacles as objects, and the scene that samples them into packed arrays.

An :class:`Obstacle` is a shape, a motion and a name. A :class:`Scene` holds them and samples
them all at a time t, or on a time grid, into an :class:`ObstacleSample`: one packed block per
shape kind (:class:`SphereBlock`, :class:`HalfSpaceBlock`, :class:`PrimitiveBlock` for boxes and
capsules) and every obstacle's pose and twist, in the scene's order. Every consumer (the measures, the filter, the look-ahead, the compiled loop, the log, the
metrics, the playback, MuJoCo) reads that form; live obstacles
(:meth:`~collidability.control.reactive.ReactiveController.set_obstacles`) build the same one
with :meth:`ObstacleSample.spheres_only`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..errors import CollidabilityError
from ._motion_kernel import advance_linear
from .meshes import ConvexMesh  # noqa: F401  (registers the convex mesh in PRIMITIVE_CLASSES)
from .motion import Motion, StaticMotion, UniformMotion, quaternion_matrices, quaternion_xyzw
from .shapes import PRIMITIVE_CLASSES, HalfSpace, Shape, Sphere

_IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Obstacle:
    """An obstacle: a shape in its own frame, the motion of that frame, and a name.

    Attributes:
        shape: the :class:`~collidability.obstacles.shapes.Shape` (a
            :class:`~collidability.obstacles.shapes.Sphere`, a
            :class:`~collidability.obstacles.shapes.HalfSpace`, a
            :class:`~collidability.obstacles.shapes.Box` or a
            :class:`~collidability.obstacles.shapes.Capsule`).
        motion: how its frame moves (:class:`~collidability.obstacles.motion.StaticMotion`,
            :class:`~collidability.obstacles.motion.UniformMotion`,
            :class:`~collidability.obstacles.motion.WaypointMotion`, or any
            :class:`~collidability.obstacles.motion.Motion`).
        name: a name for messages, logs and the playback.
    """

    shape: Shape
    motion: Motion
    name: str = "obstacle"

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Shape):
            raise CollidabilityError(f"obstacle {self.name!r}: shape must be a collidability.obstacles Shape "
                                     f"(e.g. Sphere(radius)), got {type(self.shape).__name__}")
        if not isinstance(self.motion, Motion):
            raise CollidabilityError(f"obstacle {self.name!r}: motion must be a collidability.obstacles Motion "
                                     f"(StaticMotion, UniformMotion, WaypointMotion), got {type(self.motion).__name__}")


def SphereObstacle(radius: float, motion: Motion, name: str = "obstacle") -> Obstacle:  # noqa: N802 (a constructor)
    """The sphere obstacle of Eq. 8: ``Obstacle(Sphere(radius), motion, name)``.

    Args:
        radius: the sphere's radius ``r_j`` [m], > 0.
        motion: how its centre moves.
        name: a name for messages, logs and the playback.
    """
    try:
        shape = Sphere(radius)
    except CollidabilityError as error:
        raise CollidabilityError(f"obstacle {name!r}: radius must be positive, got {radius}") from error
    return Obstacle(shape, motion, name)


class SphereBlock(NamedTuple):
    """The scene's spheres, packed: ``(K_s, ...)`` arrays at one time (a grid sample puts an
    ``(n,)`` time axis first on the motion arrays), world frame.

    Attributes:
        positions: (K_s, 3) centres ``x_jc`` [m] (Eq. 8).
        velocities: (K_s, 3) their velocities ``xdot_jc`` [m/s].
        accelerations: (K_s, 3) their accelerations [m/s^2] (the filter's barriers read them).
        radii: (K_s,) radii ``r_j`` [m].
        indices: (K_s,) each sphere's place in the scene's obstacle list.
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    radii: np.ndarray
    indices: np.ndarray


class CloudPoints(NamedTuple):
    """A point cloud's measured points, kept beside the sphere obstacles that cover it.

    Attributes:
        name: the cloud's name.
        indices: (n,) the scene indices of its sphere obstacles; they move together.
        offsets: (N, 3) the points, world frame, less the first sphere's centre at t = 0 [m]: the
            points move with that sphere (the playback draws them in its frame).
    """

    name: str
    indices: np.ndarray
    offsets: np.ndarray


class HalfSpaceBlock(NamedTuple):
    """The scene's half-spaces, packed like :class:`SphereBlock`: the solid of each is
    ``{x : normals[k] . x <= offsets[k]}``, world frame.

    Attributes:
        normals: (K_h, 3) outward unit normals (constant: a half-space that turns packs into the
            primitive block instead).
        offsets: (K_h,) ``n . origin`` [m].
        velocities: (K_h, 3) the frame origin's velocity [m/s] (the plane moves at ``n . v``).
        accelerations: (K_h, 3) its acceleration [m/s^2].
        indices: (K_h,) each half-space's place in the scene's obstacle list.
    """

    normals: np.ndarray
    offsets: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    indices: np.ndarray

    @classmethod
    def empty(cls) -> HalfSpaceBlock:
        """No half-spaces."""
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))


class PrimitiveBlock(NamedTuple):
    """The scene's boxes, capsules and convex meshes, packed like :class:`SphereBlock`, world frame.

    Attributes:
        kinds: (K_p,) ``BOX``, ``CAPSULE``, ``POLYTOPE``, ``CYLINDER`` or ``ELLIPSOID`` (:mod:`collidability.geometry._primitive_kernel`).
        sizes: (K_p, W) a box's half extents; a capsule's ``(radius, length / 2, 0)`` [m]; a convex
            mesh's packed row (:meth:`~collidability.obstacles.meshes.ConvexMesh.packed`); zeros
            after (``W`` >= 3 fits the longest row).
        positions: (K_p, 3) the shape frames' origins (the centres) [m].
        frames: (K_p, 3, 3) world from shape frame (a grid sample: (n, K_p, 3, 3)).
        velocities: (K_p, 3) the origins' velocities [m/s]; ``accelerations``: (K_p, 3) [m/s^2].
        bounding: (K_p,) each shape's bounding radius about its centre [m] (the broad phase's).
        indices: (K_p,) each primitive's place in the scene's obstacle list.
        angular_velocities: (K_p, 3) [rad/s], world axes: a turning shape's rate about its frame's
            origin (a turning ``UniformMotion``'s, or its waypoint segment's); zero for the others.
    """

    kinds: np.ndarray
    sizes: np.ndarray
    positions: np.ndarray
    frames: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    bounding: np.ndarray
    indices: np.ndarray
    angular_velocities: np.ndarray

    @classmethod
    def empty(cls) -> PrimitiveBlock:
        """No boxes, capsules or meshes."""
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)),
                   np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 3)))

    def moved(self, indices: np.ndarray) -> PrimitiveBlock:
        """The block with new places in the obstacle list."""
        return self._replace(indices=indices)


def primitive_code(shape: Shape) -> tuple[int, np.ndarray]:
    """A convex primitive's kind code and sizes row (:class:`PrimitiveBlock`; the shape's own,
    ``Shape.primitive_kind`` and ``Shape.packed_size``; a turning half-space's too)."""
    if shape.primitive_kind is None:
        shape.packed_size()  # raises, naming the primitives
    return int(shape.primitive_kind), np.asarray(shape.packed_size(), dtype=float)  # type: ignore[arg-type]


def primitive_shape(kind: int, size: np.ndarray) -> Shape:
    """The shape of a primitive block's ``kind`` and ``sizes`` row (:func:`primitive_code`'s inverse)."""
    return PRIMITIVE_CLASSES[int(kind)].from_packed(size)


def is_primitive(obstacle: Obstacle) -> bool:
    """Whether the obstacle packs into the primitive block: a convex primitive, or a half-space
    whose motion turns (the half-space block's normals do not)."""
    shape = obstacle.shape
    return shape.primitive_kind is not None and (shape.kind == "primitive" or obstacle.motion.turns)


def packed_sizes(rows: Sequence[np.ndarray]) -> np.ndarray:
    """The rows of :func:`primitive_code` as one (K_p, W) array, zeros after each row."""
    width = max([3] + [len(r) for r in rows])
    sizes = np.zeros((len(rows), width))
    for k, r in enumerate(rows):
        sizes[k, :len(r)] = r
    return sizes


def primitive_obstacles(block: PrimitiveBlock) -> list[Obstacle]:
    """The block's boxes, capsules and meshes as obstacles in uniform motion from their sampled
    poses at t = 0, at their sampled velocities and angular velocities (the look-ahead's
    prediction scene)."""
    obstacles = []
    for row, (kind, size, position, frame, velocity, spin) in enumerate(zip(
            block.kinds, block.sizes, block.positions, block.frames, block.velocities, block.angular_velocities)):
        shape = primitive_shape(int(kind), size)
        obstacles.append(Obstacle(shape, UniformMotion(position, velocity, angular_velocity_world=spin,
                                                       start_rotation_world=frame),
                                  f"primitive{row + 1}"))
    return obstacles


class ObstacleSample(NamedTuple):
    """Every obstacle of a scene at one time (or on a grid: an ``(n,)`` axis first on the motion
    arrays), world frame.

    Attributes:
        spheres: the :class:`SphereBlock`.
        half_spaces: the :class:`HalfSpaceBlock`.
        primitives: the :class:`PrimitiveBlock` (boxes, capsules).
        poses: (K, 7) ``[x, y, z, qx, qy, qz, qw]`` per obstacle, the scene's order (quaternion
            x, y, z, w; :mod:`collidability.obstacles.motion`).
        twists: (K, 6) ``[v, w]`` per obstacle [m/s, rad/s], world axes.
    """

    spheres: SphereBlock
    half_spaces: HalfSpaceBlock
    primitives: PrimitiveBlock
    poses: np.ndarray
    twists: np.ndarray

    def row(self, k: int) -> ObstacleSample:
        """Time ``k`` of a grid sample (:meth:`Scene.sample_grid`), as :meth:`Scene.sample` gives
        it (views, not copies)."""
        s, h, b = self.spheres, self.half_spaces, self.primitives
        return ObstacleSample(SphereBlock(s.positions[k], s.velocities[k], s.accelerations[k], s.radii, s.indices),
                              HalfSpaceBlock(h.normals, h.offsets[k], h.velocities[k], h.accelerations[k], h.indices),
                              PrimitiveBlock(b.kinds, b.sizes, b.positions[k], b.frames[k], b.velocities[k],
                                             b.accelerations[k], b.bounding, b.indices, b.angular_velocities[k]),
                              self.poses[k], self.twists[k])

    @classmethod
    def spheres_only(cls, positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray,
                     accelerations: np.ndarray | None = None) -> ObstacleSample:
        """The sample of K spheres at one time from their (K, 3) centres [m], velocities [m/s],
        (K,) radii [m] and (K, 3) accelerations [m/s^2] (``None``: zero), unchecked (check where
        the data enters; ``ReactiveController.set_obstacles`` does). The arrays are kept, not copied."""
        K = len(positions)
        accelerations = np.zeros((K, 3)) if accelerations is None else accelerations
        poses = np.empty((K, 7))
        poses[:, :3], poses[:, 3:] = positions, _IDENTITY_XYZW
        twists = np.zeros((K, 6))
        twists[:, :3] = velocities
        return cls(SphereBlock(positions, velocities, accelerations, radii, np.arange(K)), HalfSpaceBlock.empty(),
                   PrimitiveBlock.empty(), poses, twists)


def with_spheres(sample: ObstacleSample, spheres: ObstacleSample) -> ObstacleSample:
    """``sample``'s shapes other than spheres, with the spheres of ``spheres`` in place of its own
    (live spheres over a scene's floors, walls and boxes): the spheres first, then the
    half-spaces, then the primitives (new arrays)."""
    planes, boxes = sample.half_spaces, sample.primitives
    K_s, K_h = len(spheres.spheres.indices), len(planes.indices)
    others = np.concatenate([planes.indices, boxes.indices]).astype(np.int64)
    live = spheres.spheres
    block = SphereBlock(live.positions, live.velocities, live.accelerations, live.radii, np.arange(K_s))
    moved = HalfSpaceBlock(planes.normals, planes.offsets, planes.velocities, planes.accelerations,
                           K_s + np.arange(K_h))
    return ObstacleSample(block, moved, boxes.moved(K_s + K_h + np.arange(len(boxes.indices))),
                          np.concatenate([spheres.poses, sample.poses[others]]),
                          np.concatenate([spheres.twists, sample.twists[others]]))


class Scene:
    """K obstacles and their sampling; :meth:`sample` fills preallocated arrays.

    Args:
        obstacles: the :class:`Obstacle` s, in the order every (K, ...) array follows.
        point_clouds: the measured points behind sphere obstacles that cover a point cloud
            (:class:`CloudPoints`), for the playback; the measures and the filter read the spheres.

    Attributes:
        obstacles: the list; ``names``: their names; ``point_clouds``: as given.
        radii: (K_s,) the spheres' radii [m] (the sphere block's).
    """

    def __init__(self, obstacles: Sequence[Obstacle] = (), point_clouds: Sequence[CloudPoints] = ()) -> None:
        self.obstacles = list(obstacles)
        self.point_clouds = list(point_clouds)
        for cloud in self.point_clouds:
            if not isinstance(cloud, CloudPoints) or not all(0 <= i < len(self.obstacles) for i in cloud.indices):
                raise CollidabilityError(f"Scene: point_clouds entries must be CloudPoints whose indices name "
                                         f"obstacles 0..{len(self.obstacles) - 1}, got {cloud!r:.120}")
        for i, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, Obstacle):
                raise CollidabilityError(f"Scene: obstacles[{i}] must be an Obstacle (or SphereObstacle(radius, "
                                         f"motion, name)), got {type(obstacle).__name__}")
        self.names = [o.name for o in self.obstacles]
        known: tuple[type[Shape], ...] = (Sphere, HalfSpace, *PRIMITIVE_CLASSES.values())
        for o in self.obstacles:
            if not isinstance(o.shape, known):
                raise CollidabilityError(f"Scene: obstacle {o.name!r} has shape {type(o.shape).__name__}, which has "
                                         f"no packed block; known: {[k.__name__ for k in known]}")
        K = len(self.obstacles)
        self._sphere_indices = np.array([i for i, o in enumerate(self.obstacles) if isinstance(o.shape, Sphere)],
                                        dtype=np.int64)
        self._half_space_indices = np.array([i for i, o in enumerate(self.obstacles)
                                             if isinstance(o.shape, HalfSpace) and not is_primitive(o)], dtype=np.int64)
        self.radii = np.array([self.obstacles[i].shape.radius for i in self._sphere_indices], dtype=float)  # type: ignore[attr-defined]
        normals = np.array([self.obstacles[i].motion.rotation(0.0) @ np.array(self.obstacles[i].shape.normal)  # type: ignore[attr-defined]
                            for i in self._half_space_indices], dtype=float).reshape(-1, 3)
        self._primitive_indices = np.array([i for i, o in enumerate(self.obstacles)
                                            if is_primitive(o)], dtype=np.int64)
        codes = [primitive_code(self.obstacles[i].shape) for i in self._primitive_indices]
        K_s, K_h, K_p = len(self._sphere_indices), len(self._half_space_indices), len(self._primitive_indices)
        self._primitive_constants = (
            np.array([c for c, _ in codes], dtype=np.int64), packed_sizes([size for _, size in codes]),
            np.array([self.obstacles[i].motion.rotation(0.0) for i in self._primitive_indices]).reshape(-1, 3, 3),
            np.array([self.obstacles[i].shape.bounding_radius for i in self._primitive_indices], dtype=float))
        kinds, sizes, frames, bounding = self._primitive_constants
        self._sample = ObstacleSample(
            SphereBlock(np.zeros((K_s, 3)), np.zeros((K_s, 3)), np.zeros((K_s, 3)), self.radii, self._sphere_indices),
            HalfSpaceBlock(normals, np.zeros(K_h), np.zeros((K_h, 3)), np.zeros((K_h, 3)), self._half_space_indices),
            PrimitiveBlock(kinds, sizes, np.zeros((K_p, 3)), frames.copy(), np.zeros((K_p, 3)), np.zeros((K_p, 3)),
                           bounding, self._primitive_indices, np.zeros((K_p, 3))),
            np.tile(np.concatenate([np.zeros(3), _IDENTITY_XYZW]), (K, 1)), np.zeros((K, 6)))
        motions = [o.motion for o in self.obstacles]
        self._uniform: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._turns = any(m.turns for m in motions)
        if motions and all(type(m) is UniformMotion for m in motions):
            velocities = np.array([m.velocity_world for m in motions])  # type: ignore[attr-defined]
            self._uniform = (np.array([m.start_world for m in motions]), velocities,  # type: ignore[attr-defined]
                             np.array([m.t0 for m in motions], dtype=float))  # type: ignore[attr-defined]
        if not self._turns:  # fixed orientations: set once
            for i, motion in enumerate(motions):
                self._sample.poses[i, 3:] = quaternion_xyzw(motion.rotation(0.0))
        self._linear = self._linear_motion(motions)

    def _linear_motion(self, motions: list) -> tuple | None:
        """When every obstacle is at rest or in uniform motion without turning: the ``(velocities
        (K, 3), t0 (K,), starts (K, 3))`` :meth:`sample` advances (world frame)."""
        if not motions or not all(type(m) in (UniformMotion, StaticMotion) for m in motions) or self._turns:
            return None
        uniform = [type(m) is UniformMotion for m in motions]
        start = np.array([m.start_world if u else m.position_world for m, u in zip(motions, uniform)])
        velocity = np.array([m.velocity_world if u else np.zeros(3) for m, u in zip(motions, uniform)])
        t0 = np.array([m.t0 if u else 0.0 for m, u in zip(motions, uniform)], dtype=float)
        return velocity, t0, start

    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def turns(self) -> bool:
        """Whether any obstacle's orientation changes with time (its samples then carry frames per t)."""
        return self._turns

    @property
    def block_counts(self) -> tuple[int, int, int]:
        """``(K_s, K_h, K_p)``: how many spheres, half-spaces and primitives (boxes, capsules)."""
        return len(self._sphere_indices), len(self._half_space_indices), len(self._primitive_indices)

    @property
    def sphere_indices(self) -> np.ndarray:
        """(K_s,) the spheres' places in the obstacle list (``radii`` follows them)."""
        return self._sphere_indices

    @property
    def kinds(self) -> set[str]:
        """The shape kinds present."""
        return {o.shape.kind for o in self.obstacles}

    @property
    def uniform_motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(starts (K, 3) [m], velocities (K, 3) [m/s], t0 (K,) [s])`` when every obstacle moves
        uniformly (then none accelerates), world frame; ``None`` otherwise."""
        return self._uniform

    def sample(self, t: float) -> ObstacleSample:
        """Every obstacle at time ``t`` [s]: the shape blocks, poses and twists.

        The arrays are this scene's buffers (the control loop allocates nothing per step): the
        next call overwrites them, so copy what you keep, and do not write into them. Obstacles
        all at rest or in uniform motion, none turning, take one compiled call
        (:func:`~collidability.obstacles._motion_kernel.advance_linear`).
        """
        sample = self._sample
        spheres, half_spaces, primitives, poses, twists = sample
        if self._linear is not None:  # at rest or uniform, none turning: in place, the velocities set once
            velocities, t0, starts = self._linear
            advance_linear(float(t), velocities, t0, starts, poses, twists, self._sphere_indices, spheres.positions,
                           spheres.velocities, self._primitive_indices, primitives.positions, primitives.velocities)
            if len(half_spaces.offsets):
                planes = self._half_space_indices
                np.einsum("ki,ki->k", half_spaces.normals, poses[planes, :3], out=half_spaces.offsets)
                half_spaces.velocities[:] = twists[planes, :3]
            return sample
        if self._uniform is not None:  # every obstacle in uniform motion: vector operations
            start, velocity, t0 = self._uniform
            positions = poses[:, :3]
            np.multiply(velocity, (t - t0)[:, None], out=positions)
            positions += start
            twists[:, :3] = velocity
        else:
            for i, obstacle in enumerate(self.obstacles):
                poses[i, :3] = obstacle.motion.position(t)
                twists[i, :3] = obstacle.motion.velocity(t)
        if self._turns:
            for i, obstacle in enumerate(self.obstacles):
                poses[i, 3:] = quaternion_xyzw(obstacle.motion.rotation(t))
                twists[i, 3:] = obstacle.motion.angular_velocity(t)
        index = self._sphere_indices
        np.take(poses[:, :3], index, axis=0, out=spheres.positions)  # no temporary per step
        np.take(twists[:, :3], index, axis=0, out=spheres.velocities)
        planes = self._half_space_indices
        if len(planes):
            np.einsum("ki,ki->k", half_spaces.normals, poses[planes, :3], out=half_spaces.offsets)
            half_spaces.velocities[:] = twists[planes, :3]
        boxes = self._primitive_indices
        if len(boxes):
            np.take(poses[:, :3], boxes, axis=0, out=primitives.positions)
            np.take(twists[:, :3], boxes, axis=0, out=primitives.velocities)
            if self._turns:
                np.take(twists[:, 3:], boxes, axis=0, out=primitives.angular_velocities)
                for row, i in enumerate(boxes):
                    primitives.frames[row] = self.obstacles[i].motion.rotation(t)
        if self._uniform is None:
            for block in (spheres, half_spaces, primitives):
                for row, i in enumerate(block.indices):
                    block.accelerations[row] = self.obstacles[i].motion.acceleration(t)
        return sample

    def sample_grid(self, times: npt.ArrayLike) -> ObstacleSample:
        """Every obstacle at each of ``times`` (n,), as :meth:`sample` gives them one at a time:
        motion arrays with a leading (n,) axis (new arrays; for the compiled loop and the playback)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        n, K = len(times), len(self.obstacles)
        poses, twists = np.zeros((n, K, 7)), np.zeros((n, K, 6))
        accelerations = np.zeros((n, K, 3))
        if self._uniform is not None:
            start, velocity, t0 = self._uniform
            poses[:, :, :3] = velocity[None, :, :] * (times[:, None] - t0[None, :])[:, :, None] + start[None]
            twists[:, :, :3] = velocity[None]
        else:
            for k, t in enumerate(times):
                for i, obstacle in enumerate(self.obstacles):
                    poses[k, i, :3] = obstacle.motion.position(float(t))
                    twists[k, i, :3] = obstacle.motion.velocity(float(t))
                    accelerations[k, i] = obstacle.motion.acceleration(float(t))
        frames = None
        if self._turns:
            frames = np.empty((n, len(self._primitive_indices), 3, 3))
            for k, t in enumerate(times):
                for i, obstacle in enumerate(self.obstacles):
                    poses[k, i, 3:] = quaternion_xyzw(obstacle.motion.rotation(float(t)))
                    twists[k, i, 3:] = obstacle.motion.angular_velocity(float(t))
                for row, i in enumerate(self._primitive_indices):
                    frames[k, row] = self.obstacles[i].motion.rotation(float(t))
        else:
            poses[:, :, 3:] = self._sample.poses[None, :, 3:]
        return self._packed(poses, twists, accelerations, frames)

    def at_poses(self, poses: np.ndarray) -> ObstacleSample:
        """The obstacles at the given poses (..., K, 7) and at rest (a logged row's sample: the
        metrics and the playback read the log's poses; new arrays)."""
        poses = np.asarray(poses, dtype=float)
        frames = quaternion_matrices(poses[..., self._primitive_indices, 3:]) if self._turns else None
        return self._packed(poses, np.zeros((*poses.shape[:-1], 6)), np.zeros((*poses.shape[:-1], 3)), frames)

    def _packed(self, poses: np.ndarray, twists: np.ndarray, accelerations: np.ndarray,
                frames: np.ndarray | None = None) -> ObstacleSample:
        """The shape blocks of poses (..., K, 7), twists (..., K, 6) and accelerations (..., K, 3);
        ``frames`` (..., K_p, 3, 3): the primitives' (``None``: the scene's fixed ones)."""
        index, planes, boxes = self._sphere_indices, self._half_space_indices, self._primitive_indices
        spheres = SphereBlock(np.ascontiguousarray(poses[..., index, :3]), np.ascontiguousarray(twists[..., index, :3]),
                              np.ascontiguousarray(accelerations[..., index, :]), self.radii, index)
        normals = self._sample.half_spaces.normals
        half_spaces = HalfSpaceBlock(normals, np.einsum("ki,...ki->...k", normals, poses[..., planes, :3]),
                                     np.ascontiguousarray(twists[..., planes, :3]),
                                     np.ascontiguousarray(accelerations[..., planes, :]), planes)
        kinds, sizes, fixed, bounding = self._primitive_constants
        if frames is None:  # a grid: one frame per time, as its other arrays
            frames = np.ascontiguousarray(np.broadcast_to(fixed, (*poses.shape[:-2], *fixed.shape)))
        primitives = PrimitiveBlock(kinds, sizes, np.ascontiguousarray(poses[..., boxes, :3]), frames,
                                    np.ascontiguousarray(twists[..., boxes, :3]),
                                    np.ascontiguousarray(accelerations[..., boxes, :]), bounding, boxes,
                                    np.ascontiguousarray(twists[..., boxes, 3:]))
        return ObstacleSample(spheres, half_spaces, primitives, poses, twists)


def as_scene(obstacles: Scene | npt.ArrayLike) -> Scene:
    """``obstacles`` if it is a :class:`Scene`; else the (K,) radii of sphere obstacles (static at
    the origin: the log's poses place them), the form the metrics and playback took before scenes."""
    if isinstance(obstacles, Scene):
        return obstacles
    return Scene([SphereObstacle(float(r), StaticMotion(np.zeros(3)), f"obstacle{k + 1}")
                  for k, r in enumerate(np.asarray(obstacles, dtype=float).reshape(-1))])


#: The earlier name of :class:`Scene` (a set of sphere obstacles), kept for existing scripts.
ObstacleSet = Scene
