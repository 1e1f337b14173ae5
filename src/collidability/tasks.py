"""The primary task as an object: which rows of the end-effector's motion it controls, its error,
and its desired velocity and acceleration.

A task keeps rows of the end-effector's 6-D frame Jacobian in LOCAL_WORLD_ALIGNED (linear rows
0-2, angular rows 3-5). :class:`collidability.state.RobotState` computes ``J`` and
``Jdot v`` for the robot's task rows once per update; the task reads them (:meth:`Task.jacobian`,
:meth:`Task.drift`) and forms the error of Eq. 41. ``task.kind`` in the YAML names one of
:data:`TASKS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .errors import CollidabilityError

if TYPE_CHECKING:  # the state imports the robot, which imports this module
    from .control.trajectories import TaskSample
    from .state import RobotState


class Task(ABC):
    """A primary task of ``dim = len(rows)`` rows (Eq. 2: ``xdot = J thetadot``, world frame)."""

    kind: str = "task"
    rows: tuple[int, ...] = ()

    @property
    def dim(self) -> int:
        """The task's rows ``m``."""
        return len(self.rows)

    @abstractmethod
    def error(self, state: RobotState, desired: TaskSample) -> np.ndarray:
        """``e = x_d - x_e`` (m,) in the task rows (Eq. 41), world frame."""

    def jacobian(self, state: RobotState) -> np.ndarray:
        """(m, nv) the task Jacobian ``J`` (Eq. 2), computed by the state's update."""
        return state.J

    def drift(self, state: RobotState) -> np.ndarray:
        """(m,) ``Jdot thetadot`` (Eq. 35), computed by the state's update."""
        return state.task_drift

    def desired_velocity(self, desired: TaskSample) -> np.ndarray:
        """(m,) ``xdot_d`` in the task rows (linear, then angular)."""
        return _stack(desired.velocity, desired.angular_velocity, self.rows)

    def desired_acceleration(self, desired: TaskSample) -> np.ndarray:
        """(m,) ``xddot_d`` in the task rows."""
        return _stack(desired.acceleration, desired.angular_acceleration, self.rows)

    def __str__(self) -> str:
        return self.kind

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Task) and (self.kind, self.rows) == (other.kind, other.rows)

    def __hash__(self) -> int:
        return hash((self.kind, self.rows))


def _stack(linear: np.ndarray, angular: np.ndarray | None, rows: tuple[int, ...]) -> np.ndarray:
    if rows[-1] < 3:  # linear rows only
        return np.asarray(linear)[list(rows)]
    return np.concatenate([linear, angular if angular is not None else np.zeros(3)])[list(rows)]


class PositionTask(Task):
    """The end-effector position, 3 rows: ``e = p_d - p_e``."""

    kind = "position"
    rows = (0, 1, 2)

    def error(self, state: RobotState, desired: TaskSample) -> np.ndarray:
        return desired.position - state.ee_position


class PlanarPositionTask(Task):
    """The end-effector's x and y, 2 rows (planar arms): ``e = (p_d - p_e)_xy``."""

    kind = "position_xy"
    rows = (0, 1)

    def error(self, state: RobotState, desired: TaskSample) -> np.ndarray:
        return (desired.position - state.ee_position)[:2]


class PoseTask(Task):
    """Position and orientation, 6 rows: ``e = (p_d - p_e, log(R_d R_e^T))``, the SO(3) log in
    the world frame (zero orientation error when the sample has no rotation)."""

    kind = "pose"
    rows = (0, 1, 2, 3, 4, 5)

    def error(self, state: RobotState, desired: TaskSample) -> np.ndarray:
        error = np.zeros(6)
        error[:3] = desired.position - state.ee_position
        if desired.rotation is not None:
            error[3:] = pin.log3(desired.rotation @ state.ee_rotation.T)
        return error


TASKS: dict[str, type[Task]] = {cls.kind: cls for cls in (PositionTask, PoseTask, PlanarPositionTask)}


def make_task(task: str | Task) -> Task:
    """A :class:`Task` from its kind (``position``, ``pose``, ``position_xy``) or as given."""
    if isinstance(task, Task):
        return task
    if task not in TASKS:
        raise CollidabilityError(f"unknown task kind {task!r}; valid choices: {sorted(TASKS)}")
    return TASKS[task]()
