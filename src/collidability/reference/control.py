"""Numpy references of the compiled control kernels (:mod:`collidability.control._control_kernel`).

- :func:`saturate_nullspace_torque`: Eqs. 46-47, the null-space torque saturation;
- :func:`nullspace_torque`: Eqs. 42, 43 and 45, the null-space torque.
"""

from __future__ import annotations

import numpy as np

from ..control.saturation import SaturationResult


def saturate_nullspace_torque(tau_R: np.ndarray, tau_N: np.ndarray, tau_max: np.ndarray) -> SaturationResult:
    """``tau = tau_R + min(1, alpha_tau) tau_N`` with Eq. 47's ``alpha_tau``.

    ``alpha_tau = min_{tau_N,i != 0} (sgn(tau_N,i) tau_max,i - tau_R,i) / tau_N,i``: the largest
    scale for which every joint stays within its bound. The bound holds whenever
    ``|tau_R| <= tau_max``. Otherwise (docs/reading.md) the scale is clamped to [0, 1], the step is
    flagged infeasible, and the last resort clips each joint to its bound.
    """
    nonzero = tau_N != 0.0
    if np.any(nonzero):
        ratios = (np.sign(tau_N[nonzero]) * tau_max[nonzero] - tau_R[nonzero]) / tau_N[nonzero]
        alpha = float(np.min(ratios))
    else:
        alpha = float("inf")
    scale = min(1.0, max(0.0, alpha))
    tau = tau_R + scale * tau_N
    infeasible = bool(np.any(np.abs(tau_R) > tau_max))
    if infeasible:
        tau = np.clip(tau, -tau_max, tau_max)
    return SaturationResult(tau, scale, alpha, scale < 1.0, infeasible)


def nullspace_torque(M, J, J_pinv, v, g, gdot, kn):
    """Numpy reference of the compiled ``nullspace_torque``: ``(edot_N, tau_N)`` (Eqs. 42-43, 45)."""
    range_proj = J_pinv @ J  # J^+ J
    null_proj = np.eye(len(v)) - range_proj  # I - J^+ J
    qdot_R = range_proj @ v
    edot_N = null_proj @ (g - v)  # Eq. 42, corrected
    phi_N = null_proj @ (gdot + range_proj.T @ (qdot_R - g) + kn * edot_N)  # Eq. 43
    return edot_N, M @ phi_N  # Eq. 45
