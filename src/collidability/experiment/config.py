"""The experiment YAML schema, validated into typed objects.

Unknown keys, wrong types and bad values raise one :class:`ConfigError` that lists every
problem by key path (``obstacles[1].motion.velocity: ...``). Relative paths resolve
against the config file's folder.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationError, field_validator, model_validator

from ..control.lookahead_settings import LookaheadSettings
from ..control.safety_settings import SafetySettings
from ..errors import ConfigError
from ..obstacles import Box, Capsule, ConvexMesh, Cylinder, HalfSpace, Shape, SolidEllipsoid, Sphere
from ..obstacles.meshes import cone_pyramid, cylinder_prism, ellipsoid_polytope
from ..robot_registry import bundled_data_dir
from .curobo_world import curobo_obstacles
from .moveit_scene import moveit_obstacles

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
_SAFETY = SafetySettings()  # the safety block's defaults
_LOOKAHEAD = LookaheadSettings()  # and its look-ahead's


class _Strict(BaseModel):
    # allow_inf_nan=False: a NaN or inf anywhere (an obstacle's velocity, a gain) is refused by key path
    model_config = ConfigDict(extra="forbid", frozen=False, allow_inf_nan=False, use_attribute_docstrings=True)


class RobotConfig(_Strict):
    """``name`` (registry) or ``urdf`` (path); frames, locked joints, initial state, gravity, limits.

    ``locked_joints`` lists joints to lock, or is ``off_chain``: every joint that does not move the
    end-effector. ``locked_q`` gives locked joints' values [rad or m] (0 when not given).
    ``initial_q`` takes nq configuration values, or nv joint angles (continuous joints as
    angles); neutral when omitted, and within the URDF's position limits. ``torque_limits``
    default to the URDF effort limits.
    """

    name: str | None = None
    """An arm known by name: example-robot-data's or `robots/` (`collidability robots` lists them). Give this or `urdf`."""
    urdf: str | None = None
    """A URDF file, relative to the config file. Give this or `name`."""
    end_effector: str | None = None
    """The frame whose position (or pose) the task controls; default: the registry's, or the URDF's last frame."""
    locked_joints: list[str] | Literal["off_chain"] | None = None
    """Joints held fixed (a gripper's fingers), or `off_chain`: every joint that does not move the end-effector; default: the registry's."""
    locked_q: dict[str, float] | None = None
    """Values of the locked joints [rad or m]; a joint not named is locked at 0."""
    initial_q: list[float] | None = None
    """The start configuration: nq values, or nv angles (continuous joints as angles), within the URDF limits; default: neutral, moved into the limits or off a singular pose (and said)."""
    initial_dq: list[float] | None = None
    """The start joint velocities [rad/s or m/s]; default zero."""
    gravity: Vec3 = [0.0, 0.0, -9.81]
    """Gravity in the world frame [m/s^2]."""
    torque_limits: float | list[float] | None = None
    """One bound for every joint or one per joint [N m or N]; default: the URDF effort limits."""

    @model_validator(mode="after")
    def _one_source(self) -> RobotConfig:
        if (self.name is None) == (self.urdf is None):
            raise ValueError("give exactly one of 'name' (a registry robot) or 'urdf' (a file path)")
        return self


class EllipsoidOverride(_Strict):
    center: Vec3 = [0.0, 0.0, 0.0]
    """The ellipsoid's centre in the link frame [m]."""
    radii: Vec3
    """Its semi-axes [m], all positive."""
    rpy: Vec3 = [0.0, 0.0, 0.0]
    """Its axes' orientation in the link frame, roll-pitch-yaw [rad]."""

    @field_validator("radii")
    @classmethod
    def _positive(cls, v: list[float]) -> list[float]:
        if any(r <= 0 for r in v):
            raise ValueError("radii must be positive")
        return v


class EllipsoidsConfig(_Strict):
    """``method`` (mvee or spheroid) or a ``file``, then per-link ``overrides``; ``links`` to use."""

    method: Literal["mvee", "spheroid"] = "mvee"
    """How each link's bounding ellipsoid is fitted to its collision geometry: `mvee` (the minimum-volume enclosing ellipsoid) or `spheroid` (the paper's Eq. 6)."""
    file: str | None = None
    """A YAML of ellipsoids from `collidability fit-ellipsoids`; links it does not name are fitted."""
    overrides: dict[str, EllipsoidOverride] = {}
    """Per link (or frame) ellipsoids that replace the fitted ones; naming a massless frame makes it a link."""
    links: list[str] | None = None
    """The links that take part in avoidance; default: every moving link."""


