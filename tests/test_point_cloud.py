"""Point clouds: the voxel cover holds every point, the file formats, the crop and self-filter,
live clouds through ReactiveController.set_point_cloud, the config's point-cloud shape, and a
run whose filter keeps clearance to the points themselves."""

import numpy as np
import pytest
from conftest import bundled_config_data

from collidability.errors import CollidabilityError, ConfigError
from collidability.obstacles.point_cloud import crop, load_points, near_links, outside_links, voxel_spheres


def test_the_voxel_cover_holds_every_point_within_the_voxels_diagonal():
    rng = np.random.default_rng(90)
    points = rng.uniform(-0.5, 0.5, (20_000, 3))
    voxel = 0.07
    centres, radii = voxel_spheres(points, voxel)
    cells = np.unique(np.floor(points / voxel).astype(int), axis=0)
    assert len(centres) == len(cells)
    nearest = np.linalg.norm(points[:, None, :] - centres[None], axis=-1) - radii[None]  # (N, M)
    assert np.all(nearest.min(axis=1) <= 1e-12)  # every point inside some sphere
    assert np.all(radii <= voxel * np.sqrt(3) + 1e-12) and np.all(radii > 0)
    # one voxel's corners: the centre at the voxel's centre, the radius its half diagonal
    corners = np.array([[x, y, z] for x in (0.0, 0.07) for y in (0.0, 0.07) for z in (0.0, 0.07)]) + 0.71
    c, r = voxel_spheres(corners, 0.1)
    assert len(c) == 1 and np.allclose(c[0], 0.745) and r[0] == pytest.approx(0.035 * np.sqrt(3))
    with pytest.raises(CollidabilityError, match="voxel edge must be a positive length"):
        voxel_spheres(points, 0.0)


def _write_ply(path, points, binary):
    header = ("ply\nformat {} 1.0\ncomment test\nelement vertex {}\nproperty float x\nproperty float y\n"
              "property float z\nproperty uchar red\nend_header\n").format(
        "binary_little_endian" if binary else "ascii", len(points))
    if binary:
        table = np.zeros(len(points), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1")])
        table["x"], table["y"], table["z"] = points.T
        path.write_bytes(header.encode() + table.tobytes())
    else:
        path.write_text(header + "".join(f"{x} {y} {z} 7\n" for x, y, z in points))


def _write_pcd(path, points, binary):
    header = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
              f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\n"
              f"DATA {'binary' if binary else 'ascii'}\n")
    table = np.hstack([points, np.ones((len(points), 1))]).astype("<f4")
    if binary:
        path.write_bytes(header.encode() + table.tobytes())
    else:
        path.write_text(header + "".join(" ".join(str(v) for v in row) + "\n" for row in table))


@pytest.mark.parametrize("kind", ["npy", "ply", "ply_binary", "pcd", "pcd_binary"])
def test_the_loaders_read_the_same_points_from_every_format(tmp_path, kind):
    points = np.random.default_rng(91).normal(size=(50, 3)).astype(np.float32).astype(float)
    path = tmp_path / f"cloud.{kind.split('_')[0]}"
    if kind == "npy":
        np.save(path, points)
    elif kind.startswith("ply"):
        _write_ply(path, points, kind.endswith("binary"))
    else:
        _write_pcd(path, points, kind.endswith("binary"))
    assert np.allclose(load_points(path), points, atol=1e-6)


