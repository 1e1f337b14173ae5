"""Desired end-effector trajectories: each gives x_d, xdot_d and xddot_d at time t.

Positions are in the world frame [m]. Pose trajectories add an orientation ``R_d`` and the
angular velocity and acceleration in the world frame (LOCAL_WORLD_ALIGNED). After its
duration a trajectory holds its final value at rest.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..errors import CollidabilityError


@dataclass
class TaskSample:
    """Desired task at one time: position (3,), velocity, acceleration; rotation if a pose.

    A :class:`collidability.tasks.Task` picks its rows (``task.desired_velocity(sample)``).

    Attributes:
        position: (3,) ``x_d``, world frame [m]; ``velocity`` [m/s] and ``acceleration`` [m/s^2]
            its rates.
        rotation: (3, 3) the desired orientation ``R_d`` (world frame), or ``None`` for a position task;
            ``angular_velocity`` [rad/s] and ``angular_acceleration`` [rad/s^2] its rates, world frame.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None
    angular_acceleration: np.ndarray | None = None


class Trajectory(ABC):
    """A desired position path ``x_d(t)``; ``duration`` [s] after which it rests."""

    duration: float

    @abstractmethod
    def sample(self, t: float) -> TaskSample:
        """The desired position, velocity and acceleration at ``t`` [s] (world frame); at rest after
        ``duration``."""

    def sample_into(self, t: float, out: np.ndarray) -> None:
        """:meth:`sample`'s position, velocity and acceleration at ``t`` [s] written into the rows
        of ``out`` (3, 3) (world frame), for a control loop that allocates nothing per step. This
        default calls :meth:`sample`; the lines write the same numbers directly."""
        sample = self.sample(t)
        out[0], out[1], out[2] = sample.position, sample.velocity, sample.acceleration

    def sample_grid(self, times: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations (n, 3) at each of ``times`` (n,), as
        :meth:`sample` gives them one at a time (for the compiled loop, which reads a whole run's
        samples from arrays). This default calls :meth:`sample` per time; subclasses vectorise."""
        times = np.asarray(times, dtype=float).reshape(-1)
        out = np.zeros((3, len(times), 3))
        for i, t in enumerate(times):
            sample = self.sample(float(t))
            out[0, i], out[1, i], out[2, i] = sample.position, sample.velocity, sample.acceleration
        return out[0], out[1], out[2]


def _check_duration(duration: float) -> float:
    if not (np.isfinite(duration) and duration > 0):
        raise CollidabilityError(f"trajectory duration must be positive, got {duration}")
    return float(duration)


class _ProfileLine(Trajectory):
    """``x_d = start + s(t) displacement`` for a scalar profile s: 0 -> 1."""

    def __init__(self, start: npt.ArrayLike, displacement: npt.ArrayLike, duration: float) -> None:
        self.start = np.asarray(start, dtype=float).reshape(3)
        self.displacement = np.asarray(displacement, dtype=float).reshape(3)
        self.duration = _check_duration(duration)

    @abstractmethod
    def profile(self, t: float) -> tuple[float, float, float]:
        """``(s, ds/dt, d2s/dt2)`` of the progress ``s: 0 -> 1`` at ``t`` in ``[0, duration]``."""

    def profile_grid(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`profile` at each of ``t`` (n,) in ``[0, duration]``; by default one call per entry."""
        return tuple(np.array(column) for column in zip(*(self.profile(float(x)) for x in t)))  # type: ignore[return-value]

    def sample(self, t: float) -> TaskSample:
        """The desired sample at ``t`` [s] (world frame); at rest after ``duration``."""
        s, ds, dds = self.profile(min(max(t, 0.0), self.duration)) if t < self.duration else (1.0, 0.0, 0.0)
        return TaskSample(self.start + s * self.displacement, ds * self.displacement, dds * self.displacement)

    def sample_into(self, t: float, out: np.ndarray) -> None:
        """:meth:`sample` into ``out`` (3, 3), in Python floats: the same products and sums."""
        s, ds, dds = self.profile(min(max(t, 0.0), self.duration)) if t < self.duration else (1.0, 0.0, 0.0)
        x0, x1, x2 = self.start.tolist()
        d0, d1, d2 = self.displacement.tolist()
        out[0, 0], out[0, 1], out[0, 2] = x0 + s * d0, x1 + s * d1, x2 + s * d2
        out[1, 0], out[1, 1], out[1, 2] = ds * d0, ds * d1, ds * d2
        out[2, 0], out[2, 1], out[2, 2] = dds * d0, dds * d1, dds * d2

    def sample_grid(self, times: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.asarray(times, dtype=float).reshape(-1)
        s, ds, dds = (np.asarray(x, dtype=float).reshape(-1) for x in self.profile_grid(np.clip(times, 0.0, self.duration)))
        after = times >= self.duration
        s, ds, dds = np.where(after, 1.0, s), np.where(after, 0.0, ds), np.where(after, 0.0, dds)
        return (self.start + s[:, None] * self.displacement, ds[:, None] * self.displacement,
                dds[:, None] * self.displacement)


class BangBangLine(_ProfileLine):
    """The paper's straight line (Section 4): constant acceleration, then equal deceleration.

    Starts and ends at rest. Give ``displacement`` [m], or ``acceleration`` [m/s^2]; then
    ``displacement = acceleration * duration^2 / 4``. Arguments in the order of
    :class:`MinimumJerkLine`: ``BangBangLine(start, displacement, duration)`` or
    ``BangBangLine(start, duration=T, acceleration=a)``.

    Args:
        start: (3,) the start position, world frame [m].
        displacement: (3,) the line's displacement, world frame [m].
        duration: ``T`` [s].
        acceleration: (3,) the first half's acceleration, world frame [m/s^2].
    """

    def __init__(self, start: npt.ArrayLike, displacement: npt.ArrayLike | None = None, duration: float | None = None,
                 acceleration: npt.ArrayLike | None = None) -> None:
        if (displacement is None) == (acceleration is None):
            raise CollidabilityError("BangBangLine takes exactly one of displacement or acceleration")
        if duration is None:
            raise CollidabilityError("BangBangLine needs a duration [s]")
        duration = _check_duration(duration)
        if displacement is None:
            displacement = np.asarray(acceleration, dtype=float) * duration**2 / 4.0
        super().__init__(start, displacement, duration)

    @property
    def acceleration(self) -> np.ndarray:
        """(3,) the first half's acceleration, world frame [m/s^2]."""
        return 4.0 * self.displacement / self.duration**2

    def profile(self, t: float) -> tuple[float, float, float]:
        """``(s, ds/dt, d2s/dt2)`` of the progress at ``t`` [s]."""
        T = self.duration
        a = 4.0 / T**2
        if t < T / 2:
            return 0.5 * a * t * t, a * t, a
        r = T - t
        return 1.0 - 0.5 * a * r * r, a * r, -a

    def profile_grid(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.duration
        a = 4.0 / T**2
        first, r = t < T / 2, T - t
        return (np.where(first, 0.5 * a * t * t, 1.0 - 0.5 * a * r * r), np.where(first, a * t, a * r),
                np.where(first, a, -a))


class MinimumJerkLine(_ProfileLine):
    """Straight line with the minimum-jerk profile ``s = 10 u^3 - 15 u^4 + 6 u^5``, ``u = t / T``.

    Args:
        start: (3,) the start position, world frame [m].
        displacement: (3,) the line's displacement, world frame [m].
        duration: ``T`` [s]; the path rests at ``start + displacement`` after it.
    """

    def profile(self, t: float) -> tuple[float, float, float]:
        """``(s, ds/dt, d2s/dt2)`` of the progress at ``t`` [s]."""
        T = self.duration
        u = t / T
        return (10 * u**3 - 15 * u**4 + 6 * u**5, (30 * u**2 - 60 * u**3 + 30 * u**4) / T,
                (60 * u - 180 * u**2 + 120 * u**3) / T**2)

    def profile_grid(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.profile(t)  # type: ignore[arg-type, return-value]  # the same arithmetic, elementwise


class WaypointPath(Trajectory):
    """A C2 path through timed waypoints (clamped cubic spline: at rest at both ends).

    Args:
        times: (n,) strictly increasing times [s] from 0, n >= 2.
        positions: (n, 3) the positions at those times, world frame [m].
    """

    def __init__(self, times: npt.ArrayLike, positions: npt.ArrayLike) -> None:
        from scipy.interpolate import CubicSpline

        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        if len(self.times) < 2 or len(self.times) != len(self.positions):
            raise CollidabilityError(
                f"a waypoint path needs at least 2 times and as many positions, got {len(self.times)} and "
                f"{len(self.positions)}")
        if np.any(np.diff(self.times) <= 0) or self.times[0] < 0:
            raise CollidabilityError(f"waypoint times must start >= 0 and increase, got {self.times.tolist()}")
        self.duration = float(self.times[-1])
        self._spline = CubicSpline(self.times, self.positions, bc_type="clamped")

    def sample(self, t: float) -> TaskSample:
        """The desired sample at ``t`` [s] (world frame); at rest after ``duration``."""
        tc = min(max(t, self.times[0]), self.times[-1])
        if t <= self.times[0] or t >= self.times[-1]:
            return TaskSample(self._spline(tc), np.zeros(3), np.zeros(3))
        return TaskSample(self._spline(tc), self._spline(tc, 1), self._spline(tc, 2))


class PoseTrajectory(Trajectory):
    """A position trajectory plus an orientation interpolated on SO(3).

    ``R_d(t) = R_0 exp(s(t) log(R_0^T R_1))`` with ``s`` following the position trajectory's
    own progress (a minimum-jerk profile over its duration). Angular velocity and
    acceleration are in the world frame.

    Args:
        position: the position's :class:`Trajectory`.
        start_rotation: (3, 3) ``R_0``, the end-effector's orientation at the start (world frame).
        end_rotation: (3, 3) ``R_1``, the orientation at the end.
    """

    def __init__(self, position: Trajectory, start_rotation: npt.ArrayLike, end_rotation: npt.ArrayLike) -> None:
        self.position = position
        self.duration = position.duration
        self.R0 = np.asarray(start_rotation, dtype=float).reshape(3, 3)
        R1 = np.asarray(end_rotation, dtype=float).reshape(3, 3)
        self.axis_angle = pin.log3(self.R0.T @ R1)
        self._profile = MinimumJerkLine(np.zeros(3), np.zeros(3), self.duration)

    def sample(self, t: float) -> TaskSample:
        """The desired sample at ``t`` [s] (world frame); at rest after ``duration``."""
        sample = self.position.sample(t)
        if t >= self.duration:
            s, ds, dds = 1.0, 0.0, 0.0
        else:
            s, ds, dds = self._profile.profile(max(t, 0.0))
        sample.rotation = self.R0 @ pin.exp3(s * self.axis_angle)
        axis_world = self.R0 @ self.axis_angle
        sample.angular_velocity = ds * axis_world
        sample.angular_acceleration = dds * axis_world
        return sample
