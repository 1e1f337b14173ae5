"""Physics engines that advance the arm's state under a torque held over one step.

The simulator's data flow is state -> controller -> filter -> engine -> recorder; an engine
only integrates. :class:`PinocchioEngine` integrates Eq. 40 with Pinocchio's ABA (the
reference). :class:`~collidability.engines.mujoco_engine.MujocoEngine` (``pip install
"collidability[mujoco]"``) steps the same model in MuJoCo, whose obstacles are mocap spheres that
really collide with the links.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError

ENGINES = ("pinocchio", "mujoco")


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


class PinocchioEngine(Engine):
    """``M thetaddot + N = tau`` (Eq. 40) by Pinocchio's ABA, with RK4 or semi-implicit Euler.

    Obstacles do not act on the arm: a collision is only measured. No joint damping, friction
    or position stop acts either; joint-limit crossings are recorded by the simulator.
    """

    name = "pinocchio"

    def __init__(self, model: pin.Model, dt: float, integrator: str = "rk4") -> None:
        from ..simulation import INTEGRATORS, integrate_step  # the simulator imports this module

        if integrator not in INTEGRATORS:
            raise CollidabilityError(f"unknown integrator {integrator!r}; valid choices: {list(INTEGRATORS)}")
        self.model, self.data, self.dt, self.integrator = model, model.createData(), float(dt), integrator
        self._integrate = integrate_step

    def step(self, q, v, tau, t):
        return self._integrate(self.model, self.data, q, v, tau, self.dt, self.integrator)


def make_engine(name: str, robot, obstacles, dt: float, integrator: str = "rk4") -> Engine:
    """The engine called ``name`` (``"pinocchio"`` or ``"mujoco"``) for ``robot`` among ``obstacles``."""
    if name == "pinocchio":
        return PinocchioEngine(robot.model, dt, integrator)
    if name == "mujoco":
        from .mujoco_engine import MujocoEngine

        return MujocoEngine(robot, obstacles, dt, integrator)
    raise CollidabilityError(f"unknown engine {name!r}; valid choices: {list(ENGINES)}")


__all__ = ["ENGINES", "Engine", "PinocchioEngine", "make_engine"]
