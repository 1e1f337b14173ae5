"""Obstacle shapes, each in its own frame (the motion places the frame in the world).

A shape has a ``kind`` (the name of its packed block in a scene sample,
:class:`~collidability.obstacles.scene.ObstacleSample`) and a bounding radius about its frame's
origin (infinite for a half-space). The sphere is the paper's obstacle (Eq. 8): its centre is
the frame's origin. A half-space is a floor, a wall or a table top: the solid side of a plane
through the frame's origin. A box (a shelf board, a crate, a table), a capsule (a pole, a
forearm), a cylinder (a post, a can) and an ellipsoid (a head, a torso) are centred on the
frame's origin; they pack into one block of convex primitives, with convex meshes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import CollidabilityError
from ..geometry._primitive_kernel import BOX, CAPSULE, CYLINDER, ELLIPSOID, HALF_SPACE

#: The convex primitives by their kind code in the primitive block: each class with a
#: ``primitive_kind`` registers itself (:class:`Shape`).
PRIMITIVE_CLASSES: dict[int, type[Shape]] = {}


class Shape(ABC):
    """A rigid obstacle shape in its own frame.

    A convex primitive (kind ``primitive``) also gives its kind code in the primitive block
    (``primitive_kind``, :mod:`collidability.geometry._primitive_kernel`), its row of the block's
    sizes (:meth:`packed_size`, read back by :meth:`from_packed`) and coal's shape
    (``coal_shape()``); every shape says what it is for the engines and the playback to build
    (:meth:`geometry`). A new convex primitive is then its class here, its kernel features and
    its YAML schema."""

    #: The shape's kind: the block of :class:`~collidability.obstacles.scene.ObstacleSample` it packs into.
    kind: ClassVar[str]
    #: Its kind code in the primitive block (a convex primitive; a half-space, when it turns), else ``None``.
    primitive_kind: ClassVar[int | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        code = cls.__dict__.get("primitive_kind")
        if code is not None:
            PRIMITIVE_CLASSES[code] = cls

    @property
    @abstractmethod
    def bounding_radius(self) -> float:
        """The radius [m] of the smallest sphere about the frame's origin that holds the shape."""

    @abstractmethod
    def geometry(self) -> tuple[str, dict[str, Any]]:
        """``(type, parameters)`` in the obstacle frame: ``sphere`` (``radius``), ``half_space``
        (``normal``), ``box`` (``half_extents``), ``capsule`` and ``cylinder`` (``radius``,
        ``half_length``, along z), ``ellipsoid`` (``radii``) or ``mesh`` (``vertices``,
        ``triangles``): what MuJoCo's geom and the playback's object are built from."""

    def packed_size(self) -> np.ndarray:
        """A convex primitive's row of the primitive block's sizes."""
        names = [c.__name__ + ("" if c.kind == "primitive" else " (one that turns)")
                 for _, c in sorted(PRIMITIVE_CLASSES.items())]
        raise CollidabilityError(f"{type(self).__name__} is not a convex primitive; they are {', '.join(names)}")

    @classmethod
    def from_packed(cls, size: np.ndarray) -> Shape:
        """The shape of a row of the primitive block's sizes (:meth:`packed_size`'s inverse)."""
        raise CollidabilityError(f"{cls.__name__} is not a convex primitive")

    def coal_shape(self) -> Any:
        """A convex primitive's coal shape (the proximity pass's reference and fallback)."""
        raise CollidabilityError(f"{type(self).__name__} has no coal shape here (a convex primitive's only)")

    @property
    def bounding_half_extents(self) -> np.ndarray:
        """(3,) half extents [m] of a box about the frame's origin, on its axes, that holds the
        shape (by default the bounding sphere's)."""
        return np.full(3, self.bounding_radius)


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

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "sphere", {"radius": self.radius}


