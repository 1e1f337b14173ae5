"""The tables of docs/safety.md from the sweeps of run_safety_study.sh (and the paper's law alone from
docs/study/<arm>_rim/results.csv, the same 200 scenes). Run from the repository root:
    python docs/study/safety/safety_tables.py
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from pathlib import Path

ARMS = ("choi_kim_4link", "panda_crossing", "xarm7_crossing")
ROOT = Path(__file__).resolve().parents[3]


def _rows(path: Path) -> dict[int, dict[str, dict]]:
    by: dict[int, dict[str, dict]] = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            by.setdefault(int(row["scene"]), {})[row["measure"]] = row
    return by


def _float(row: dict, key: str) -> float:
    value = row.get(key, "")
    return float(value) if value not in ("", "None") else math.nan


def _collided(row: dict) -> bool:
    return row.get("collided") == "True"


def _median(values: list[float]) -> float:
    values = sorted(v for v in values if not math.isnan(v))
    if not values:
        return math.nan
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])


def main() -> None:
    print("| arm | scenes | unavoidable (escape check collides) | links the unavoidable ones hit | paper's law: "
          "collides (all / avoidable) | +safety: collides (avoidable) | +safety_task: collides (avoidable) | "
          "max tracking error, median: paper / +safety / +safety_task [m] | max joint speed / limit: paper / "
          "+safety | torque bound violations with the filter | runs that failed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for arm in ARMS:
        if not (ROOT / "docs" / "study" / "safety" / arm / "results.csv").is_file():
            print(f"| {arm} | not run yet | | | | | | | | | |")
            continue
        safety = _rows(ROOT / "docs" / "study" / "safety" / arm / "results.csv")
        paper = _rows(ROOT / "docs" / "study" / f"{arm}_rim" / "results.csv")
        scenes = sorted(safety)
        escape_ok = [s for s in scenes if not safety[s]["escape"].get("error")]
        unavoidable = [s for s in escape_ok if _collided(safety[s]["escape"])]
        avoidable = [s for s in escape_ok if not _collided(safety[s]["escape"])]
        hit = Counter(safety[s]["escape"]["hit_link"] for s in unavoidable)

        def rate(rows, measure, among):
            done = [s for s in among if s in rows and measure in rows[s] and not rows[s][measure].get("error")]
            bad = sum(_collided(rows[s][measure]) for s in done)
            return f"{bad}/{len(done)} ({100.0 * bad / len(done):.1f} %)" if done else "-"

        tracking = [_median([_float(rows[s][m], "max_tracking_error_m") for s in scenes
                             if s in rows and m in rows[s] and not rows[s][m].get("error")])
                    for rows, m in ((paper, "collidability"), (safety, "collidability+safety"),
                                    (safety, "collidability+safety_task"))]
        speed = [max((_float(rows[s][m], "max_joint_speed_over_limit") for s in scenes
                      if s in rows and m in rows[s] and not rows[s][m].get("error")), default=math.nan)
                 for rows, m in ((paper, "collidability"), (safety, "collidability+safety"))]
        violations = sum(int(_float(safety[s][m], "torque_bound_violations") or 0) for s in scenes
                         for m in ("collidability+safety", "collidability+safety_task", "escape")
                         if not safety[s][m].get("error"))
        failed = sum(1 for s in scenes for m in safety[s] if safety[s][m].get("error"))
        shown = [f"{v:.3g}" if not math.isnan(v) else "-" for v in speed]
        print(f"| {arm} | {len(scenes)} | {len(unavoidable)} | "
              f"{', '.join(f'{k} {v}' for k, v in hit.most_common())} | "
              f"{rate(paper, 'collidability', scenes)} / {rate(paper, 'collidability', avoidable)} | "
              f"{rate(safety, 'collidability+safety', avoidable)} | "
              f"{rate(safety, 'collidability+safety_task', avoidable)} | "
              f"{tracking[0]:.2g} / {tracking[1]:.2g} / {tracking[2]:.2g} | {shown[0]} / {shown[1]} | "
              f"{violations} | {failed} |")


if __name__ == "__main__":
    main()
