"""Sweeps: scene generation, determinism, resume, failures, and a Dask LocalCluster."""

import concurrent.futures as cf
import json

import numpy as np
import pytest

from collidability.errors import CollidabilityError
from collidability.experiment.config import WorkspaceConfig, config_from_dict, load_config
from collidability.experiment.scene_families import generate_scenes
from collidability.experiment.sweep import run_sweep
from collidability.experiment.sweep_report import _shown_path, paired_difference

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


def test_paired_difference_interval_covers_a_known_shift_at_its_nominal_rate():
    """The BCa interval covers a known mean shift in about 95 % of independent samples; a
    percentile interval that were too narrow, or an interval about the wrong centre, would not."""
    rng = np.random.default_rng(0)
    trials, covered, widths = 200, 0, []
    for trial in range(trials):
        base = rng.normal(size=40)
        res = paired_difference(base - 0.5 + rng.exponential(0.3, size=40) - 0.3, base, seed=trial, n_boot=2000)
        low, high = res["ci95"]
        covered += low < -0.5 < high
        widths.append(high - low)
    assert 0.90 <= covered / trials <= 0.99, covered
    assert 0.1 < np.median(widths) < 0.3  # about 2 * 1.96 * 0.3 / sqrt(40) = 0.19
    res = paired_difference(rng.normal(size=400) - 0.5, np.zeros(400))
    assert res["ci95"][1] < 0 and res["ci_method"] == "BCa" and res["share_lower"] > 0.6


def test_paired_difference_counts_round_off_as_a_tie_and_real_differences_as_wins():
    at_bound = np.full(6, 87.00000000000003)
    a = np.array([87.00000000000001] * 6 + [80.0, 80.0, 95.0, np.nan])
    b = np.concatenate([at_bound, [87.0, 87.0, 87.0, 87.0]])
    res = paired_difference(a, b)
    assert res["n"] == 9  # the NaN pair is left out
    assert res["share_tie"] == pytest.approx(6 / 9) and res["share_lower"] == pytest.approx(2 / 9)
    assert res["share_higher"] == pytest.approx(1 / 9)
    same = paired_difference(np.full(5, 2.0), np.full(5, 1.0))
    assert same["ci95"] == [1.0, 1.0] and same["share_higher"] == 1.0  # degenerate: no bootstrap
    assert paired_difference(np.array([]), np.array([]))["n"] == 0


def test_report_only_rebuilds_the_report_from_the_results_table(base, tmp_path):
    from typer.testing import CliRunner

    from collidability.cli import app

    out = tmp_path / "sweep"
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, out, 3, 5, ["collidability", "min_distance"], executor=pool)
    written = (out / "report.md").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert "lower / tie / higher" in written
    import shutil

    shutil.rmtree(out / "runs")
    (out / "report.md").unlink()
    runner = CliRunner()
    res = runner.invoke(app, ["sweep", str(base.source), "--scenes", "3", "--seed", "5", "--measures",
                              "collidability,min_distance", "--out", str(out), "--report-only", "--quiet"])
    assert res.exit_code == 0, res.output
    assert (out / "report.md").read_text() == written
    assert json.loads((out / "summary.json").read_text()) == summary
    assert not (out / "runs").exists()  # nothing was run
    res = runner.invoke(app, ["sweep", str(base.source), "--measures", "none", "--out", str(out), "--report-only"])
    assert res.exit_code != 0 and "no runs of none" in res.output
    res = runner.invoke(app, ["sweep", str(base.source), "--out", str(tmp_path / "empty"), "--report-only"])
    assert res.exit_code != 0 and "no results table" in res.output


# ---- reliability: nothing lost, nothing stale, faults injected from here ----------------------

import os  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402


