"""The faces of the boxes a barrier keeps the arm inside (:meth:`Barrier.regions`), for drawing.

A box may be open along an axis (a ceiling bounds only ``z``); the drawn faces then span the
run's end-effector path there, widened by :data:`OPEN_SIDE_MARGIN`.
"""

from __future__ import annotations

import numpy as np

OPEN_SIDE_MARGIN = 0.5  # [m]: how far past the end-effector's path an open side is drawn


def region_faces(lower: np.ndarray, upper: np.ndarray, path: np.ndarray) -> list[tuple[int, float, np.ndarray,
                                                                                      np.ndarray]]:
    """``(axis, value, low (3,), high (3,))`` for each finite bound of the box ``lower <= p <=
    upper`` (world frame [m]): the face ``p[axis] = value`` spans ``low..high`` on the other two
    axes (the box's own bounds where finite, else the ``path`` (n, 3) range widened by
    :data:`OPEN_SIDE_MARGIN`)."""
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    around_low = path.min(axis=0) - OPEN_SIDE_MARGIN if len(path) else np.full(3, -1.0)
    around_high = path.max(axis=0) + OPEN_SIDE_MARGIN if len(path) else np.full(3, 1.0)
    low = np.where(np.isfinite(lower), lower, np.minimum(around_low, np.where(np.isfinite(upper), upper, np.inf) - 0.1))
    high = np.where(np.isfinite(upper), upper, np.maximum(around_high, np.where(np.isfinite(lower), lower, -np.inf) + 0.1))
    faces = []
    for axis in range(3):
        for value in (lower[axis], upper[axis]):
            if np.isfinite(value):
                face_low, face_high = low.copy(), high.copy()
                face_low[axis] = face_high[axis] = float(value)
                faces.append((axis, float(value), face_low, face_high))
    return faces
