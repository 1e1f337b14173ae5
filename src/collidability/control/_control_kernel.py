"""Compiled (numba) pieces of the control step, each the loop form of a numpy reference.

- :func:`nullspace_torque`: Eqs. 42, 43 and 45 (reference: ``collidability.reference.control.nullspace_torque``).
- :func:`saturate`: Eqs. 46-47 with the last resort of docs/reading.md (reference:
  ``collidability.reference.control.saturate_nullspace_torque``).
- :func:`control_torque`: the whole torque of Eq. 41 with both of them.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def nullspace_torque(M, J, J_pinv, v, g, gdot, kn, edot_N, tau_N):
    """Writes ``edot_N = P (g - v)`` (Eq. 42, corrected) and ``tau_N = M phi_N`` (Eqs. 43, 45).

    ``phi_N = P {gdot + (J^+J)^T (J^+J v - g) + K_N edot_N}`` with ``P = I - J^+ J``.
    """
    nv = J.shape[1]
    range_proj = J_pinv @ J  # J^+ J (nv, nv)
    diff = g - v
    qdot_R_minus_g = range_proj @ v - g
    for i in range(nv):
        acc = diff[i]
        for j in range(nv):
            acc -= range_proj[i, j] * diff[j]
        edot_N[i] = acc
    inner = np.empty(nv)
    for i in range(nv):
        acc = gdot[i] + kn[i] * edot_N[i]
        for j in range(nv):
            acc += range_proj[j, i] * qdot_R_minus_g[j]
        inner[i] = acc
    phi_N = inner - range_proj @ inner
    for i in range(nv):
        acc = 0.0
        for j in range(nv):
            acc += M[i, j] * phi_N[j]
        tau_N[i] = acc


@njit(cache=True, error_model="numpy")
def saturate(tau_R, tau_N, tau_max, tau):
    """Writes ``tau = tau_R + min(1, alpha_tau) tau_N`` (Eqs. 46-47); returns ``(scale, alpha, infeasible)``.

    ``alpha_tau = min_{tau_N,i != 0} (sgn(tau_N,i) tau_max,i - tau_R,i) / tau_N,i``; the scale is
    clamped to [0, 1]; when some ``|tau_R,i| > tau_max,i`` the step is infeasible and each joint
    is clipped to its bound.
    """
    alpha = np.inf
    infeasible = False
    for i in range(tau_R.shape[0]):
        if tau_N[i] != 0.0:
            bound = tau_max[i] if tau_N[i] > 0.0 else -tau_max[i]
            alpha = min(alpha, (bound - tau_R[i]) / tau_N[i])
        if abs(tau_R[i]) > tau_max[i]:
            infeasible = True
    scale = min(1.0, max(0.0, alpha))
    for i in range(tau_R.shape[0]):
        t = tau_R[i] + scale * tau_N[i]
        if infeasible:
            t = min(tau_max[i], max(-tau_max[i], t))
        tau[i] = t
    return scale, alpha, infeasible


@njit(cache=True, error_model="numpy")
def control_torque(M, N, J, J_pinv, v, xddot_ref, g, gdot, kn, tau_max, tau_R, edot_N, tau_N, tau):
    """``tau_R = M J^+ xddot_ref + N`` (Eqs. 41, 45), ``tau_N`` as :func:`nullspace_torque`, then
    :func:`saturate`. Writes ``tau_R``, ``edot_N``, ``tau_N``, ``tau``; returns ``(scale, alpha, infeasible)``.
    """
    tau_R[:] = M @ (J_pinv @ xddot_ref) + N
    nullspace_torque(M, J, J_pinv, v, g, gdot, kn, edot_N, tau_N)
    return saturate(tau_R, tau_N, tau_max, tau)
