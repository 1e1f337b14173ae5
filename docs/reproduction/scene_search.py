"""Seeded searches over obstacle scenes for the paper's experiment.

The paper gives neither the obstacles' sizes nor their paths. This script draws candidate
scenes around ``configs/choi_kim_4link.yaml`` (same arm, start pose, path, gains and measure
parameters; only the two spheres change) and runs each under collidability, min_distance and
none, RK4 at dt = 2 ms to keep the search short. Two families:

``head_on`` (seed 7 in docs/reproduction.md): fast crossings during the motion.
    ``sphere_a`` (radius 0.2 m) aims at a point of link 3 (fraction ``u`` in [0.3, 0.7] of its
    length) of the no-avoidance motion at ``t_hit`` in [0.6, 1.4] s, moving horizontally from a
    random heading at 0.3-0.6 m/s; ``sphere_b`` is aimed the same way at link 2 but offset
    sideways by ``0.2 + 0.1 + miss``, ``miss`` in [0.05, 0.2] m, a near miss.
``mixed`` (seed 12): one collision course and one near miss, anywhere on the arm.
    Both spheres have radius 0.2 m and move in a random 3-D direction (elevation within
    +-0.6 rad). ``sphere_a`` aims at a point of link 2, 3 or 4 (``u`` in [0.2, 0.9]) of the
    no-avoidance motion at ``t_hit`` in [1, 3] s (the path ends at 2 s) at 0.15-0.35 m/s.
    ``sphere_b`` aims the same way at ``t_hit`` in [0.6, 2] s at 0.2-0.5 m/s, offset from the
    aim point in a random direction perpendicular to its motion by ``0.2 + 0.12 + miss``,
    ``miss`` in [0.03, 0.15] m.

A candidate whose start puts a sphere inside a link is refused by the start check and counted.
Every candidate and its metrics go to ``scene_search_<family>.json``, with a summary of the
candidates whose three runs completed:

- ``none_collided``: the no-avoidance run collides (avoidance is needed);
- ``avoided``: per measure, of those, the runs without a collision;
- ``both_avoid``: of those, the scenes that neither measure collides in;
- ``both_avoid_and_obstacles_left``: of ``both_avoid``, those whose closest approach is over
  by t = 6 s under both measures (final clearance at least 0.1 m above the minimum), so that
  the two runs are complete comparisons;
- ``collidability_lower``: of those, how often collidability's peak ||tau||inf, mean
  ||tau||inf and null-space integral are each below min_distance's, and all three at once;
- ``all_claims``: the ``both_avoid_and_obstacles_left`` candidates where, in addition, all three
  torque quantities are lower with collidability, neither measure violates the torque bound
  and both final tracking errors are below 1e-6 m: every claim of the paper's Section 4 holds.

Run from the repository root (about 1 and 4 minutes on 2 cores):

    python docs/reproduction/scene_search.py --family head_on --candidates 48 --seed 7
    python docs/reproduction/scene_search.py --family mixed --candidates 200 --seed 12
    python docs/reproduction/scene_search.py --family mixed --summarise   # the saved file's summary
"""

from __future__ import annotations

import argparse
import copy
import json
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from collidability.experiment.config import config_from_dict, default_config_path
from collidability.experiment.run import build_experiment, run_experiment

MEASURES = ("collidability", "min_distance", "none")
KEYS = ("collided", "min_clearance_m", "peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm",
        "nullspace_torque_integral", "infeasible_steps", "saturated_steps", "max_tracking_error_m",
        "final_tracking_error_m", "torque_bound_violations", "error")
TORQUE_KEYS = ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral")
RADIUS = 0.2  # [m], both spheres, as in the bundled scenes
DT = 0.002  # [s]
LEFT_MARGIN = 0.1  # [m], see obstacles_left


def link_points_along_path(base: dict, times: np.ndarray) -> np.ndarray:
    """(T, 4, 3): joints 2-4 and the end-effector of the no-avoidance motion (world frame), so
    that link ``l`` (2-4) runs from column ``l - 2`` to column ``l - 1``."""
    experiment = build_experiment(config_from_dict(copy.deepcopy(base)), measure="none", duration=float(times[-1]))
    log = experiment.simulator.run(experiment.q0, experiment.v0, float(times[-1]))
    robot = experiment.robot
    model, data = robot.model, robot.model.createData()
    out = []
    for t in times:
        q = log.q[min(np.searchsorted(log.t, t), len(log.t) - 1)]
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, robot.end_effector_id)
        out.append([data.oMi[j].translation.copy() for j in range(2, model.njoints)]
                   + [data.oMf[robot.end_effector_id].translation.copy()])
    return np.array(out)