class BangBangConfig(_Strict):
    type: Literal["bang_bang"]
    """`bang_bang`: constant acceleration, then its opposite (the paper's Section 4 path)."""
    start: Vec3 | None = None
    """The start position, world frame [m]; default: the end-effector's at the start pose."""
    duration: float = Field(gt=0)
    """The path's duration [s]."""
    displacement: Vec3 | None = None
    """The straight-line displacement [m], world frame. Give this or `acceleration`."""
    acceleration: Vec3 | None = None
    """The first half's acceleration [m/s^2], world frame. Give this or `displacement`."""

    @model_validator(mode="after")
    def _one_of(self) -> BangBangConfig:
        if (self.displacement is None) == (self.acceleration is None):
            raise ValueError("give exactly one of 'displacement' or 'acceleration'")
        return self


class MinimumJerkConfig(_Strict):
    type: Literal["minimum_jerk"]
    """`minimum_jerk`: a straight line with a minimum-jerk time law."""
    start: Vec3 | None = None
    """The start position, world frame [m]; default: the end-effector's at the start pose."""
    duration: float = Field(gt=0)
    """The path's duration [s]."""
    displacement: Vec3
    """The displacement [m], world frame."""


class WaypointsConfig(_Strict):
    type: Literal["waypoints"]
    """`waypoints`: a piecewise path through positions at given times."""
    times: list[float] = Field(min_length=2)
    """Increasing times [s], at least two."""
    positions: list[Vec3] = Field(min_length=2)
    """One position per time [m], world frame."""
    relative: bool = Field(True)
    """Positions are offsets from the end-effector's start position."""


TrajectoryConfig = Annotated[BangBangConfig | MinimumJerkConfig | WaypointsConfig, Field(discriminator="type")]


class TaskConfig(_Strict):
    kind: Literal["position", "pose", "position_xy"] = "position"
    """The primary task: `position` (m = 3), `pose` (m = 6) or `position_xy` (m = 2)."""
    trajectory: TrajectoryConfig
    """The desired end-effector path (`bang_bang`, `minimum_jerk` or `waypoints`)."""
    end_rotation_rpy: Vec3 | None = None
    """Pose task: the final orientation offset, world roll-pitch-yaw [rad]."""

    @model_validator(mode="after")
    def _planar_has_no_z(self) -> TaskConfig:
        if self.kind != "position_xy":
            return self
        tc = self.trajectory
        vectors: list[list[float]] = [v for v in (getattr(tc, name, None) for name in ("start", "displacement",
                                                                                       "acceleration")) if v]
        vectors += list(getattr(tc, "positions", None) or [])
        if any(v[2] != 0.0 for v in vectors):
            raise ValueError("a position_xy task controls x and y only, but the trajectory has a z component; "
                             "set it to 0, or use kind: position")
        return self


class StaticMotionConfig(_Strict):
    type: Literal["static"]
    """`static`: the obstacle stays put."""
    position: Vec3
    """Its centre, world frame [m]."""


class _Oriented(_Strict):
    rpy: Vec3 | None = None
    """Its orientation as roll, pitch, yaw about the world's fixed x, y, z axes [rad] (Pinocchio's `rpyToMatrix`)."""
    quaternion: Annotated[list[float], Field(min_length=4, max_length=4)] | None = None
    """Or as a unit quaternion in x, y, z, w order (ROS's and Pinocchio's); normalised. Give rpy or quaternion, not both."""

    @model_validator(mode="after")
    def _one_orientation(self):
        if self.rpy is not None and self.quaternion is not None:
            raise ValueError("give the orientation as rpy or as quaternion, not both")
        if self.quaternion is not None and sum(x * x for x in self.quaternion) < 1e-18:
            raise ValueError(f"the quaternion must be nonzero, got {self.quaternion}")
        return self


