"""Configs, the runner, outputs, the CLI and the browser playback."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from collidability.cli import app
from collidability.errors import ConfigError, ObstacleInsideLink
from collidability.experiment.config import (
    bundled_configs,
    config_from_dict,
    default_config_path,
    load_config,
)
from collidability.experiment.run import build_experiment, run_experiment

CONFIGS = bundled_configs()
runner = CliRunner()


def paper_dict():
    return yaml.safe_load(default_config_path().read_text())


def test_configs_are_bundled_and_include_the_paper():
    names = {p.stem for p in CONFIGS}
    assert {"choi_kim_4link", "panda_crossing", "kinova_crossing", "xarm7_crossing", "ur5_position"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_config_loads(path):
    """Each bundled config builds a scene that makes sense: a redundant arm for its task, a path
    that starts at the hand and ends before the run, obstacles that start clear of every link,
    and torque limits for every joint."""
    from collidability.measures import MinDistanceMeasure
    from collidability.measures.base import SceneSample
    from collidability.state import RobotState

    cfg = load_config(path)
    experiment = build_experiment(cfg)
    robot = experiment.robot
    clouds = [o for o in cfg.obstacles if o.shape is not None and o.shape.type in ("point_cloud", "mesh")]
    assert cfg.simulation.duration > 0 and cfg.obstacles
    # a cloud becomes spheres, a mesh convex pieces
    assert len(experiment.obstacles) == len(cfg.obstacles) if not clouds else len(experiment.obstacles) > len(cfg.obstacles)
    assert robot.nv - robot.task_dim >= 1, "no redundancy left for avoidance"
    assert set(experiment.ellipsoids) == set(robot.link_names)
    limits = np.asarray(robot.torque_limits)
    assert limits.shape == (robot.nv,) and np.all(np.isfinite(limits)) and np.all(limits > 0)
    state = RobotState(robot).update(experiment.q0, experiment.v0)
    np.testing.assert_allclose(robot.task.error(state, experiment.trajectory.sample(0.0)), 0, atol=1e-9)
    assert experiment.trajectory.duration <= cfg.simulation.duration
    scene = SceneSample.trusted(0.0, experiment.obstacles.sample(0.0), np.zeros(robot.task_dim))  # every shape
    for geometry in ("ellipsoid", "collision"):
        distances = MinDistanceMeasure(robot, experiment.ellipsoids, geometry=geometry).compute_distances(state, scene)
        assert distances.shape[1] == len(experiment.obstacles) and distances.min() > 0, geometry


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_config_runs_briefly(path, tmp_path):
    result = run_experiment(load_config(path), tmp_path, duration=0.2, plots=False, playback=False)
    assert result.error is None
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["steps"] == 201 and m["torque_bound_violations"] == 0
    data = np.load(tmp_path / "trajectory.npz")
    for key in ("t", "q", "dq", "tau", "tau_R", "tau_N", "x_e", "x_d", "obstacle_centers", "C", "H", "saturated",
                "infeasible", "damped", "penetration", "speed_limited"):
        assert key in data.files, key


def _error_for(mutate) -> str:
    data = paper_dict()
    mutate(data)
    with pytest.raises(ConfigError) as info:
        cfg = config_from_dict(data, "test.yaml")
        run_experiment(cfg, None, duration=0.01, plots=False, playback=False)
    return str(info.value)


def test_unknown_key_names_its_path():
    msg = _error_for(lambda d: d["obstacles"][1]["motion"].update(velocty=[0, 0, 0]))
    assert "obstacles[1].motion.velocty: unknown key" in msg


def test_wrong_type_and_bad_value_are_listed_together():
    def mutate(d):
        d["simulation"]["dt"] = "fast"
        d["obstacles"][0]["radius"] = -1
    msg = _error_for(mutate)
    assert "simulation.dt" in msg and "obstacles[0].radius" in msg


def test_missing_required_key():
    assert "task: required key is missing" in _error_for(lambda d: d.pop("task"))


def test_wrong_vector_length():
    msg = _error_for(lambda d: d["obstacles"][1]["motion"].update(velocity=[1.0, 2.0]))
    assert "obstacles[1].motion.velocity" in msg


def test_singular_initial_pose_is_refused():
    assert "singular" in _error_for(lambda d: d["robot"].update(initial_q=[0, 0, 0, 0]))


def test_wrong_initial_q_size():
    assert "nq = 4" in _error_for(lambda d: d["robot"].update(initial_q=[0, 0.5]))


def test_subtask_speed_limit_length_and_urdf_limits_are_checked(monkeypatch):
    msg = _error_for(lambda d: d["controller"].update(subtask_speed_limit=[1.0, 2.0]))
    assert "controller.subtask_speed_limit" in msg and "one per joint" in msg and "got 2 values" in msg
    assert "controller.subtask_speed_limit" in _error_for(lambda d: d["controller"].update(subtask_speed_limit=-1))
    from collidability.robot import Robot

    real_load = Robot.load

    def no_velocity_limits(*args, **kwargs):
        robot = real_load(*args, **kwargs)
        robot.model.velocityLimit[:] = 0.0
        return robot

    monkeypatch.setattr(Robot, "load", no_velocity_limits)
    from collidability.experiment import run

    monkeypatch.setattr(run, "_ROBOT_CACHE", {})  # load anew, through the patched loader
    msg = _error_for(lambda d: d["controller"].update(subtask_speed_limit="urdf"))
    assert "no positive velocity limit" in msg and "give a number" in msg


def test_subtask_speed_limit_keeps_the_xarm7_scene_within_its_velocity_limits():
    """The bundled xArm7 scene under min_distance: without the limit the self-motion asks for
    more than the URDF velocity limits; with ``urdf`` every logged |g_i| stays within them, and
    so do the joint speeds, with a margin for the task motion."""
    cfg = load_config(next(p for p in CONFIGS if p.name == "xarm7_crossing.yaml"))
    free = run_experiment(cfg, None, "min_distance", duration=2.0, plots=False, playback=False)
    cfg.controller.subtask_speed_limit = "urdf"
    limited = run_experiment(cfg, None, "min_distance", duration=2.0, plots=False, playback=False)
    v_max = 3.14  # xArm7 URDF, every joint
    assert np.max(np.abs(free.log.g)) > 2 * v_max and free.metrics["speed_limited_steps"] == 0
    assert limited.metrics["speed_limited_steps"] > 0 and limited.error is None
    assert np.all(np.abs(limited.log.g) <= v_max * (1 + 1e-12))
    assert limited.metrics["max_joint_speed_over_limit"] < 1.5
    assert free.metrics["max_joint_speed_over_limit"] > limited.metrics["max_joint_speed_over_limit"]


def test_joint_speed_metric_is_the_largest_speed_over_its_urdf_limit():
    result = run_experiment(load_config(default_config_path()), None, duration=1.5, plots=False, playback=False)
    expected = np.max(np.abs(result.log.dq) / 10.0)  # robots/choi_kim_4link.urdf: velocity="10" on every joint
    assert expected > 0.05
    assert result.metrics["max_joint_speed_over_limit"] == pytest.approx(expected, rel=1e-12)
    assert result.metrics["speed_limited_steps"] == 0  # off by default: the paper's law


@pytest.mark.parametrize("name", ["panda_crossing", "kinova_crossing", "xarm7_crossing"])
def test_bundled_scenes_avoid_only_above_the_velocity_limits(name):
    """What docs/reading.md's "Joint speeds" section and the configs' comments state: these scenes
    avoid their obstacles with some joint above its URDF velocity limit, and collide when g is
    held within the limits."""
    cfg = load_config(next(p for p in CONFIGS if p.name == f"{name}.yaml"))
    free = run_experiment(cfg, None, "collidability", plots=False, playback=False)
    cfg.controller.subtask_speed_limit = "urdf"
    limited = run_experiment(cfg, None, "collidability", plots=False, playback=False)
    assert not free.metrics["collided"] and free.metrics["max_joint_speed_over_limit"] > 1.5
    assert limited.metrics["collided"] and limited.metrics["max_joint_speed_over_limit"] < 1.0


def test_obstacle_starting_inside_a_link_is_refused():
    data = paper_dict()
    data["obstacles"][0]["motion"] = {"type": "static", "position": [0.0, 0.0, 0.5]}
    with pytest.raises(ObstacleInsideLink, match="obstacles\\[0\\].*link1"):
        run_experiment(config_from_dict(data, "t.yaml"), None, duration=0.01, plots=False, playback=False)


def test_relative_paths_resolve_against_the_config(tmp_path):
    from collidability.geometry import fit_link_ellipsoids, save_ellipsoids
    from collidability.robot import Robot

    save_ellipsoids(tmp_path / "ell.yaml", fit_link_ellipsoids(Robot.load("choi_kim_4link"), "spheroid"))
    shutil.copy(Path(default_config_path().parent.parent / "robots" / "choi_kim_4link.urdf")
                if (default_config_path().parent.parent / "robots").is_dir()
                else default_config_path().parent.parent / "robots" / "choi_kim_4link.urdf", tmp_path / "arm.urdf")
    data = paper_dict()
    data["robot"] = {**data["robot"], "urdf": "arm.urdf"}
    data["robot"].pop("name")
    data["ellipsoids"] = {"file": "ell.yaml", "overrides": {"link4": {"radii": [0.6, 0.08, 0.08],
                                                                       "center": [0, 0, 0.5]}}}
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(data))
    result = run_experiment(load_config(tmp_path / "scene.yaml"), tmp_path / "out", duration=0.05, plots=False,
                            playback=False)
    assert result.metrics["steps"] == 51
    # The written config.yaml replays from anywhere: its paths are absolute.
    from collidability.experiment.replay import load_result

    _, log = load_result(tmp_path / "out", config_from_dict)
    assert log.steps == 51


def test_divergence_writes_what_was_computed(tmp_path):
    data = paper_dict()
    data["controller"].update(kp=1e7, kv=1e5, measure="none")
    data["robot"]["torque_limits"] = 1e12
    data["simulation"].update(dt=0.01, integrator="euler")
    result = run_experiment(config_from_dict(data, "t.yaml"), tmp_path, plots=True, playback=False)
    assert result.error is not None and "diverged" in result.error
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["error"] and 0 < metrics["steps"] < 601
    assert len(np.load(tmp_path / "trajectory.npz")["t"]) == metrics["steps"]


def test_a_clearance_sample_that_coal_cannot_compute_is_counted_not_fatal(tmp_path, monkeypatch):
    from collidability.errors import CollidabilityError
    from collidability.measures.min_distance import MinDistanceMeasure

    original, calls = MinDistanceMeasure.compute_distances, [0]

    def failing_every_third_call(self, state, scene):
        calls[0] += 1
        if calls[0] % 3 == 0:
            raise CollidabilityError("coal could not compute the signed distance (test)")
        return original(self, state, scene)

    data = paper_dict()
    data["controller"]["measure"] = "none"  # so that only the clearance series calls it
    monkeypatch.setattr(MinDistanceMeasure, "compute_distances", failing_every_third_call)
    result = run_experiment(config_from_dict(data, "t.yaml"), tmp_path, duration=0.1, plots=False, playback=False)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert result.error is None and metrics["clearance_samples_failed"] == calls[0] // 3 > 0
    assert np.isfinite(metrics["min_clearance_m"]) and metrics["collided"] is False

def test_cli_run_from_any_directory_uses_the_bundled_paper_experiment(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["run", "--duration", "0.1", "--quiet", "--no-playback"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "results" / "choi_kim_4link"
    assert (out / "metrics.json").is_file() and (out / "torques.png").is_file() and (out / "paths.png").is_file()


def test_cli_run_reports_config_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: {name: panda}\ntask: {trajectory: {type: circle}}\nsimulation: {duration: 1}\n")
    res = runner.invoke(app, ["run", str(bad)])
    assert res.exit_code == 2
    assert "task.trajectory" in res.output


def test_cli_compare_writes_tables(tmp_path):
    res = runner.invoke(app, ["compare", "--duration", "0.1", "--out", str(tmp_path), "-q", "--no-playback"])
    assert res.exit_code == 0, res.output
    table = json.loads((tmp_path / "comparison.json").read_text())
    assert set(table) == {"collidability", "min_distance", "none", "collidability+safety"}
    assert [table[m]["safety"] for m in ("collidability", "min_distance", "none", "collidability+safety")] == \
        [False, False, False, True]
    md = (tmp_path / "comparison.md").read_text()
    assert "| peak ||tau||inf [N m] |" in md and "| safety filter: mean ||tau - tau_nom|| [N m] |" in md
    assert (tmp_path / "torque_norm_comparison.png").is_file()
    res = runner.invoke(app, ["compare", "--duration", "0.05", "--out", str(tmp_path / "plain"), "-q",
                              "--no-playback", "--no-safety"])
    assert res.exit_code == 0, res.output
    assert set(json.loads((tmp_path / "plain" / "comparison.json").read_text())) == \
        {"collidability", "min_distance", "none"}
    res = runner.invoke(app, ["compare", "--measures", "collidability+safe", "--out", str(tmp_path / "bad"), "-q"])
    assert res.exit_code == 2 and "+safety" in res.output and "collidability+safe" in res.output


def test_cli_run_safety_flag_overrides_the_config(tmp_path):
    res = runner.invoke(app, ["run", "--duration", "0.05", "--out", str(tmp_path), "-q", "--no-playback",
                              "--no-plots", "--safety"])
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["safety"] is True and "safety_active_steps" in metrics
    assert yaml.safe_load((tmp_path / "config.yaml").read_text())["controller"]["safety"]["enabled"] is True


def test_cli_robots_and_fit_ellipsoids(tmp_path):
    res = runner.invoke(app, ["robots"])
    assert res.exit_code == 0 and "panda" in res.output and "choi_kim_4link" in res.output
    res = runner.invoke(app, ["fit-ellipsoids", "choi_kim_4link", "--out", str(tmp_path / "e.yaml")])
    assert res.exit_code == 0, res.output
    assert set(yaml.safe_load((tmp_path / "e.yaml").read_text())["links"]) == {"link1", "link2", "link3", "link4"}
    res = runner.invoke(app, ["fit-ellipsoids", "no_such_robot"])
    assert res.exit_code == 2 and "panda" in res.output


def test_replay_loads_a_result(tmp_path):
    from collidability.experiment.config import config_from_dict
    from collidability.experiment.replay import load_result

    run_experiment(load_config(), tmp_path, duration=0.1, plots=False, playback=False)
    experiment, log = load_result(tmp_path, config_from_dict)
    assert log.steps == 101 and experiment.robot.name == "choi_kim_4link"


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _run_chromium(command: list[str], profile: Path) -> subprocess.CompletedProcess:
    """Headless Chromium, once more on a fresh profile if it hangs: its ``--screenshot`` with a
    virtual time budget now and then never returns (seen once in two CI runs on this machine,
    then not in the next reruns); a second hang fails the test."""
    try:
        return subprocess.run([*command, f"--user-data-dir={profile}"], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return subprocess.run([*command, f"--user-data-dir={profile}-again"], capture_output=True, text=True,
                              timeout=120)


@pytest.mark.browser
def test_playback_draws_in_headless_chromium(tmp_path):
    browser = _chromium()
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs it)")
        pytest.skip("chromium is not installed")
    run_experiment(load_config(), tmp_path, duration=0.5, plots=False, playback=True)
    page = tmp_path / "playback.html"
    # Report what the page drew into the DOM, so that --dump-dom shows it.
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace("</body>", """<script>
setTimeout(function () {
  var c = document.querySelector("canvas");
  var gl = c && (c.getContext("webgl2") || c.getContext("webgl"));
  var ok = !!gl;
  var d = document.createElement("div");
  d.id = "probe";
  d.setAttribute("data-canvas", c ? "yes" : "no");
  d.setAttribute("data-webgl", ok ? "yes" : "no");
  d.setAttribute("data-errors", JSON.stringify(window.__playbackErrors));
  document.body.appendChild(d);
}, 1500);
</script></body>"""))
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
             "--enable-unsafe-swiftshader", "--window-size=900,650", "--virtual-time-budget=6000"]
    dom = _run_chromium([browser, *flags, "--dump-dom", probe.as_uri()], tmp_path / "profile").stdout
    assert 'data-canvas="yes"' in dom and 'data-webgl="yes"' in dom, dom[-2000:]
    assert 'data-errors="[]"' in dom, dom[-2000:]
    shot = tmp_path / "shot.png"
    taken = _run_chromium([browser, *flags, f"--screenshot={shot}", page.as_uri()], tmp_path / "profile")
    assert taken.returncode == 0 and shot.is_file(), taken.stderr[-2000:]
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert pixels.std(axis=(0, 1)).max() > 10.0  # not blank
    # The arm is drawn: a good share of pixels differ from the background gradient's rows.
    row_median = np.median(pixels, axis=1, keepdims=True)
    assert np.mean(np.abs(pixels - row_median).max(axis=2) > 40) > 0.002


@pytest.mark.parametrize("script,args", [
    ("panda_crossing.py", ["--headless", "--duration", "0.3"]),
    ("choi_kim_4link_compare.py", ["--headless", "--duration", "0.2"]),
    ("mujoco_own_loop.py", ["--duration", "2.5"]),
    ("reach_barrier.py", []),
])
def test_examples_run_headless(script, args, tmp_path):
    import sys

    examples = Path(__file__).resolve().parents[1] / "examples"
    import re

    figure = tmp_path / "figure.png"  # the gallery's figure (docs/examples/)
    if script.startswith("reach"):  # the ball holds the hand; the obstacles are still avoided
        res = subprocess.run([sys.executable, str(examples / script), *args, "--figure", str(figure)],
                             capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-3000:]
        assert figure.stat().st_size > 10_000
        runs = re.findall(r"farthest from the start ([\d.]+) m .*collided (\w+), reach rows binding at (\d+) steps, "
                          r"infeasible steps (\d+)", res.stdout)
        assert len(runs) == 2, res.stdout
        (free, _, free_rows, _), (held, collided, rows, infeasible) = runs
        assert float(free) > 0.26 and int(free_rows) == 0
        assert float(held) <= 0.151 and collided == "False" and int(rows) > 1000 and int(infeasible) == 0
        return
    if script.startswith("mujoco"):
        pytest.importorskip("mujoco")
        res = subprocess.run([sys.executable, str(examples / script), *args, "--figure", str(figure)],
                             capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-3000:]
        assert figure.stat().st_size > 10_000
        # the same figures as the Pinocchio engine's run of this scene: no contact, 169.6 N m peak
        found = re.search(r"steps (\d+), contact steps (\d+), peak \|tau\| ([\d.]+) N m", res.stdout)
        assert found and int(found[1]) == 2500 and int(found[2]) == 0, res.stdout
        assert abs(float(found[3]) - 169.6) < 0.05, res.stdout
        return
    out = tmp_path / ("p.html" if script.startswith("panda") else "cmp")
    extra = ["--figure", str(figure)] if script.startswith("panda") else []
    res = subprocess.run([sys.executable, str(examples / script), *args, "--out", str(out), *extra],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert out.exists()
    assert figure.stat().st_size > 10_000 if extra else (out / "torque_norm_comparison.png").exists()

    if script.startswith("panda"):
        # steps 301, max |tau| 12.3 N m, min clearance 0.1234 m, final tracking error 1.2e-05 m
        found = re.search(r"steps (\d+), max \|tau\| ([\d.]+) N m, min clearance (-?[\d.]+) m, "
                          r"final tracking error ([\d.e+-]+) m", res.stdout)
        assert found, res.stdout
        steps, tau, clearance, error = int(found[1]), float(found[2]), float(found[3]), float(found[4])
        assert steps == 301 and 0 < tau <= 87.0 and clearance > 0 and error < 1e-3
        html = out.read_text()
        assert len(html) > 100_000 and "meshcat" in html.lower()
    else:
        rows = re.findall(r"^(\w+)\s+collided=(True|False)\s+mean \|\|tau\|\|inf=\s*([\d.]+) N m\s+"
                          r"int \|\|tau_N\|\| dt=\s*([\d.]+)", res.stdout, re.M)
        assert [r[0] for r in rows] == ["collidability", "min_distance", "none"], res.stdout
        torque = {r[0]: float(r[2]) for r in rows}
        nullspace = {r[0]: float(r[3]) for r in rows}
        # manipulability alone drives the null space under "none"; avoidance adds to it
        assert 0 < nullspace["none"] < min(nullspace["collidability"], nullspace["min_distance"])
        assert all(0 < t <= 300.0 for t in torque.values()) and not any(r[1] == "True" for r in rows)
        table = (out / "comparison.md").read_text()
        assert all(m in table for m in ("collidability", "min_distance", "none"))
        for measure in ("collidability", "min_distance", "none"):
            assert json.loads((out / measure / "metrics.json").read_text())["steps"] == 201


def test_live_viewer_serves_the_replay(tmp_path):
    from collidability.experiment.replay import load_result
    from collidability.viz.playback import view_live

    run_experiment(load_config(), tmp_path, duration=0.1, plots=False, playback=False)
    experiment, log = load_result(tmp_path, config_from_dict)
    url = view_live(experiment.robot, experiment.ellipsoids, log, experiment.obstacles.radii, open_browser=False)
    assert url.startswith("http://127.0.0.1:") or url.startswith("http://localhost:")


def test_ellipsoid_fits_are_reused_and_overrides_stay_per_config(monkeypatch):
    from collidability.experiment import run

    calls = []
    real_fit = run.fit_link_ellipsoids

    def counting_fit(*args, **kwargs):
        calls.append(args[1:])
        return real_fit(*args, **kwargs)

    monkeypatch.setattr(run, "fit_link_ellipsoids", counting_fit)
    monkeypatch.setattr(run, "_FIT_CACHE", {})
    data = yaml.safe_load(default_config_path().read_text())
    plain = config_from_dict(data)
    for measure in ("collidability", "min_distance", "none"):
        run.build_experiment(plain, measure=measure, duration=0.01)
    assert len(calls) == 1  # one fit serves the three measures
    data["ellipsoids"]["overrides"] = {"link2": {"center": [0, 0, 0.5], "radii": [0.6, 0.1, 0.1], "rpy": [0, 0, 0]}}
    overridden = run.build_experiment(config_from_dict(data), duration=0.01).ellipsoids["link2"]
    again = run.build_experiment(plain, duration=0.01).ellipsoids["link2"]
    assert np.allclose(overridden.radii, [0.6, 0.1, 0.1]) and not np.allclose(again.radii, [0.6, 0.1, 0.1])
    assert len(calls) == 1


# ---- #12: setups that make no sense, and bad input, get a named error before any simulation ----

def _cli_error(tmp_path, text: str, *args) -> str:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    res = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "-q", "--no-playback", *args])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    return res.output


def _paper_config_with(old: str, new: str) -> str:
    from collidability.experiment.config import default_config_path

    text = default_config_path().read_text()
    assert old in text
    return text.replace(old, new)


def test_a_model_with_every_joint_locked_is_refused(tmp_path):
    out = _cli_error(tmp_path, "name: locked\nrobot: {name: choi_kim_4link, locked_joints: [joint1, joint2, joint3, "
                     "joint4]}\ntask: {trajectory: {type: minimum_jerk, displacement: [0.1, 0, 0], duration: 1}}\n"
                     "simulation: {duration: 0.1}\n")
    assert "no moving joint" in out and "joint4" in out


def test_no_redundancy_is_refused_unless_there_is_no_measure(tmp_path):
    from collidability.experiment.config import bundled_configs

    ur5 = [p for p in bundled_configs() if p.stem == "ur5_position"][0].read_text()
    pose = ur5.replace("  kind: position", "  kind: pose", 1)
    out = _cli_error(tmp_path, pose)
    assert "no redundancy" in out and "degree of redundancy 0" in out and "position_xy" in out
    path = tmp_path / "pose.yaml"
    path.write_text(pose)
    res = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "ok"), "-q", "--no-playback", "--no-plots",
                              "--measure", "none", "--duration", "0.02"])
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("old,new,message", [
    ("torque_limits: 300.0", "torque_limits: [300, 300]", "robot.torque_limits has 2 values"),
    ("  kp: 100.0", "  kp: [100, 100]", "controller.kp has 2 values"),
    ("velocity: [-0.073, -0.155, 0.058]", "velocity: [.nan, -0.155, 0.058]",
     "obstacles[0].motion.velocity[0]: Input should be a finite number"),
])
def test_bad_lengths_and_non_finite_values_name_the_key(tmp_path, old, new, message):
    out = _cli_error(tmp_path, _paper_config_with(old, new), "--duration", "0.02")
    assert message in " ".join(out.split())


@pytest.mark.parametrize("out_dir", ["/proc/collidability-test", "FILE/sub"])
def test_an_unwritable_output_folder_is_refused_before_simulating(tmp_path, out_dir):
    (tmp_path / "FILE").write_text("")
    target = out_dir.replace("FILE", str(tmp_path / "FILE"))
    res = runner.invoke(app, ["run", "--out", target, "-q", "--duration", "5"])
    assert res.exit_code == 2 and "cannot write the output folder" in res.output and target in res.output


def test_a_planar_task_with_a_z_component_is_refused():
    from collidability.errors import ConfigError
    from collidability.experiment.config import config_from_dict

    data = {"robot": {"name": "planar_3link"}, "simulation": {"duration": 1.0},
            "task": {"kind": "position_xy", "trajectory": {"type": "minimum_jerk", "displacement": [0.1, 0.0, 0.05],
                                                           "duration": 1.0}}}
    with pytest.raises(ConfigError, match="z component"):
        config_from_dict(data)


def test_a_cached_robot_is_loaded_once_and_never_shares_what_a_config_sets(monkeypatch):
    """Sweep workers reuse the loaded robot; gravity and torque limits stay each config's own."""
    from collidability.experiment import run
    from collidability.experiment.run import build_robot
    from collidability.robot import Robot

    monkeypatch.setattr(run, "_ROBOT_CACHE", {})
    loads = []
    real_load = Robot.load
    monkeypatch.setattr(Robot, "load", lambda *a, **k: loads.append(a) or real_load(*a, **k))
    data = paper_dict()
    first = config_from_dict({**data, "robot": {**data["robot"], "gravity": [0.0, 0.0, -9.81],
                                                "torque_limits": 100.0}}, "a.yaml")
    second = config_from_dict(data, "b.yaml")
    a, b = build_robot(first), build_robot(second)
    assert len(loads) == 1 and a.model is not b.model and a.collision_model is b.collision_model
    np.testing.assert_array_equal(a.model.gravity.linear, [0.0, 0.0, -9.81])
    np.testing.assert_array_equal(b.model.gravity.linear, second.robot.gravity)
    assert np.all(a.torque_limits == 100.0) and np.all(b.torque_limits == 300.0)
    assert build_robot(first).model.gravity.linear[2] == -9.81 and len(loads) == 1


