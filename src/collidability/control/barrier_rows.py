"""Clearance rows as the safety filter stacks them: ``jacobian qddot >= lower`` per pair."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INFINITE_BOUND = 1e20  # a bound that stands for none (proxsuite's infinite bound)


@dataclass
class BarrierRows:
    """Barrier rows ``jacobian qddot >= lower``, with their barrier values (world frame).

    Attributes:
        jacobian: (P, nv) the rows in ``qddot``.
        lower: (P,) their lower bounds.
        h: (P,) the barrier values, ``h >= 0`` is safe [m for clearance rows].
        hdot: (P,) their rates [m/s].
        drift: (P,) ``hddot`` at ``qddot = 0`` [m/s^2].
        kind: (P,) the kind's index in the filter's ``row_kinds`` (the filter sets it).
        pairs: (P, 2) what each row is about: (link, obstacle), (pair index, -1), or the
            barrier's own labels (``PointBounds``: axis, 0 lower or 1 upper).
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
