"""The safety filter's QP: quadprog, the compiled active-set solver and proxsuite on the same problems.

The problems are the QPs the filter solved in closed loop on the Panda crossing scene (2 s, the
safety filter on, its Python step with quadprog, whose :class:`SlotQP` is captured), in order. quadprog and ``active_set`` (the compiled Goldfarb-Idnani,
:mod:`collidability.control._qp_kernel`) solve each from scratch; proxsuite is warm-started from
the previous solution (as the filter runs it). Printed: median time per solve [us], the ratio to
quadprog in the same run, and how far each solver's joint accelerations are from quadprog's.
Run: python benchmarks/bench_safety_qp.py
"""

from __future__ import annotations

import time

import numpy as np

import collidability.control.safety_qp as safety_qp
from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import build_experiment


def captured_problems(duration: float = 2.0) -> list[tuple[np.ndarray, ...]]:
    problems = []
    original = safety_qp.SlotQP.solve

    def capture(self, *args):
        out = original(self, *args)
        problems.append((self.H.copy(), self.g.copy(), self.C.copy(), self.l.copy(), self.u.copy(), self.nv))
        return out

    safety_qp.SlotQP.solve = capture
    try:
        config = load_config([p for p in bundled_configs() if p.stem == "panda_crossing"][0])
        config.controller.safety.solver = "quadprog"  # the Python filter, whose SlotQP is captured
        experiment = build_experiment(config, duration=duration, safety=True)
        experiment.simulator.run(experiment.q0, experiment.v0, duration)
    finally:
        safety_qp.SlotQP.solve = original
    return problems


def time_solver(problems, solver: str) -> tuple[np.ndarray, list[np.ndarray], int]:
    qp = safety_qp.SlotQP(problems[0][5], 4, 1.0, solver, 1e-9)
    times, solutions, failures = [], [], 0
    for H, g, C, lo, up, _ in problems:
        if qp.H.shape != H.shape:  # another slot count: a new QP, as the filter keeps one per size
            qp = safety_qp.SlotQP(problems[0][5], (H.shape[0] - 2 * problems[0][5]), 1.0, solver, 1e-9)
        qp.H, qp.g, qp.C, qp.l, qp.u = H, g, C, lo, up
        qp.z = np.zeros(len(lo))
        start = time.perf_counter()
        x, failed = qp.solve_filled()
        times.append(time.perf_counter() - start)
        failures += int(failed)
        solutions.append(x)
    return np.array(times) * 1e6, solutions, failures


def main() -> None:
    problems = captured_problems()
    sizes = sorted({p[0].shape[0] for p in problems})
    print(f"{len(problems)} QPs from the Panda crossing scene with the safety filter on; variables {sizes}")
    time_solver(problems[:5], "active_set")  # its first call compiles
    nv = problems[0][5]
    results = {solver: time_solver(problems, solver) for solver in ("quadprog", "active_set", "proxsuite")}
    quad_us, quad_x, _ = results["quadprog"]
    print("| solver | median [us] | p90 [us] | / quadprog (median) | failures | largest qddot gap to quadprog [rad/s^2] |")
    print("|---|---|---|---|---|---|")
    for name, (us, xs, failed) in results.items():
        gap = max(np.abs(a[:nv] - b[:nv]).max() for a, b in zip(quad_x, xs))
        print(f"| {name} | {np.median(us):.1f} | {np.percentile(us, 90):.1f} | {np.median(us) / np.median(quad_us):.2f} "
              f"| {failed} | {gap:.1e} |")


if __name__ == "__main__":
    main()
