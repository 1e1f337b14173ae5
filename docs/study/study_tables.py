"""The tables of docs/study.md, from the sweeps' ``summary.json`` and ``results.csv``.

For each arm and each set (``<arm>``: ``rim_smoothing: 0``; ``<arm>_rim``: the default blend) it
prints the per-measure table and the paired table, collidability minus min_distance, over the
same scenes. Then it prints the short comparison table and, per arm, the number of scenes where
only one of the two measures reaches the torque bound. Run from the repository root:
``python docs/study/study_tables.py``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from collidability.experiment.sweep_report import shares

HERE = Path(__file__).parent
ARMS = {"choi_kim_4link": "paper arm", "panda_crossing": "Panda", "xarm7_crossing": "xArm7"}
MEASURES = ("collidability", "min_distance", "none")
PAIRED = ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral", "min_clearance_m",
          "max_tracking_error_m")


def measure_table(summary: dict) -> list[str]:
    lines = ["| measure | collision rate | clearance median [m] | mean ‖τ‖∞ median [N m] | peak ‖τ‖∞ median [N m] | "
             "∫‖τ_N‖dt median | max tracking error median [m] | saturated steps | infeasible steps | failed runs |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for m in MEASURES:
        s = summary[m]
        lines.append(f"| {m} | {s['collision_rate']:.3f} | {s['clearance_median_m']:.3f} | "
                     f"{s['mean_torque_median_nm']:.3g} | {s['peak_torque_median_nm']:.3g} | "
                     f"{s['nullspace_integral_median']:.3g} | {s['max_tracking_error_median_m']:.3g} | "
                     f"{s['saturated_steps_total']} | {s['infeasible_steps_total']} | {s['failed']} |")
    return lines


def paired_table(paired: dict) -> list[str]:
    lines = ["| metric | scenes | mean difference | 95 % CI | lower / tie / higher |", "|---|---|---|---|---|"]
    for key in PAIRED:
        c = paired[key]
        lines.append(f"| {key} | {c['n']} | {c['mean']:.4g} | [{c['ci95'][0]:.4g}, {c['ci95'][1]:.4g}] | "
                     f"{shares(c)} |")
    return lines


def only_one_saturates(path: Path) -> tuple[int, int]:
    """(scenes where only collidability saturates at all, scenes where only min_distance does):
    saturated steps > 0 under one measure and 0 under the other, over scenes both finished."""
    steps: dict[str, dict[str, int]] = {}
    for r in csv.DictReader(path.open()):
        if not r["error"] and r["measure"] in ("collidability", "min_distance"):
            steps.setdefault(r["scene"], {})[r["measure"]] = int(r["saturated_steps"])
    both = [v for v in steps.values() if len(v) == 2]
    only_c = sum(v["collidability"] > 0 and v["min_distance"] == 0 for v in both)
    only_d = sum(v["min_distance"] > 0 and v["collidability"] == 0 for v in both)
    return only_c, only_d


def fmt_ci(c: dict, digits: int = 3) -> str:
    return f"{c['mean']:+.{digits}g} [{c['ci95'][0]:.{digits}g}, {c['ci95'][1]:.{digits}g}]"


def main() -> None:
    compact = ["| set | arm | peak ‖τ‖∞ | mean ‖τ‖∞ | ∫‖τ_N‖ dt | clearance [m] | max tracking error [m] | "
               "collision rate (coll. / min-dist.) | only one saturates (coll. / min-dist.) | "
               "peak ‖τ‖∞ lower / tie / higher |",
               "|---|---|---|---|---|---|---|---|---|---|"]
    for suffix, set_name in (("", "Eq. 18"), ("_rim", "blend")):
        for arm, label in ARMS.items():
            folder = HERE / f"{arm}{suffix}"
            data = json.loads((folder / "summary.json").read_text())
            print(f"### {label}, {set_name} ({folder.name})\n")
            print("\n".join(measure_table(data["summary"])) + "\n")
            print("\n".join(paired_table(data["paired"])) + "\n")
            p, s = data["paired"], data["summary"]
            only_c, only_d = only_one_saturates(folder / "results.csv")
            compact.append(f"| {set_name} | {label} | {fmt_ci(p['peak_torque_inf_norm_nm'])} | "
                           f"{fmt_ci(p['mean_torque_inf_norm_nm'])} | {fmt_ci(p['nullspace_torque_integral'])} | "
                           f"{fmt_ci(p['min_clearance_m'], 2)} | {fmt_ci(p['max_tracking_error_m'], 2)} | "
                           f"{s['collidability']['collision_rate']:.3f} / {s['min_distance']['collision_rate']:.3f} | "
                           f"{only_c} / {only_d} | {shares(p['peak_torque_inf_norm_nm'])} |")
    print("### Paired differences, collidability minus min_distance (mean [95 % CI])\n")
    print("\n".join(compact))


if __name__ == "__main__":
    main()