@pytest.mark.parametrize("stem", ["choi_kim_4link", "panda_crossing", "kinova_crossing"])
def test_the_pruned_clearance_equals_coal_on_every_pair(stem, monkeypatch):
    """clearance_series calls coal only on pairs whose ellipsoid distance is below the best real
    distance found; on the bundled scenes (meshes, primitives, the Kinova's continuous joints)
    that gives the same series and nearest links, bit for bit, as coal on every pair."""
    from collidability.experiment import metrics
    from collidability.experiment.config import bundled_configs, load_config
    from collidability.experiment.run import build_experiment

    experiment = build_experiment(load_config([p for p in bundled_configs() if p.stem == stem][0]), duration=2.0)
    log = experiment.simulator.run(experiment.q0, experiment.v0, 2.0)
    names = experiment.simulator.reactive.controller.subtasks[0].measure.links.names
    assert metrics.ellipsoids_contain_geometry(experiment.robot, experiment.ellipsoids, list(experiment.ellipsoids))
    args = (experiment.robot, experiment.ellipsoids, experiment.obstacles.radii, log)
    pruned = metrics.clearance_series(*args)
    monkeypatch.setattr(metrics, "ellipsoids_contain_geometry", lambda *a: False)
    full = metrics.clearance_series(*args)
    for key in ("collision", "ellipsoid", "collision_link"):
        assert np.array_equal(pruned[key], full[key]), key
    assert len(names) and np.isfinite(pruned["collision"]).all()


def test_an_ellipsoid_that_leaves_geometry_out_turns_the_pruning_off():
    from collidability.experiment.metrics import ellipsoids_contain_geometry
    from collidability.geometry.ellipsoid import Ellipsoid
    from collidability.geometry.fitting import fit_link_ellipsoids
    from collidability.robot import Robot

    robot = Robot.load("panda")
    ellipsoids = fit_link_ellipsoids(robot)
    assert ellipsoids_contain_geometry(robot, ellipsoids, list(ellipsoids))
    e = ellipsoids["panda_link4"]
    ellipsoids["panda_link4"] = Ellipsoid(e.center, e.rotation, e.radii * 0.9)  # an override, 10 % small
    assert not ellipsoids_contain_geometry(robot, ellipsoids, list(ellipsoids))
