"""The concurrent look-ahead's worker process: :class:`PredictionWorker`.

``lookahead.concurrent: true`` runs each prediction in a process forked once from the control
loop's. A control step only hands the prediction's arguments over (the state and the obstacle
blocks, pickled through a pipe) and a later one reads the answer, so that hand-over is what the
look-ahead adds to the steps that send or apply a prediction: about 30-100 us each on the Panda
crossing scene, most of it the cold caches of a path that runs once per check period (a shared
buffer in place of the pickling was tried, session 23: the same time in the loop, so not kept).
The supervisor hands the worker one prediction when it warms up, so that the first check's
step does not pay for the hand-over's first use.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

from ..errors import CollidabilityError


class Predictor(Protocol):
    """What the worker runs: :class:`collidability.control.lookahead.LookaheadSupervisor`."""

    failed_predictions: int

    def predicted_clearance(self, *arguments: Any) -> float: ...


class PredictionWorker:
    """Runs ``supervisor``'s predictions for ``concurrent: true``: in a forked process (``process``,
    a copy of the supervisor as it was at the fork, compiled kernels included), or, where a
    process cannot be forked (no ``fork`` start method, or this process is a daemon such as a
    pool's worker), in this process at :meth:`submit` (``inline``). The decisions are the same
    either way: they apply one period after the check. :meth:`result` returns ``(clearance [m],
    its wall time [s], whether the backup's run failed)``. The process exits with its parent, at
    :meth:`close`, or when the supervisor is collected."""

    def __init__(self, supervisor: Predictor) -> None:
        import multiprocessing

        global _FORKED_SUPERVISOR
        self.pending = False
        self._answer: tuple[float, float, bool] | None = None
        self.process = None
        if "fork" not in multiprocessing.get_all_start_methods() or multiprocessing.current_process().daemon:
            self.kind = "inline"
            self._supervisor: Predictor | None = supervisor
            return
        self.kind = "process"
        self._supervisor = None
        context = multiprocessing.get_context("fork")
        self._conn, child = context.Pipe()
        _FORKED_SUPERVISOR = supervisor  # the child finds it in its copy of this module
        try:
            self.process = context.Process(target=_serve_predictions, args=(child,), daemon=True,
                                           name="collidability-lookahead")
            self.process.start()
        finally:
            _FORKED_SUPERVISOR = None
        child.close()

    def submit(self, arguments: tuple) -> None:
        """Start one prediction (:meth:`LookaheadSupervisor.predicted_clearance`'s arguments)."""
        if self._supervisor is not None:
            self._answer = _predict(self._supervisor, arguments)
        else:
            self._conn.send(arguments)
        self.pending = True

    def result(self) -> tuple[float, float, bool]:
        """The submitted prediction's outcome; waits for it if the process has not answered yet."""
        if self._supervisor is not None:
            assert self._answer is not None
            out, self._answer = self._answer, None
        else:
            try:
                out = self._conn.recv()
            except EOFError as error:
                code = self.process.exitcode if self.process is not None else None
                raise CollidabilityError(f"the look-ahead's worker process ended (exit code {code})") from error
        self.pending = False
        return out

    def close(self) -> None:
        """Stop the process (after it answers what is pending)."""
        if self.process is None:
            return
        if self.process.is_alive():
            try:
                self._conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self.process.join(timeout=5.0)
            if self.process.is_alive():
                self.process.kill()
        self._conn.close()
        self.process = None


_FORKED_SUPERVISOR: Predictor | None = None  # set only while a worker is forked


def _predict(supervisor: Predictor, arguments: tuple) -> tuple[float, float, bool]:
    """One prediction: ``(clearance, wall time, whether the backup's run failed)``."""
    failed = supervisor.failed_predictions
    start = time.perf_counter()
    clearance = supervisor.predicted_clearance(*arguments)
    return clearance, time.perf_counter() - start, supervisor.failed_predictions > failed


def _serve_predictions(conn) -> None:
    """The forked worker's loop: predict on every request until ``None``."""
    supervisor = _FORKED_SUPERVISOR
    assert supervisor is not None
    while True:
        try:
            arguments = conn.recv()
        except EOFError:
            return
        if arguments is None:
            return
        conn.send(_predict(supervisor, arguments))
