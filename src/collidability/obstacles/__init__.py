"""Obstacles: shapes, motions, and the scene that samples them (:mod:`.scene`)."""

from .motion import Motion, StaticMotion, UniformMotion, WaypointMotion, quaternion_xyzw
from .scene import Obstacle, ObstacleSample, ObstacleSet, Scene, SphereBlock, SphereObstacle
from .shapes import SHAPE_KINDS, Shape, Sphere

__all__ = [
    "SHAPE_KINDS", "Motion", "Obstacle", "ObstacleSample", "ObstacleSet", "Scene", "Shape", "Sphere", "SphereBlock",
    "SphereObstacle", "StaticMotion", "UniformMotion", "WaypointMotion", "quaternion_xyzw",
]
