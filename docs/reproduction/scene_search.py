"""Seeded search over a family of obstacle scenes for the paper's experiment.

The paper gives neither the obstacles' sizes nor their paths. This script draws candidate
scenes from one simple family around ``configs/choi_kim_4link.yaml`` and runs each under
collidability, min_distance and none (RK4 at dt = 2 ms, to keep the search short):

- ``sphere_a`` is on a collision course: it aims at a point on link 3 (fraction ``u`` of its
  length) of the no-avoidance motion at time ``t_hit``, moving horizontally from a random
  heading at ``speed``;
- ``sphere_b`` is a near miss: it is aimed like ``sphere_a`` but at link 2, offset sideways
  by ``miss`` beyond contact, so it passes close without a predicted collision.

Every candidate and its metrics go to ``scene_search.json``. A scene is *admissible* when the
no-avoidance run collides and neither measure does. The summary counts, over all candidates
that ran, collisions and saturation (peak ||tau||inf at the bound) under each measure, and
how the two measures' peak, mean ||tau||inf and null-space integral compare. It is a check of
how much the bundled scenes' outcome depends on the obstacle paths; the bundled configs were
placed by hand, not drawn here. Run from the repository root:

    python docs/reproduction/scene_search.py --candidates 48 --seed 7
    python docs/reproduction/scene_search.py --summarise   # the summary of the saved file only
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
        "nullspace_torque_integral", "infeasible_steps", "max_tracking_error_m", "error")


def joint_positions_along_path(base: dict, times: np.ndarray) -> np.ndarray:
    """(T, njoints, 3) joint origins of the no-avoidance motion, world frame."""
    experiment = build_experiment(config_from_dict(copy.deepcopy(base)), measure="none", duration=float(times[-1]))
    log = experiment.simulator.run(experiment.q0, experiment.v0, float(times[-1]))
    model, data = experiment.robot.model, experiment.robot.model.createData()
    out = []
    for t in times:
        q = log.q[min(np.searchsorted(log.t, t), len(log.t) - 1)]
        pin.forwardKinematics(model, data, q)
        out.append([data.oMi[j].translation.copy() for j in range(1, model.njoints)])
    return np.array(out)


def aimed_sphere(name, radius, start_to_hit_s, target, link_axis_w, speed, rng, miss=0.0, link_radius=0.1):
    """A uniform sphere that passes ``target`` (world) at ``t_hit``, horizontally, from a random heading."""
    heading = rng.uniform(0.0, 2.0 * np.pi)
    direction = np.array([np.cos(heading), np.sin(heading), 0.0])
    side = np.cross(direction, [0.0, 0.0, 1.0])
    target = target + side * (miss + radius + link_radius) * (miss > 0)
    start = target - direction * speed * start_to_hit_s
    return {"name": name, "radius": radius,
            "motion": {"type": "uniform", "start": np.round(start, 3).tolist(),
                       "velocity": np.round(direction * speed, 3).tolist()}}


def draw(base: dict, joints: np.ndarray, times: np.ndarray, rng: np.random.Generator) -> dict:
    config = copy.deepcopy(base)
    config["simulation"]["dt"] = 0.002
    spheres = []
    for name, link, miss in (("sphere_a", 2, 0.0), ("sphere_b", 1, rng.uniform(0.05, 0.2))):
        t_hit = rng.uniform(0.6, 1.4)
        k = int(np.argmin(np.abs(times - t_hit)))
        p0, p1 = joints[k, link], joints[k, link + 1]
        u = rng.uniform(0.3, 0.7)
        speed = rng.uniform(0.3, 0.6)
        spheres.append(aimed_sphere(name, 0.2, t_hit, p0 + u * (p1 - p0), (p1 - p0) / np.linalg.norm(p1 - p0),
                                    speed, rng, miss=miss))
        spheres[-1]["_draw"] = {"t_hit": round(t_hit, 3), "u": round(u, 3), "speed": round(speed, 3),
                                "miss": round(miss, 3)}
    config["obstacles"] = spheres
    return config


def run_candidate(config: dict) -> dict:
    clean = copy.deepcopy(config)
    for sphere in clean["obstacles"]:
        sphere.pop("_draw", None)
    out = {}
    for measure in MEASURES:
        try:
            metrics = run_experiment(config_from_dict(clean), None, measure=measure, plots=False, playback=False).metrics
            out[measure] = {k: metrics.get(k) for k in KEYS}
        except Exception as exc:  # a start in collision, etc.: record and go on
            out[measure] = {"error": str(exc).splitlines()[0]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=24)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("scene_search.json"))
    parser.add_argument("--summarise", action="store_true", help="only summarise the saved --out file")
    args = parser.parse_args()
    if args.summarise:
        saved = json.loads(args.out.read_text())
        print(json.dumps(summarise(saved["rows"]), indent=1))
        return
    base = yaml.safe_load(default_config_path().read_text())
    times = np.linspace(0.0, 2.0, 41)
    joints = joint_positions_along_path(base, times)
    rng = np.random.default_rng(args.seed)
    candidates = [draw(base, joints, times, rng) for _ in range(args.candidates)]
    with Pool(2) as pool:
        results = pool.map(run_candidate, candidates)
    rows = []
    for i, (config, result) in enumerate(zip(candidates, results)):
        ok = all("collided" in result[m] and result[m]["error"] is None for m in MEASURES)
        admissible = ok and result["none"]["collided"] and not result["collidability"]["collided"] \
            and not result["min_distance"]["collided"]
        rows.append({"candidate": i, "admissible": bool(admissible), "obstacles": config["obstacles"], "metrics": result})
        c, d = result["collidability"], result["min_distance"]
        print(f"{i:2d} admissible={admissible!s:5s} " + "  ".join(
            f"{m}: coll={r.get('collided')} peak={r.get('peak_torque_inf_norm_nm', float('nan')):.0f} "
            f"mean={r.get('mean_torque_inf_norm_nm', float('nan')):.1f}" for m, r in (("C", c), ("D", d))
            if "collided" in r))
    summary = summarise(rows)
    print(json.dumps(summary, indent=1))
    args.out.write_text(json.dumps({"seed": args.seed, "summary": summary, "rows": rows}, indent=1))


def summarise(rows: list[dict]) -> dict:
    """Counts over the candidates whose three runs all completed."""
    ran = [r["metrics"] for r in rows if all(r["metrics"][m].get("error") is None and "collided" in r["metrics"][m]
                                               for m in MEASURES)]

    def count(pred) -> int:
        return sum(bool(pred(m)) for m in ran)

    c, d = "collidability", "min_distance"
    adm = [r["metrics"] for r in rows if r["admissible"]]
    return {
        "candidates": len(rows), "ran": len(ran), "admissible": len(adm),
        "collided": {m: count(lambda x, m=m: x[m]["collided"]) for m in MEASURES},
        "saturated_peak": {m: count(lambda x, m=m: x[m]["peak_torque_inf_norm_nm"] >= 300 - 1e-6) for m in (c, d)},
        "collidability_lower": {k: count(lambda x, k=k: x[c][k] < x[d][k] - 1e-6) for k in
                                ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral")},
        "admissible_peak_tie": sum(abs(x[c]["peak_torque_inf_norm_nm"] - x[d]["peak_torque_inf_norm_nm"]) < 1e-6
                                   for x in adm),
    }

if __name__ == "__main__":
    main()
