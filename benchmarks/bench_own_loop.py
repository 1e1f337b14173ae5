"""``ReactiveController.compute`` as a user's own loop calls it (issue 23's table): the Panda
crossing scene, 3 s at 1 kHz, integrated with ``integrate_step``, each call timed alone
(:func:`collidability.experiment.latency.measure_latency`, what ``collidability latency`` runs).
Ratios are to one ``computeAllTerms`` pass timed in the same run; with pin-pink installed
(``pip install 'collidability[bench]'``) its ``solve_ik`` with 10 barriers is timed beside it.

Goals (issue 23): the paper's law p50 <= 10x computeAllTerms; with the filter p50 <= 40x,
p99 <= 100x and p50 <= 0.2x pink's barrier step; with the look-ahead, the max step <= 1.5x the
filter's own p99 (the spread look-ahead's rows: ``lookahead.spread_steps: 4`` and ``auto``; the
concurrent one's: ``lookahead.concurrent``, its predictions in a worker process, timed with the
loop paced in real time, as on a robot, beside the filter paced alike; both paced runs pin the
loop's process to one CPU, as a robot's control thread is, so the worker keeps to the others).
The workspace box's row (``controller.safety.workspace``, a ceiling 3.7 cm above the start) is
what a user's barrier costs: its rows in Python, each step's filter handed over to Python.

Run: python benchmarks/bench_own_loop.py [--duration S]
"""

from __future__ import annotations

import argparse
import contextlib
import os

from _common import panda_scene
from bench_control_step import pink_step_us

from collidability.experiment.config import WorkspaceConfig, load_config
from collidability.experiment.latency import measure_latency
from collidability.robot_registry import bundled_data_dir


@contextlib.contextmanager
def _one_cpu():
    """This process on its lowest CPU while inside (as a robot's control thread is pinned), where
    it may run on two or more; as it was after."""
    allowed = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    if len(allowed) < 2:
        yield
        return
    os.sched_setaffinity(0, {min(allowed)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=3.0)
    duration = parser.parse_args().duration
    config = load_config(bundled_data_dir("configs") / "panda_crossing.yaml")
    rows = [("compute, the paper's law", measure_latency(config, safety=False, duration=duration)),
            ("compute, with the filter", measure_latency(config, safety=True, lookahead=False, duration=duration)),
            ("compute, filter and look-ahead", measure_latency(config, safety=True, lookahead=True,
                                                                duration=duration))]
    concurrent = config.model_copy(deep=True)  # the prediction in a worker process, decided one period late
    concurrent.controller.safety.lookahead.concurrent = True
    with _one_cpu():
        rows.append(("compute, look-ahead concurrent (paced)", measure_latency(
            concurrent, safety=True, lookahead=True, duration=duration, paced=True)))
        rows.append(("compute, with the filter (paced)", measure_latency(config, safety=True, lookahead=False,
                                                                         duration=duration, paced=True)))
    workcell = config.model_copy(deep=True)  # a user's barrier: its rows in Python, the rest compiled
    workcell.controller.safety.workspace = WorkspaceConfig(upper=[None, None, 0.45], margin=0.005)
    rows.append(("compute, filter and a workspace box", measure_latency(workcell, safety=True, lookahead=False,
                                                                       duration=duration)))
    for steps in (4, "auto"):
        spread = config.model_copy(deep=True)
        spread.controller.safety.lookahead.spread_steps = steps
        rows.append((f"compute, look-ahead with spread_steps {steps}",
                     measure_latency(spread, safety=True, lookahead=True, duration=duration)))
    floor = rows[0][1].floor_us
    print(f"Panda crossing, {duration:g} s at 1 kHz; computeAllTerms {floor:.1f} us")
    print("| step | p50 [us] | p99 [us] | max [us] | p50 / computeAllTerms | p99 / computeAllTerms | misses at 1 kHz |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows:
        p50, p99, top = r.percentile(50), r.percentile(99), float(r.step_us.max())
        print(f"| {name} | {p50:.0f} | {p99:.0f} | {top:.0f} | {p50 / r.floor_us:.0f} | {p99 / r.floor_us:.0f} | "
              f"{r.misses} of {len(r.step_us)} |")
    pink = pink_step_us(panda_scene()[0])
    filtered = rows[1][1]
    if pink is not None:
        print(f"| pink solve_ik, 10 barriers | {pink:.0f} | | | {pink / floor:.0f} | | |")
        print(f"filter p50 / pink: {filtered.percentile(50) / pink:.2f} (goal <= 0.2)")
    print(f"workspace box p50 / filter p50: {rows[5][1].percentile(50) / filtered.percentile(50):.2f}")
    for row in (2, 6, 7):
        print(f"{rows[row][0]}: max / filter p99: {float(rows[row][1].step_us.max()) / filtered.percentile(99):.1f} "
              "(goal <= 1.5)")
    paced = rows[4][1]
    print(f"{rows[3][0]}: max / paced filter p99: {float(rows[3][1].step_us.max()) / paced.percentile(99):.1f}, "
          f"p99 / paced filter p99: {rows[3][1].percentile(99) / paced.percentile(99):.2f} (goal: max <= 1.5); "
          f"the paced filter's own max / its p99: {float(paced.step_us.max()) / paced.percentile(99):.1f}")


if __name__ == "__main__":
    main()
