"""Importing a cuRobo world config: cuboids, spheres, capsules by base and tip, cylinders, meshes,
w-first quaternions, what is refused, and the bundled scene file."""

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import bundled_config_data

from collidability.errors import ConfigError
from collidability.experiment.config import bundled_configs
from collidability.experiment.curobo_world import curobo_obstacles
from collidability.experiment.moveit_scene import moveit_obstacles
from collidability.experiment.run import build_obstacle_set, build_obstacles
from collidability.geometry._primitive_kernel import CYLINDER
from collidability.obstacles import Cylinder

C, S = float(np.cos(np.pi / 4)), float(np.sin(np.pi / 4))  # a 90 degree turn about z: (qw, qz) = (C, S)


def _write(tmp_path, world):
    path = tmp_path / "world.yml"
    path.write_text(yaml.safe_dump(world))
    return path


def test_shapes_and_poses_by_hand(tmp_path):
    path = _write(tmp_path, {
        "cuboid": {"crate": {"dims": [0.2, 0.4, 0.6], "pose": [1.0, 0.0, 0.5, C, 0.0, 0.0, S]}},
        "sphere": {"ball": {"radius": 0.1, "pose": [0.0, 1.0, 0.0, 1, 0, 0, 0]},
                   "old": {"radius": 0.05, "position": [0.0, 2.0, 0.0]}},
        "capsule": {"rail": {"radius": 0.02, "base": [0.0, 0.0, 0.0], "tip": [0.4, 0.0, 0.0],
                             "pose": [0.0, 0.0, 1.0, C, 0.0, 0.0, S]}},
        "cylinder": {"post": {"radius": 0.03, "height": 0.5, "pose": [2.0, 0.0, 0.25, 1, 0, 0, 0]}}})
    entries = curobo_obstacles(path)
    assert [e["name"] for e in entries] == ["crate", "ball", "old", "rail", "post"]
    from collidability.experiment.config import ObstacleConfig

    scene = build_obstacle_set([ObstacleConfig.model_validate(e) for e in entries])
    sample = scene.sample(0.0)
    crate, rail, post = (sample.primitives.indices.tolist().index(scene.names.index(n)) for n in ("crate", "rail",
                                                                                                   "post"))
    boxes = sample.primitives
    # w first: (C, 0, 0, S) is 90 degrees about z, so the crate's x edge lies along the world's y
    np.testing.assert_allclose(boxes.frames[crate], pin.rpy.rpyToMatrix(0, 0, np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(boxes.sizes[crate, :3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(boxes.positions[crate], [1.0, 0.0, 0.5])
    np.testing.assert_allclose(sample.spheres.positions, [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]])
    np.testing.assert_allclose(sample.spheres.radii, [0.1, 0.05])
    # the rail runs from the base (0, 0, 1) to the tip turned onto the world's y: (0, 0.4, 1)
    np.testing.assert_allclose(boxes.positions[rail], [0.0, 0.2, 1.0], atol=1e-12)
    np.testing.assert_allclose(boxes.frames[rail][:, 2] * np.sign(boxes.frames[rail][1, 2]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(boxes.sizes[rail, :3], [0.02, 0.2, 0.0])
    # the cylinder: exact, as long as its height
    assert scene.obstacles[scene.names.index("post")].shape == Cylinder(0.03, 0.5)
    assert boxes.kinds[post] == CYLINDER
    np.testing.assert_allclose(boxes.positions[post], [2.0, 0.0, 0.25])


def test_a_mesh_entry_reads_its_file_beside_the_world_with_its_scale(tmp_path):
    """A cuRobo ``mesh``: its ``file_path`` against the world file's folder and its ``scale``;
    a box mesh is convex, so it is one piece, its hull, at the pose."""
    import trimesh

    trimesh.creation.box((2.0, 4.0, 6.0)).export(tmp_path / "crate.stl")
    path = _write(tmp_path, {"mesh": {"crate": {"file_path": "crate.stl", "pose": [0.5, 0.0, 0.3, 1, 0, 0, 0],
                                                "scale": [0.1, 0.1, 0.1]}}})
    entry, = curobo_obstacles(path)
    assert entry["shape"] == {"type": "mesh", "file": str(tmp_path / "crate.stl"), "scale": [0.1, 0.1, 0.1]}
    from collidability.experiment.config import ObstacleConfig

    scene = build_obstacle_set([ObstacleConfig.model_validate(entry)])
    assert scene.names == ["crate_0"]
    np.testing.assert_allclose(np.abs(scene.obstacles[0].shape.vertices).max(axis=0), [0.1, 0.2, 0.3])


@pytest.mark.parametrize("world,words", [
    ({"mesh": {"bunny": {"pose": [0, 0, 0, 1, 0, 0, 0]}}}, "mesh.bunny.file_path: expected a mesh file's path"),
    ({"blox": {"map": {"map_path": "m.nvblx"}}}, "blox obstacle 'map'"),
    ({"cube": {"a": {}}}, "unknown section 'cube'; valid: cuboid, sphere"),
    ({"cuboid": {"a": {"dims": [1, 1], "pose": [0, 0, 0, 1, 0, 0, 0]}}}, "cuboid.a.dims: expected a list of 3"),
    ({"cuboid": {"a": {"dims": [1, 0, 1], "pose": [0, 0, 0, 1, 0, 0, 0]}}}, "every edge must be > 0"),
    ({"cuboid": {"a": {"dims": [1, 1, 1], "pose": [0, 0, 0, 0, 0, 0, 0]}}}, "cuboid.a.pose: a zero quaternion"),
    ({"cuboid": {"a": {"dims": [1, 1, 1]}}}, r"cuboid.a.pose \(\[x, y, z, qw, qx, qy, qz\]\): expected a list of 7"),
    ({"sphere": {"b": {"radius": -1, "pose": [0, 0, 0, 1, 0, 0, 0]}}}, "sphere.b.radius: expected a number > 0"),
    ({"cylinder": {"c": {"radius": 0.1, "pose": [0, 0, 0, 1, 0, 0, 0]}}}, "cylinder.c.height: expected a number > 0"),
])
def test_bad_worlds_name_what_is_wrong(tmp_path, world, words):
    with pytest.raises(ConfigError, match=words):
        curobo_obstacles(_write(tmp_path, world))


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="curobo_world: file not found: .*nowhere.yml"):
        curobo_obstacles(tmp_path / "nowhere.yml")


def test_the_bundled_world_is_the_moveit_shelf_and_a_config_imports_it():
    """configs/scenes/shelf_curobo.yml holds the MoveIt scene's objects (and a rail): a config
    with ``curobo_world`` builds them where the MoveIt import does."""
    path = next(p for p in bundled_configs() if p.stem == "panda_moveit")
    data, parse = bundled_config_data("panda_moveit")
    del data["moveit_scene"]
    data["curobo_world"] = "scenes/shelf_curobo.yml"
    curobo = build_obstacles(parse(data, str(path)))
    moveit = build_obstacles(parse(bundled_config_data("panda_moveit")[0], str(path)))
    assert set(moveit.names) <= set(curobo.names) and "rail" in curobo.names
    a, b = curobo.sample(0.0), moveit.sample(0.0)
    for name in moveit.names:
        i, j = curobo.names.index(name), moveit.names.index(name)
        np.testing.assert_allclose(a.poses[i], b.poses[j], atol=1e-12)
    assert sorted(e["name"] for e in moveit_obstacles(path.parent / "scenes" / "shelf_scene.yaml")) == \
        sorted(n for n in curobo.names if n not in ("crossing", "rail"))
