"""Import a MoveIt planning scene: the ``world.collision_objects`` of a ``PlanningScene`` YAML
(``moveit_msgs/PlanningScene`` as ``ros2 topic echo`` or a scene dump writes it) as obstacle
entries of an experiment config.

Each collision object gives one static obstacle per primitive, named ``<id>`` (or ``<id>_<j>``
with several), posed at the object's ``pose`` (MoveIt 2; identity when absent) composed with the
primitive's ``primitive_poses`` entry, in the scene's frame, taken as the world frame. Quaternions
are x, y, z, w, as MoveIt's. ``SolidPrimitive`` types (the number or its name):

- ``BOX`` (1), ``dimensions [x, y, z]`` (full edges): a box;
- ``SPHERE`` (2), ``[radius]``: a sphere;
- ``CYLINDER`` (3), ``[height, radius]``: the capsule that holds it (same axis, radius and segment
  length as the height), conservative by at most the radius beyond each end face, since a
  cylinder shape is not built yet;
- ``CONE`` (4) and ``PRISM`` (5), meshes and planes: refused, naming the object (not built).

An object with ``operation`` REMOVE (1) is skipped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from .scene_file import obstacle_entry, read_scene_yaml

_PRIMITIVE_TYPES = {1: "BOX", 2: "SPHERE", 3: "CYLINDER", 4: "CONE", 5: "PRISM"}
_REMOVE = 1


def _vector(node, keys: str, where: str) -> np.ndarray:
    if not isinstance(node, dict) or any(k not in node for k in keys):
        raise ConfigError(f"{where}: expected a mapping with keys {list(keys)}, got {node!r}")
    try:
        return np.array([float(node[k]) for k in keys])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {list(keys)} must be numbers, got {node!r}") from None


def _pose(node, where: str) -> pin.SE3:
    """A ``geometry_msgs/Pose`` mapping (``position {x, y, z}``, ``orientation {x, y, z, w}``)."""
    if node is None:
        return pin.SE3.Identity()
    if not isinstance(node, dict):
        raise ConfigError(f"{where}: expected a pose mapping (position, orientation), got {node!r}")
    position = _vector(node.get("position", {"x": 0, "y": 0, "z": 0}), "xyz", f"{where}.position")
    x, y, z, w = _vector(node.get("orientation", {"x": 0, "y": 0, "z": 0, "w": 1}), "xyzw", f"{where}.orientation")
    norm = float(np.linalg.norm([x, y, z, w]))
    if not norm > 1e-9:
        raise ConfigError(f"{where}.orientation: a zero quaternion")
    return pin.SE3(pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix(), position)


def _kind(primitive: dict, where: str) -> str:
    kind = primitive.get("type")
    if isinstance(kind, str) and kind.upper() in _PRIMITIVE_TYPES.values():
        return kind.upper()
    if isinstance(kind, int) and kind in _PRIMITIVE_TYPES:
        return _PRIMITIVE_TYPES[kind]
    raise ConfigError(f"{where}.type: unknown SolidPrimitive type {kind!r}; valid: "
                      f"{', '.join(f'{n} ({c})' for c, n in _PRIMITIVE_TYPES.items())}")


def _dimensions(primitive: dict, count: int, kind: str, where: str) -> list[float]:
    values = primitive.get("dimensions")
    if not isinstance(values, list) or len(values) != count:
        raise ConfigError(f"{where}.dimensions: a {kind} takes {count} numbers, got {values!r}")
    return [float(v) for v in values]


def _entry(name: str, kind: str, primitive: dict, placement: pin.SE3, where: str) -> dict:
    """One obstacle config entry (a mapping :class:`~collidability.experiment.config.ObstacleConfig` reads)."""
    shape: dict[str, object]
    if kind == "BOX":
        shape = {"type": "box", "size": _dimensions(primitive, 3, kind, where)}
    elif kind == "SPHERE":
        shape = {"type": "sphere", "radius": _dimensions(primitive, 1, kind, where)[0]}
    elif kind == "CYLINDER":
        height, radius = _dimensions(primitive, 2, kind, where)
        shape = {"type": "capsule", "radius": radius, "length": height}
    else:
        raise ConfigError(f"{where}: a {kind} is not built yet; valid here: BOX, SPHERE, CYLINDER (as the capsule "
                          "that holds it)")
    return obstacle_entry(name, shape, placement)


def moveit_obstacles(path: str | Path) -> list[dict]:
    """The obstacle config entries of the PlanningScene YAML at ``path`` (module docstring)."""
    path = Path(path)
    data = read_scene_yaml(path, "moveit_scene")
    world = data.get("world") if isinstance(data, dict) else None
    objects = world.get("collision_objects") if isinstance(world, dict) else None
    if not isinstance(objects, list):
        raise ConfigError(f"moveit_scene: {path} has no world.collision_objects list (a moveit_msgs/PlanningScene)")
    entries = []
    for i, obj in enumerate(objects):
        where = f"moveit_scene {path.name}: world.collision_objects[{i}]"
        if not isinstance(obj, dict):
            raise ConfigError(f"{where}: expected a CollisionObject mapping, got {obj!r}")
        if obj.get("operation") == _REMOVE:
            continue
        name = str(obj.get("id") or f"object{i + 1}")
        where = f"{where} ({name!r})"
        for key in ("meshes", "planes"):
            if obj.get(key):
                raise ConfigError(f"{where}: has {key}, which are not built yet; give its primitives only")
        primitives, poses = obj.get("primitives") or [], obj.get("primitive_poses") or []
        if len(primitives) != len(poses):
            raise ConfigError(f"{where}: {len(primitives)} primitives but {len(poses)} primitive_poses")
        base = _pose(obj.get("pose"), f"{where}.pose")
        for j, (primitive, pose) in enumerate(zip(primitives, poses)):
            part = f"{where}.primitives[{j}]"
            if not isinstance(primitive, dict):
                raise ConfigError(f"{part}: expected a SolidPrimitive mapping, got {primitive!r}")
            placement = base * _pose(pose, f"{where}.primitive_poses[{j}]")
            entries.append(_entry(name if len(primitives) == 1 else f"{name}_{j}", _kind(primitive, part), primitive,
                                  placement, part))
    return entries
