"""Study 2's scene families and failure taxonomy (docs/study2.md).

Each family's defining property is checked on its own draws; the collision-course family is
pinned to the draws made before families existed, so a seed still gives the same scenes.
"""

import hashlib
import json

import numpy as np
import pytest
import yaml
from test_sweep import PLANAR

from collidability.experiment.config import config_from_dict, default_config_path, load_config
from collidability.experiment.metrics import compute_metrics
from collidability.experiment.run import build_experiment, build_robot, run_experiment
from collidability.experiment.run_store import collect_rows, run_path, write_json_atomically
from collidability.experiment.scene_families import (
    FAMILIES,
    SceneDraw,
    _clear_of_the_path,
    _kinematic_pass,
    generate_scenes,
)
from collidability.experiment.sweep import run_sweep
from collidability.measures.base import SceneSample
from collidability.measures.min_distance import MinDistanceMeasure
from collidability.state import RobotState

#: sha256 of the collision-course draws (start pose, path, obstacles; rounded to 1e-9) of the
#: planar test config, seed 3, 4 scenes, made by the generator before families existed (85730f0).
COLLISION_COURSE_DRAWS = "00d9b23154ed0058bffc889c3ea58653ea70381c9556c055eebdbd8786eb92f4"


def _rounded(x):
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return round(x, 9) if isinstance(x, float) else x


@pytest.fixture(scope="module")
def planar():
    return config_from_dict(yaml.safe_load(PLANAR), "planar.yaml")


@pytest.fixture(scope="module")
def paper():
    data = yaml.safe_load(default_config_path().read_text())
    data["simulation"]["dt"] = 0.002
    return config_from_dict(data, str(default_config_path()))


def test_collision_course_is_the_draw_made_before_families(planar):
    scenes = generate_scenes(planar, 4, 3)
    drawn = _rounded([[s.config["robot"]["initial_q"], s.config["task"]["trajectory"], s.config["obstacles"]]
                      for s in scenes])
    assert hashlib.sha256(json.dumps(drawn, sort_keys=True).encode()).hexdigest() == COLLISION_COURSE_DRAWS
    assert generate_scenes(planar, 4, 3, family="collision_course")[0].config == scenes[0].config


def test_the_draws_do_not_depend_on_the_compiled_state_update(planar, monkeypatch):
    """Scenes are drawn with Pinocchio's own calls, so the compiled kernel's round-off cannot move
    a draw by one bit (a resumed study would then find none of its stored runs)."""
    import collidability.state as state_module

    before = generate_scenes(planar, 3, 5, family="crossing")
    real = state_module.state_terms

    def perturbed(*args):
        real(*args)
        args[-1][:] *= 1.0 + 1e-13

    monkeypatch.setattr(state_module, "state_terms", perturbed)
    after = generate_scenes(planar, 3, 5, family="crossing")
    assert [s.config for s in after] == [s.config for s in before]


def _path(base, scene):
    robot = build_robot(config_from_dict(scene.config, "scene"))
    cfg = config_from_dict(scene.config, "scene")
    q0 = np.asarray(cfg.robot.initial_q)
    threshold = max(base.controller.damping.threshold, 1e-6)
    path, why = _kinematic_pass(robot, RobotState, q0, np.asarray(cfg.task.trajectory.displacement),
                                cfg.task.trajectory.duration, threshold)
    assert why is None
    return robot, cfg, path


def test_near_miss_never_comes_within_a_radius_and_the_paper_law_alone_never_collides(paper):
    scenes = generate_scenes(paper, 3, 11, family="near_miss")
    for scene in scenes:
        robot, cfg, path = _path(paper, scene)
        experiment = build_experiment(cfg, measure="none")
        state = RobotState(robot)
        closest = _clear_of_the_path(robot, experiment.ellipsoids, state, path, experiment.obstacles,
                                     cfg.task.trajectory.duration, 1.0)
        assert closest >= experiment.obstacles.radii.min()
        result = run_experiment(cfg, None, measure="none", plots=False, playback=False)
        assert result.metrics["collided"] is False, scene.index
        assert result.metrics["min_clearance_m"] > 0.5 * experiment.obstacles.radii.min()


