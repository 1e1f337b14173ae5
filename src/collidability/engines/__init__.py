"""Physics engines that advance the arm's state under a torque held over one step.

The simulator's data flow is state -> controller -> filter -> engine -> recorder; an engine
only integrates. :class:`PinocchioEngine` integrates Eq. 40 with Pinocchio's ABA (the
reference). :class:`~collidability.engines.mujoco_engine.MujocoEngine` (``pip install
"collidability[mujoco]"``) steps the same model in MuJoCo, whose obstacles are mocap spheres that
really collide with the links.
"""

from __future__ import annotations

import pinocchio as pin

from ..errors import CollidabilityError
from .base import BACKENDS, ENGINES, Engine
from .chain import ChainDynamics, unsupported_reason
from .integration import INTEGRATORS, integrate_step


class PinocchioEngine(Engine):
    """``M thetaddot + N = tau`` (Eq. 40) by the articulated-body algorithm, with RK4 or
    semi-implicit Euler.

    ``backend="compiled"`` (the default) integrates a step in one compiled call
    (:class:`collidability.engines.chain.ChainDynamics`) when every joint is a revolute, prismatic
    or continuous one, and otherwise, or with ``backend="python"``, by Pinocchio's ``aba`` and
    ``integrate`` (:func:`collidability.engines.integration.integrate_step`, the reference; the two agree
    to 1e-10 over hundreds of steps). ``self.backend`` says which runs, and ``fallback_reason`` why
    the compiled one does not.

    Obstacles do not act on the arm: a collision is only measured. No joint damping, friction
    or position stop acts either; joint-limit crossings are recorded by the simulator.
    """

    name = "pinocchio"

    def __init__(self, model: pin.Model, dt: float, integrator: str = "rk4", backend: str = "compiled") -> None:
        if integrator not in INTEGRATORS:
            raise CollidabilityError(f"unknown integrator {integrator!r}; valid choices: {list(INTEGRATORS)}")
        if backend not in BACKENDS:
            raise CollidabilityError(f"unknown engine backend {backend!r}; valid choices: {list(BACKENDS)}")
        self.model, self.data, self.dt, self.integrator = model, model.createData(), float(dt), integrator
        self._integrate = integrate_step
        self.fallback_reason = unsupported_reason(model) if backend == "compiled" else None
        self._chain = ChainDynamics(model) if backend == "compiled" and self.fallback_reason is None else None
        self.backend = "compiled" if self._chain is not None else "python"

    @property
    def chain(self) -> ChainDynamics | None:
        """The compiled chain that steps the arm (``None`` on the Python backend)."""
        return self._chain

    def step(self, q, v, tau, t):
        if self._chain is not None:
            return self._chain.step(q, v, tau, self.dt, self.integrator)
        return self._integrate(self.model, self.data, q, v, tau, self.dt, self.integrator)


def make_engine(name: str, robot, obstacles, dt: float, integrator: str = "rk4", backend: str = "compiled") -> Engine:
    """The engine called ``name`` (``"pinocchio"`` or ``"mujoco"``) for ``robot`` among ``obstacles``
    (``backend``: the Pinocchio engine's, see :class:`PinocchioEngine`)."""
    if name == "pinocchio":
        return PinocchioEngine(robot.model, dt, integrator, backend)
    if name == "mujoco":
        from .mujoco_engine import MujocoEngine

        return MujocoEngine(robot, obstacles, dt, integrator)
    raise CollidabilityError(f"unknown engine {name!r}; valid choices: {list(ENGINES)}")


__all__ = ["BACKENDS", "ENGINES", "Engine", "PinocchioEngine", "make_engine"]
