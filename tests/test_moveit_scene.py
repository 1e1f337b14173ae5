"""Importing a MoveIt planning scene: shapes, composed poses in x, y, z, w order, what is refused,
and the bundled config that imports one."""

import numpy as np
import pinocchio as pin
import pytest
import yaml

from collidability.errors import ConfigError
from collidability.experiment.config import bundled_configs, config_from_dict, load_config
from collidability.experiment.moveit_scene import moveit_obstacles
from collidability.experiment.run import build_obstacles

TURN_Z = {"x": 0.0, "y": 0.0, "z": float(np.sin(np.pi / 4)), "w": float(np.cos(np.pi / 4))}  # 90 degrees about z


def _write(tmp_path, objects):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump({"name": "s", "world": {"collision_objects": objects}}))
    return path


def _object(name, primitives, poses, pose=None, **more):
    entry = {"id": name, "header": {"frame_id": "world"}, "primitives": primitives, "primitive_poses": poses, **more}
    if pose is not None:
        entry["pose"] = pose
    return entry


def _at(x, y, z, orientation=None):
    return {"position": {"x": x, "y": y, "z": z}, "orientation": orientation or {"x": 0, "y": 0, "z": 0, "w": 1}}


def test_boxes_spheres_and_cylinders_import_with_the_objects_pose_composed(tmp_path):
    """A box turned 90 degrees about z inside an object at (1, 0, 0) also turned 90 degrees: the
    primitive's world pose is the composition (position (1, -0.5, 0) turned by the object's
    turn: (1, 0, 0) + R_z(90) (0.5, 0, 0) = (1, 0.5, 0); rotation 180 degrees about z). A sphere's
    radius, a cylinder and a cone by height and radius, and a removed object skipped."""
    path = _write(tmp_path, [
        _object("crate", [{"type": 1, "dimensions": [0.2, 0.4, 0.6]}], [_at(0.5, 0.0, 0.0, TURN_Z)], _at(1.0, 0, 0, TURN_Z)),
        _object("ball", [{"type": "SPHERE", "dimensions": [0.05]}], [_at(0.0, 1.0, 0.5)]),
        _object("post", [{"type": 3, "dimensions": [0.6, 0.02]}, {"type": 1, "dimensions": [0.1, 0.1, 0.1]}],
                [_at(0.0, -1.0, 0.3), _at(0.0, -1.0, 0.7)]),
        _object("gone", [{"type": 1, "dimensions": [1, 1, 1]}], [_at(0, 0, 0)], operation=1),
        _object("funnel", [{"type": "CONE", "dimensions": [0.3, 0.1]}], [_at(0, 0, 0)]),
    ])
    entries = moveit_obstacles(path)
    assert [e["name"] for e in entries] == ["crate", "ball", "post_0", "post_1", "funnel"]
    crate = entries[0]
    assert crate["shape"] == {"type": "box", "size": [0.2, 0.4, 0.6]}
    assert np.allclose(crate["pose"]["position"], [1.0, 0.5, 0.0])
    x, y, z, w = crate["pose"]["quaternion"]
    assert np.allclose(pin.Quaternion(w, x, y, z).toRotationMatrix(), pin.rpy.rpyToMatrix(0, 0, np.pi), atol=1e-12)
    assert entries[1]["shape"] == {"type": "sphere", "radius": 0.05}
    assert entries[2]["shape"] == {"type": "cylinder", "radius": 0.02, "length": 0.6}
    assert entries[4]["shape"] == {"type": "cone", "radius": 0.1, "length": 0.3}


