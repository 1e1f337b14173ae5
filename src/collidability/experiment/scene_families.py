"""Scene families of a sweep: a random start pose, a reachable straight path, and obstacles drawn by
family (spheres: ``collision_course``, ``near_miss``, ``crossing``, ``static_clutter``, ``hand``;
shapes: ``table_clutter``, ``shelf``, ``moving_shapes``); draws that start in collision or out of
reach are drawn again, and the reason is kept."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError
from .config import ExperimentConfig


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
FAMILIES = ("collision_course", "near_miss", "crossing", "static_clutter", "hand", "table_clutter", "shelf",
            "moving_shapes")
#: The families whose obstacles are shapes other than spheres (docs/study3.md).
SHAPE_FAMILIES = ("table_clutter", "shelf", "moving_shapes")
TABLE = {"name": "table", "shape": {"type": "half_space"}, "pose": {"position": [0.0, 0.0, 0.0]}}
BOARD = 0.02  # [m]: a shelf board's thickness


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

    if family == "table_clutter":
        return [dict(TABLE)] + _table_clutter(rng, link_point, links, ellipsoids, path, reach)
    if family == "shelf":
        return _shelf(rng, state, path, reach)
    if family == "moving_shapes":
        return [_moving_shape(rng, f"obstacle{j + 1}", *_crossing_line(rng, link_point, links, path, duration, reach),
                              reach) for j in range(n_obstacles)]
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


def _vec(x) -> list[float]:
    return [float(v) for v in x]


def _table_clutter(rng, link_point, links, ellipsoids, path, reach) -> list[dict]:
    """3-6 boxes and standing cylinders on the table top (z = 0) beside the swept arm: each beside a
    random link at a random point of the path, 0.5-2 half widths off its ellipsoid, as tall as
    that link's centre is high (within 10 % of reach)."""
    obstacles = []
    for j in range(int(rng.integers(3, 7))):
        k = int(rng.integers(len(path)))
        link = links[rng.integers(len(links))]
        center, rotation = link_point(k, link)
        height = float(np.clip(center[2] + rng.uniform(-0.1, 0.1) * reach, 0.05 * reach, 0.7 * reach))
        half_width = rng.uniform(0.04, 0.08) * reach
        direction = np.array([*_unit(rng)[:2], 0.0])
        norm = float(np.linalg.norm(direction))
        direction = direction / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])  # a vertical draw: any side
        gap = rng.uniform(0.5, 2.0) * half_width
        xy = center + direction * (_support(rotation, ellipsoids[link.name].radii, direction) + half_width + gap)
        position = [float(xy[0]), float(xy[1]), 0.5 * height]
        if rng.uniform() < 0.5:
            shape: dict = {"type": "box", "size": [2 * half_width, 2 * half_width * rng.uniform(0.6, 1.4), height]}
            pose = {"position": position, "rpy": [0.0, 0.0, float(rng.uniform(-np.pi, np.pi))]}
        else:  # a cylinder standing on the table (its axis, z, upright)
            shape = {"type": "cylinder", "radius": float(half_width), "length": height}
            pose = {"position": position}
        obstacles.append({"name": f"obstacle{j + 1}", "shape": shape, "pose": pose})
    return obstacles


def _shelf(rng, state, path, reach) -> list[dict]:
    """A compartment around the path's end: bottom and top boards, two sides and a back, open
    towards the path's start, the end point 5-12 % of reach past the opening and in the lower
    half of the compartment's height. Its frame: x along the path's horizontal direction."""
    robot = state.robot
    state.update(path[0], np.zeros(robot.nv))
    start = state.ee_position.copy()
    state.update(path[-1], np.zeros(robot.nv))
    end = state.ee_position.copy()
    heading = np.array([end[0] - start[0], end[1] - start[1], 0.0])
    if np.linalg.norm(heading) < 0.5 * np.linalg.norm(end - start):
        return []  # too steep a path to enter a shelf: drawn again
    x_axis = heading / np.linalg.norm(heading)
    y_axis = np.array([-x_axis[1], x_axis[0], 0.0])
    z_axis = np.array([0.0, 0.0, 1.0])
    width, height, depth = rng.uniform(0.3, 0.45) * reach, rng.uniform(0.25, 0.35) * reach, rng.uniform(0.3, 0.4) * reach
    entry = rng.uniform(0.05, 0.12) * reach  # the end point's depth past the opening
    below = rng.uniform(0.35, 0.5) * height  # its height above the bottom board
    inner = end + x_axis * (0.5 * depth - entry) + z_axis * (0.5 * height - below)  # the compartment's centre
    yaw = float(np.arctan2(x_axis[1], x_axis[0]))
    boards = {"shelf_bottom": (-z_axis * (0.5 * height + 0.5 * BOARD), [depth, width + 2 * BOARD, BOARD]),
              "shelf_top": (z_axis * (0.5 * height + 0.5 * BOARD), [depth, width + 2 * BOARD, BOARD]),
              "shelf_left": (y_axis * (0.5 * width + 0.5 * BOARD), [depth, BOARD, height]),
              "shelf_right": (-y_axis * (0.5 * width + 0.5 * BOARD), [depth, BOARD, height]),
              "shelf_back": (x_axis * (0.5 * depth + 0.5 * BOARD), [BOARD, width + 2 * BOARD, height + 2 * BOARD])}
    return [{"name": name, "shape": {"type": "box", "size": _vec(size)},
             "pose": {"position": _vec(inner + offset), "rpy": [0.0, 0.0, yaw]}} for name, (offset, size) in boards.items()]


