"""A sweep's report: per-variant summaries, the family x controller taxonomy, paired per-scene
differences with BCa bootstrap intervals, ``report.md``, ``summary.json`` and the plots."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .config import ExperimentConfig
from .scene_families import FAMILIES

#: Paired values within this relative tolerance of each other count as a tie (round-off at a
#: torque bound: 87.00000000000001 against 87.00000000000003 N m), not as a win.
TIE_RTOL = 1e-6


TIE_ATOL = 1e-12


def paired_difference(a: np.ndarray, b: np.ndarray, seed: int = 0, n_boot: int = 5000) -> dict:
    """Mean of ``a - b`` over paired scenes, its 95 % BCa bootstrap interval, and the shares of
    scenes where ``a`` is lower, ties, or is higher.

    The interval is ``scipy.stats.bootstrap`` (bias-corrected and accelerated, ``n_boot``
    resamples, seeded); when every difference is the same it is that value. A pair ties when
    ``|a - b| <= TIE_RTOL * max(|a|, |b|) + TIE_ATOL``. Pairs with a non-finite value are left out.
    """
    from scipy import stats

    a, b = np.asarray(a, float), np.asarray(b, float)
    finite = np.isfinite(a) & np.isfinite(b)
    a, b = a[finite], b[finite]
    diff = a - b
    tie = np.abs(diff) <= TIE_RTOL * np.maximum(np.abs(a), np.abs(b)) + TIE_ATOL
    out = {"n": len(diff), "mean": math.nan, "ci95": [math.nan, math.nan], "ci_method": "BCa",
           "share_lower": math.nan, "share_tie": math.nan, "share_higher": math.nan, "tie_rtol": TIE_RTOL}
    if len(diff) == 0:
        return out
    mean = float(diff.mean())
    if len(diff) < 2 or np.ptp(diff) == 0:
        ci = [mean, mean]
    else:
        result = stats.bootstrap((diff,), np.mean, n_resamples=n_boot, confidence_level=0.95, method="BCa",
                                 vectorized=True, rng=np.random.default_rng(seed))
        ci = [float(result.confidence_interval.low), float(result.confidence_interval.high)]
    out.update(mean=mean, ci95=ci, share_lower=float(np.mean(~tie & (diff < 0))), share_tie=float(np.mean(tie)),
               share_higher=float(np.mean(~tie & (diff > 0))))
    return out


def shares(c: dict) -> str:
    """``lower / tie / higher`` shares of a :func:`paired_difference`, for a table cell."""
    return f"{c['share_lower']:.2f} / {c['share_tie']:.2f} / {c['share_higher']:.2f}"


def _shown_path(path: Path | str | None) -> str:
    """``path`` relative to the working directory when it lies under it, so a report committed
    from a repository does not name the machine it was written on."""
    if path is None:
        return "<config>"
    path = Path(path)
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _column(rows, measure, key):
    return np.array([r.get(key) if r.get(key) is not None else np.nan for r in rows
                     if r["measure"] == measure and not r.get("error")], dtype=float)


def summarise(rows: list[dict], measures: list[str]) -> dict:
    summary: dict = {}
    for m in measures:
        mine = [r for r in rows if r["measure"] == m]
        ok = [r for r in mine if not r.get("error")]
        clearance = _column(rows, m, "min_clearance_m")
        summary[m] = {
            "runs": len(mine), "failed": len(mine) - len(ok),
            "collision_rate": float(np.mean([bool(r["collided"]) for r in ok])) if ok else math.nan,
            "clearance_median_m": float(np.nanmedian(clearance)) if len(clearance) else math.nan,
            "clearance_p05_m": float(np.nanpercentile(clearance, 5)) if len(clearance) else math.nan,
            "peak_torque_median_nm": float(np.nanmedian(_column(rows, m, "peak_torque_inf_norm_nm"))) if ok else math.nan,
            "mean_torque_median_nm": float(np.nanmedian(_column(rows, m, "mean_torque_inf_norm_nm"))) if ok else math.nan,
            "nullspace_integral_median": float(np.nanmedian(_column(rows, m, "nullspace_torque_integral"))) if ok else math.nan,
            "max_tracking_error_median_m": float(np.nanmedian(_column(rows, m, "max_tracking_error_m"))) if ok else math.nan,
            "saturated_steps_total": int(np.nansum(_column(rows, m, "saturated_steps"))) if ok else 0,
            "infeasible_steps_total": int(np.nansum(_column(rows, m, "infeasible_steps"))) if ok else 0,
        }
    return summary


def paired(rows: list[dict], a: str, b: str, key: str) -> dict:
    by: dict[tuple, dict[str, float]] = {}
    for r in rows:
        if not r.get("error") and r.get(key) is not None:
            by.setdefault((r.get("family"), r["scene"]), {})[r["measure"]] = float(r[key])
    scenes = sorted((s for s, v in by.items() if a in v and b in v), key=str)
    return paired_difference(np.array([by[s][a] for s in scenes]), np.array([by[s][b] for s in scenes]))


def _rate(values: list) -> float:
    return float(np.mean(values)) if values else math.nan


def family_summary(rows: list[dict], measures: list[str]) -> dict:
    """Per controller, over one family's rows: the failure taxonomy and the torque, intervention
    and tracking figures (``docs/study2.md``'s table)."""
    out: dict = {}
    for m in measures:
        mine = [r for r in rows if r["measure"] == m]
        ok = [r for r in mine if not r.get("error")]
        finished = [r for r in ok if r.get("collided") is not None]
        avoidable = [r for r in finished if r.get("avoidable")]
        judged = [r for r in finished if r.get("avoidable") is not None]

        def median(key: str, subset: list[dict] = ok) -> float:
            values = np.array([r[key] for r in subset if r.get(key) is not None], dtype=float)
            return float(np.nanmedian(values)) if len(values) and np.isfinite(values).any() else math.nan

        limits = [bool((r.get("speed_violation_steps") or 0) > 0 or (r.get("joint_limit_events") or 0) > 0
                       or (r.get("torque_bound_violations") or 0) > 0) for r in ok]
        out[m] = {
            "runs": len(mine), "failed": len(mine) - len(ok),
            "diverged": sum(bool(r.get("diverged")) or "diverged" in (r.get("error") or "") for r in mine),
            "collision_rate": _rate([bool(r["collided"]) for r in finished]),
            "avoidable_scenes": len(avoidable), "judged_scenes": len(judged),
            "collision_rate_avoidable": _rate([bool(r["collided"]) for r in avoidable]),
            "stuck_rate": _rate([bool(r["stuck"]) for r in ok if r.get("stuck") is not None]),
            "peak_torque_median_nm": median("peak_torque_inf_norm_nm"),
            "mean_torque_median_nm": median("mean_torque_inf_norm_nm"),
            "intervention_median_nm": median("mean_safety_intervention_nm"),
            "max_tracking_error_median_m": median("max_tracking_error_m"),
            "mean_manipulability_median": median("mean_manipulability"),
            "limit_violation_runs": int(sum(limits)),
            "speed_violation_runs": sum((r.get("speed_violation_steps") or 0) > 0 for r in ok),
            "torque_violation_runs": sum((r.get("torque_bound_violations") or 0) > 0 for r in ok),
            "position_violation_runs": sum((r.get("joint_limit_events") or 0) > 0 for r in ok),
            "hit_links": dict(sorted(_count(r.get("hit_link") for r in finished if r.get("collided")).items())),
        }
    return out


def _count(items) -> dict:
    out: dict = {}
    for item in items:
        out[str(item)] = out.get(str(item), 0) + 1
    return out


#: The paired comparisons of a sweep: (title, first, second, metrics).
COMPARISONS = (
    ("collidability minus min_distance", "collidability", "min_distance",
     ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral", "min_clearance_m",
      "max_tracking_error_m", "mean_manipulability", "min_manipulability")),
    ("with the safety filter on, collidability+safety minus min_distance+safety", "collidability+safety",
     "min_distance+safety", ("mean_safety_intervention_nm", "safety_active_steps", "peak_torque_inf_norm_nm",
                             "mean_torque_inf_norm_nm", "max_tracking_error_m", "mean_manipulability")),
)


