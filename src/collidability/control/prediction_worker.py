"""The concurrent look-ahead's worker process: :class:`PredictionWorker`.

``lookahead.concurrent: true`` runs each prediction in a process forked once from the control
loop's. A control step only hands the prediction's arguments over and a later one reads the
answer, so that hand-over is what the look-ahead adds to the steps that send or apply a
prediction. It goes as raw bytes through a pipe, with no pickling (:func:`encode_arguments`: the
state and the sphere block as float64 in one reused buffer, half-spaces and primitives pickled;
the answer as three numbers); docs/safety.md gives its time. Where the control loop's process is
pinned to some CPUs (a robot's control thread usually is), the worker keeps to the others. The
supervisor hands the worker one prediction when it warms up, so that the first check's step
does not pay for the hand-over's first use.
"""

from __future__ import annotations

import os
import pickle
import struct
import time
from typing import Any, Protocol

import numpy as np

from ..errors import CollidabilityError

_RAW, _PICKLED, _STOP = b"R", b"P", b"S"  # a request's first byte
_HEADER = 4  # a raw request's leading float64s: nq, nv, K, settled (after 8 bytes of kind and padding)
_ANSWER = struct.Struct("<dd?")  # clearance [m], its wall time [s], whether the backup's run failed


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
        self._request = bytearray(8)  # the raw request's buffer, grown to the largest request
        self._reply = bytearray(_ANSWER.size)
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
            message, self._request = encode_arguments(arguments, self._request)
            self._conn.send_bytes(message)
        self.pending = True

    def result(self) -> tuple[float, float, bool]:
        """The submitted prediction's outcome; waits for it if the process has not answered yet."""
        if self._supervisor is not None:
            assert self._answer is not None
            out, self._answer = self._answer, None
        else:
            try:
                self._conn.recv_bytes_into(self._reply)
                out = _ANSWER.unpack_from(self._reply)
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
                self._conn.send_bytes(_STOP)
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


def encode_arguments(arguments: tuple, buffer: bytearray) -> tuple[memoryview | bytes, bytearray]:
    """A prediction request as bytes: ``(message, the buffer)``. Without half-spaces and primitives
    (the last two arguments ``None``) the state and the spheres go as float64 into ``buffer``
    (grown where too small, and returned), with no pickling; otherwise the whole tuple is
    pickled. :func:`decode_arguments` reads either."""
    q, v, positions, velocities, radii, settled, planes, boxes = arguments
    if planes is not None or boxes is not None:
        return _PICKLED + pickle.dumps(arguments, protocol=pickle.HIGHEST_PROTOCOL), buffer
    nq, nv, K = len(q), len(v), len(radii)
    count = _HEADER + nq + nv + 7 * K
    if len(buffer) < 8 + 8 * count:
        buffer = bytearray(8 + 8 * count)
    buffer[0:1] = _RAW
    floats = np.frombuffer(buffer, dtype=np.float64, count=count, offset=8)
    floats[0], floats[1], floats[2], floats[3] = nq, nv, K, settled
    o = _HEADER
    floats[o:o + nq] = q
    floats[o + nq:o + nq + nv] = v
    o += nq + nv
    floats[o:o + 3 * K].reshape(K, 3)[:] = positions
    floats[o + 3 * K:o + 6 * K].reshape(K, 3)[:] = velocities
    floats[o + 6 * K:o + 7 * K] = radii
    return memoryview(buffer)[:8 + 8 * count], buffer


def decode_arguments(message: bytes) -> tuple | None:
    """The arguments of a request :func:`encode_arguments` made (``None``: the request to stop)."""
    kind = message[:1]
    if kind == _STOP:
        return None
    if kind == _PICKLED:
        return pickle.loads(message[1:])
    if kind != _RAW:
        raise CollidabilityError(f"the look-ahead's worker got a request it cannot read (kind {kind!r})")
    floats = np.frombuffer(message, dtype=np.float64, offset=8)
    nq, nv, K = int(floats[0]), int(floats[1]), int(floats[2])
    o = _HEADER + nq + nv
    return (floats[_HEADER:_HEADER + nq].copy(), floats[_HEADER + nq:o].copy(),
            floats[o:o + 3 * K].reshape(K, 3).copy(), floats[o + 3 * K:o + 6 * K].reshape(K, 3).copy(),
            floats[o + 6 * K:o + 7 * K].copy(), float(floats[3]), None, None)


def _keep_off_the_loop_cpus() -> None:
    """Where the control loop's process is pinned to some CPUs, run on the others (the forked
    worker inherits the loop's set); unpinned, or where that fails, as it is."""
    try:
        loop = os.sched_getaffinity(0)
        others = set(range(os.cpu_count() or 1)) - loop
        if others:
            os.sched_setaffinity(0, others)
    except (AttributeError, OSError):  # no affinity on this platform, or CPUs this process may not use
        pass


def _serve_predictions(conn) -> None:
    """The forked worker's loop: predict on every request until the request to stop."""
    supervisor = _FORKED_SUPERVISOR
    assert supervisor is not None
    _keep_off_the_loop_cpus()
    while True:
        try:
            arguments = decode_arguments(conn.recv_bytes())
        except EOFError:
            return
        if arguments is None:
            return
        conn.send_bytes(_ANSWER.pack(*_predict(supervisor, arguments)))
