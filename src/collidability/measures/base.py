"""The measure interface: a scalar of the joint configuration and its gradient."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import CollidabilityError
from ..state import RobotState


@dataclass
class SceneSample:
    """What a measure sees of the world at time ``time`` [s], all in the world frame.

    Attributes:
        obstacle_positions: (K, 3) sphere centres ``x_jc`` [m].
        obstacle_velocities: (K, 3) their velocities ``xdot_jc`` [m/s].
        obstacle_radii: (K,) radii ``r_j`` [m].
        task_velocity: (m,) desired task velocity ``xdot_d`` (Eq. 15), LOCAL_WORLD_ALIGNED.
        obstacle_accelerations: (K, 3) their accelerations [m/s^2], read by the safety filter's
            barriers; ``None`` means zero.
    """

    time: float
    obstacle_positions: np.ndarray
    obstacle_velocities: np.ndarray
    obstacle_radii: np.ndarray
    task_velocity: np.ndarray
    obstacle_accelerations: np.ndarray | None = None

    def __post_init__(self) -> None:
        """Checks shapes, finiteness and signs once, where a caller's data enters (a
        :class:`CollidabilityError` names the field); :meth:`trusted` skips this."""
        K = np.shape(self.obstacle_positions)[0] if np.ndim(self.obstacle_positions) == 2 else -1
        fields = {"obstacle_positions": (K, 3), "obstacle_velocities": (K, 3), "obstacle_radii": (K,)}
        if self.obstacle_accelerations is not None:
            fields["obstacle_accelerations"] = (K, 3)
        for name, shape in fields.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if K < 0 or value.shape != shape:
                raise CollidabilityError(f"SceneSample.{name}: shape {value.shape}; expected "
                                         f"{'(K, 3)' if K < 0 else shape} for K = {max(K, 0)} obstacles "
                                         "(obstacle_positions sets K)")
            if not np.all(np.isfinite(value)):
                raise CollidabilityError(f"SceneSample.{name}: non-finite entries {value.tolist()}")
            setattr(self, name, value)
        if np.any(self.obstacle_radii < 0):
            raise CollidabilityError(f"SceneSample.obstacle_radii: must be >= 0 m, got {self.obstacle_radii.tolist()}")
        task_velocity = np.asarray(self.task_velocity, dtype=float)
        if task_velocity.ndim != 1 or not np.all(np.isfinite(task_velocity)):
            raise CollidabilityError(f"SceneSample.task_velocity: expected a finite vector of the task's rows, "
                                     f"got {task_velocity.tolist()}")
        self.task_velocity = task_velocity
        if not np.isfinite(self.time):
            raise CollidabilityError(f"SceneSample.time: must be finite, got {self.time}")

    @classmethod
    def trusted(cls, time: float, obstacle_positions: np.ndarray, obstacle_velocities: np.ndarray,
                obstacle_radii: np.ndarray, task_velocity: np.ndarray,
                obstacle_accelerations: np.ndarray | None = None) -> SceneSample:
        """The control loop's constructor: no checks, for arrays checked where they entered
        (the obstacle set's construction, ``ReactiveController.set_obstacles``)."""
        scene = cls.__new__(cls)
        scene.time, scene.obstacle_positions, scene.obstacle_velocities = time, obstacle_positions, obstacle_velocities
        scene.obstacle_radii, scene.task_velocity = obstacle_radii, task_velocity
        scene.obstacle_accelerations = obstacle_accelerations
        return scene


class MeasureResult(NamedTuple):
    """A measure's value and its gradient (nv,) with respect to the joint configuration."""

    value: float
    gradient: np.ndarray


class Measure(ABC):
    """A scalar ``m(theta, t)`` read from a :class:`RobotState`; never recomputes kinematics."""

    name: str = "measure"
    #: Set by :meth:`evaluate`: True when some link penetrates an obstacle (reported per step).
    penetration: bool = False

    @abstractmethod
    def evaluate(self, state: RobotState, scene: SceneSample) -> MeasureResult:
        """Value and gradient at the state's configuration (tangent-space gradient, size nv)."""


def soft_inverse(distance, floor: float):
    """``1 / d`` for ``d >= floor``, else its tangent line ``2 / floor - d / floor^2``.

    Finite for every ``d`` (including ``d <= 0``, penetration), continuous with a continuous
    first derivative at ``floor``, and growing as ``d`` decreases. Works on complex input
    (the branch is chosen on the real part).
    """
    d = np.asarray(distance)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.where(d.real >= floor, 1.0 / np.where(d.real >= floor, d, 1.0), 2.0 / floor - d / floor**2)


def soft_inverse_derivative(distance, floor: float):
    d = np.asarray(distance, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(d >= floor, -1.0 / np.where(d >= floor, d, 1.0) ** 2, -1.0 / floor**2)