def _children(pid: int) -> list[int]:
    """Live child processes of ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_rerun_with_another_seed_is_refused_and_leaves_the_first_sweep_whole(base, tmp_path):
    """Once a rerun with another seed replaced the first seed's table; now a folder belongs to one
    sweep (the base-config case and the stale-run reuse are below)."""
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path / "mixed", 2, 7, ["none"], executor=pool)
    before = _table(tmp_path / "mixed")
    with pytest.raises(CollidabilityError, match="seed 7 there, 8 here"):
        run_sweep(base, tmp_path / "mixed", 2, 8, ["none"])
    assert _table(tmp_path / "mixed") == before and not (tmp_path / "mixed" / "runs" / "stale").exists()


def test_a_new_filter_version_reruns_the_filtered_variants_only(base, tmp_path, monkeypatch):
    from collidability.experiment import run_store

    variants = ["none", "none+safety", "escape"]
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, variants, executor=pool)
    monkeypatch.setattr(run_store, "FILTER_VERSION", run_store.FILTER_VERSION + 1)
    messages: list[str] = []
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, variants, executor=pool, log=messages.append)
    rerun = sorted(p.name.split(".")[0] for p in (tmp_path / "runs" / "stale").iterdir())
    assert rerun == ["scene0000_escape", "scene0000_none+safety"]
    assert sum("stored for another scene config" in m for m in messages) == 2


def test_a_corrupted_run_file_is_named_moved_aside_and_run_again(base, tmp_path):
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 2, 7, ["none"], executor=pool)
    path = tmp_path / "runs" / "scene0001_none.json"
    whole = json.loads(path.read_text())
    path.write_text(path.read_text()[:100])
    messages = []
    with cf.ThreadPoolExecutor(2) as pool:
        rows = run_sweep(base, tmp_path, 2, 7, ["none"], executor=pool, log=messages.append)
    assert any(str(path) in m and "unreadable" in m for m in messages)
    assert len(list((tmp_path / "runs" / "corrupt").iterdir())) == 1
    assert json.loads(path.read_text())["min_clearance_m"] == whole["min_clearance_m"] and len(rows) == 2
    assert not list((tmp_path / "runs").glob("*.tmp"))  # writes are atomic: no temporary left


def test_a_killed_pool_worker_loses_no_run(base, tmp_path):
    """SIGKILL one worker mid-sweep: its runs are retried on a fresh pool, none stored as failed."""
    killed = []
    before = set(_children(os.getpid()))  # other tests' helpers (a viewer server, ...) are left alone

    def killer():
        deadline = time.time() + 60
        while time.time() < deadline and not killed:
            if list((tmp_path / "runs").glob("*.json")):
                for pid in set(_children(os.getpid())) - before:  # the pool's workers and resource tracker
                    if "resource_tracker" not in open(f"/proc/{pid}/cmdline").read():
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        break
            time.sleep(0.05)

    (tmp_path / "runs").mkdir(parents=True)
    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    messages = []
    rows = run_sweep(base, tmp_path, 6, 5, ["none", "collidability"], workers=2, log=messages.append)
    thread.join(5)
    assert killed, "no worker was killed"
    assert len(rows) == 12
    assert not any(r.get("error") for r in rows), [r.get("error") for r in rows if r.get("error")]
    assert any("lost to the infrastructure" in m for m in messages)


def _start_cli_sweep(tmp_path, scenes=30):
    config = tmp_path / "planar.yaml"
    config.write_text(PLANAR)
    return subprocess.Popen([sys.executable, "-m", "collidability.cli", "sweep", str(config), "--scenes", str(scenes),
                             "--seed", "1", "--measures", "none,collidability", "--out", str(tmp_path / "out"),
                             "--workers", "2", "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_runs(tmp_path, proc, n=2, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if len(list((tmp_path / "out" / "runs").glob("*.json"))) >= n:
            return
        time.sleep(0.1)
    raise AssertionError("the sweep stored no run in time")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_sweep_quickly_and_keeps_every_finished_run(tmp_path, sig):
    proc = _start_cli_sweep(tmp_path)
    try:
        _wait_for_runs(tmp_path, proc)
        sent = time.time()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
        took = time.time() - sent
    finally:
        proc.kill()
    assert proc.returncode == 130 and took < 10
    assert "run the same command again to resume" in err and signal.Signals(sig).name in err
    stored = list((tmp_path / "out" / "runs").glob("*.json"))
    assert stored and all(json.loads(p.read_text())["key"] for p in stored)
    assert f"{len(stored)} of 60 runs are stored" in err


@pytest.mark.slow
def test_pool_workers_exit_when_the_sweep_is_killed(tmp_path):
    proc = _start_cli_sweep(tmp_path)
    try:
        _wait_for_runs(tmp_path, proc, n=1)
        workers = _children(proc.pid)
        assert workers
        proc.kill()
        proc.wait(10)
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers), "orphaned pool workers are still alive"
    finally:
        proc.kill()


# ---- a sweep folder belongs to one sweep (reliability, round 2) ------------------------------

def test_a_sweep_with_another_seed_or_base_is_refused_naming_the_difference(base, tmp_path):
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, ["none"], executor=pool)
    before = (tmp_path / "results.csv").read_text()
    with pytest.raises(CollidabilityError, match=r"holds another sweep \(seed 7 there, 8 here\).*--out a new folder"):
        run_sweep(base, tmp_path, 1, 8, ["none"])
    other = base.model_copy(deep=True)
    other.controller.kp = 50.0
    with pytest.raises(CollidabilityError, match="another base config"):
        run_sweep(other, tmp_path, 1, 7, ["none"])
    assert (tmp_path / "results.csv").read_text() == before
    with cf.ThreadPoolExecutor(2) as pool:  # the same sweep, grown, is welcome
        rows = run_sweep(base, tmp_path, 2, 7, ["none"], executor=pool)
    assert len(rows) == 2


def test_stale_runs_whose_key_matches_again_are_reused(base, tmp_path, monkeypatch):
    from collidability.experiment import run_store, sweep

    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, ["none+safety"], executor=pool)
    first = json.loads((tmp_path / "runs" / "scene0000_none+safety.json").read_text())
    monkeypatch.setattr(run_store, "FILTER_VERSION", run_store.FILTER_VERSION + 1)
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, ["none+safety"], executor=pool)
    monkeypatch.undo()
    messages: list[str] = []
    calls = []
    monkeypatch.setattr(sweep, "run_one", lambda *a, **k: calls.append(a))
    run_sweep(base, tmp_path, 1, 7, ["none+safety"], log=messages.append)
    assert not calls and any("reused" in m for m in messages)
    again = json.loads((tmp_path / "runs" / "scene0000_none+safety.json").read_text())
    assert again == first


def test_the_corrupt_run_notice_is_shown_with_quiet(base, tmp_path, capsys):
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, ["none"], executor=pool)
    path = tmp_path / "runs" / "scene0000_none.json"
    path.write_text(path.read_text()[:50])
    with cf.ThreadPoolExecutor(2) as pool:
        run_sweep(base, tmp_path, 1, 7, ["none"], executor=pool, log=None)  # what --quiet passes
    assert "unreadable" in capsys.readouterr().err


def test_keys_added_later_keep_a_folders_base_key_and_its_run_keys(base):
    """A key added to the schema after a sweep folder was written (the workspace box, the
    concurrent look-ahead, a motion's angular velocity) leaves the base key and the run keys as
    they were while it holds its default, and changes them once it is set."""
    import copy
    import hashlib

    from collidability.experiment.run_store import base_config_key, run_key

    def sha(content):
        return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    dumped = base.model_dump(mode="json")
    before = copy.deepcopy(dumped)  # as the folder's version dumped it: none of those keys
    del before["controller"]["safety"]["workspace"]
    del before["controller"]["safety"]["lookahead"]["concurrent"]
    for obstacle in before["obstacles"]:
        del obstacle["motion"]["angular_velocity"]
    assert base_config_key(base) == sha(before)
    boxed = base.model_copy(deep=True)
    boxed.controller.safety.workspace = WorkspaceConfig(upper=[None, None, 1.0])
    assert base_config_key(boxed) != base_config_key(base)
    scene = generate_scenes(base, 1, seed=3)[0].config
    assert "workspace" in scene["controller"]["safety"] and "lookahead" in scene["controller"]["safety"]
    legacy = copy.deepcopy(scene)  # as if neither key existed (the look-ahead's block at its defaults goes too)
    del legacy["controller"]["safety"]["workspace"]
    del legacy["controller"]["safety"]["lookahead"]
    assert run_key(scene, "collidability+safety") == run_key(legacy, "collidability+safety")
    changed = copy.deepcopy(scene)
    changed["controller"]["safety"]["workspace"] = {"upper": [None, None, 1.0]}
    assert run_key(changed, "collidability+safety") != run_key(scene, "collidability+safety")
