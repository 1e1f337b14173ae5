"""Paired per-scene effect of the rim blend on the collidability runs of the study.

Reads ``<arm>/results.csv`` (``rim_smoothing: 0``, Eq. 18 as printed) and ``<arm>_rim/results.csv``
(``rim_smoothing: 1``, the default), the same 200 scenes (seed 2026), and prints a Markdown
table of the mean difference (blend minus Eq. 18), its 95 % BCa bootstrap interval and the shares
of scenes where the blend's value is lower, ties (``TIE_RTOL``) or is higher. Scenes where either run failed are left out. Run from
the repository root: ``python docs/study/rim_blend_effect.py``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from collidability.experiment.sweep_report import paired_difference, shares

HERE = Path(__file__).parent
ARMS = {"choi_kim_4link": "paper arm", "panda_crossing": "Panda", "xarm7_crossing": "xArm7"}
KEYS = [("collided", "collisions"), ("min_clearance_m", "clearance [m]"), ("peak_torque_inf_norm_nm", "peak ‖τ‖∞ [N m]"),
        ("mean_torque_inf_norm_nm", "mean ‖τ‖∞ [N m]"), ("nullspace_torque_integral", "∫‖τ_N‖ dt [N m s]"),
        ("max_tracking_error_m", "max tracking error [m]")]


def collidability_rows(path: Path) -> dict[str, dict]:
    return {r["scene"]: r for r in csv.DictReader(path.open()) if r["measure"] == "collidability" and not r["error"]}


def value(row: dict, key: str) -> float:
    return float(row[key] == "True") if key == "collided" else float(row[key])


def main() -> None:
    print("| arm | scenes | quantity | Eq. 18 mean | blend mean | difference | 95 % CI | lower / tie / higher |")
    print("|---|---|---|---|---|---|---|---|")
    for arm, label in ARMS.items():
        before, after = collidability_rows(HERE / arm / "results.csv"), collidability_rows(HERE / f"{arm}_rim" / "results.csv")
        scenes = sorted(set(before) & set(after), key=int)
        for key, name in KEYS:
            x = np.array([value(before[s], key) for s in scenes])
            y = np.array([value(after[s], key) for s in scenes])
            if key == "collided":
                print(f"| {label} | {len(scenes)} | {name} | {int(x.sum())} | {int(y.sum())} | {int(y.sum() - x.sum()):+d} | | |")
                continue
            d = paired_difference(y, x)
            print(f"| {label} | {len(scenes)} | {name} | {x.mean():.4g} | {y.mean():.4g} | {d['mean']:+.3g} | "
                  f"[{d['ci95'][0]:.3g}, {d['ci95'][1]:.3g}] | {shares(d)} |")


if __name__ == "__main__":
    main()
