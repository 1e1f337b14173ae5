"""Tables of docs/rim_blend.md from the sweeps of ``run_rim_blend.sh``.

For each arm and family (study 2's ``near_miss`` and ``crossing``, the same scenes, seed 2026), it reads
``<arm>_eq18/results.csv`` (``rim_smoothing: 0``, Eq. 18 as printed) and ``<arm>_blend/results.csv``
(``rim_smoothing: 1``, the default) and prints, in Markdown:

1. collidability minus min-distance, paired per scene, with Eq. 18 as printed and with the blend: the mean
   difference, its 95 % BCa bootstrap interval and the shares of scenes lower / tied / higher;
2. the blend's own effect on collidability (blend minus Eq. 18, paired per scene).

The min-distance runs do not read ``rim_smoothing``; the script checks that both folders' agree. Scenes where
a run failed are left out. Run from the repository root: ``python docs/rim_blend/rim_blend_tables.py``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from collidability.experiment.sweep_report import paired_difference, shares

HERE = Path(__file__).parent
ARMS = {"choi_kim_4link": "paper arm", "panda_crossing": "Panda", "xarm7_crossing": "xArm7"}
FAMILIES = ("near_miss", "crossing")
KEYS = [("peak_torque_inf_norm_nm", "peak ‖τ‖∞ [N m]"), ("mean_torque_inf_norm_nm", "mean ‖τ‖∞ [N m]"),
        ("nullspace_torque_integral", "∫‖τ_N‖ dt [N m s]"), ("min_clearance_m", "clearance [m]")]


def rows(folder: Path) -> dict[tuple[str, str, str], dict]:
    """(family, scene, measure) -> row, for the runs that finished."""
    with (folder / "results.csv").open() as f:
        return {(r["family"], r["scene"], r["measure"]): r for r in csv.DictReader(f) if not r["error"]}


def diverged(folder: Path, family: str, measure: str) -> int:
    """Runs of ``measure`` in ``family`` that stopped because the simulation diverged."""
    with (folder / "results.csv").open() as f:
        return sum(r["family"] == family and r["measure"] == measure and r["diverged"] == "True" for r in csv.DictReader(f))


def column(table: dict, family: str, scenes: list[str], measure: str, key: str) -> np.ndarray:
    return np.array([float(table[(family, s, measure)][key]) for s in scenes])


def collisions(table: dict, family: str, scenes: list[str], measure: str) -> int:
    return sum(table[(family, s, measure)]["collided"] == "True" for s in scenes)


def cell(d: dict) -> str:
    return f"{d['mean']:+.3g} [{d['ci95'][0]:.3g}, {d['ci95'][1]:.3g}]"


def main() -> None:
    print("## Collidability minus min-distance\n")
    print("Mean paired difference per scene, its 95 % BCa interval, and the shares of scenes where collidability "
          "is lower / ties / is higher, over the scenes where all four runs finished. Collisions and diverged runs: "
          "collidability's / min-distance's counts (diverged runs are out of the pairs).\n")
    print("| arm | family | scenes | reading | collisions | diverged | " + " | ".join(name for _, name in KEYS)
          + " | peak ‖τ‖∞ shares |")
    print("|---|---|---|---|---|---|" + "---|" * len(KEYS) + "---|")
    effect = []
    for arm, label in ARMS.items():
        eq18, blend = rows(HERE / f"{arm}_eq18"), rows(HERE / f"{arm}_blend")
        for family in FAMILIES:
            scenes = sorted({s for (f, s, m) in eq18 if f == family} & {s for (f, s, m) in blend if f == family}, key=int)
            scenes = [s for s in scenes if all((family, s, m) in t for t in (eq18, blend)
                                               for m in ("collidability", "min_distance"))]
            for key, _ in KEYS:  # min-distance does not read rim_smoothing
                a, b = column(eq18, family, scenes, "min_distance", key), column(blend, family, scenes, "min_distance", key)
                assert np.allclose(a, b, rtol=1e-9, atol=1e-12), (arm, family, key)
            for reading, table, folder in (("Eq. 18 as printed", eq18, HERE / f"{arm}_eq18"),
                                           ("rim blend", blend, HERE / f"{arm}_blend")):
                cells = []
                for key, _ in KEYS:
                    cells.append(cell(paired_difference(column(table, family, scenes, "collidability", key),
                                                        column(table, family, scenes, "min_distance", key))))
                peak = paired_difference(column(table, family, scenes, "collidability", KEYS[0][0]),
                                         column(table, family, scenes, "min_distance", KEYS[0][0]))
                print(f"| {label} | {family} | {len(scenes)} | {reading} | "
                      f"{collisions(table, family, scenes, 'collidability')} / {collisions(table, family, scenes, 'min_distance')} | "
                      f"{diverged(folder, family, 'collidability')} / {diverged(folder, family, 'min_distance')} | "
                      + " | ".join(cells) + f" | {shares(peak)} |")
            effect.append((label, family, scenes, eq18, blend))
    print("\n## The blend's effect on collidability (blend minus Eq. 18)\n")
    print("| arm | family | scenes | collisions (Eq. 18 / blend) | " + " | ".join(name for _, name in KEYS) + " |")
    print("|---|---|---|---|" + "---|" * len(KEYS))
    for label, family, scenes, eq18, blend in effect:
        cells = [cell(paired_difference(column(blend, family, scenes, "collidability", key),
                                        column(eq18, family, scenes, "collidability", key))) for key, _ in KEYS]
        print(f"| {label} | {family} | {len(scenes)} | {collisions(eq18, family, scenes, 'collidability')} / "
              f"{collisions(blend, family, scenes, 'collidability')} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
