"""``collidability latency``: the own-loop timing of ReactiveController.compute (never a time
asserted: only what the report says about the times it measured)."""

import numpy as np
import pytest
from typer.testing import CliRunner

from collidability.cli import app
from collidability.errors import ConfigError
from collidability.experiment.config import load_config
from collidability.experiment.latency import WARM_UP_STEPS, LatencyReport, measure_latency

runner = CliRunner()


def test_the_report_counts_the_calls_over_the_deadline_and_orders_its_percentiles():
    report = LatencyReport(np.array([100.0, 900.0, 1100.0, 2500.0]), 1000.0, 10.0, "x")
    assert report.deadline_us == 1000.0 and report.misses == 2
    assert report.percentile(50) <= report.percentile(99) <= report.step_us.max()
    assert "deadline misses: 2 of 4 (50.00 %)" in report.table()


def test_latency_times_every_step_of_the_scene_after_the_warm_up():
    config = load_config()
    report = measure_latency(config, rate_hz=500.0, duration=0.1)
    assert len(report.step_us) == round(0.1 / config.simulation.dt) - WARM_UP_STEPS
    assert np.all(report.step_us > 0) and report.floor_us > 0 and report.label == "collidability"
    assert report.misses == int(np.sum(report.step_us > 2000.0))
    safe = measure_latency(config, safety=True, lookahead=True, duration=0.05)
    assert safe.label == "collidability+safety+lookahead" and safe.rate_hz == 1.0 / config.simulation.dt
    assert any("runs whole inside the control step" in note for note in safe.notes)  # the inline look-ahead
    assert not report.notes


def test_load_controller_warns_of_an_inline_lookahead_and_of_the_configs_doubts():
    """A user's loop hears what the simulator's run writes into metrics.json's warnings, and that an
    inline look-ahead stalls the step of each prediction; a spread or concurrent one does not."""
    import warnings

    from collidability import CollidabilityWarning, load_controller

    config = load_config()
    config.controller.safety.enabled = config.controller.safety.lookahead.enabled = True
    config.robot.initial_q = None  # the start pose is chosen for the user: a warning says so
    with pytest.warns(CollidabilityWarning) as caught:
        load_controller(config)
    texts = [str(w.message) for w in caught]
    assert any("lookahead.concurrent: true" in t and "spread_steps: auto" in t for t in texts)
    assert any("robot.initial_q is not given" in t for t in texts)
    config.controller.safety.lookahead.spread_steps = "auto"
    config.robot.initial_q = load_config().robot.initial_q
    with warnings.catch_warnings():
        warnings.simplefilter("error", CollidabilityWarning)
        load_controller(config)


def test_a_paced_run_starts_each_step_at_its_deadline(monkeypatch):
    """``paced``: no step starts before ``begin + k / rate`` (its clock read back from the loop)."""
    import time as real_time

    from collidability.control.reactive import ReactiveController
    from collidability.experiment import latency

    starts = []

    real_compute = ReactiveController.compute

    def compute(self, t, q, v):
        starts.append((t, real_time.perf_counter()))
        return real_compute(self, t, q, v)

    monkeypatch.setattr(ReactiveController, "compute", compute)
    config = load_config()
    report = latency.measure_latency(config, rate_hz=200.0, duration=0.1, paced=True)
    assert len(report.step_us) == round(0.1 / config.simulation.dt) - WARM_UP_STEPS
    c0 = starts[0][1]
    for k, (_, clock) in enumerate(starts):  # step k starts no sooner than k periods after step 0
        assert clock - c0 >= k / 200.0 - 5e-3  # (less what step 0 started after the loop began)
    result = runner.invoke(app, ["latency", "--duration", "0.05", "--paced", "-q"])
    assert result.exit_code == 0, result.output


def test_the_latency_command_prints_the_table_and_names_bad_options():
    result = runner.invoke(app, ["latency", "--duration", "0.05", "--rate", "1000", "-q"])
    assert result.exit_code == 0, result.output
    assert "ReactiveController.compute at 1000 Hz" in result.output and "| p99 |" in result.output
    result = runner.invoke(app, ["latency", "--rate", "0", "-q"])
    assert result.exit_code == 2 and "--rate must be a finite number of Hz > 0" in result.output
    with pytest.raises(ConfigError, match="give at least"):
        measure_latency(load_config(), duration=0.005)


def test_a_paced_run_after_a_late_step_keeps_its_period_and_does_not_burst(monkeypatch):
    """On a fake clock: each call takes 0.1 ms, and the one at step 30 takes 12 periods. The
    step after it starts at once, and the ones after keep the period from there, as a robot's
    next ticks would; the loop does not run 11 steps back to back to catch up."""
    from collidability.control.reactive import ReactiveController
    from collidability.experiment import latency

    class Clock:
        now = 0.0

        def perf_counter(self):  # each read takes 1 us, so the loop's last 0.2 ms spin ends
            self.now += 1e-6
            return self.now

        def sleep(self, seconds):
            self.now += seconds

    clock = Clock()
    monkeypatch.setattr(latency, "time", clock)
    period, starts = 1.0 / 200.0, []
    real_compute = ReactiveController.compute

    def compute(self, t, q, v):
        starts.append(clock.now)
        clock.now += 12 * period if len(starts) == 31 else 1e-4
        return real_compute(self, t, q, v)

    monkeypatch.setattr(ReactiveController, "compute", compute)
    latency.measure_latency(load_config(), rate_hz=200.0, duration=0.05, paced=True)
    gaps = np.diff(starts)
    assert len(gaps) > 35
    assert gaps[:30] == pytest.approx(period, abs=1e-5)  # paced: one period apart
    assert gaps[30] == pytest.approx(12 * period, abs=1e-5)  # the late step, and the next at once
    assert gaps[31:] == pytest.approx(period, abs=1e-5)  # then one period apart again
