"""Obstacle shapes, each in its own frame (the motion places the frame in the world).

A shape has a ``kind`` (the name of its packed block in a scene sample,
:class:`~collidability.obstacles.scene.ObstacleSample`) and a bounding radius about its frame's
origin. The sphere is the paper's obstacle (Eq. 8): its centre is the frame's origin.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import CollidabilityError


class Shape(ABC):
    """A rigid obstacle shape in its own frame."""

    #: The shape's kind: the block of :class:`~collidability.obstacles.scene.ObstacleSample` it packs into.
    kind: ClassVar[str]

    @property
    @abstractmethod
    def bounding_radius(self) -> float:
        """The radius [m] of the smallest sphere about the frame's origin that holds the shape."""


@dataclass(frozen=True)
class Sphere(Shape):
    """A sphere of radius ``radius`` [m] about its frame's origin (Eq. 8's ``r_j``).

    Attributes:
        radius: > 0 [m].
    """

    kind: ClassVar[str] = "sphere"
    radius: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise CollidabilityError(f"Sphere: radius must be a positive number of metres, got {self.radius}")
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def bounding_radius(self) -> float:
        """The radius itself [m]."""
        return self.radius


#: The shape kinds a scene packs, in the order of :class:`~collidability.obstacles.scene.ObstacleSample`'s blocks.
SHAPE_KINDS: tuple[str, ...] = (Sphere.kind,)
