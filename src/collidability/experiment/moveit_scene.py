"""Import a MoveIt planning scene: the ``world.collision_objects`` of a ``PlanningScene`` YAML
(``moveit_msgs/PlanningScene`` as ``ros2 topic echo`` or a scene dump writes it) as obstacle
entries of an experiment config.

Each collision object gives one static obstacle per primitive, named ``<id>`` (or ``<id>_<j>``
with several), posed at the object's ``pose`` (MoveIt 2; identity when absent) composed with the
primitive's ``primitive_poses`` entry, in the scene's frame, taken as the world frame. Quaternions
are x, y, z, w, as MoveIt's. ``SolidPrimitive`` types (the number or its name):

- ``BOX`` (1), ``dimensions [x, y, z]`` (full edges): a box;
- ``SPHERE`` (2), ``[radius]``: a sphere;
- ``CYLINDER`` (3), ``[height, radius]``: a cylinder (held by a 32-sided prism, at most 0.48 % of
  the radius beyond it);
- ``CONE`` (4), ``[height, radius]``: a cone, base down (held by a 32-sided pyramid);
- ``meshes`` (``shape_msgs/Mesh``: ``vertices [{x, y, z}]`` and ``triangles [{vertex_indices}]``)
  with ``mesh_poses``: a mesh, split into convex pieces once (a convex one is its hull), named
  ``<id>_mesh<j>`` when the object has several parts;
- ``PRISM`` (5) and planes: refused, naming the object (not built).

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
    elif kind in ("CYLINDER", "CONE"):
        height, radius = _dimensions(primitive, 2, kind, where)
        shape = {"type": kind.lower(), "radius": radius, "length": height}
    else:
        raise ConfigError(f"{where}: a {kind} is not built yet; valid here: BOX, SPHERE, CYLINDER, CONE")
    return obstacle_entry(name, shape, placement)


def _mesh(mesh, where: str) -> dict:
    """A ``shape_msgs/Mesh`` as a ``mesh`` shape entry (vertices and faces)."""
    if not isinstance(mesh, dict) or not isinstance(mesh.get("vertices"), list) \
            or not isinstance(mesh.get("triangles"), list):
        raise ConfigError(f"{where}: expected a shape_msgs/Mesh mapping with vertices and triangles lists, "
                          f"got {mesh!r:.120}")
    vertices = [_vector(v, "xyz", f"{where}.vertices[{i}]").tolist() for i, v in enumerate(mesh["vertices"])]
    faces = []
    for i, triangle in enumerate(mesh["triangles"]):
        indices = triangle.get("vertex_indices") if isinstance(triangle, dict) else None
        if not (isinstance(indices, list) and len(indices) == 3
                and all(isinstance(k, int) and 0 <= k < len(vertices) for k in indices)):
            raise ConfigError(f"{where}.triangles[{i}].vertex_indices: expected 3 vertex indices in "
                              f"0..{len(vertices) - 1}, got {indices!r}")
        faces.append(list(indices))
    if len(vertices) < 4 or not faces:
        raise ConfigError(f"{where}: a mesh needs 4 or more vertices and a triangle, got {len(vertices)} and "
                          f"{len(faces)}")
    return {"type": "mesh", "vertices": vertices, "faces": faces}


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
        if obj.get("planes"):
            raise ConfigError(f"{where}: has planes, which are not built yet; give its primitives and meshes only")
        primitives, poses = obj.get("primitives") or [], obj.get("primitive_poses") or []
        meshes, mesh_poses = obj.get("meshes") or [], obj.get("mesh_poses") or []
        if len(primitives) != len(poses):
            raise ConfigError(f"{where}: {len(primitives)} primitives but {len(poses)} primitive_poses")
        if len(meshes) != len(mesh_poses):
            raise ConfigError(f"{where}: {len(meshes)} meshes but {len(mesh_poses)} mesh_poses")
        base = _pose(obj.get("pose"), f"{where}.pose")
        single = len(primitives) + len(meshes) == 1
        for j, (primitive, pose) in enumerate(zip(primitives, poses)):
            part = f"{where}.primitives[{j}]"
            if not isinstance(primitive, dict):
                raise ConfigError(f"{part}: expected a SolidPrimitive mapping, got {primitive!r}")
            placement = base * _pose(pose, f"{where}.primitive_poses[{j}]")
            entries.append(_entry(name if single else f"{name}_{j}", _kind(primitive, part), primitive,
                                  placement, part))
        for j, (mesh, pose) in enumerate(zip(meshes, mesh_poses)):
            placement = base * _pose(pose, f"{where}.mesh_poses[{j}]")
            entries.append(obstacle_entry(name if single else f"{name}_mesh{j}", _mesh(mesh, f"{where}.meshes[{j}]"),
                                          placement))
    return entries
