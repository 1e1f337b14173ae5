"""Metrics of a run: clearance measured with coal, torques, tracking error, step counts."""

from __future__ import annotations

import warnings
import weakref

import numpy as np

from ..control.self_collision import SelfCollisionPairs
from ..errors import CollidabilityError
from ..measures.base import SceneSample
from ..measures.min_distance import MinDistanceMeasure
from ..obstacles import Scene, as_scene
from ..simulation import SimulationLog
from ..state import RobotState

MAX_CLEARANCE_SAMPLES = 4000


def min_self_clearance(pairs: SelfCollisionPairs, robot, q_samples: np.ndarray) -> float | None:
    """The smallest link-link ellipsoid distance [m] over the configurations ``q_samples`` (S, nq)
    and every pair that ``pairs`` checks; ``None`` with no pair.

    Exact, with few coal calls: the bounding spheres give a lower bound for every (sample, pair),
    and pairs are solved in increasing order of that bound until it exceeds the best distance.
    """
    if not len(pairs) or not len(q_samples):
        return None
    state = RobotState(robot)  # its place(q) is forward kinematics only
    centers = np.zeros((len(q_samples), len(pairs.links), 3))
    for n, q in enumerate(q_samples):
        pairs.links.update(state.place(q))
        centers[n] = pairs.links.centers
    radius = pairs.bounding_radii
    bound = np.linalg.norm(centers[:, pairs.first] - centers[:, pairs.second], axis=-1) \
        - radius[pairs.first] - radius[pairs.second]  # (S, P)
    best = np.inf
    for flat in np.argsort(bound, axis=None):
        n, p = np.unravel_index(flat, bound.shape)
        if bound[n, p] >= best:
            break
        pairs.links.update(state.place(q_samples[n]))
        best = min(best, pairs.pair_distance(int(pairs.first[p]), int(pairs.second[p]))[0])
    return float(best)


#: what a link's collision geometry may poke out of its ellipsoid and still count as inside [m]
CONTAINMENT_SLACK_M = 1e-6


#: per robot, (link, ellipsoid) -> whether the ellipsoid holds the link's geometry; dropped with the robot
_CONTAINMENT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def ellipsoids_contain_geometry(robot, ellipsoids, links: list[str]) -> bool:
    """Whether each link's ellipsoid contains its whole collision geometry (to 1e-9 of its level
    set), so that a link's ellipsoid-sphere distance is a lower bound of its geometry-sphere
    distance (within :data:`CONTAINMENT_SLACK_M`). Fitted ellipsoids do by construction; an
    override in the config may not. Cached per robot and (link, ellipsoid)."""
    from ..geometry.fitting import link_collision_points

    cache = _CONTAINMENT.setdefault(robot, {})
    for name in links:
        e = ellipsoids[name]
        key = (name, e.center.tobytes(), e.rotation.tobytes(), e.radii.tobytes())
        if key not in cache:
            try:
                points = link_collision_points(robot, name)  # link frame, their hull holds the geometry
            except CollidabilityError:
                cache[key] = False
            else:
                local = (points - e.center) @ e.rotation / e.radii
                cache[key] = bool(np.all(np.einsum("pi,pi->p", local, local) <= 1.0 + 1e-9))
        if not cache[key]:
            return False
    return True


