"""Import a cuRobo world config: the ``cuboid``, ``sphere``, ``capsule``, ``cylinder`` and ``mesh`` entries
of a ``WorldConfig`` YAML (cuRobo's ``collision_table.yml`` and its kin) as obstacle entries of an
experiment config.

Each section maps an obstacle's name to its fields. Every pose is ``[x, y, z, qw, qx, qy, qz]``
(cuRobo's order: **w first**, unlike MoveIt's and ours), in the world frame; all are static.

- ``cuboid``: ``dims`` (full edges) and ``pose``: a box;
- ``sphere``: ``radius`` and ``pose`` (or cuRobo's older ``position``): a sphere;
- ``capsule``: ``radius``, ``base`` and ``tip`` (the segment's ends in the obstacle's frame) and
  ``pose``: a capsule along that segment;
- ``cylinder``: ``radius``, ``height`` (along its frame's z, centred) and ``pose``: a cylinder
  (held by a 32-sided prism, at most 0.48 % of the radius beyond it);
- ``mesh``: ``file_path`` (relative to the world file's folder), ``pose`` and an optional ``scale``
  (one number or three): a mesh, split into convex pieces once (a convex one is its hull);
- ``blox`` (nvblox maps): refused, naming the obstacle (not built).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from .scene_file import obstacle_entry, read_scene_yaml

_BUILT = ("cuboid", "sphere", "capsule", "cylinder", "mesh")
_REFUSED = ("blox",)


def _numbers(node, count: int, where: str) -> np.ndarray:
    if not isinstance(node, list) or len(node) != count:
        raise ConfigError(f"{where}: expected a list of {count} numbers, got {node!r}")
    try:
        values = np.array([float(v) for v in node])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected {count} numbers, got {node!r}") from None
    if not np.all(np.isfinite(values)):
        raise ConfigError(f"{where}: expected finite numbers, got {node!r}")
    return values


def _positive(fields: dict, key: str, where: str) -> float:
    value = fields.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (np.isfinite(value) and value > 0):
        raise ConfigError(f"{where}.{key}: expected a number > 0 m, got {value!r}")
    return float(value)


def _pose(node, where: str) -> pin.SE3:
    """``[x, y, z, qw, qx, qy, qz]``."""
    x, y, z, qw, qx, qy, qz = _numbers(node, 7, f"{where}.pose ([x, y, z, qw, qx, qy, qz])")
    norm = float(np.linalg.norm([qw, qx, qy, qz]))
    if not norm > 1e-9:
        raise ConfigError(f"{where}.pose: a zero quaternion")
    return pin.SE3(pin.Quaternion(qw / norm, qx / norm, qy / norm, qz / norm).toRotationMatrix(), np.array([x, y, z]))


def _obstacle(section: str, name: str, fields, where: str, folder: Path) -> dict:
    if not isinstance(fields, dict):
        raise ConfigError(f"{where}: expected a mapping of the obstacle's fields, got {fields!r}")
    if section == "sphere":
        if "pose" not in fields and "position" in fields:
            placement = pin.SE3(np.eye(3), _numbers(fields["position"], 3, f"{where}.position"))
        else:
            placement = _pose(fields.get("pose"), where)
        return obstacle_entry(name, {"type": "sphere", "radius": _positive(fields, "radius", where)}, placement)
    placement = _pose(fields.get("pose"), where)
    if section == "cuboid":
        dims = _numbers(fields.get("dims"), 3, f"{where}.dims")
        if np.any(dims <= 0):
            raise ConfigError(f"{where}.dims: every edge must be > 0 m, got {dims.tolist()}")
        return obstacle_entry(name, {"type": "box", "size": dims.tolist()}, placement)
    if section == "mesh":
        file = fields.get("file_path")
        if not isinstance(file, str) or not file:
            raise ConfigError(f"{where}.file_path: expected a mesh file's path, got {file!r}")
        scale = fields.get("scale", 1.0)
        scale = _numbers(scale, 3, f"{where}.scale").tolist() if isinstance(scale, list) else scale
        if isinstance(scale, bool) or not isinstance(scale, (int, float, list)):
            raise ConfigError(f"{where}.scale: expected one number or three, got {scale!r}")
        return obstacle_entry(name, {"type": "mesh", "file": str(folder / file), "scale": scale}, placement)
    radius = _positive(fields, "radius", where)
    if section == "cylinder":
        return obstacle_entry(name, {"type": "cylinder", "radius": radius, "length": _positive(fields, "height", where)},
                              placement)
    base = _numbers(fields.get("base"), 3, f"{where}.base")
    tip = _numbers(fields.get("tip"), 3, f"{where}.tip")
    axis = tip - base
    length = float(np.linalg.norm(axis))
    turn = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / length).matrix() if length > 0 \
        else np.eye(3)
    segment = pin.SE3(turn, 0.5 * (base + tip))  # our capsule is centred on its frame, along z
    return obstacle_entry(name, {"type": "capsule", "radius": radius, "length": max(length, 1e-9)}, placement * segment)


def curobo_obstacles(path: str | Path) -> list[dict]:
    """The obstacle config entries of the cuRobo world config YAML at ``path`` (module docstring),
    in the order cuboid, sphere, capsule, cylinder, mesh, each section's in its file order."""
    path = Path(path)
    data = read_scene_yaml(path, "curobo_world")
    if not isinstance(data, dict):
        raise ConfigError(f"curobo_world: {path} must map sections ({', '.join(_BUILT)}) to obstacles")
    unknown = [k for k in data if k not in _BUILT + _REFUSED]
    if unknown:
        raise ConfigError(f"curobo_world {path.name}: unknown section {unknown[0]!r}; valid: "
                          f"{', '.join(_BUILT + _REFUSED)}")
    for section in _REFUSED:
        if data.get(section):
            first = next(iter(data[section])) if isinstance(data[section], dict) else data[section]
            raise ConfigError(f"curobo_world {path.name}: {section} obstacle {first!r}: a {section} is not built yet; "
                              f"valid here: {', '.join(_BUILT)}")
    entries = []
    for section in _BUILT:
        obstacles = data.get(section) or {}
        if not isinstance(obstacles, dict):
            raise ConfigError(f"curobo_world {path.name}: {section} must map names to obstacles, got {obstacles!r}")
        for name, fields in obstacles.items():
            entries.append(_obstacle(section, str(name), fields, f"curobo_world {path.name}: {section}.{name}",
                                     path.parent))
    return entries
