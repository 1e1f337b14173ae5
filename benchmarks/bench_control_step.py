"""One full control step on the Panda with 10 moving obstacles, and real-time factors.

The step: RobotState.update (dynamics, J, Jdot v), collidability and its gradient,
manipulability and its gradient, gdot, Eqs. 41-47 with saturation; and the simulator's whole loop
step, compiled and in Python. Times are printed in
microseconds and as ratios to one bare Pinocchio pass measured in the same run. Goals
(issue 4): step <= 100 us; real-time factor >= 10 for the paper's scene at dt = 1 ms.
If pin-pink is installed (pip install 'collidability[bench]'), its differential-IK step is
timed beside ours. Run: python benchmarks/bench_control_step.py
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from _common import PANDA_ARM_LINKS, PANDA_Q, panda_scene, per_call_us, print_table

from collidability.control import MinimumJerkLine, RedundancyController, Subtask
from collidability.engines import PinocchioEngine
from collidability.experiment.config import load_config
from collidability.experiment.run import build_experiment, build_robot
from collidability.measures import CollidabilityMeasure, ManipulabilityMeasure, SceneSample


def pink_step_us(robot) -> float | None:
    try:
        import pink
        from pink.tasks import FrameTask
    except ImportError:
        return None
    configuration = pink.Configuration(robot.model, robot.model.createData(), PANDA_Q)
    task = FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=0.0)
    task.set_target_from_configuration(configuration)
    try:
        from pink.barriers import BodySphericalBarrier

        pairs = [(PANDA_ARM_LINKS[i % 7], PANDA_ARM_LINKS[(i + 3) % 7]) for i in range(10)]
        barriers = [BodySphericalBarrier(p, d_min=0.05) for p in pairs]
    except Exception:
        barriers = []

    def step():
        configuration.update(PANDA_Q)
        pink.solve_ik(configuration, [task], 1e-3, solver="quadprog" if _has("quadprog") else "daqp",
                      barriers=barriers)

    try:
        return per_call_us(step)
    except Exception as exc:  # solver missing or API drift: report, do not fail the table
        print(f"pink step not timed: {exc}")
        return None


def _has(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def real_time_factor(measure: str, duration: float = 2.0, integrator: str = "rk4", repeat: int = 3,
                     engine: str = "pinocchio", safety: bool = False, backend: str = "compiled",
                     loop: str = "auto", lookahead: bool = False) -> float:
    """Simulated over wall time, the best of ``repeat`` runs (this VM's speed swings by ~2x).
    ``backend``: the Pinocchio engine's (``python``: Pinocchio's own ABA and integrate); ``loop``:
    the simulator's (``python``: the per-step Python loop instead of the compiled one)."""
    config = load_config()
    config.simulation.integrator = integrator
    config.simulation.engine = engine  # type: ignore[assignment]
    experiment = build_experiment(config, measure=measure, duration=duration, safety=safety, loop=loop,
                                  lookahead=lookahead or None)
    if engine == "pinocchio" and backend != "compiled":
        experiment.simulator.engine = PinocchioEngine(experiment.robot.model, config.simulation.dt, integrator, backend)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        experiment.simulator.run(experiment.q0, experiment.v0, duration)
        best = min(best, time.perf_counter() - t0)
    return duration / best


def floor_real_time_factor(duration: float = 2.0, repeat: int = 3, backend: str = "python") -> float:
    """The floor: the paper arm under a constant torque, a bare loop of RK4 steps at 1 ms with no
    controller and no logging (``python``: Pinocchio's ABA and integrate; ``compiled``: the
    compiled engine). Best of ``repeat``."""
    config = load_config()
    model = build_robot(config).model
    engine = PinocchioEngine(model, 1e-3, "rk4", backend)
    q0, tau = np.asarray(config.robot.initial_q, dtype=float), np.full(model.nv, 1.0)
    steps = int(round(duration / 1e-3))
    best = float("inf")
    for _ in range(repeat):
        q, v = q0.copy(), np.zeros(model.nv)
        t0 = time.perf_counter()
        for k in range(steps):
            q, v = engine.step(q, v, tau, k * 1e-3)
        best = min(best, time.perf_counter() - t0)
    return duration / best