class UniformMotionConfig(_Oriented):
    type: Literal["uniform"]
    """`uniform`: constant velocity and angular velocity; `rpy` or `quaternion` orient the shape at t = 0."""
    start: Vec3
    """The centre at t = 0, world frame [m]."""
    velocity: Vec3
    """The velocity, world frame [m/s]."""
    angular_velocity: Vec3 = [0.0, 0.0, 0.0]
    """The angular velocity about the frame's origin, world axes [rad/s] (a half-space turns about it too: its plane through the origin)."""


class WaypointMotionConfig(_Strict):
    type: Literal["waypoints"]
    """`waypoints`: piecewise through poses at given times."""
    times: list[float] = Field(min_length=2)
    """Increasing times [s], at least two."""
    positions: list[Vec3] = Field(min_length=2)
    """One centre per time, world frame [m]."""
    rpy: list[Vec3] | None = None
    """One orientation per time as roll, pitch, yaw [rad]: the shape turns between them at a constant rate per segment (the shorter way)."""
    quaternions: list[Annotated[list[float], Field(min_length=4, max_length=4)]] | None = None
    """Or one unit quaternion per time, x, y, z, w; give rpy or quaternions, not both."""

    @model_validator(mode="after")
    def _one_orientation(self) -> WaypointMotionConfig:
        if self.rpy is not None and self.quaternions is not None:
            raise ValueError("give the orientations as rpy or as quaternions, not both")
        for key in ("rpy", "quaternions"):
            values = getattr(self, key)
            if values is not None and len(values) != len(self.times):
                raise ValueError(f"{key}: one per time, {len(self.times)} in all, got {len(values)}")
        if self.quaternions is not None and any(sum(x * x for x in q) < 1e-18 for q in self.quaternions):
            raise ValueError("every quaternion must be nonzero")
        return self


MotionConfig = Annotated[StaticMotionConfig | UniformMotionConfig | WaypointMotionConfig,
                         Field(discriminator="type")]


def _check_gain_sign(key: str, value: float | list[float], positive: bool) -> float | list[float]:
    values = value if isinstance(value, list) else [value]
    if any((v <= 0) if positive else (v < 0) for v in values):
        raise ValueError(f"{key} must be {'> 0' if positive else '>= 0'} (a gain of the other sign drives the "
                         f"error away instead of to zero), got {value}")
    return value


class SphereShapeConfig(_Strict):
    type: Literal["sphere"]
    """`sphere`: the paper's obstacle, centred on the obstacle frame's origin."""
    radius: float = Field(gt=0)
    """Its radius [m]."""

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        """The shape (``resolve``: a file name to its path, against the config's folder)."""
        return Sphere(self.radius)


class HalfSpaceShapeConfig(_Strict):
    type: Literal["half_space"]
    """`half_space`: a floor, a wall or a table top: the solid side of a plane through the frame's origin."""
    normal: Vec3 = [0.0, 0.0, 1.0]
    """The outward normal (into free space) in the obstacle frame; +z: a floor. Normalised."""

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, value: list[float]) -> list[float]:
        if sum(x * x for x in value) < 1e-18:
            raise ValueError(f"the normal must be a nonzero vector, got {value}")
        return value

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        return HalfSpace((self.normal[0], self.normal[1], self.normal[2]))


class BoxShapeConfig(_Strict):
    type: Literal["box"]
    """`box`: a shelf board, a crate, a table, centred on the obstacle frame's origin."""
    size: Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=3, max_length=3)]
    """Its full edge lengths along the frame's x, y, z [m] (MoveIt's and coal's; MuJoCo's half sizes are half these)."""

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        return Box((self.size[0], self.size[1], self.size[2]))


class CapsuleShapeConfig(_Strict):
    type: Literal["capsule"]
    """`capsule`: the points within `radius` of a segment on the obstacle frame's z axis, centred on its origin."""
    radius: float = Field(gt=0)
    """Its radius [m]."""
    length: float = Field(ge=0)
    """The segment's length, between the end caps' centres [m]."""

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        return Capsule(self.radius, self.length)


class _RoundShapeConfig(_Strict):
    radius: float = Field(gt=0)
    """Its radius [m] (a cone's, at its base)."""
    length: float = Field(gt=0)
    """Its length along the obstacle frame's z, centred on the origin [m]."""