def clearance_series(robot, ellipsoids, obstacles: Scene | np.ndarray, log: SimulationLog,
                     max_samples: int = MAX_CLEARANCE_SAMPLES) -> dict[str, np.ndarray]:
    """Minimum signed distance over links and obstacles at (sub-sampled) logged steps.

    ``obstacles`` is the run's :class:`~collidability.obstacles.Scene` (every shape, placed at
    the log's poses), or the (K,) radii of sphere obstacles at the log's centres.
    ``collision``: the links' real collision geometry (meshes as convex hulls) against the
    obstacles' shapes; ``ellipsoid``: the fitted ellipsoids. Every link with collision geometry
    counts, the fixed base included. A sample where coal fails is NaN. Returns
    ``{"index", "t", "collision", "ellipsoid", "collision_link", "collision_obstacle"}``, the
    last two the index into ``robot.link_names`` of the link nearest an obstacle on the real
    geometry and the index of that obstacle (-1 without one).

    Where every link's ellipsoid contains its collision geometry (:func:`ellipsoids_contain_geometry`),
    a sample's ellipsoid distances bound its real ones from below, and coal is called only on
    the pairs whose bound is below the best real distance found (:meth:`MinDistanceMeasure.nearest`):
    the same minimum and link, with a coal failure counted only where coal was called.
    """
    index = np.unique(np.linspace(0, log.steps - 1, min(log.steps, max_samples)).astype(int))
    links = robot.link_names
    real = MinDistanceMeasure(robot, ellipsoids, links=links, geometry="collision")
    approx = MinDistanceMeasure(robot, ellipsoids, links=links, geometry="ellipsoid")
    bounded = ellipsoids_contain_geometry(robot, ellipsoids, approx.links.names)
    state = RobotState(robot)
    out_real = np.full(len(index), np.inf)
    out_ell = np.full(len(index), np.inf)
    nearest = np.full(len(index), -1)
    nearest_obstacle = np.full(len(index), -1)
    obstacles = as_scene(obstacles)
    poses = np.concatenate([log.obstacle_centers, log.obstacle_quaternions], axis=-1)
    task_velocity = np.zeros(robot.task_dim)
    for n, k in enumerate(index):
        if not len(obstacles):
            break
        state.place(log.q[k])  # distances read only the placements
        scene = SceneSample.trusted(float(log.t[k]), obstacles.at_poses(poses[k]), task_velocity)
        try:
            d_ell = approx.compute_distances(state, scene)
            out_ell[n] = d_ell.min()
        except CollidabilityError:  # coal failed on this sample: NaN, counted in the metrics
            out_ell[n] = np.nan
            d_ell = None
        try:
            if bounded and d_ell is not None:  # the ellipsoid distances bound the real ones from below
                out_real[n], nearest[n], nearest_obstacle[n] = real.nearest(state, scene, d_ell - CONTAINMENT_SLACK_M)
            else:
                d = real.compute_distances(state, scene)
                li, ko = np.unravel_index(np.argmin(d), d.shape)
                out_real[n], nearest[n], nearest_obstacle[n] = d[li, ko], li, ko
        except CollidabilityError:
            out_real[n] = np.nan
    return {"index": index, "t": log.t[index], "collision": out_real, "ellipsoid": out_ell,
            "collision_link": nearest, "collision_obstacle": nearest_obstacle}


def safety_metrics(log: SimulationLog) -> dict:
    """The safety filter's metrics (all zero, and ``None`` for the solve time, without a filter)."""
    n = log.steps
    intervened = log.safety_intervened[:n]
    times = log.safety_solve_time_us[:n][intervened]
    return {
        "mean_safety_intervention_nm": float(np.mean(np.linalg.norm(log.tau[:n] - log.tau_nominal[:n], axis=1)))
        if n else 0.0,
        "qp_solve_time_us_median": float(np.median(times)) if len(times) else None,
        **lookahead_metrics(log),
    }


def lookahead_metrics(log: SimulationLog) -> dict:
    """The look-ahead supervisor's metrics (zero without one): hand-overs to the backup,
    predictions and their wall time [s] (the backup's steps are a declared metric of
    ``SimulationLog.lookahead_backup``)."""
    backup = log.lookahead_backup[: log.steps]
    return {
        "lookahead_switches": int(np.count_nonzero(backup[1:] & ~backup[:-1]) + (backup[0] if len(backup) else 0)),
        "lookahead_checks": int(log.lookahead_checks),
        "lookahead_time_s": float(log.lookahead_time_s),
    }


#: ``stuck``: the tracking error stays above this [m] ...
STUCK_ERROR_M = 0.01
#: ... for longer than this [s] after the path ends, with no collision.
STUCK_TIME_S = 0.5


