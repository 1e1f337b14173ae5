"""A nominal torque with no task: hold still (gravity compensation and joint damping).

Not in the paper. It is the nominal of the *escape check*: the same scene with no task and the
safety filter on (``priority: safety``); an obstacle that still reaches the arm then could not
have been avoided under the arm's limits by any controller that the filter lets through.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..measures.base import SceneSample
from ..robot import Robot
from ..state import RobotState
from .redundancy import StepRecord
from .trajectories import TaskSample


class HoldController:
    """``tau = N(q, v) - M K_d v``, clipped to the torque bounds: the joint velocities decay as
    ``exp(-K_d t)`` (computed-torque damping with gravity and Coriolis compensated).

    It has no task (``has_task = False``), so a safety filter after it keeps no task rows.

    Args:
        robot: the arm.
        damping: ``K_d`` [1/s].
        torque_limits: ``|tau_i|`` bounds [N m]; the robot's by default.
    """

    has_task = False

    def __init__(self, robot: Robot, damping: float = 10.0, torque_limits: npt.ArrayLike | None = None) -> None:
        self.robot = robot
        self.damping = float(damping)
        limits = robot.torque_limits if torque_limits is None else torque_limits
        self.torque_limits = np.broadcast_to(np.asarray(limits, dtype=float), (robot.nv,)).copy()
        self.subtasks: list = []

    def reset(self) -> None:
        """No state is kept between calls."""

    def compute(self, state: RobotState, time: float, desired: TaskSample, scene: SceneSample) -> StepRecord:
        """The hold torque at ``state`` (``desired`` and ``scene`` are not read), as a :class:`StepRecord`."""
        tau = np.clip(state.N - state.M @ (self.damping * state.v), -self.torque_limits, self.torque_limits)
        nv, m = self.robot.nv, self.robot.task_dim
        zero = np.zeros(nv)
        error = np.zeros(m)
        error[: min(3, m)] = (desired.position - state.ee_position)[: min(3, m)]
        return StepRecord(time=time, tau=tau, tau_R=tau.copy(), tau_N=zero, tau_N_applied=zero.copy(), alpha_tau=1.0,
                          scale=1.0, error=error, edot_N=zero.copy(), g=zero.copy(),
                          gdot=zero.copy(), manipulability=state.manipulability, damped=state.damped)
