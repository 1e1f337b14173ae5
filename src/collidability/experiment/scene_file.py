"""What the scene imports share (:mod:`.moveit_scene`, :mod:`.curobo_world`): reading the file,
and writing an obstacle config entry at a placement."""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin
import yaml

from ..errors import ConfigError


def read_scene_yaml(path: Path, key: str):
    """The parsed YAML at ``path``; :class:`ConfigError` names ``key`` (the config key that named
    the file) and what is wrong: a missing file or malformed YAML."""
    if not path.is_file():
        raise ConfigError(f"{key}: file not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{key}: malformed YAML in {path}: {exc}") from None


def obstacle_entry(name: str, shape: dict, placement: pin.SE3) -> dict:
    """One static obstacle config entry (what :class:`~collidability.experiment.config.ObstacleConfig`
    reads), its pose's quaternion in the config's x, y, z, w order."""
    quaternion = pin.Quaternion(placement.rotation).coeffs()  # x, y, z, w
    return {"name": name, "shape": shape,
            "pose": {"position": placement.translation.tolist(), "quaternion": [float(c) for c in quaternion]}}
