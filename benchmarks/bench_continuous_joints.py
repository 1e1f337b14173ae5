"""Real-time factors of arms with continuous joints (configuration ``(cos, sin)``, two entries of q),
which the compiled loop now covers: the bundled Kinova scene, and PR2's left arm (gravity off, as its
test runs it) and TIAGo's arm from example-robot-data with tests/test_arms.py's crossing sphere.

Before: every such arm ran Pinocchio's own calls step by step (``build_experiment(backend="python")``,
what ran for them until the chain kernel took continuous joints). Now: the compiled loop. Both in the
same run, best of two 1 s runs each, without and with the safety filter. Ratios, not seconds, are the
figures (this machine's speed swings).

Run: python benchmarks/bench_continuous_joints.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_arms import arm_config, with_crossing_sphere  # noqa: E402  (the arms' configs, as tested)

from collidability.experiment.config import config_from_dict, load_config  # noqa: E402
from collidability.experiment.run import build_experiment  # noqa: E402
from collidability.robot_registry import bundled_data_dir  # noqa: E402

DURATION = 1.0


def real_time_factor(config, safety: bool, **options) -> tuple[float, str, int]:
    """The best of two runs' real-time factor, the loop that ran, and its steps on the Python path."""
    best, log = 0.0, None
    for _ in range(2):
        experiment = build_experiment(config, safety=safety, duration=DURATION, **options)
        start = time.perf_counter()
        log = experiment.simulator.run(experiment.q0, experiment.v0, DURATION)
        best = max(best, DURATION / (time.perf_counter() - start))
    return best, log.loop, log.python_steps


def main() -> None:
    cases = {"kinova_crossing": load_config(bundled_data_dir("configs") / "kinova_crossing.yaml")}
    for name, robot in (("pr2_left", {"gravity": [0.0, 0.0, 0.0]}), ("tiago_arm", {})):
        cases[name] = config_from_dict(with_crossing_sphere(arm_config(name, **robot)))
    print("| arm | filter | RTF before (Pinocchio's calls) | RTF now | loop | steps in Python | now / before |")
    print("|---|---|---|---|---|---|---|")
    for name, config in cases.items():
        for safety in (False, True):
            before, _, _ = real_time_factor(config, safety, backend="python")
            now, loop, python_steps = real_time_factor(config, safety)
            print(f"| {name} | {'on' if safety else 'off'} | {before:.2f} | {now:.2f} | {loop} | "
                  f"{python_steps} of {int(DURATION * 1000) + 1} | {now / before:.1f} |")


if __name__ == "__main__":
    main()
