"""Small 3-vector helpers that avoid ``np.cross``'s per-call overhead (moveaxis) on the hot path."""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    """``a x b`` along ``axis`` (size 3), broadcasting the other axes; same as ``np.cross``."""
    ax = axis % max(a.ndim, b.ndim)
    pre = (slice(None),) * ax
    a0, a1, a2 = a[pre + (0,)], a[pre + (1,)], a[pre + (2,)]
    b0, b1, b2 = b[pre + (0,)], b[pre + (1,)], b[pre + (2,)]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=ax)
