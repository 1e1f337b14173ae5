"""The concurrent look-ahead's worker process: :class:`PredictionWorker`.

``lookahead.concurrent: true`` runs each prediction in a process forked once from the control
loop's. A control step only hands the prediction's arguments over and a later one reads the
answer, so that hand-over is what the look-ahead adds to the steps that send or apply a
prediction. It goes as raw bytes through two OS pipes, one ``os.write`` and one ``os.readv`` a
hand-over, with no pickling (:func:`encode_arguments`: the state and the sphere block as float64
in one reused buffer, half-spaces and primitives pickled; the answer as three numbers);
docs/safety.md gives its time. Where the control loop's process is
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

_RAW, _PICKLED, _STOP = b"R", b"P", b"S"  # a request's kind, its first byte
_FRAME = struct.Struct("<c3xI")  # a request's first 8 bytes: its kind and its whole length [bytes]
_HEADER = 4  # a raw request's leading float64s (after its frame): nq, nv, K, settled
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
        requests_in, self._requests = os.pipe()
        self._answers, answers_out = os.pipe()
        _FORKED_SUPERVISOR = supervisor  # the child finds it in its copy of this module
        try:
            self.process = context.Process(target=_serve_predictions, daemon=True, name="collidability-lookahead",
                                           args=(requests_in, answers_out, (self._requests, self._answers)))
            self.process.start()
        except BaseException:
            os.close(self._requests)  # no worker: this process's ends too
            os.close(self._answers)
            raise
        finally:
            _FORKED_SUPERVISOR = None
            os.close(requests_in)  # the child's ends: its exit is then this process's end of file
            os.close(answers_out)

    def submit(self, arguments: tuple) -> None:
        """Start one prediction (:meth:`LookaheadSupervisor.predicted_clearance`'s arguments)."""
        if self._supervisor is not None:
            self._answer = _predict(self._supervisor, arguments)
        else:
            message, self._request = encode_arguments(arguments, self._request)
            _write_all(self._requests, message)
        self.pending = True

    def result(self) -> tuple[float, float, bool]:
        """The submitted prediction's outcome; waits for it if the process has not answered yet."""
        if self._supervisor is not None:
            assert self._answer is not None
            out, self._answer = self._answer, None
        else:
            if not _read_exactly(self._answers, memoryview(self._reply)):
                code = None
                if self.process is not None:
                    self.process.join(timeout=1.0)  # its pipe closes as it exits: wait for the code
                    code = self.process.exitcode
                raise CollidabilityError(f"the look-ahead's worker process ended (exit code {code})")
            out = _ANSWER.unpack_from(self._reply)
        self.pending = False
        return out

    def close(self) -> None:
        """Stop the process (after it answers what is pending)."""
        if self.process is None:
            return
        if self.process.is_alive():
            try:
                _write_all(self._requests, _FRAME.pack(_STOP, _FRAME.size))
            except OSError:  # (a broken pipe included)
                pass
            self.process.join(timeout=5.0)
            if self.process.is_alive():
                self.process.kill()
        os.close(self._requests)
        os.close(self._answers)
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
        body = pickle.dumps(arguments, protocol=pickle.HIGHEST_PROTOCOL)
        return _FRAME.pack(_PICKLED, _FRAME.size + len(body)) + body, buffer
    nq, nv, K = len(q), len(v), len(radii)
    count = _HEADER + nq + nv + 7 * K
    size = _FRAME.size + 8 * count
    if len(buffer) < size:
        buffer = bytearray(size)
    _FRAME.pack_into(buffer, 0, _RAW, size)
    floats = np.frombuffer(buffer, dtype=np.float64, count=count, offset=_FRAME.size)
    floats[0], floats[1], floats[2], floats[3] = nq, nv, K, settled
    o = _HEADER
    floats[o:o + nq] = q
    floats[o + nq:o + nq + nv] = v
    o += nq + nv
    floats[o:o + 3 * K].reshape(K, 3)[:] = positions
    floats[o + 3 * K:o + 6 * K].reshape(K, 3)[:] = velocities
    floats[o + 6 * K:o + 7 * K] = radii
    return memoryview(buffer)[:size], buffer


def decode_arguments(message: bytes | bytearray) -> tuple | None:
    """The arguments of a request :func:`encode_arguments` made (``None``: the request to stop)."""
    kind = message[:1]
    if kind == _STOP:
        return None
    if kind == _PICKLED:
        return pickle.loads(message[_FRAME.size:])
    if kind != _RAW:
        raise CollidabilityError(f"the look-ahead's worker got a request it cannot read (kind {kind!r})")
    floats = np.frombuffer(message, dtype=np.float64, offset=_FRAME.size)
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


def _write_all(fd: int, message) -> None:
    """``message`` into the pipe ``fd`` (one ``os.write`` unless the pipe takes it in parts)."""
    view = memoryview(message)
    while len(view):
        view = view[os.write(fd, view):]


def _read_exactly(fd: int, view: memoryview) -> bool:
    """Fill ``view`` from the pipe ``fd`` (one ``os.readv`` unless it comes in parts); False at
    the end of file (the writer gone)."""
    while len(view):
        got = os.readv(fd, [view])
        if got == 0:
            return False
        view = view[got:]
    return True


def _serve_predictions(requests: int, answers: int, parents: tuple[int, int]) -> None:
    """The forked worker's loop: predict on every request read from the pipe ``requests`` and
    write its answer into ``answers``, until the request to stop or the end of file."""
    supervisor = _FORKED_SUPERVISOR
    assert supervisor is not None
    for fd in parents:  # the parent's ends: its exit is then this end of file
        os.close(fd)
    _keep_off_the_loop_cpus()
    frame = bytearray(_FRAME.size)
    while True:
        if not _read_exactly(requests, memoryview(frame)):
            return
        message = bytearray(_FRAME.unpack_from(frame)[1])
        message[:_FRAME.size] = frame
        if not _read_exactly(requests, memoryview(message)[_FRAME.size:]):
            return
        arguments = decode_arguments(message)
        if arguments is None:
            return
        _write_all(answers, _ANSWER.pack(*_predict(supervisor, arguments)))