@dataclass(frozen=True)
class HalfSpace(Shape):
    """The solid ``{x : normal . x <= 0}`` of the obstacle frame: a floor, a wall, a table top.

    The boundary plane passes through the frame's origin; ``normal`` points out of the solid,
    into free space. A floor at height z0 is ``HalfSpace()`` at position ``[0, 0, z0]``; a wall
    facing -x at x = 1 m is ``HalfSpace([-1, 0, 0])`` at ``[1, 0, 0]``. It is one-sided: a link
    below the plane is inside the solid (coal's ``Halfspace``, not its two-sided ``Plane``).

    Attributes:
        normal: (3,) the outward normal in the obstacle frame (normalised here); +z by default.
    """

    kind: ClassVar[str] = "half_space"
    #: Its code in the primitive block, which a half-space whose motion turns packs into
    #: (``Scene``: shapes turn there); one that does not turn keeps the half-space block.
    primitive_kind: ClassVar[int | None] = HALF_SPACE
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        normal = np.asarray(self.normal, dtype=float).reshape(-1)
        length = float(np.linalg.norm(normal)) if normal.shape == (3,) and np.all(np.isfinite(normal)) else 0.0
        if length < 1e-9:
            raise CollidabilityError(f"HalfSpace: normal must be a nonzero finite 3-vector, got {self.normal}")
        object.__setattr__(self, "normal", tuple(float(x) for x in normal / length))

    @property
    def bounding_radius(self) -> float:
        """Infinite: a half-space is unbounded."""
        return float("inf")

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "half_space", {"normal": np.array(self.normal)}

    def packed_size(self) -> np.ndarray:
        """Its normal (a turning half-space packs into the primitive block: :data:`HALF_SPACE`)."""
        return np.array(self.normal)

    @classmethod
    def from_packed(cls, size: np.ndarray) -> HalfSpace:
        return cls((float(size[0]), float(size[1]), float(size[2])))

    def coal_shape(self) -> Any:
        """coal's one-sided ``Halfspace`` (not its two-sided ``Plane``)."""
        import coal

        return coal.Halfspace(np.array(self.normal), 0.0)


def _positive_lengths(values, count: int, what: str, allow_zero: bool = False) -> tuple[float, ...]:
    array = np.asarray(values, dtype=float).reshape(-1)
    ok = array.shape == (count,) and bool(np.all(np.isfinite(array))) and bool(
        np.all(array >= 0) if allow_zero else np.all(array > 0))
    if not ok:
        sign = "non-negative" if allow_zero else "positive"
        raise CollidabilityError(f"{what} must be {count} {sign} finite number(s) of metres, got {values}")
    return tuple(float(x) for x in array)


@dataclass(frozen=True)
class Box(Shape):
    """A box of edge lengths ``size`` [m] along its frame's x, y and z, centred on the origin
    (coal's ``Box``; MuJoCo's half sizes are ``size / 2``).

    Attributes:
        size: (3,) the full edge lengths, > 0 [m].
    """

    kind: ClassVar[str] = "primitive"
    primitive_kind: ClassVar[int | None] = BOX
    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _positive_lengths(self.size, 3, "Box: size"))

    @property
    def half_extents(self) -> np.ndarray:
        """(3,) half the edge lengths [m]."""
        return 0.5 * np.array(self.size)

    @property
    def bounding_radius(self) -> float:
        """Half the diagonal [m]."""
        return float(np.linalg.norm(self.half_extents))

    def packed_size(self) -> np.ndarray:
        return self.half_extents

    @classmethod
    def from_packed(cls, size: np.ndarray) -> Box:
        return cls((2.0 * float(size[0]), 2.0 * float(size[1]), 2.0 * float(size[2])))

    @property
    def bounding_half_extents(self) -> np.ndarray:
        return self.half_extents

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "box", {"half_extents": self.half_extents}

    def coal_shape(self):
        """coal's ``Box``."""
        import coal

        return coal.Box(*self.size)


class _OnTheZAxis:
    """The sizes row of a shape of ``radius`` about its frame's z axis over ``length``:
    ``(radius, length / 2, 0)`` (a capsule's, a cylinder's)."""

    radius: float
    length: float

    def packed_size(self) -> np.ndarray:
        return np.array([self.radius, 0.5 * self.length, 0.0])

    @classmethod
    def from_packed(cls, size: np.ndarray) -> Any:
        return cls(float(size[0]), 2.0 * float(size[1]))  # type: ignore[call-arg]


