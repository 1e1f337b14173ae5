"""How an obstacle moves: its pose, twist and acceleration at time t.

A motion moves the obstacle's frame: its origin (a sphere's centre, Eq. 8) and its orientation.
Poses are ``(7,)`` vectors ``[x, y, z, qx, qy, qz, qw]``: position [m] and unit quaternion in
x, y, z, w order (Pinocchio's and ROS's), world frame. Twists are ``(6,)`` ``[v, w]``: the
origin's linear velocity [m/s] and the angular velocity [rad/s], both in world axes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..errors import CollidabilityError

_IDENTITY = np.eye(3)


def rotation_matrix(value: npt.ArrayLike | None, where: str) -> np.ndarray:
    """(3, 3) rotation from ``None`` (identity) or a matrix; refuses one that is not a rotation,
    naming ``where``."""
    if value is None:
        return _IDENTITY.copy()
    rotation = np.asarray(value, dtype=float)
    if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)) or \
            not np.allclose(rotation.T @ rotation, _IDENTITY, atol=1e-9) or np.linalg.det(rotation) < 0:
        raise CollidabilityError(f"{where}: expected a (3, 3) rotation matrix (orthonormal, det +1), got "
                                 f"{rotation.tolist()}")
    return rotation


def quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    """(4,) the unit quaternion ``[qx, qy, qz, qw]`` of a (3, 3) rotation, with ``qw >= 0``."""
    coeffs = pin.Quaternion(rotation).coeffs().copy()
    return -coeffs if coeffs[3] < 0 else coeffs


def quaternion_matrices(quaternions: np.ndarray) -> np.ndarray:
    """(..., 3, 3) the rotations of unit quaternions (..., 4) ``[qx, qy, qz, qw]``."""
    x, y, z, w = np.moveaxis(np.asarray(quaternions, dtype=float), -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


class Motion(ABC):
    """Pose, twist and acceleration of an obstacle's frame in the world frame at time t [s].

    Subclasses give :meth:`position` and :meth:`velocity` of the origin; the orientation defaults
    to the identity and the angular terms to zero (a translating obstacle).
    """

    @abstractmethod
    def position(self, t: float) -> np.ndarray:
        """(3,) the origin at ``t`` [s], world frame [m]."""

    @abstractmethod
    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""

    def acceleration(self, t: float) -> np.ndarray:
        """(3,) the origin's acceleration [m/s^2]; zero for the motions here (the waypoints'
        velocity jumps are impulses, left out)."""
        return np.zeros(3)

    def rotation(self, t: float) -> np.ndarray:
        """(3, 3) the orientation at ``t``: world from obstacle frame."""
        return _IDENTITY

    def angular_velocity(self, t: float) -> np.ndarray:
        """(3,) the angular velocity at ``t``, world axes [rad/s]."""
        return np.zeros(3)

    @property
    def turns(self) -> bool:
        """Whether the orientation changes with time (a scene then samples it at every t)."""
        return False

    def pose(self, t: float) -> np.ndarray:
        """(7,) ``[x, y, z, qx, qy, qz, qw]`` at ``t``, world frame (the module docstring)."""
        return np.concatenate([self.position(t), quaternion_xyzw(self.rotation(t))])

    def twist(self, t: float) -> np.ndarray:
        """(6,) ``[v, w]`` at ``t``: the origin's velocity [m/s] and the angular velocity [rad/s], world axes."""
        return np.concatenate([self.velocity(t), self.angular_velocity(t)])


@dataclass(frozen=True)
class StaticMotion(Motion):
    """An obstacle at rest.

    Attributes:
        position_world: (3,) its origin in the world frame [m].
        rotation_world: (3, 3) its orientation, world from obstacle frame; ``None``: the identity.
    """

    position_world: np.ndarray
    rotation_world: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_world", np.asarray(self.position_world, dtype=float).reshape(3))
        object.__setattr__(self, "rotation_world", rotation_matrix(self.rotation_world, "StaticMotion.rotation_world"))

    def position(self, t: float) -> np.ndarray:
        """(3,) the origin at ``t`` [s], world frame [m]."""
        return self.position_world

    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""
        return np.zeros(3)

    def rotation(self, t: float) -> np.ndarray:
        """(3, 3) the orientation: world from obstacle frame."""
        return self.rotation_world  # type: ignore[return-value]