def compute_metrics(robot, torque_limits: np.ndarray, log: SimulationLog, clearance: dict[str, np.ndarray],
                    wall_time_s: float | None = None, self_pairs: SelfCollisionPairs | None = None,
                    path_end_s: float | None = None, obstacle_names: list[str] | None = None) -> dict:
    """The metrics.json fields (each declared, with its unit, in :mod:`collidability.experiment.outputs`).

    ``self_pairs`` gives ``min_self_clearance_m`` (link-link ellipsoid distances at the clearance
    samples); without it the field is ``None``. ``path_end_s``, the time the desired path comes to
    rest, gives ``stuck``: no collision, yet the position error is above :data:`STUCK_ERROR_M`
    for more than :data:`STUCK_TIME_S` of the time after it (``None`` without it, or when the run
    stopped before the path ended). ``obstacle_names`` name ``hit_obstacle`` (default
    ``obstacle<k+1>``).
    """
    n = log.steps
    tau = log.tau[:n]
    inf_norm = np.max(np.abs(tau), axis=1) if n else np.zeros(0)
    pos_err = np.linalg.norm(log.error[:n, : min(3, log.error.shape[1])], axis=1) if n else np.zeros(0)
    duration = float(log.t[n - 1]) if n else 0.0
    wall = log.wall_time_s if wall_time_s is None else wall_time_s
    failed = int(np.sum(np.isnan(clearance["collision"])) + np.sum(np.isnan(clearance["ellipsoid"])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: no valid sample
        min_real = float(np.nanmin(clearance["collision"])) if len(clearance["collision"]) else float("inf")
        min_ell = float(np.nanmin(clearance["ellipsoid"])) if len(clearance["ellipsoid"]) else float("inf")
    violations = int(np.sum(np.any(np.abs(tau) > torque_limits[None, :] * (1 + 1e-9), axis=1)))
    velocity_limits = np.asarray(robot.model.velocityLimit, dtype=float)
    has_limit = np.isfinite(velocity_limits) & (velocity_limits > 0)
    speed_ratio = None  # max |dq_i| / v_max,i over the joints whose URDF gives a velocity limit
    if n and np.any(has_limit):
        speed_ratio = float(np.max(np.abs(log.dq[:n, has_limit]) / velocity_limits[has_limit]))
    speed_violations = int(np.sum(np.any(np.abs(log.dq[:n, has_limit]) > velocity_limits[has_limit], axis=1))) \
        if n and np.any(has_limit) else 0
    collided = None if np.isnan(min_real) else bool(min_real <= 0.0)
    stuck = None
    if path_end_s is not None and n and log.t[n - 1] > path_end_s and not log.error_message:
        after = log.t[:n] > path_end_s
        stuck = bool(not collided and np.sum(pos_err[after] > STUCK_ERROR_M) * log.dt > STUCK_TIME_S)
    hit = np.flatnonzero(clearance["collision"] <= 0.0)
    hit_link = robot.link_names[int(clearance["collision_link"][hit[0]])] if len(hit) else None
    hit_obstacle = None
    if len(hit) and "collision_obstacle" in clearance and clearance["collision_obstacle"][hit[0]] >= 0:
        k = int(clearance["collision_obstacle"][hit[0]])
        hit_obstacle = obstacle_names[k] if obstacle_names is not None else f"obstacle{k + 1}"
    self_clearance = None
    if self_pairs is not None and n:
        self_clearance = min_self_clearance(self_pairs, robot, log.q[clearance["index"]])
    return {
        "collided": collided,
        "hit_link": hit_link,
        "hit_obstacle": hit_obstacle,
        "stuck": stuck,
        "diverged": bool(log.error_message and "diverged" in log.error_message),
        "min_clearance_m": min_real if np.isfinite(min_real) else None,
        "min_clearance_ellipsoid_m": min_ell if np.isfinite(min_ell) else None,
        "clearance_samples_failed": failed,
        "max_abs_torque_nm": np.max(np.abs(tau), axis=0).tolist() if n else [],
        "torque_limit_nm": torque_limits.tolist(),
        "torque_bound_violations": violations,
        "peak_torque_inf_norm_nm": float(inf_norm.max()) if n else 0.0,
        "mean_torque_inf_norm_nm": float(inf_norm.mean()) if n else 0.0,
        "nullspace_torque_integral": float(np.sum(np.linalg.norm(log.tau_N_applied[:n], axis=1)) * log.dt),
        "max_tracking_error_m": float(pos_err.max()) if n else 0.0,
        "rms_tracking_error_m": float(np.sqrt(np.mean(pos_err**2))) if n else 0.0,
        "final_tracking_error_m": float(pos_err[-1]) if n else 0.0,
        **log.run_metrics(),  # the per-step arrays' declared reductions (SimulationLog)
        "max_joint_speed_over_limit": speed_ratio,
        "speed_violation_steps": speed_violations,
        "steps": int(n),
        "joint_limit_events": len(log.joint_limit_events),
        "dt": float(log.dt),
        "simulated_time_s": duration,
        "wall_time_s": float(wall),
        "real_time_factor": float(duration / wall) if wall > 0 else None,
        "min_self_clearance_m": self_clearance,
        **safety_metrics(log),
        **engine_metrics(log),
    }


def engine_metrics(log: SimulationLog) -> dict:
    """``engine``, and with MuJoCo its own contacts: ``contact_steps`` (steps with a link-obstacle
    contact) and ``max_penetration_m``; ``None`` for an engine without contact (Pinocchio)."""
    n = log.steps
    with_contact = log.engine != "pinocchio"
    return {"engine": log.engine,
            "contact_steps": int(np.count_nonzero(log.engine_contacts[:n])) if with_contact else None,
            "max_penetration_m": float(log.engine_penetration_m[:n].max(initial=0.0)) if with_contact else None}
