"""Mesh obstacles: the hull and its packed row by hand, the compiled nearest point against every
feature tried, a box's corners read as the box, cylinders and cones within their stated
tolerance of coal's exact shapes, the YAML forms, the decomposition and its cache, MuJoCo and the
playback."""

import coal
import numpy as np
import pytest
import trimesh
from conftest import bundled_config_data
from scipy.spatial.transform import Rotation
from test_primitives import _record, random_convex_mesh

from collidability.errors import CollidabilityError, ConfigError
from collidability.geometry._hull_kernel import HULL_WORK_ROWS, hull_nearest_point
from collidability.geometry._primitive_kernel import (
    BOX,
    CERTIFICATE_TOLERANCE,
    DISTANCE,
    EXACT,
    FEATURE,
    NORMAL,
    POLYTOPE,
    WITNESS,
)
from collidability.measures._collidability_kernel import nearest_shape_point
from collidability.measures._collidability_numpy import nearest_hull_point
from collidability.obstacles import ConvexMesh, Cylinder, SolidEllipsoid, convex_pieces, load_mesh
from collidability.obstacles import meshes as mesh_module
from collidability.obstacles.meshes import ROUND_SIDES, cone_pyramid, cylinder_prism
from collidability.proximity import distance_request

BOX_CORNERS = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.2, 0.2) for z in (-0.3, 0.3)])


def test_a_box_hull_has_its_corners_faces_and_edges():
    """The corners of a 0.2 x 0.4 x 0.6 box and points inside it: 8 corners, 6 faces (the 12
    triangles merged in pairs), 12 edges, triangles wound outward; the packed row reads back."""
    inside = np.random.default_rng(0).uniform(-0.09, 0.09, (20, 3))
    mesh = ConvexMesh(np.concatenate([BOX_CORNERS, inside]))
    assert len(mesh.vertices) == 8 and len(mesh.planes) == 6 and len(mesh.edges) == 12 and len(mesh.triangles) == 12
    normals = {tuple(np.round(p[:3], 12)): p[3] for p in mesh.planes}
    assert normals[(1.0, 0.0, 0.0)] == pytest.approx(0.1) and normals[(0.0, 0.0, -1.0)] == pytest.approx(0.3)
    lengths = sorted(np.linalg.norm(mesh.vertices[i] - mesh.vertices[j]) for i, j in mesh.edges)
    np.testing.assert_allclose(lengths, [0.2] * 4 + [0.4] * 4 + [0.6] * 4)
    surface = trimesh.Trimesh(mesh.vertices, mesh.triangles, process=False)
    assert surface.is_winding_consistent and surface.volume == pytest.approx(0.2 * 0.4 * 0.6)
    assert mesh.bounding_radius == pytest.approx(np.linalg.norm([0.1, 0.2, 0.3]))
    again = ConvexMesh.from_packed(mesh.packed())
    np.testing.assert_array_equal(again.vertices, mesh.vertices)
    assert len(mesh.packed()) == mesh.packed_length == 4 + 3 * 8 + 4 * 6 + 2 * 12


@pytest.mark.parametrize("points, words", [
    (np.zeros((3, 3)), "N >= 4 finite points"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float), "span no volume"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan]]), "finite points"),
    (np.zeros((5, 2)), r"\(N, 3\) array"),
])
def test_bad_vertices_are_refused_by_name(points, words):
    with pytest.raises(CollidabilityError, match=words):
        ConvexMesh(points)


def test_the_compiled_nearest_point_equals_every_feature_tried():
    """Gilbert's nearest point of a polytope (compiled) against the plain search over every
    face, edge and corner (numpy), on 3 000 random points about random meshes: the same point
    to 1e-12 m and the same projector (a face's plane, an edge's line, a corner's none)."""
    rng = np.random.default_rng(1)
    work, point, projector = np.zeros((HULL_WORK_ROWS + 3, 4)), np.zeros(3), np.zeros((3, 3))
    kinds = {0: 0, 1: 0, 2: 0, 3: 0}  # the projector's rank: corner, edge, face, inside
    for _ in range(100):
        mesh = random_convex_mesh(rng)
        row = mesh.packed()
        for x in rng.normal(size=(30, 3)) * 0.2:
            expected, free = nearest_hull_point(row, x)
            near = np.zeros(3)
            distance = hull_nearest_point(row, x, work, near)
            np.testing.assert_allclose(near, expected, atol=1e-12)
            assert distance == pytest.approx(np.linalg.norm(x - expected), abs=1e-12)
            nearest_shape_point(x, POLYTOPE, np.zeros(3), 0.0, row, np.zeros(3), np.eye(3), point, projector, work)
            np.testing.assert_allclose(point, expected, atol=1e-12)
            np.testing.assert_allclose(projector, free, atol=1e-9)
            kinds[int(round(np.trace(free)))] += 1
    assert min(kinds.values()) >= 50


