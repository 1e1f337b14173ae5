"""The measure interface: a scalar of the joint configuration and its gradient."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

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
