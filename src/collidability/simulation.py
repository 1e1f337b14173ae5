"""Forward-dynamics simulation of ``M thetaddot + N = tau`` (Eq. 40) under the controller."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .control.hold import HoldController
from .control.lookahead import BACKUP, LookaheadSupervisor
from .control.reactive import ReactiveController
from .control.redundancy import RedundancyController, StepRecord
from .control.safety import ROW_KINDS, SafetyFilter, SafetyRecord
from .control.trajectories import Trajectory
from .engines import Engine, make_engine
from .errors import CollidabilityError, SimulationDiverged, check_finite
from .obstacles import ObstacleSet
from .robot import Robot
from .state import RobotState

INTEGRATORS = ("euler", "rk4")
DIVERGENCE_SPEED = 1e3  # |thetadot| [rad/s] taken as divergence


def forward_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``thetaddot = M^-1 (tau - N)`` by Pinocchio's ABA."""
    return pin.aba(model, data, q, v, tau)


def integrate_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float,
                   method: str = "rk4") -> tuple[np.ndarray, np.ndarray]:
    """One step of ``dt`` [s] with ``tau`` held constant (zero-order hold).

    ``euler``: semi-implicit (symplectic) Euler, ``v' = v + dt a(q, v)``, ``q' = q (+) dt v'``.
    ``rk4``: classical Runge-Kutta on (q, v), with configuration increments taken in the
    tangent space by ``pinocchio.integrate`` (exact for the abelian 1-DoF joints supported).
    """
    if method == "euler":
        a = forward_dynamics(model, data, q, v, tau)
        v_next = v + dt * a
        return pin.integrate(model, q, dt * v_next), v_next
    if method == "rk4":
        half = 0.5 * dt
        k1a = forward_dynamics(model, data, q, v, tau)
        v2 = v + half * k1a
        k2a = forward_dynamics(model, data, pin.integrate(model, q, half * v), v2, tau)
        v3 = v + half * k2a
        k3a = forward_dynamics(model, data, pin.integrate(model, q, half * v2), v3, tau)
        v4 = v + dt * k3a
        k4a = forward_dynamics(model, data, pin.integrate(model, q, dt * v3), v4, tau)
        sixth = dt / 6.0
        q_next = pin.integrate(model, q, sixth * (v + v4 + 2.0 * (v2 + v3)))
        return q_next, v + sixth * (k1a + k4a + 2.0 * (k2a + k3a))
    raise CollidabilityError(f"unknown integrator {method!r}; valid choices: {list(INTEGRATORS)}")


#: The largest log a run may allocate [bytes]: it is allocated whole before the first step (every
#: row in memory for the metrics, plots and playback), so a run is refused up front rather than
#: running the machine out of memory. 2 GiB is about 45 min of a 7-joint arm at 1 kHz.
MAX_LOG_BYTES = 2 * 2**30

# Fields of StepRecord copied row by row into the log under the same name.
_STEP_FIELDS = ("tau_R", "tau_N", "tau_N_applied", "error", "edot_N", "g", "gdot", "alpha_tau", "scale",
                "manipulability", "saturated", "infeasible", "damped", "penetration", "speed_limited")


def _per_step(axes: str = "", dtype: type = float) -> Any:
    """A per-step array of :class:`SimulationLog`: ``axes`` names its trailing shape (``nq``, ``nv``,
    ``m`` task rows, ``3``, ``k3`` obstacles x 3, ``kinds`` safety row kinds; empty: one value)."""
    return field(metadata={"axes": axes, "dtype": dtype})


