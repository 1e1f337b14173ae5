"""Pinocchio's reference integration of ``M thetaddot + N = tau`` (Eq. 40): the articulated-body
algorithm, and one RK4 or semi-implicit Euler step under a torque held over the step.

The compiled chain (:class:`collidability.engines.chain.ChainDynamics`) is held to
:func:`integrate_step` to 1e-10; a user's own loop may call it as its robot stand-in.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError

INTEGRATORS = ("euler", "rk4")


def forward_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``thetaddot = M^-1 (tau - N)`` by Pinocchio's ABA."""
    return pin.aba(model, data, q, v, tau)


def integrate_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float,
                   method: str = "rk4") -> tuple[np.ndarray, np.ndarray]:
    """One step of ``dt`` [s] with ``tau`` held constant (zero-order hold).

    ``euler``: semi-implicit (symplectic) Euler, ``v' = v + dt a(q, v)``, ``q' = q (+) dt v'``.
    ``rk4``: classical Runge-Kutta on (q, v), with configuration increments taken in the
    tangent space by ``pinocchio.integrate`` (exact for the abelian 1-DoF joints supported).
    """
    if method == "euler":
        a = forward_dynamics(model, data, q, v, tau)
        v_next = v + dt * a
        return pin.integrate(model, q, dt * v_next), v_next
    if method == "rk4":
        half = 0.5 * dt
        k1a = forward_dynamics(model, data, q, v, tau)
        v2 = v + half * k1a
        k2a = forward_dynamics(model, data, pin.integrate(model, q, half * v), v2, tau)
        v3 = v + half * k2a
        k3a = forward_dynamics(model, data, pin.integrate(model, q, half * v2), v3, tau)
        v4 = v + dt * k3a
        k4a = forward_dynamics(model, data, pin.integrate(model, q, dt * v3), v4, tau)
        sixth = dt / 6.0
        q_next = pin.integrate(model, q, sixth * (v + v4 + 2.0 * (v2 + v3)))
        return q_next, v + sixth * (k1a + k4a + 2.0 * (k2a + k3a))
    raise CollidabilityError(f"unknown integrator {method!r}; valid choices: {list(INTEGRATORS)}")