def test_a_box_read_as_its_corners_is_the_box():
    """The pair records of a box and of the convex mesh of its corners, over random ellipsoids
    and poses: every separated pair has the same feature, distance (to 1e-12 m), witness and
    normal, except where the witness lies on the border of two features (a face and its edge),
    where either certifies: there the distances agree to the certificate's duality gap, and such
    pairs are rare. A penetrating pair gets a plane bound (not exact) with either."""
    rng = np.random.default_rng(2)
    half = np.array([0.1, 0.2, 0.3])
    row = ConvexMesh(BOX_CORNERS).packed()
    separated, borders = 0, 0
    for _ in range(2000):
        radii = rng.uniform(0.02, 0.15, 3)
        rotation, frame = Rotation.random(2, random_state=rng).as_matrix()
        position, center = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.4
        box = _record(center, radii, BOX, half, position, frame, rotation)
        mesh = _record(center, radii, POLYTOPE, row, position, frame, rotation)
        assert box[EXACT] == mesh[EXACT]
        if box[EXACT] == 1.0:
            separated += 1
            if mesh[FEATURE] != box[FEATURE]:
                borders += 1
                gap = CERTIFICATE_TOLERANCE * (1.0 + box[DISTANCE])
                assert mesh[DISTANCE] == pytest.approx(box[DISTANCE], abs=gap)
                np.testing.assert_allclose(mesh[WITNESS:WITNESS + 3], box[WITNESS:WITNESS + 3], atol=1e-5)
                continue
            assert mesh[DISTANCE] == pytest.approx(box[DISTANCE], abs=1e-12)
            np.testing.assert_allclose(mesh[WITNESS:WITNESS + 3], box[WITNESS:WITNESS + 3], atol=1e-9)
            np.testing.assert_allclose(mesh[NORMAL:NORMAL + 3], box[NORMAL:NORMAL + 3], atol=1e-9)
        else:
            assert mesh[DISTANCE] == pytest.approx(box[DISTANCE], abs=1e-12)  # the same best face plane
    assert separated > 1000 and borders <= 0.005 * separated


def _gaps_to_the_exact_shape(mesh, exact, rng, count):
    """``coal's distance to the exact shape - ours to the mesh that holds it`` over ``count``
    random link ellipsoids, for the pairs separated by more than 1 mm that certify."""
    request, result, row = distance_request(), coal.DistanceResult(), mesh.packed()
    gaps = []
    for _ in range(count):
        radii = rng.uniform(0.02, 0.12, 3)
        rotation = Rotation.random(random_state=rng).as_matrix()
        center = rng.normal(size=3) * 0.4
        rec = _record(center, radii, POLYTOPE, row, np.zeros(3), np.eye(3), rotation)
        result.clear()
        d = coal.distance(coal.Ellipsoid(*radii), coal.Transform3s(rotation, center), exact, coal.Transform3s(),
                          request, result)
        if d > 1e-3 and rec[EXACT] == 1.0:
            gaps.append(d - rec[DISTANCE])
    return np.array(gaps)


@pytest.mark.parametrize("shape", ["cylinder", "cone"])
def test_a_cylinder_and_a_cone_are_held_within_their_stated_tolerance(shape):
    """The prism (pyramid) around coal's exact cylinder (cone): for 2 000 random separated
    ellipsoids, the distance is never larger than coal's, and smaller by at most the polygon's
    reach beyond the circle, ``r (1 / cos(pi / 32) - 1)``."""
    radius, length = 0.12, 0.4
    mesh = cylinder_prism(radius, length) if shape == "cylinder" else cone_pyramid(radius, length)
    exact = coal.Cylinder(radius, length) if shape == "cylinder" else coal.Cone(radius, length)
    reach = radius * (1.0 / np.cos(np.pi / ROUND_SIDES) - 1.0)
    gaps = _gaps_to_the_exact_shape(mesh, exact, np.random.default_rng(3), 2000)
    assert len(gaps) > 1000
    assert gaps.min() >= -1e-6 and gaps.max() <= reach + 1e-6
    assert gaps.max() > 0.5 * reach  # the bound is nearly reached: it is the right one