@dataclass
class SimulationLog:
    """Every step's data in preallocated arrays; ``steps`` rows are filled.

    Row k holds the state at ``t[k]`` and the torque applied over ``[t[k], t[k] + dt)``: ``tau``
    is the applied torque, ``tau_nominal`` the controller's (they differ only where the safety
    filter changed it). The ``safety_*`` arrays are :class:`SafetyRecord` fields per step
    (``safety_active_rows`` (n, 6): binding rows per kind in ``ROW_KINDS`` order); all zero
    without a filter. ``engine_contacts`` and ``engine_penetration_m`` are the link-obstacle
    contacts the physics engine resolved over the step and their deepest penetration (always 0
    with the Pinocchio engine, which has no contact). :meth:`per_step_fields` lists the per-step
    arrays, from these declarations. ``loop`` says which loop ran (``compiled`` or ``python``,
    :class:`Simulator`; ``compiled_step``: the per-step loop on ``ReactiveController.compute``'s
    compiled step, as with MuJoCo), and ``python_steps`` at how many steps the compiled loop called Python
    (the safety filter where it acts or needs link-link rows, or a whole step).
    ``lookahead_backup`` marks the steps where the look-ahead supervisor ran the backup policy
    instead of the nominal law (:mod:`collidability.control.lookahead`); ``lookahead_checks`` and
    ``lookahead_time_s`` count its predictions and their wall time.
    """

    t: np.ndarray = _per_step()
    q: np.ndarray = _per_step("nq")
    dq: np.ndarray = _per_step("nv")
    tau: np.ndarray = _per_step("nv")
    tau_nominal: np.ndarray = _per_step("nv")
    tau_R: np.ndarray = _per_step("nv")
    tau_N: np.ndarray = _per_step("nv")
    tau_N_applied: np.ndarray = _per_step("nv")
    x_e: np.ndarray = _per_step("3")
    x_d: np.ndarray = _per_step("3")
    error: np.ndarray = _per_step("m")
    edot_N: np.ndarray = _per_step("nv")
    g: np.ndarray = _per_step("nv")
    gdot: np.ndarray = _per_step("nv")
    alpha_tau: np.ndarray = _per_step()
    scale: np.ndarray = _per_step()
    manipulability: np.ndarray = _per_step()
    obstacle_centers: np.ndarray = _per_step("k3")
    saturated: np.ndarray = _per_step("", bool)
    infeasible: np.ndarray = _per_step("", bool)
    damped: np.ndarray = _per_step("", bool)
    penetration: np.ndarray = _per_step("", bool)
    speed_limited: np.ndarray = _per_step("", bool)
    safety_intervened: np.ndarray = _per_step("", bool)
    safety_infeasible: np.ndarray = _per_step("", bool)
    safety_solver_failed: np.ndarray = _per_step("", bool)
    safety_max_slack: np.ndarray = _per_step()
    safety_task_slack: np.ndarray = _per_step()
    safety_active_rows: np.ndarray = _per_step("kinds", int)
    safety_pair_rows: np.ndarray = _per_step("", int)
    safety_solve_time_us: np.ndarray = _per_step()
    safety_min_self_distance: np.ndarray = _per_step()
    engine_contacts: np.ndarray = _per_step("", int)
    engine_penetration_m: np.ndarray = _per_step()
    lookahead_backup: np.ndarray = _per_step("", bool)
    measure_values: dict[str, np.ndarray] = field(default_factory=dict)
    joint_limit_events: list[dict] = field(default_factory=list)
    steps: int = 0
    dt: float = 0.0
    wall_time_s: float = 0.0
    error_message: str | None = None
    engine: str = "pinocchio"
    loop: str = "python"
    python_steps: int = 0
    lookahead_checks: int = 0
    lookahead_time_s: float = 0.0

    @classmethod
    def per_step_fields(cls) -> list[str]:
        """The names of the per-step arrays, in declaration order."""
        return [f.name for f in fields(cls) if "axes" in f.metadata]

    @classmethod
    def nbytes_for(cls, n: int, nq: int, nv: int, m: int, k: int, n_measures: int) -> int:
        """The bytes :meth:`allocate` takes for ``n`` rows (its arrays, before any is filled)."""
        axes = {"": 1, "nq": nq, "nv": nv, "m": m, "3": 3, "k3": 3 * k, "kinds": len(ROW_KINDS)}
        row = sum(axes[f.metadata["axes"]] * np.dtype(f.metadata["dtype"]).itemsize
                  for f in fields(cls) if "axes" in f.metadata)
        return n * (row + 8 * n_measures)

    @classmethod
    def check_size(cls, n: int, nq: int, nv: int, m: int, k: int, n_measures: int, dt: float) -> None:
        """Refuse a log of ``n`` rows that would take more than :data:`MAX_LOG_BYTES`, naming both."""
        size = cls.nbytes_for(n, nq, nv, m, k, n_measures)
        if size > MAX_LOG_BYTES:
            longest = MAX_LOG_BYTES // max(cls.nbytes_for(1, nq, nv, m, k, n_measures), 1)
            raise CollidabilityError(
                f"the run's log would take {size / 2**30:.3g} GiB ({n:,} steps of dt = {dt:g} s), more than the bound of "
                f"{MAX_LOG_BYTES / 2**30:g} GiB (collidability.simulation.MAX_LOG_BYTES); at this dt at most "
                f"{longest:,} steps ({longest * dt:.4g} s) fit: shorten simulation.duration or raise simulation.dt")

    @classmethod
    def allocate(cls, n: int, nq: int, nv: int, m: int, k: int, measure_names: list[str], dt: float) -> SimulationLog:
        cls.check_size(n, nq, nv, m, k, len(measure_names), dt)
        axes = {"": (), "nq": (nq,), "nv": (nv,), "m": (m,), "3": (3,), "k3": (k, 3), "kinds": (len(ROW_KINDS),)}
        arrays: dict[str, Any] = {f.name: np.zeros((n, *axes[f.metadata["axes"]]), dtype=f.metadata["dtype"])
                                  for f in fields(cls) if "axes" in f.metadata}
        arrays["safety_min_self_distance"][:] = np.inf
        return cls(**arrays, measure_values={name: np.zeros(n) for name in measure_names}, dt=dt)

    def record(self, k: int, state: RobotState, rec: StepRecord, x_d: np.ndarray, obstacles: np.ndarray,
               safety: SafetyRecord | None = None) -> None:
        self.t[k] = rec.time
        self.q[k] = state.q
        self.dq[k] = state.v
        self.x_e[k] = state.ee_position
        self.x_d[k] = x_d
        self.obstacle_centers[k] = obstacles
        for name in _STEP_FIELDS:
            getattr(self, name)[k] = getattr(rec, name)
        self.tau_nominal[k] = rec.tau
        if safety is None:
            self.tau[k] = rec.tau
        else:
            self.record_safety(k, safety)
        for name, value in rec.measure_values.items():
            self.measure_values[name][k] = value
        self.steps = k + 1

    def record_safety(self, k: int, safety: SafetyRecord) -> None:
        """Row k's applied torque and filter fields from the filter's record."""
        self.tau[k] = safety.tau
        self.safety_intervened[k] = safety.intervened
        self.safety_infeasible[k] = safety.infeasible
        self.safety_solver_failed[k] = safety.solver_failed
        self.safety_max_slack[k] = safety.max_slack
        self.safety_task_slack[k] = safety.task_slack
        self.safety_active_rows[k] = safety.active_rows
        self.safety_pair_rows[k] = safety.pair_rows
        self.safety_solve_time_us[k] = safety.solve_time_us
        self.safety_min_self_distance[k] = safety.min_self_distance

    def truncated(self) -> SimulationLog:
        """A copy holding only the filled rows."""
        return self.truncated_to(self.steps)

    def truncated_to(self, n: int) -> SimulationLog:
        """A copy holding the first ``n`` rows (at most the filled ones), and the joint-limit
        events before row ``n``."""
        n = min(n, self.steps)
        out: dict = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in self.per_step_fields():
            out[name] = out[name][:n].copy()
        out["measure_values"] = {k: v[:n].copy() for k, v in self.measure_values.items()}
        end = self.t[n - 1] if n else -np.inf
        out["joint_limit_events"] = [e for e in self.joint_limit_events if e["time"] <= end]
        out["steps"] = n
        return SimulationLog(**out)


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
    """

    def __init__(self, robot: Robot, controller: RedundancyController | HoldController, trajectory: Trajectory,
                 obstacles: ObstacleSet, dt: float = 1e-3, integrator: str = "rk4",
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
        log.record(k, state, rec, reactive.last_desired_position, reactive.last_obstacle_positions, safety)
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
                                             self.dt)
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
                                     names, self.dt)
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
                compiled.run(q, v, n_steps, log, progress, self._python_steps_at)
            for k in range(n_steps + 1 if compiled is None else 0):
                q, v, done = self.python_step(k, q, v, log, n_steps, per_step_compiled)
                if done:
                    break
                if progress is not None:
                    progress(k + 1, n_steps)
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
