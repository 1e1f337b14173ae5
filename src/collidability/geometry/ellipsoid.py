"""The ellipsoid value type of Eq. 5."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import CollidabilityError


@dataclass(frozen=True)
class Ellipsoid:
    """``{x : (x - center)^T R diag(radii)^-2 R^T (x - center) <= 1}`` in a stated frame (Eq. 5).

    Attributes:
        center: (3,) centre ``y_ic`` in the frame [m].
        rotation: (3, 3) rotation from the ellipsoid's principal axes to the frame.
        radii: (3,) semi-axes along those axes [m]; the paper's spheroid is ``(r_a, r_b, r_b)``.
    """

    center: np.ndarray
    rotation: np.ndarray
    radii: np.ndarray

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=float).reshape(3)
        rotation = np.asarray(self.rotation, dtype=float).reshape(3, 3)
        radii = np.asarray(self.radii, dtype=float).reshape(3)
        if not np.all(np.isfinite(center)):
            raise CollidabilityError(f"ellipsoid center must be finite, got {center}")
        if not np.all(np.isfinite(rotation)):
            raise CollidabilityError(f"ellipsoid rotation must be finite, got {rotation}")
        if not (np.all(np.isfinite(radii)) and np.all(radii > 0)):
            raise CollidabilityError(f"ellipsoid radii must be positive and finite, got {radii}")
        if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise CollidabilityError(f"ellipsoid rotation must be a proper rotation matrix, got {rotation}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "radii", radii)

    @classmethod
    def sphere(cls, center: npt.ArrayLike, radius: float) -> Ellipsoid:
        """A sphere of ``radius`` [m] about ``center`` (3,), as an ellipsoid."""
        return cls(np.asarray(center, dtype=float), np.eye(3), np.full(3, float(radius)))

    @property
    def shape_matrix(self) -> np.ndarray:
        """(3, 3) ``A = R diag(radii)^-2 R^T``, so that inside means ``d^T A d <= 1``."""
        return (self.rotation / self.radii**2) @ self.rotation.T

    @property
    def volume(self) -> float:
        """``4/3 pi a b c`` [m^3]."""
        return float(4.0 / 3.0 * np.pi * np.prod(self.radii))

    def level(self, points: npt.ArrayLike) -> np.ndarray:
        """``(x - c)^T A (x - c)`` for each of (P, 3) points: <= 1 inside."""
        local = (np.asarray(points, dtype=float).reshape(-1, 3) - self.center) @ self.rotation
        return np.sum((local / self.radii) ** 2, axis=1)

    def contains(self, points: npt.ArrayLike, tol: float = 1e-9) -> np.ndarray:
        """Whether each of ``points`` (N, 3), in the ellipsoid's frame, lies inside (level <= 1 + ``tol``)."""
        return self.level(points) <= 1.0 + tol

    def transformed(self, rotation: npt.ArrayLike, translation: npt.ArrayLike) -> Ellipsoid:
        """The same ellipsoid expressed in a parent frame: ``x_parent = rotation x + translation``."""
        rot = np.asarray(rotation, dtype=float)
        return Ellipsoid(rot @ self.center + np.asarray(translation, dtype=float), rot @ self.rotation, self.radii)

    def to_dict(self) -> dict:
        """``center``, ``radii`` and ``rpy`` as plain lists (the YAML of ``fit-ellipsoids``)."""
        return {
            "center": [float(x) for x in self.center],
            "rotation": [[float(x) for x in row] for row in self.rotation],
            "radii": [float(x) for x in self.radii],
        }
