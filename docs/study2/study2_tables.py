"""The tables of docs/study2.md, from each arm's sweep folder (``summary.json``, ``results.csv``).

For each arm: the family x controller table (collision rate over all and over the avoidable
scenes, stuck rate, torque, intervention, tracking, manipulability, limit violations), then per
family the paired comparisons: collidability minus min_distance without the filter (torque and
manipulability: the paper's two claims), and collidability+safety minus min_distance+safety
(does the paper's measure need less correction under the filter?); then the filter with and
without its look-ahead supervisor, on the same scenes. Run from the repository root:
``python docs/study2/study2_tables.py [FOLDER ...] [--into docs/study2.md]`` (default: the three
arms' folders); ``--into`` also replaces that page's result tables, in order, by these.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).parent
ARMS = {"choi_kim_4link": "paper arm", "panda_crossing": "Panda", "xarm7_crossing": "xArm7"}
PLAIN = "collidability minus min_distance"
FILTERED = "with the safety filter on, collidability+safety minus min_distance+safety"


def fmt(value, spec: str) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def ci(c: dict, digits: int = 3) -> str:
    if not c or not c.get("n"):
        return "n/a"
    return f"{c['mean']:+.{digits}g} [{c['ci95'][0]:.{digits}g}, {c['ci95'][1]:.{digits}g}]"


def shares(c: dict) -> str:
    return f"{c['share_lower']:.2f} / {c['share_tie']:.2f} / {c['share_higher']:.2f}" if c and c.get("n") else "n/a"


def family_table(summary: dict) -> list[str]:
    lines = ["| family | controller | collision rate | avoidable: collision rate (scenes) | stuck rate | "
             "failed (diverged) | peak ‖τ‖∞ median [N m] | mean ‖τ‖∞ median [N m] | intervention median [N m] | "
             "max tracking error median [m] | mean H median | limit violations: speed / position / torque |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for family in summary["families"]:
        for controller, s in summary["by_family"][family].items():
            lines.append(
                f"| {family} | {controller} | {fmt(s['collision_rate'], '.3f')} | "
                f"{fmt(s['collision_rate_avoidable'], '.3f')} ({s['avoidable_scenes']}) | {fmt(s['stuck_rate'], '.3f')} | "
                f"{s['failed']} ({s['diverged']}) | {fmt(s['peak_torque_median_nm'], '.3g')} | "
                f"{fmt(s['mean_torque_median_nm'], '.3g')} | {fmt(s['intervention_median_nm'], '.3g')} | "
                f"{fmt(s['max_tracking_error_median_m'], '.2e')} | {fmt(s['mean_manipulability_median'], '.3g')} | "
                f"{s['speed_violation_runs']} / {s['position_violation_runs']} / {s['torque_violation_runs']} |")
    return lines


def paired_tables(summary: dict) -> list[str]:
    by_family = summary["paired_by_family"] or {summary["families"][0]: {PLAIN: summary["paired"],
                                                                          FILTERED: summary["paired_with_safety"]}}
    plain = ["Without the filter, collidability minus min_distance (mean [95 % BCa CI]; lower / tie / higher "
             "shares of the peak):", "",
             "| family | scenes | peak ‖τ‖∞ | mean ‖τ‖∞ | ∫‖τ_N‖ dt | clearance [m] | mean H | min H | "
             "peak: lower / tie / higher |", "|---|---|---|---|---|---|---|---|---|"]
    filtered = ["With the filter, collidability+safety minus min_distance+safety:", "",
                "| family | scenes | intervention [N m] | active steps | peak ‖τ‖∞ | mean ‖τ‖∞ | max tracking error [m] | "
                "mean H | intervention: lower / tie / higher |", "|---|---|---|---|---|---|---|---|---|"]
    for family, tables in by_family.items():
        p, f = tables.get(PLAIN, {}), tables.get(FILTERED, {})
        if p:
            plain.append(f"| {family} | {p['peak_torque_inf_norm_nm']['n']} | {ci(p['peak_torque_inf_norm_nm'])} | "
                         f"{ci(p['mean_torque_inf_norm_nm'])} | {ci(p['nullspace_torque_integral'])} | "
                         f"{ci(p['min_clearance_m'], 2)} | {ci(p['mean_manipulability'])} | "
                         f"{ci(p['min_manipulability'])} | {shares(p['peak_torque_inf_norm_nm'])} |")
        if f:
            filtered.append(f"| {family} | {f['mean_safety_intervention_nm']['n']} | "
                            f"{ci(f['mean_safety_intervention_nm'])} | {ci(f['safety_active_steps'])} | "
                            f"{ci(f['peak_torque_inf_norm_nm'])} | {ci(f['mean_torque_inf_norm_nm'])} | "
                            f"{ci(f['max_tracking_error_m'], 2)} | {ci(f['mean_manipulability'])} | "
                            f"{shares(f['mean_safety_intervention_nm'])} |")
    return plain + [""] + filtered


def _wall_times(folder: Path, family: str, scenes: list[str], variant: str) -> tuple[float, float]:
    """The mean stored wall time [s] of ``variant``'s runs of ``scenes``, and of it the mean time
    of the look-ahead's predictions."""
    prefix = "scene" if family == "collision_course" else family
    runs = [json.loads(path.read_text()) for path in (folder / "runs" / f"{prefix}{int(k):04d}_{variant}.json"
                                                      for k in scenes) if path.is_file()]
    if not runs:
        return math.nan, math.nan
    return (sum(r.get("wall_time_s") or math.nan for r in runs) / len(runs),
            sum(r.get("lookahead_time_s") or 0.0 for r in runs) / len(runs))


