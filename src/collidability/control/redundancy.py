"""The paper's dynamic redundancy controller (Section 3, Eqs. 41-47), for any redundant arm."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ..errors import CollidabilityError, check_finite
from ..measures.base import Measure, SceneSample
from ..robot import Robot
from ..state import RobotState
from ._control_kernel import control_torque
from .trajectories import TaskSample


@dataclass(frozen=True)
class ControllerGains:
    """Feedback gains of Eqs. 41 and 43: scalars or per-row diagonals.

    Attributes:
        kp: Task position gain ``K_p`` [1/s^2] (m,) or scalar.
        kv: Task velocity gain ``K_v`` [1/s].
        kn: Null-space velocity gain ``K_N`` [1/s] (nv,) or scalar.
    """

    kp: float | Sequence[float] = 100.0
    kv: float | Sequence[float] = 20.0
    kn: float | Sequence[float] = 10.0


@dataclass(frozen=True)
class Subtask:
    """One term ``alpha grad m`` of ``g`` (Section 4: ``g = alpha_1 grad C + alpha_2 grad H``).

    Attributes:
        measure: the measure ``m`` (:class:`~collidability.measures.CollidabilityMeasure`,
            :class:`~collidability.measures.MinDistanceMeasure`,
            :class:`~collidability.measures.ManipulabilityMeasure`, or your own
            :class:`~collidability.measures.base.Measure`).
        gain: ``alpha``: negative to descend the measure (avoidance), positive to climb it
            (manipulability) [rad/s per unit of the measure's gradient].
    """

    measure: Measure
    gain: float


@dataclass
class StepRecord:
    """What the controller computed at one step (world frame; torques in [N m]).

    ``tau_N`` is before saturation and ``tau_N_applied = scale * tau_N`` after it.
    ``measure_values`` maps each subtask measure's name to its value (``C``, ``H``, ...).

    Attributes:
        time: the step's time [s].
        tau: (nv,) the law's torque (Eq. 41, saturated); ``tau_R`` the primary task's, ``tau_N``
            the null-space torque, ``tau_N_applied`` the part applied.
        alpha_tau: the saturation scale of Eq. 41, in [0, 1]; ``scale`` the subtask speed-limit
            scale of ``g`` (1 when unlimited).
        error: (m,) the task error ``x_d - x_e`` [m, and rad for a pose]; ``edot_N`` (nv,) the
            null-space velocity error of Eq. 42 [rad/s].
        g: (nv,) the subtask's reference joint velocity [rad/s]; ``gdot`` its rate [rad/s^2].
        manipulability: ``H`` at the step.
        saturated, infeasible, damped, penetration, speed_limited: what the step met: saturation
            scaled ``tau_N``; the task alone broke a bound; the pseudo-inverse was damped; a link
            was inside an obstacle; the speed limit scaled ``g``.
    """

    time: float
    tau: np.ndarray
    tau_R: np.ndarray
    tau_N: np.ndarray
    tau_N_applied: np.ndarray
    alpha_tau: float
    scale: float
    error: np.ndarray
    edot_N: np.ndarray
    g: np.ndarray
    gdot: np.ndarray
    measure_values: dict[str, float] = field(default_factory=dict)
    manipulability: float = 0.0
    saturated: bool = False
    infeasible: bool = False
    damped: bool = False
    penetration: bool = False
    speed_limited: bool = False


def speed_limits_per_joint(limits: npt.ArrayLike, robot: Robot) -> np.ndarray:
    """``limits`` [rad/s] as (nv,): one number for every joint, or one per joint; each finite and > 0."""
    values = np.asarray(limits, dtype=float)
    if values.ndim == 0:
        values = np.full(robot.nv, float(values))
    if values.shape != (robot.nv,):
        raise CollidabilityError(f"subtask speed limits: give one number or one per joint {robot.joint_names} "
                                 f"(nv = {robot.nv}), got {values.size} values")
    if not np.all(np.isfinite(values) & (values > 0)):
        raise CollidabilityError(f"subtask speed limits must be finite and > 0 rad/s for joints "
                                 f"{robot.joint_names}, got {values.tolist()}")
    return values


class RedundancyController:
    """``tau = tau_R + Sat(tau_N)`` (Eqs. 41, 43, 45-47), with the corrections of docs/reading.md.

    - ``tau_R = M J^+ (xddot_d + K_v edot + K_p e - Jdot thetadot) + N``.
    - ``tau_N = M phi_N``, ``phi_N = P {gdot + (J^+J)^T (thetadot_R - g) + K_N edot_N}`` with
      ``P = I - J^+ J``, ``thetadot_R = J^+J thetadot`` and ``edot_N = P g - P thetadot`` (Eq. 42
      as corrected). With the exact pseudo-inverse ``P (J^+J) = 0``, so the middle term
      vanishes; it is kept as written for the damped case.
    - ``g = sum_k alpha_k grad m_k``; ``gdot`` is the backward difference
      ``(g_k - g_{k-1}) / (t_k - t_{k-1})`` over the control period (0 at the first step),
      an O(dt) approximation of the derivative along the motion. With
      ``gdot_filter_time = T > 0`` it is instead the derivative of a first-order low-pass of g,
      ``gdot = (g_f,k - g_f,k-1) / dt`` with ``g_f,k = g_f,k-1 + dt / (T + dt) (g_k - g_f,k-1)``:
      on smooth motion this lags ``gdot`` by about T, and it bounds the spikes that a fast
      change of g would otherwise send through ``gdot`` (with ``rim_smoothing = 0`` the
      collidability gradient is unbounded at the rim of the collision cone, Eq. 18).
    - ``J^+`` is the state's pseudo-inverse, damped below the manipulability threshold.
    - ``has_task = True``: a safety filter after it keeps the task rows.
    - ``subtask_speed_limits`` (not in the paper; ``None`` keeps the paper's law): ``g`` is the
      self-motion's reference joint velocity [rad/s], and near an obstacle ``alpha grad C`` can
      ask for hundreds of rad/s. With limits ``v_max`` (nv,), ``g`` is scaled by
      ``1 / max(1, max_i |g_i| / v_max,i)`` before ``gdot`` is formed: its direction, so the
      descent direction of the subtask, is kept, and ``|g_i| <= v_max,i``. Steps where it acts
      are flagged ``speed_limited``.

    Args:
        robot: the arm, with its task.
        subtasks: the terms of ``g`` (:class:`Subtask`: a measure and its gain).
        gains: ``K_P``, ``K_V``, ``K_N`` (:class:`ControllerGains`; its defaults when ``None``).
        torque_limits: ``|tau_i|`` bounds [N m], one per DoF or one for all; the robot's by default.
        gdot_filter_time: the time constant [s] of a first-order low-pass of ``g`` that ``gdot``
            is taken from; 0 differences ``g`` between steps.
        subtask_speed_limits: (nv,) ``v_max`` [rad/s] that ``g`` is scaled within, or ``None``.
    """

    has_task = True

    def __init__(self, robot: Robot, subtasks: Sequence[Subtask] = (), gains: ControllerGains | None = None,
                 torque_limits: npt.ArrayLike | None = None, gdot_filter_time: float = 0.0,
                 subtask_speed_limits: npt.ArrayLike | None = None) -> None:
        if not (np.isfinite(gdot_filter_time) and gdot_filter_time >= 0):
            raise CollidabilityError(f"gdot_filter_time must be >= 0 s, got {gdot_filter_time}")
        self.subtask_speed_limits = None if subtask_speed_limits is None else \
            speed_limits_per_joint(subtask_speed_limits, robot)
        self.gdot_filter_time = float(gdot_filter_time)
        self.robot = robot
        self.subtasks = list(subtasks)
        gains = gains or ControllerGains()
        m, nv = robot.task_dim, robot.nv
        self.kp = np.broadcast_to(np.asarray(gains.kp, dtype=float), (m,)).copy()
        self.kv = np.broadcast_to(np.asarray(gains.kv, dtype=float), (m,)).copy()
        self.kn = np.broadcast_to(np.asarray(gains.kn, dtype=float), (nv,)).copy()
        for name, values, positive in (("kp", self.kp, True), ("kv", self.kv, False), ("kn", self.kn, False)):
            if not np.all(np.isfinite(values)) or np.any(values <= 0 if positive else values < 0):
                raise CollidabilityError(f"{name} must be finite and {'> 0' if positive else '>= 0'} (a gain of the other sign "
                                 f"drives the error away instead of to zero), got {values.tolist()}")
        limits = robot.torque_limits if torque_limits is None else torque_limits
        self.torque_limits = np.broadcast_to(np.asarray(limits, dtype=float), (nv,)).copy()
        self.reset()

    def reset(self) -> None:
        """Forget the ``g`` history that ``gdot`` is formed from (the next step starts afresh)."""
        self._g_prev: np.ndarray | None = None
        self._t_prev = 0.0

    def gdot_history(self) -> tuple[np.ndarray | None, float]:
        """``(g at the previous step or None, its time [s])``: what ``gdot`` is differenced from."""
        return self._g_prev, self._t_prev

    def set_gdot_history(self, g_prev: np.ndarray | None, t_prev: float) -> None:
        """Set the ``gdot`` history (a compiled step hands its own over before a Python step)."""
        self._g_prev = None if g_prev is None else np.array(g_prev, dtype=float)
        self._t_prev = float(t_prev)

    def subtask_gradient(self, state: RobotState, scene: SceneSample) -> tuple[np.ndarray, dict[str, float]]:
        """``g = sum_k alpha_k grad m_k`` (nv,) and each measure's value."""
        g = np.zeros(self.robot.nv)
        values: dict[str, float] = {}
        for sub in self.subtasks:
            result = sub.measure.evaluate(state, scene)
            g += sub.gain * result.gradient
            values[sub.measure.name] = result.value
        return g, values

    def compute(self, state: RobotState, time: float, desired: TaskSample, scene: SceneSample) -> StepRecord:
        """The torque at ``time`` for the state's (theta, thetadot) and the desired task sample."""
        task = self.robot.task
        J, v = task.jacobian(state), state.v
        e = task.error(state, desired)
        edot = task.desired_velocity(desired) - J @ v
        xddot_ref = task.desired_acceleration(desired) + self.kv * edot + self.kp * e - task.drift(state)

        g, values = self.subtask_gradient(state, scene)
        speed_limited = False
        if self.subtask_speed_limits is not None:
            ratio = float(np.max(np.abs(g) / self.subtask_speed_limits))
            if ratio > 1.0:
                g /= ratio
                speed_limited = True
        if self._g_prev is None or time <= self._t_prev:
            gdot = np.zeros_like(g)
            self._g_prev = g.copy()
        else:
            dt = time - self._t_prev
            target = g if self.gdot_filter_time == 0.0 else \
                self._g_prev + dt / (self.gdot_filter_time + dt) * (g - self._g_prev)
            gdot = (target - self._g_prev) / dt
            self._g_prev = target.copy()
        self._t_prev = time

        nv = self.robot.nv
        tau_R, edot_N, tau_N, tau = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
        scale, alpha, infeasible = control_torque(  # Eqs. 41-47
            state.M, state.N, J, state.J_pinv, v, xddot_ref, g, gdot, self.kn, self.torque_limits,
            tau_R, edot_N, tau_N, tau)
        check_finite("controller torque", tau)
        return StepRecord(
            time=time, tau=tau, tau_R=tau_R, tau_N=tau_N, tau_N_applied=scale * tau_N,
            alpha_tau=alpha, scale=scale, error=e, edot_N=edot_N, g=g, gdot=gdot,
            measure_values=values, manipulability=state.manipulability, saturated=scale < 1.0,
            infeasible=infeasible, damped=state.damped,
            penetration=any(sub.measure.penetration for sub in self.subtasks), speed_limited=speed_limited,
        )
