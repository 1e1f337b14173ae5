""":meth:`collidability.simulation.Simulator.run`'s loop as compiled calls, a chunk of steps each.

:class:`CompiledLoop` runs the same steps as the per-step Python path (``Simulator(loop="python")``,
the reference): :class:`~collidability.state.RobotState`'s update, the desired and obstacle samples,
the subtask gradients, :class:`~collidability.control.redundancy.RedundancyController`'s law and
the integrator, with each step's record written into the log's arrays from compiled code
(:func:`collidability._loop_kernel.run_steps`). The trajectory and the obstacles are sampled for
the whole run before it starts (:meth:`Trajectory.sample_grid`, :meth:`Scene.sample_grid`). ``tests/test_compiled_loop.py`` holds the two paths together step by step.

It covers what a study or a benchmark runs most: Pinocchio's compiled engine and state update, a
position task, the paper's law with a collidability or min-distance subtask and manipulability
(or none) or the escape check's hold controller, and the safety filter's whole step
(:func:`collidability.control._filter_kernel.filter_step`, the call ``SafetyFilter.filter`` makes).
A step it does not cover calls Python and the loop goes on compiled: a step where two link
ellipsoids overlap (coal's distance), where a filter with a reference solver (``quadprog``,
``proxsuite``) solves its QP or has link-link rows, or where a min-distance pair only coal solves.
:func:`unsupported_reason` names what it does not cover at all (a pose task, live
obstacles, the MuJoCo engine, the min-distance measure on collision meshes); the simulator then
runs the Python path throughout.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _loop_kernel
from ._kernel_cache import call_cached
from .control import _filter_kernel
from .control._filter_kernel import FilterLinks
from .control._safety_kernel import SharedPairs
from .control.hold import HoldController
from .control.lookahead_settings import BACKUP
from .control.redundancy import RedundancyController, StepRecord
from .control.safety import ROW_KINDS, SafetyFilter, SafetyRecord, record_from_kernel
from .engines import PinocchioEngine
from .errors import DIVERGENCE_SPEED, CollidabilityError, SimulationDiverged, check_finite
from .geometry._primitive_kernel import PAIR_SIZE
from .geometry.distance import NEWTON_ITERATIONS
from .measures.base import SceneSample
from .measures.collidability import CollidabilityMeasure
from .measures.manipulability import SINGULAR_MANIPULABILITY, ManipulabilityMeasure
from .measures.min_distance import MinDistanceMeasure
from .obstacles import ObstacleSample, PrimitiveBlock
from .simulation_log import SAFETY_RECORD_FIELDS, STEP_RECORD_FIELDS, SimulationLog

if TYPE_CHECKING:
    from .control.reactive import ReactiveController
    from .simulation import Simulator

CHUNK_STEPS = 250  # steps per compiled call: progress and Ctrl-C are seen between calls
LOOPS = ("auto", "compiled", "python")


def unsupported_reason(simulator: Simulator) -> str | None:
    """Why ``simulator`` cannot run the compiled loop (``None``: it can)."""
    engine = simulator.engine
    if isinstance(engine, PinocchioEngine) and engine.backend != "compiled":
        return f"the Pinocchio engine runs its Python backend ({engine.fallback_reason or 'as asked'})"
    engine_dt = getattr(engine, "dt", simulator.dt)
    if engine_dt != simulator.dt:
        return f"the engine's dt ({engine_dt} s) is not the simulator's ({simulator.dt} s)"
    reactive = simulator.reactive
    if reactive.state is not simulator.state:
        return "the simulator's ReactiveController has a state of its own"
    if reactive.live_obstacles is not None:
        return "live obstacles are set (ReactiveController.set_obstacles)"
    return step_unsupported_reason(reactive)


def step_unsupported_reason(reactive: ReactiveController) -> str | None:
    """Why ``reactive``'s step cannot run compiled (:class:`StepKernel`; ``None``: it can)."""
    if reactive.state.backend != "compiled":
        return "the robot state runs Pinocchio's Python calls"
    safety = reactive.safety
    if safety is not None and (type(safety) is not SafetyFilter or safety.backend != "numba"):
        return "the safety filter runs its numpy backend" if type(safety) is SafetyFilter else \
            f"the safety filter is a {type(safety).__name__}"
    controller = reactive.controller
    if type(controller) not in (RedundancyController, HoldController):
        return f"the controller is a {type(controller).__name__}"
    lookahead = reactive.lookahead
    if lookahead is not None and not np.array_equal(lookahead.backup.torque_limits, controller.torque_limits):
        return "the look-ahead's backup has other torque limits than the controller"
    robot = reactive.robot
    if max(robot.task_rows) > 2:
        return f"the {robot.task.kind} task has orientation rows"
    names = [sub.measure.name for sub in controller.subtasks]
    if len(set(names)) != len(names):
        return f"two subtasks share a measure name ({names})"
    for sub in controller.subtasks:
        measure = sub.measure
        if type(measure) not in (CollidabilityMeasure, ManipulabilityMeasure, MinDistanceMeasure):
            return f"the {measure.name} measure has no compiled path"
        if type(measure) is CollidabilityMeasure and measure.backend != "numba":
            return "the collidability measure runs its numpy backend"
        if type(measure) is MinDistanceMeasure and measure.geometry != "ellipsoid":
            return f"the min_distance measure's {measure.geometry} geometry needs coal"
    if sum(type(sub.measure) is not ManipulabilityMeasure for sub in controller.subtasks) > 1:
        return "more than one obstacle measure"
    return None


