"""Sweeps: scene generation, determinism, resume, failures, and a Dask LocalCluster."""

import concurrent.futures as cf
import json

import numpy as np
import pytest

from collidability.experiment.config import config_from_dict, load_config
from collidability.experiment.sweep import _shown_path, generate_scenes, paired_difference, run_sweep

PLANAR = """
name: planar_sweep
robot: {name: planar_3link, initial_q: [0.3, 0.8, 0.6], gravity: [0, 0, 0]}
task:
  kind: position_xy
  trajectory: {type: minimum_jerk, displacement: [0.0, 0.2, 0.0], duration: 0.6}
obstacles:
  - {radius: 0.05, motion: {type: uniform, start: [1.5, 1.0, 0.0], velocity: [-0.1, 0, 0]}}
controller: {measure: collidability, alpha_avoid: -0.01, gdot_filter_time: 0.02}
simulation: {dt: 0.004, duration: 1.0}
"""


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "planar.yaml"
    path.write_text(PLANAR)
    return load_config(path)


def test_scenes_are_valid_and_deterministic(base):
    a = generate_scenes(base, 4, seed=3)
    b = generate_scenes(base, 4, seed=3)
    assert [s.config for s in a] == [s.config for s in b]
    assert [s.config for s in a] != [s.config for s in generate_scenes(base, 4, seed=4)]
    for s in a:
        cfg = config_from_dict(s.config, "scene")
        assert len(cfg.obstacles) == 2 and cfg.task.trajectory.type == "minimum_jerk"


def _table(out):
    return (out / "results.csv").read_text()


def test_same_seed_gives_identical_tables_and_resume_skips_done_runs(base, tmp_path):
    measures = ["collidability", "none"]
    with cf.ThreadPoolExecutor(2) as pool:
        rows = run_sweep(base, tmp_path / "a", 3, 7, measures, executor=pool)
    assert len(rows) == 6 and not any(r.get("error") for r in rows)
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path / "b", 3, 7, measures, executor=pool)
    assert _table(tmp_path / "a") == _table(tmp_path / "b")
    # Resume: drop one run and mark another; only the dropped one is run again.
    runs = tmp_path / "a" / "runs"
    (runs / "scene0001_none.json").unlink()
    kept = json.loads((runs / "scene0000_none.json").read_text())
    kept["marker"] = "not rerun"
    (runs / "scene0000_none.json").write_text(json.dumps(kept))
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path / "a", 3, 7, measures, executor=pool)
    assert (runs / "scene0001_none.json").is_file()
    assert json.loads((runs / "scene0000_none.json").read_text())["marker"] == "not rerun"
    assert _table(tmp_path / "a") == _table(tmp_path / "b")
    report = (tmp_path / "a" / "report.md").read_text()
    assert "collision rate" in report and "planar_sweep" in report


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(base, tmp_path):
    bad = base.model_copy(deep=True)
    bad.controller.kp = 1e8
    bad.controller.kv = 1e6
    bad.robot.torque_limits = 1e12
    bad.simulation.integrator = "euler"
    bad.simulation.dt = 0.02
    with cf.ThreadPoolExecutor(2) as pool:
        rows = run_sweep(bad, tmp_path, 2, 1, ["none"], executor=pool)
    assert len(rows) == 2
    assert all("diverged" in (r.get("error") or "") for r in rows)
    assert all(0 < r["steps"] for r in rows)
    assert "Failed runs" in (tmp_path / "report.md").read_text()


def test_report_names_the_config_relative_to_the_working_directory(tmp_path, monkeypatch):
    config = tmp_path / "docs" / "study.yaml"
    monkeypatch.chdir(tmp_path)
    assert _shown_path(config) == "docs/study.yaml"
    monkeypatch.chdir(tmp_path / "..")
    assert _shown_path(config) == str(tmp_path.relative_to(tmp_path.parent) / "docs" / "study.yaml")
    outside = tmp_path.parent.parent / "elsewhere.yaml"
    assert _shown_path(outside) == str(outside)


def test_dask_local_cluster_matches_the_local_run(base, tmp_path):
    import os

    if os.environ.get("CI"):
        import distributed  # the [test] extra installs it; CI must not skip this
    else:
        distributed = pytest.importorskip("distributed")
    with cf.ProcessPoolExecutor(2) as pool:
        run_sweep(base, tmp_path / "local", 2, 11, ["collidability", "min_distance"], executor=pool)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            run_sweep(base, tmp_path / "dask", 2, 11, ["collidability", "min_distance"],
                      executor=client.get_executor())
    assert _table(tmp_path / "local") == _table(tmp_path / "dask")


def test_paired_difference_interval_covers_a_known_shift():
    rng = np.random.default_rng(0)
    a = rng.normal(size=400)
    res = paired_difference(a - 0.5, a + rng.normal(scale=0.1, size=400))
    assert res["ci95"][0] < -0.5 < res["ci95"][1] or abs(res["mean"] + 0.5) < 0.03
    assert res["ci95"][1] < 0