class CylinderShapeConfig(_RoundShapeConfig):
    type: Literal["cylinder"]
    """`cylinder`: on the obstacle frame's z axis, centred on its origin; exact (its side, caps and rims)."""
    sides: int | None = Field(None, ge=3)
    """Unset: the exact cylinder. A number: the prism of that many sides that holds it instead, which reaches at most `radius (1 / cos(pi / sides) - 1)` beyond it (0.48 % of the radius for 32)."""

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        if self.sides is None:
            return Cylinder(self.radius, self.length)
        return cylinder_prism(self.radius, self.length, self.sides)


class ConeShapeConfig(_RoundShapeConfig):
    type: Literal["cone"]
    """`cone`: its base at `z = -length / 2`, its apex at `+length / 2` (MoveIt's); held by a pyramid of `sides` sides."""
    sides: int = Field(32, ge=3)
    """The sides of the polygon around its base: the pyramid reaches at most `radius (1 / cos(pi / sides) - 1)` beyond the cone (0.48 % of the radius for 32)."""

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        return cone_pyramid(self.radius, self.length, self.sides)


class EllipsoidShapeConfig(_Strict):
    type: Literal["ellipsoid"]
    """`ellipsoid`: semi-axes `radii` along the obstacle frame's axes, centred on its origin; exact (the support-gap Newton solve, certified; docs/shapes.md)."""
    radii: Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=3, max_length=3)]
    """Its semi-axes [m]."""
    subdivisions: int | None = Field(None, ge=1, le=3)
    """Unset: the exact ellipsoid. 1, 2 or 3: the polytope on a geodesic sphere (42, 162 or 642 corners) that holds it instead, reaching at most 7.0 %, 1.8 % or 0.45 % of the largest semi-axis beyond it."""

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        if self.subdivisions is None:
            return SolidEllipsoid((self.radii[0], self.radii[1], self.radii[2]))
        return ellipsoid_polytope(self.radii, self.subdivisions)


class _MeshSource(_Strict):
    file: str | None = None
    """A mesh file (STL, OBJ, PLY, OFF, glTF, COLLADA) in the obstacle frame, relative to the config file."""
    scale: Annotated[float, Field(gt=0)] | Vec3 = 1.0
    """The file's or the vertices' scale: one factor, or one per axis (a file in mm: 0.001)."""


class ConvexMeshShapeConfig(_MeshSource):
    type: Literal["convex_mesh"]
    """`convex_mesh`: the convex hull of a mesh file's vertices, or of listed `vertices`, in the obstacle frame."""
    vertices: list[Vec3] | None = None
    """The points whose hull is the shape [m] (instead of `file`)."""

    @model_validator(mode="after")
    def _one_source(self) -> ConvexMeshShapeConfig:
        if (self.file is None) == (self.vertices is None):
            raise ValueError("give a mesh `file` or its `vertices`, exactly one of them")
        return self

    def build(self, resolve: Callable[[str], Path]) -> Shape:
        if self.file is not None:
            return ConvexMesh.from_file(resolve(self.file), self.scale)  # type: ignore[arg-type]
        return ConvexMesh(np.asarray(self.vertices, dtype=float) * np.asarray(self.scale, dtype=float))


class MeshShapeConfig(_MeshSource):
    type: Literal["mesh"]
    """`mesh`: a closed mesh of any shape, split once into convex pieces (CoACD) that are cached on disk; each piece is an obstacle `<name>_<k>` with the mesh's motion."""
    vertices: list[Vec3] | None = None
    """The mesh's vertices [m] (with `faces`, instead of `file`)."""
    faces: list[Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)]] | None = None
    """Its triangles, as vertex indices (with `vertices`)."""
    threshold: float = Field(0.05, gt=0, le=1)
    """CoACD's concavity bound, relative to the mesh's bounding-box diagonal: smaller gives more, tighter pieces."""
    max_pieces: int | None = Field(None, ge=1)
    """At most this many pieces (none: no limit)."""

    @model_validator(mode="after")
    def _one_source(self) -> MeshShapeConfig:
        if (self.file is None) == (self.vertices is None) or (self.vertices is None) != (self.faces is None):
            raise ValueError("give a mesh `file`, or its `vertices` and `faces`, exactly one of them")
        return self