def hand_history_to(controller, g_prev: np.ndarray, memory: np.ndarray) -> None:
    """Give the kernel's ``gdot`` history (``g_prev``, ``memory = (has g_prev, t_prev)``) to the
    paper's law before a step runs in Python (the hold law keeps none)."""
    if isinstance(controller, RedundancyController):
        controller.set_gdot_history(g_prev if memory[0] != 0.0 else None, float(memory[1]))


def take_history_from(controller, g_prev: np.ndarray, memory: np.ndarray) -> None:
    """Take the ``gdot`` history back from the paper's law after a step in Python."""
    if isinstance(controller, RedundancyController):
        history = controller.gdot_history()
        if history[0] is not None:
            g_prev[:] = history[0]
            memory[:] = (1.0, history[1])


_KINDS: dict[type, int] = {CollidabilityMeasure: _loop_kernel.COLLIDABILITY,
                           ManipulabilityMeasure: _loop_kernel.MANIPULABILITY,
                           MinDistanceMeasure: _loop_kernel.MIN_DISTANCE}


class StepKernel:
    """What :func:`collidability._loop_kernel.run_steps` reads from a :class:`ReactiveController`'s
    owners (its state's buffers, the measures' links and parameters, the law's gains, the filter's
    constants), built once for ``obstacle_count`` spheres, ``half_space_count`` half-spaces and
    ``primitive_count`` boxes and capsules, and the call's bundles (:meth:`arguments`). The
    simulator's :class:`CompiledLoop` and :class:`CompiledStep` (what ``ReactiveController.compute``
    runs) both step through it."""

    def __init__(self, reactive: ReactiveController, chain, obstacle_count: int, half_space_count: int = 0,
                 primitive_count: int = 0) -> None:
        robot = reactive.robot
        controller = reactive.controller
        self.chain = chain
        nv, m = robot.nv, robot.task_dim
        state = reactive.state  # the kernel writes the pass and the task terms into its buffers
        self.state = state
        # the look-ahead's backup runs the hold law on the same arrays (:meth:`bundles`)
        self.hold_damping = reactive.lookahead.backup.damping if reactive.lookahead is not None else None
        self.robot = robot
        self.state_buffers = state.kernel_buffers
        self.task_rows = np.asarray(robot.task_rows, dtype=np.int64)
        subtasks = controller.subtasks
        self.kinds = np.array([_KINDS[type(s.measure)] for s in subtasks], dtype=np.int64)
        self.gains = np.array([s.gain for s in subtasks], dtype=float)
        self.names = [s.measure.name for s in subtasks]
        obstacle_measure = next((s.measure for s in subtasks
                                 if isinstance(s.measure, (CollidabilityMeasure, MinDistanceMeasure))), None)
        if obstacle_measure is not None:
            links = obstacle_measure.links
            self.links = (links.joint_ids.astype(np.int64), np.ascontiguousarray(links.center_joint),
                          np.ascontiguousarray(links.rotation_joint), np.ascontiguousarray(links.radii),
                          np.ascontiguousarray(links.support, dtype=float))
            if isinstance(obstacle_measure, CollidabilityMeasure):
                self.params = obstacle_measure.kernel_parameters()
            else:  # min_distance: its floor in the same slot
                self.params = np.array([0.0, obstacle_measure.distance_floor, 0.0, 0.0, np.inf, 0.0])
        else:
            self.links = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)),
                          np.zeros((0, nv)))
            self.params = np.array([0.0, 0.0, 0.0, 0.0, np.inf, 0.0])
        L = len(self.links[0])
        K = self.obstacle_count = obstacle_count
        K_h = self.half_space_count = half_space_count
        K_p = self.primitive_count = primitive_count
        self.primitive_records = np.zeros((L, K_p, PAIR_SIZE))  # the min-distance measure's pair records
        K_all = K + K_h + K_p
        # the collidability measure's pairs: the spheres, then the shapes it reads
        K_c = K + (K_h + K_p if isinstance(obstacle_measure, CollidabilityMeasure) and obstacle_measure.reads_shapes
                   else 0)
        self.controller = controller
        if isinstance(controller, HoldController):  # its law in the kernel: no gains, no subtasks
            self.law = _loop_kernel.LawGains(np.zeros(m), np.zeros(m), np.zeros(nv), controller.torque_limits, 0.0,
                                             np.zeros(0), float(controller.damping))
        else:
            limits = controller.subtask_speed_limits
            self.law = _loop_kernel.LawGains(controller.kp, controller.kv, controller.kn, controller.torque_limits,
                                             float(controller.gdot_filter_time),
                                             np.zeros(0) if limits is None else np.asarray(limits, dtype=float), -1.0)
        self.subtasks = _loop_kernel.SubtaskArrays(*self.links, self.params, self.kinds, self.gains,
                                                   NEWTON_ITERATIONS)
        self.buffers = _loop_kernel.StepBuffers(
            state.J, state.J_pinv, state.JJt_inv, np.zeros((m, nv, nv)), state.ee_position, np.zeros(m),
            np.zeros((L, 4, 4)), np.zeros((L, 3)), np.zeros((L, 3, 3)),
            np.zeros((L, K_c)), np.zeros((L, K_c), np.int8), np.zeros((L, K_c)), np.zeros((3, L, 3)),
            np.zeros((L, 3, nv)),
            np.zeros((L, 3, nv)), np.zeros((L, 3)), np.zeros((nv, nv)), np.zeros(nv),
            np.zeros((L, K_all), np.bool_), np.zeros((L, K_all, 3)), np.zeros((L, K_all, 3)),
            np.zeros((L, K_all)),  # the min-distance measure's distances: spheres, half-spaces, primitives
            np.zeros(nv), np.zeros(nv), np.zeros(m), np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(nv),
            np.zeros(robot.nq), np.zeros(nv))  # ..., tau, q_next (nq: a continuous joint takes two), v_next
        self.safety = self._safety_arrays(reactive.safety, K, K_h, K_p)
        if isinstance(obstacle_measure, MinDistanceMeasure):
            self._share_the_pass()

    def _share_the_pass(self) -> None:
        """The min-distance measure's pass serves the filter's rows (one solve per pair and step):
        each moving filter link whose ellipsoid is one of the measure's reads that link's pairs
        (:class:`~collidability.control._safety_kernel.SharedPairs`)."""
        mode, bundles = self.safety
        if mode not in (_loop_kernel.SOLVE_FILTER, _loop_kernel.TEST_FILTER) or \
                int(bundles.params[_filter_kernel.NEWTON_ITERATIONS_PARAM]) != NEWTON_ITERATIONS:
            return
        link = shared_links(bundles.links, self.links)
        if (link >= 0).any():
            b = self.buffers
            shared = SharedPairs(link, np.zeros(1, np.bool_), b.solved, b.distances, b.witness, b.normals,
                                 self.primitive_records)
            self.safety = mode, bundles.reading(shared)

    @staticmethod
    def _safety_arrays(safety: SafetyFilter | None, K: int, K_h: int, K_p: int) -> tuple:
        """``(mode, bundles)``: how the kernel runs the filter (:data:`_loop_kernel.NO_FILTER`,
        ``SOLVE_FILTER``: the whole compiled step; ``TEST_FILTER``: its transparency test, the QP
        in Python; ``PYTHON_FILTER``: the filter has a user's barriers, and runs in Python) and the
        filter's bundles for these counts (:meth:`SafetyFilter.kernel_bundles`; without a filter,
        empty ones of the same types)."""
        if safety is None:
            bundles = _filter_kernel.FilterBundles.empty(len(ROW_KINDS), _filter_kernel.PARAMS_SIZE)
            return _loop_kernel.NO_FILTER, bundles
        if safety.user_rows_in_python:  # a user's rows are Python's: each step's filter runs there
            mode = _loop_kernel.PYTHON_FILTER
        else:
            mode = _loop_kernel.SOLVE_FILTER if safety.compiled else _loop_kernel.TEST_FILTER
        return mode, safety.kernel_bundles(K, K_h, K_p)

    @property
    def tau(self) -> np.ndarray:
        """The step's torque buffer (the kernel's ``tau``)."""
        return self.buffers.tau

    @property
    def v_next(self) -> np.ndarray:
        """The state's speed after the step's integration (the kernel's ``v_next``)."""
        return self.buffers.v_next

    def bundles(self, xd, xd_dot, xd_ddot, positions, velocities, radii, accelerations, half_spaces: tuple,
                primitives: tuple, at: np.ndarray, q: np.ndarray, v: np.ndarray, g_prev: np.ndarray,
                memory: np.ndarray, log: SimulationLog, measures: np.ndarray) -> dict[bool, tuple]:
        """:func:`bundled` :meth:`arguments` on these arrays for the paper's law (``False``) and,
        with a look-ahead, its backup's hold law (``True``)."""
        hold = self.hold_damping
        return {backup: bundled(self.arguments(xd, xd_dot, xd_ddot, positions, velocities, radii, accelerations,
                                               half_spaces, primitives, hold if backup else None, at, q, v, g_prev,
                                               memory, log, measures))
                for backup in ((False, True) if hold is not None else (False,))}

    def arguments(self, xd, xd_dot, xd_ddot, positions, velocities, radii, accelerations, half_spaces: tuple,
                  primitives: tuple, hold_damping: float | None, at: np.ndarray, q: np.ndarray, v: np.ndarray,
                  g_prev: np.ndarray,
                  memory: np.ndarray, log: SimulationLog, measures: np.ndarray,
                  stop_when_filtered: bool = False) -> tuple:
        """``run_steps``'s arguments after its six leading scalars, its named bundles on these
        arrays: a caller that steps the same arrays again and again builds them once
        (:class:`CompiledStep`). ``half_spaces = (normals (K_h, 3), offsets (n, K_h), velocities
        (n, K_h, 3), accelerations (n, K_h, 3))`` and ``primitives`` (:func:`primitive_grid`) on the
        same grid as the spheres'."""
        law = self.law if hold_damping is None else _loop_kernel.LawGains(*self.law[:-1], float(hold_damping))
        chain, robot, damping, buffers = self.chain, self.robot, self.state.damping, self.state_buffers
        k = _loop_kernel
        return (k.ChainArrays(chain.model_int, chain.model_float, chain.work, chain.scratch, buffers.frame,
                              buffers.terms),
                k.TaskTerms(self.task_rows, buffers.ee_mask, robot.dof_ancestor, float(damping.threshold),
                            float(damping.max_damping), SINGULAR_MANIPULABILITY),
                k.DesiredGrid(xd, xd_dot, xd_ddot), k.SphereGrid(positions, velocities, accelerations, radii),
                half_spaces, (*primitives, self.primitive_records), self.subtasks, law, at,
                self.safety[0], self.safety[1], self.controller.has_task, stop_when_filtered,
                k.CarriedState(q, v, g_prev, memory), self.buffers,
                k.LogRows(*(measures if name == "measures" else getattr(log, name) for name in k.LOG_ROW_FIELDS)),
                k.filter_log(vars(log), SAFETY_RECORD_FIELDS))


