"""``ReactiveController.compute`` runs the simulator's compiled step; ``step`` (the per-step Python
path) is its reference. Driven as a user's own loop drives it: ``integrate_step`` between calls,
the same state sequence fed to both."""

import dataclasses

import numpy as np
import pytest

from collidability import _loop_kernel
from collidability.compiled_loop import CompiledStep
from collidability.control.reactive import ReactiveController
from collidability.errors import CollidabilityError, InvalidState
from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import build_experiment, load_controller
from collidability.simulation import integrate_step


def _config(stem: str):
    return load_config([p for p in bundled_configs() if p.stem == stem][0])


def _pair(stem: str, **kwargs):
    """Two controllers of one config: the compiled one, and the reference (compiled=False)."""
    out = []
    for compiled in (True, False):
        reactive = build_experiment(_config(stem), **kwargs).simulator.reactive
        reactive.compiled = compiled
        out.append(reactive)
    return out


def _drive(controllers, experiment_q0, experiment_v0, steps: int, dt: float, live=None):
    """Feed both controllers the reference's own trajectory; yield each step's two torques."""
    compiled, reference = controllers
    model = reference.robot.model
    data = model.createData()
    q, v = experiment_q0.copy(), experiment_v0.copy()
    for k in range(steps):
        t = k * dt
        if live is not None:
            for c in controllers:
                c.set_obstacles(*live(t))
        tau_c = compiled.compute(t, q, v)
        tau_r = reference.compute(t, q, v)
        yield k, tau_c, tau_r
        q, v = integrate_step(model, data, q, v, tau_r, dt)


def _same_records(a, b, scale: float) -> None:
    """Two records (``StepRecord`` or ``SafetyRecord``) of one step, field by field: the same
    flags and counts, the same numbers to rounding (torques relative to ``scale``), the solve
    time aside."""
    for name in (f.name for f in dataclasses.fields(b)):
        x, y = getattr(a, name), getattr(b, name)
        if name in ("solve_time_us", "measure_values"):
            continue
        if isinstance(y, np.ndarray):
            np.testing.assert_allclose(x, y, rtol=1e-8, atol=1e-8 * scale, err_msg=name)
        elif isinstance(y, float):
            assert x == pytest.approx(y, rel=1e-8, abs=1e-8 * scale), name
        else:
            assert x == y, name


@pytest.mark.parametrize("stem, kwargs", [("choi_kim_4link", {}), ("panda_crossing", {}),
                                          ("panda_crossing", {"measure": "min_distance"}),
                                          ("panda_crossing", {"safety": True}),
                                          ("xarm7_crossing", {"safety": True, "lookahead": True}),
                                          ("choi_kim_4link", {"escape": True}),
                                          ("kinova_crossing", {"safety": True})])  # continuous joints
def test_compute_is_the_compiled_step_and_matches_the_python_step(stem, kwargs):
    experiment = build_experiment(_config(stem), **kwargs)
    compiled, reference = _pair(stem, **kwargs)
    steps = 1500
    worst = 0.0
    for k, tau_c, tau_r in _drive((compiled, reference), experiment.q0, experiment.v0, steps,
                                  experiment.config.simulation.dt):
        worst = max(worst, float(np.abs(tau_c - tau_r).max() / (1.0 + np.abs(tau_r).max())))
        if k % 300 == 0:  # the records read back from the kernel's row agree with the reference's
            a, b = compiled.last_step, reference.last_step
            np.testing.assert_allclose(a.error, b.error, atol=1e-10)
            np.testing.assert_allclose(a.tau_N_applied, b.tau_N_applied, atol=1e-8 * (1 + np.abs(b.tau).max()))
            assert a.measure_values.keys() == b.measure_values.keys()
            assert a.measure_values == pytest.approx(b.measure_values, rel=1e-8, abs=1e-9)
            _same_records(a, b, scale=1.0 + np.abs(b.tau).max())
            assert (compiled.last_safety is None) == (reference.last_safety is None)
            if reference.last_safety is not None:  # every field, the ones the log does not keep too
                _same_records(compiled.last_safety, reference.last_safety, scale=1.0 + np.abs(b.tau).max())
    assert worst <= 1e-9
    assert compiled.compiled_reason is None and isinstance(compiled.compiled_step(), CompiledStep)
    assert reference._compiled is None  # the reference never built it
    # after the first call, compute calls run_bundled's compiled overload itself (no typing of its
    # arguments), on the bundles held as one StepBundles object
    runners = compiled.compiled_step()._runners
    assert runners and all(r is not _loop_kernel.run_bundled for r in runners.values())


def test_live_obstacles_and_a_changing_count_run_compiled_and_match():
    experiment = build_experiment(_config("panda_crossing"), safety=True)
    controllers = _pair("panda_crossing", safety=True)
    rng = np.random.default_rng(1)
    centre = experiment.simulator.state.update(experiment.q0, experiment.v0).ee_position.copy()

    def live(t):
        count = 3 if t < 0.3 else 5
        start = centre + np.array([0.0, 0.5, 0.1]) + np.arange(count)[:, None] * np.array([0.0, 0.0, 0.12])
        velocity = np.tile([0.0, -0.5, 0.0], (count, 1))
        return start + velocity * t, velocity, 0.04

    worst = 0.0
    for _, tau_c, tau_r in _drive(controllers, experiment.q0, experiment.v0, 700, 1e-3, live):
        worst = max(worst, float(np.abs(tau_c - tau_r).max() / (1.0 + np.abs(tau_r).max())))
    assert worst <= 1e-9
    # (spheres, half-spaces, primitives, the primitive sizes' width)
    assert set(controllers[0].compiled_step()._kernels) == {(3, 0, 0, 3), (5, 0, 0, 3)}
    assert rng is not None


def test_what_compute_cannot_compile_runs_the_python_path_and_says_why():
    reactive = load_controller(_config("panda_crossing"))
    reactive.state.backend = "python"  # as a state on Pinocchio's own calls reports itself
    q = build_experiment(_config("panda_crossing")).q0
    reactive.compute(0.0, q, np.zeros(7))
    assert reactive.compiled_reason == "the robot state runs Pinocchio's Python calls"


def test_compute_refuses_non_finite_inputs_on_the_compiled_path():
    reactive = load_controller(_config("panda_crossing"))
    q = build_experiment(_config("panda_crossing")).q0
    with pytest.raises(InvalidState, match="the time t"):
        reactive.compute(float("inf"), q, np.zeros(7))
    with pytest.raises(InvalidState, match="v has non-finite entries"):
        reactive.compute(0.0, q, np.full(7, np.nan))
    bad = q.copy()
    bad[3] = -np.inf
    with pytest.raises(InvalidState, match=r"q has non-finite entries at indices \[3\]"):
        reactive.compute(0.0, bad, np.zeros(7))
    with pytest.raises(InvalidState, match=r"q must have shape \(7,\), got \(6,\)"):
        reactive.compute(0.0, q[:6], np.zeros(7))
    with pytest.raises(InvalidState, match=r"v must have shape \(7,\), got \(7, 1\)"):
        reactive.compute(0.0, q, np.zeros((7, 1)))
    reactive.compute(0.0, q, np.zeros(7))  # and it runs on after the refusals
    assert np.all(np.isfinite(reactive.last_step.tau))


def test_the_old_config_constructor_names_its_replacement():
    with pytest.raises(CollidabilityError, match=r"moved to collidability.load_controller\(config"):
        ReactiveController.from_config("configs/panda_crossing.yaml", safety=True)