def test_the_loaders_refuse_what_they_cannot_read(tmp_path):
    with pytest.raises(CollidabilityError, match="not found"):
        load_points(tmp_path / "missing.npy")
    (tmp_path / "c.xyz").write_text("0 0 0\n")
    with pytest.raises(CollidabilityError, match=r"unknown format '.xyz'; valid: .npy, .ply, .pcd"):
        load_points(tmp_path / "c.xyz")
    np.save(tmp_path / "bad.npy", np.array([[0.0, np.nan, 1.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(CollidabilityError, match="1 of 2 points are not finite"):
        load_points(tmp_path / "bad.npy")
    np.save(tmp_path / "flat.npy", np.zeros((4, 2)))
    with pytest.raises(CollidabilityError, match=r"expected an \(N, 3\) array"):
        load_points(tmp_path / "flat.npy")
    (tmp_path / "n.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n")
    with pytest.raises(CollidabilityError, match="needs numeric x, y, z properties"):
        load_points(tmp_path / "n.ply")


def test_crop_self_filter_and_near_links_keep_what_they_should(panda, panda_ellipsoids):
    from collidability.proximity import LinkEllipsoids
    from collidability.state import RobotState

    links = LinkEllipsoids(panda, panda_ellipsoids, list(panda_ellipsoids))
    state = RobotState(panda).update(np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]), np.zeros(7))
    centers, rotations = links.placed_at(state)
    on_arm = centers + 0.3 * links.radii * np.array([1.0, 0.0, 0.0]) @ np.eye(3)  # well inside each ellipsoid
    far = np.array([[3.0, 0.0, 0.5], [0.0, 3.0, 0.5]])
    near = state.ee_position - np.array([0.0, 0.0, 0.15])  # below the downward hand
    points = np.vstack([on_arm, far, near])
    assert crop(points, np.zeros(3), 1.5).tolist() == [True] * len(on_arm) + [False, False, True]
    keep = outside_links(points, centers, rotations, links.radii, 0.02)
    assert not keep[: len(on_arm)].any() and keep[len(on_arm):].all()
    assert near_links(points[-3:], np.full(3, 0.01), centers, links.radii.max(axis=1), 0.3).tolist() == [False,
                                                                                                        False, True]


def _cloud_experiment(safety: bool):
    from collidability.experiment.config import bundled_configs, load_config
    from collidability.experiment.run import build_experiment

    config = load_config(next(p for p in bundled_configs() if p.stem == "panda_crossing"))
    return build_experiment(config, measure="min_distance", safety=safety)


def _box_cloud(centre, size, n, rng):
    """``n`` points on the faces of an axis-aligned box (a crate a camera sees)."""
    face = rng.integers(0, 3, n)
    points = rng.uniform(-0.5, 0.5, (n, 3))
    points[np.arange(n), face] = rng.choice([-0.5, 0.5], n)
    return centre + points * np.asarray(size)


def test_a_live_cloud_becomes_spheres_near_the_arm_and_runs_compiled():
    """Points on the arm are dropped, far ones cropped, the rest covered; the compiled step runs
    them and equals the per-step Python path; None goes back to the configured spheres."""
    rng = np.random.default_rng(92)
    experiment = _cloud_experiment(safety=True)
    reactive = experiment.simulator.reactive
    q0 = experiment.q0
    reactive.compute(0.0, q0, experiment.v0)
    links = reactive.safety.links
    centers, _ = links.placed_at(reactive.state)
    crate = _box_cloud(centers[-1] + [0.0, 0.0, 0.3], (0.2, 0.2, 0.1), 3000, rng)
    on_arm = centers + 0.01 * rng.normal(size=centers.shape)
    far = rng.uniform(4.0, 5.0, (500, 3))
    count = reactive.set_point_cloud(np.vstack([crate, on_arm, far]), voxel=0.04)
    spheres = reactive.live_obstacles.spheres
    assert count == len(spheres.radii) > 0
    assert np.all(np.linalg.norm(spheres.positions - (centers[-1] + [0.0, 0.0, 0.3]), axis=1) < 0.3)  # the crate's only
    inside = np.linalg.norm(crate[:, None] - spheres.positions[None], axis=-1) - spheres.radii[None]
    near = np.linalg.norm(crate - centers[-1], axis=1) < 0.25
    assert np.all(inside.min(axis=1)[near] <= 1e-12)  # the kept spheres cover the crate's near points
    assert reactive.compiled_step() is not None, reactive.compiled_reason
    tau = reactive.compute(0.01, q0, experiment.v0)
    reference = _cloud_experiment(safety=True).simulator.reactive
    reference.compiled = False
    reference.compute(0.0, q0, experiment.v0)
    reference.set_point_cloud(np.vstack([crate, on_arm, far]), voxel=0.04)
    assert np.abs(reference.compute(0.01, q0, experiment.v0) - tau).max() <= 1e-9 * (1 + np.abs(tau).max())
    assert reactive.set_point_cloud(None) == 0 and len(reactive._obstacles_at(0.0).spheres.radii) == 2
    with pytest.raises(CollidabilityError, match=r"set_point_cloud: points: expected an \(N, 3\) array"):
        reactive.set_point_cloud(np.zeros((3, 2)))


@pytest.mark.slow
def test_the_filter_keeps_clearance_to_the_cloud_itself():
    """The min-distance law in a user's loop, a crate of points in the arm's way, the cloud fed at
    30 Hz: without the filter a link enters the crate's points; with it, every point stays
    outside every link ellipsoid with (nearly) the clearance margin."""
    from collidability.engines.integration import integrate_step
    from collidability.geometry.distance import polish_ellipsoid_sphere

    rng = np.random.default_rng(93)
    least = {}
    for safety in (False, True):
        experiment = _cloud_experiment(safety=safety)
        reactive = experiment.simulator.reactive
        robot = experiment.robot
        crate = _box_cloud(np.array([0.45, 0.22, 0.42]), (0.12, 0.12, 0.12), 4000, np.random.default_rng(94))
        links = reactive.safety.links if safety else reactive.controller.subtasks[0].measure.links
        q, v = experiment.q0.copy(), experiment.v0.copy()
        data = robot.model.createData()
        worst = np.inf
        dt = 1e-3
        for k in range(2000):
            t = k * dt
            if k % 33 == 0:
                reactive.set_point_cloud(crate + 1e-4 * rng.normal(size=crate.shape), q=q, voxel=0.03)
            tau = reactive.compute(t, q, v)
            if k % 10 == 0:
                centers, rotations = links.placed_at(reactive.state)
                _, d, _, _ = polish_ellipsoid_sphere(links.radii, rotations, centers, crate, np.zeros(len(crate)))
                worst = min(worst, float(d.min()))
            q, v = integrate_step(robot.model, data, q, v, tau, dt)
        least[safety] = worst
    assert least[False] < 0.0, least  # the law alone enters the points
    margin = _cloud_experiment(True).simulator.reactive.safety.settings.clearance_margin
    assert least[True] >= margin - 0.005, least


def test_a_configs_point_cloud_becomes_its_voxel_spheres(tmp_path):
    import yaml

    from collidability.experiment.config import bundled_configs, config_from_dict, load_config
    from collidability.experiment.run import build_obstacles

    config = load_config(next(p for p in bundled_configs() if p.stem == "panda_cloud"))
    scene = build_obstacles(config)
    points = load_points(config.resolve("scenes/pillar_cloud.npy")) + [0.62, 0.2, 0.3]
    sample = scene.sample(0.0).spheres
    assert len(scene) == len(sample.radii) > 20 and scene.names[0] == "pillar_0"
    gap = np.linalg.norm(points[:, None] - sample.positions[None], axis=-1) - sample.radii[None]
    assert np.all(gap.min(axis=1) <= 1e-9)  # every point of the file inside the cover, at its pose
    data = yaml.safe_load(next(p for p in bundled_configs() if p.stem == "panda_cloud").read_text())
    data["obstacles"][0]["shape"]["file"] = "nowhere.npy"
    with pytest.raises(ConfigError, match=r"obstacles\[0\].shape.file: point cloud file not found"):
        build_obstacles(config_from_dict(data, str(tmp_path / "c.yaml")))


def test_the_compiled_cover_equals_the_numpy_functions(panda, panda_ellipsoids):
    """CloudCover (crop, self-filter and voxel cover in one compiled pass) against crop,
    outside_links and voxel_spheres on the same grid: the same spheres (in another order), frame
    after frame on the same grid; a grid too fine for memory takes the numpy path."""
    from collidability.obstacles.point_cloud import CloudCover, nearest_spheres
    from collidability.proximity import LinkEllipsoids
    from collidability.state import RobotState

    rng = np.random.default_rng(95)
    links = LinkEllipsoids(panda, panda_ellipsoids, list(panda_ellipsoids))
    state = RobotState(panda).update(np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]), np.zeros(7))
    centers, rotations = links.placed_at(state)
    cover = CloudCover(np.zeros(3), 1.2, 0.04)
    assert cover.compiled
    for _ in range(3):
        points = np.vstack([rng.uniform(-1.5, 1.5, (20_000, 3)), centers + 0.01 * rng.normal(size=centers.shape)])
        c, r = cover.spheres(points, centers, rotations, links.radii, 0.03)
        kept = points[crop(points, np.zeros(3), 1.2)]
        kept = kept[outside_links(kept, centers, rotations, links.radii, 0.03)]
        c_ref, r_ref = voxel_spheres(kept, 0.04, cover.origin)
        assert len(c) == len(c_ref) > 100
        order, order_ref = np.lexsort(c.T), np.lexsort(c_ref.T)
        assert np.allclose(c[order], c_ref[order_ref], atol=1e-12) and np.allclose(r[order], r_ref[order_ref], atol=1e-12)
    fine = CloudCover(np.zeros(3), 1.2, 0.005)
    assert not fine.compiled and len(fine.spheres(points, centers, rotations, links.radii, 0.03)[0]) > 0
    chosen = nearest_spheres(c, r, centers, links.radii.max(axis=1), 0.3, 10)
    gaps = (np.linalg.norm(c[:, None] - centers[None], axis=-1) - r[:, None] - links.radii.max(axis=1)[None]).min(axis=1)
    assert len(chosen) == 10 and np.all(np.diff(gaps[chosen]) >= 0)
    every = nearest_spheres(c, r, centers, links.radii.max(axis=1), 0.3, len(c))  # the compiled test, no cap
    assert set(every.tolist()) == set(np.flatnonzero(near_links(c, r, centers, links.radii.max(axis=1), 0.3)).tolist())
    assert gaps[chosen].max() <= np.sort(gaps[gaps <= 0.3])[9] + 1e-15  # the nearest ten