def bundled(arguments: tuple) -> tuple:
    """``run_steps``' arguments after its six leading scalars (:meth:`StepKernel.arguments`) as
    :func:`~collidability._loop_kernel.run_bundled` takes them: ``(safety_mode, keep_task,
    stop_when_filtered, StepBundles)``."""
    (chain, task, desired, spheres, half_spaces, primitives, subtasks, law, at, safety_mode, safety, keep_task,
     stop_when_filtered, carried, buffers, log, safety_log) = arguments
    return (safety_mode, keep_task, stop_when_filtered,
            _loop_kernel.StepBundles(chain, task, desired, spheres, half_spaces, primitives, subtasks, law, at, safety,
                                     carried, buffers, log, safety_log))


def shared_links(filter_links: FilterLinks, measure_links: tuple) -> np.ndarray:
    """(Lm,) for each moving link of the filter, the index of the same ellipsoid (its joint, centre,
    axes and semi-axes, exactly) among the measure's links ``(joints, center_joint, rotation_joint,
    radii, ...)``, or -1."""
    joints, centers, rotations, radii = measure_links[:4]
    link = np.full(len(filter_links.moving), -1, np.int64)
    for i, li in enumerate(filter_links.moving):
        for j in range(len(joints)):
            if joints[j] == filter_links.joints[li] and np.array_equal(centers[j], filter_links.center_joint[li]) \
                    and np.array_equal(rotations[j], filter_links.rotation_joint[li]) \
                    and np.array_equal(radii[j], filter_links.radii[li]):
                link[i] = j
                break
    return link