class PointCloudShapeConfig(_Strict):
    type: Literal["point_cloud"]
    """`point_cloud`: the points of a file, in the obstacle frame, covered by one sphere per occupied voxel."""
    file: str
    """A `.npy`, `.ply` or `.pcd` file of (N, 3) points [m], relative to the config file."""
    voxel: float = Field(0.03, gt=0)
    """The voxel edge [m]: each sphere holds its voxel's points (its radius is at most the voxel's diagonal)."""


ShapeConfig = Annotated[SphereShapeConfig | HalfSpaceShapeConfig | BoxShapeConfig | CapsuleShapeConfig
                        | CylinderShapeConfig | ConeShapeConfig | EllipsoidShapeConfig | ConvexMeshShapeConfig
                        | MeshShapeConfig
                        | PointCloudShapeConfig, Field(discriminator="type")]


class PoseConfig(_Oriented):
    position: Vec3
    """The obstacle frame's origin, world frame [m]."""


class ObstacleConfig(_Strict):
    """An obstacle: a sphere in the short form (``radius`` and ``motion``), or any ``shape`` with a
    ``pose`` (static) or a ``motion`` (its frame's origin moves; a uniform motion may give the
    orientation it keeps, else it is the identity)."""

    name: str | None = None
    """A unique name; default `obstacle<i>`."""
    radius: float | None = Field(None, gt=0)
    """The short form of a sphere: its radius [m] (instead of `shape`)."""
    shape: ShapeConfig | None = None
    """The shape: `{type: sphere, radius}`, `{type: half_space, normal}`, `{type: box, size}`,
    `{type: capsule, radius, length}`, `{type: cylinder, radius, length}`, `{type: cone, radius,
    length}`, `{type: ellipsoid, radii}`, `{type: convex_mesh, file or vertices}`, `{type: mesh, file or vertices and faces}`
    or `{type: point_cloud, file, voxel}` (instead of `radius`)."""
    pose: PoseConfig | None = None
    """A static obstacle's pose: `position` and `rpy` or `quaternion` (instead of `motion`)."""
    motion: MotionConfig | None = None
    """How the frame's origin moves: `static`, `uniform` or `waypoints` (instead of `pose`)."""

    @model_validator(mode="after")
    def _one_shape_one_placement(self) -> ObstacleConfig:
        if (self.radius is None) == (self.shape is None):
            raise ValueError("give the sphere's radius (the short form) or a shape, exactly one of them"
                             if self.radius is None else "give radius or shape, not both")
        if (self.pose is None) == (self.motion is None):
            raise ValueError("give a motion (static, uniform or waypoints) or a pose (a static obstacle), exactly one"
                             if self.pose is None else "give motion or pose, not both")
        return self


class DampingConfig(_Strict):
    threshold: float = Field(1e-3, ge=0)
    """Below this manipulability H the pseudo-inverse is damped."""
    max_damping: float = Field(0.05, ge=0)
    """The damping at H = 0."""


class LookaheadConfig(_Strict):
    """The look-ahead supervisor around the safety filter (ours, not the paper's): the fields of
    :class:`collidability.control.lookahead.LookaheadSettings`, whose defaults these are."""

    enabled: bool = _LOOKAHEAD.enabled
    horizon: PositiveFloat = _LOOKAHEAD.horizon
    check_period: PositiveFloat = _LOOKAHEAD.check_period
    resume_check_period: PositiveFloat = _LOOKAHEAD.resume_check_period
    switch_clearance: float = _LOOKAHEAD.switch_clearance
    resume_clearance: float = _LOOKAHEAD.resume_clearance
    hold_damping: PositiveFloat = _LOOKAHEAD.hold_damping
    prediction_dt: PositiveFloat | None = _LOOKAHEAD.prediction_dt
    spread_steps: Annotated[int, Field(ge=1)] | Literal["auto"] | None = _LOOKAHEAD.spread_steps
    concurrent: bool = _LOOKAHEAD.concurrent

    @model_validator(mode="after")
    def _ordered(self) -> LookaheadConfig:
        if self.resume_clearance < self.switch_clearance:
            raise ValueError(f"resume_clearance ({self.resume_clearance} m) must be >= switch_clearance "
                             f"({self.switch_clearance} m)")
        if self.prediction_dt is not None and self.prediction_dt > self.horizon:
            raise ValueError(f"prediction_dt ({self.prediction_dt} s) must be <= horizon ({self.horizon} s): "
                             "the prediction would take no step")
        if self.concurrent and self.spread_steps is not None:
            raise ValueError(f"concurrent runs each prediction whole in a worker process; leave spread_steps "
                             f"null (got {self.spread_steps!r})")
        return self