def _write_l_shape(path, scale=1.0):
    """An L of two boxes joined (not convex), as one closed surface."""
    a = trimesh.creation.box((0.4, 0.1, 0.1))
    b = trimesh.creation.box((0.1, 0.1, 0.3))
    b.apply_translation((0.15, 0.0, 0.2))
    mesh = trimesh.boolean.union([a, b], engine="manifold") if trimesh.boolean else trimesh.util.concatenate([a, b])
    mesh.apply_scale(scale)
    mesh.export(path)
    return mesh


def test_a_non_convex_mesh_splits_into_pieces_that_cover_it_and_are_cached(tmp_path, monkeypatch):
    """An L-shaped mesh: CoACD gives 2 or more convex pieces, whose union covers every vertex of
    the mesh; the second call reads the cache and does not decompose; a convex mesh is its hull."""
    monkeypatch.setenv("COLLIDABILITY_CACHE", str(tmp_path / "cache"))
    mesh = _write_l_shape(tmp_path / "l.stl")
    vertices, faces = load_mesh(tmp_path / "l.stl")
    pieces = convex_pieces(vertices, faces)
    assert len(pieces) >= 2
    excess = np.min([[np.max(p.planes[:, :3] @ v - p.planes[:, 3]) for p in pieces] for v in mesh.vertices], axis=1)
    assert np.all(excess <= 2e-3)  # every vertex in a piece, to CoACD's few-mm tolerance
    assert len(list((tmp_path / "cache" / "convex_pieces").glob("*.npz"))) == 1

    def no_decomposition(*args):
        raise AssertionError("the cache was not read")

    monkeypatch.setattr(mesh_module, "_decompose", no_decomposition)
    again = convex_pieces(vertices, faces)
    assert [len(p.vertices) for p in again] == [len(p.vertices) for p in pieces]
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    monkeypatch.undo()
    monkeypatch.setenv("COLLIDABILITY_CACHE", str(tmp_path / "cache"))
    (hull,) = convex_pieces(box.vertices, box.faces, cache=False)
    assert len(hull.planes) == 6


def test_mesh_files_are_read_scaled_and_bad_ones_named(tmp_path):
    trimesh.creation.box((200.0, 400.0, 600.0)).export(tmp_path / "crate.stl")
    mesh = ConvexMesh.from_file(tmp_path / "crate.stl", 0.001)
    np.testing.assert_allclose(np.abs(mesh.vertices).max(axis=0), [0.1, 0.2, 0.3])
    with pytest.raises(CollidabilityError, match="'.*missing.stl' not found"):
        load_mesh(tmp_path / "missing.stl")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(CollidabilityError, match="unknown format '.txt'; valid: .stl, .obj"):
        load_mesh(tmp_path / "notes.txt")
    with pytest.raises(CollidabilityError, match="scale must be one or three positive numbers"):
        load_mesh(tmp_path / "crate.stl", -1.0)
    with pytest.raises(CollidabilityError, match="faces must be a"):
        convex_pieces(mesh.vertices, np.array([[0, 1, 99]]))


def _wall_config(shape):
    data, parse = bundled_config_data("panda_wall")
    data["obstacles"][2]["shape"] = shape
    return data, parse


