"""Study 2 with the look-ahead's predictions concurrent (decided one check period late), against
the stored study (decided at once): per arm, family and controller, the avoidable scenes'
collisions, the stuck runs, and the collision outcomes that differ; and for the escape check
(no look-ahead) the largest relative change of its figures since the stored runs.

    bash docs/study2/concurrent/run_concurrent.sh
    python docs/study2/concurrent/compare.py
"""

from __future__ import annotations

import csv
from pathlib import Path

HERE = Path(__file__).resolve().parent
FIGURES = ("min_clearance_m", "peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "max_tracking_error_m")
CONTROLLERS = ("collidability+safety+lookahead", "min_distance+safety+lookahead")


def load(path: Path) -> dict:
    return {(r["family"], r["scene"], r["measure"]): r for r in csv.DictReader(path.open())}


def main() -> None:
    print("| arm | family | controller | runs | avoidable collisions, at once / concurrent | "
          "stuck, at once / concurrent | collision outcomes that differ |")
    print("|---|---|---|---|---|---|---|")
    notes = []
    for arm in ("panda_crossing", "xarm7_crossing"):
        path = HERE / arm / "results.csv"
        if not path.is_file():
            continue
        stored, concurrent = load(HERE.parent / arm / "results.csv"), load(path)
        families = sorted({k[0] for k in concurrent})
        for family in families:
            for measure in CONTROLLERS:
                pairs = [(stored[k], concurrent[k]) for k in concurrent if k[0] == family and k[2] == measure]
                if not pairs:
                    continue
                hit = [sum(r["collided"] == "True" and r["avoidable"] == "True" for r in side) for side in zip(*pairs)]
                stuck = [sum(r["stuck"] == "True" for r in side) for side in zip(*pairs)]
                flips = sum(a["collided"] != b["collided"] for a, b in pairs)
                avoidable = sum(b["avoidable"] == "True" for _, b in pairs)
                print(f"| {arm} | {family} | {measure} | {len(pairs)} | {hit[0]} / {hit[1]} (of {avoidable}) | "
                      f"{stuck[0]} / {stuck[1]} | {flips} |")
        escape = [(stored[k], concurrent[k]) for k in concurrent if k[2] == "escape"]
        worst = max(abs(float(a[f]) - float(b[f])) / max(abs(float(a[f])), 1e-12) for a, b in escape for f in FIGURES)
        flips = sum(a["collided"] != b["collided"] for a, b in escape)
        notes.append(f"{arm}: the escape check (no look-ahead), {len(escape)} runs: largest relative change "
                     f"{worst:.3g}, {flips} collision outcomes differ")
    print()
    for note in notes:
        print(note)


if __name__ == "__main__":
    main()