class WorkspaceConfig(_Strict):
    """A workcell's box that a point of the arm stays inside (ours, not the paper's): the filter's
    :class:`collidability.control.barriers.PointBounds` rows, kind `workspace`."""

    frame: str | None = None
    """The frame the point is fixed to (a link or the end-effector's frame); null: the robot's end-effector."""
    point: Vec3 = [0.0, 0.0, 0.0]
    """The point in that frame [m]."""
    lower: Annotated[list[float | None], Field(min_length=3, max_length=3)] = [None, None, None]
    """The box's lower corner in the world frame [m]; null leaves an axis open."""
    upper: Annotated[list[float | None], Field(min_length=3, max_length=3)] = [None, None, None]
    """The box's upper corner in the world frame [m]; null leaves an axis open."""
    margin: float = Field(0.0, ge=0)
    """Kept inside the box by this much [m]."""
    level: Literal["limit", "clearance"] = "limit"
    """Where its rows rank: `limit` (with the joint limits) or `clearance` (with the link-obstacle rows)."""

    @model_validator(mode="after")
    def _bounded(self) -> WorkspaceConfig:
        if all(v is None for v in (*self.lower, *self.upper)):
            raise ValueError("give at least one bound in lower or upper (null leaves an axis open)")
        for axis, (lo, hi) in enumerate(zip(self.lower, self.upper)):
            if lo is not None and hi is not None and not lo < hi:
                raise ValueError(f"lower[{axis}] = {lo} m must be below upper[{axis}] = {hi} m")
        return self


class SafetyConfig(_Strict):
    """The safety filter around the paper's law (ours, not the paper's): ``enabled``, the fields of
    :class:`collidability.control.safety.SafetySettings`, whose defaults these are, and its
    ``lookahead`` supervisor (:class:`LookaheadConfig`)."""

    enabled: bool = False
    priority: Literal["task", "safety"] = _SAFETY.priority
    clearance_margin: float = Field(_SAFETY.clearance_margin, ge=0)
    self_collision: bool = _SAFETY.self_collision
    self_clearance_margin: float = Field(_SAFETY.self_clearance_margin, ge=0)
    joint_limits: bool = _SAFETY.joint_limits
    joint_limit_margin: float = Field(_SAFETY.joint_limit_margin, ge=0)
    speed_limit_scale: float = Field(_SAFETY.speed_limit_scale, gt=0, le=1)
    activation_distance: PositiveFloat = _SAFETY.activation_distance
    horizon: PositiveFloat = _SAFETY.horizon
    self_activation_distance: PositiveFloat = _SAFETY.self_activation_distance
    barrier_gain: PositiveFloat = _SAFETY.barrier_gain
    joint_limit_gain: PositiveFloat = _SAFETY.joint_limit_gain
    slack_weight: PositiveFloat = _SAFETY.slack_weight
    max_pair_rows: int = Field(_SAFETY.max_pair_rows, ge=1)
    solver: Literal["active_set", "quadprog", "proxsuite"] = _SAFETY.solver
    lookahead: LookaheadConfig = LookaheadConfig()
    workspace: WorkspaceConfig | None = None


