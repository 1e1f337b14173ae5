"""Rerun stored unfiltered study-2 runs with the current code and compare their figures.

Draws ``N`` of an arm's stored `none`, `collidability` and `min_distance` runs at random (seed 0;
`near_miss` left out, as its runs were redrawn with the fixed base checked), runs each again
and prints, per run, the largest relative change of its peak and mean torque, clearance and
tracking error, and whether its collision, hit link or run length changed ("FLIP").

    python docs/study2/rerun_stored.py panda_crossing 40

It reads the study's ``scenes.json`` (and runs), which ``docs/study2/run_study2.sh`` writes.
"""

from __future__ import annotations

import argparse
import json
import random
from pathlib import Path

from collidability.experiment.sweep import run_one

HERE = Path(__file__).resolve().parent
FIGURES = ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "min_clearance_m", "max_tracking_error_m")
OUTCOMES = ("collided", "hit_link", "steps")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arm", help="a study-2 folder: choi_kim_4link, panda_crossing, xarm7_crossing")
    parser.add_argument("n", type=int, help="how many stored runs")
    args = parser.parse_args()
    folder = HERE / args.arm
    if not (folder / "scenes.json").is_file():
        raise SystemExit(f"no {folder / 'scenes.json'}: run docs/study2/run_study2.sh first (the scenes and "
                         "runs are not in git)")
    scenes = {(s["family"], s["index"]): s for s in json.loads((folder / "scenes.json").read_text())["scenes"]}
    files = sorted(f for f in (folder / "runs").glob("*.json")
                   if f.name.endswith(("_none.json", "_collidability.json", "_min_distance.json"))
                   and not f.name.startswith("near_miss"))
    random.Random(0).shuffle(files)
    agree = moved = flips = 0
    for path in files[: args.n]:
        stored = json.loads(path.read_text())
        family = stored.get("family", "collision_course")
        scene = scenes[(family, stored["scene"])]
        new = run_one(stored["scene"], scene["config"], stored["measure"], None, family)
        change = max((abs(new[k] - stored[k]) / (1e-12 + abs(stored[k])) for k in FIGURES
                      if stored.get(k) is not None and new.get(k) is not None), default=0.0)
        flip = any(new.get(k) != stored.get(k) for k in OUTCOMES)
        agree += change <= 1e-9
        moved += change > 1e-3
        flips += flip
        print(f"{path.name}: largest relative change {change:.1e}{'  FLIP' if flip else ''}")
    print(f"{min(args.n, len(files))} runs: {agree} agree to 1e-9, {moved} move by more than 0.1 %, {flips} flip")


if __name__ == "__main__":
    main()