def test_the_near_miss_check_counts_the_fixed_base(panda, panda_ellipsoids):
    """A sphere beside the fixed base only (study 2, version 1, missed it: 5 of 100 Panda near-miss
    scenes hit the base) comes within its radius of the arm."""
    from collidability.obstacles import Scene, SphereObstacle, StaticMotion

    state = RobotState(panda)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    state.update(q, np.zeros(panda.nv))
    base = state.link_placement("panda_link0")
    base_ellipsoid = panda_ellipsoids["panda_link0"]
    radius = 0.05
    moving_only = MinDistanceMeasure(panda, panda_ellipsoids, geometry="ellipsoid")

    def beside(axis: int, sign: float) -> np.ndarray:  # 3 cm out along a principal axis: d = 0.03 exactly
        side = sign * base.rotation @ base_ellipsoid.rotation[:, axis]
        return base.act(base_ellipsoid.center) + side * (base_ellipsoid.radii[axis] + radius + 0.03)

    def moving_clearance(centre: np.ndarray) -> float:
        scene = SceneSample(0.0, centre[None], np.zeros((1, 3)), np.array([radius]), np.zeros(3))
        return float(moving_only.compute_distances(state, scene).min())

    centre = max((beside(axis, sign) for axis in range(3) for sign in (1.0, -1.0)), key=moving_clearance)
    assert moving_clearance(centre) > radius  # the moving links alone pass the check
    obstacles = Scene([SphereObstacle(radius, StaticMotion(centre), "beside_the_base")])
    path = np.tile(q, (5, 1))
    closest = _clear_of_the_path(panda, panda_ellipsoids, state, path, obstacles, 1.0, 1.0)
    assert closest == pytest.approx(0.03, abs=1e-6)


def test_hand_aims_every_sphere_at_the_last_link(paper):
    scene = generate_scenes(paper, 1, 5, family="hand")[0]
    robot, cfg, path = _path(paper, scene)
    experiment = build_experiment(cfg, measure="none")
    last = robot.moving_links[-1].name
    state = RobotState(robot)
    duration = cfg.task.trajectory.duration
    assert len(cfg.obstacles) >= 2
    for obstacle in cfg.obstacles:
        start, velocity = np.asarray(obstacle.motion.start), np.asarray(obstacle.motion.velocity)
        # the sphere's line passes through the last link's ellipsoid centre at a sample of the
        # path, within half a sample of when it is there (the collision-course draw's timing)
        direction = velocity / np.linalg.norm(velocity)
        misses, late = [], []
        for k, q in enumerate(path):
            state.update(q, np.zeros(robot.nv))
            offset = state.link_placement(last).act(experiment.ellipsoids[last].center) - start
            misses.append(np.linalg.norm(offset - direction * (offset @ direction)))
            late.append(abs(offset @ direction / np.linalg.norm(velocity) - k * duration / (len(path) - 1)))
        k = int(np.argmin(misses))
        assert misses[k] < 1e-9 and late[k] <= 0.5 * duration / (len(path) - 1) + 1e-9


def test_crossing_and_static_clutter_draws(paper):
    counts = []
    for scene in generate_scenes(paper, 4, 2, family="static_clutter"):
        cfg = config_from_dict(scene.config, "scene")
        assert 3 <= len(cfg.obstacles) <= 8 and all(o.motion.type == "static" for o in cfg.obstacles)
        counts.append(len(cfg.obstacles))
    assert len(set(counts)) > 1  # the count is drawn
    crossing = generate_scenes(paper, 4, 2, family="crossing")
    assert all(o["motion"]["type"] == "uniform" for s in crossing for o in s.config["obstacles"])
    # each family's draws are its own, and reproducible
    again = generate_scenes(paper, 4, 2, family="crossing")
    assert [s.config for s in crossing] == [s.config for s in again]
    assert [s.config for s in crossing] != [s.config for s in generate_scenes(paper, 4, 2)]
    with pytest.raises(Exception, match="unknown scene family 'tunnel'; valid choices: collision_course"):
        generate_scenes(paper, 1, 2, family="tunnel")


