"""How long one ``ReactiveController.compute`` takes on this machine, as a user's own loop calls it.

:func:`measure_latency` builds a config's controller, steps its scene with
:func:`collidability.simulation.integrate_step` (the README's own-loop example, standing in for
the robot) and times each ``compute`` call alone. ``collidability latency`` prints the result:
check a machine with it before a real arm, whose driver faults on a missed deadline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..simulation import integrate_step
from .config import ExperimentConfig
from .run import build_experiment, own_loop_warnings

#: Steps left out at the start: the first calls fill caches and warm the kernels.
WARM_UP_STEPS = 20


@dataclass
class LatencyReport:
    """Per-step ``compute`` times [us] of one run, and what they mean at ``rate_hz``.

    Attributes:
        step_us: (steps,) each timed call, warm-up left out.
        rate_hz: the control rate the deadline is ``1 / rate_hz`` of.
        floor_us: one ``pinocchio.computeAllTerms`` pass on the same model, timed in the same run.
        label: what was timed (the measure, ``+safety``, ``+lookahead``).
    """

    step_us: np.ndarray
    rate_hz: float
    floor_us: float
    label: str
    notes: list[str] = field(default_factory=list)

    @property
    def deadline_us(self) -> float:
        return 1e6 / self.rate_hz

    @property
    def misses(self) -> int:
        """Calls that took longer than the deadline."""
        return int(np.sum(self.step_us > self.deadline_us))

    def percentile(self, p: float) -> float:
        return float(np.percentile(self.step_us, p))

    def table(self) -> str:
        rows = [("p50", self.percentile(50)), ("p99", self.percentile(99)), ("max", float(self.step_us.max()))]
        lines = [f"{self.label}: {len(self.step_us)} steps of ReactiveController.compute at {self.rate_hz:g} Hz "
                 f"(deadline {self.deadline_us:.0f} us)",
                 "| per step | us | x computeAllTerms | x deadline |", "|---|---|---|---|"]
        lines += [f"| {name} | {us:.0f} | {us / self.floor_us:.0f} | {us / self.deadline_us:.2f} |" for name, us in rows]
        share = self.misses / len(self.step_us)
        lines.append(f"deadline misses: {self.misses} of {len(self.step_us)} ({100 * share:.2f} %)")
        return "\n".join(lines)


def computeAllTerms_us(model: pin.Model, q: np.ndarray, v: np.ndarray, calls: int = 2000) -> float:
    """One ``pinocchio.computeAllTerms`` pass [us], the median of 5 batches."""
    data = model.createData()
    batches = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(calls // 5):
            pin.computeAllTerms(model, data, q, v)
        batches.append((time.perf_counter() - start) / (calls // 5))
    return float(np.median(batches)) * 1e6


def measure_latency(config: ExperimentConfig, rate_hz: float | None = None, safety: bool | None = None,
                    lookahead: bool | None = None, duration: float | None = None, measure: str | None = None,
                    progress: bool = False, paced: bool = False) -> LatencyReport:
    """Run ``config``'s scene through ``ReactiveController.compute`` step by step, timing each call.

    The loop runs at the config's ``simulation.dt`` and integrates with its integrator; ``rate_hz``
    (default ``1 / dt``) sets the deadline. ``paced``: each step starts at its deadline, as on a
    robot; after a step that overran its period the next starts at once, and the periods count
    from there, as a robot's next tick would (no burst of steps to catch up). Without ``paced``,
    steps follow one another at once, so the loop runs faster than real time; a concurrent
    look-ahead's worker then has less than its period to answer, and the step that applies its
    decision waits for it. ``safety``, ``lookahead`` and ``measure`` override the
    config as ``collidability run`` does. A run that diverges stops there and reports the steps
    timed so far (``notes`` says so).
    """
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"--rate must be a finite number of Hz > 0, got {rate_hz}")
    experiment = build_experiment(config, measure, duration, safety=safety, lookahead=lookahead, loop="python")
    controller, robot = experiment.simulator.reactive, experiment.robot
    dt, integrator = config.simulation.dt, config.simulation.integrator
    rate = float(rate_hz if rate_hz is not None else 1.0 / dt)
    steps = int(round(experiment.duration / dt))
    if steps <= WARM_UP_STEPS:
        raise ConfigError(f"the duration {experiment.duration} s is {steps} steps of dt = {dt} s; give at least "
                          f"{(WARM_UP_STEPS + 1) * dt:.3g} s (the first {WARM_UP_STEPS} steps are not timed)")
    data = robot.model.createData()
    q, v = experiment.q0.copy(), experiment.v0.copy()
    if controller.lookahead is not None:  # as load_controller: the prediction compiled before the loop
        controller.lookahead.warm_up(q, v, controller.obstacles.sample(0.0))
    controller.reset()
    times = np.zeros(steps)
    notes = own_loop_warnings(controller)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc="latency", leave=False)
    done = 0
    period = 1.0 / rate
    due = time.perf_counter()
    try:
        for k in range(steps):
            if paced:  # sleep to the step's start, the last 0.2 ms spun (sleep wakes late)
                while (left := due - time.perf_counter()) > 0:
                    if left > 2e-4:
                        time.sleep(left - 2e-4)
            start = time.perf_counter()
            tau = controller.compute(k * dt, q, v)
            times[k] = time.perf_counter() - start
            # a robot's next tick: one period on, or at once after a late step (no burst of catch-up steps)
            due = max(due + period, time.perf_counter())
            done = k + 1
            q, v = integrate_step(robot.model, data, q, v, tau, dt, integrator)
            if not (np.all(np.isfinite(q)) and np.abs(v).max() < 1e3):
                notes.append(f"the simulated arm diverged at t = {(k + 1) * dt:.3f} s; the steps before it are "
                             "reported")
                break
            if bar is not None and k % 50 == 0:
                bar.update(k - bar.n)
    finally:
        if bar is not None:
            bar.close()
    if done <= WARM_UP_STEPS:
        raise ConfigError(f"only {done} steps ran before the arm diverged; nothing left to time")
    floor = computeAllTerms_us(robot.model, experiment.q0, np.full(robot.nv, 0.1))
    label = experiment.measure + ("+safety" if experiment.safety is not None else "") + \
        ("+lookahead" if experiment.simulator.lookahead is not None else "")
    return LatencyReport(times[WARM_UP_STEPS:done] * 1e6, rate, floor, label, notes)
