"""The measure interface: a scalar of the joint configuration and its gradient."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from ..errors import CollidabilityError
from ..obstacles import ObstacleSample
from ..state import RobotState


class SceneSample:
    """What a measure sees of the world at time ``time`` [s], all in the world frame: the scene's
    :class:`~collidability.obstacles.ObstacleSample` and the task's desired velocity.

    The constructor is the checked sphere shorthand, for data that enters from a caller: K sphere
    centres, velocities and radii (and accelerations); a :class:`CollidabilityError` names a bad
    field. The control loops build theirs with :meth:`trusted` from a scene's sample.

    Args:
        time: [s], finite.
        obstacle_positions: (K, 3) sphere centres ``x_jc`` [m].
        obstacle_velocities: (K, 3) their velocities ``xdot_jc`` [m/s].
        obstacle_radii: (K,) radii ``r_j`` [m], >= 0.
        task_velocity: (m,) desired task velocity ``xdot_d`` (Eq. 15), LOCAL_WORLD_ALIGNED.
        obstacle_accelerations: (K, 3) their accelerations [m/s^2], read by the safety filter's
            barriers; ``None`` means zero.

    Attributes:
        time: [s]; ``obstacles``: the :class:`~collidability.obstacles.ObstacleSample`;
        ``task_velocity``: (m,) as above; ``spheres``, ``half_spaces`` and ``primitives``: the sample's blocks.
    """

    __slots__ = ("half_spaces", "obstacles", "primitives", "spheres", "task_velocity", "time")

    def __init__(self, time: float, obstacle_positions: np.ndarray, obstacle_velocities: np.ndarray,
                 obstacle_radii: np.ndarray, task_velocity: np.ndarray,
                 obstacle_accelerations: np.ndarray | None = None) -> None:
        K = np.shape(obstacle_positions)[0] if np.ndim(obstacle_positions) == 2 else -1
        given = {"obstacle_positions": (obstacle_positions, (K, 3)), "obstacle_velocities": (obstacle_velocities, (K, 3)),
                 "obstacle_radii": (obstacle_radii, (K,))}
        if obstacle_accelerations is not None:
            given["obstacle_accelerations"] = (obstacle_accelerations, (K, 3))
        checked = {}
        for name, (raw, shape) in given.items():
            value = np.asarray(raw, dtype=float)
            if K < 0 or value.shape != shape:
                raise CollidabilityError(f"SceneSample.{name}: shape {value.shape}; expected "
                                         f"{'(K, 3)' if K < 0 else shape} for K = {max(K, 0)} obstacles "
                                         "(obstacle_positions sets K)")
            if not np.all(np.isfinite(value)):
                raise CollidabilityError(f"SceneSample.{name}: non-finite entries {value.tolist()}")
            checked[name] = value
        if np.any(checked["obstacle_radii"] < 0):
            raise CollidabilityError(f"SceneSample.obstacle_radii: must be >= 0 m, got "
                                     f"{checked['obstacle_radii'].tolist()}")
        task_velocity = np.asarray(task_velocity, dtype=float)
        if task_velocity.ndim != 1 or not np.all(np.isfinite(task_velocity)):
            raise CollidabilityError(f"SceneSample.task_velocity: expected a finite vector of the task's rows, "
                                     f"got {task_velocity.tolist()}")
        if not np.isfinite(time):
            raise CollidabilityError(f"SceneSample.time: must be finite, got {time}")
        obstacles = ObstacleSample.spheres_only(checked["obstacle_positions"], checked["obstacle_velocities"],
                                                checked["obstacle_radii"], checked.get("obstacle_accelerations"))
        self.time, self.obstacles, self.task_velocity = float(time), obstacles, task_velocity
        self.spheres, self.half_spaces, self.primitives = obstacles.spheres, obstacles.half_spaces, obstacles.primitives

    @classmethod
    def trusted(cls, time: float, obstacles: ObstacleSample, task_velocity: np.ndarray) -> SceneSample:
        """The control loop's constructor: no checks, for a scene's sample (checked where its
        obstacles entered: the scene's construction, ``ReactiveController.set_obstacles``)."""
        scene = cls.__new__(cls)
        scene.time, scene.obstacles, scene.task_velocity = time, obstacles, task_velocity
        scene.spheres, scene.half_spaces, scene.primitives = obstacles.spheres, obstacles.half_spaces, obstacles.primitives
        return scene

    @classmethod
    def of_spheres(cls, time: float, positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray,
                   task_velocity: np.ndarray, accelerations: np.ndarray | None = None) -> SceneSample:
        """:meth:`trusted` for K spheres given as arrays (kept, not copied; unchecked)."""
        return cls.trusted(time, ObstacleSample.spheres_only(positions, velocities, radii, accelerations),
                           task_velocity)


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
