"""When does a filtered run become trapped? The escape check, started part-way through a run.

Runs one study-2 scene under a variant (say ``min_distance+safety``), then, from the run's own
logged state at each time ``t0`` given, runs the escape check (hold still, the filter on, no
task) over the rest of the scene, the obstacles where they are at ``t0``. If the escape from
``t0`` collides too, the state at ``t0`` was already trapped: no look-ahead shorter than the
time from ``t0`` to the impact could have saved the run.

    python docs/study2/escape_from.py panda_crossing crossing 34 min_distance+safety 2.4 2.6
    python docs/study2/escape_from.py panda_crossing crossing 49 min_distance+safety 0.0 0.8

It reads the study's ``scenes.json`` (and runs), which ``docs/study2/run_study2.sh`` writes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from collidability.experiment.config import config_from_dict
from collidability.experiment.metrics import clearance_series
from collidability.experiment.run import build_experiment
from collidability.experiment.variants import parse_variant
from collidability.obstacles import Obstacle, Scene, StaticMotion, UniformMotion

HERE = Path(__file__).resolve().parent


def _first_contact(experiment, log, t_offset: float) -> str:
    clearance = clearance_series(experiment.robot, experiment.ellipsoids, experiment.simulator.obstacles.radii,
                                 log.truncated())
    j = int(np.nanargmin(clearance["collision"]))
    link = experiment.robot.link_names[int(clearance["collision_link"][j])]
    return (f"min clearance {clearance['collision'][j]:+.4f} m on {link} at t = {t_offset + clearance['t'][j]:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arm", help="a study-2 folder: choi_kim_4link, panda_crossing, xarm7_crossing")
    parser.add_argument("family")
    parser.add_argument("scene", type=int)
    parser.add_argument("variant")
    parser.add_argument("times", type=float, nargs="+", help="restart times t0 [s]")
    args = parser.parse_args()
    if not (HERE / args.arm / "scenes.json").is_file():
        raise SystemExit(f"no {HERE / args.arm / 'scenes.json'}: run docs/study2/run_study2.sh first (the scenes and "
                         "runs are not in git)")
    scenes = json.loads((HERE / args.arm / "scenes.json").read_text())["scenes"]
    found = [s for s in scenes if s["family"] == args.family and s["index"] == args.scene]
    if not found:
        raise SystemExit(f"no scene {args.family} {args.scene} in {HERE / args.arm / 'scenes.json'}")
    config = config_from_dict(found[0]["config"], f"{args.arm} {args.family} {args.scene}")
    variant = parse_variant(args.variant)
    run = build_experiment(config, variant.measure, None, variant.safety, variant.escape)
    log = run.simulator.run(run.q0, run.v0, run.duration)
    print(f"{args.variant} from the start: {_first_contact(run, log, 0.0)}")
    escape = parse_variant("escape")
    dt = float(log.t[1] - log.t[0])
    for t0 in args.times:
        k = int(round(t0 / dt))
        if not 0 <= k < log.steps:
            raise SystemExit(f"t0 = {t0} s is outside the run (0 to {log.t[log.steps - 1]:.3f} s)")
        held = build_experiment(config, escape.measure, None, escape.safety, escape.escape)
        moved = []
        for obstacle in held.simulator.obstacles.obstacles:
            if isinstance(obstacle.motion, StaticMotion):
                moved.append(obstacle)
                continue
            if not isinstance(obstacle.motion, UniformMotion):
                raise SystemExit("escape_from.py restarts static and uniform obstacle motion only (the study's)")
            moved.append(Obstacle(obstacle.shape, UniformMotion(obstacle.motion.position(log.t[k]),
                                                                obstacle.motion.velocity_world),
                                  obstacle.name))
        held.simulator.obstacles = held.simulator.reactive.obstacles = Scene(moved)
        rest = held.simulator.run(log.q[k].copy(), log.dq[k].copy(), run.duration - log.t[k])
        print(f"escape from t0 = {log.t[k]:.3f} s: {_first_contact(held, rest, float(log.t[k]))}")


if __name__ == "__main__":
    main()