def test_the_yaml_takes_meshes_cylinders_cones_and_ellipsoids(tmp_path, monkeypatch):
    from collidability.experiment.run import build_obstacles

    monkeypatch.setenv("COLLIDABILITY_CACHE", str(tmp_path / "cache"))
    _write_l_shape(tmp_path / "l.stl", scale=0.5)
    trimesh.creation.box((0.15, 0.15, 0.15)).export(tmp_path / "crate.stl")
    cases = {
        "vertices": ({"type": "convex_mesh", "vertices": (BOX_CORNERS * 0.5).tolist()}, ["crate"]),
        "file": ({"type": "convex_mesh", "file": "crate.stl"}, ["crate"]),
        "mesh": ({"type": "mesh", "file": "l.stl"}, None),
        "cylinder": ({"type": "cylinder", "radius": 0.05, "length": 0.2}, ["crate"]),
        "prism": ({"type": "cylinder", "radius": 0.05, "length": 0.2, "sides": 8}, ["crate"]),
        "cone": ({"type": "cone", "radius": 0.05, "length": 0.2, "sides": 8}, ["crate"]),
        "ellipsoid": ({"type": "ellipsoid", "radii": [0.08, 0.05, 0.05]}, ["crate"]),
        "ellipsoid_polytope": ({"type": "ellipsoid", "radii": [0.08, 0.05, 0.05], "subdivisions": 1}, ["crate"]),
    }
    for name, (shape, names) in cases.items():
        data, parse = _wall_config(shape)
        scene = build_obstacles(parse(data, str(tmp_path / "c.yaml")))
        crates = [n for n in scene.names if n.startswith("crate")]
        if names is None:
            assert len(crates) >= 2 and crates[0] == "crate_0", name
        else:
            assert crates == names, name
        assert scene.block_counts[2] == len(crates)
    cone = build_obstacles(parse(_wall_config(cases["cone"][0])[0], str(tmp_path / "c.yaml"))).obstacles[2].shape
    assert len(cone.vertices) == 9
    exact, prism = (build_obstacles(parse(_wall_config(cases[name][0])[0], str(tmp_path / "c.yaml"))).obstacles[2].shape
                    for name in ("cylinder", "prism"))
    assert exact == Cylinder(0.05, 0.2) and len(prism.vertices) == 16
    exact, polytope = (build_obstacles(parse(_wall_config(cases[name][0])[0], str(tmp_path / "c.yaml"))).obstacles[2]
                       .shape for name in ("ellipsoid", "ellipsoid_polytope"))
    assert exact == SolidEllipsoid((0.08, 0.05, 0.05)) and len(polytope.vertices) == 42
    for shape, words in [({"type": "convex_mesh"}, "give a mesh `file` or its `vertices`"),
                         ({"type": "mesh", "vertices": [[0, 0, 0]] * 4}, "or its `vertices` and `faces`"),
                         ({"type": "cylinder", "radius": 0.05, "length": 0.0}, "length"),
                         ({"type": "ellipsoid", "radii": [0.05, 0.0, 0.05]}, r"radii\[1\]: Input should be greater than 0"),
                         ({"type": "convex_mesh", "file": "gone.stl"}, r"obstacles\[2\].shape: mesh file .*gone.stl' not found"),
                         ({"type": "mesh", "file": "gone.stl"}, r"obstacles\[2\].shape: mesh file .*gone.stl' not found"),
                         ({"type": "convex_mesh", "vertices": [[0, 0, 0]] * 4}, r"obstacles\[2\].shape: .*span no volume")]:
        data, parse = _wall_config(shape)
        with pytest.raises(ConfigError, match=words):
            build_obstacles(parse(data, str(tmp_path / "c.yaml")))


def test_the_wall_scene_with_the_crate_as_a_mesh_runs_as_with_the_box():
    """configs/panda_wall.yaml for 1.5 s with the filter, the crate as the convex mesh of its
    corners: the same trajectory and torques as with the box (to round-off)."""
    from collidability.experiment.run import run_experiment

    half = 0.075
    corners = (np.sign(BOX_CORNERS) * half).tolist()
    logs = []
    for shape in ({"type": "box", "size": [0.15, 0.15, 0.15]}, {"type": "convex_mesh", "vertices": corners}):
        data, parse = _wall_config(shape)
        data["simulation"]["duration"] = 1.5
        logs.append(run_experiment(parse(data, "t.yaml"), None, None, safety=True).log)
    box, mesh = logs
    assert mesh.loop == "compiled" and mesh.python_steps == 0
    assert np.abs(mesh.q - box.q).max() <= 1e-9 and np.abs(mesh.tau - box.tau).max() <= 1e-6
    assert np.any(box.safety_intervened)


