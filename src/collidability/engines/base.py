"""The interface of a physics engine: one step of ``dt`` under a torque held over the step."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

ENGINES = ("pinocchio", "mujoco")
BACKENDS = ("compiled", "python")  # PinocchioEngine's


class Engine(ABC):
    """One step of ``dt`` [s] from ``(q, v)`` under ``tau`` held constant (zero-order hold).

    Attributes:
        name: ``"pinocchio"`` or ``"mujoco"``.
        contacts: Link-obstacle contacts the last step resolved (0 for an engine without contact).
        penetration: Their deepest penetration in the last step [m] (0 without contact).
    """

    name: str = "engine"
    contacts: int = 0
    penetration: float = 0.0

    @abstractmethod
    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` at ``t + dt``; ``q`` in Pinocchio's configuration space."""