def primitive_grid(block: PrimitiveBlock) -> tuple:
    """``run_steps``' ``primitives`` bundle but its records buffer: ``(kinds, sizes, positions,
    frames, velocities, accelerations, bounding, angular velocities)``, contiguous, of a grid
    sample's block."""
    return (np.ascontiguousarray(block.kinds, dtype=np.int64),
            *(np.ascontiguousarray(a, dtype=float) for a in (block.sizes, block.positions, block.frames,
                                                              block.velocities, block.accelerations, block.bounding,
                                                              block.angular_velocities)))


class CompiledLoop:
    """One run of ``simulator``'s loop in compiled code (:func:`unsupported_reason` must be ``None``).

    With the compiled Pinocchio engine, the kernel integrates too, a chunk of steps per call.
    With another engine (MuJoCo, or one of the user's), the kernel logs each step's row and
    returns (:data:`~collidability._loop_kernel.ENGINE_STEP`); the engine steps in Python and
    the kernel goes on from the next step: one compiled call per step, on bundles built once."""

    def __init__(self, simulator: Simulator) -> None:
        reason = unsupported_reason(simulator)
        if reason is not None:
            raise CollidabilityError(f"the compiled loop cannot run this simulator: {reason}")
        self.simulator = simulator
        scene = simulator.reactive.obstacles
        engine = simulator.engine
        own = isinstance(engine, PinocchioEngine)
        self.integrator = (_loop_kernel.RK4 if simulator.integrator == "rk4" else _loop_kernel.EULER) if own \
            else _loop_kernel.EXTERNAL
        self.kernel = StepKernel(simulator.reactive, engine.chain if own else simulator.state.chain,  # type: ignore[attr-defined]
                                 *scene.block_counts)
        self.step = 0

    def run(self, q: np.ndarray, v: np.ndarray, n_steps: int, log: SimulationLog,
            progress: Callable[[int, int], None] | None = None, python_at: set[int] | None = None) -> None:
        """Steps 0 to ``n_steps`` from ``(q, v)`` into ``log`` (allocated for ``n_steps + 1`` rows):
        :meth:`run_slices` to its end."""
        for _ in self.run_slices(q, v, n_steps, log, progress, python_at):
            pass

    def run_slices(self, q: np.ndarray, v: np.ndarray, n_steps: int, log: SimulationLog,
                   progress: Callable[[int, int], None] | None = None, python_at: set[int] | None = None,
                   slice_steps: int = CHUNK_STEPS) -> Generator[None, None, None]:
        """:meth:`run` as a generator that yields after each call into the kernel, which runs at most
        up to the next multiple of ``slice_steps`` (fewer where a step goes to Python or the
        look-ahead is due), so a caller can spread a run over its own steps; ``log.steps`` counts
        the steps logged so far.

        Two kinds of step call Python (``log.python_steps`` counts both): where the safety filter's
        compiled step cannot finish it (two link ellipsoids overlap, or a reference solver's QP or
        link-link rows), ``SafetyFilter.filter`` alone, on the state the kernel computed; where a
        min-distance pair only coal solves, or at a step in
        ``python_at`` (a hook for tests), the whole step (:meth:`Simulator.python_step`), with
        the controller's ``gdot`` history handed over and back. Raises as the Python loop does (``InvalidState``
        for a non-finite torque, :class:`SimulationDiverged` for a diverged integration), with
        ``log.steps`` and ``log.joint_limit_events`` filled for every step logged before it."""
        sim, robot, kernel = self.simulator, self.simulator.robot, self.kernel
        state = sim.state
        dt = sim.dt
        times = np.arange(n_steps + 1) * dt
        reactive = sim.reactive  # its trajectory and obstacles, as the Python loop's step reads them
        xd, xd_dot, xd_ddot = (np.ascontiguousarray(a, dtype=float) for a in reactive.trajectory.sample_grid(times))
        grid = reactive.obstacles.sample_grid(times)
        positions, velocities, accelerations, radii, _ = grid.spheres
        planes = grid.half_spaces
        half_spaces = (np.ascontiguousarray(planes.normals), np.ascontiguousarray(planes.offsets),
                       planes.velocities, planes.accelerations)
        primitives = primitive_grid(grid.primitives)
        ctrl = kernel.controller
        measures = np.zeros((len(kernel.names), n_steps + 1))
        for s, name in enumerate(kernel.names):
            log.measure_values[name] = measures[s]
        at = np.zeros(n_steps + 1, np.bool_)
        at[[k for k in (python_at or ()) if 0 <= k <= n_steps]] = True
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        g_prev, memory = np.zeros(robot.nv), np.zeros(2)
        tau, v_next = kernel.tau, kernel.v_next
        k, status = 0, _loop_kernel.RUNNING
        lookahead, backup = reactive.lookahead, False
        arguments = kernel.bundles(xd, xd_dot, xd_ddot, positions, velocities, radii, accelerations, half_spaces,
                                   primitives, at, q, v, g_prev, memory, log, measures)
        runners: dict[bool, Callable] = {}  # run_bundled's overload, after its first call
        try:
            while status in (_loop_kernel.RUNNING, _loop_kernel.PYTHON_STEP, _loop_kernel.FILTER_STEP,
                             _loop_kernel.ENGINE_STEP):
                stop = min((k // slice_steps + 1) * slice_steps, n_steps + 1)  # a fixed grid: progress per chunk
                if lookahead is not None:  # its check at this step's start, as ReactiveController.step
                    if k <= n_steps and lookahead.check_due(k * dt) and lookahead.before_step(
                            k * dt, q, v, SceneSample.trusted(k * dt, grid.row(k), xd_dot[k][kernel.task_rows])) \
                            == "resumed":
                        memory[0] = 0.0  # the paper's law afresh (the kernel's hold steps left it so too)
                    pending = lookahead.pending_check_time()
                    if pending is not None:  # return to Python at the step the next check is due
                        stop = min(stop, max(k + 1, int(math.ceil(pending / dt - 1e-9))))
                    backup = lookahead.mode == BACKUP
                first = k
                # unarmed, the look-ahead learns of the filter's first intervention at once (its check may follow)
                unarmed = lookahead is not None and lookahead.pending_check_time() is None
                safety_mode, keep_task, _, bundles = arguments[backup]
                call = (k, stop, n_steps, dt, self.integrator, DIVERGENCE_SPEED, safety_mode, keep_task, unarmed,
                        bundles)
                k, status = call_cached(_loop_kernel.run_bundled, runners, backup, call)
                log.steps = k + 1 if status in (_loop_kernel.DONE, _loop_kernel.DIVERGED) else k
                if lookahead is not None:
                    log.lookahead_backup[first: min(k, n_steps) + 1] = backup
                    # the steps the kernel filtered arm the next check (it is due at the chunk's end at the earliest)
                    lookahead.note_filter(bool(log.safety_intervened[first: log.steps].any()))
                if status == _loop_kernel.FILTER_STEP:  # the nominal's row is logged: filter it here
                    safety = reactive.safety
                    assert safety is not None
                    state.adopt_compiled_step(q, v, log.manipulability[k])
                    scene = SceneSample.trusted(k * dt, grid.row(k), xd_dot[k][kernel.task_rows])
                    record = safety.filter(state, scene, log.tau_nominal[k].copy(),
                                           keep_task=ctrl.has_task and not backup)
                    log.record_safety(k, record)
                    if lookahead is not None:
                        lookahead.note_filter(record.intervened)
                    log.steps = k + 1
                    log.python_steps += 1
                    if k == n_steps:
                        status = _loop_kernel.DONE
                    else:
                        q[:], v[:] = sim.advance(k, q, v, log.tau[k].copy(), log)
                        k += 1
                        log.steps = k
                        if k % slice_steps:
                            continue
                if status == _loop_kernel.ENGINE_STEP:  # row k is logged: the engine's step, then k + 1
                    log.steps = k + 1  # kept if the engine's step diverges, as the Python loop keeps it
                    q[:], v[:] = sim.advance(k, q, v, log.tau[k].copy(), log)
                    k += 1
                    log.steps = k
                    if k % slice_steps:
                        continue
                if status == _loop_kernel.PYTHON_STEP:
                    hand_history_to(ctrl, g_prev, memory)
                    q_after, v_after, done = sim.python_step(k, q, v, log, n_steps)
                    log.python_steps += 1
                    take_history_from(ctrl, g_prev, memory)
                    if done:
                        status = _loop_kernel.DONE
                    else:
                        q[:], v[:] = q_after, v_after
                        k += 1
                        if k % slice_steps:
                            continue
                if progress is not None and status != _loop_kernel.BAD_TORQUE:
                    progress(min(log.steps, n_steps), n_steps)
                if status in (_loop_kernel.RUNNING, _loop_kernel.PYTHON_STEP, _loop_kernel.FILTER_STEP,
                              _loop_kernel.ENGINE_STEP):
                    yield
            if status == _loop_kernel.BAD_TORQUE:
                check_finite("controller torque", tau)
                raise CollidabilityError(f"controller torque not finite at step {k}: {tau.tolist()}")  # not reached
            if status == _loop_kernel.DIVERGED:
                speed = np.abs(v_next).max()
                raise SimulationDiverged(f"simulation diverged at t = {(k + 1) * dt:.4f} s (step {k + 1}): "
                                         f"|thetadot|max = {speed:.3g} rad/s", step=k + 1)
        finally:
            self.step = k  # the step the loop stopped at (as Simulator.run's loop index)
            if status == _loop_kernel.DONE:  # the state at the last step
                state.adopt_compiled_step(q, v, log.manipulability[n_steps])
            log.record_obstacles(slice(0, log.steps), grid.poses[: log.steps])



class CompiledStep:
    """:meth:`ReactiveController.compute` in compiled code: the simulator's loop step
    (:class:`StepKernel`) for one step at time ``t``, without the integration.

    One call of :func:`collidability._loop_kernel.run_steps` computes the state update, the
    desired and obstacle samples' terms, the subtask gradients, ``gdot``, Eqs. 41-47 and the safety
    filter's step. Where the filter's compiled step cannot finish (two link ellipsoids overlap, or
    a reference solver), ``SafetyFilter.filter`` runs in Python on the state the kernel wrote, as
    in the simulator's loop; where a min-distance pair only coal solves, the whole step runs the Python
    path (:meth:`ReactiveController.step`). The kernel's row is a two-row log whose row 1 is
    at ``t`` (``run_steps`` forms ``t = k dt``: ``k = 1``, ``dt = t``; with ``n_steps = 1`` it logs
    and stops before it integrates). ``tests/test_compiled_loop.py`` holds it to the Python path.
    """

    def __init__(self, reactive: ReactiveController) -> None:
        reason = step_unsupported_reason(reactive)
        if reason is not None:
            raise CollidabilityError(f"ReactiveController's step cannot run compiled: {reason}")
        self.reactive = reactive
        robot = reactive.robot
        self._kernels: dict[tuple[int, int, int, int], tuple] = {}
        self._runners: dict[tuple[int, int, int, int, bool], Callable] = {}  # run_steps' overload per arguments
        self._last_counts = (0, 0, 0, 3)  # spheres, half-spaces, primitives, the primitive sizes' width
        self._g_prev, self._memory = np.zeros(robot.nv), np.zeros(2)
        self._q, self._v = np.zeros(robot.nq), np.zeros(robot.nv)  # the step's state, advanced by nothing
        self._desired = np.zeros((3, 2, 3))
        self._desired_now = self._desired[:, 1]  # (3, 3): the step's position, velocity and acceleration
        self._at = np.zeros(2, np.bool_)
        self._filtered: SafetyRecord | None = None
        self.python_steps = 0  # steps that ran the Python path whole

    def reset(self) -> None:
        """Forget the ``gdot`` history."""
        self._memory[:] = 0.0

    @property
    def desired_position(self) -> np.ndarray:
        """The desired end-effector position (3,) of the last :meth:`compute` [m]."""
        return self._desired[0][1]

    def _kernel_for(self, sphere_count: int, half_space_count: int, primitive_count: int,
                    size_width: int = 3) -> tuple:
        """``(kernel, its two-row log, measure rows, sphere grids, radii, half-space grids,
        primitive grids, run_steps' arguments for the nominal law and the backup)`` for these
        counts and the primitive sizes' width (live obstacles may change them: one set per set of
        counts, made on first use)."""
        counts = (sphere_count, half_space_count, primitive_count)
        key = (sphere_count, half_space_count, primitive_count, size_width)
        entry = self._kernels.get(key)
        if entry is None:
            reactive = self.reactive
            kernel = StepKernel(reactive, reactive.state.chain, *counts)
            robot = reactive.robot
            log = SimulationLog.allocate(2, robot.nq, robot.nv, robot.task_dim, sum(counts), kernel.names, 0.0,
                                         reactive.row_kinds)
            measures = np.zeros((len(kernel.names), 2))
            grid = np.zeros((3, 2, sphere_count, 3))  # positions, velocities, accelerations; row 1 is the step's
            radii = np.zeros(sphere_count)
            planes = (np.zeros((half_space_count, 3)), np.zeros((2, half_space_count)),
                      np.zeros((2, half_space_count, 3)), np.zeros((2, half_space_count, 3)))
            K_p = primitive_count
            boxes = (np.zeros(K_p, np.int64), np.zeros((K_p, size_width)), np.zeros((2, K_p, 3)),
                     np.zeros((2, K_p, 3, 3)), np.zeros((2, K_p, 3)), np.zeros((2, K_p, 3)), np.zeros(K_p),
                     np.zeros((2, K_p, 3)))
            xd, xd_dot, xd_ddot = self._desired
            arguments = kernel.bundles(xd, xd_dot, xd_ddot, grid[0], grid[1], radii, grid[2], planes, boxes, self._at,
                                       self._q, self._v, self._g_prev, self._memory, log, measures)
            entry = self._kernels[key] = (kernel, log, measures, grid, radii, planes, boxes, arguments)
        return entry

    def compute(self, t: float, q: np.ndarray, v: np.ndarray,
                obstacles: ObstacleSample) -> tuple[np.ndarray, SafetyRecord | None, bool]:
        """One step at ``t`` [s] from ``(q, v)`` with the obstacles sampled at ``t``:
        ``(torque (owned here), the filter's record where it ran in Python, ran the Python path)``.
        Raises :class:`~collidability.errors.InvalidState` for a non-finite torque."""
        reactive = self.reactive
        spheres, half_spaces, primitives = obstacles.spheres, obstacles.half_spaces, obstacles.primitives
        self._last_counts = (len(spheres.radii), len(half_spaces.offsets), len(primitives.indices),
                             primitives.sizes.shape[1])
        kernel, log, measures, grid, radii_row, planes, boxes, arguments = self._kernel_for(*self._last_counts)
        state = reactive.state
        q_row, v_row = self._q, self._v
        if q.shape != q_row.shape or v.shape != v_row.shape or \
                not _loop_kernel.load_step(q, v, spheres.positions, spheres.velocities, spheres.accelerations,
                                           spheres.radii, q_row, v_row, grid, radii_row):
            check_finite("q", q, reactive.robot.nq)  # raises, naming the entries
            check_finite("v", v, reactive.robot.nv)
        reactive.trajectory.sample_into(t, self._desired_now)
        if len(half_spaces.offsets):
            planes[0][:], planes[1][1], planes[2][1], planes[3][1] = (half_spaces.normals, half_spaces.offsets,
                                                                      half_spaces.velocities, half_spaces.accelerations)
        if len(primitives.indices):
            boxes[0][:], boxes[1][:], boxes[2][1], boxes[3][1] = (primitives.kinds, primitives.sizes,
                                                                  primitives.positions, primitives.frames)
            boxes[4][1], boxes[5][1], boxes[6][:] = primitives.velocities, primitives.accelerations, primitives.bounding
            boxes[7][1] = primitives.angular_velocities
        controller, lookahead = reactive.controller, reactive.lookahead
        backup = False
        scene = None  # built once, for whichever of the look-ahead and the filter reads it
        if lookahead is not None:
            scene = SceneSample.trusted(t, obstacles, self._desired_now[1][kernel.task_rows])
            if lookahead.before_step(t, q_row, v_row, scene) == "resumed":
                self._memory[0] = 0.0  # the paper's law afresh
            backup = lookahead.mode == BACKUP
        self._filtered = None
        leading = (1, 2, 1, float(t), _loop_kernel.EXTERNAL, DIVERGENCE_SPEED)  # n_steps = 1: no integration
        k, status = call_cached(_loop_kernel.run_bundled, self._runners, (*self._last_counts, backup),
                                (*leading, *arguments[backup]))
        if status == _loop_kernel.BAD_TORQUE:
            check_finite("controller torque", kernel.tau)
        if status == _loop_kernel.PYTHON_STEP:  # a pair only coal solves: the Python path, history handed over
            hand_history_to(controller, self._g_prev, self._memory)
            _, rec, record = reactive.step(t, q_row.copy(), v_row.copy())
            take_history_from(controller, self._g_prev, self._memory)
            self.python_steps += 1
            return (rec.tau if record is None else record.tau), record, True
        state.adopt_compiled_step(q_row, v_row, log.manipulability[1])
        tau = log.tau[1]
        if status == _loop_kernel.FILTER_STEP:  # the nominal is logged: the filter's QP, in Python
            safety = reactive.safety
            assert safety is not None
            if scene is None:
                scene = SceneSample.trusted(t, obstacles, self._desired_now[1][kernel.task_rows])
            self._filtered = safety.filter(state, scene, log.tau_nominal[1].copy(),
                                           keep_task=controller.has_task and not backup)
            log.record_safety(1, self._filtered)
        if lookahead is not None:
            lookahead.note_filter(bool(log.safety_intervened[1]) if self._filtered is None else self._filtered.intervened)
        return tau, self._filtered, False

    def last_records(self) -> tuple[StepRecord, SafetyRecord | None]:
        """The controller's and the filter's records of the last :meth:`compute` (copies): the
        controller's from its log row, the filter's from the compiled filter's own record (every
        field, the ones the log does not keep too: ``min_obstacle_distance``, ``dropped_rows``)."""
        kernel, log, measures = self._kernel_for(*self._last_counts)[:3]
        record = StepRecord(time=float(log.t[1]), tau=log.tau_nominal[1].copy(),
                            measure_values={name: float(measures[s, 1]) for s, name in enumerate(kernel.names)},
                            **{name: _row_value(getattr(log, name)[1]) for name in STEP_RECORD_FIELDS})
        if self.reactive.safety is None:
            return record, None
        if self._filtered is not None:
            return record, self._filtered
        bundles = kernel.safety[1]  # the buffers the step's filter wrote
        return record, record_from_kernel(log.tau_nominal[1], log.tau[1], bundles.record, bundles.active_rows)


def _row_value(value: Any) -> Any:
    """A log row's entry as its record holds it: an array copied, a number as a Python one."""
    return value.copy() if isinstance(value, np.ndarray) else value.item()