class ControllerConfig(_Strict):
    """The subtask ``g = alpha_avoid grad(measure) + alpha_manipulability grad H`` and the gains."""

    measure: Literal["collidability", "min_distance", "none"] = "collidability"
    """The avoidance measure of the subtask: `collidability` (the paper's), `min_distance` (the baseline: the inverse minimum distance) or `none`."""
    alpha_avoid: float = -0.292
    """The gain on grad(measure), the paper's alpha_1; <= 0, so the subtask descends the measure."""
    alpha_manipulability: float = 0.1
    """The gain on grad H, the paper's alpha_2; >= 0."""
    kp: float | list[float] = 100.0
    """The task's position gain K_P (Eq. 41), one number or one per task row [1/s^2]; > 0."""
    kv: float | list[float] = 20.0
    """The task's velocity gain K_V, one number or one per task row [1/s]; >= 0."""
    kn: float | list[float] = 10.0
    """The null-space gain K_N (Eq. 41), one number or one per joint [1/s]; >= 0."""
    phi_max: float = Field(1.5707963267948966, gt=0, le=3.141592653589793)
    """The spline interval of Eq. 30 [rad]."""
    distance_floor: float = Field(0.01, gt=0)
    """Below this distance 1/d continues as its tangent [m]."""
    still_speed: float = Field(0.01, gt=0)
    """Below this relative speed c_ij fades smoothly to 0 [m/s]."""
    rim_smoothing: float = Field(1.0, ge=0, le=1)
    """The rim blend's width in [0, 1] (ours): 1 blends across the whole cone (the default), 0 is Eq. 18 as printed."""
    influence_distance: PositiveFloat | None = None
    """Ours: collidability leaves out pairs farther than this [m]; null sums every pair (the paper)."""
    shape_reading: Literal["nearest_point", "spheres"] = "nearest_point"
    """How collidability reads half-spaces, boxes and capsules (the paper has spheres): `nearest_point` stands each as the sphere at its point nearest each link's centre; `spheres` leaves them to the safety filter (docs/reading.md)."""
    min_distance_geometry: Literal["ellipsoid", "collision"] = "ellipsoid"
    """The baseline's distances: between `ellipsoid`s and spheres, or the real `collision` geometry."""
    gdot_filter_time: float = Field(0.0, ge=0)
    """> 0: gdot from a first-order low-pass of g with this time constant [s]; 0 differences g."""
    subtask_speed_limit: Literal["urdf"] | PositiveFloat | list[PositiveFloat] | None = None
    """Ours: scale g so that |g_i| <= limit_i; null keeps the paper's law, `urdf` takes the URDF velocity limits, or one number or one per joint [rad/s]."""
    damping: DampingConfig = DampingConfig()
    """The damped pseudo-inverse near singular poses."""
    safety: SafetyConfig = SafetyConfig()
    """The torque-level safety filter (ours, not the paper's)."""

    @field_validator("kp")
    @classmethod
    def _kp_positive(cls, v: float | list[float]) -> float | list[float]:
        return _check_gain_sign("kp", v, positive=True)

    @field_validator("kv", "kn")
    @classmethod
    def _damping_gains(cls, v: float | list[float], info) -> float | list[float]:
        return _check_gain_sign(info.field_name, v, positive=False)

    @field_validator("alpha_avoid")
    @classmethod
    def _avoid_descends(cls, v: float) -> float:
        if v > 0:
            raise ValueError(f"alpha_avoid must be <= 0: the subtask descends the measure (Section 4's alpha_1 < 0); "
                             f"{v} > 0 would climb it, toward the obstacles")
        return v

    @field_validator("alpha_manipulability")
    @classmethod
    def _manipulability_ascends(cls, v: float) -> float:
        if v < 0:
            raise ValueError(f"alpha_manipulability must be >= 0: the subtask climbs manipulability (Section 4's "
                             f"alpha_2 > 0); {v} < 0 would drive the arm toward singular poses")
        return v


class SimulationConfig(_Strict):
    dt: float = Field(1e-3, gt=0)
    """The control and integration period [s]."""
    duration: float = Field(gt=0)
    """The simulated time [s]."""
    integrator: Literal["euler", "rk4"] = "rk4"
    """`rk4` or `euler` (semi-implicit)."""
    engine: Literal["pinocchio", "mujoco"] = "pinocchio"
    """The physics engine: `pinocchio` (its articulated-body algorithm, the reference) or `mujoco` (`pip install "collidability[mujoco]"`)."""


class OutputsConfig(_Strict):
    dir: str = "results"
    """The folder the run's folder goes in."""
    plots: bool = True
    """Write the PNG plots."""
    playback: bool = True
    """Write playback.html."""
    playback_fps: float = Field(30.0, gt=0)
    """The playback's frame rate [1/s]."""
    playback_geometry: Literal["auto", "visual", "collision"] = "auto"
    """What playback draws: `auto` (visual meshes, or collision meshes where a visual mesh is Collada), `visual` or `collision`."""