def _comparisons(rows: list[dict], measures: list[str]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for title, a, b, keys in COMPARISONS:
        if a in measures and b in measures:
            out[title] = {key: paired(rows, a, b, key) for key in keys}
    return out


def _fmt(value, spec: str) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def write_report(out_dir: Path, rows: list[dict], measures: list[str], base: ExperimentConfig, n_scenes: int,
                 seed: int) -> None:
    """``report.md`` (+ ``summary.json`` and PNG distributions) for a sweep: per measure over all
    scenes, then per family and controller (the failure taxonomy), then paired differences."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = {f: i for i, f in enumerate(FAMILIES)}
    families = sorted({r.get("family") or "collision_course" for r in rows}, key=lambda f: order.get(f, 99))
    for r in rows:
        r.setdefault("family", "collision_course")
    summary = summarise(rows, measures)
    by_family = {f: family_summary([r for r in rows if r["family"] == f], measures) for f in families}
    comparisons = _comparisons(rows, measures)
    comparisons_by_family = {f: _comparisons([r for r in rows if r["family"] == f], measures) for f in families} \
        if len(families) > 1 else {}
    first = COMPARISONS[0][0]
    safety_title = COMPARISONS[1][0]
    (out_dir / "summary.json").write_text(json.dumps({
        "summary": summary, "paired": comparisons.get(first, {}), "paired_with_safety": comparisons.get(safety_title, {}),
        "families": families, "by_family": by_family, "paired_by_family": comparisons_by_family}, indent=1))
    plots = []
    for key, label in (("min_clearance_m", "min clearance [m]"), ("mean_torque_inf_norm_nm", "mean ||tau||inf [N m]"),
                       ("nullspace_torque_integral", "int ||tau_N|| dt [N m s]"),
                       ("max_tracking_error_m", "max tracking error [m]")):
        fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(measures)), 3.5))
        data = [_column(rows, m, key) for m in measures]
        ax.boxplot([d[np.isfinite(d)] for d in data], tick_labels=measures)
        ax.set_ylabel(label)
        ax.set_title(f"{base.name}: {label}", fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        if key == "min_clearance_m":
            ax.axhline(0, color="red", lw=0.8)
        fig.tight_layout()
        name = f"sweep_{key}.png"
        fig.savefig(out_dir / name, dpi=100)
        plt.close(fig)
        plots.append(name)
    if len(families) > 1:
        plots += _family_plots(out_dir, base.name, rows, families, measures, by_family, plt)
    lines = [f"# Sweep: {base.name}", "",
             f"{n_scenes} scenes{' per family' if len(families) > 1 else ''}, seed {seed}, "
             f"{'families ' + ', '.join(families) + ', ' if families != ['collision_course'] else ''}"
             f"measures {', '.join(measures)}.",
             f"Regenerate: `collidability sweep {_shown_path(base.source)} --scenes {n_scenes} --seed {seed} "
             + "".join(f"--family {f} " for f in families if families != ["collision_course"])
             + f"--controllers {','.join(measures)} --out {_shown_path(out_dir)}` (add `--report-only` to rebuild "
             "this page from `results.csv` alone)", "",
             "| measure | runs | failed | collision rate | clearance median [m] | clearance p5 [m] | "
             "peak ||tau||inf median | mean ||tau||inf median | int ||tau_N|| median | max track err median [m] | "
             "saturated steps | infeasible steps |", "|---|" + "---|" * 11]
    for m in measures:
        s = summary[m]
        lines.append(f"| {m} | {s['runs']} | {s['failed']} | {s['collision_rate']:.3f} | {s['clearance_median_m']:.4f} | "
                     f"{s['clearance_p05_m']:.4f} | {s['peak_torque_median_nm']:.3g} | {s['mean_torque_median_nm']:.3g} | "
                     f"{s['nullspace_integral_median']:.3g} | {s['max_tracking_error_median_m']:.2e} | "
                     f"{s['saturated_steps_total']} | {s['infeasible_steps_total']} |")
    lines += ["", "By family and controller. Collision rate over every finished run and over the scenes the escape "
              "check could avoid (their count in brackets); stuck: no collision, yet the tracking error is above "
              "1 cm for over 0.5 s after the path ends; limit violations: runs with any joint over its URDF speed "
              "or position limit, or any torque over its bound (speed / position / torque).", "",
              "| family | controller | runs | failed (diverged) | collision rate | avoidable: collision rate | "
              "stuck rate | peak ||tau||inf median | mean ||tau||inf median | intervention median [N m] | "
              "max track err median [m] | mean manipulability median | limit violations (speed / position / torque) |",
              "|---|" + "---|" * 12]
    for f in families:
        for m in measures:
            s = by_family[f][m]
            lines.append(
                f"| {f} | {m} | {s['runs']} | {s['failed']} ({s['diverged']}) | {_fmt(s['collision_rate'], '.3f')} | "
                f"{_fmt(s['collision_rate_avoidable'], '.3f')} ({s['avoidable_scenes']}) | {_fmt(s['stuck_rate'], '.3f')} | "
                f"{_fmt(s['peak_torque_median_nm'], '.3g')} | {_fmt(s['mean_torque_median_nm'], '.3g')} | "
                f"{_fmt(s['intervention_median_nm'], '.3g')} | {_fmt(s['max_tracking_error_median_m'], '.2e')} | "
                f"{_fmt(s['mean_manipulability_median'], '.3g')} | {s['limit_violation_runs']} "
                f"({s['speed_violation_runs']} / {s['position_violation_runs']} / {s['torque_violation_runs']}) |")
    sections = [(None, comparisons)] + list(comparisons_by_family.items())
    for family, tables in sections:
        for title, table in tables.items():
            where = f"{family} scenes, " if family else ""
            lines += ["", f"Paired per-scene differences, {where}{title} (mean, 95 % BCa bootstrap CI, and the share "
                      f"of scenes where the first is lower, ties within a relative {TIE_RTOL:g}, or is higher):", "",
                      "| metric | scenes | mean difference | 95 % CI | lower / tie / higher |", "|---|---|---|---|---|"]
            for key, c in table.items():
                lines.append(f"| {key} | {c['n']} | {_fmt(c['mean'], '.4g')} | [{_fmt(c['ci95'][0], '.4g')}, "
                             f"{_fmt(c['ci95'][1], '.4g')}] | {shares(c) if c['n'] else 'n/a'} |")
    lines += [""] + [f"![{p}]({p})" for p in plots]
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines += ["", "Failed runs:", ""] + [f"- {r['family']} scene {r['scene']} {r['measure']}: {r['error'][:200]}"
                                             for r in failed]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")


def _family_plots(out_dir: Path, name: str, rows, families, measures, by_family, plt) -> list[str]:
    """Collision rate by family and controller (all scenes and avoidable ones), and clearance
    distributions per family."""
    width = 0.8 / len(measures)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    for ax, key, title in ((axes[0], "collision_rate", "all scenes"),
                           (axes[1], "collision_rate_avoidable", "avoidable scenes")):
        for i, m in enumerate(measures):
            values = [by_family[f][m][key] for f in families]
            ax.bar(np.arange(len(families)) + (i - (len(measures) - 1) / 2) * width, values, width, label=m)
        ax.set_xticks(np.arange(len(families)), families, fontsize=8)
        ax.set_title(f"{name}: collision rate, {title}", fontsize=9)
    axes[0].set_ylabel("collision rate")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "collision_rate_by_family.png", dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(families), figsize=(3.2 * len(families), 3.8), sharey=True, squeeze=False)
    for ax, f in zip(axes[0], families):
        data = [np.array([r["min_clearance_m"] for r in rows if r["family"] == f and r["measure"] == m
                          and r.get("min_clearance_m") is not None], dtype=float) for m in measures]
        ax.boxplot([d[np.isfinite(d)] for d in data], tick_labels=measures)
        ax.axhline(0, color="red", lw=0.8)
        ax.set_title(f, fontsize=9)
        ax.tick_params(axis="x", labelsize=6, rotation=60)
    axes[0][0].set_ylabel("min clearance [m]")
    fig.tight_layout()
    fig.savefig(out_dir / "clearance_by_family.png", dpi=100)
    plt.close(fig)
    return ["collision_rate_by_family.png", "clearance_by_family.png"]
