"""The paper's Section 4 claims on the bundled scene, as `collidability compare` runs it.

These are the checks of docs/reproduction.md: they run the bundled config unchanged (1 ms RK4,
6 s), so a change to the controller, the measures or the config that breaks a claim fails here.
"""

import numpy as np
import pytest

from collidability.experiment.config import default_config_path, load_config
from collidability.experiment.run import run_experiment

TORQUE_KEYS = ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral")


@pytest.fixture(scope="module")
def paper_runs():
    config = load_config(default_config_path())
    return {m: run_experiment(config, None, measure=m, plots=False, playback=False)
            for m in ("collidability", "min_distance", "none")}


def test_avoidance_is_needed_and_both_measures_avoid(paper_runs):
    assert paper_runs["none"].metrics["collided"], "without avoidance the arm must collide in the paper's scene"
    for measure in ("collidability", "min_distance"):
        m = paper_runs[measure].metrics
        assert m["error"] is None
        assert not m["collided"] and m["min_clearance_m"] > 0.0, measure


@pytest.mark.parametrize("measure", ["collidability", "min_distance"])
def test_torque_stays_within_the_bound(paper_runs, measure):
    result = paper_runs[measure]
    assert result.metrics["torque_bound_violations"] == 0
    assert np.abs(result.log.tau).max() <= 300.0 + 1e-9


@pytest.mark.parametrize("measure", ["collidability", "min_distance"])
def test_tracking_error_converges(paper_runs, measure):
    log = paper_runs[measure].log
    error = np.linalg.norm(log.error, axis=1)
    last_second = log.t >= log.t[-1] - 1.0
    assert error[last_second].max() < 1e-6  # converged, and stays there
    assert error[last_second].max() < 0.01 * error.max()


@pytest.mark.parametrize("key", TORQUE_KEYS)
def test_collidability_needs_less_torque_than_the_conventional_measure(paper_runs, key):
    ours, conventional = (paper_runs[m].metrics[key] for m in ("collidability", "min_distance"))
    assert ours < conventional, f"{key}: collidability {ours:.4g} >= min_distance {conventional:.4g}"
