"""The toolkit's exceptions: one root class, one subclass per kind of bad input."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .simulation import SimulationLog


class CollidabilityError(Exception):
    """Root of every error this toolkit raises on purpose."""


class CollidabilityWarning(UserWarning):
    """A warning of this toolkit: an input it changed or doubts, or a setting that will not
    behave in a robot's loop as it does in simulation (``warnings.simplefilter("error",
    CollidabilityWarning)`` turns them into errors)."""


def _choices(valid: Iterable[str], limit: int = 40) -> str:
    valid = list(valid)
    shown = ", ".join(repr(v) for v in valid[:limit])
    more = f", ... ({len(valid) - limit} more)" if len(valid) > limit else ""
    return f"valid choices: {shown}{more}" if valid else "there are no valid choices"


class RobotLoadError(CollidabilityError):
    """A robot description could not be found, parsed or loaded."""


class InvalidFrame(CollidabilityError):
    """A frame or link name that the model does not have."""

    def __init__(self, name: str, valid: Iterable[str], what: str = "frame") -> None:
        self.name = name
        self.valid = list(valid)
        super().__init__(f"unknown {what} {name!r}; {_choices(self.valid)}")


class InvalidJoint(CollidabilityError):
    """A joint name that the model does not have, or one the toolkit cannot use."""

    def __init__(self, name: str, valid: Iterable[str], reason: str | None = None) -> None:
        self.name = name
        self.valid = list(valid)
        msg = reason if reason else f"unknown joint {name!r}"
        super().__init__(f"{msg}; {_choices(self.valid)}")


class InvalidState(CollidabilityError):
    """A joint state with the wrong size or non-finite entries."""


class ObstacleInsideLink(CollidabilityError):
    """An obstacle starts inside a link's geometry."""


class ConfigError(CollidabilityError):
    """An experiment configuration that does not validate. The message names the key path."""


#: A joint-velocity norm ``|thetadot|`` above this [rad/s] is taken as divergence (every loop's check).
DIVERGENCE_SPEED = 1e3


class SimulationDiverged(CollidabilityError):
    """The simulation produced NaN or diverged. ``log`` holds every step computed before it."""

    def __init__(self, message: str, log: SimulationLog | None = None, step: int | None = None) -> None:
        self.log = log
        self.step = step
        super().__init__(message)


def check_finite(name: str, value: object, size: int | None = None) -> None:
    """Raise :class:`InvalidState` if ``value`` has the wrong size or any non-finite entry."""
    import math

    import numpy as np

    arr = np.asarray(value, dtype=float)
    if size is not None and arr.shape != (size,):
        raise InvalidState(f"{name} must have shape ({size},), got {arr.shape}")
    if math.isfinite(arr.sum()):  # the control loop's path: one reduction; NaN and inf fail it
        return
    if not np.isfinite(arr).all():  # the sum was NaN or inf: a bad entry, or finite entries near 1e308 overflowing
        bad = np.flatnonzero(~np.isfinite(arr.ravel())).tolist()
        raise InvalidState(f"{name} has non-finite entries at indices {bad}: {arr.ravel()[bad]}")