def test_mujoco_and_the_playback_get_the_mesh():
    mujoco = pytest.importorskip("mujoco")
    import meshcat

    from collidability.engines.mujoco_engine import MujocoEngine
    from collidability.experiment.run import build_experiment
    from collidability.simulation_log import SimulationLog
    from collidability.viz.playback import RecordingWindow, build_scene

    data, parse = _wall_config({"type": "cylinder", "radius": 0.05, "length": 0.2, "sides": ROUND_SIDES})  # the prism
    experiment = build_experiment(parse(data, "t.yaml"))
    model = MujocoEngine(experiment.robot, experiment.obstacles, 1e-3).mj_model
    meshes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
              and model.geom_bodyid[g] == model.nbody - 1]
    assert len(meshes) == 1
    assert model.mesh_vertnum[model.geom_dataid[meshes[0]]] == 2 * ROUND_SIDES
    robot = experiment.robot
    log = SimulationLog.allocate(2, robot.nq, robot.nv, robot.task_dim, len(experiment.obstacles), [], 0.01)
    log.q[:] = experiment.q0
    log.record_obstacles(slice(0, 2), experiment.obstacles.sample_grid([0.0, 0.01]).poses)
    log.steps = 2
    window = RecordingWindow()
    build_scene(meshcat.Visualizer(window=window), robot, experiment.ellipsoids, log, experiment.obstacles)
    assert b"BufferGeometry" in window.tree["meshcat"]["obstacles"]["obstacle3"]["shape"].object


def test_live_meshes_run_compiled_and_match_a_controller_built_with_them():
    """set_shapes with a tracked convex mesh, then with boxes only (a narrower sizes row): the
    compiled step rebuilds its buffers for each and gives the torque of a controller built with
    that scene."""
    from collidability.experiment.run import build_experiment
    from collidability.obstacles import Box, Obstacle, Scene, UniformMotion

    data, parse = bundled_config_data("panda_shelf")
    experiment = build_experiment(parse(data, "t.yaml"))
    reactive = experiment.simulator.reactive
    rock = Obstacle(ConvexMesh(np.random.default_rng(4).normal(size=(20, 3)) * 0.05),
                    UniformMotion([0.6, 0.2, 0.4], [0.0, -0.2, 0.0], t0=0.2), "rock")
    board = Obstacle(Box((0.3, 0.6, 0.02)), UniformMotion([0.8, 0.0, 0.1], [0.0, 0.0, 0.05], t0=0.2), "board")
    data["obstacles"] = [{"name": "x", "radius": 0.05, "motion": {"type": "static", "position": [3, 3, 3]}}]
    other = build_experiment(parse(data, "t.yaml")).simulator.reactive
    for tracked in ([rock, board], [board]):
        reactive.set_shapes(tracked)
        assert reactive.compiled_step() is not None, reactive.compiled_reason
        tau = reactive.compute(0.4, experiment.q0, experiment.v0)
        other.obstacles = Scene(tracked)
        assert np.abs(other.compute(0.4, experiment.q0, experiment.v0) - tau).max() <= 1e-9 * (1 + np.abs(tau).max())
    widths = {key[3] for key in reactive.compiled_step()._kernels}
    assert widths == {3, len(rock.shape.packed())}


@pytest.mark.slow
def test_in_the_bundled_bin_the_filter_keeps_clear_on_both_engines():
    """configs/panda_bin.yaml: the hand goes down into an open bin (a mesh of 28 triangles, split
    into convex pieces); with the filter every link keeps clear of every piece within every limit,
    in the compiled loop and in MuJoCo."""
    from test_primitives import _filter_keeps_clear_on_both_engines

    from collidability.experiment.config import bundled_configs

    path = str(next(p for p in bundled_configs() if p.stem == "panda_bin"))  # the mesh file is beside it

    def config_for(engine):
        data, parse = bundled_config_data("panda_bin", simulation__engine=engine)
        return data, lambda data, _name: parse(data, path)

    _filter_keeps_clear_on_both_engines(config_for)


