"""Scenario sweeps: randomised scenes from a base config, run in parallel, aggregated.

Runs go through any ``concurrent.futures.Executor``: a local process pool, or a Dask
distributed cluster through ``Client.get_executor()``, with no Dask-specific sweep code.
Each (scene, measure) run writes ``runs/<scene>_<measure>.json``; a re-run skips the runs
already there, so an interrupted sweep resumes. Tables leave out wall-clock columns, so
the same seed gives identical tables.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import csv
import hashlib
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError
from .config import ExperimentConfig, config_from_dict

TABLE_COLUMNS = [
    "family", "scene", "measure", "robot", "collided", "hit_link", "avoidable", "stuck", "diverged",
    "min_clearance_m", "min_clearance_ellipsoid_m",
    "peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral", "max_tracking_error_m",
    "rms_tracking_error_m", "final_tracking_error_m", "torque_bound_violations", "saturated_steps",
    "infeasible_steps", "damped_steps", "penetration_steps", "speed_limited_steps", "max_joint_speed_over_limit",
    "min_self_clearance_m", "joint_limit_events", "safety_active_steps", "safety_infeasible_steps",
    "max_safety_slack", "mean_safety_intervention_nm", "speed_violation_steps", "mean_manipulability",
    "min_manipulability", "lookahead_backup_steps", "lookahead_switches", "lookahead_checks", "steps", "error",
]
BOOL_COLUMNS = ("collided", "avoidable", "stuck", "diverged")


@dataclass
class SceneDraw:
    """One randomised scene and the draws rejected before it (with reasons)."""

    index: int
    config: dict
    rejected: list[str]
    family: str = "collision_course"


def _reach(robot, rng: np.random.Generator, samples: int = 300) -> float:
    data = robot.model.createData()
    base = None
    best = 0.0
    for _ in range(samples):  # seeded numpy draws: pin.randomConfiguration is not seedable from Python
        q = _random_q(robot, rng)
        pin.forwardKinematics(robot.model, data, q)
        pin.updateFramePlacement(robot.model, data, robot.end_effector_id)
        base = data.oMi[1].translation if base is None else base
        best = max(best, float(np.linalg.norm(data.oMf[robot.end_effector_id].translation - base)))
    return best


def _random_q(robot, rng: np.random.Generator) -> np.ndarray:
    lo = np.clip(robot.model.lowerPositionLimit, -2.8, 2.8)
    hi = np.clip(robot.model.upperPositionLimit, -2.8, 2.8)
    if robot.nq != robot.nv:
        return pin.integrate(robot.model, robot.neutral(), rng.uniform(-2.8, 2.8, robot.nv))
    return rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))


def _kinematic_pass(robot, state_cls, q0, displacement, duration, threshold, steps: int = 60):
    """Follow the straight min-jerk path kinematically (J^+ with feedback); None if out of reach.

    Returns the joint path (steps + 1, nq) on success.
    """
    from ..control.trajectories import MinimumJerkLine

    state = state_cls(robot).update(q0, np.zeros(robot.nv))
    line = MinimumJerkLine(state.ee_position.copy(), displacement, duration)
    dt = duration / steps
    q = q0.copy()
    path = [q.copy()]
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    for k in range(steps):
        target = line.sample((k + 1) * dt)
        state.update(q, np.zeros(robot.nv))
        err = target.position - state.ee_position
        q = pin.integrate(robot.model, q, state.J_pinv @ (target.velocity[: robot.task_dim] * dt
                                                          + err[: robot.task_dim]))
        state.update(q, np.zeros(robot.nv))
        if state.manipulability < 3 * threshold:
            return None, "path passes near a singularity"
        if robot.nq == robot.nv and (np.any(q < lo) or np.any(q > hi)):
            return None, "path leaves the joint limits"
        path.append(q.copy())
    final = line.sample(duration).position - state.ee_position
    if np.linalg.norm(final[: robot.task_dim]) > 1e-3:
        return None, "path end is out of reach"
    return np.array(path), None


#: Scene families (``--family``), in a fixed order that seeds each family's own draws.
FAMILIES = ("collision_course", "near_miss", "crossing", "static_clutter", "hand")


def _support(ellipsoid_world_rotation: np.ndarray, radii: np.ndarray, direction: np.ndarray) -> float:
    """The ellipsoid's extent from its centre along the unit ``direction``: ``sqrt(u^T R D^2 R^T u)``."""
    local = ellipsoid_world_rotation.T @ direction
    return float(np.sqrt(np.sum((radii * local) ** 2)))