@dataclass(frozen=True)
class Capsule(_OnTheZAxis, Shape):
    """The points within ``radius`` of the segment from ``-length/2`` to ``length/2`` on the
    frame's z axis (coal's ``Capsule(radius, length)``; MuJoCo's size is ``[radius, length / 2]``).

    Attributes:
        radius: > 0 [m].
        length: >= 0 [m], the segment's (the distance between the end caps' centres).
    """

    kind: ClassVar[str] = "primitive"
    primitive_kind: ClassVar[int | None] = CAPSULE
    radius: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive_lengths([self.radius], 1, "Capsule: radius")[0])
        object.__setattr__(self, "length", _positive_lengths([self.length], 1, "Capsule: length", allow_zero=True)[0])

    @property
    def bounding_radius(self) -> float:
        """Half the length plus the radius [m]."""
        return 0.5 * self.length + self.radius

    @property
    def bounding_half_extents(self) -> np.ndarray:
        return np.array([self.radius, self.radius, self.radius + 0.5 * self.length])

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "capsule", {"radius": self.radius, "half_length": 0.5 * self.length}

    def coal_shape(self):
        """coal's ``Capsule``."""
        import coal

        return coal.Capsule(self.radius, self.length)


@dataclass(frozen=True)
class Cylinder(_OnTheZAxis, Shape):
    """The solid cylinder of ``radius`` about the frame's z axis, from ``-length/2`` to
    ``length/2`` (coal's ``Cylinder(radius, length)``; MuJoCo's size is ``[radius, length / 2]``).

    Its distances are exact: side, caps and rims
    (:mod:`collidability.geometry._primitive_kernel`).

    Attributes:
        radius: > 0 [m].
        length: > 0 [m].
    """

    kind: ClassVar[str] = "primitive"
    primitive_kind: ClassVar[int | None] = CYLINDER
    radius: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive_lengths([self.radius], 1, "Cylinder: radius")[0])
        object.__setattr__(self, "length", _positive_lengths([self.length], 1, "Cylinder: length")[0])

    @property
    def bounding_radius(self) -> float:
        """The distance from the centre to a rim [m]."""
        return float(np.hypot(0.5 * self.length, self.radius))

    @property
    def bounding_half_extents(self) -> np.ndarray:
        return np.array([self.radius, self.radius, 0.5 * self.length])

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "cylinder", {"radius": self.radius, "half_length": 0.5 * self.length}

    def coal_shape(self):
        """coal's ``Cylinder``."""
        import coal

        return coal.Cylinder(self.radius, self.length)


@dataclass(frozen=True)
class SolidEllipsoid(Shape):
    """The solid ellipsoid of semi-axes ``radii`` along the frame's x, y and z axes, centred on
    its origin (coal's ``Ellipsoid(rx, ry, rz)``, MuJoCo's ``ellipsoid`` geom of size ``radii``).

    Its distances are exact: Newton's method on the unit sphere for the normal of the largest
    support gap (:func:`collidability.geometry._primitive_kernel.ellipsoid_support_solve`),
    certified by the witnesses' distance, and where it does not certify the two ellipsoids' KKT
    solve (:func:`collidability.geometry._distance_kernel.ellipsoid_pair_distance`). (A link's own bounding
    ellipsoid is :class:`collidability.geometry.Ellipsoid`.)

    Attributes:
        radii: (3,) > 0 [m].
    """

    kind: ClassVar[str] = "primitive"
    primitive_kind: ClassVar[int | None] = ELLIPSOID
    radii: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "radii", _positive_lengths(self.radii, 3, "SolidEllipsoid: radii"))

    @property
    def bounding_radius(self) -> float:
        """The largest semi-axis [m]."""
        return float(max(self.radii))

    def packed_size(self) -> np.ndarray:
        return np.array(self.radii)

    @classmethod
    def from_packed(cls, size: np.ndarray) -> SolidEllipsoid:
        return cls((float(size[0]), float(size[1]), float(size[2])))

    @property
    def bounding_half_extents(self) -> np.ndarray:
        return np.array(self.radii)

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "ellipsoid", {"radii": np.array(self.radii)}

    def coal_shape(self):
        """coal's ``Ellipsoid``."""
        import coal

        return coal.Ellipsoid(*self.radii)


#: The shape kinds a scene packs, in the order of :class:`~collidability.obstacles.scene.ObstacleSample`'s blocks.
SHAPE_KINDS: tuple[str, ...] = (Sphere.kind, HalfSpace.kind, Box.kind)