def test_a_mesh_imports_with_its_pose_and_becomes_its_hull_when_convex(tmp_path):
    """A shape_msgs/Mesh (a tetrahedron) at its mesh_poses entry within the object's pose: a
    ``mesh`` entry of the same vertices and triangles, which the builder turns into one convex
    piece, its hull, with no decomposition."""
    corners = [[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]]
    mesh = {"vertices": [dict(zip("xyz", c)) for c in corners],
            "triangles": [{"vertex_indices": t} for t in ([0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3])]}
    path = _write(tmp_path, [_object("wedge", [], [], pose=_at(1.0, 0, 0), meshes=[mesh],
                                     mesh_poses=[_at(0.0, 0.5, 0.0, TURN_Z)])])
    entry, = moveit_obstacles(path)
    assert entry["name"] == "wedge"
    assert entry["shape"] == {"type": "mesh", "vertices": [[float(x) for x in c] for c in corners],
                              "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}
    assert np.allclose(entry["pose"]["position"], [1.0, 0.5, 0.0])
    from collidability.experiment.config import ObstacleConfig
    from collidability.experiment.run import build_obstacle_set

    scene = build_obstacle_set([ObstacleConfig.model_validate(entry)])
    assert scene.names == ["wedge_0"] and scene.block_counts == (0, 0, 1)
    hull = scene.obstacles[0].shape
    assert len(hull.vertices) == 4 and len(hull.planes) == 4


@pytest.mark.parametrize("objects, message", [
    ([_object("m", [], [], meshes=[{"triangles": []}], mesh_poses=[_at(0, 0, 0)])],
     r"'m'.*meshes\[0\]: expected a shape_msgs/Mesh mapping with vertices and triangles"),
    ([_object("m", [], [], meshes=[{"vertices": [], "triangles": []}])], "1 meshes but 0 mesh_poses"),
    ([_object("w", [], [], planes=[{"coef": [0, 0, 1, 0]}])], "'w'.*has planes, which are not built yet"),
    ([_object("c", [{"type": 5, "dimensions": [0.3]}], [_at(0, 0, 0)])], "a PRISM is not built yet"),
    ([_object("b", [{"type": 1, "dimensions": [0.3, 0.1]}], [_at(0, 0, 0)])], "a BOX takes 3 numbers"),
    ([_object("t", [{"type": 9, "dimensions": [0.3]}], [_at(0, 0, 0)])], "unknown SolidPrimitive type 9"),
    ([_object("p", [{"type": 1, "dimensions": [1, 1, 1]}], [])], "1 primitives but 0 primitive_poses"),
    ([_object("q", [{"type": 1, "dimensions": [1, 1, 1]}], [_at(0, 0, 0, {"x": 0, "y": 0, "z": 0, "w": 0})])],
     "a zero quaternion"),
])
def test_what_the_import_refuses_names_the_object_and_what_is_valid(tmp_path, objects, message):
    with pytest.raises(ConfigError, match=message):
        moveit_obstacles(_write(tmp_path, objects))


def test_a_file_that_is_not_a_planning_scene_is_refused(tmp_path):
    (tmp_path / "x.yaml").write_text("robot: {name: panda}\n")
    with pytest.raises(ConfigError, match="has no world.collision_objects list"):
        moveit_obstacles(tmp_path / "x.yaml")
    with pytest.raises(ConfigError, match="file not found"):
        moveit_obstacles(tmp_path / "missing.yaml")


def test_the_bundled_config_imports_its_scene_after_its_own_obstacles(tmp_path):
    """configs/panda_moveit.yaml: its sphere, then the scene's table, two shelf boards, the post
    (a capsule) and the ball; the validated config holds them as plain entries, so the config a
    run writes loads again to the same scene."""
    path = next(p for p in bundled_configs() if p.stem == "panda_moveit")
    config = load_config(path)
    scene = build_obstacles(config)
    assert scene.names == ["crossing", "table", "shelf_0", "shelf_1", "post", "ball"]
    assert scene.block_counts == (2, 0, 4)
    boards = scene.sample(0.0).primitives
    assert np.allclose(boards.positions[1:3], [[0.8, 0.0, 0.1], [0.8, 0.0, 0.6]])
    written = config.model_dump(mode="json")
    assert "moveit_scene" not in written
    again = build_obstacles(config_from_dict(written, str(tmp_path / "config.yaml")))
    assert again.names == scene.names and np.allclose(again.sample(0.0).poses, scene.sample(0.0).poses)