def _unit(rng: np.random.Generator) -> np.ndarray:
    u = rng.normal(size=3)
    return u / np.linalg.norm(u)


def _perpendicular(rng: np.random.Generator, axis: np.ndarray) -> np.ndarray:
    u = rng.normal(size=3)
    u -= axis * (u @ axis)
    return u / np.linalg.norm(u)


def _uniform_obstacle(name: str, radius: float, start: np.ndarray, velocity: np.ndarray) -> dict:
    return {"name": name, "radius": float(radius),
            "motion": {"type": "uniform", "start": [float(x) for x in start], "velocity": [float(x) for x in velocity]}}


def _draw_obstacles(family: str, rng: np.random.Generator, robot, ellipsoids, state, path: np.ndarray,
                    duration: float, reach: float, n_obstacles: int) -> list[dict]:
    """The obstacles of one scene of ``family`` along the joint ``path`` (see :func:`generate_scenes`)."""
    links = robot.moving_links
    obstacles: list[dict] = []

    def link_point(k: int, link) -> tuple[np.ndarray, np.ndarray]:
        state.update(path[k], np.zeros(robot.nv))
        placement = state.link_placement(link.name)
        ellipsoid = ellipsoids[link.name]
        return placement.act(ellipsoid.center), placement.rotation @ ellipsoid.rotation

    if family == "static_clutter":
        for j in range(int(rng.integers(3, 9))):
            k = int(rng.integers(len(path)))
            link = links[rng.integers(len(links))]
            center, rotation = link_point(k, link)
            radius = rng.uniform(0.04, 0.08) * reach
            u = _unit(rng)
            gap = rng.uniform(0.5, 2.0) * radius
            position = center + u * (_support(rotation, ellipsoids[link.name].radii, u) + radius + gap)
            obstacles.append({"name": f"obstacle{j + 1}", "radius": float(radius),
                              "motion": {"type": "static", "position": [float(x) for x in position]}})
        return obstacles
    for j in range(n_obstacles):
        frac = rng.uniform(0.2, 0.9)
        k = int(round(frac * (len(path) - 1)))
        link = links[-1] if family == "hand" else links[rng.integers(len(links))]
        if family == "hand":
            rng.integers(len(links))  # keep the draw count of collision_course
        target, rotation = link_point(k, link)
        speed = rng.uniform(0.1, 0.2) * reach
        heading = rng.normal(size=3)
        heading /= np.linalg.norm(heading)
        radius = rng.uniform(0.04, 0.08) * reach
        if family == "near_miss":  # closest approach 1-3 radii off the link's surface
            side = _perpendicular(rng, heading)
            miss = rng.uniform(1.0, 3.0) * radius
            target = target + side * (_support(rotation, ellipsoids[link.name].radii, side) + radius + miss)
        elif family == "crossing":  # a line through the workspace at a random offset from the link
            target = target + _perpendicular(rng, heading) * rng.uniform(0.0, 0.25) * reach
        t_cross = frac * duration
        obstacles.append(_uniform_obstacle(f"obstacle{j + 1}", radius, target - heading * speed * t_cross,
                                           heading * speed))
    return obstacles


