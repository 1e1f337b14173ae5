"""Build everything from a config, run it, write trajectory.npz, metrics.json, plots, playback."""

from __future__ import annotations

import copy
import json
import os
import re
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin
import yaml

from ..control.barriers import Barrier, PointBounds
from ..control.hold import HoldController
from ..control.lookahead import LookaheadSupervisor
from ..control.lookahead_settings import LookaheadSettings
from ..control.reactive import ReactiveController
from ..control.redundancy import ControllerGains, RedundancyController, Subtask, speed_limits_per_joint
from ..control.safety import SafetyFilter, SafetySettings
from ..control.self_collision import SelfCollisionPairs
from ..control.trajectories import (
    BangBangLine,
    MinimumJerkLine,
    PoseTrajectory,
    Trajectory,
    WaypointPath,
)
from ..engines import make_engine
from ..errors import (
    CollidabilityError,
    CollidabilityWarning,
    ConfigError,
    ObstacleInsideLink,
    RobotLoadError,
    SimulationDiverged,
)
from ..geometry.ellipsoid import Ellipsoid
from ..geometry.fitting import fit_link_ellipsoids, load_ellipsoids
from ..measures.base import SceneSample
from ..measures.collidability import CollidabilityMeasure
from ..measures.manipulability import ManipulabilityMeasure
from ..measures.min_distance import MinDistanceMeasure
from ..obstacles import (
    CloudPoints,
    ConvexMesh,
    HalfSpace,
    Motion,
    Obstacle,
    Scene,
    Shape,
    Sphere,
    SphereObstacle,
    StaticMotion,
    UniformMotion,
    WaypointMotion,
    convex_pieces,
    load_mesh,
)
from ..obstacles.point_cloud import load_points, voxel_spheres
from ..robot import Robot
from ..simulation import SimulationLog, Simulator
from ..state import DampingPolicy, RobotState
from .config import ExperimentConfig, MeshShapeConfig, ObstacleConfig, PointCloudShapeConfig, ShapeConfig, load_config
from .metrics import clearance_series, compute_metrics
from .variants import MEASURES, parse_variant