def test_stuck_and_diverged_and_manipulability_metrics():
    config = load_config(default_config_path())
    experiment = build_experiment(config, measure="none", duration=3.0)
    log = experiment.simulator.run(experiment.q0, experiment.v0, 3.0)
    clearance = {"collision": np.array([0.1]), "ellipsoid": np.array([0.1]), "collision_link": np.array([0]),
                 "index": np.array([0]), "t": np.array([0.0])}
    limits = experiment.controller.torque_limits
    m = compute_metrics(experiment.robot, limits, log, clearance, path_end_s=2.0)
    assert m["stuck"] is False and m["diverged"] is False
    assert m["mean_manipulability"] == pytest.approx(log.manipulability.mean())
    assert m["min_manipulability"] == pytest.approx(log.manipulability.min())
    # an error above 1 cm for 0.6 s after the path's end: stuck
    after = np.flatnonzero(log.t > 2.0)[:600]  # dt = 1 ms: 0.6 s
    log.error[after, 0] = 0.02
    assert compute_metrics(experiment.robot, limits, log, clearance, path_end_s=2.0)["stuck"] is True
    log.error[after[400:], 0] = 0.0  # 0.4 s only: not stuck
    assert compute_metrics(experiment.robot, limits, log, clearance, path_end_s=2.0)["stuck"] is False
    colliding = dict(clearance, collision=np.array([-0.1]))
    log.error[after, 0] = 0.02
    assert compute_metrics(experiment.robot, limits, log, colliding, path_end_s=2.0)["stuck"] is False
    assert compute_metrics(experiment.robot, limits, log, clearance)["stuck"] is None
    log.error_message = "simulation diverged at t = 1.0 s"
    assert compute_metrics(experiment.robot, limits, log, clearance, path_end_s=2.0)["diverged"] is True


def test_avoidable_comes_from_the_scenes_escape_check(tmp_path):
    scenes = [SceneDraw(0, {}, [], "hand"), SceneDraw(1, {}, [], "hand"), SceneDraw(0, {}, [], "near_miss")]
    rows = {(0, "hand", "escape"): False, (0, "hand", "collidability"): True, (1, "hand", "escape"): True,
            (1, "hand", "collidability"): True, (0, "near_miss", "collidability"): False}
    for (index, family, measure), collided in rows.items():
        write_json_atomically(run_path(tmp_path, index, measure, family),
                              {"scene": index, "measure": measure, "collided": collided})
    got = {(r["scene"], r["family"], r["measure"]): r["avoidable"]
           for r in collect_rows(tmp_path, scenes, ["collidability", "escape"])}
    assert got == {(0, "hand", "escape"): True, (0, "hand", "collidability"): True,
                   (1, "hand", "escape"): False, (1, "hand", "collidability"): False,
                   (0, "near_miss", "collidability"): None}  # no escape check: unknown
    assert run_path(tmp_path, 3, "none").name == "scene0003_none.json"  # as before families
    assert run_path(tmp_path, 3, "none", "hand").name == "hand0003_none.json"


def test_a_sweep_over_two_families_reports_each(planar, tmp_path):
    import concurrent.futures as cf

    with cf.ThreadPoolExecutor(2) as pool:
        rows = run_sweep(planar, tmp_path, 2, 4, ["none", "collidability", "escape"], executor=pool,
                         families=["collision_course", "crossing"])
    assert len(rows) == 12 and {r["family"] for r in rows} == {"collision_course", "crossing"}
    assert all(r["avoidable"] is not None for r in rows if not r.get("error"))
    scenes = json.loads((tmp_path / "scenes.json").read_text())
    assert scenes["families"] == ["collision_course", "crossing"] and len(scenes["scenes"]) == 4
    report = (tmp_path / "report.md").read_text()
    assert "| crossing | collidability |" in report and "| collision_course | escape |" in report
    assert "--family collision_course --family crossing" in report
    assert (tmp_path / "collision_rate_by_family.png").is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["by_family"]) == {"collision_course", "crossing"}
    table = (tmp_path / "results.csv").read_text().splitlines()
    assert table[0].startswith("family,scene,measure") and table[1].startswith("collision_course,0,")
    assert set(FAMILIES) >= {"collision_course", "crossing"}


