"""Sphere obstacles (Eqs. 8-9) and their motion: static, uniform velocity, timed waypoints."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .errors import CollidabilityError


class Motion(ABC):
    """Position, velocity and acceleration of an obstacle centre in the world frame at time t [s]."""

    @abstractmethod
    def position(self, t: float) -> np.ndarray:
        """(3,) the centre at ``t`` [s], world frame [m]."""

    @abstractmethod
    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""

    def acceleration(self, t: float) -> np.ndarray:
        """[m/s^2]; zero for the motions here (the waypoints' velocity jumps are impulses, left out)."""
        return np.zeros(3)


@dataclass(frozen=True)
class StaticMotion(Motion):
    """An obstacle at rest.

    Attributes:
        position_world: (3,) its centre in the world frame [m].
    """

    position_world: np.ndarray

    def position(self, t: float) -> np.ndarray:
        """(3,) the centre at ``t`` [s], world frame [m]."""
        return np.asarray(self.position_world, dtype=float)

    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""
        return np.zeros(3)


@dataclass(frozen=True)
class UniformMotion(Motion):
    """``x(t) = start + velocity (t - t0)``: the paper's obstacles (Section 4).

    Attributes:
        start_world: (3,) the centre at ``t0``, world frame [m].
        velocity_world: (3,) the constant velocity, world frame [m/s].
        t0: the time of ``start_world`` [s].
    """

    start_world: np.ndarray
    velocity_world: np.ndarray
    t0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_world", np.asarray(self.start_world, dtype=float).reshape(3))
        object.__setattr__(self, "velocity_world", np.asarray(self.velocity_world, dtype=float).reshape(3))

    def position(self, t: float) -> np.ndarray:
        """(3,) the centre at ``t`` [s], world frame [m]."""
        return self.start_world + self.velocity_world * (t - self.t0)

    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""
        return self.velocity_world


class WaypointMotion(Motion):
    """Piecewise-linear through timed waypoints; at rest before the first and after the last.

    The velocity on ``[t_i, t_{i+1})`` is that segment's constant velocity.

    Args:
        times: (n,) strictly increasing times [s], n >= 2.
        positions_world: (n, 3) the centre at each time, world frame [m].
    """

    def __init__(self, times: npt.ArrayLike, positions_world: npt.ArrayLike) -> None:
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.positions = np.asarray(positions_world, dtype=float).reshape(-1, 3)
        if len(self.times) != len(self.positions) or len(self.times) < 2:
            raise CollidabilityError(
                f"waypoint motion needs at least 2 times and as many positions, got {len(self.times)} times "
                f"and {len(self.positions)} positions"
            )
        if np.any(np.diff(self.times) <= 0):
            raise CollidabilityError(f"waypoint times must increase strictly, got {self.times.tolist()}")

    def _segment(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))

    def position(self, t: float) -> np.ndarray:
        """(3,) the centre at ``t`` [s], world frame [m]."""
        return np.array([np.interp(t, self.times, self.positions[:, i]) for i in range(3)])

    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""
        if t < self.times[0] or t >= self.times[-1]:
            return np.zeros(3)
        i = self._segment(t)
        return (self.positions[i + 1] - self.positions[i]) / (self.times[i + 1] - self.times[i])


@dataclass(frozen=True)
class SphereObstacle:
    """A sphere bounding an obstacle (Eq. 8).

    Attributes:
        radius: the sphere's radius ``r_j`` [m], > 0.
        motion: how its centre moves (:class:`StaticMotion`, :class:`UniformMotion`,
            :class:`WaypointMotion`, or any :class:`Motion`).
        name: a name for messages, logs and the playback.
    """

    radius: float
    motion: Motion
    name: str = "obstacle"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise CollidabilityError(f"obstacle {self.name!r}: radius must be positive, got {self.radius}")


class ObstacleSet:
    """K sphere obstacles; :meth:`sample` fills preallocated (K, 3) position and velocity arrays,
    :meth:`accelerations` the (K, 3) accelerations that the safety filter's barriers read.

    Args:
        obstacles: the :class:`SphereObstacle` s, in the order every (K, ...) array follows.

    Attributes:
        radii: (K,) radii [m]; ``names``: their names.
    """

    def __init__(self, obstacles: Sequence[SphereObstacle]) -> None:
        self.obstacles = list(obstacles)
        self.radii = np.array([o.radius for o in self.obstacles], dtype=float)
        self.names = [o.name for o in self.obstacles]
        self.positions = np.zeros((len(self.obstacles), 3))
        self.velocities = np.zeros((len(self.obstacles), 3))
        self._accelerations = np.zeros((len(self.obstacles), 3))
        uniform = [o.motion for o in self.obstacles if type(o.motion) is UniformMotion]
        self._uniform: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if uniform and len(uniform) == len(self.obstacles):
            self.velocities[:] = [m.velocity_world for m in uniform]
            self._uniform = (np.array([m.start_world for m in uniform]), self.velocities.copy(),
                             np.array([m.t0 for m in uniform], dtype=float))

    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def uniform_motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(starts (K, 3) [m], velocities (K, 3) [m/s], t0 (K,) [s])`` when every obstacle moves
        uniformly (then none accelerates), world frame; ``None`` otherwise."""
        return self._uniform

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3) centres and (K, 3) velocities in the world frame at time t.

        The arrays are this set's buffers (the control loop allocates nothing per step): the next
        call overwrites them, so copy what you keep.
        """
        if self._uniform is not None:  # every obstacle in uniform motion: one vector operation
            start, velocity, t0 = self._uniform
            np.multiply(velocity, (t - t0)[:, None], out=self.positions)
            self.positions += start
            self.velocities[:] = velocity
            return self.positions, self.velocities
        for i, obstacle in enumerate(self.obstacles):
            self.positions[i] = obstacle.motion.position(t)
            self.velocities[i] = obstacle.motion.velocity(t)
        return self.positions, self.velocities

    def sample_grid(self, times: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(n, K, 3) centres and velocities at each of ``times`` (n,), as :meth:`sample` gives them
        one at a time (new arrays; for the compiled loop)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        K = len(self.obstacles)
        if self._uniform is not None:
            start, velocity, t0 = self._uniform
            positions = velocity[None, :, :] * (times[:, None] - t0[None, :])[:, :, None] + start[None]
            return positions, np.broadcast_to(velocity, (len(times), K, 3)).copy()
        positions, velocities = np.zeros((len(times), K, 3)), np.zeros((len(times), K, 3))
        for i, t in enumerate(times):
            for j, obstacle in enumerate(self.obstacles):
                positions[i, j] = obstacle.motion.position(float(t))
                velocities[i, j] = obstacle.motion.velocity(float(t))
        return positions, velocities

    def accelerations(self, t: float) -> np.ndarray:
        """(K, 3) centre accelerations in the world frame at time t [m/s^2] (a preallocated buffer)."""
        if self._uniform is None:
            for i, obstacle in enumerate(self.obstacles):
                self._accelerations[i] = obstacle.motion.acceleration(t)
        return self._accelerations
