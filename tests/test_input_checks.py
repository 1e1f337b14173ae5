"""The public boundary checks its inputs: ellipsoid files, the pair function and scene samples.

Each case here was a traceback, a silent misuse or a wrong number before it was checked.
"""

import numpy as np
import pytest
import yaml

from collidability import pair_collidability
from collidability.errors import CollidabilityError
from collidability.geometry import fit_link_ellipsoids, load_ellipsoids, save_ellipsoids
from collidability.measures import CollidabilityMeasure, MinDistanceMeasure
from collidability.measures.base import SceneSample
from collidability.robot import Robot
from collidability.state import RobotState


@pytest.fixture(scope="module")
def arm():
    return Robot.load("choi_kim_4link")


@pytest.fixture(scope="module")
def ellipsoids(arm):
    return fit_link_ellipsoids(arm, "spheroid")


# ---- ellipsoid files -----------------------------------------------------------------------

def test_a_saved_ellipsoid_file_loads_back(arm, ellipsoids, tmp_path):
    save_ellipsoids(tmp_path / "e.yaml", ellipsoids, arm.name)
    loaded = load_ellipsoids(tmp_path / "e.yaml", arm)
    assert set(loaded) == set(ellipsoids)
    np.testing.assert_allclose(loaded["link2"].radii, ellipsoids["link2"].radii)


@pytest.mark.parametrize("text, expected", [
    ("links: {link1: [1, 2\n", "not valid YAML"),
    ("- link1\n- link2\n", "top level is a list; expected a mapping"),
    ("robot: choi_kim_4link\nlinks: {}\nextra: 1\n", "unknown keys \\['extra'\\]"),
    ("frame: world\nlinks: {}\n", "frame: 'world'; the only valid frame is 'link'"),
    ("links: [1, 2]\n", "expected a 'links' mapping"),
    ("links: {link2: {center: [.nan, 0, 0], radii: [0.3, 0.05, 0.05]}}\n", "links.link2: ellipsoid center must be finite"),
    ("links: {link2: {center: [0, 0, 0], radii: [0.3, -0.05, 0.05]}}\n", "links.link2: ellipsoid radii must be positive"),
    ("links: {link2: {center: [0, 0], radii: [0.3, 0.05, 0.05]}}\n", "links.link2: "),
    ("links: {link2: {center: [0, 0, 0]}}\n", "links.link2: missing key 'radii'"),
    ("links: {link9: {center: [0, 0, 0], radii: [0.3, 0.05, 0.05]}}\n", "links.link9: not a link.*valid links: link1"),
    ("robot: panda\nlinks: {}\n", "robot: 'panda', but the loaded robot is 'choi_kim_4link'"),
])
def test_a_bad_ellipsoid_file_gets_an_error_naming_the_file_and_the_key(arm, tmp_path, text, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CollidabilityError, match=expected) as info:
        load_ellipsoids(path, arm)
    assert str(path) in str(info.value)


def test_a_missing_ellipsoid_file_is_named(arm, tmp_path):
    with pytest.raises(CollidabilityError, match="ellipsoid file not found: .*nope.yaml"):
        load_ellipsoids(tmp_path / "nope.yaml", arm)


def test_a_config_with_another_robots_ellipsoid_file_is_refused_before_simulating(ellipsoids, tmp_path):
    from collidability.experiment.config import default_config_path, load_config
    from collidability.experiment.run import run_experiment

    save_ellipsoids(tmp_path / "e.yaml", ellipsoids, "panda")
    data = yaml.safe_load(default_config_path().read_text())
    data["ellipsoids"] = {"file": str(tmp_path / "e.yaml")}
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(CollidabilityError, match="robot: 'panda'"):
        run_experiment(load_config(tmp_path / "scene.yaml"), tmp_path / "out", plots=False, playback=False)
    assert not (tmp_path / "out" / "trajectory.npz").exists()


# ---- pair_collidability ----------------------------------------------------------------------

GOOD = dict(link_center=[0.0, 0.0, 0.0], link_rotation=np.eye(3), link_radii=[0.3, 0.05, 0.05],
            obstacle_center=[1.0, 0.0, 0.0], obstacle_radius=0.1, relative_velocity=[-1.0, 0.0, 0.0])


def test_pair_collidability_of_a_head_on_pair_is_the_inverse_gap():
    # head on along the long axis: the collision distance is the gap, 1 - 0.3 - 0.1 = 0.6 m
    assert pair_collidability(**GOOD) == pytest.approx(1 / 0.6)
    batch = pair_collidability(**{**GOOD, "obstacle_center": [[1.0, 0, 0], [2.0, 0, 0]]})
    np.testing.assert_allclose(batch, [1 / 0.6, 1 / 1.6])


