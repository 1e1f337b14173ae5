"""A look-ahead around the safety filter: hand over to the escape policy before a trap closes.

Not in the paper. The safety filter (:mod:`collidability.control.safety`) looks one control step
ahead: it keeps a clearance row as long as some torque keeps it now. It cannot see a pose from
which, later, no torque will: in study 2's Panda ``crossing`` scenes the nominal law led the arm,
within every limit, to states from which even holding still under the filter collided, 0.4 to
1.8 s before the impact (``docs/study2.md``). The supervisor here looks that far.

**The backup policy** is the escape check's: :class:`HoldController` (gravity and Coriolis
compensated, joint damping) under the same safety filter with no task rows. While the nominal
law runs, the supervisor predicts what the backup would do if it took over now: it simulates the
backup from the current ``(q, v)`` over ``horizon`` seconds, with the arm's own model and
integrator at ``prediction_dt`` (8 ms by default, coarser than a 1-2 ms control period, so the
prediction approximates the backup), and the obstacles in uniform motion from their current
positions and velocities (their accelerations are not extrapolated). The prediction's figure is
the least signed distance between a moving link's ellipsoid and a moving obstacle (a sphere, a
box or a capsule; the boxes and capsules by the proximity pass) along it (the fixed base is left
out: no policy moves it), sampled every :data:`SAMPLE_PERIOD`.
Obstacles slower than :data:`MOVING_SPEED` are in the prediction (its filter avoids them) but not
in its figure, and with no moving obstacle there is no prediction: a static obstacle cannot
close in on an arm that holds still, and the filter's barrier already brakes the arm's approach
to it. Counting them would hold the arm beside static clutter for good (in study 2's
``static_clutter`` family, the first version of the supervisor, which counted them, doubled the
Panda's stuck runs and avoided no collision).

**The switch** (hysteresis on that figure):

- nominal -> backup when the predicted clearance is below ``switch_clearance`` but not negative:
  the backup takes over at the step the prediction started from and, as far as the prediction
  holds, keeps that clearance over the horizon. A negative prediction means the backup collides
  too, so it would not help, and the nominal law (under the filter) keeps running;
- backup -> nominal when it is at least ``resume_clearance``; the nominal law then starts afresh
  (its ``gdot`` history reset).

A check costs up to one simulated horizon, so checks are rationed: in nominal mode at most one
per ``check_period``, and only when the filter intervened at some step since the last check
(where it does not, nothing is near enough to matter); in backup mode one per
``resume_check_period``. A prediction stops early once its clearance settles the decision (below
0 in nominal mode, below ``resume_clearance`` in backup mode); once the predicted arm is at rest (every joint below :data:`REST_SPEED`) and every
link-obstacle distance grew over the last sample (the distance from a fixed convex set to a point
in uniform motion is convex in time, so it grows from then on; the arm's residual drift below
that speed is neglected); or once every obstacle is outside the arm's reach and moving away
from its base (:func:`collidability.proximity.reach_radius` bounds the reach from above).

**Where the prediction runs.** Whole, in the step where it is due (the default); spread over the
following control steps (``spread_steps``); or beside the loop in a worker process
(``concurrent``, :class:`~collidability.control.prediction_worker.PredictionWorker`), its
decision applied exactly one period after its check (:class:`LookaheadSettings` says how each
times its decision).

What it does not guarantee: the prediction starts from the state of the check, and the nominal
law runs between checks (at most ``check_period``), so a trap that closes faster than that is
missed, and one from which even the backup collides is left to the filter alone; obstacles that
turn, speed up or appear are not foreseen; and the backup holds the arm while its predicted
clearance stays below ``resume_clearance``, which can last as long as the scene (``stuck`` in
the study's terms). ``tests/test_lookahead.py`` checks the prediction
against a run of the escape check and the switch on study-2 scenes.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Generator, Sequence

import numpy as np

from ..errors import SimulationDiverged
from ..geometry._primitive_kernel import PRIMITIVE_ITERATIONS
from ..geometry.distance import NEWTON_ITERATIONS
from ..geometry.ellipsoid import Ellipsoid
from ..measures._min_distance_kernel import distances_along, primitive_distances_along
from ..measures.base import SceneSample
from ..measures.min_distance import MinDistanceMeasure
from ..obstacles import HalfSpace, HalfSpaceBlock, Obstacle, PrimitiveBlock, Scene, SphereObstacle, UniformMotion
from ..obstacles.scene import ObstacleSample, primitive_obstacles
from ..proximity import reach_radius
from ..robot import Robot
from ..state import RobotState
from .barriers import Barrier
from .hold import HoldController
from .lookahead_settings import BACKUP, NOMINAL, LookaheadSettings
from .prediction_worker import PredictionWorker
from .safety import SafetyFilter, SafetySettings
from .trajectories import Trajectory


def _finish(prediction: Generator[None, None, float]) -> float:
    """Run a prediction generator to its end; its clearance [m]."""
    while True:
        try:
            next(prediction)
        except StopIteration as ended:
            return float(ended.value)
SAMPLE_PERIOD = 0.01  # [s] the prediction's clearance is read at this spacing (and at its last step)
CHUNK_PERIOD = 0.25  # [s] the prediction runs in pieces of this length, to stop early
REST_SPEED = 1e-3  # [rad/s] below this on every joint the prediction's arm counts as at rest
MOVING_SPEED = 1e-3  # [m/s] obstacles slower than this are left to the filter (module docstring)


def auto_spread_steps(horizon_steps: int, check_period: float, dt: float) -> int:
    """``spread_steps: auto``: the fewest prediction steps per control step that finish a whole
    prediction (``horizon_steps``) within one check period of control steps."""
    period_steps = max(1, int(math.floor(check_period / dt + 1e-9)))
    return max(1, int(math.ceil(horizon_steps / period_steps)))


class LookaheadSupervisor:
    """Chooses, each control step, between the nominal law and the backup (module docstring).

    Build it once per robot, filter and control period; :class:`ReactiveController` calls
    :meth:`before_step` and :meth:`note_filter` around each step, and runs the backup while
    :attr:`mode` is ``"backup"``. State kept between calls, cleared by :meth:`reset`: the mode,
    whether the filter intervened since the last check, and when the next check is due.

    Args:
        robot: the arm.
        ellipsoids: the filter's link ellipsoids.
        safety_settings: the filter's settings (the backup runs under a filter built from them).
        dt: control period [s].
        integrator: the simulator's (``rk4`` or ``euler``).
        trajectory: the desired path (the backup ignores it; the prediction's log reads it).
        settings: :class:`LookaheadSettings`.
        reference_qs: as :class:`SafetyFilter`'s.
        torque_limits: as :class:`SafetyFilter`'s.
        barriers: a user's barriers for the prediction's filter (new instances: a barrier is bound
            to one filter), e.g. the workspace box's :class:`~collidability.control.barriers.PointBounds`;
            none by default (the built-in rows only). ``build_experiment`` gives it the config's
            ``controller.safety.workspace``.

    Attributes:
        backup: the backup's :class:`HoldController`.
        spread_steps: the prediction's steps per control step (``settings.spread_steps``, with
            ``auto`` resolved by :func:`auto_spread_steps`), or ``None``: a prediction runs whole.
        checks, switches, resumes: counts since :meth:`reset`; ``prediction_time_s`` their cost;
        failed_predictions: predictions whose run failed (diverged, NaN); they count as ``-inf``
            (the backup cannot be trusted: no hand-over to it, no resume from it);
        last_clearance: the last prediction's least clearance [m] (``inf`` before any).
        prediction_filter: the :class:`SafetyFilter` the predicted backup runs under.
    """

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], safety_settings: SafetySettings,
                 dt: float, integrator: str, trajectory: Trajectory, settings: LookaheadSettings | None = None,
                 reference_qs: tuple = (), torque_limits: np.ndarray | None = None,
                 barriers: Sequence[Barrier] = ()) -> None:
        from ..simulation import Simulator

        self.settings = settings = settings or LookaheadSettings()
        self.robot = robot
        self.prediction_dt = float(dt if settings.prediction_dt is None else max(settings.prediction_dt, dt))
        limits = robot.torque_limits if torque_limits is None else torque_limits
        self.backup = HoldController(robot, settings.hold_damping, limits)
        backup_filter = SafetyFilter(robot, ellipsoids, safety_settings, self.prediction_dt, reference_qs, limits,
                                     barriers=barriers)
        self.prediction_filter = backup_filter
        self._links = [backup_filter.links.names[i] for i in backup_filter.constants.moving]
        self._distances = MinDistanceMeasure(robot, ellipsoids, links=self._links, geometry="ellipsoid") \
            if self._links else None
        self._link_joints = self._distances.links.joint_ids.astype(np.int64) if self._distances is not None \
            else np.zeros(0, np.int64)
        moving = backup_filter.constants.moving
        links = backup_filter.links
        self._reach = reach_radius(robot, links.joint_ids[moving], links.center_joint[moving], links.radii[moving])
        self._base = np.zeros(3)  # the base origin: the world frame's (the model's root joint)
        self._state = RobotState(robot)
        self._prediction_simulator = Simulator(robot, self.backup, trajectory, Scene([]), self.prediction_dt,
                                               integrator, safety=backup_filter)
        self._sample_every = max(1, int(round(SAMPLE_PERIOD / self.prediction_dt)))
        self._chunk_steps = max(1, int(round(CHUNK_PERIOD / self.prediction_dt)))
        self._horizon_steps = max(1, int(round(settings.horizon / self.prediction_dt)))
        self.spread_steps = settings.spread_steps if settings.spread_steps != "auto" else \
            auto_spread_steps(self._horizon_steps, settings.check_period, dt)
        self._worker: PredictionWorker | None = None  # concurrent: forked at the first check
        self._decision_time = np.inf  # concurrent: when the prediction out applies
        self.reset()

    def reset(self) -> None:
        """Nominal mode, no check pending (a prediction out in the worker is answered and dropped)."""
        if self._worker is not None and self._worker.pending:
            self._worker.result()
        self._decision_time = np.inf
        self.mode = NOMINAL
        self._armed = False
        self._next_check = -np.inf
        self._pending: Generator[None, None, float] | None = None  # a spread prediction under way
        self._last_call: float | None = None  # the time before_step last ran a check or a slice at
        self.checks = self.switches = self.resumes = self.failed_predictions = 0
        self.prediction_time_s = 0.0
        self.last_clearance = np.inf

    def warm_up(self, q: np.ndarray, v: np.ndarray, obstacles: ObstacleSample | None = None) -> None:
        """Compile (or load from numba's disk cache) what a prediction runs, by a one-step
        prediction from ``(q, v)`` with a far sphere, so that the first real check does not pay
        for it inside a control step; then :meth:`reset`, and with ``concurrent`` fork the
        worker, and with ``obstacles`` (the scene's sample at the start) hand it one prediction
        of them, so that the first check's step does not pay for the hand-over's first use (about
        0.3 ms on the Panda crossing scene, where later hand-overs take 0.03-0.1 ms; most likely
        the first pickling of each block type and the first writes after the fork).
        ``load_controller`` calls it."""
        far = np.array([[1e3, 1e3, 1e3]])
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        _finish(self._prediction(q, v, far, np.array([[0.0, 0.0, 1.0]]), np.array([0.05]), -np.inf, 1))
        if self._distances is not None:
            self._sampled_distances(q[None], far[None], np.array([0.05]))
        self.reset()
        if self.settings.concurrent:  # fork now, with the kernels compiled, not inside the first check
            worker = self._start_worker()
            if obstacles is not None and worker.kind == "process":  # (inline hands nothing over)
                worker.submit(self._worker_arguments(q, v, obstacles, self._settled_below()))
                worker.result()

    def check_due(self, t: float) -> bool:
        """Whether :meth:`before_step` at time ``t`` [s] runs (part of) a prediction, or (concurrent)
        applies or sends one."""
        if self._worker is not None and self._worker.pending:
            return t >= self._decision_time - 1e-9
        return self._pending is not None or ((self.mode == BACKUP or self._armed) and t >= self._next_check - 1e-9)

    def pending_check_time(self) -> float | None:
        """When the next prediction will run if steps reach it (``None``: none is pending; a
        time already reached while a spread prediction is under way: it advances every step;
        concurrent, with a prediction out: when its decision applies)."""
        if self._worker is not None and self._worker.pending:
            return self._decision_time
        if self._pending is not None:
            return -1.0
        return max(self._next_check, -1.0) if (self.mode == BACKUP or self._armed) else None

    def close(self) -> None:
        """Stop the concurrent prediction's worker process, if one runs (a later check forks a new one)."""
        if self._worker is not None:
            self._worker.close()
            self._worker = None
            self._decision_time = np.inf

    def note_filter(self, intervened: bool) -> None:
        """After each step: whether the filter changed the nominal torque (arms the next check)."""
        self._armed = self._armed or bool(intervened)

    def before_step(self, t: float, q: np.ndarray, v: np.ndarray, scene: SceneSample) -> str | None:
        """At the start of the step at ``t`` [s] from ``(q, v)``: predict if a check is due (or
        advance a spread prediction), and switch where a prediction ends. Returns ``"switched"``
        (to the backup), ``"resumed"`` (the nominal law, to be reset) or ``None``. Calling it
        twice at the same ``t`` checks once."""
        if not self.check_due(t) or t == self._last_call:
            return None
        self._last_call = t
        if self.settings.concurrent:
            return self._concurrent_step(t, q, v, scene)
        if self._pending is None:
            self._armed = False
            settled = self._settled_below()
            spread = self.spread_steps
            if spread is None:
                return self._decide(t, self.predicted_clearance(q, v, scene.spheres.positions,
                                                                scene.spheres.velocities, scene.spheres.radii,
                                                                settled, scene.half_spaces, scene.primitives))
            self._pending = self._prediction(q, v, scene.spheres.positions, scene.spheres.velocities,
                                             scene.spheres.radii, settled, spread, scene.half_spaces,
                                             scene.primitives)
        try:
            next(self._pending)
            return None
        except StopIteration as ended:
            self._pending = None
            return self._decide(t, float(ended.value))

    def _concurrent_step(self, t: float, q: np.ndarray, v: np.ndarray, scene: SceneSample) -> str | None:
        """``concurrent``: apply the prediction out if its period has passed, then send the next one
        if a check is due (:class:`LookaheadSettings`)."""
        change = None
        worker = self._worker
        if worker is not None and worker.pending:
            clearance, elapsed, failed = worker.result()  # waits only if the worker is late
            self.checks += 1
            self.prediction_time_s += elapsed
            self.failed_predictions += int(failed)
            self.last_clearance = clearance
            change = self._decide(t, clearance)
            self._next_check = t  # the next prediction leaves now, if one is due
        if (self.mode == BACKUP or self._armed) and t >= self._next_check - 1e-9:
            self._armed = False
            self._start_worker().submit(self._worker_arguments(q, v, scene, self._settled_below()))
            self._decision_time = t + self._check_period()
        return change

    @staticmethod
    def _worker_arguments(q: np.ndarray, v: np.ndarray, scene: ObstacleSample | SceneSample, settled: float) -> tuple:
        """:meth:`predicted_clearance`'s arguments for the worker (copied on their way to its process,
        or predicted at once, inline); the half-space and primitive blocks go only when they hold shapes."""
        s, planes, boxes = scene.spheres, scene.half_spaces, scene.primitives
        return (np.asarray(q, dtype=float), np.asarray(v, dtype=float), s.positions, s.velocities, s.radii, settled,
                planes if len(planes.offsets) else None, boxes if len(boxes.indices) else None)

    def _start_worker(self) -> PredictionWorker:
        """The concurrent predictions' worker, forked on first use."""
        if self._worker is None:
            self._worker = PredictionWorker(self)
            if self._worker.kind == "process":  # (the inline one holds this supervisor)
                weakref.finalize(self, self._worker.close)
        return self._worker

    def _decide(self, t: float, clearance: float) -> str | None:
        """The switch on a prediction's ``clearance`` [m] at time ``t`` (module docstring)."""
        change = None
        if self.mode == NOMINAL and 0.0 <= clearance < self.settings.switch_clearance:
            self.mode, change = BACKUP, "switched"
            self.switches += 1
        elif self.mode == BACKUP and clearance >= self.settings.resume_clearance:
            self.mode, change = NOMINAL, "resumed"
            self.resumes += 1
        self._next_check = t + self._check_period()
        return change

    def _check_period(self) -> float:
        """The period between checks in the current mode [s]."""
        s = self.settings
        return s.resume_check_period if self.mode == BACKUP else s.check_period

    def _settled_below(self) -> float:
        """A prediction may stop once its clearance is below this [m]: the decision is made then."""
        return 0.0 if self.mode == NOMINAL else self.settings.resume_clearance

    def predicted_clearance(self, q: np.ndarray, v: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                            radii: np.ndarray, stop_below: float = -np.inf,
                            half_spaces: HalfSpaceBlock | None = None,
                            primitives: PrimitiveBlock | None = None) -> float:
        """The least ellipsoid-sphere distance [m] of the moving links along the backup's run from
        ``(q, v)`` over the horizon, with the obstacles (K, 3) in uniform motion (module docstring).
        ``inf`` without moving links or obstacles. Stops early once it is below ``stop_below`` [m]
        (the value returned is then below it, not the least), or as the module docstring says.
        ``half_spaces`` (a floor, a wall) and ``primitives`` (boxes, capsules) are in the backup's
        run, translating as they do now: its filter keeps the arm off them. The clearance is the
        moving spheres' and the moving boxes' and capsules' (static shapes and half-spaces are the
        filter's, as static spheres are)."""
        return _finish(self._prediction(q, v, positions, velocities, radii, stop_below, self._chunk_steps,
                                        half_spaces, primitives))

    def _prediction(self, q: np.ndarray, v: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                    radii: np.ndarray, stop_below: float, chunk_steps: int,
                    half_spaces: HalfSpaceBlock | None = None,
                    primitives: PrimitiveBlock | None = None) -> Generator[None, None, float]:
        """:meth:`predicted_clearance` as a generator that yields after each ``chunk_steps`` of the
        prediction's steps and returns the clearance."""
        self.checks += 1
        positions = np.array(positions, dtype=float)
        velocities = np.array(velocities, dtype=float)
        radii = np.array(radii, dtype=float)
        least = np.inf
        moving = np.einsum("ij,ij->i", velocities, velocities) > MOVING_SPEED ** 2
        boxes = [] if primitives is None else primitive_obstacles(primitives)
        box_velocities = np.zeros((0, 3)) if primitives is None else primitives.velocities
        box_spins = np.zeros((0, 3)) if primitives is None else primitives.angular_velocities
        box_reaches = np.zeros(0) if primitives is None else primitives.bounding
        box_speed = np.sqrt(np.einsum("ij,ij->i", box_velocities, box_velocities)) \
            + np.linalg.norm(box_spins, axis=1) * box_reaches  # a turning shape's points move too
        moving_boxes = box_speed > MOVING_SPEED
        box_scene = Scene([o for o, m in zip(boxes, moving_boxes) if m])  # the moving boxes, capsules and meshes
        box_reach = box_reaches[moving_boxes]
        if self._distances is None or not (moving.any() or moving_boxes.any()):  # nothing can close in on a held arm
            self.last_clearance = least
            return least
        start = time.perf_counter()
        sim = self._prediction_simulator
        planes = [] if half_spaces is None else [
            Obstacle(HalfSpace((n[0], n[1], n[2])), UniformMotion(n * b, u), f"half_space{k + 1}")
            for k, (n, b, u) in enumerate(zip(half_spaces.normals, half_spaces.offsets, half_spaces.velocities))]
        sim.obstacles = sim.reactive.obstacles = Scene(
            [SphereObstacle(float(r), UniformMotion(p, u)) for p, u, r in zip(positions, velocities, radii)]
            + planes + boxes)
        run = sim.run_slices(q, v, self._horizon_steps * self.prediction_dt, slice_steps=chunk_steps)
        read = 0  # the log's rows read so far
        previous = last = None  # the last two samples' distances
        try:
            while True:
                try:
                    log = next(run)
                    finished = False
                except StopIteration as ended:
                    log, finished = ended.value, True
                rows = log.steps
                samples = [k for k in range(read, rows) if k % self._sample_every == 0]
                if finished and rows - 1 not in samples:
                    samples.append(rows - 1)
                if samples:  # the obstacles in uniform motion, as the run samples them
                    times = np.array(samples) * self.prediction_dt
                    centers = positions[None] + velocities[None] * times[:, None, None]
                    spheres = self._sampled_distances(log.q[samples], centers, radii)[:, :, moving]
                    shapes = self._shape_distances(log.q[samples], times, box_scene)
                    for pairs in np.concatenate([spheres, shapes], axis=2):
                        previous, last = last, pairs
                        least = min(least, float(last.min()))
                read = rows
                if finished or least < stop_below:
                    break
                if previous is not None and last is not None and np.abs(log.dq[rows - 1]).max() < REST_SPEED \
                        and np.all(last > previous):
                    break  # at rest, every pair receding: the distances only grow from here (module docstring)
                t_now = (rows - 1) * self.prediction_dt
                now = box_scene.sample(t_now).primitives
                if self._gone(np.concatenate([positions[moving] + velocities[moving] * t_now, now.positions]),
                              np.concatenate([velocities[moving], now.velocities]),
                              np.concatenate([radii[moving], box_reach])):
                    break
                self.prediction_time_s += time.perf_counter() - start
                yield
                start = time.perf_counter()
        except SimulationDiverged:  # the backup's own run failed: it cannot be trusted
            self.failed_predictions += 1
            least = -np.inf
        finally:
            run.close()
        self.prediction_time_s += time.perf_counter() - start
        self.last_clearance = least
        return least

    def _sampled_distances(self, qs: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(S, L, K) moving-link ellipsoid to obstacle-sphere distances at the configurations ``qs``
        (S, nq) with the spheres at ``centers`` (S, K, 3) [m]: one compiled call
        (:func:`collidability.measures._min_distance_kernel.distances_along`), or
        :meth:`_pair_distances` per pose where it leaves a pair to coal (or without a chain)."""
        assert self._distances is not None
        links, chain = self._distances.links, self._state.chain
        out = np.empty((len(qs), len(links), len(radii)))
        if chain is not None and distances_along(
                chain.model_int, chain.model_float, chain.work, np.ascontiguousarray(qs, dtype=float),
                self._link_joints, links.center_joint, links.rotation_joint, links.radii,
                np.ascontiguousarray(centers, dtype=float), np.ascontiguousarray(radii, dtype=float),
                NEWTON_ITERATIONS, out):
            return out
        for s in range(len(qs)):
            out[s] = self._pair_distances(qs[s], centers[s], radii)
        return out

    def _shape_distances(self, qs: np.ndarray, times: np.ndarray, shapes: Scene) -> np.ndarray:
        """(S, L, K_p) moving-link ellipsoid to box, capsule and mesh distances [m] at the
        configurations ``qs`` (S, nq), the ``shapes`` (in uniform motion, all primitives) sampled
        at ``times`` (S,): one compiled call
        (:func:`collidability.measures._min_distance_kernel.primitive_distances_along`), or the
        proximity pass per pose where a pair penetrates (coal's depth), or without a chain."""
        assert self._distances is not None
        links, chain = self._distances.links, self._state.chain
        out = np.empty((len(qs), len(links), len(shapes)))
        if not len(shapes):
            return out
        block = shapes.sample_grid(np.asarray(times, dtype=float)).primitives
        if chain is not None and primitive_distances_along(
                chain.model_int, chain.model_float, chain.work, np.ascontiguousarray(qs, dtype=float),
                self._link_joints, links.center_joint, links.rotation_joint, links.radii,
                self._link_joints, block.kinds, np.ascontiguousarray(block.sizes, dtype=float),
                np.ascontiguousarray(block.positions, dtype=float), np.ascontiguousarray(block.frames, dtype=float),
                PRIMITIVE_ITERATIONS, out):
            return out
        return self._shape_distances_per_pose(qs, times, shapes)

    def _shape_distances_per_pose(self, qs: np.ndarray, times: np.ndarray, shapes: Scene) -> np.ndarray:
        """:meth:`_shape_distances` by the proximity pass, pose by pose (a penetrating pair: coal's depth)."""
        assert self._distances is not None
        out = np.empty((len(qs), len(self._distances.links), len(shapes)))
        for s, (q, t) in enumerate(zip(qs, times)):
            self._state.place(q)
            scene = SceneSample.trusted(float(t), shapes.sample(float(t)), np.zeros(self.robot.task_dim))
            out[s] = self._distances.compute_distances(self._state, scene)
        return out

    def _pair_distances(self, q: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(L, K) moving-link ellipsoid to obstacle-sphere signed distances at ``q`` [m]."""
        self._state.place(q)
        zeros = np.zeros_like(centers)
        scene = SceneSample.of_spheres(0.0, centers, zeros, radii, np.zeros(self.robot.task_dim))
        assert self._distances is not None
        return self._distances.compute_distances(self._state, scene)

    def _gone(self, positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray) -> bool:
        """Every obstacle given (the moving ones) outside the reach (with its radius) and not
        approaching the base."""
        rel = positions - self._base
        far = np.linalg.norm(rel, axis=1) > self._reach + radii
        leaving = np.einsum("ij,ij->i", rel, velocities) >= 0.0
        return bool(np.all(far & leaving))
