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
    """Eqs. 46-47 by the compiled kernel; :func:`collidability.reference.control.saturate_nullspace_torque`
    is the numpy version."""
    from ._control_kernel import saturate

    tau_R = np.ascontiguousarray(tau_R, dtype=float)
    tau = np.empty_like(tau_R)
    scale, alpha, infeasible = saturate(tau_R, np.ascontiguousarray(tau_N, dtype=float),
                                        np.ascontiguousarray(tau_max, dtype=float), tau)
    return SaturationResult(tau, scale, alpha, scale < 1.0, bool(infeasible))