def _median(values: list[float]) -> float:
    values = sorted(values)
    return values[len(values) // 2] if values else math.nan


def lookahead_table(folder: Path) -> list[str]:
    """Per family and measure, ``+safety`` against ``+safety+lookahead`` on the same scenes: the
    avoidable scenes' collisions, the stuck rate, the median of the max tracking error, the runs
    where the backup took over, and a ``+lookahead`` run's mean wall time and the share of it
    spent predicting (from ``runs/*.json``; the ``+safety`` runs' wall times are not comparable:
    an earlier version of the code computed them)."""
    import csv

    rows = list(csv.DictReader((folder / "results.csv").open(newline="")))
    lines = ["| family | measure | avoidable scenes | collided: +safety / +lookahead | stuck rate: +safety / "
             "+lookahead | max tracking error median [m]: +safety / +lookahead | runs the backup took over | "
             "+lookahead run: mean wall time [s], of it predictions |", "|---|---|---|---|---|---|---|---|"]
    for family in dict.fromkeys(r["family"] for r in rows):
        mine = [r for r in rows if r["family"] == family]
        avoidable = {r["scene"] for r in mine if r["measure"] == "escape" and r["collided"] == "False"}
        for measure in ("collidability", "min_distance"):
            plain = {r["scene"]: r for r in mine if r["measure"] == f"{measure}+safety"}
            ahead = {r["scene"]: r for r in mine if r["measure"] == f"{measure}+safety+lookahead"}
            both = sorted(set(plain) & set(ahead), key=int)
            if not both:
                continue
            judged = [k for k in both if k in avoidable]
            collided = [sum(t[k]["collided"] == "True" for k in judged) for t in (plain, ahead)]
            stuck = [sum(t[k]["stuck"] == "True" for k in both) / len(both) for t in (plain, ahead)]
            error = [_median([float(t[k]["max_tracking_error_m"]) for k in both if t[k]["max_tracking_error_m"]])
                     for t in (plain, ahead)]
            wall = _wall_times(folder, family, both, f"{measure}+safety+lookahead")
            took_over = sum(int(float(ahead[k].get("lookahead_backup_steps") or 0)) > 0 for k in both)
            lines.append(f"| {family} | {measure} | {len(judged)} | {collided[0]} / {collided[1]} | "
                         f"{stuck[0]:.2f} / {stuck[1]:.2f} | {fmt(error[0], '.3f')} / {fmt(error[1], '.3f')} | "
                         f"{took_over} of {len(both)} | {fmt(wall[0], '.2f')} / {fmt(wall[1], '.2f')} |")
    return lines


def _table_blocks(lines: list[str]) -> list[tuple[int, int]]:
    """``(start, end)`` line ranges of the result tables (headed ``| family | controller``,
    ``| family | scenes`` or ``| family | measure``) in ``lines``."""
    blocks, start = [], None
    for i, line in enumerate(lines + [""]):
        if line.startswith("|") and start is None:
            start = i
        elif not line.startswith("|") and start is not None:
            if lines[start].startswith(("| family | controller", "| family | scenes", "| family | measure")):
                blocks.append((start, i))
            start = None
    return blocks


def splice(page: Path, generated: list[str]) -> None:
    """Replace the result tables of ``page`` (docs/study2.md), in order, by the generated ones."""
    lines = page.read_text().splitlines()
    new_blocks = [generated[a:b] for a, b in _table_blocks(generated)]
    old_blocks = _table_blocks(lines)
    if len(new_blocks) != len(old_blocks):
        raise SystemExit(f"{page}: {len(old_blocks)} result tables, but {len(new_blocks)} were generated")
    for (a, b), block in reversed(list(zip(old_blocks, new_blocks))):
        lines[a:b] = block
    page.write_text("\n".join(lines) + "\n")


def main() -> None:
    args = sys.argv[1:]
    page = None
    if "--into" in args:  # --into docs/study2.md: also write the tables into that page
        i = args.index("--into")
        page = Path(args[i + 1])
        del args[i: i + 2]
    folders = [Path(a) for a in args] or [HERE / arm for arm in ARMS]
    out: list[str] = []
    for folder in folders:
        path = folder / "summary.json"
        if not path.is_file():
            out.append(f"### {folder.name}: no summary.json yet (run docs/study2/run_study2.sh)\n")
            continue
        summary = json.loads(path.read_text())
        try:
            shown = folder.resolve().relative_to(Path.cwd().resolve()).as_posix()
        except ValueError:
            shown = folder.as_posix()
        out.append(f"### {ARMS.get(folder.name, folder.name)} (`{shown}`)\n")
        out.append("\n".join(family_table(summary)) + "\n")
        out.append("\n".join(paired_tables(summary)) + "\n")
        if (folder / "results.csv").is_file():
            out.append("The filter's look-ahead, on the same scenes (`+safety` against `+safety+lookahead`):\n")
            out.append("\n".join(lookahead_table(folder)) + "\n")
    text = "\n".join(out)
    print(text)
    if page is not None:
        splice(page, text.splitlines())


if __name__ == "__main__":
    main()