@dataclass
class Experiment:
    """Everything built from one config, ready to :meth:`run`."""

    config: ExperimentConfig
    robot: Robot
    ellipsoids: dict[str, Ellipsoid]
    controller: RedundancyController | HoldController
    trajectory: Trajectory
    obstacles: Scene
    simulator: Simulator
    q0: np.ndarray
    v0: np.ndarray
    measure: str
    duration: float
    safety: SafetyFilter | None = None
    #: what the build found that a user should know (links given geometry, mimic joints locked,
    #: torque limits below gravity at the start); printed by a run and kept in ``metrics.json``
    warnings: list[str] = field(default_factory=list)

    def regions(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The filter's workspace boxes (:meth:`SafetyFilter.regions`), for the playback and the
        plots to draw; none without a filter."""
        return self.safety.regions() if self.safety is not None else []


@dataclass
class RunResult:
    log: SimulationLog
    metrics: dict
    clearance: dict
    out_dir: Path | None
    error: str | None = None
    files: list[Path] = field(default_factory=list)


def robot_source(config: ExperimentConfig) -> str:
    """The registry name, or the URDF's path resolved against the config's folder."""
    rc = config.robot
    if rc.name is not None:
        return rc.name
    assert rc.urdf is not None  # the schema asks for exactly one of them
    return str(config.resolve(rc.urdf))


def _robot_file_key(config: ExperimentConfig) -> tuple[str, int | None]:
    """``(robot source, URDF modification time)``: a per-process cache keyed by it reloads an edited URDF."""
    source = robot_source(config)
    if config.robot.urdf is None:
        return source, None
    try:
        return source, Path(source).stat().st_mtime_ns
    except OSError as exc:
        raise RobotLoadError(f"robot.urdf: URDF file not found: {source} ({exc.strerror or exc}); give the path of "
                             "a URDF, absolute or relative to the config's folder, or robot.name for a registry "
                             "robot (collidability robots lists them)") from None


def _locked_key(rc) -> tuple:
    """``robot.locked_joints`` and ``robot.locked_q`` as a hashable cache key."""
    locked = rc.locked_joints if rc.locked_joints is None or isinstance(rc.locked_joints, str) \
        else tuple(rc.locked_joints)
    return locked, tuple(sorted((rc.locked_q or {}).items()))


def _remembered(cache: dict, size: int, key: tuple, make: Callable[[], Any]) -> Any:
    """``cache[key]``, made by ``make()`` when missing; the oldest entry goes when ``size`` are held."""
    if key not in cache:
        if len(cache) >= size:
            cache.pop(next(iter(cache)))
        cache[key] = make()
    return cache[key]


_ROBOT_CACHE: dict[tuple, Robot] = {}
_ROBOT_CACHE_SIZE = 4


def _loaded_robot(config: ExperimentConfig) -> Robot:
    """``Robot.load`` of the config's robot, remembered per process (a sweep's worker runs many
    scenes of one arm; loading the Panda's URDF and meshes costs about 0.5 s). Each call returns
    a copy whose Pinocchio model and torque limits are its own; the geometry is shared, read only."""
    rc = config.robot
    source, modified = _robot_file_key(config)
    key = (source, modified, rc.end_effector, *_locked_key(rc), config.task.kind)
    cached = _remembered(_ROBOT_CACHE, _ROBOT_CACHE_SIZE, key, lambda: Robot.load(
        source, end_effector=rc.end_effector, locked_joints=rc.locked_joints, task=config.task.kind,
        locked_q=rc.locked_q, torque_limits=None))
    robot = copy.copy(cached)
    robot.model = robot.model.copy()
    robot.torque_limits = robot.torque_limits.copy()
    return robot


def build_robot(config: ExperimentConfig) -> Robot:
    rc = config.robot
    robot = _loaded_robot(config)
    if rc.torque_limits is not None:
        given = np.asarray(rc.torque_limits, dtype=float)
        if given.ndim == 1 and given.shape != (robot.nv,):
            raise ConfigError(f"robot.torque_limits has {given.size} values; give one number or one per joint "
                              f"({robot.nv}: {robot.joint_names})")
        limits = np.broadcast_to(given, (robot.nv,)).copy()
        if np.any(limits <= 0):
            raise ConfigError(f"robot.torque_limits must be positive, got {limits.tolist()}")
        robot.torque_limits = limits
    robot.model.gravity.linear[:] = rc.gravity
    for name, override in config.ellipsoids.overrides.items():  # a link with no geometry, made a body by its override
        if name not in robot.link_names and any(f.name == name and f.type == pin.FrameType.BODY
                                                for f in robot.model.frames):
            robot = robot.with_link_ellipsoid(name, override.center, pin.rpy.rpyToMatrix(*override.rpy), override.radii)
    return robot


_FIT_CACHE: dict[tuple, dict[str, Ellipsoid]] = {}
_FIT_CACHE_SIZE = 8


def _fitted(robot: Robot, config: ExperimentConfig, method: str, links: list[str]) -> dict[str, Ellipsoid]:
    """``fit_link_ellipsoids``, remembered per process for the same robot source, locked joints,
    method and links: ``compare`` runs one scene under three measures, and a sweep's workers run
    many scenes of one robot, so each fit is done once."""
    key = (*_robot_file_key(config), *_locked_key(config.robot), method, tuple(links))
    return dict(_remembered(_FIT_CACHE, _FIT_CACHE_SIZE, key, lambda: fit_link_ellipsoids(robot, method, links=links)))


def build_ellipsoids(config: ExperimentConfig, robot: Robot) -> dict[str, Ellipsoid]:
    ec = config.ellipsoids
    if ec.file is not None:
        fitted = load_ellipsoids(config.resolve(ec.file), robot)
        missing = [n for n in robot.link_names if n not in fitted]
        if missing:
            fitted.update(_fitted(robot, config, ec.method, missing))
    else:
        fitted = _fitted(robot, config, ec.method, list(robot.link_names))
    for name, override in ec.overrides.items():
        if name not in robot.link_names:
            raise ConfigError(f"ellipsoids.overrides.{name}: unknown link; valid choices: {robot.link_names}, or a "
                              f"link without geometry: "
                              f"{sorted(f.name for f in robot.model.frames if f.type == pin.FrameType.BODY)}")
        fitted[name] = Ellipsoid(np.asarray(override.center), pin.rpy.rpyToMatrix(*override.rpy),
                                 np.asarray(override.radii))
    return fitted


def build_trajectory(config: ExperimentConfig, start_position: np.ndarray, start_rotation: np.ndarray) -> Trajectory:
    tc = config.task.trajectory
    given = getattr(tc, "start", None)  # waypoint paths have no start: they are relative or absolute
    start = np.asarray(given if given is not None else start_position, dtype=float)
    if tc.type == "bang_bang":
        traj: Trajectory = BangBangLine(start, tc.displacement, tc.duration, acceleration=tc.acceleration)
    elif tc.type == "minimum_jerk":
        traj = MinimumJerkLine(start, tc.displacement, tc.duration)
    else:
        positions = np.asarray(tc.positions, dtype=float)
        if len(positions) != len(tc.times):
            raise ConfigError(f"task.trajectory: {len(tc.times)} times but {len(positions)} positions")
        traj = WaypointPath(tc.times, positions + start if tc.relative else positions)
    if config.task.kind == "pose":
        rpy = config.task.end_rotation_rpy or [0.0, 0.0, 0.0]
        traj = PoseTrajectory(traj, start_rotation, pin.rpy.rpyToMatrix(*rpy) @ start_rotation)
    return traj


def build_obstacles(config: ExperimentConfig) -> Scene:
    """The :class:`~collidability.obstacles.Scene` of a config."""
    return build_obstacle_set(config.obstacles, config.resolve)


def build_obstacle_set(configs: list[ObstacleConfig], resolve=Path) -> Scene:
    """The :class:`~collidability.obstacles.Scene` of a config's ``obstacles`` list; ``resolve``
    maps a file named in it (a point cloud's) to its path."""
    obstacles: list[Obstacle] = []
    clouds: list[CloudPoints] = []
    for i, oc in enumerate(configs):
        m = oc.motion
        motion: Motion
        if m is None:
            pose = oc.pose
            assert pose is not None  # the config allows one of motion and pose
            motion = StaticMotion(np.asarray(pose.position, dtype=float), _orientation(pose))
        elif m.type == "static":
            motion = StaticMotion(np.asarray(m.position, dtype=float))
        elif m.type == "uniform":
            motion = UniformMotion(np.asarray(m.start, dtype=float), np.asarray(m.velocity, dtype=float),
                                   angular_velocity_world=np.asarray(m.angular_velocity, dtype=float),
                                   start_rotation_world=_orientation(m))
        else:
            if len(m.times) != len(m.positions):
                raise ConfigError(f"obstacles[{i}].motion: {len(m.times)} times but {len(m.positions)} positions")
            rotations = None
            if m.rpy is not None:
                rotations = [pin.rpy.rpyToMatrix(*angles) for angles in m.rpy]
            elif m.quaternions is not None:
                rotations = [_quaternion_matrix(q) for q in m.quaternions]
            motion = WaypointMotion(m.times, m.positions, rotations)
        name = oc.name or f"obstacle{i + 1}"
        if oc.shape is not None and oc.shape.type == "point_cloud":
            spheres, points = cloud_obstacles(oc.shape, motion, name, resolve, f"obstacles[{i}]")
            clouds.append(CloudPoints(name, np.arange(len(obstacles), len(obstacles) + len(spheres)), points))
            obstacles += spheres
        elif oc.shape is not None and oc.shape.type == "mesh":
            pieces = mesh_pieces(oc.shape, resolve, f"obstacles[{i}]")
            obstacles += [Obstacle(piece, motion, f"{name}_{k}") for k, piece in enumerate(pieces)]
        elif oc.shape is None:
            assert oc.radius is not None  # the config allows one of radius and shape
            obstacles.append(SphereObstacle(oc.radius, motion, name))
        else:
            try:
                shape = shape_of(oc.shape, resolve)
            except CollidabilityError as error:
                raise ConfigError(f"obstacles[{i}].shape: {error}") from None
            obstacles.append(Obstacle(shape, motion, name))
    return Scene(obstacles, clouds)


def _orientation(config) -> np.ndarray | None:
    """The rotation (3, 3) of a config's ``rpy`` or ``quaternion`` (x, y, z, w), or ``None``."""
    if config.rpy is not None:
        return pin.rpy.rpyToMatrix(*config.rpy)
    if config.quaternion is not None:
        return _quaternion_matrix(config.quaternion)
    return None


def _quaternion_matrix(quaternion) -> np.ndarray:
    """(3, 3) the rotation of a quaternion x, y, z, w (normalised)."""
    x, y, z, w = np.asarray(quaternion, dtype=float) / np.linalg.norm(quaternion)
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def cloud_obstacles(config: PointCloudShapeConfig, motion: Motion, name: str, resolve,
                    where: str) -> tuple[list[Obstacle], np.ndarray]:
    """A config's point cloud as its voxel spheres (:func:`collidability.obstacles.point_cloud.voxel_spheres`),
    named ``<name>_<k>``, each moving with the cloud's frame: the frame's pose at t = 0 (a static
    pose, or a uniform motion's start and orientation) turns and shifts the points once, and the
    motion's origin carries them from there. Also the points
    (N, 3), world frame at t = 0, less the first sphere's centre (:class:`CloudPoints`)."""
    try:
        points = load_points(resolve(config.file))
    except CollidabilityError as error:
        raise ConfigError(f"{where}.shape.file: {error}") from None
    rotation, origin = motion.rotation(0.0), motion.position(0.0)
    centres, radii = voxel_spheres(points, config.voxel)
    world = centres @ rotation.T + origin
    out = []
    for k, (centre, radius) in enumerate(zip(world, radii)):
        offset = centre - origin
        if isinstance(motion, UniformMotion):
            sphere_motion: Motion = UniformMotion(motion.start_world + offset, motion.velocity_world, motion.t0)
        elif isinstance(motion, WaypointMotion):
            sphere_motion = WaypointMotion(motion.times, np.asarray(motion.positions) + offset)
        else:
            sphere_motion = StaticMotion(centre)
        out.append(SphereObstacle(float(radius), sphere_motion, f"{name}_{k}"))
    return out, points @ rotation.T + origin - world[0]


def mesh_pieces(config: MeshShapeConfig, resolve, where: str) -> list[ConvexMesh]:
    """A config's non-convex mesh as its convex pieces (:func:`collidability.obstacles.convex_pieces`,
    cached on disk; it says on stderr when CoACD runs, the first time)."""
    try:
        if config.file is not None:
            vertices, faces = load_mesh(resolve(config.file), config.scale)
        else:
            vertices = np.asarray(config.vertices, dtype=float) * np.asarray(config.scale, dtype=float)
            faces = np.asarray(config.faces, dtype=np.int64)
        return convex_pieces(vertices, faces, config.threshold, config.max_pieces or -1)
    except CollidabilityError as error:
        raise ConfigError(f"{where}.shape: {error}") from None


def shape_of(config: ShapeConfig, resolve=Path) -> Shape:
    """The :class:`~collidability.obstacles.Shape` of a config's ``shape`` (``resolve``: a file
    name to its path, against the config's folder)."""
    build = getattr(config, "build", None)
    if build is not None:
        return build(resolve)
    raise ConfigError(f"a {config.type} is not one shape (a point cloud becomes spheres: cloud_obstacles; "
                      "a mesh, convex pieces: mesh_pieces)")


def check_start(robot: Robot, ellipsoids, obstacles: Scene, state: RobotState) -> None:
    """Refuse an obstacle that starts inside a link's collision geometry."""
    if not len(obstacles):
        return
    measure = MinDistanceMeasure(robot, ellipsoids, links=robot.link_names, geometry="collision")
    scene = SceneSample.trusted(0.0, obstacles.sample(0.0), np.zeros(robot.task_dim))
    d = measure.compute_distances(state, scene)
    li, k = np.unravel_index(np.argmin(d), d.shape)
    if d[li, k] <= 0.0:
        raise ObstacleInsideLink(
            f"obstacle {obstacles.names[k]!r} (obstacles[{k}]) starts inside link {robot.link_names[li]!r}: "
            f"signed distance {d[li, k]:.4f} m at t = 0; "
            + _inside_hint(obstacles.obstacles[k].shape))


def _inside_hint(shape: Shape) -> str:
    """What to change about an obstacle that starts inside a link."""
    if isinstance(shape, Sphere):
        return "move its start or shrink its radius"
    if isinstance(shape, HalfSpace):
        return "move its plane below the arm (a base on the plane is its mount and allowed)"
    return "move it or shrink it (a base standing on it is its mount and allowed)"


def subtask_speed_limits(setting: str | float | list[float] | None, robot: Robot) -> np.ndarray | None:
    """``controller.subtask_speed_limit`` as (nv,) limits [rad/s]: ``urdf`` reads the model's
    velocity limits; a number applies to every joint; a list gives one per joint."""
    if setting is None:
        return None
    if setting == "urdf":
        limits = np.asarray(robot.model.velocityLimit, dtype=float)
        bad = [name for name, v in zip(robot.joint_names, limits) if not (np.isfinite(v) and v > 0)]
        if bad:
            raise ConfigError(f"controller.subtask_speed_limit: urdf, but the URDF gives no positive velocity limit "
                              f"for joints {bad}; give a number [rad/s] or one per joint {robot.joint_names}")
        return limits.copy()
    try:
        return speed_limits_per_joint(setting, robot)
    except CollidabilityError as exc:
        raise ConfigError(f"controller.subtask_speed_limit: {exc}; or urdf, or null") from None


def safe_folder_name(name: str) -> str:
    """``name`` as one folder name: runs of characters other than letters, digits and ``._+-``
    become ``_``, and leading or trailing dots and underscores go, so a config's ``name``
    (``../../x``, ``a/b``) can never point outside the output folder."""
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("._") or "experiment"


def output_folder(config: ExperimentConfig, suffix: str = "") -> Path:
    """``<outputs.dir>/<name><suffix>``, with the name made safe (:func:`safe_folder_name`)."""
    return Path(config.outputs.dir) / safe_folder_name(config.name + suffix)


def check_writable(folder: Path) -> None:
    """Refuse, before any simulation, an output folder that cannot be created or written."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write the output folder {folder}: {exc.strerror or exc}; "
                          "give --out a folder you can write") from None


def check_redundancy(robot: Robot, measure: str, escape: bool = False) -> None:
    """Refuse a model with no moving joint, and a task that leaves no redundancy for avoidance."""
    if robot.nv == 0:
        raise ConfigError(f"{robot.name} has no moving joint left (robot.locked_joints locks every joint of "
                          f"{[name for name, kind in robot.urdf_joints if kind != 'fixed']}); unlock at least one")
    redundancy = robot.nv - robot.task_dim
    if robot.nv < robot.task_dim:
        raise ConfigError(f"task.kind {robot.task.kind} has {robot.task_dim} rows but {robot.name} moves only "
                          f"{robot.nv} joints ({robot.joint_names}); choose a smaller task "
                          "(position: 3 rows, position_xy: 2) or unlock joints")
    if redundancy <= 0 and measure != "none" and not escape:
        smaller = [kind for kind, rows in (("position", 3), ("position_xy", 2)) if rows < robot.task_dim]
        raise ConfigError(f"no redundancy: {robot.name} has {robot.nv} joints and task.kind {robot.task.kind} "
                          f"takes {robot.task_dim} rows (degree of redundancy {redundancy}), so the "
                          f"{measure} subtask has no null space to act in; choose a smaller task kind "
                          f"({', '.join(smaller) or 'none smaller'}) or controller.measure: none")


def singular_below(damping: DampingPolicy) -> float:
    """The manipulability below which a start pose is refused as singular."""
    return max(damping.threshold, 1e-9)


#: Joint offsets [rad or m] tried, smallest first, when the neutral pose cannot start a run.
START_POSE_STEPS = (0.1, 0.2, 0.4, 0.8)
START_POSE_DRAWS = 64
START_POSE_LIMIT_MARGIN = 0.05


def default_start_pose(robot: Robot, damping: DampingPolicy, backend: str = "compiled") -> tuple[np.ndarray, str]:
    """The start pose of a config without ``robot.initial_q``: the neutral pose, moved onto the
    nearest point within the position limits where it lies outside them, and, where that is
    singular for the task, the pose with the largest manipulability among seeded random offsets
    of the smallest size in :data:`START_POSE_STEPS` that gives any pose 2x above the singular
    bound. Moved poses keep :data:`START_POSE_LIMIT_MARGIN` (or 5 % of the range) off the limits. Returns ``(q0, why)``: ``why`` is empty when the neutral pose was kept."""
    model = robot.model
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    bounded, _ = robot.limited_coordinates()
    margin = np.where(bounded, np.minimum(START_POSE_LIMIT_MARGIN, 0.05 * (upper - lower)), 0.0)
    inside_lower, inside_upper = lower + margin, upper - margin

    def within(q: np.ndarray) -> np.ndarray:
        return np.where(bounded, np.clip(q, inside_lower, inside_upper), q)

    q0 = robot.neutral()
    why = []
    if not np.array_equal(within(q0), q0):
        why.append(f"the neutral pose is at or outside the position limits (within {START_POSE_LIMIT_MARGIN} of them)")
        q0 = within(q0)
    state = RobotState(robot, damping, backend)
    bound = singular_below(damping)
    if state.update(q0, np.zeros(robot.nv)).manipulability >= bound:
        return q0, " and ".join(why)
    why.append(f"the {'moved ' if why else 'neutral '}pose is singular for the {robot.task} task")
    rng = np.random.default_rng(0)
    for step in START_POSE_STEPS:
        best, best_value = None, 2.0 * bound
        for _ in range(START_POSE_DRAWS):
            q = within(pin.integrate(model, q0, rng.uniform(-step, step, robot.nv)))
            value = state.update(q, np.zeros(robot.nv)).manipulability
            if value > best_value:
                best, best_value = q, value
        if best is not None:
            return best, " and ".join(why)
    raise ConfigError(f"robot.initial_q is not given, {' and '.join(why)}, and no pose within "
                      f"{START_POSE_STEPS[-1]} of it is far from singular; give robot.initial_q")


def check_within_limits(robot: Robot, q0: np.ndarray, tolerance: float = 1e-9) -> None:
    """Refuse a start pose outside the URDF's position limits, naming each joint at fault."""
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    limited, names = robot.limited_coordinates()
    bad = [f"{names[i]} = {q0[i]:.6g} (limits [{lower[i]:.6g}, {upper[i]:.6g}])" for i in np.flatnonzero(limited)
           if not lower[i] - tolerance <= q0[i] <= upper[i] + tolerance]
    if bad:
        raise ConfigError(f"robot.initial_q is outside the URDF's position limits: {'; '.join(bad)}; "
                          "give a start pose within them")


def gravity_hold_warnings(robot: Robot, q0: np.ndarray, torque_limits: np.ndarray) -> list[str]:
    """A warning naming the joints whose torque limits cannot hold the start pose against gravity
    (RNEA at rest), where there are any: every step of such a run saturates or is infeasible."""
    data = robot.model.createData()
    hold = pin.computeGeneralizedGravity(robot.model, data, q0)
    over = np.flatnonzero(np.abs(hold) > torque_limits)
    if not len(over):
        return []
    joints = ", ".join(f"{robot.joint_names[i]} needs {abs(hold[i]):.3g} N m > {torque_limits[i]:.3g}" for i in over)
    return [f"the torque limits cannot hold the start pose against gravity ({joints}): the arm will sag and every "
            "step saturate; raise robot.torque_limits (the URDF's effort limits may be per motor, before a gear) "
            "or start from another pose"]


def check_gain_lengths(config: ExperimentConfig, robot: Robot) -> None:
    """controller.kp and kv take one number or one per task row, kn one or one per joint."""
    rows = {"position": ["x", "y", "z"], "position_xy": ["x", "y"],
            "pose": ["x", "y", "z", "rx", "ry", "rz"]}[robot.task.kind]
    for key, names in (("kp", rows), ("kv", rows), ("kn", robot.joint_names)):
        value = getattr(config.controller, key)
        if isinstance(value, list) and len(value) != len(names):
            raise ConfigError(f"controller.{key} has {len(value)} values; give one number or one per "
                              f"{'task row' if key != 'kn' else 'joint'} ({len(names)}: {names})")


def build_safety_filter(config: ExperimentConfig, robot: Robot, ellipsoids: dict[str, Ellipsoid], q0: np.ndarray,
                        torque_limits: np.ndarray, barriers: Sequence[Barrier] = ()) -> SafetyFilter:
    """The safety filter of ``controller.safety`` (its ``enabled`` flag aside), with the workspace
    box of ``controller.safety.workspace`` and then ``barriers`` (a user's rows)."""
    sc = config.controller.safety
    settings = SafetySettings(**sc.model_dump(exclude={"enabled", "lookahead", "workspace"}))
    return SafetyFilter(robot, ellipsoids, settings, config.simulation.dt, reference_qs=(q0,),
                        torque_limits=torque_limits, barriers=[*workspace_barriers(config), *barriers])


def workspace_barriers(config: ExperimentConfig) -> list[Barrier]:
    """``controller.safety.workspace``'s box as a new :class:`PointBounds` (none without one): a
    barrier is bound to one filter, so the filter and the look-ahead's prediction get one each."""
    box = config.controller.safety.workspace
    return [] if box is None else [PointBounds(box.frame, box.lower, box.upper, box.point, box.margin,
                                               level=box.level)]


def build_experiment(config: ExperimentConfig, measure: str | None = None,
                     duration: float | None = None, safety: bool | None = None, escape: bool = False,
                     backend: str = "compiled", loop: str = "auto", lookahead: bool | None = None,
                     barriers: Sequence[Barrier] = ()) -> Experiment:
    """Robot, ellipsoids, measures, controller, trajectory, obstacles and simulator from a config.

    ``safety`` overrides ``controller.safety.enabled`` (``None`` keeps the config's), ``lookahead``
    ``controller.safety.lookahead.enabled`` (it needs the filter; the escape check, the
    look-ahead's own backup, never runs it). ``escape``
    replaces the paper's law by :class:`HoldController` (no task) under the safety filter.
    ``backend="python"`` computes the state and integrates with Pinocchio's own calls (the
    reference) instead of the compiled kernels (:class:`RobotState`, ``PinocchioEngine``).
    ``loop`` is the simulator's (:class:`Simulator`: ``auto`` runs the compiled loop where it covers
    the experiment, ``python`` the per-step path). ``barriers``: rows of the user's for the filter
    (:class:`~collidability.control.barriers.RowBarrier`, after ``controller.safety.workspace``'s); they
    need the filter on.
    """
    measure = measure or config.controller.measure
    if measure not in MEASURES:
        raise ConfigError(f"unknown measure {measure!r}; valid choices: {list(MEASURES)}")
    run_duration = float(duration if duration is not None else config.simulation.duration)
    if not (np.isfinite(run_duration) and run_duration > 0):
        raise ConfigError(f"the duration must be a finite number of seconds > 0, got {run_duration}")
    robot = build_robot(config)
    check_redundancy(robot, measure, escape)
    ellipsoids = build_ellipsoids(config, robot)
    cc = config.controller
    check_gain_lengths(config, robot)
    damping = DampingPolicy(cc.damping.threshold, cc.damping.max_damping)
    warnings: list[str] = []
    if config.robot.initial_q is None:
        q0, why = default_start_pose(robot, damping, backend)
        if why:
            warnings.append(f"robot.initial_q is not given and {why}; starting from {np.round(q0, 4).tolist()} "
                            "(give robot.initial_q to choose the start)")
    else:
        q0 = np.asarray(config.robot.initial_q, dtype=float)
    if q0.shape == (robot.nv,) and robot.nv != robot.nq:
        q0 = pin.integrate(robot.model, robot.neutral(), q0)  # joint angles, continuous joints included
    if q0.shape != (robot.nq,):
        raise ConfigError(f"robot.initial_q has {q0.size} values; {robot.name} needs nq = {robot.nq} "
                          f"configuration values or nv = {robot.nv} joint angles (joints {robot.joint_names})")
    check_within_limits(robot, q0)
    v0 = np.zeros(robot.nv) if config.robot.initial_dq is None else np.asarray(config.robot.initial_dq, float)
    if v0.shape != (robot.nv,):
        raise ConfigError(f"robot.initial_dq has {v0.size} values; {robot.name} needs nv = {robot.nv}")
    state = RobotState(robot, damping, backend).update(q0, v0)
    if state.manipulability < singular_below(damping):
        raise ConfigError(
            f"robot.initial_q {q0.tolist()} is a singular pose for the {robot.task} task "
            f"(manipulability {state.manipulability:.3g} < {singular_below(damping):.3g}); choose another")
    obstacles = build_obstacles(config)
    SimulationLog.check_size(int(round(run_duration / config.simulation.dt)) + 1, robot.nq, robot.nv, robot.task_dim,
                             len(obstacles), 2, config.simulation.dt)
    check_start(robot, ellipsoids, obstacles, state)
    links = config.ellipsoids.links
    subtasks = []
    if measure == "collidability":
        subtasks.append(Subtask(CollidabilityMeasure(robot, ellipsoids, links, cc.phi_max, cc.distance_floor,
                                                     cc.still_speed, cc.rim_smoothing,
                                                     influence_distance=cc.influence_distance,
                                                     shape_reading=cc.shape_reading), cc.alpha_avoid))
    elif measure == "min_distance":
        subtasks.append(Subtask(MinDistanceMeasure(robot, ellipsoids, links, cc.min_distance_geometry,
                                                   cc.distance_floor), cc.alpha_avoid))
    if cc.alpha_manipulability != 0.0:
        subtasks.append(Subtask(ManipulabilityMeasure(), cc.alpha_manipulability))
    try:
        controller: RedundancyController | HoldController = RedundancyController(
            robot, subtasks, ControllerGains(cc.kp, cc.kv, cc.kn), gdot_filter_time=cc.gdot_filter_time,
            subtask_speed_limits=subtask_speed_limits(cc.subtask_speed_limit, robot))
    except ConfigError:
        raise
    except (ValueError, CollidabilityError) as exc:
        raise ConfigError(f"controller gains: {exc}") from None
    if escape:
        controller, safety = HoldController(robot), True
    trajectory = build_trajectory(config, state.ee_position.copy(), state.ee_rotation.copy())
    sc = config.simulation
    enabled = cc.safety.enabled if safety is None else safety
    if barriers and not enabled:
        raise ConfigError("barriers are rows of the safety filter: switch it on (safety=True, --safety or "
                          "controller.safety.enabled: true)")
    safety_filter = build_safety_filter(config, robot, ellipsoids, q0, controller.torque_limits, barriers) \
        if enabled else None
    engine = make_engine(sc.engine, robot, obstacles, sc.dt, sc.integrator, backend)
    supervisor = None
    la = cc.safety.lookahead
    if safety_filter is None and (lookahead or (lookahead is None and safety is None and la.enabled)):
        raise ConfigError("the look-ahead needs the safety filter on: controller.safety.lookahead.enabled is true "
                          "(or --lookahead) but the filter is off; set controller.safety.enabled: true, run with "
                          "--safety or a +safety variant, or set lookahead.enabled: false")
    if safety_filter is not None and (la.enabled if lookahead is None else lookahead) and not escape:
        supervisor = LookaheadSupervisor(robot, ellipsoids, safety_filter.settings, sc.dt, sc.integrator, trajectory,
                                        LookaheadSettings(**{**la.model_dump(), "enabled": True}), reference_qs=(q0,),
                                        torque_limits=controller.torque_limits, barriers=workspace_barriers(config))
    simulator = Simulator(robot, controller, trajectory, obstacles, sc.dt, sc.integrator, state=state,
                          safety=safety_filter, engine=engine, loop=loop, lookahead=supervisor)
    warnings = list(robot.notes) + warnings + gravity_hold_warnings(robot, q0, controller.torque_limits)
    if config.ellipsoids.links is not None and not config.ellipsoids.links:
        warnings.append("ellipsoids.links is empty: no link takes part in avoidance (the measure sees nothing)")
    return Experiment(config, robot, ellipsoids, controller, trajectory, obstacles, simulator, q0, v0, measure,
                      run_duration, safety_filter, warnings)


def obstacle_radii(obstacles: Scene) -> np.ndarray:
    """(K,) each obstacle's sphere radius [m], NaN for a shape that is not a sphere."""
    radii = np.full(len(obstacles), np.nan)
    radii[obstacles.sphere_indices] = obstacles.radii
    return radii


def save_log(path: Path, log: SimulationLog, experiment: Experiment, clearance: dict) -> None:
    arrays: dict[str, Any] = {name: value for name, value in log.__dict__.items() if isinstance(value, np.ndarray)}
    arrays["obstacle_radii"] = obstacle_radii(experiment.obstacles)
    arrays["torque_limits"] = experiment.robot.torque_limits
    arrays["safety_row_kinds"] = np.array(log.row_kinds)
    # C: the value of whichever measure ran (C_measure names it; zeros with none)
    arrays["C"] = log.measure_values.get(experiment.measure, np.zeros(log.steps)) \
        if experiment.measure != "none" else np.zeros(log.steps)
    arrays["C_measure"] = np.array(experiment.measure)
    arrays["H"] = log.manipulability
    arrays["clearance_t"] = clearance["t"]
    arrays["clearance_m"] = clearance["collision"]
    arrays["clearance_ellipsoid_m"] = clearance["ellipsoid"]
    for name, value in log.measure_values.items():
        arrays[f"measure_{name}"] = value
    np.savez_compressed(path, **arrays)


def self_collision_pairs(experiment: Experiment) -> SelfCollisionPairs:
    """The link pairs whose self-clearance the metrics report: the filter's, or the same selection
    (non-adjacent, apart at the neutral and start poses) when the filter is off."""
    if experiment.safety is not None:
        return experiment.safety.self_pairs
    return SelfCollisionPairs(experiment.robot, experiment.ellipsoids,
                              experiment.config.controller.safety.self_clearance_margin, (experiment.q0,))


def run_variant(config: ExperimentConfig, variant: str, out_dir: str | Path | None = None, **kwargs) -> RunResult:
    """:func:`run_experiment` for a :class:`Variant` name (``collidability+safety``, ``escape``, ...)."""
    v = parse_variant(variant)
    if v.priority is not None:
        config = config.model_copy(deep=True)
        config.controller.safety.priority = v.priority  # type: ignore[assignment]
    result = run_experiment(config, out_dir, v.measure, safety=v.safety, escape=v.escape, lookahead=v.lookahead,
                            **kwargs)
    result.metrics["variant"] = variant
    return result


def load_controller(config: str | os.PathLike | ExperimentConfig | None = None, measure: str | None = None,
                    safety: bool | None = None, barriers: Sequence[Barrier] = ()) -> ReactiveController:
    """The controller a config describes, for your own loop: robot, ellipsoids, measure, gains, the
    trajectory from the config's start pose, the obstacles, and the safety filter if the config
    enables it or ``safety=True``. It is the object the config's simulator runs each step.

    Args:
        config: a YAML path, a loaded :class:`ExperimentConfig`, or ``None`` for the paper's scene.
        measure: ``collidability``, ``min_distance`` or ``none``; default: the config's.
        safety: switch the filter on or off; default: as the config says.
        barriers: rows of your own for the filter (:class:`~collidability.control.barriers.RowBarrier`).
    """
    cfg = config if isinstance(config, ExperimentConfig) else load_config(None if config is None else os.fspath(config))
    experiment = build_experiment(cfg, measure, safety=safety, barriers=barriers)
    controller = experiment.simulator.reactive
    for warning in experiment.warnings + own_loop_warnings(controller):
        warnings.warn(warning, CollidabilityWarning, stacklevel=2)
    if controller.lookahead is not None:  # its prediction compiled now, not in the first check's step
        controller.lookahead.warm_up(experiment.q0, experiment.v0, controller.obstacles.sample(0.0))
    return controller


def own_loop_warnings(controller: ReactiveController) -> list[str]:
    """What would not behave in a robot's loop as in the simulator: a look-ahead whose
    predictions run whole inside the control step that is due."""
    lookahead = controller.lookahead
    if lookahead is None or lookahead.settings.concurrent or lookahead.settings.spread_steps is not None:
        return []
    s = lookahead.settings
    return [f"controller.safety.lookahead: each prediction ({s.horizon:g} s ahead, at most one per "
            f"{s.check_period:g} s) runs whole inside the control step that is due, which then takes tens of "
            "milliseconds and misses a robot's deadline; in your own loop set lookahead.concurrent: true (a "
            "worker process beside the loop, its decision one check period late) or lookahead.spread_steps: "
            "auto (a prediction spread over the steps of one check period); collidability latency --lookahead "
            "times either"]


def run_experiment(config: ExperimentConfig, out_dir: str | Path | None = None, measure: str | None = None,
                   duration: float | None = None, progress: bool = False, plots: bool | None = None,
                   playback: bool | None = None, safety: bool | None = None, escape: bool = False,
                   notices: bool | None = None, lookahead: bool | None = None,
                   barriers: Sequence[Barrier] = ()) -> RunResult:
    """Run one experiment and write its outputs to ``out_dir`` (``None``: write nothing).

    ``safety`` switches the safety filter on or off (``None``: as the config says), ``lookahead``
    its look-ahead supervisor; ``escape`` runs the escape check (no task, hold still, the filter on);
    ``barriers`` adds rows of the user's to the filter (:func:`build_experiment`). ``notices`` (default: as
    ``progress``) prints on stderr that the kernels are compiling when that takes over 2 s.

    A run that fails part-way (divergence, NaN) still writes everything it computed, with
    ``metrics["error"]`` set, and the :class:`RunResult` carries the error message.
    """
    experiment = build_experiment(config, measure, duration, safety, escape, lookahead=lookahead, barriers=barriers)
    if out_dir is not None:  # after the build: a config that does not build leaves no folder behind
        check_writable(Path(out_dir))
    notices = progress if notices is None else notices
    if notices:
        for warning in experiment.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    notice = threading.Timer(2.0, lambda: print(
        "compiling the control kernels (the first run only; cached on disk afterwards) ...", file=sys.stderr,
        flush=True))
    if notices:
        notice.start()
    try:  # compile the kernels outside the timed run, so wall_time_s and the real-time factor are the run's
        compile_s = experiment.simulator.warm_up(experiment.q0, experiment.v0)
    except Exception:  # noqa: BLE001 - the run below meets the same failure and keeps its partial log
        compile_s = 0.0
    finally:
        notice.cancel()
    if notices and compile_s > 2.0:
        print(f"compiled the control kernels in {compile_s:.1f} s", file=sys.stderr)
    bar = None
    callback = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=int(round(experiment.duration / experiment.simulator.dt)), unit="step",
                   desc=f"{config.name} [{experiment.measure}]", leave=False)

        def callback(k: int, n: int) -> None:
            if k % 50 == 0 or k == n:
                bar.update(k - bar.n)

    error = None
    start = time.perf_counter()
    try:
        log = experiment.simulator.run(experiment.q0, experiment.v0, experiment.duration, progress=callback)
    except SimulationDiverged as exc:
        if exc.log is None:
            raise
        log, error = cast(SimulationLog, exc.log), str(exc)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    clearance = clearance_series(experiment.robot, experiment.ellipsoids, experiment.obstacles, log)
    metrics = compute_metrics(experiment.robot, experiment.controller.torque_limits, log, clearance,
                              wall_time_s=log.wall_time_s or wall, self_pairs=self_collision_pairs(experiment),
                              path_end_s=float(experiment.trajectory.duration), obstacle_names=experiment.obstacles.names)
    if experiment.warnings:
        metrics["warnings"] = list(experiment.warnings)
    metrics["measure"] = experiment.measure
    metrics["safety"] = experiment.safety is not None
    metrics["safety_priority"] = experiment.safety.settings.priority if experiment.safety is not None else None
    metrics["escape_check"] = escape
    metrics["robot"] = experiment.robot.name
    metrics["config"] = config.name
    metrics["error"] = error
    result = RunResult(log, metrics, clearance, Path(out_dir) if out_dir is not None else None, error)
    if out_dir is not None:
        write_outputs(result, experiment, plots=config.outputs.plots if plots is None else plots,
                      playback=config.outputs.playback if playback is None else playback)
    return result


def resolved_config_dict(experiment: Experiment) -> dict:
    """The config as run (measure and duration overrides applied), with absolute paths."""
    config = experiment.config
    data = config.model_dump(mode="json")
    if data["robot"].get("urdf"):
        data["robot"]["urdf"] = str(config.resolve(data["robot"]["urdf"]))
    if data["ellipsoids"].get("file"):
        data["ellipsoids"]["file"] = str(config.resolve(data["ellipsoids"]["file"]))
    data["controller"]["measure"] = experiment.measure
    data["controller"]["safety"]["enabled"] = experiment.safety is not None
    data["simulation"]["duration"] = experiment.duration
    return data


#: Every file :func:`write_outputs` can write. A run into a folder that holds an earlier run's first
#: removes these, so no plot or playback of another run is left beside its results.
RUN_OUTPUT_FILES = ("trajectory.npz", "metrics.json", "config.yaml", "paths.png", "torques.png",
                    "joint_velocities.png", "torque_norm.png", "clearance.png", "playback.html")


def write_outputs(result: RunResult, experiment: Experiment, plots: bool, playback: bool) -> None:
    out = result.out_dir
    assert out is not None
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_OUTPUT_FILES:
        (out / name).unlink(missing_ok=True)
    save_log(out / "trajectory.npz", result.log, experiment, result.clearance)
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=2))
    (out / "config.yaml").write_text(yaml.safe_dump(resolved_config_dict(experiment), sort_keys=False))
    result.files += [out / "trajectory.npz", out / "metrics.json", out / "config.yaml"]
    if plots and result.log.steps > 1:
        from ..viz.plots import plot_run

        result.files += plot_run(out, experiment, result)
    if playback and result.log.steps > 0:
        from ..viz.playback import write_playback

        path = out / "playback.html"
        write_playback(path, experiment.robot, experiment.ellipsoids, result.log, experiment.obstacles,
                       fps=experiment.config.outputs.playback_fps,
                       geometry=experiment.config.outputs.playback_geometry,
                       regions=experiment.regions())
        result.files.append(path)