def _crossing_line(rng, link_point, links, path, duration, reach) -> tuple[np.ndarray, np.ndarray]:
    """The start and velocity of a line through the workspace, as ``crossing`` draws it: through
    a random link's centre at a random time of the path, shifted sideways by 0-25 % of reach."""
    frac = rng.uniform(0.2, 0.9)
    k = int(round(frac * (len(path) - 1)))
    target, _ = link_point(k, links[rng.integers(len(links))])
    speed = rng.uniform(0.1, 0.2) * reach
    heading = _unit(rng)
    target = target + _perpendicular(rng, heading) * rng.uniform(0.0, 0.25) * reach
    return target - heading * speed * frac * duration, heading * speed


def _moving_shape(rng, name: str, start: np.ndarray, velocity: np.ndarray, reach: float) -> dict:
    """A box (edges 8-16 % of reach) or a capsule (radius 3-6 %, length 15-30 % of reach), in a
    random orientation it keeps, translating uniformly from ``start``."""
    rpy = _vec(rng.uniform(-np.pi, np.pi, 3))
    shape: dict
    if rng.uniform() < 0.5:
        shape = {"type": "box", "size": _vec(rng.uniform(0.08, 0.16, 3) * reach)}
    else:
        shape = {"type": "capsule", "radius": float(rng.uniform(0.03, 0.06) * reach),
                 "length": float(rng.uniform(0.15, 0.3) * reach)}
    return {"name": name, "shape": shape, "motion": {"type": "uniform", "start": _vec(start), "velocity": _vec(velocity),
                                                     "rpy": rpy}}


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
        scene = SceneSample.trusted(float(t), obstacles.sample(float(t)), np.zeros(robot.task_dim))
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
    - ``table_clutter``: a table top (a half-space at z = 0, the base on it) and 3-6 boxes and
      standing cylinders on it beside the swept arm; a path whose arm comes
      within 2 cm of the table is drawn again.
    - ``shelf``: a compartment of five boards around the path's end, open towards its start (a
      path steeper than 60 degrees is drawn again).
    - ``moving_shapes``: the ``crossing`` draw with boxes and capsules in random orientations.

    The other families' draws are seeded by ``(seed, family's index in FAMILIES)``. A draw whose
    start pose is singular or in collision, or whose path is out of reach, is drawn again and logged.
    """
    from ..geometry.fitting import fit_link_ellipsoids
    from ..obstacles import Scene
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
    shaped = [oc.name or f"obstacle{i + 1}" for i, oc in enumerate(base.obstacles)
              if oc.shape is not None and oc.shape.type != "sphere"]
    if shaped:
        raise CollidabilityError(f"the scene families draw sphere obstacles only, and their start poses and paths "
                                 f"do not know other shapes yet; the base config {base.name!r} has {shaped}: give a "
                                 "base without them, or run the config itself")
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
            if not obstacles:
                rejected.append("path too steep to enter a shelf")
                continue
            oset: Scene = build_obstacle_set([ObstacleConfig.model_validate(o) for o in obstacles])
            if family == "table_clutter":  # a path a user would give: it keeps off the table
                table = build_obstacle_set([ObstacleConfig.model_validate(TABLE)])
                closest = _clear_of_the_path(robot, ellipsoids, state, path, table, duration, 0.1)
                if closest < 0.02:
                    rejected.append(f"path runs into the table ({closest:.3f} m)")
                    continue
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