@dataclass(frozen=True)
class UniformMotion(Motion):
    """``x(t) = start + velocity (t - t0)``, turning at a constant rate about its origin: the
    paper's obstacles (Section 4) translate only.

    The orientation is ``R(t) = exp([w] (t - t0)) R0`` for the world-axes angular velocity ``w``.

    Attributes:
        start_world: (3,) the origin at ``t0``, world frame [m].
        velocity_world: (3,) the constant velocity, world frame [m/s].
        t0: the time of ``start_world`` [s].
        angular_velocity_world: (3,) the constant angular velocity, world axes [rad/s]; zero by default.
        start_rotation_world: (3, 3) the orientation at ``t0``; ``None``: the identity.
    """

    start_world: np.ndarray
    velocity_world: np.ndarray
    t0: float = 0.0
    angular_velocity_world: np.ndarray = field(default_factory=lambda: np.zeros(3))
    start_rotation_world: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_world", np.asarray(self.start_world, dtype=float).reshape(3))
        object.__setattr__(self, "velocity_world", np.asarray(self.velocity_world, dtype=float).reshape(3))
        object.__setattr__(self, "angular_velocity_world",
                           np.asarray(self.angular_velocity_world, dtype=float).reshape(3))
        object.__setattr__(self, "start_rotation_world",
                           rotation_matrix(self.start_rotation_world, "UniformMotion.start_rotation_world"))

    @property
    def turns(self) -> bool:
        """Whether the angular velocity is nonzero."""
        return bool(np.any(self.angular_velocity_world))

    def position(self, t: float) -> np.ndarray:
        """(3,) the origin at ``t`` [s], world frame [m]."""
        return self.start_world + self.velocity_world * (t - self.t0)

    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""
        return self.velocity_world

    def rotation(self, t: float) -> np.ndarray:
        """(3, 3) the orientation at ``t``: world from obstacle frame."""
        if not self.turns:
            return self.start_rotation_world  # type: ignore[return-value]
        return pin.exp3(self.angular_velocity_world * (t - self.t0)) @ self.start_rotation_world

    def angular_velocity(self, t: float) -> np.ndarray:
        """(3,) the angular velocity, world axes [rad/s]."""
        return self.angular_velocity_world


class WaypointMotion(Motion):
    """Piecewise-linear through timed waypoints; at rest before the first and after the last.

    The velocity on ``[t_i, t_{i+1})`` is that segment's constant velocity. With ``rotations``,
    the orientation turns on each segment at the constant world angular velocity
    ``w_i = log(R_{i+1} R_i^T) / (t_{i+1} - t_i)`` (the shorter way, under half a turn), so
    ``R(t) = exp([w_i] (t - t_i)) R_i``; without, it stays the identity. The velocity and
    angular velocity jump at the waypoints (impulses, left out of the acceleration).

    Args:
        times: (n,) strictly increasing times [s], n >= 2.
        positions_world: (n, 3) the origin at each time, world frame [m].
        rotations_world: (n, 3, 3) the orientation at each time (world from obstacle frame), or
            ``None``.
    """

    def __init__(self, times: npt.ArrayLike, positions_world: npt.ArrayLike,
                 rotations_world: npt.ArrayLike | None = None) -> None:
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.positions = np.asarray(positions_world, dtype=float).reshape(-1, 3)
        if len(self.times) != len(self.positions) or len(self.times) < 2:
            raise CollidabilityError(
                f"waypoint motion needs at least 2 times and as many positions, got {len(self.times)} times "
                f"and {len(self.positions)} positions"
            )
        if np.any(np.diff(self.times) <= 0):
            raise CollidabilityError(f"waypoint times must increase strictly, got {self.times.tolist()}")
        self.rotations: np.ndarray | None = None
        self._spins = np.zeros((len(self.times) - 1, 3))
        if rotations_world is not None:
            rotations = np.asarray(rotations_world, dtype=float)
            if rotations.shape != (len(self.times), 3, 3):
                raise CollidabilityError(f"waypoint motion: one rotation (3, 3) per time needed, {len(self.times)} "
                                         f"in all, got an array of shape {rotations.shape}")
            self.rotations = np.array([rotation_matrix(R, f"waypoint rotation {i}") for i, R in enumerate(rotations)])
            self._spins = np.array([pin.log3(self.rotations[i + 1] @ self.rotations[i].T)
                                    / (self.times[i + 1] - self.times[i]) for i in range(len(self.times) - 1)])

    @property
    def turns(self) -> bool:
        """Whether any segment turns."""
        return bool(np.any(self._spins))

    def rotation(self, t: float) -> np.ndarray:
        """(3, 3) the orientation at ``t``: world from obstacle frame."""
        if self.rotations is None:
            return _IDENTITY
        if t <= self.times[0]:
            return self.rotations[0]
        if t >= self.times[-1]:
            return self.rotations[-1]
        i = self._segment(t)
        return pin.exp3(self._spins[i] * (t - self.times[i])) @ self.rotations[i]

    def angular_velocity(self, t: float) -> np.ndarray:
        """(3,) the segment's angular velocity at ``t``, world axes [rad/s] (zero outside the waypoints)."""
        if t < self.times[0] or t >= self.times[-1]:
            return np.zeros(3)
        return self._spins[self._segment(t)].copy()

    def _segment(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))

    def position(self, t: float) -> np.ndarray:
        """(3,) the origin at ``t`` [s], world frame [m]."""
        return np.array([np.interp(t, self.times, self.positions[:, i]) for i in range(3)])

    def velocity(self, t: float) -> np.ndarray:
        """(3,) its velocity at ``t``, world frame [m/s]."""
        if t < self.times[0] or t >= self.times[-1]:
            return np.zeros(3)
        i = self._segment(t)
        return (self.positions[i + 1] - self.positions[i]) / (self.times[i + 1] - self.times[i])
