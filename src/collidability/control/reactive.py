"""The controller for any loop: joint state in, torque out, one step of the law (and the filter).

:class:`ReactiveController` is what :class:`collidability.simulation.Simulator` runs each step, so a
user's own loop (MuJoCo, a robot driver, ROS 2) and the bundled simulator share one code path:
state update, desired sample, obstacle sample, the paper's law, then the optional safety filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..errors import CollidabilityError, InvalidState
from ..measures.base import SceneSample
from ..obstacles import Obstacle, ObstacleSample, Scene
from ..obstacles.point_cloud import CloudCover, check_points, nearest_spheres
from ..obstacles.scene import with_spheres
from ..proximity import LinkEllipsoids, reach_radius
from ..robot import Robot
from ..state import RobotState
from .hold import HoldController
from .lookahead_settings import BACKUP
from .redundancy import RedundancyController, StepRecord
from .safety import ROW_KINDS, SafetyFilter, SafetyRecord
from .trajectories import Trajectory

if TYPE_CHECKING:
    from ..compiled_loop import CompiledStep
    from .lookahead import LookaheadSupervisor


class ReactiveController:
    """One control step at a time: ``tau = ctrl.compute(t, q, v)``.

    Args:
        robot: the arm.
        controller: the paper's law (:class:`RedundancyController`) or :class:`HoldController`.
        trajectory: the desired end-effector path.
        obstacles: the :class:`~collidability.obstacles.Scene` (obstacles with motion models);
            :meth:`set_obstacles` replaces its sample by live measurements.
        safety: an optional :class:`SafetyFilter` applied after the controller.
        state: the :class:`RobotState` to update (a new one by default).
        lookahead: an optional :class:`LookaheadSupervisor` (with ``safety``): while its mode is
            ``"backup"``, its hold controller runs under the filter in place of ``controller``.
        compiled: ``False`` makes :meth:`compute` take the Python path (below).

    State kept between calls, cleared by :meth:`reset`: the controller's ``g`` history (its
    ``gdot`` is a difference over the control period), the filter's QP warm start and the
    look-ahead's mode. Live
    obstacles set by :meth:`set_obstacles` stay until set again or cleared with
    ``set_obstacles(None)``.

    After each :meth:`compute`: ``last_step`` is the controller's :class:`StepRecord`,
    ``last_safety`` the filter's :class:`SafetyRecord` (``None`` without a filter), ``last_state``
    the updated :class:`RobotState`, ``last_desired_position`` and ``last_obstacle_poses``
    ((K, 7) ``[x, y, z, qx, qy, qz, qw]``) what the step used (owned by this object; copy what you keep).

    :meth:`compute` runs the simulator's compiled step
    (:class:`collidability.compiled_loop.CompiledStep`) wherever it covers this controller, the
    safety filter's whole step included (its rows, QP and record,
    :func:`collidability.control._filter_kernel.filter_step`; in Python only with a reference
    solver, ``quadprog`` or ``proxsuite``, or where two link ellipsoids overlap); ``compiled_reason``
    says why it does not (``None``: it does), and ``compiled=False`` asks for the Python path.
    :meth:`step` is the per-step Python path, the reference, with its records.
    """

    def __init__(self, robot: Robot, controller: RedundancyController | HoldController, trajectory: Trajectory,
                 obstacles: Scene | None = None, safety: SafetyFilter | None = None,
                 state: RobotState | None = None, lookahead: LookaheadSupervisor | None = None,
                 compiled: bool = True) -> None:
        if lookahead is not None and safety is None:
            raise CollidabilityError("ReactiveController: the look-ahead supervisor needs the safety filter "
                                     "(its backup runs under it); pass safety= too")
        self.robot = robot
        self.lookahead = lookahead
        self.controller = controller
        self.trajectory = trajectory
        self.obstacles = obstacles if obstacles is not None else Scene([])
        self.safety = safety
        self.state = state or RobotState(robot)
        self._live: ObstacleSample | None = None
        self._live_scene: Scene | None = None  # set_shapes' obstacles, under their own motions
        self._cloud: tuple | None = None  # set_point_cloud's state, reach and covers (per voxel and within), made on first use
        self._last_step: StepRecord | None = None
        self._last_safety: SafetyRecord | None = None
        self.last_state: RobotState | None = None
        self.compiled = compiled
        self.compiled_reason: str | None = None
        self._compiled: tuple[tuple, CompiledStep | None] | None = None  # (owners it was built for, the step)
        self._records_from: CompiledStep | None = None  # records still to read from its log row
        self.last_desired_position = np.zeros(3)
        self.last_obstacle_poses = np.zeros((len(self.obstacles), 7))

    @property
    def obstacles(self) -> Scene:
        """The construction's scene (its motion models); setting it replaces them."""
        return self._scene

    @obstacles.setter
    def obstacles(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise CollidabilityError(f"ReactiveController.obstacles must be a Scene, got {type(scene).__name__}")
        self._scene = scene
        if getattr(self, "_live", None) is None and getattr(self, "_live_scene", None) is None:
            self.last_obstacle_poses = np.zeros((len(scene), 7))

    @classmethod
    def from_config(cls, *args, **kwargs) -> ReactiveController:
        """Moved: ``collidability.load_controller(config, measure=None, safety=None)`` builds the
        controller a config describes (the experiment layer builds it; the control layer does not
        import it). Raises :class:`CollidabilityError` saying so."""
        raise CollidabilityError("ReactiveController.from_config moved to collidability.load_controller(config, "
                                 "measure=None, safety=None), with the same arguments")

    @property
    def last_step(self) -> StepRecord | None:
        """The controller's record of the last step (read from the compiled step's row on demand)."""
        self._read_records()
        return self._last_step

    @property
    def last_safety(self) -> SafetyRecord | None:
        """The filter's record of the last step (``None`` without a filter)."""
        self._read_records()
        return self._last_safety

    def _read_records(self) -> None:
        if self._records_from is not None:
            self._last_step, self._last_safety = self._records_from.last_records()
            self._records_from = None

    def compiled_step(self) -> CompiledStep | None:
        """The compiled step for the current owners (made on first use, again when one is replaced),
        or ``None`` with ``compiled_reason`` set."""
        made = self._compiled
        if made is not None:
            controller, safety, lookahead, state, trajectory = made[0]
            if controller is self.controller and safety is self.safety and lookahead is self.lookahead \
                    and state is self.state and trajectory is self.trajectory:
                return made[1]
        from ..compiled_loop import CompiledStep, step_unsupported_reason  # the kernels' layer

        owners = (self.controller, self.safety, self.lookahead, self.state, self.trajectory)
        self.compiled_reason = step_unsupported_reason(self)
        self._compiled = (owners, CompiledStep(self) if self.compiled_reason is None else None)
        return self._compiled[1]

    def reset(self) -> None:
        """Forget the controller's g history, the filter's warm start (proxsuite's) and the
        look-ahead's mode and pending prediction."""
        if self._compiled is not None and self._compiled[1] is not None:
            self._compiled[1].reset()
        self.controller.reset()
        if self.safety is not None:
            self.safety.reset()
        if self.lookahead is not None:
            self.lookahead.reset()

    @property
    def row_kinds(self) -> tuple[str, ...]:
        """The filter's row kinds (:attr:`SafetyFilter.row_kinds`), the built-in ones without a filter."""
        return self.safety.row_kinds if self.safety is not None else ROW_KINDS

    @property
    def live_obstacles(self) -> ObstacleSample | None:
        """The live obstacles of :meth:`set_obstacles`, as the scene's sample form (world frame);
        ``None`` while the construction's motion models run."""
        return self._live

    def set_shapes(self, obstacles: Scene | Sequence[Obstacle] | None) -> None:
        """Live obstacles of any shape, e.g. a perception system's tracked boxes and capsules,
        used from the next :meth:`compute` on. They replace the whole scene, the spheres of
        :meth:`set_obstacles` included; each moves under its own motion until the next call (a
        ``UniformMotion`` from the measured pose and velocity with ``t0`` the measurement time
        extrapolates between camera frames). ``None`` goes back to the construction's scene.

        Call it at the perception's rate, not the control rate: it builds a
        :class:`~collidability.obstacles.Scene` (and the compiled step makes its buffers once
        per new set of shape counts)."""
        if obstacles is None:
            self._live_scene = None
            self.last_obstacle_poses = np.zeros((len(self.obstacles), 7))
            return
        scene = obstacles if isinstance(obstacles, Scene) else Scene(list(obstacles))
        self._live, self._live_scene = None, scene
        self.last_obstacle_poses = np.zeros((len(scene), 7))

    def set_point_cloud(self, points: npt.ArrayLike | None, q: npt.ArrayLike | None = None, voxel: float = 0.03,
                        self_margin: float = 0.03, within: float = 0.3, max_spheres: int = 48,
                        velocity: npt.ArrayLike | None = None) -> int:
        """A point cloud from a camera as live obstacles, from the next :meth:`compute` on, and the
        number of spheres it gave; ``None`` goes back to the construction's spheres. Like
        :meth:`set_obstacles`, they replace the scene's spheres; its other shapes stay.

        The cloud (N, 3), world frame [m], goes through the steps of
        :mod:`collidability.obstacles.point_cloud`, compiled (:class:`~collidability.obstacles.point_cloud.CloudCover`):
        cropped to the arm's reach, the points on the arm dropped (inside a link ellipsoid grown
        by ``self_margin`` [m], the links placed at ``q``, by default the last step's), covered
        by one sphere per ``voxel`` [m] (each point inside its sphere, so the filter's clearance
        to the spheres is a clearance to the points), and the spheres within ``within`` [m] of
        a moving link kept, the nearest ``max_spheres`` of them (the filter's rows enter within
        its ``activation_distance``, 0.3 m by default; a fixed base needs none). Call it at the
        camera's rate (``within`` should also cover how far a link travels between two clouds)
        and from the control thread, between steps. ``velocity`` (3,) [m/s]: the cloud's, if it
        moves as one; zero by default. ``benchmarks/bench_point_cloud.py`` times it.
        """
        if points is None:
            self._live = None
            self.last_obstacle_poses = np.zeros((len(self.obstacles), 7))
            return 0
        cloud = check_points(points, "set_point_cloud: points")
        if not (isinstance(max_spheres, int) and max_spheres >= 1):
            raise CollidabilityError(f"set_point_cloud: max_spheres must be a positive integer, got {max_spheres!r}")
        shift = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=float)
        if shift.shape != (3,) or not np.all(np.isfinite(shift)):
            raise CollidabilityError(f"set_point_cloud: velocity must be a finite 3-vector [m/s], got {velocity!r}")
        links = self._cloud_links()
        if self._cloud is None:
            self._cloud = (RobotState(self.robot), reach_radius(self.robot, links.joint_ids, links.center_joint,
                                                                links.radii), {})
        state, reach, covers = self._cloud
        state.place(self.state.q if q is None else q)
        centers, rotations = links.placed_at(state)
        base = state.joint_poses[1][:3, 3] if self.robot.model.njoints > 1 else np.zeros(3)
        key = (float(voxel), float(within))  # the cover's grid spans the crop: reach + within
        cover = covers.get(key)
        if cover is None or not np.allclose(cover.base, base):
            cover = covers[key] = CloudCover(base, reach + within, voxel)
        spheres, radii = cover.spheres(cloud, centers, rotations, links.radii, self_margin)
        moving = links.joint_ids != 0
        keep = nearest_spheres(spheres, radii, centers[moving], links.radii[moving].max(axis=1), within, max_spheres)
        spheres, radii = spheres[keep], radii[keep]
        self._use_live_spheres(ObstacleSample.spheres_only(spheres, np.tile(shift, (len(radii), 1)), radii,
                                                           np.zeros((len(radii), 3))))
        return len(radii)

    def _cloud_links(self) -> LinkEllipsoids:
        """The link ellipsoids a cloud is filtered against: the safety filter's, else the measure's."""
        if self.safety is not None:
            return self.safety.links
        for subtask in getattr(self.controller, "subtasks", []):
            links = getattr(subtask.measure, "links", None)
            if isinstance(links, LinkEllipsoids):
                return links
        raise CollidabilityError("set_point_cloud needs link ellipsoids: give the controller a safety filter or an "
                                 "obstacle measure (collidability or min_distance)")

    def set_obstacles(self, positions: npt.ArrayLike | None, velocities: npt.ArrayLike | None = None,
                      radii: npt.ArrayLike | None = None, accelerations: npt.ArrayLike | None = None) -> None:
        """Live sphere obstacles, e.g. from perception, used from the next :meth:`compute` on. They
        replace the scene's spheres; its other shapes (floors, walls) stay, under their motions.

        Args:
            positions: (K, 3) sphere centres in the world frame [m]; ``None`` goes back to the
                motion models given at construction.
            velocities: (K, 3) [m/s]; zero when not given.
            radii: (K,) or one radius [m]; the construction spheres' radii when K matches.
            accelerations: (K, 3) [m/s^2] for the filter's barriers; zero when not given.
        """
        if positions is None:
            self._live = None
            self.last_obstacle_poses = np.zeros((len(self.obstacles), 7))
            return
        p = np.asarray(positions, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise CollidabilityError(f"set_obstacles: positions must have shape (K, 3), got {p.shape}")
        K = len(p)

        def vectors(name: str, value) -> np.ndarray:
            out = np.zeros((K, 3)) if value is None else np.asarray(value, dtype=float)
            if out.shape != (K, 3):
                raise CollidabilityError(f"set_obstacles: {name} must have shape ({K}, 3) like positions, "
                                         f"got {out.shape}")
            return out

        v, a = vectors("velocities", velocities), vectors("accelerations", accelerations)
        if radii is None:
            if K != len(self.obstacles.radii):
                raise CollidabilityError(f"set_obstacles: give radii: {K} positions but {len(self.obstacles.radii)} "
                                         "sphere obstacles were configured")
            r = self.obstacles.radii.copy()
        else:
            r = np.broadcast_to(np.asarray(radii, dtype=float), (K,)).copy() if np.ndim(radii) == 0 \
                else np.asarray(radii, dtype=float)
            if r.shape != (K,):
                raise CollidabilityError(f"set_obstacles: radii must have shape ({K},) or be one number, "
                                         f"got {r.shape}")
        for name, value in (("positions", p), ("velocities", v), ("accelerations", a), ("radii", r)):
            if not np.all(np.isfinite(value)):
                raise CollidabilityError(f"set_obstacles: {name} has non-finite entries: {value.tolist()}")
        if np.any(r <= 0):
            raise CollidabilityError(f"set_obstacles: radii must be > 0 m, got {r.tolist()}")
        self._use_live_spheres(ObstacleSample.spheres_only(p.copy(), v.copy(), r, a.copy()))

    def _use_live_spheres(self, sample: ObstacleSample) -> None:
        """Live spheres in place of the scene's (its other shapes stay), from the next step on."""
        self._live_scene = None
        self._live = sample
        self.last_obstacle_poses = np.zeros((len(sample.spheres.radii) + len(self.obstacles)
                                             - len(self.obstacles.radii), 7))

    def _obstacles_at(self, t: float) -> ObstacleSample:
        """Every obstacle at ``t`` [s]: the live obstacles, or the scene's sample. Refuses a
        non-finite ``t``."""
        if not math.isfinite(t):
            raise InvalidState(f"ReactiveController: the time t must be a finite number of seconds, got {t}")
        if self._live_scene is not None:
            return self._live_scene.sample(t)
        if self._live is None:
            return self.obstacles.sample(t)
        if self.obstacles.kinds - {"sphere"}:  # the live spheres, and the scene's other shapes
            return with_spheres(self.obstacles.sample(t), self._live)
        return self._live

    def step(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> tuple[RobotState, StepRecord, SafetyRecord | None]:
        """One step with its records: ``(state, controller record, filter record or None)``."""
        obstacles = self._obstacles_at(t)
        state = self.state.update(q, v)
        desired = self.trajectory.sample(t)
        scene = SceneSample.trusted(t, obstacles, self.robot.task.desired_velocity(desired))  # checked where they entered
        controller = self.controller
        lookahead = self.lookahead
        if lookahead is not None:
            if lookahead.before_step(t, state.q, state.v, scene) == "resumed":
                controller.reset()  # the nominal law starts afresh (its gdot history)
            if lookahead.mode == BACKUP:
                controller = lookahead.backup
        rec = controller.compute(state, t, desired, scene)
        safety = None if self.safety is None else \
            self.safety.filter(state, scene, rec.tau, keep_task=controller.has_task)
        if lookahead is not None and safety is not None:
            lookahead.note_filter(safety.intervened)
        self.last_state, self._last_step, self._last_safety = state, rec, safety
        self._records_from = None
        self.last_desired_position = desired.position
        self.last_obstacle_poses[:] = obstacles.poses
        return state, rec, safety

    def compute(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """The joint torque (nv,) [N m] to apply from time ``t`` [s] at joint positions ``q`` (nq,)
        and velocities ``v`` (nv,); a new array the caller owns. Compiled where it can be (the
        class docstring); the same torque as :meth:`step`'s."""
        compiled = self.compiled_step() if self.compiled else None
        if compiled is None:
            _, rec, safety = self.step(t, q, v)
            return (rec.tau if safety is None else safety.tau).copy()
        obstacles = self._obstacles_at(t)
        tau, _, whole = compiled.compute(t, np.asarray(q, dtype=float), np.asarray(v, dtype=float), obstacles)
        if not whole:  # the Python path (step) kept its own records
            self.last_state = self.state
            self._records_from = compiled
            self.last_desired_position = compiled.desired_position
            self.last_obstacle_poses[:] = obstacles.poses
        return tau.copy()
