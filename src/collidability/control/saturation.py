"""Joint torque saturation of the null-space torque (Proposition 3, Eqs. 44-47)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class SaturationResult(NamedTuple):
    """The saturated torque and what happened.

    Attributes:
        tau: (nv,) ``tau_R + scale tau_N``, clipped per joint only when infeasible.
        scale: ``min(1, alpha_tau)`` clamped to [0, 1] (Eq. 46).
        alpha: ``alpha_tau`` of Eq. 47 (``inf`` when ``tau_N = 0``).
        saturated: ``scale < 1``.
        infeasible: ``|tau_R,i| > tau_max,i`` for some i: the primary task alone breaks the bound.
    """

    tau: np.ndarray
    scale: float
    alpha: float
    saturated: bool
    infeasible: bool


def saturate_nullspace_torque(tau_R: np.ndarray, tau_N: np.ndarray, tau_max: np.ndarray) -> SaturationResult:
    """Eqs. 46-47 by the compiled kernel; :func:`saturate_nullspace_torque_reference` is the numpy version."""
    from ._control_kernel import saturate

    tau_R = np.ascontiguousarray(tau_R, dtype=float)
    tau = np.empty_like(tau_R)
    scale, alpha, infeasible = saturate(tau_R, np.ascontiguousarray(tau_N, dtype=float),
                                        np.ascontiguousarray(tau_max, dtype=float), tau)
    return SaturationResult(tau, scale, alpha, scale < 1.0, bool(infeasible))


def saturate_nullspace_torque_reference(tau_R: np.ndarray, tau_N: np.ndarray, tau_max: np.ndarray) -> SaturationResult:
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
