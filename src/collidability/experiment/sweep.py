"""Scenario sweeps: randomised scenes from a base config, run in parallel, aggregated.

Runs go through any ``concurrent.futures.Executor``: a local process pool, or a Dask
distributed cluster through ``Client.get_executor()``, with no Dask-specific sweep code.
Each (scene, measure) run writes ``runs/<scene>_<measure>.json``; a re-run skips the runs
already there, so an interrupted sweep resumes. Tables leave out wall-clock columns, so
the same seed gives identical tables.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

from ..errors import CollidabilityError
from .config import ExperimentConfig, config_from_dict
from .run_store import (
    base_config_key,
    check_owner,
    collect_rows,
    run_key,
    run_path,
    stored_run,
    write_json_atomically,
    write_table,
)
from .scene_families import FAMILIES, SceneDraw, generate_scenes
from .sweep_report import write_report


def run_one(scene_index: int, config: dict, measure: str, source: str | None,
            family: str = "collision_course") -> dict:
    """One (scene, measure) run; never raises: failures come back as a row with ``error``.

    ``measure`` is a variant name (``collidability``, ``collidability+safety``, ``escape``, ...; see
    :class:`collidability.experiment.variants.Variant`); a plain name runs the paper's law alone.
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


INFRASTRUCTURE_RETRIES = 2  # fresh pools for runs lost to a broken pool or a dead worker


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
    from .run import check_writable
    from .variants import parse_variant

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