def loop_step_us(robot, ellipsoids, state, scene, loop: str, duration: float = 0.5) -> float:
    """One step of the simulator's loop on the Panda scene of :func:`control_step` (the obstacles in
    uniform motion from the scene's positions and velocities): the control step plus the RK4
    integration and the log row, from the wall time of whole runs (best of 3)."""
    from collidability.obstacles import Scene, SphereObstacle, UniformMotion
    from collidability.simulation import Simulator

    controller = RedundancyController(
        robot, [Subtask(CollidabilityMeasure(robot, ellipsoids, PANDA_ARM_LINKS), -0.05),
                Subtask(ManipulabilityMeasure(), 0.1)], gdot_filter_time=0.02)
    obstacles = Scene([SphereObstacle(float(r), UniformMotion(p, v)) for p, v, r in
                             zip(scene.spheres.positions, scene.spheres.velocities, scene.spheres.radii)])
    state.update(PANDA_Q, np.zeros(robot.nv))
    trajectory = MinimumJerkLine(state.ee_position.copy(), [0.1, 0.1, 0.0], 2.0)
    sim = Simulator(robot, controller, trajectory, obstacles, 1e-3, "rk4", loop=loop)
    sim.warm_up(PANDA_Q)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        log = sim.run(PANDA_Q, None, duration)
        best = min(best, (time.perf_counter() - t0) / log.steps)
    assert log.loop == loop
    return best * 1e6


def control_step(robot, ellipsoids, state, scene, backend: str):
    """One full step as the simulator runs it: state update, both measures, Eqs. 41-47."""
    controller = RedundancyController(
        robot, [Subtask(CollidabilityMeasure(robot, ellipsoids, PANDA_ARM_LINKS, backend=backend), -0.05),
                Subtask(ManipulabilityMeasure(), 0.1)], gdot_filter_time=0.02)
    desired = MinimumJerkLine(state.ee_position.copy(), [0.1, 0.1, 0.0], 2.0).sample(0.7)
    v = state.v.copy()
    clock = {"t": 0.0}

    def step():
        clock["t"] += 1e-3
        state.update(PANDA_Q, v)
        controller.compute(state, clock["t"], desired, scene)

    return step


def filtered_step(robot, ellipsoids, state, scene, backend: str = "numba"):
    """The same step with the safety filter (self-collision on) after the controller."""
    from collidability.control.safety import SafetyFilter, SafetySettings

    controller = RedundancyController(
        robot, [Subtask(CollidabilityMeasure(robot, ellipsoids, PANDA_ARM_LINKS), -0.05),
                Subtask(ManipulabilityMeasure(), 0.1)], gdot_filter_time=0.02)
    safety = SafetyFilter(robot, ellipsoids, SafetySettings(), 1e-3, reference_qs=(PANDA_Q,), backend=backend)
    desired = MinimumJerkLine(state.ee_position.copy(), [0.1, 0.1, 0.0], 2.0).sample(0.7)
    v = state.v.copy()
    clock = {"t": 0.0}
    last = {}

    def step():
        clock["t"] += 1e-3
        state.update(PANDA_Q, v)
        rec = controller.compute(state, clock["t"], desired, scene)
        last["record"] = safety.filter(state, scene, rec.tau)

    step()
    return step, last


def reactive_compute(robot, ellipsoids, state, scene):
    """ReactiveController.compute, the public path (the simulator's step), with the same obstacles
    given as live obstacles."""
    from collidability import ReactiveController

    controller = RedundancyController(
        robot, [Subtask(CollidabilityMeasure(robot, ellipsoids, PANDA_ARM_LINKS), -0.05),
                Subtask(ManipulabilityMeasure(), 0.1)], gdot_filter_time=0.02)
    ctrl = ReactiveController(robot, controller, MinimumJerkLine(state.ee_position.copy(), [0.1, 0.1, 0.0], 2.0))
    ctrl.set_obstacles(scene.spheres.positions, scene.spheres.velocities, scene.spheres.radii)
    v = state.v.copy()
    clock = {"t": 0.7}

    def step():
        clock["t"] += 1e-3
        ctrl.compute(clock["t"], PANDA_Q, v)

    return step


