"""Forward-dynamics simulation of ``M thetaddot + N = tau`` (Eq. 40) under the controller."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .control.hold import HoldController
from .control.redundancy import RedundancyController, StepRecord
from .control.safety import ROW_KINDS, SafetyFilter, SafetyRecord
from .control.trajectories import Trajectory
from .errors import CollidabilityError, SimulationDiverged, check_finite
from .measures.base import SceneSample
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


# Per-step arrays of the log: name -> (trailing shape from (nq, nv, m, k, kinds), dtype).
_LOG_ARRAYS: dict[str, tuple[Callable[[int, int, int, int, int], tuple[int, ...]], type]] = {
    "t": (lambda nq, nv, m, k, r: (), float),
    "q": (lambda nq, nv, m, k, r: (nq,), float),
    "dq": (lambda nq, nv, m, k, r: (nv,), float),
    "tau": (lambda nq, nv, m, k, r: (nv,), float),
    "tau_nominal": (lambda nq, nv, m, k, r: (nv,), float),
    "tau_R": (lambda nq, nv, m, k, r: (nv,), float),
    "tau_N": (lambda nq, nv, m, k, r: (nv,), float),
    "tau_N_applied": (lambda nq, nv, m, k, r: (nv,), float),
    "x_e": (lambda nq, nv, m, k, r: (3,), float),
    "x_d": (lambda nq, nv, m, k, r: (3,), float),
    "error": (lambda nq, nv, m, k, r: (m,), float),
    "edot_N": (lambda nq, nv, m, k, r: (nv,), float),
    "g": (lambda nq, nv, m, k, r: (nv,), float),
    "gdot": (lambda nq, nv, m, k, r: (nv,), float),
    "alpha_tau": (lambda nq, nv, m, k, r: (), float),
    "scale": (lambda nq, nv, m, k, r: (), float),
    "manipulability": (lambda nq, nv, m, k, r: (), float),
    "obstacle_centers": (lambda nq, nv, m, k, r: (k, 3), float),
    "saturated": (lambda nq, nv, m, k, r: (), bool),
    "infeasible": (lambda nq, nv, m, k, r: (), bool),
    "damped": (lambda nq, nv, m, k, r: (), bool),
    "penetration": (lambda nq, nv, m, k, r: (), bool),
    "speed_limited": (lambda nq, nv, m, k, r: (), bool),
    "safety_intervened": (lambda nq, nv, m, k, r: (), bool),
    "safety_infeasible": (lambda nq, nv, m, k, r: (), bool),
    "safety_solver_failed": (lambda nq, nv, m, k, r: (), bool),
    "safety_max_slack": (lambda nq, nv, m, k, r: (), float),
    "safety_task_slack": (lambda nq, nv, m, k, r: (), float),
    "safety_active_rows": (lambda nq, nv, m, k, r: (r,), int),
    "safety_pair_rows": (lambda nq, nv, m, k, r: (), int),
    "safety_solve_time_us": (lambda nq, nv, m, k, r: (), float),
    "safety_min_self_distance": (lambda nq, nv, m, k, r: (), float),
}
# Fields of StepRecord copied row by row into the log under the same name.
_STEP_FIELDS = ("tau_R", "tau_N", "tau_N_applied", "error", "edot_N", "g", "gdot", "alpha_tau", "scale",
                "manipulability", "saturated", "infeasible", "damped", "penetration", "speed_limited")


@dataclass
class SimulationLog:
    """Every step's data in preallocated arrays; ``steps`` rows are filled.

    Row k holds the state at ``t[k]`` and the torque applied over ``[t[k], t[k] + dt)``: ``tau``
    is the applied torque, ``tau_nominal`` the controller's (they differ only where the safety
    filter changed it). The ``safety_*`` arrays are :class:`SafetyRecord` fields per step
    (``safety_active_rows`` (n, 6): binding rows per kind in ``ROW_KINDS`` order); all zero
    without a filter. The per-step arrays are listed once, in ``_LOG_ARRAYS``.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_nominal: np.ndarray
    tau_R: np.ndarray
    tau_N: np.ndarray
    tau_N_applied: np.ndarray
    x_e: np.ndarray
    x_d: np.ndarray
    error: np.ndarray
    edot_N: np.ndarray
    g: np.ndarray
    gdot: np.ndarray
    alpha_tau: np.ndarray
    scale: np.ndarray
    manipulability: np.ndarray
    obstacle_centers: np.ndarray
    saturated: np.ndarray
    infeasible: np.ndarray
    damped: np.ndarray
    penetration: np.ndarray
    speed_limited: np.ndarray
    safety_intervened: np.ndarray
    safety_infeasible: np.ndarray
    safety_solver_failed: np.ndarray
    safety_max_slack: np.ndarray
    safety_task_slack: np.ndarray
    safety_active_rows: np.ndarray
    safety_pair_rows: np.ndarray
    safety_solve_time_us: np.ndarray
    safety_min_self_distance: np.ndarray
    measure_values: dict[str, np.ndarray] = field(default_factory=dict)
    joint_limit_events: list[dict] = field(default_factory=list)
    steps: int = 0
    dt: float = 0.0
    wall_time_s: float = 0.0
    error_message: str | None = None

    @classmethod
    def allocate(cls, n: int, nq: int, nv: int, m: int, k: int, measure_names: list[str], dt: float) -> SimulationLog:
        arrays = {name: np.zeros((n, *shape(nq, nv, m, k, len(ROW_KINDS))), dtype=dtype)
                  for name, (shape, dtype) in _LOG_ARRAYS.items()}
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
        for name, value in rec.measure_values.items():
            self.measure_values[name][k] = value
        self.steps = k + 1

    def truncated(self) -> SimulationLog:
        """A copy holding only the filled rows."""
        n = self.steps
        out: dict = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _LOG_ARRAYS:
            out[name] = out[name][:n].copy()
        out["measure_values"] = {k: v[:n].copy() for k, v in self.measure_values.items()}
        out["joint_limit_events"] = list(self.joint_limit_events)
        return SimulationLog(**out)


