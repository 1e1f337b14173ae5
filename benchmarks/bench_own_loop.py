"""``ReactiveController.compute`` as a user's own loop calls it (issue 23's table): the Panda
crossing scene, 3 s at 1 kHz, integrated with ``integrate_step``, each call timed alone
(:func:`collidability.experiment.latency.measure_latency`, what ``collidability latency`` runs).
Ratios are to one ``computeAllTerms`` pass timed in the same run; with pin-pink installed
(``pip install 'collidability[bench]'``) its ``solve_ik`` with 10 barriers is timed beside it.

Goals (issue 23): the paper's law p50 <= 10x computeAllTerms; with the filter p50 <= 40x,
p99 <= 100x and p50 <= 0.2x pink's barrier step; with the look-ahead, the max step <= 1.5x the
filter's own p99 (the spread look-ahead's rows: ``lookahead.spread_steps: 4`` and ``auto``; the
concurrent one's: ``lookahead.concurrent``, its predictions in a worker process, timed with the
loop paced in real time, as on a robot, beside the filter paced alike; both paced runs pin the
loop's process to one CPU, as a robot's control thread is, so the worker keeps to the others).
The workspace box's row (``controller.safety.workspace``, a ceiling 3.7 cm above the start) is
what a user's barrier costs: its rows in Python, each step's filter handed over to Python.

The worker's hand-over alone: :class:`PredictionWorker`'s ``submit`` (a request of 7 joints and 4
spheres, encoded) and ``result`` (its answer, there already), 200 times 20 ms apart, against the
same request encoded and carried by ``multiprocessing``'s ``Connection`` to an echoing process
(what the worker used before its raw pipes).

Run: python benchmarks/bench_own_loop.py [--duration S]
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import struct
import time

import numpy as np
from _common import panda_scene
from bench_control_step import pink_step_us

from collidability.experiment.config import WorkspaceConfig, load_config
from collidability.experiment.latency import measure_latency
from collidability.robot_registry import bundled_data_dir


@contextlib.contextmanager
def _one_cpu():
    """This process on its lowest CPU while inside (as a robot's control thread is pinned), where
    it may run on two or more; as it was after."""
    allowed = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    if len(allowed) < 2:
        yield
        return
    os.sched_setaffinity(0, {min(allowed)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


class _AnsweringPredictor:
    """A stand-in supervisor that answers at once: the hand-over alone is timed."""

    failed_predictions = 0

    def predicted_clearance(self, *arguments) -> float:
        return 0.0


def _echo(conn) -> None:
    answer = struct.pack("<dd?", 0.0, 0.0, False)
    while conn.recv_bytes()[:1] != b"S":
        conn.send_bytes(answer)


def _handover_us(count: int = 200, pause_s: float = 0.02) -> list[tuple[str, float, float]]:
    """``(what, p50 [us], max [us])`` of the worker's submit and result, and of ``Connection``'s
    send_bytes and recv_bytes_into for the same bytes, the loop's process on one CPU."""
    from collidability.control.prediction_worker import PredictionWorker, encode_arguments

    rng = np.random.default_rng(0)
    arguments = (rng.normal(size=7), rng.normal(size=7), rng.normal(size=(4, 3)), rng.normal(size=(4, 3)),
                 np.full(4, 0.05), 0.0, None, None)
    worker = PredictionWorker(_AnsweringPredictor())
    ours, theirs = multiprocessing.get_context("fork").Pipe()
    echo = multiprocessing.get_context("fork").Process(target=_echo, args=(theirs,), daemon=True)
    echo.start()
    buffer = bytearray(8)
    reply = bytearray(struct.calcsize("<dd?"))
    times: dict[str, list[float]] = {"submit": [], "result": [], "send_bytes": [], "recv_bytes_into": []}

    def timed(name, fn):
        start = time.perf_counter()
        fn()
        times[name].append((time.perf_counter() - start) * 1e6)

    try:
        for _ in range(count):
            timed("submit", lambda: worker.submit(arguments))
            time.sleep(pause_s)
            timed("result", worker.result)
            timed("send_bytes", lambda: ours.send_bytes(encode_arguments(arguments, buffer)[0]))
            time.sleep(pause_s)
            timed("recv_bytes_into", lambda: (ours.recv_bytes_into(reply), struct.unpack_from("<dd?", reply)))
    finally:
        worker.close()
        ours.send_bytes(b"S")
        echo.join(timeout=5.0)
    labels = {"submit": "worker submit (raw pipe)", "result": "worker result (raw pipe)",
              "send_bytes": "encode_arguments + Connection.send_bytes",
              "recv_bytes_into": "Connection.recv_bytes_into + unpack"}
    return [(labels[name], float(np.median(t)), float(np.max(t))) for name, t in times.items()]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=3.0)
    duration = parser.parse_args().duration
    config = load_config(bundled_data_dir("configs") / "panda_crossing.yaml")
    rows = [("compute, the paper's law", measure_latency(config, safety=False, duration=duration)),
            ("compute, with the filter", measure_latency(config, safety=True, lookahead=False, duration=duration)),
            ("compute, filter and look-ahead", measure_latency(config, safety=True, lookahead=True,
                                                                duration=duration))]
    concurrent = config.model_copy(deep=True)  # the prediction in a worker process, decided one period late
    concurrent.controller.safety.lookahead.concurrent = True
    with _one_cpu():
        rows.append(("compute, look-ahead concurrent (paced)", measure_latency(
            concurrent, safety=True, lookahead=True, duration=duration, paced=True)))
        rows.append(("compute, with the filter (paced)", measure_latency(config, safety=True, lookahead=False,
                                                                         duration=duration, paced=True)))
    workcell = config.model_copy(deep=True)  # a user's barrier: its rows in Python, the rest compiled
    workcell.controller.safety.workspace = WorkspaceConfig(upper=[None, None, 0.45], margin=0.005)
    rows.append(("compute, filter and a workspace box", measure_latency(workcell, safety=True, lookahead=False,
                                                                       duration=duration)))
    for steps in (4, "auto"):
        spread = config.model_copy(deep=True)
        spread.controller.safety.lookahead.spread_steps = steps
        rows.append((f"compute, look-ahead with spread_steps {steps}",
                     measure_latency(spread, safety=True, lookahead=True, duration=duration)))
    floor = rows[0][1].floor_us
    print(f"Panda crossing, {duration:g} s at 1 kHz; computeAllTerms {floor:.1f} us")
    print("| step | p50 [us] | p99 [us] | max [us] | p50 / computeAllTerms | p99 / computeAllTerms | misses at 1 kHz |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows:
        p50, p99, top = r.percentile(50), r.percentile(99), float(r.step_us.max())
        print(f"| {name} | {p50:.0f} | {p99:.0f} | {top:.0f} | {p50 / r.floor_us:.0f} | {p99 / r.floor_us:.0f} | "
              f"{r.misses} of {len(r.step_us)} |")
    pink = pink_step_us(panda_scene()[0])
    filtered = rows[1][1]
    if pink is not None:
        print(f"| pink solve_ik, 10 barriers | {pink:.0f} | | | {pink / floor:.0f} | | |")
        print(f"filter p50 / pink: {filtered.percentile(50) / pink:.2f} (goal <= 0.2)")
    print(f"workspace box p50 / filter p50: {rows[5][1].percentile(50) / filtered.percentile(50):.2f}")
    for row in (2, 6, 7):
        print(f"{rows[row][0]}: max / filter p99: {float(rows[row][1].step_us.max()) / filtered.percentile(99):.1f} "
              "(goal <= 1.5)")
    paced = rows[4][1]
    print(f"{rows[3][0]}: max / paced filter p99: {float(rows[3][1].step_us.max()) / paced.percentile(99):.1f}, "
          f"p99 / paced filter p99: {rows[3][1].percentile(99) / paced.percentile(99):.2f} (goal: max <= 1.5); "
          f"the paced filter's own max / its p99: {float(paced.step_us.max()) / paced.percentile(99):.1f}; "
          f"max / the paced filter's own max: {float(rows[3][1].step_us.max()) / float(paced.step_us.max()):.2f}")
    with _one_cpu():
        handover = _handover_us()
    print("\nThe worker's hand-over alone (200 times, 20 ms apart)\n| call | p50 [us] | max [us] |\n|---|---|---|")
    for name, p50, top in handover:
        print(f"| {name} | {p50:.1f} | {top:.1f} |")


if __name__ == "__main__":
    main()