def test_the_cli_offers_every_family():
    from collidability.cli import FamilyChoice

    assert tuple(f.value for f in FamilyChoice) == FAMILIES


@pytest.fixture(scope="module")
def panda_base():
    from collidability.experiment.config import bundled_configs

    return load_config(next(p for p in bundled_configs() if p.stem == "panda_crossing"))


def test_table_clutter_stands_shapes_on_the_table_beside_a_path_clear_of_it(panda_base):
    from collidability.experiment.run import build_obstacle_set
    from collidability.experiment.scene_families import TABLE
    from collidability.geometry import fit_link_ellipsoids

    robot = build_robot(panda_base)
    ellipsoids = fit_link_ellipsoids(robot, panda_base.ellipsoids.method)
    kinds = set()
    for scene in generate_scenes(panda_base, 3, 5, family="table_clutter"):
        obstacles = scene.config["obstacles"]
        assert obstacles[0] == TABLE and 3 <= len(obstacles) - 1 <= 6
        for o in obstacles[1:]:
            shape, z = o["shape"], o["pose"]["position"][2]
            kinds.add(shape["type"])
            bottom = z - (0.5 * shape["size"][2] if shape["type"] == "box" else 0.5 * shape["length"])
            assert bottom == pytest.approx(0.0, abs=1e-12), "it stands on the table top"
        cfg = config_from_dict(scene.config, "scene")
        q0 = np.array(cfg.robot.initial_q)
        path, _ = _kinematic_pass(robot, RobotState, q0, np.array(cfg.task.trajectory.displacement),
                                  cfg.task.trajectory.duration, max(cfg.controller.damping.threshold, 1e-6))
        state = RobotState(robot, backend="python")
        table = build_obstacle_set([cfg.obstacles[0]])
        assert _clear_of_the_path(robot, ellipsoids, state, path, table, cfg.task.trajectory.duration, 0.1) >= 0.02
    assert kinds == {"box", "cylinder"}


def test_a_shelf_holds_the_paths_end_in_its_compartment(panda_base):
    from collidability.experiment.scene_families import BOARD

    robot = build_robot(panda_base)
    for scene in generate_scenes(panda_base, 3, 6, family="shelf"):
        boards = {o["name"]: o for o in scene.config["obstacles"]}
        assert sorted(boards) == ["shelf_back", "shelf_bottom", "shelf_left", "shelf_right", "shelf_top"]
        state = RobotState(robot, backend="python").update(np.array(scene.config["robot"]["initial_q"]),
                                                           np.zeros(robot.nv))
        end = state.ee_position + np.array(scene.config["task"]["trajectory"]["displacement"])
        pos = {n: np.array(b["pose"]["position"]) for n, b in boards.items()}
        assert pos["shelf_bottom"][2] + 0.5 * BOARD < end[2] < pos["shelf_top"][2] - 0.5 * BOARD
        yaw = boards["shelf_back"]["pose"]["rpy"][2]
        across = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        along = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        assert pos["shelf_right"] @ across < end @ across < pos["shelf_left"] @ across
        assert end @ along < pos["shelf_back"] @ along
        assert end @ along > pos["shelf_back"] @ along - boards["shelf_bottom"]["shape"]["size"][0], "past the opening"


def test_moving_shapes_cross_in_orientations_they_keep(panda_base):
    from collidability.experiment.run import build_obstacle_set

    scenes = generate_scenes(panda_base, 3, 7, family="moving_shapes")
    kinds = {o["shape"]["type"] for s in scenes for o in s.config["obstacles"]}
    assert kinds == {"box", "capsule"}
    cfg = config_from_dict(scenes[0].config, "scene")
    scene = build_obstacle_set(cfg.obstacles)
    first = scene.sample(0.0).primitives  # the scene's buffers: copied before the next sample
    frames, positions, velocities = first.frames.copy(), first.positions.copy(), first.velocities.copy()
    later = scene.sample(1.0).primitives
    assert not np.allclose(frames, np.eye(3))  # the drawn orientation, through the config's rpy
    np.testing.assert_array_equal(later.frames, frames)
    np.testing.assert_allclose(later.positions - positions, velocities)
