"""Study 2's filter variants on a sample of regenerated scenes, to hold two versions of the code
to each other (how session 12's compiled filter was checked against the Python one).

Run the sample with each version on the path, then compare:

    PYTHONPATH=OLD/src python docs/study2/filter_sample.py run old.json panda_crossing 3
    PYTHONPATH=NEW/src python docs/study2/filter_sample.py run new.json panda_crossing 3
    python docs/study2/filter_sample.py compare old.json new.json

``run`` draws ``N`` scenes of the ``crossing``, ``collision_course`` and ``static_clutter``
families (seed 2026, the study's arm config) and runs ``min_distance+safety``,
``collidability+safety``, ``escape`` and ``collidability+safety+lookahead`` on each. ``compare``
prints each run's largest relative change of its peak and mean torque, clearance and tracking
error, and any change of its outcome (collided, hit link, steps, avoidable, stuck, diverged, the
look-ahead's switches and backup steps).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
FAMILIES = ("crossing", "collision_course", "static_clutter")
VARIANTS = ("min_distance+safety", "collidability+safety", "escape", "collidability+safety+lookahead")
FIGURES = ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "min_clearance_m", "max_tracking_error_m")
OUTCOMES = ("collided", "hit_link", "steps", "avoidable", "stuck", "diverged", "lookahead_switches",
            "lookahead_backup_steps")


def run(out: str, arm: str, n: int) -> None:
    from collidability.experiment.config import load_config
    from collidability.experiment.scene_families import generate_scenes
    from collidability.experiment.sweep import run_one

    base = load_config(HERE.parent / "study" / f"study_{arm}_rim.yaml")
    rows = []
    for family in FAMILIES:
        for scene in generate_scenes(base, n, 2026, family=family):
            for variant in VARIANTS:
                row = run_one(scene.index, scene.config, variant, None, family)
                row.pop("traceback", None)
                rows.append(row)
    Path(out).write_text(json.dumps(rows, default=str))
    print(f"{len(rows)} runs written to {out}")


def compare(old: str, new: str) -> None:
    def key(r: dict) -> tuple:
        return r["family"], r["scene"], r["measure"]

    after = {key(r): r for r in json.loads(Path(new).read_text())}
    agree = moved = flips = 0
    rows = json.loads(Path(old).read_text())
    for r in rows:
        s = after[key(r)]
        if r.get("error") or s.get("error"):
            print(f"{key(r)}: error {r.get('error')!r} / {s.get('error')!r}")
            flips += 1
            continue
        change = max((abs(s[k] - r[k]) / (1e-12 + abs(r[k])) for k in FIGURES
                      if r.get(k) is not None and s.get(k) is not None), default=0.0)
        flipped = [k for k in OUTCOMES if r.get(k) != s.get(k)]
        agree += change <= 1e-9
        moved += change > 1e-3
        flips += bool(flipped)
        print(f"{key(r)}: largest relative change {change:.1e}" + (f"  FLIP {flipped}" if flipped else ""))
    print(f"{len(rows)} runs: {agree} agree to 1e-9, {moved} move by more than 0.1 %, {flips} flip")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    r.add_argument("arm", help="choi_kim_4link, panda_crossing or xarm7_crossing")
    r.add_argument("n", type=int, help="scenes per family")
    c = sub.add_parser("compare")
    c.add_argument("old")
    c.add_argument("new")
    args = parser.parse_args()
    if args.command == "run":
        run(args.out, args.arm, args.n)
    else:
        compare(args.old, args.new)


if __name__ == "__main__":
    main()