def test_the_look_ahead_reads_moving_shapes_compiled_as_the_proximity_pass_does():
    """The look-ahead's distances to moving boxes, capsules and meshes (one turning) along a run
    of poses: one compiled call gives the proximity pass's values pose by pose (to 1e-12 m); a shape through a
    link (no certificate) sends the poses to the proximity pass, which gives coal's depth."""
    from conftest import random_q
    from test_primitives import _shelf_config

    from collidability.experiment.run import build_experiment
    from collidability.obstacles import Box, Capsule, Obstacle, Scene, UniformMotion

    data, parse = _shelf_config()
    experiment = build_experiment(parse(data, "t.yaml"), lookahead=True)
    supervisor, robot = experiment.simulator.reactive.lookahead, experiment.robot
    rng = np.random.default_rng(5)
    qs = np.array([random_q(robot, rng) for _ in range(30)])
    times = np.linspace(0.0, 0.5, len(qs))
    moving = [Obstacle(Box((0.1, 0.2, 0.1)), UniformMotion([0.5, 0.2, 0.4], [0.0, -0.3, 0.0]), "box"),
              Obstacle(Capsule(0.03, 0.3), UniformMotion([0.4, -0.3, 0.5], [0.1, 0.2, 0.0]), "pole"),
              Obstacle(random_convex_mesh(rng, 2.0), UniformMotion([0.3, 0.3, 0.6], [0.0, 0.0, -0.2],
                                                                   angular_velocity_world=[1.0, -2.0, 0.5]), "rock")]
    plain_path = supervisor._shape_distances_per_pose
    clear = plain_path(qs, times, Scene(moving)).min(axis=(1, 2)) > 0.01  # the poses where no pair penetrates
    qs, times = qs[clear], times[clear]
    assert len(qs) >= 4
    calls = []
    supervisor._shape_distances_per_pose = lambda *args: calls.append(1) or plain_path(*args)
    compiled = supervisor._shape_distances(qs, times, Scene(moving))
    assert not calls, "the compiled call left a pose"
    plain = plain_path(qs, times, Scene(moving))
    assert np.all(np.isfinite(compiled)) and np.abs(compiled - plain).max() <= 1e-12
    link_center = supervisor._distances.links  # a box on a moving link's centre: penetration
    supervisor._state.place(qs[0])
    link_center.update(supervisor._state)
    through = [Obstacle(Box((0.05, 0.05, 0.05)), UniformMotion(link_center.centers[-1], [0.0, 0.0, 0.0]), "through")]
    depth = supervisor._shape_distances(qs[:1], times[:1], Scene(through))
    assert calls and depth[0, -1, 0] < 0
    assert depth[0, -1, 0] == plain_path(qs[:1], times[:1], Scene(through))[0, -1, 0]


@pytest.mark.parametrize("subdivisions", [1, 2])
def test_an_ellipsoid_is_held_within_its_stated_tolerance(subdivisions):
    """The polytope around coal's exact ellipsoid (semi-axes 0.15, 0.08, 0.05): for 1 000 random
    separated link ellipsoids, its distance is never larger than coal's and smaller by at most
    ``ELLIPSOID_REACH`` of the largest semi-axis."""
    from collidability.obstacles.meshes import ELLIPSOID_REACH, ellipsoid_polytope

    axes = np.array([0.15, 0.08, 0.05])
    reach = ELLIPSOID_REACH[subdivisions] * axes.max()
    gaps = _gaps_to_the_exact_shape(ellipsoid_polytope(axes, subdivisions), coal.Ellipsoid(*axes),
                                    np.random.default_rng(6), 1000)
    assert len(gaps) > 500 and gaps.min() >= -1e-6 and gaps.max() <= reach + 1e-6
    with pytest.raises(CollidabilityError, match="3 positive semi-axes"):
        ellipsoid_polytope([0.1, 0.0, 0.1])


def test_the_playback_draws_a_split_mesh_in_one_colour():
    """The bin's convex pieces share the bin's colour; the crossing sphere keeps its own."""
    import meshcat
    import umsgpack

    from collidability.experiment.config import bundled_configs
    from collidability.experiment.run import build_experiment
    from collidability.simulation_log import SimulationLog
    from collidability.viz.playback import RecordingWindow, build_scene

    path = str(next(p for p in bundled_configs() if p.stem == "panda_bin"))
    data, parse = bundled_config_data("panda_bin")
    experiment = build_experiment(parse(data, path))
    robot, scene = experiment.robot, experiment.obstacles
    log = SimulationLog.allocate(1, robot.nq, robot.nv, robot.task_dim, len(scene), [], 0.01)
    log.q[:] = experiment.q0
    log.record_obstacles(slice(0, 1), scene.sample_grid([0.0]).poses)
    log.steps = 1
    window = RecordingWindow()
    build_scene(meshcat.Visualizer(window=window), robot, experiment.ellipsoids, log, scene)
    drawn = window.tree["meshcat"]["obstacles"]

    def colour(k):
        return umsgpack.unpackb(drawn[f"obstacle{k + 1}"]["shape"].object)["object"]["materials"][0]["color"]

    pieces = [k for k, name in enumerate(scene.names) if name.startswith("bin_")]
    assert len(pieces) >= 2 and len({colour(k) for k in pieces}) == 1
    others = [k for k, name in enumerate(scene.names) if name == "crossing"]
    assert colour(others[0]) != colour(pieces[0])