def aimed_sphere(name: str, points: np.ndarray, times: np.ndarray, rng: np.random.Generator, *, links, u_range,
                 t_range, speed_range, elevation: float, miss_range=None, offset=0.0) -> dict:
    """A uniform sphere through a point of the no-avoidance motion at a random time (module doc).

    With ``miss_range`` it passes ``offset + miss`` beside that point instead (a near miss).
    """
    t_hit = rng.uniform(*t_range)
    k = int(np.argmin(np.abs(times - t_hit)))
    link = int(rng.choice(links))
    u = rng.uniform(*u_range)
    p0, p1 = points[k, link - 2], points[k, link - 1]
    target = p0 + u * (p1 - p0)
    speed = rng.uniform(*speed_range)
    heading, tilt = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(-elevation, elevation) if elevation else 0.0
    direction = np.array([np.cos(heading) * np.cos(tilt), np.sin(heading) * np.cos(tilt), np.sin(tilt)])
    miss = 0.0
    if miss_range is not None:
        miss = rng.uniform(*miss_range)
        if elevation:  # any direction perpendicular to the motion
            side = np.cross(direction, rng.normal(size=3))
        else:  # horizontal, to the right of the heading
            side = np.cross(direction, [0.0, 0.0, 1.0])
        target = target + side / np.linalg.norm(side) * (offset + miss)
    start = target - direction * speed * t_hit
    return {"name": name, "radius": RADIUS,
            "motion": {"type": "uniform", "start": np.round(start, 3).tolist(),
                       "velocity": np.round(direction * speed, 3).tolist()},
            "_draw": {"link": link, "t_hit": round(t_hit, 3), "u": round(u, 3), "speed": round(speed, 3),
                      "miss": round(miss, 3)}}


def draw(family: str, base: dict, points: np.ndarray, times: np.ndarray, rng: np.random.Generator) -> dict:
    config = copy.deepcopy(base)
    config["simulation"]["dt"] = DT
    if family == "head_on":
        config["obstacles"] = [
            aimed_sphere("sphere_a", points, times, rng, links=[3], u_range=(0.3, 0.7), t_range=(0.6, 1.4),
                         speed_range=(0.3, 0.6), elevation=0.0),
            aimed_sphere("sphere_b", points, times, rng, links=[2], u_range=(0.3, 0.7), t_range=(0.6, 1.4),
                         speed_range=(0.3, 0.6), elevation=0.0, miss_range=(0.05, 0.2), offset=RADIUS + 0.1),
        ]
    elif family == "mixed":
        config["obstacles"] = [
            aimed_sphere("sphere_a", points, times, rng, links=[2, 3, 4], u_range=(0.2, 0.9), t_range=(1.0, 3.0),
                         speed_range=(0.15, 0.35), elevation=0.6),
            aimed_sphere("sphere_b", points, times, rng, links=[2, 3, 4], u_range=(0.2, 0.9), t_range=(0.6, 2.0),
                         speed_range=(0.2, 0.5), elevation=0.6, miss_range=(0.03, 0.15), offset=RADIUS + 0.12),
        ]
    else:
        raise SystemExit(f"unknown family {family!r}; valid: head_on, mixed")
    return config


def run_candidate(config: dict) -> dict:
    clean = copy.deepcopy(config)
    for sphere in clean["obstacles"]:
        sphere.pop("_draw", None)
    out = {}
    for measure in MEASURES:
        try:
            result = run_experiment(config_from_dict(clean), None, measure=measure, plots=False, playback=False)
            out[measure] = {k: result.metrics.get(k) for k in KEYS}
            out[measure]["final_clearance_m"] = float(result.clearance["collision"][-1])
        except Exception as exc:  # noqa: BLE001 - a start inside a link, etc.: the same for every measure
            out[measure] = {"error": str(exc).splitlines()[0]}
    return out


