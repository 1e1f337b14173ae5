"""Forward-dynamics simulation of ``M thetaddot + N = tau`` (Eq. 40) under the controller."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Generator
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .control.hold import HoldController
from .control.lookahead_settings import BACKUP
from .control.reactive import ReactiveController
from .control.redundancy import RedundancyController
from .control.safety import SafetyFilter
from .control.trajectories import Trajectory
from .engines import Engine, make_engine
from .engines.integration import INTEGRATORS, forward_dynamics, integrate_step
from .errors import DIVERGENCE_SPEED, CollidabilityError, SimulationDiverged, check_finite
from .obstacles import Scene
from .robot import Robot
from .simulation_log import MAX_LOG_BYTES, SimulationLog
from .state import RobotState

if TYPE_CHECKING:
    from .control.lookahead import LookaheadSupervisor

__all__ = ["DIVERGENCE_SPEED", "INTEGRATORS", "MAX_LOG_BYTES", "SimulationLog", "Simulator", "forward_dynamics",
           "integrate_step", "joint_limit_events"]


class Simulator:
    """Runs the controller in closed loop on Pinocchio's forward dynamics.

    Each step is one :meth:`ReactiveController.step` (``self.reactive``, the object a user's own
    loop would run): one ``RobotState.update`` feeds the controller and all measures, then the
    optional safety filter; the torque is held over the step (zero-order hold) while the physics
    engine (``engine``: ``"pinocchio"``, the reference, ``"mujoco"``, or an :class:`Engine`)
    advances (q, v). ``lookahead`` (with ``safety``) adds the filter's look-ahead supervisor
    (:class:`collidability.control.lookahead.LookaheadSupervisor`).

    ``loop="auto"`` (the default) runs the whole loop in compiled code
    (:class:`collidability.compiled_loop.CompiledLoop`: the same steps, calling Python only
    where the safety filter acts)
    whenever :func:`collidability.compiled_loop.unsupported_reason` finds nothing it lacks, and
    the per-step Python path otherwise; ``"compiled"`` insists (an error names what is missing),
    ``"python"`` runs the Python path, the reference. The log's ``loop`` says which ran. The
    compiled loop leaves ``self.state`` at the run's last step, as the Python loop does, but not
    ``self.reactive``'s ``last_*`` records.

    Args:
        robot: the arm.
        controller: the paper's law (:class:`RedundancyController`) or :class:`HoldController`.
        trajectory: the desired end-effector path (world frame).
        obstacles: the obstacles and their motion.
        dt: the control and integration period [s].
        integrator: ``rk4`` or ``euler`` (semi-implicit).
        state: the :class:`RobotState` to update (a new one when ``None``).
        safety: the safety filter around the law, or ``None`` for the law alone.
        engine: ``pinocchio``, ``mujoco``, or an :class:`~collidability.engines.Engine`.
        loop: ``auto``, ``compiled`` or ``python`` (above).
        lookahead: the look-ahead supervisor (needs ``safety``), or ``None``.
    """

    def __init__(self, robot: Robot, controller: RedundancyController | HoldController, trajectory: Trajectory,
                 obstacles: Scene, dt: float = 1e-3, integrator: str = "rk4",
                 state: RobotState | None = None, safety: SafetyFilter | None = None,
                 engine: Engine | str = "pinocchio", loop: str = "auto",
                 lookahead: LookaheadSupervisor | None = None) -> None:
        from .compiled_loop import LOOPS

        if not (np.isfinite(dt) and dt > 0):
            raise CollidabilityError(f"dt must be positive, got {dt}")
        if loop not in LOOPS:
            raise CollidabilityError(f"unknown loop {loop!r}; valid choices: {list(LOOPS)}")
        self.loop = loop
        self._python_steps_at: set[int] = set()  # tests: steps the compiled loop hands to the Python path
        if integrator not in INTEGRATORS:
            raise CollidabilityError(f"unknown integrator {integrator!r}; valid choices: {list(INTEGRATORS)}")
        self.engine = make_engine(engine, robot, obstacles, dt, integrator) if isinstance(engine, str) else engine
        self.robot = robot
        self.controller = controller
        self.trajectory = trajectory
        self.obstacles = obstacles
        self.dt = float(dt)
        self.integrator = integrator
        self.state = state or RobotState(robot)
        self.safety = safety
        self.reactive = ReactiveController(robot, controller, trajectory, obstacles, safety, self.state, lookahead)

    @property
    def lookahead(self) -> LookaheadSupervisor | None:
        """The look-ahead supervisor the step runs (``self.reactive``'s)."""
        return self.reactive.lookahead

    def compiled_loop_reason(self) -> str | None:
        """Why :meth:`run` takes the per-step Python path (``None``: it runs the compiled loop)."""
        from .compiled_loop import unsupported_reason

        if self.loop == "python":
            return "loop='python' was asked for"
        if type(self.reactive) is not ReactiveController:  # a subclass's step would be skipped
            return "the simulator's ReactiveController was replaced"
        return unsupported_reason(self)

    def _compiled_loop(self):
        from .compiled_loop import CompiledLoop

        reason = self.compiled_loop_reason()
        if reason is None:
            return CompiledLoop(self)
        if self.loop == "compiled":
            raise CollidabilityError(f"loop='compiled': {reason}; use loop='auto' or 'python' to run the Python path")
        return None

    def python_step(self, k: int, q: np.ndarray, v: np.ndarray, log: SimulationLog, n_steps: int,
                    compiled: bool = False) -> tuple[np.ndarray, np.ndarray, bool]:
        """Step ``k`` of :meth:`run` on the Python path: the controller (and filter) at ``(q, v)``,
        the log row, then, unless ``k == n_steps``, the engine's step. Returns ``(q, v, done)``
        with the state at step ``k + 1``. Raises :class:`SimulationDiverged` if the step diverged.
        ``compiled=True`` takes the controller's torque from ``ReactiveController.compute`` (its
        compiled step, where it covers the controller) instead of its Python path ``step``."""
        t = k * self.dt
        reactive = self.reactive
        if compiled:
            reactive.compute(t, q, v)
            state, rec, safety = reactive.last_state, reactive.last_step, reactive.last_safety
            assert state is not None and rec is not None
        else:
            state, rec, safety = reactive.step(t, q, v)
        log.record(k, state, rec, reactive.last_desired_position, reactive.last_obstacle_poses, safety)
        if self.lookahead is not None:
            log.lookahead_backup[k] = self.lookahead.mode == BACKUP
        if k == n_steps:
            return q, v, True
        q, v = self.advance(k, q, v, rec.tau if safety is None else safety.tau, log)
        return q, v, False

    def advance(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray, log: SimulationLog
                ) -> tuple[np.ndarray, np.ndarray]:
        """The engine's step from step ``k``'s ``(q, v)`` under ``tau``, its contacts into the log;
        raises :class:`SimulationDiverged` if it diverged."""
        t = k * self.dt
        engine = self.engine
        q, v = engine.step(q, v, tau, t)
        log.engine_contacts[k], log.engine_penetration_m[k] = engine.contacts, engine.penetration
        if not (v @ v <= DIVERGENCE_SPEED**2 and math.isfinite(q.sum())):  # cheap test first; NaN fails it
            speed = np.abs(v).max()  # |v|_2 bounds the max-norm, so only here can it be too fast
            if not speed <= DIVERGENCE_SPEED or not np.isfinite(q).all():
                raise SimulationDiverged(f"simulation diverged at t = {t + self.dt:.4f} s (step {k + 1}): "
                                         f"|thetadot|max = {speed:.3g} rad/s", step=k + 1)
        return q, v

    def warm_up(self, q0: npt.ArrayLike, v0: npt.ArrayLike | None = None) -> float:
        """One untimed control step and integration at (q0, v0), so that :meth:`run`'s wall time
        and real-time factor exclude the one-off compilation of the numba kernels (a few seconds on
        the first run; cached on disk afterwards). Leaves the controller reset. Returns seconds.
        """
        start = _time.perf_counter()
        model = self.robot.model
        q = np.asarray(q0, dtype=float).copy()
        v = np.zeros(model.nv) if v0 is None else np.asarray(v0, dtype=float).copy()
        _, rec, safety = self.reactive.step(0.0, q, v)
        self.engine.step(q, v, rec.tau if safety is None else safety.tau, 0.0)
        self.reactive.reset()
        loop = self._compiled_loop()
        if loop is not None:  # compile the loop's kernel too, on a one-step run
            names = [s.measure.name for s in self.controller.subtasks]
            scratch = SimulationLog.allocate(2, model.nq, model.nv, self.robot.task_dim, len(self.obstacles), names,
                                             self.dt, self.reactive.row_kinds)
            try:
                loop.run(q, v, 1, scratch)
            except CollidabilityError:
                pass  # run() meets the same failure and keeps its partial log
            self.reactive.reset()
        return _time.perf_counter() - start

    def run(self, q0: npt.ArrayLike, v0: npt.ArrayLike | None = None, duration: float | None = None,
            progress: Callable[[int, int], None] | None = None) -> SimulationLog:
        """Simulate ``duration`` [s] from (q0, v0).

        On divergence, NaN, any error in a step, or Ctrl-C, raises :class:`SimulationDiverged`
        whose ``log`` holds every step computed before it.
        """
        run = self.run_slices(q0, v0, duration, progress)
        while True:
            try:
                next(run)
            except StopIteration as finished:
                return finished.value

    def run_slices(self, q0: npt.ArrayLike, v0: npt.ArrayLike | None = None, duration: float | None = None,
                   progress: Callable[[int, int], None] | None = None, slice_steps: int | None = None
                   ) -> Generator[SimulationLog, None, SimulationLog]:
        """:meth:`run` as a generator: it yields the log (its ``steps`` rows so far are filled)
        at least once every ``slice_steps`` steps, and returns the finished log (truncated), so
        a caller can spread one run over its own steps (the look-ahead's prediction); ``None``:
        the compiled loop's chunk (:data:`collidability.compiled_loop.CHUNK_STEPS`). Closing it
        early leaves the rows logged so far."""
        from .compiled_loop import CHUNK_STEPS

        slice_steps = CHUNK_STEPS if slice_steps is None else max(1, int(slice_steps))
        if duration is None:
            raise CollidabilityError("Simulator.run: give the duration [s] to simulate")
        model = self.robot.model
        q = np.asarray(q0, dtype=float).copy()
        v = np.zeros(model.nv) if v0 is None else np.asarray(v0, dtype=float).copy()
        check_finite("q0", q, model.nq)
        check_finite("v0", v, model.nv)
        if not (np.isfinite(duration) and duration > 0):
            raise CollidabilityError(f"Simulator.run: duration must be a finite number of seconds > 0, got {duration}")
        n_steps = int(round(duration / self.dt))
        if n_steps < 1:
            raise CollidabilityError(f"duration {duration} s is shorter than one step of dt = {self.dt} s")
        names = [s.measure.name for s in self.controller.subtasks]
        log = SimulationLog.allocate(n_steps + 1, model.nq, model.nv, self.robot.task_dim, len(self.obstacles),
                                     names, self.dt, self.reactive.row_kinds)
        log.engine = self.engine.name
        self.reactive.reset()
        compiled = self._compiled_loop()
        # the per-step loop: the controller's compiled step unless the Python path is asked for
        per_step_compiled = compiled is None and self.loop == "auto" and self.reactive.compiled and \
            self.reactive.compiled_step() is not None
        log.loop = "compiled" if compiled is not None else ("compiled_step" if per_step_compiled else "python")
        start = _time.perf_counter()
        k = 0
        try:
            if compiled is not None:
                for _ in compiled.run_slices(q, v, n_steps, log, progress, self._python_steps_at, slice_steps):
                    yield log
            for k in range(n_steps + 1 if compiled is None else 0):
                q, v, done = self.python_step(k, q, v, log, n_steps, per_step_compiled)
                if done:
                    break
                if progress is not None:
                    progress(k + 1, n_steps)
                if (k + 1) % slice_steps == 0:
                    yield log
        except (Exception, KeyboardInterrupt) as exc:  # any failure, or Ctrl-C: keep what was computed
            self._close(log, start)
            what = str(exc) if isinstance(exc, CollidabilityError) else \
                ("interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}")
            log.error_message = what
            partial = log.truncated()
            raise SimulationDiverged(f"{what} (kept {partial.steps} steps up to t = "
                                     f"{partial.t[-1] if partial.steps else 0.0:.4f} s)", log=partial,
                                     step=k if compiled is None else compiled.step) from exc
        self._close(log, start)
        return log.truncated()

    def _close(self, log: SimulationLog, start: float) -> None:
        """A run's closing figures, whether it finished or failed: wall time, the look-ahead's
        counts and the joint-limit crossings of the logged steps."""
        log.wall_time_s = _time.perf_counter() - start
        if self.lookahead is not None:
            log.lookahead_checks = self.lookahead.checks
            log.lookahead_time_s = self.lookahead.prediction_time_s
        log.joint_limit_events = joint_limit_events(self.robot, log.q[: log.steps], log.t[: log.steps])


def joint_limit_events(robot: Robot, q: np.ndarray, t: np.ndarray) -> list[dict]:
    """The crossings of the position limits along a logged ``q`` (steps, nq) at times ``t``: one
    event per joint and step where the joint goes outside its limits. Every 1-DoF joint with
    finite limits counts; continuous joints (cos, sin) have none."""
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    limited, names = robot.limited_coordinates()
    if not limited.any() or not len(q):
        return []
    outside = limited & ((q < lower) | (q > upper))
    before = np.vstack([np.zeros((1, q.shape[1]), bool), outside[:-1]])
    return [{"time": float(t[k]), "joint": names[j], "value": float(q[k, j]), "lower": float(lower[j]),
             "upper": float(upper[j])} for k, j in zip(*np.nonzero(outside & ~before))]
