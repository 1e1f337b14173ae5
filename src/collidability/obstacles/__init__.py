"""Obstacles: shapes (spheres, half-spaces, boxes, capsules, convex meshes), motions, and the scene that samples them (:mod:`.scene`)."""

from .meshes import ConvexMesh, convex_pieces, load_mesh
from .motion import Motion, StaticMotion, UniformMotion, WaypointMotion, quaternion_xyzw
from .scene import (
    CloudPoints,
    HalfSpaceBlock,
    Obstacle,
    ObstacleSample,
    ObstacleSet,
    PrimitiveBlock,
    Scene,
    SphereBlock,
    SphereObstacle,
    as_scene,
)
from .shapes import SHAPE_KINDS, Box, Capsule, Cylinder, HalfSpace, Shape, SolidEllipsoid, Sphere

__all__ = [
    "SHAPE_KINDS", "Box", "Capsule", "CloudPoints", "Cylinder", "ConvexMesh", "convex_pieces", "load_mesh", "HalfSpace", "HalfSpaceBlock", "PrimitiveBlock", "Motion", "Obstacle", "ObstacleSample", "ObstacleSet", "Scene", "Shape", "SolidEllipsoid", "Sphere", "SphereBlock",
    "SphereObstacle", "StaticMotion", "UniformMotion", "WaypointMotion", "as_scene", "quaternion_xyzw",
]