def completed(metrics: dict) -> bool:
    return all(metrics[m].get("error") is None and "collided" in metrics[m] for m in MEASURES)


def obstacles_left(run: dict) -> bool:
    """The closest approach is over by the end: the final clearance exceeds the run's minimum by
    ``LEFT_MARGIN`` (so the minimum is not still falling when the simulation stops)."""
    return run["final_clearance_m"] >= run["min_clearance_m"] + LEFT_MARGIN


def all_claims(metrics: dict) -> bool:
    """Every Section 4 claim: no collision under either measure (the no-avoidance run collides),
    all three torque quantities lower with collidability, no bound violation, tracking converged,
    and the obstacles have left by the end under both measures."""
    c, d = metrics["collidability"], metrics["min_distance"]
    return (metrics["none"]["collided"] and not c["collided"] and not d["collided"]
            and obstacles_left(c) and obstacles_left(d)
            and all(c[k] < d[k] - 1e-6 for k in TORQUE_KEYS)
            and c["torque_bound_violations"] == 0 and d["torque_bound_violations"] == 0
            and c["final_tracking_error_m"] < 1e-6 and d["final_tracking_error_m"] < 1e-6)


def summarise(rows: list[dict]) -> dict:
    """The counts of the module doc, over the candidates whose three runs completed."""
    ran = [r for r in rows if completed(r["metrics"])]
    needed = [r["metrics"] for r in ran if r["metrics"]["none"]["collided"]]
    c, d = "collidability", "min_distance"
    both = [m for m in needed if not m[c]["collided"] and not m[d]["collided"]]
    left = [m for m in both if obstacles_left(m[c]) and obstacles_left(m[d])]
    lower = {k: sum(m[c][k] < m[d][k] - 1e-6 for m in left) for k in TORQUE_KEYS}
    lower["all_three"] = sum(all(m[c][k] < m[d][k] - 1e-6 for k in TORQUE_KEYS) for m in left)
    return {
        "candidates": len(rows), "ran": len(ran), "refused_at_start": len(rows) - len(ran),
        "none_collided": len(needed),
        "avoided": {m: sum(not x[m]["collided"] for x in needed) for m in (c, d)},
        "saturated_peak": {m: sum(x[m]["peak_torque_inf_norm_nm"] >= 300 - 1e-6 for x in needed) for m in (c, d)},
        "both_avoid": len(both),
        "both_avoid_and_obstacles_left": len(left),
        "collidability_lower": lower,
        "all_claims": [r["candidate"] for r in ran if all_claims(r["metrics"])],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", choices=("head_on", "mixed"), default="mixed")
    parser.add_argument("--candidates", type=int, default=48)
    parser.add_argument("--seed", type=int, default=12)
    parser.add_argument("--out", type=Path, help="default: scene_search_<family>.json beside this script")
    parser.add_argument("--summarise", action="store_true", help="only summarise the saved --out file")
    args = parser.parse_args()
    out = args.out or Path(__file__).with_name(f"scene_search_{args.family}.json")
    if args.summarise:
        print(json.dumps(summarise(json.loads(out.read_text())["rows"]), indent=1))
        return
    base = yaml.safe_load(default_config_path().read_text())
    times = np.linspace(0.0, 3.0, 61)
    points = link_points_along_path(base, times)
    rng = np.random.default_rng(args.seed)
    candidates = [draw(args.family, base, points, times, rng) for _ in range(args.candidates)]
    with Pool(2) as pool:
        results = pool.map(run_candidate, candidates, chunksize=1)
    rows = []
    for i, (config, result) in enumerate(zip(candidates, results)):
        rows.append({"candidate": i, "obstacles": config["obstacles"], "metrics": result})
        if completed(result):
            print(f"{i:3d} " + "  ".join(
                f"{m[:4]}: coll={result[m]['collided']!s:5s} peak={result[m]['peak_torque_inf_norm_nm']:5.1f} "
                f"mean={result[m]['mean_torque_inf_norm_nm']:5.1f}" for m in MEASURES)
                + ("  all claims" if all_claims(result) else ""))
    summary = summarise(rows)
    print(json.dumps(summary, indent=1))
    out.write_text(json.dumps({"family": args.family, "seed": args.seed, "dt": DT, "summary": summary, "rows": rows},
                              indent=1))


if __name__ == "__main__":
    main()
