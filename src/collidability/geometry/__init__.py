"""Bounding ellipsoids: the value type and the fitting of one ellipsoid per link."""

from .ellipsoid import Ellipsoid
from .fitting import (
    fit_link_ellipsoids,
    link_collision_points,
    load_ellipsoids,
    minimum_volume_ellipsoid,
    save_ellipsoids,
    spheroid_ellipsoid,
)

__all__ = [
    "Ellipsoid",
    "fit_link_ellipsoids",
    "link_collision_points",
    "load_ellipsoids",
    "minimum_volume_ellipsoid",
    "save_ellipsoids",
    "spheroid_ellipsoid",
]