def _clear_of_the_path(robot, ellipsoids, state, path: np.ndarray, obstacles, duration: float,
                       rest: float) -> float:
    """The smallest ellipsoid-sphere distance [m] of every link with geometry, the fixed base
    included, along the kinematic ``path`` (then at rest for ``rest`` s), the arm as the
    no-avoidance run would move it. The ellipsoids bound the links, so the real clearance is at
    least this."""
    from ..measures.base import SceneSample
    from ..measures.min_distance import MinDistanceMeasure

    measure = MinDistanceMeasure(robot, ellipsoids, links=robot.link_names, geometry="ellipsoid")
    times = np.concatenate([np.linspace(0.0, duration, len(path)), duration + np.linspace(0.1, rest, 10)])
    closest = np.inf
    for n, t in enumerate(times):
        q = path[min(n, len(path) - 1)]
        state.update(q, np.zeros(robot.nv))
        positions, velocities = obstacles.sample(float(t))
        scene = SceneSample.trusted(float(t), positions, velocities, obstacles.radii, np.zeros(robot.task_dim))
        closest = min(closest, float(measure.compute_distances(state, scene).min()))
    return closest


def generate_scenes(base: ExperimentConfig, n_scenes: int, seed: int, max_tries: int = 200,
                    log: Callable[[str], None] | None = None, family: str = "collision_course") -> list[SceneDraw]:
    """``n_scenes`` randomised variants of ``base`` (same robot, controller and dt) of one family.

    Per scene: a random non-singular start pose; a straight minimum-jerk path of random
    direction and length (15-35 % of the arm's reach) over the base trajectory's duration,
    checked reachable by a kinematic pass; and obstacles by ``family``:

    - ``collision_course``: as many spheres as the base config has (at least 2), each aimed at a
      random link's ellipsoid centre at a random time in [0.2, 0.9] of the path, from a random
      direction, at 0.1-0.2 reach/s, with a radius of 4-8 % of reach. Its draws are seeded by
      ``seed`` alone, as before families existed, so a seed gives the same scenes.
    - ``near_miss``: the same draw, each sphere's line shifted sideways so that its closest
      approach is 1-3 radii off the link's surface; a draw where the no-avoidance motion
      (the kinematic path) comes within one radius of any link, the fixed base included, is
      drawn again.
    - ``crossing``: the same draw, each line shifted sideways by 0-25 % of reach: some hit, most pass.
    - ``static_clutter``: 3-8 static spheres beside the swept arm, 0.5-2 radii off a random link
      at a random point of the path.
    - ``hand``: the collision-course draw with every sphere aimed at the last moving link.

    The other families' draws are seeded by ``(seed, family's index in FAMILIES)``. A draw whose
    start pose is singular or in collision, or whose path is out of reach, is drawn again and logged.
    """
    from ..geometry.fitting import fit_link_ellipsoids
    from ..obstacles import ObstacleSet
    from ..state import RobotState
    from .config import ObstacleConfig
    from .run import build_obstacle_set, build_robot, check_start

    def draw_state(robot_) -> RobotState:
        # Pinocchio's own calls, not the compiled state update: the draws then do not depend on
        # the backend's round-off, so a seed gives the same scenes bit for bit (and a resumed
        # study finds its stored runs)
        return RobotState(robot_, backend="python")

    if family not in FAMILIES:
        raise CollidabilityError(f"unknown scene family {family!r}; valid choices: {', '.join(FAMILIES)}")
    rng = np.random.default_rng(seed if family == "collision_course" else [seed, FAMILIES.index(family)])
    robot = build_robot(base)
    ellipsoids = fit_link_ellipsoids(robot, base.ellipsoids.method)
    reach = _reach(robot, np.random.default_rng(seed))
    duration = getattr(base.task.trajectory, "duration", 2.0)
    threshold = max(base.controller.damping.threshold, 1e-6)
    n_obstacles = max(2, len(base.obstacles))
    base_dict = base.model_dump(mode="json")
    scenes = []
    for index in range(n_scenes):
        rejected: list[str] = []
        for _ in range(max_tries):
            q0 = _random_q(robot, rng)
            state = draw_state(robot).update(q0, np.zeros(robot.nv))
            if state.manipulability < 3 * threshold:
                rejected.append("start pose near a singularity")
                continue
            direction = rng.normal(size=3)
            if robot.task.kind == "position_xy":
                direction[2] = 0.0
            direction /= np.linalg.norm(direction)
            displacement = direction * rng.uniform(0.15, 0.35) * reach
            path, why = _kinematic_pass(robot, draw_state, q0, displacement, duration, threshold)
            if path is None:
                rejected.append(why)
                continue
            obstacles = _draw_obstacles(family, rng, robot, ellipsoids, state, path, duration, reach, n_obstacles)
            oset: ObstacleSet = build_obstacle_set([ObstacleConfig.model_validate(o) for o in obstacles])
            state.update(q0, np.zeros(robot.nv))
            try:
                check_start(robot, ellipsoids, oset, state)
            except CollidabilityError as exc:
                rejected.append(f"start in collision ({exc})")
                continue
            if family == "near_miss":
                closest = _clear_of_the_path(robot, ellipsoids, state, path, oset, duration, 1.0)
                if closest < float(oset.radii.min()):
                    rejected.append(f"near miss comes within one radius of a link ({closest:.3f} m)")
                    continue
            cfg = copy.deepcopy(base_dict)
            cfg["name"] = f"{base.name}_{family}{index:04d}" if family != "collision_course" \
                else f"{base.name}_scene{index:04d}"
            cfg["robot"]["initial_q"] = [float(x) for x in q0]
            cfg["robot"]["initial_dq"] = None
            cfg["task"]["trajectory"] = {"type": "minimum_jerk", "displacement": [float(x) for x in displacement],
                                         "duration": float(duration), "start": None}
            cfg["obstacles"] = obstacles
            cfg["simulation"]["duration"] = float(duration + 1.0)
            cfg["outputs"] = {**cfg["outputs"], "plots": False, "playback": False}
            scenes.append(SceneDraw(index, cfg, rejected, family))
            if log is not None:
                for reason in rejected:
                    log(f"{family} scene {index}: redrawn: {reason}")
            break
        else:
            raise CollidabilityError(f"could not draw {family} scene {index} in {max_tries} tries: last reasons "
                                     f"{rejected[-3:]}")
    return scenes