class Simulator:
    """Runs the controller in closed loop on Pinocchio's forward dynamics.

    One ``RobotState.update`` per step feeds the controller and all measures, then the optional
    safety filter; the torque is held over the step (zero-order hold) while ``integrate_step``
    advances (q, v).
    """

    def __init__(self, robot: Robot, controller: RedundancyController | HoldController, trajectory: Trajectory,
                 obstacles: ObstacleSet, dt: float = 1e-3, integrator: str = "rk4",
                 state: RobotState | None = None, safety: SafetyFilter | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise CollidabilityError(f"dt must be positive, got {dt}")
        if integrator not in INTEGRATORS:
            raise CollidabilityError(f"unknown integrator {integrator!r}; valid choices: {list(INTEGRATORS)}")
        self.robot = robot
        self.controller = controller
        self.trajectory = trajectory
        self.obstacles = obstacles
        self.dt = float(dt)
        self.integrator = integrator
        self.state = state or RobotState(robot)
        self.safety = safety
        self._dyn_data = robot.model.createData()

    def warm_up(self, q0: npt.ArrayLike, v0: npt.ArrayLike | None = None) -> float:
        """One untimed control step and integration at (q0, v0), so that :meth:`run`'s wall time
        and real-time factor exclude the one-off compilation of the numba kernels (a few seconds on
        the first run; cached on disk afterwards). Leaves the controller reset. Returns seconds.
        """
        start = _time.perf_counter()
        model = self.robot.model
        q = np.asarray(q0, dtype=float).copy()
        v = np.zeros(model.nv) if v0 is None else np.asarray(v0, dtype=float).copy()
        _, rec, safety, _, _ = self._control_step(q, v, 0.0)
        integrate_step(model, self._dyn_data, q, v, rec.tau if safety is None else safety.tau, self.dt, self.integrator)
        self.controller.reset()
        if self.safety is not None:
            self.safety.reset()
        return _time.perf_counter() - start

    def _control_step(self, q: np.ndarray, v: np.ndarray, t: float):
        """One state update, the desired and obstacle samples, the controller and the filter:
        ``(state, rec, safety_record or None, x_d, obstacles)``."""
        state = self.state.update(q, v)
        desired = self.trajectory.sample(t)
        positions, velocities = self.obstacles.sample(t)
        scene = SceneSample(t, positions, velocities, self.obstacles.radii, desired.task_velocity(self.robot.task_rows),
                            self.obstacles.accelerations(t))
        rec = self.controller.compute(state, t, desired, scene)
        safety = None if self.safety is None else \
            self.safety.filter(state, scene, rec.tau, keep_task=getattr(self.controller, "has_task", True))
        return state, rec, safety, desired.position, positions

    def run(self, q0: npt.ArrayLike, v0: npt.ArrayLike | None, duration: float,
            progress: Callable[[int, int], None] | None = None) -> SimulationLog:
        """Simulate ``duration`` [s] from (q0, v0).

        On divergence, NaN, any error in a step, or Ctrl-C, raises :class:`SimulationDiverged`
        whose ``log`` holds every step computed before it.
        """
        model = self.robot.model
        q = np.asarray(q0, dtype=float).copy()
        v = np.zeros(model.nv) if v0 is None else np.asarray(v0, dtype=float).copy()
        check_finite("q0", q, model.nq)
        check_finite("v0", v, model.nv)
        n_steps = int(round(duration / self.dt))
        if n_steps < 1:
            raise CollidabilityError(f"duration {duration} s is shorter than one step of dt = {self.dt} s")
        names = [s.measure.name for s in self.controller.subtasks]
        log = SimulationLog.allocate(n_steps + 1, model.nq, model.nv, self.robot.task_dim, len(self.obstacles),
                                     names, self.dt)
        self.controller.reset()
        if self.safety is not None:
            self.safety.reset()
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        limited = np.isfinite(lower) & np.isfinite(upper) & (upper > lower) & (model.nq == model.nv)
        any_limited = bool(np.any(limited))
        outside = np.zeros(model.nq, bool)
        start = _time.perf_counter()
        k = 0
        try:
            for k in range(n_steps + 1):
                t = k * self.dt
                state, rec, safety, x_d, positions = self._control_step(q, v, t)
                log.record(k, state, rec, x_d, positions, safety)
                if any_limited:
                    now = limited & ((q < lower) | (q > upper))
                    if now.any() or outside.any():  # a crossing, in or out: record the new ones
                        for j in np.flatnonzero(now & ~outside):
                            log.joint_limit_events.append({"time": t, "joint": self.robot.joint_names[j],
                                                           "value": float(q[j]), "lower": float(lower[j]),
                                                           "upper": float(upper[j])})
                        outside = now
                if k == n_steps:
                    break
                tau = rec.tau if safety is None else safety.tau
                q, v = integrate_step(model, self._dyn_data, q, v, tau, self.dt, self.integrator)
                if not (v @ v <= DIVERGENCE_SPEED**2 and math.isfinite(q.sum())):  # cheap test first; NaN fails it
                    speed = np.abs(v).max()  # |v|_2 bounds the max-norm, so only here can it be too fast
                    if not speed <= DIVERGENCE_SPEED or not np.isfinite(q).all():
                        raise SimulationDiverged(
                            f"simulation diverged at t = {t + self.dt:.4f} s (step {k + 1}): |thetadot|max = "
                            f"{speed:.3g} rad/s", step=k + 1)
                if progress is not None:
                    progress(k + 1, n_steps)
        except (Exception, KeyboardInterrupt) as exc:  # any failure, or Ctrl-C: keep what was computed
            log.wall_time_s = _time.perf_counter() - start
            what = str(exc) if isinstance(exc, CollidabilityError) else \
                ("interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}")
            log.error_message = what
            partial = log.truncated()
            raise SimulationDiverged(f"{what} (kept {partial.steps} steps up to t = "
                                     f"{partial.t[-1] if partial.steps else 0.0:.4f} s)", log=partial,
                                     step=k) from exc
        log.wall_time_s = _time.perf_counter() - start
        return log.truncated()
