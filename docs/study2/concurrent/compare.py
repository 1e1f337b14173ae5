"""Study 2's Panda ``crossing`` family with the look-ahead's predictions concurrent (decided one
check period late), against the stored study (decided at once): per controller, the avoidable
scenes' collisions, the stuck runs, the collision outcomes that differ, and the largest relative
change of the clearance, peak and mean torque and tracking error.

    collidability sweep docs/study2/concurrent/study_panda_crossing_concurrent.yaml --scenes 100 --seed 2026 \\
        --family crossing --controllers collidability+safety+lookahead,min_distance+safety+lookahead,escape \\
        --out docs/study2/concurrent/panda_crossing -q
    python docs/study2/concurrent/compare.py
"""

from __future__ import annotations

import csv
from pathlib import Path

HERE = Path(__file__).resolve().parent
FIGURES = ("min_clearance_m", "peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "max_tracking_error_m")


def load(path: Path) -> dict:
    return {(r["family"], r["scene"], r["measure"]): r for r in csv.DictReader(path.open())}


def main() -> None:
    stored = load(HERE.parent / "panda_crossing" / "results.csv")
    concurrent = load(HERE / "panda_crossing" / "results.csv")
    print("| controller | runs | avoidable collisions, stored / concurrent | stuck, stored / concurrent | "
          "collision outcomes that differ | largest relative change |")
    print("|---|---|---|---|---|---|")
    for measure in ("collidability+safety+lookahead", "min_distance+safety+lookahead", "escape"):
        keys = [k for k in concurrent if k[2] == measure]
        pairs = [(stored[k], concurrent[k]) for k in keys]
        hit = [sum(r["collided"] == "True" and r["avoidable"] == "True" for r in side) for side in zip(*pairs)]
        stuck = [sum(r["stuck"] == "True" for r in side) for side in zip(*pairs)]
        flips = sum(a["collided"] != b["collided"] for a, b in pairs)
        worst = max(abs(float(a[f]) - float(b[f])) / max(abs(float(a[f])), 1e-12) for a, b in pairs for f in FIGURES)
        avoidable = sum(a["avoidable"] == "True" for a, _ in pairs)
        print(f"| {measure} | {len(keys)} | {hit[0]} / {hit[1]} (of {avoidable}) | {stuck[0]} / {stuck[1]} | {flips} | "
              f"{worst:.3g} |")


if __name__ == "__main__":
    main()