def run_one(scene_index: int, config: dict, measure: str, source: str | None,
            family: str = "collision_course") -> dict:
    """One (scene, measure) run; never raises: failures come back as a row with ``error``.

    ``measure`` is a variant name (``collidability``, ``collidability+safety``, ``escape``, ...; see
    :class:`collidability.experiment.run.Variant`); a plain name runs the paper's law alone.
    """
    from .run import run_variant

    row: dict = {"scene": scene_index, "measure": measure, "family": family}
    try:
        cfg = config_from_dict(config, source or f"scene {scene_index}")
        result = run_variant(cfg, measure, None, plots=False, playback=False)
        row.update(result.metrics)
    except Exception as exc:  # a failed run is data; the sweep goes on
        row.update({"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=4)})
        log = getattr(exc, "log", None)
        if log is not None and log.steps:
            row["steps"] = int(log.steps)
    row["scene"] = scene_index
    row["measure"] = measure
    row["family"] = family
    return row


# Bump when a change to the simulation or the metrics changes what a stored run would hold: a
# resume then runs every stored run again instead of mixing old and new results.
METRICS_VERSION = 4  # 4: families, stuck, diverged, manipulability, speed violation steps
INFRASTRUCTURE_RETRIES = 2  # fresh pools for runs lost to a broken pool or a dead worker


# Bump when a change to the safety filter changes what it does: a resume then runs the filtered
# variants (``+safety``, ``+safety_task``, ``escape``) again and keeps the stored runs of the others.
FILTER_VERSION = 3  # 2: priority "safety" lexicographic where rows give way; 3: its QPs hardened
# Bump when a change to the look-ahead supervisor changes what it does: a resume then runs the
# ``+lookahead`` variants again.
LOOKAHEAD_VERSION = 1


def run_key(config: dict, measure: str) -> str:
    """What determines a run: the scene's full config, the variant, :data:`METRICS_VERSION`, for a
    variant with the safety filter :data:`FILTER_VERSION`, and for a ``+lookahead`` one
    :data:`LOOKAHEAD_VERSION` (a SHA-256 of their canonical JSON)."""
    from .run import parse_variant

    what: dict = {"config": _without_later_defaults(config), "measure": measure,
                  "metrics_version": METRICS_VERSION}
    variant = parse_variant(measure)
    if variant.safety:
        what["filter_version"] = FILTER_VERSION
    if variant.lookahead and LOOKAHEAD_VERSION > 1:  # version 1, the first stored runs, adds nothing
        what["lookahead_version"] = LOOKAHEAD_VERSION
    text = json.dumps(what, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _later_defaults() -> dict[tuple[str, ...], object]:
    """Config keys added after the first stored studies, each with its default."""
    from .config import LookaheadConfig

    return {("controller", "safety", "lookahead"): LookaheadConfig().model_dump(),
            ("robot", "locked_q"): None, ("controller", "influence_distance"): None}


def _without_later_defaults(config: dict) -> dict:
    """``config`` without the keys of :func:`_later_defaults` that hold their defaults: a config
    that leaves them alone keeps the run keys it had before they existed."""
    out = config
    for path, default in _later_defaults().items():
        node = config
        for key in path[:-1]:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if not isinstance(node, dict) or path[-1] not in node or node[path[-1]] != default:
            continue
        if out is config:
            out = copy.deepcopy(config)
        parent = out
        for key in path[:-1]:
            parent = parent[key]
        del parent[path[-1]]
    return out


def run_path(runs_dir: Path, index: int, measure: str, family: str = "collision_course") -> Path:
    """``runs/scene0003_<measure>.json`` for the collision-course family (as before families
    existed), ``runs/<family>0003_<measure>.json`` for the others."""
    stem = "scene" if family == "collision_course" else family
    return runs_dir / f"{stem}{index:04d}_{measure}.json"


def write_json_atomically(path: Path, data: dict) -> None:
    """Write to a temporary file beside ``path``, then rename: a crash leaves the old file or
    the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _stale_with_key(path: Path, key: str) -> Path | None:
    """The newest run in ``runs/stale/`` that was stored at ``path`` with ``key``, if any."""
    stale = path.parent / "stale"
    if not stale.is_dir():
        return None
    for candidate in sorted(stale.glob(f"{path.name}.*"), reverse=True):
        try:
            if json.loads(candidate.read_text()).get("key") == key:
                return candidate
        except (ValueError, UnicodeDecodeError, AttributeError, OSError):
            continue
    return None


def stored_run(path: Path, key: str, log: Callable[[str], None],
               warn: Callable[[str], None] | None = None) -> dict | None:
    """The run stored at ``path`` if it is whole and has ``key``; otherwise ``None`` (run it again).

    A file that does not parse is moved aside to ``runs/corrupt/`` and named in ``warn``
    (default: ``log``); one stored for another scene config, variant or metrics version is moved to
    ``runs/stale/``, named in ``log`` and run again. A stale run whose key matches again (a
    sweep back at an earlier config) is moved back and reused.
    """
    warn = warn or log
    if not path.is_file():
        earlier = _stale_with_key(path, key)
        if earlier is None:
            return None
        os.replace(earlier, path)
        log(f"{path}: reused from {earlier} (stored with this run's key)")
    try:
        row = json.loads(path.read_text())
        if not isinstance(row, dict):
            raise ValueError("not a JSON object")
    except (ValueError, UnicodeDecodeError) as exc:
        corrupt = path.parent / "corrupt"
        corrupt.mkdir(exist_ok=True)
        target = corrupt / f"{path.name}.{int(time.time() * 1000)}"
        os.replace(path, target)
        warn(f"{path}: unreadable ({type(exc).__name__}: {exc}); moved to {target}, running it again")
        return None
    if row.get("key") != key:
        stale = path.parent / "stale"
        stale.mkdir(exist_ok=True)
        target = stale / f"{path.name}.{int(time.time() * 1000)}"
        os.replace(path, target)
        earlier = _stale_with_key(path, key)
        if earlier is not None:
            os.replace(earlier, path)
            log(f"{path}: stored for another scene config, variant or metrics version (moved to {target}); "
                f"reused {earlier}, stored with this run's key")
            return json.loads(path.read_text())
        log(f"{path}: stored for another scene config, variant or metrics version (moved to {target}); "
            "running it again")
        return None
    return row


def _watch_parent(parent: int) -> None:
    """Pool worker initializer: exit when the sweep's main process dies, even by SIGKILL."""
    try:  # Linux: the kernel sends SIGKILL to this worker when its parent dies
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass

    def watch() -> None:  # everywhere: poll the parent (a reparented worker sees another ppid)
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def base_config_key(base: ExperimentConfig) -> str:
    """A SHA-256 of the base config's content (its file's path aside)."""
    text = json.dumps(base.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def check_owner(out_dir: Path, base: ExperimentConfig, seed: int) -> None:
    """Refuse to run into a sweep folder that belongs to another sweep (another seed or base
    config), naming the difference: its ``results.csv``, ``report.md`` and ``scenes.json``
    would be replaced. More scenes or other families with the same seed and base are the same
    sweep, grown."""
    path = out_dir / "scenes.json"
    if not path.is_file():
        return
    try:
        stored = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError, OSError):
        return  # unreadable: nothing to protect; it is written anew
    if not isinstance(stored, dict):
        return
    differences = []
    if stored.get("seed") != seed:
        differences.append(f"seed {stored.get('seed')} there, {seed} here")
    if stored.get("base_key") is not None and stored["base_key"] != base_config_key(base):
        differences.append(f"another base config (there: {stored.get('base')}, here: {base.source})")
    elif stored.get("base_key") is None and stored.get("base") != base.source:
        differences.append(f"base config {stored.get('base')} there, {base.source} here")
    if differences:
        raise CollidabilityError(f"{out_dir} holds another sweep ({'; '.join(differences)}); its results would be "
                                 "replaced. Give --out a new folder, or remove that one")


class SweepInterrupted(CollidabilityError):
    """SIGINT or SIGTERM stopped a sweep; every finished run is stored."""


def run_sweep(base: ExperimentConfig, out_dir: Path, n_scenes: int, seed: int, measures: Iterable[str],
              executor: cf.Executor | None = None, workers: int | None = None,
              progress: bool = False, log: Callable[[str], None] | None = None,
              families: Iterable[str] = ("collision_course",)) -> list[dict]:
    """Generate ``n_scenes`` scenes per family, run every (scene, measure) pair not already stored,
    write the table and report.

    Each run is stored in ``runs/`` with its :func:`run_key`, written atomically; a resume reuses
    only runs whose key matches. A run lost to the infrastructure (a broken pool, a dead worker, a
    cancelled future) is retried on a fresh local pool up to :data:`INFRASTRUCTURE_RETRIES` times
    and is never stored as the run's outcome. On SIGINT or SIGTERM the pending runs are cancelled,
    the finished ones kept, and :class:`SweepInterrupted` says how many are done and how to resume.
    """
    from .run import check_writable, parse_variant

    say = log or (lambda message: None)
    warn = log or (lambda message: print(message, file=sys.stderr))  # seen even with --quiet
    out_dir = Path(out_dir)
    runs_dir = out_dir / "runs"
    measures = list(measures)
    if not measures:
        raise CollidabilityError("no variants to run: give at least one, e.g. --controllers collidability,escape "
                                 "(valid: none, collidability, min_distance, each with +safety or +safety_task, "
                                 "and escape)")
    if n_scenes < 1 or seed < 0:
        raise CollidabilityError(f"--scenes must be >= 1 and --seed >= 0, got {n_scenes} and {seed}")
    if workers is not None and workers < 1:
        raise CollidabilityError(f"--workers must be >= 1 (local processes), got {workers}")
    for name in measures:
        parse_variant(name)  # an unknown name fails here, before any run
    check_owner(out_dir, base, seed)
    check_writable(out_dir)
    check_writable(runs_dir)
    families = list(dict.fromkeys(families))
    for family in families:
        if family not in FAMILIES:
            raise CollidabilityError(f"unknown scene family {family!r}; valid choices: {', '.join(FAMILIES)}")
    scenes = [s for family in families for s in generate_scenes(base, n_scenes, seed, log=log, family=family)]
    write_json_atomically(out_dir / "scenes.json", {"seed": seed, "base": base.source,
                                                    "base_key": base_config_key(base), "families": families,
                                                    "scenes": [{"family": s.family, "index": s.index,
                                                                "rejected": s.rejected, "config": s.config}
                                                               for s in scenes]})
    keys = {(s.family, s.index, m): run_key(s.config, m) for s in scenes for m in measures}
    todo = [(s, m) for s in scenes for m in measures
            if stored_run(run_path(runs_dir, s.index, m, s.family), keys[s.family, s.index, m], say, warn) is None]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="run", desc="sweep")
    stop = {"signal": None}
    previous = {}
    if threading.current_thread() is threading.main_thread():
        def on_signal(signum, frame):
            stop["signal"] = signum

        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    done = len(scenes) * len(measures) - len(todo)
    started = time.perf_counter()
    lost: list[tuple[SceneDraw, str]] = []
    try:
        for attempt in range(INFRASTRUCTURE_RETRIES + 1):
            batch = todo if attempt == 0 else lost
            if not batch:
                break
            if attempt:
                say(f"{len(batch)} runs were lost to the infrastructure; retrying them on a fresh pool "
                    f"(attempt {attempt} of {INFRASTRUCTURE_RETRIES})")
            lost = []
            own = executor is None or attempt > 0
            pool: cf.Executor = cf.ProcessPoolExecutor(
                max_workers=workers, initializer=_watch_parent, initargs=(os.getpid(),)) \
                if own else executor  # type: ignore[assignment]
            try:
                futures = {pool.submit(run_one, s.index, s.config, m, base.source, s.family): (s, m)
                           for s, m in batch}
                pending = set(futures)
                while pending:
                    finished, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                    for future in finished:
                        scene, measure = futures[future]
                        try:
                            row = future.result()
                        except BaseException as exc:  # noqa: BLE001 - run_one never raises: the pool failed
                            if isinstance(exc, KeyboardInterrupt):
                                raise
                            lost.append((scene, measure))  # not the scene's fault: never stored
                            say(f"scene {scene.index} {measure}: lost to the infrastructure "
                                f"({type(exc).__name__}: {exc})")
                            continue
                        row["key"] = keys[scene.family, scene.index, measure]
                        write_json_atomically(run_path(runs_dir, scene.index, measure, scene.family), row)
                        done += 1
                        if bar is not None:
                            bar.update(1)
                    if stop["signal"] is not None:
                        for future in pending:
                            future.cancel()
                        raise SweepInterrupted(
                            f"sweep stopped by {signal.Signals(stop['signal']).name}: {done} of "
                            f"{len(scenes) * len(measures)} runs are stored in {runs_dir}; run the same command "
                            "again to resume")
            finally:
                if own:
                    # a broken pool's shutdown(wait=True) can hang (its manager thread waits on a dead
                    # worker), so an interrupted or broken pool is terminated without waiting
                    abandon = stop["signal"] is not None or bool(lost)
                    if abandon:
                        _stop_workers(pool)
                    pool.shutdown(wait=not abandon, cancel_futures=True)
        if lost:
            say(f"{len(lost)} runs were still lost after {INFRASTRUCTURE_RETRIES} retries; they are not stored, "
                "and a resume runs them")
    finally:
        if bar is not None:
            bar.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    rows = collect_rows(runs_dir, scenes, measures)
    write_table(out_dir / "results.csv", rows)
    write_report(out_dir, rows, measures, base, n_scenes, seed)
    elapsed = time.perf_counter() - started
    ran = len(todo) - len(lost)
    if ran:
        say(f"{ran} runs in {elapsed / 60:.1f} min: {ran / (elapsed / 60):.1f} runs per minute")
    return rows


def _stop_workers(pool: cf.Executor) -> None:
    """Terminate a process pool's workers now (an interrupted sweep does not wait for them)."""
    for process in list(getattr(pool, "_processes", {}).values() or []):
        try:
            process.terminate()
        except (OSError, AttributeError):
            pass


def collect_rows(runs_dir: Path, scenes: list[SceneDraw], measures: list[str]) -> list[dict]:
    """The stored rows of ``scenes`` x ``measures``, each with ``family`` and, where the scene's
    escape check ran, ``avoidable`` (the escape check did not collide)."""
    rows = []
    for scene in scenes:
        mine = []
        for measure in measures:
            path = run_path(runs_dir, scene.index, measure, scene.family)
            if path.is_file():
                row = json.loads(path.read_text())
                row.setdefault("family", scene.family)
                mine.append(row)
        escape = next((r for r in mine if r["measure"] == "escape" and not r.get("error")), None)
        for row in mine:
            row["avoidable"] = None if escape is None or escape.get("collided") is None else not escape["collided"]
        rows += mine
    return rows


def write_table(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=TABLE_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        order = {f: i for i, f in enumerate(FAMILIES)}
        for row in sorted(rows, key=lambda r: (order.get(r.get("family") or "", -1), r["scene"], r["measure"])):
            writer.writerow({k: row.get(k) for k in TABLE_COLUMNS})


#: Paired values within this relative tolerance of each other count as a tie (round-off at a
#: torque bound: 87.00000000000001 against 87.00000000000003 N m), not as a win.
TIE_RTOL = 1e-6
TIE_ATOL = 1e-12


def read_table(path: Path) -> list[dict]:
    """The rows of a ``results.csv`` written by :func:`write_table`, with their types back."""
    if not path.is_file():
        raise CollidabilityError(f"no results table at {path}; run the sweep first")
    text_columns = {"family", "measure", "robot", "hit_link", "error"}
    rows = []
    with path.open(newline="") as f:
        for line, raw in enumerate(csv.DictReader(f), start=2):
            row: dict = {}
            for key, value in raw.items():
                try:
                    if key in text_columns:
                        row[key] = value or None
                    elif key in BOOL_COLUMNS:
                        if value not in ("", None, "True", "False"):
                            raise ValueError(value)
                        row[key] = None if value in ("", None) else value == "True"
                    elif key in ("scene", "steps"):
                        row[key] = int(value) if value else None
                    else:
                        row[key] = float(value) if value not in ("", None) else None
                except (TypeError, ValueError):
                    kind = "True or False" if key in BOOL_COLUMNS else \
                        ("an integer" if key in ("scene", "steps") else "a number")
                    raise CollidabilityError(f"{path}, line {line}, column {key!r}: {value!r} is not {kind} (or "
                                             "empty); mend the cell, or rerun the sweep without --report-only") from None
            rows.append(row)
    return rows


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


def dask_executor(address: str | None):
    """A concurrent.futures executor on a Dask cluster (``address``) or a new LocalCluster."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise CollidabilityError("the dask executor needs dask[distributed]: pip install 'collidability[sweep]'") \
            from exc
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT) if address else Client(processes=True)
    except (OSError, TimeoutError) as exc:
        raise CollidabilityError(f"cannot reach the Dask scheduler at {address!r} within {DASK_CONNECT_TIMEOUT} s "
                                 f"({type(exc).__name__}: {exc}); check the address (tcp://host:8786) and that the "
                                 "scheduler runs, or leave out --dask-scheduler for a local cluster") from None
    return client, client.get_executor()


DASK_CONNECT_TIMEOUT = 10  # [s] to reach a given scheduler