def test_the_example_writes_the_bundled_cloud_and_draws_its_cover(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out, figure = tmp_path / "cloud.npy", tmp_path / "cover.png"
    res = subprocess.run([sys.executable, str(root / "examples" / "make_pillar_cloud.py"), "--out", str(out),
                          "--figure", str(figure)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert np.array_equal(np.load(out), np.load(root / "configs" / "scenes" / "pillar_cloud.npy"))
    assert figure.stat().st_size > 10_000 and "56 spheres" in res.stdout


def test_the_playback_draws_a_configs_cloud_points_with_its_spheres():
    """The scene keeps the file's points beside the cover; the playback draws them in the first
    sphere's frame, so that pose carries them to where the file's points are."""
    import meshcat
    import umsgpack

    from collidability.experiment.run import build_experiment
    from collidability.simulation_log import SimulationLog
    from collidability.viz.playback import RecordingWindow, build_scene

    data, parse = bundled_config_data("panda_cloud")
    data["obstacles"][0]["motion"] = {"type": "uniform", "start": [0.62, 0.2, 0.3], "velocity": [0.0, 0.1, 0.0]}
    data["obstacles"][0].pop("pose")
    from collidability.experiment.config import bundled_configs

    path = next(p for p in bundled_configs() if p.stem == "panda_cloud")
    experiment = build_experiment(parse(data, str(path)))  # its file names resolve beside the bundled config
    scene = experiment.obstacles
    (cloud,) = scene.point_clouds
    points = load_points(experiment.config.resolve("scenes/pillar_cloud.npy"))
    assert cloud.name == "pillar" and len(cloud.offsets) == len(points)
    assert list(cloud.indices) == list(range(len(scene)))  # the cloud is every obstacle here
    t = 0.5
    first_centre = scene.sample(t).spheres.positions[0]
    np.testing.assert_allclose(first_centre + cloud.offsets, points + [0.62, 0.2 + 0.1 * t, 0.3], atol=1e-12)
    robot = experiment.robot
    log = SimulationLog.allocate(2, robot.nq, robot.nv, robot.task_dim, len(scene), [], 0.01)
    log.q[:] = experiment.q0
    log.x_e[:] = [0.5, 0.0, 0.4]
    log.record_obstacles(slice(0, 2), scene.sample_grid([0.0, 0.01]).poses)
    log.steps = 2
    window = RecordingWindow()
    build_scene(meshcat.Visualizer(window=window), robot, experiment.ellipsoids, log, scene)
    drawn = umsgpack.unpackb(window.tree["meshcat"]["obstacles"]["obstacle1"]["points"].object)["object"]
    assert drawn["object"]["type"] == "Points"
    (geometry,) = drawn["geometries"]
    position = np.frombuffer(geometry["data"]["attributes"]["position"]["array"].data, dtype=np.float32)
    np.testing.assert_allclose(position.reshape(-1, 3), cloud.offsets, atol=1e-6)
