"""What a call of the compiled step costs around its work, as ratios measured in one run.

- ``ReactiveController.compute``'s compiled call (``_loop_kernel.run_bundled`` on the Panda
  crossing scene's bundles, the paper's law) that runs no step, against the call that runs one.
- numba's cost of handing a tuple of arrays to a compiled callee: a call with 10, 50 and 150
  arrays, from compiled code (what ``run_bundled`` paid calling ``run_steps`` before session 21
  inlined it).

    python benchmarks/bench_step_call.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import literal_unroll, njit

from collidability import _loop_kernel
from collidability._kernel_cache import call_cached
from collidability.errors import DIVERGENCE_SPEED
from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import build_experiment


@njit(cache=True)
def _callee(arrays, k):
    total = k
    for a in literal_unroll(arrays):
        total += a.shape[0]
    return total


@njit(cache=True)
def _caller(arrays, calls):
    total = 0
    for k in range(calls):
        total += _callee(arrays, k)
    return total


def _per_call_us(fn, calls: int = 20_000) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def main() -> None:
    config = load_config(next(p for p in bundled_configs() if p.stem == "panda_crossing"))
    experiment = build_experiment(config)
    reactive = experiment.simulator.reactive
    q, v = experiment.q0.copy(), experiment.v0.copy()
    for i in range(100):
        reactive.compute(1e-3 * i, q, v)
    step = reactive.compiled_step()
    counts = step._last_counts  # the bundles compute built for this scene
    runners, arguments = step._runners, step._kernel_for(*counts)[-1][False]
    rows = []
    for label, k_stop in (("the call that runs no step", 1), ("the call that runs one step", 2)):
        call = (1, k_stop, 1, 0.2, _loop_kernel.EXTERNAL, DIVERGENCE_SPEED, *arguments)
        rows.append((label, _per_call_us(lambda call=call: call_cached(_loop_kernel.run_bundled, runners,
                                                                      (*counts, False), call))))
    print("| what | us | x the one-step call |")
    print("|---|---|---|")
    for label, us in rows:
        print(f"| {label} | {us:.2f} | {us / rows[1][1]:.2f} |")
    print("\n| arrays handed to a compiled callee | ns per call |")
    print("|---|---|")
    for n in (10, 50, 150):
        arrays = tuple(np.zeros(3) for _ in range(n))
        _caller(arrays, 1)
        start = time.perf_counter()
        _caller(arrays, 1)
        base = time.perf_counter() - start
        start = time.perf_counter()
        _caller(arrays, 100_001)
        ns = max((time.perf_counter() - start - base) / 100_000 * 1e9, 0.0)
        print(f"| {n} | {ns:.0f}{' (LLVM inlined the callee)' if ns < 5 else ''} |")


if __name__ == "__main__":
    main()