class ExperimentConfig(_Strict):
    """A whole experiment; ``source`` is the file it came from (for relative paths)."""

    name: str = "experiment"
    """The experiment's name; its run folder's name, made safe."""
    description: str = ""
    """Free text."""
    robot: RobotConfig
    """The arm."""
    ellipsoids: EllipsoidsConfig = EllipsoidsConfig()
    """The links' bounding ellipsoids."""
    task: TaskConfig
    """The end-effector's task and path."""
    obstacles: list[ObstacleConfig] = []
    """The moving spheres."""
    controller: ControllerConfig = ControllerConfig()
    """The paper's law, its measure and gains, and the safety filter."""
    simulation: SimulationConfig
    """Time step, duration, integrator and engine."""
    outputs: OutputsConfig = OutputsConfig()
    """What the run writes."""
    source: str | None = Field(None, exclude=True)
    """The file the config came from (set by load_config; not a YAML key)."""

    @model_validator(mode="after")
    def _unique_obstacle_names(self) -> ExperimentConfig:
        names = [oc.name or f"obstacle{i + 1}" for i, oc in enumerate(self.obstacles)]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"obstacle names must be unique (the log and the metrics name obstacles by them); "
                             f"{repeated} repeat in {names}")
        return self

    def resolve(self, path: str) -> Path:
        """``path`` relative to the config file's folder (or as given when absolute)."""
        p = Path(path).expanduser()
        if p.is_absolute() or self.source is None:
            return p
        return (Path(self.source).parent / p).resolve()


def _format_location(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("bang_bang", "minimum_jerk", "waypoints", "static", "uniform") and out.endswith(
                ("trajectory", "motion")):
            continue  # the discriminator tag pydantic inserts
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def validation_message(exc: ValidationError, source: str) -> str:
    lines = [f"invalid experiment config {source}:"]
    for err in exc.errors():
        loc = _format_location(tuple(err["loc"]))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "union_tag_invalid":
            msg = f"{msg}"
        lines.append(f"  {loc}: {msg} (got {err.get('input')!r})" if err["type"] != "missing"
                     else f"  {loc}: required key is missing")
    return "\n".join(lines)


#: Top-level keys that import a scene file's obstacles (after the config's own, in this order).
SCENE_IMPORTS = {"moveit_scene": moveit_obstacles, "curobo_world": curobo_obstacles}


def config_from_dict(data: dict, source: str = "<dict>") -> ExperimentConfig:
    """Validate an experiment mapping. A top-level ``moveit_scene: <PlanningScene YAML>`` or
    ``curobo_world: <WorldConfig YAML>`` (relative to ``source``'s folder) is read here: its
    obstacles join ``obstacles`` after the config's own
    (:mod:`collidability.experiment.moveit_scene`, :mod:`collidability.experiment.curobo_world`),
    so the validated config, and the ``config.yaml`` a run writes, hold them as plain entries."""
    if not isinstance(data, dict):
        raise ConfigError(f"invalid experiment config {source}: the top level must be a mapping")
    for key, importer in SCENE_IMPORTS.items():
        if key not in data:
            continue
        data = dict(data)
        scene = data.pop(key)
        if not isinstance(scene, str):
            raise ConfigError(f"invalid experiment config {source}: {key} must be a file path, got {scene!r}")
        folder = Path(source).parent if source != "<dict>" else Path.cwd()
        path = Path(scene).expanduser()
        data["obstacles"] = list(data.get("obstacles") or []) + importer(path if path.is_absolute() else folder / path)
    try:
        config = ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(validation_message(exc, source)) from None
    config.source = source
    return config


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (plain YAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                first = seen.get(key)
                seen[key] = key_node.start_mark
            except TypeError:  # an unhashable key: SafeLoader says so below
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} is given twice (first on line {first.line + 1}); give each key once",
                    key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def load_config(path: str | Path | None = None) -> ExperimentConfig:
    """Read and validate a YAML experiment; ``None`` loads the bundled paper experiment."""
    path = Path(path) if path is not None else default_config_path()
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = yaml.load(path.read_text(), Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as exc:
        raise ConfigError(f"malformed YAML in {path}: {exc}") from None
    return config_from_dict(data, str(path.resolve()))


def default_config_path() -> Path:
    """The paper's experiment, ``configs/choi_kim_4link.yaml``, bundled with the package."""
    return bundled_data_dir("configs") / "choi_kim_4link.yaml"


def bundled_configs() -> list[Path]:
    return sorted(bundled_data_dir("configs").glob("*.yaml"))