def main() -> None:
    robot, ellipsoids, state, scene = panda_scene(10)
    step = control_step(robot, ellipsoids, state, scene, "numba")
    filtered, last = filtered_step(robot, ellipsoids, state, scene)
    far_scene = SceneSample(scene.time, scene.spheres.positions + 5.0, scene.spheres.velocities,  # nothing near:
                            scene.spheres.radii, scene.task_velocity)  # the transparent path
    filtered_far, last_far = filtered_step(robot, ellipsoids, state, far_scene)

    model, data = robot.model, robot.model.createData()
    v = state.v.copy()
    engine = PinocchioEngine(model, 1e-3, "rk4")
    tau_hold = pin.rnea(model, data, PANDA_Q, v, np.zeros(model.nv))
    rows = [
        ("pinocchio: one computeAllTerms pass", per_call_us(lambda: pin.computeAllTerms(model, data, PANDA_Q, v))),
        ("full control step (Panda, 10 obstacles)", per_call_us(step)),
        ("  the same, numpy reference collidability", per_call_us(control_step(robot, ellipsoids, state, scene, "numpy"))),
        ("ReactiveController.compute (public path, same step)", per_call_us(reactive_compute(robot, ellipsoids, state,
                                                                                              scene))),
        ("filtered step: QP solved (10 obstacles, self-collision)", per_call_us(filtered)),
        ("  the same, numpy reference barrier rows",
         per_call_us(filtered_step(robot, ellipsoids, state, scene, "numpy")[0])),
        ("filtered step: obstacles 5 m away (no QP)", per_call_us(filtered_far)),
        ("compiled loop: one step incl. RK4 and the log row (Panda, 10 obstacles)",
         loop_step_us(robot, ellipsoids, state, scene, "compiled")),
        ("  the per-step Python loop, same run", loop_step_us(robot, ellipsoids, state, scene, "python")),
        ("  its RK4 step alone (the compiled engine, one call)", per_call_us(
            lambda: engine.step(PANDA_Q, v, tau_hold, 0.0))),
    ]
    pink_us = pink_step_us(robot)
    if pink_us is not None:
        rows.append(("pink differential-IK step (10 barriers)", pink_us))
    print_table("Control step", rows, "pinocchio: one computeAllTerms pass")
    if pink_us is None:
        print("(pin-pink not installed: pip install 'collidability[bench]' to time it beside ours)")
    else:
        print(f"\nours / pink: {rows[1][1] / pink_us:.2f}")
    print(f"full step: {rows[1][1]:.0f} us (goal <= 100 us); ReactiveController.compute / step: "
          f"{rows[3][1] / rows[1][1]:.2f} (goal <= 1)")
    rec = last["record"]
    print(f"filtered step with a QP: {rows[4][1] / rows[1][1]:.2f} x the unfiltered step (goal <= 1.6); "
          f"{rec.pair_rows} pair rows, QP {rec.solve_time_us:.0f} us, intervened {rec.intervened}")
    if pink_us is not None:
        print(f"filtered step / pink's barrier step: {rows[4][1] / pink_us:.2f} (goal <= 0.3)")
    print(f"filtered step with nothing near: {rows[6][1] / rows[1][1]:.2f} x the unfiltered step "
          f"(intervened {last_far['record'].intervened})")
    print(f"compiled loop step (control step + RK4 + log) / computeAllTerms: {rows[7][1] / rows[0][1]:.1f}; "
          f"without the RK4 step: {(rows[7][1] - rows[9][1]) / rows[0][1]:.1f} (goal: <= 12); "
          f"Python loop / compiled loop: {rows[8][1] / rows[7][1]:.1f}")
    print("\nReal-time factor, paper scene (choi_kim_4link), dt = 1 ms, RK4, best of 3 runs of 2 s:")
    real_time_factor("collidability", 0.05)  # load the compiled kernels before timing
    floor = floor_real_time_factor()
    print(f"  floor (bare Pinocchio RK4 loop, constant torque) RTF {floor:6.1f}; "
          f"the compiled engine's bare loop {floor_real_time_factor(backend='compiled'):6.1f}")
    base = real_time_factor("none")
    for measure in ("none", "min_distance", "collidability"):
        rtf = base if measure == "none" else real_time_factor(measure)
        print(f"  {measure:14s} RTF {rtf:6.2f}   x none: {rtf / base:5.2f}   step / floor step: {floor / rtf:5.2f}   "
              f"(goals: RTF >= 30, <= 3x the floor)")
    for measure in ("none", "collidability"):
        print(f"  {measure:14s} RTF {real_time_factor(measure, loop='python'):6.2f} in the per-step Python loop "
              "(the compiled state update and engine)")
    for measure in ("none", "collidability"):
        print(f"  {measure:14s} RTF {real_time_factor(measure, backend='python'):6.2f} on Pinocchio's own ABA and "
              "integrate (the reference engine, the Python loop)")
    safe = real_time_factor("collidability", safety=True)
    print(f"  collidability+safety RTF {safe:6.2f}   step / floor step: {floor / safe:5.2f}   (goal: RTF >= 10)")
    ahead = real_time_factor("collidability", safety=True, lookahead=True, repeat=1)
    print(f"  collidability+safety+lookahead RTF {ahead:6.2f}   x collidability+safety: {ahead / safe:5.2f}   "
          "(its predictions in Python: no goal)")
    print("The same with semi-implicit Euler (one ABA call a step instead of RK4's four):")
    for measure in ("none", "collidability"):
        print(f"  {measure:14s} RTF {real_time_factor(measure, integrator='euler'):6.2f}")
    if _has("mujoco"):
        print("\nThe same controller in the loop, MuJoCo (RK4, mocap obstacles) beside Pinocchio, in this run:")
        for measure in ("none", "collidability"):
            pin_rtf = real_time_factor(measure)
            mj_rtf = real_time_factor(measure, engine="mujoco")
            print(f"  {measure:14s} RTF pinocchio {pin_rtf:6.2f}   mujoco {mj_rtf:6.2f}   "
                  f"mujoco / pinocchio: {mj_rtf / pin_rtf:5.2f}")


if __name__ == "__main__":
    main()
