"""Clearance rows as the safety filter stacks them: ``jacobian qddot >= lower`` per pair."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BarrierRows:
    """Clearance rows ``jacobian qddot >= lower``, with their barrier values (world frame).

    Attributes:
        jacobian: (P, nv); lower: (P,); h, hdot: (P,) [m], [m/s]; drift: (P,) ``hddot`` at
        ``qddot = 0`` [m/s^2]; kind: (P,) 0 link-obstacle, 1 link-link; pairs: (P, 2) indices
        (link, obstacle) or (pair index, -1).
    """

    jacobian: np.ndarray
    lower: np.ndarray
    h: np.ndarray
    hdot: np.ndarray
    drift: np.ndarray
    kind: np.ndarray
    pairs: np.ndarray


def empty_rows(nv: int) -> BarrierRows:
    """No rows, for ``nv`` joints."""
    z = np.zeros(0)
    return BarrierRows(np.zeros((0, nv)), z, z, z, z, np.zeros(0, dtype=int), np.zeros((0, 2), dtype=int))


def stack_rows(*blocks: BarrierRows) -> BarrierRows:
    """The rows of ``blocks``, one after the other."""
    return BarrierRows(*(np.concatenate([getattr(b, name) for b in blocks])
                         for name in ("jacobian", "lower", "h", "hdot", "drift", "kind", "pairs")))