@pytest.mark.parametrize("change, expected", [
    ({"link_center": [np.nan, 0, 0]}, "link_center has non-finite entries"),
    ({"relative_velocity": [np.inf, 0, 0]}, "relative_velocity has non-finite entries"),
    ({"obstacle_center": [[1.0, 0.0]]}, "obstacle_center has shape \\(1, 2\\); expected \\(3,\\) or \\(P, 3\\)"),
    ({"link_rotation": np.eye(2)}, "link_rotation has shape \\(2, 2\\)"),
    ({"obstacle_center": [[1, 0, 0], [2, 0, 0]], "relative_velocity": [[-1, 0, 0]], "obstacle_radius": [0.1]},
     "batch shape \\(1,\\) but obstacle_center has \\(2,\\)"),
    ({"obstacle_radius": -0.1}, "obstacle_radius must be >= 0"),
    ({"link_radii": [0.3, 0.0, 0.05]}, "link_radii must be > 0"),
    ({"distance_floor": 0.0}, "distance_floor must be > 0 m, got 0.0"),
    ({"still_speed": -1.0}, "still_speed must be > 0"),
    ({"phi_max": 4.0}, "phi_max must be in \\(0, pi\\]"),
    ({"rim_smoothing": np.nan}, "rim_smoothing must be in \\[0, 1\\]"),
])
def test_pair_collidability_refuses_nonsense(change, expected):
    with pytest.raises(CollidabilityError, match=expected):
        pair_collidability(**{**GOOD, **change})


def test_measures_refuse_bad_parameters(arm, ellipsoids):
    with pytest.raises(CollidabilityError, match="distance_floor must be > 0"):
        CollidabilityMeasure(arm, ellipsoids, distance_floor=0.0)
    with pytest.raises(CollidabilityError, match="distance_floor must be > 0"):
        MinDistanceMeasure(arm, ellipsoids, distance_floor=-1.0)


# ---- scene samples, as Measure.evaluate sees them ---------------------------------------------

def _scene(**change):
    fields = dict(time=0.0, obstacle_positions=np.array([[1.0, 0.5, 0.5]]), obstacle_velocities=np.zeros((1, 3)),
                  obstacle_radii=np.array([0.1]), task_velocity=np.zeros(3))
    return SceneSample(**{**fields, **change})


@pytest.mark.parametrize("change, expected", [
    ({"obstacle_positions": np.array([[1.0, 0.5]])}, "obstacle_positions: shape \\(1, 2\\); expected \\(1, 3\\)"),
    ({"obstacle_velocities": np.zeros((2, 3))}, "obstacle_velocities: shape \\(2, 3\\); expected \\(1, 3\\)"),
    ({"obstacle_radii": np.array([0.1, 0.2])}, "obstacle_radii: shape \\(2,\\); expected \\(1,\\)"),
    ({"obstacle_radii": np.array([-0.1])}, "obstacle_radii: must be >= 0"),
    ({"obstacle_positions": np.array([[np.nan, 0.5, 0.5]])}, "obstacle_positions: non-finite"),
    ({"obstacle_accelerations": np.zeros((3, 3))}, "obstacle_accelerations: shape \\(3, 3\\)"),
    ({"task_velocity": np.array([np.nan, 0, 0])}, "task_velocity"),
])
def test_a_scene_sample_is_checked_where_it_is_built(change, expected):
    with pytest.raises(CollidabilityError, match=expected):
        _scene(**change)


def test_measure_evaluate_on_a_checked_scene_matches_the_pair_function(arm, ellipsoids):
    state = RobotState(arm).update(np.array([0.3, 0.4, -0.2, 0.5]), np.zeros(arm.nv))
    scene = _scene(obstacle_positions=np.array([[0.6, 0.4, 1.2]]), obstacle_velocities=np.array([[-0.3, 0, 0]]))
    measure = CollidabilityMeasure(arm, ellipsoids, rim_smoothing=0.0)
    value = measure.evaluate(state, scene).value
    links = measure.links
    links.update(state)
    # the desired task velocity is zero, so v_c is the obstacle's velocity
    expected = sum(pair_collidability(links.centers[i], links.rotations[i], links.radii[i], scene.spheres.positions[0],
                                      0.1, scene.spheres.velocities[0], rim_smoothing=0.0) for i in range(len(links)))
    assert value == pytest.approx(expected, rel=1e-12)
    assert value > 0
