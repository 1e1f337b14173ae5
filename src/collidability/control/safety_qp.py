"""The safety filter's QP (:class:`SlotQP`, its arrays preallocated per pair-row count) and the
lexicographic solve of ``priority: safety`` (:func:`strict_safety`); the filter's docstring
(:mod:`collidability.control.safety`) states the problem."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._qp_kernel import SOLVED, solve_qp
from .barrier_rows import INFINITE_BOUND  # noqa: F401 - this module's interface too
from .safety_settings import SLACK_TOLERANCE

SLACK_CURVATURE = 1.0  # the slacks' small quadratic cost (their weight is linear)
ACTIVE_TOLERANCE = 1e-7  # a row binds within this (relative) of its bound (row_values)
# the active-set solvers' margin on the lexicographic solve's slack caps [row units]: with caps exactly
# at the least slack quadprog found them "inconsistent" on some steps; proxsuite takes them exactly
CAP_MARGIN = 1e-9


def slot_sizes(max_rows: int) -> list[int]:
    """Pair-slot counts of the QPs kept: 4, 8, 16, ... up to ``max_rows``."""
    sizes = [4]
    while sizes[-1] < max_rows:
        sizes.append(min(2 * sizes[-1], max_rows))
    return sizes


class SlotQP:
    """The filter's QP with ``slots`` pair rows, its arrays preallocated.

    Variables ``x = [qddot (nv), s_joint (nv), s_pair (slots)]``, slacks ``>= 0``. Rows, in order:
    torque ``M qddot`` (nv); joint upper ``qddot - s_joint <= hi`` (nv); joint lower
    ``qddot + s_joint >= lo`` (nv); pairs ``jacobian qddot + s_pair >= lower`` (slots; unused
    ones free); slacks ``>= 0`` (nv + slots). Cost:
    ``1/2 (qddot - a_nom)^T (M + w_t J^T J) (qddot - a_nom) + w_j sum s_joint + w_p sum s_pair
    + SLACK_CURVATURE / 2 |s|^2``, constants dropped: the task term is ``w_t |J (qddot - a_nom)|^2``
    (the task's deviation from the nominal's task acceleration). The slacks' cost is linear, an
    exact penalty: a slack stays exactly 0 whenever its row can be kept at a marginal cost below
    its weight, so slack means a row truly gave way. The small quadratic term keeps the Hessian
    positive definite.
    """

    def __init__(self, nv: int, slots: int, joint_weight: float, solver: str, tolerance: float) -> None:
        n, n_in = 2 * nv + slots, 4 * nv + 2 * slots
        self.nv, self.slots = nv, slots
        self.H = np.zeros((n, n))
        self.H[np.arange(nv, n), np.arange(nv, n)] = SLACK_CURVATURE
        self.g = np.zeros(n)
        self.g[nv:] = joint_weight  # pair slots get their weights per solve
        self.A, self.b = np.zeros((0, n)), np.zeros(0)
        self.C = np.zeros((n_in, n))
        eye = np.arange(nv)
        self.C[nv + eye, eye] = 1.0
        self.C[nv + eye, nv + eye] = -1.0
        self.C[2 * nv + eye, eye] = 1.0
        self.C[2 * nv + eye, nv + eye] = 1.0
        self.C[3 * nv + np.arange(slots), 2 * nv + np.arange(slots)] = 1.0
        self.C[3 * nv + slots + np.arange(nv + slots), nv + np.arange(nv + slots)] = 1.0
        self.l, self.u = np.full(n_in, -INFINITE_BOUND), np.full(n_in, INFINITE_BOUND)
        self.l[3 * nv + slots:] = 0.0
        self.solver, self.tolerance = solver, tolerance
        self.qp: Any = None  # a proxsuite dense QP, once proxsuite has solved one
        self.x: np.ndarray | None = None
        self.z = np.zeros(n_in)

    def solve(self, M, N, tau_nom, a_nom, J, task_weight, limit, joint_lo, joint_hi, jac, lower, pair_weights,
              slack_caps=None):
        """Fill the arrays and solve; returns ``(x, failed)``. ``slack_caps``: (nv + slots,) upper
        bounds on the slacks (none by default)."""
        nv, H, g, C, slots = self.nv, self.H, self.g, self.C, self.slots
        P = len(lower)
        g[2 * nv: 2 * nv + P] = pair_weights
        H[:nv, :nv] = M
        if J is not None:
            H[:nv, :nv] += task_weight * (J.T @ J)
        g[:nv] = -(H[:nv, :nv] @ a_nom)
        C[:nv, :nv] = M
        self.l[:nv], self.u[:nv] = -limit - N, limit - N
        self.u[nv: 2 * nv] = joint_hi
        self.l[2 * nv: 3 * nv] = joint_lo
        rows = slice(3 * nv, 3 * nv + slots)
        C[rows, :nv] = 0.0
        C[3 * nv: 3 * nv + P, :nv] = jac
        self.l[rows] = -INFINITE_BOUND
        self.l[3 * nv: 3 * nv + P] = lower
        self.u[3 * nv + slots:] = INFINITE_BOUND if slack_caps is None else slack_caps
        x, failed = self.solve_filled()
        if failed and not np.all(np.isfinite(x)):
            x = np.concatenate([a_nom, np.zeros(len(g) - nv)])
        self.x = x
        return x, failed

    def row_values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(torque rows, joint rows, pair rows)`` binding at ``x`` (boolean, nv, nv, slots)."""
        values = self.C @ x
        lo, up = self.l, self.u
        binding = (values - lo <= ACTIVE_TOLERANCE * (1 + np.abs(lo))) | (up - values <= ACTIVE_TOLERANCE * (1 + np.abs(up)))
        nv = self.nv
        return binding[:nv], binding[nv: 2 * nv] | binding[2 * nv: 3 * nv], binding[3 * nv: 3 * nv + self.slots]

    def solve_filled(self) -> tuple[np.ndarray, bool]:
        """Solve the QP as its arrays stand, with the solver asked for: ``(x, failed)``."""
        if self.solver == "proxsuite":
            return self._proxsuite()
        if self.solver == "quadprog":
            return self._quadprog()
        return self._active_set()

    def _active_set(self) -> tuple[np.ndarray, bool]:
        """The compiled Goldfarb-Idnani solver (:func:`collidability.control._qp_kernel.solve_qp`)."""
        x = np.empty(len(self.g))
        status = solve_qp(self.H, self.g, self.C, self.l, self.u, x, self.z)
        return x, status != SOLVED

    def _quadprog(self) -> tuple[np.ndarray, bool]:
        """quadprog on ``C x >= l`` and ``-C x >= -u`` (finite bounds only)."""
        import quadprog

        lo, hi = self.l > -INFINITE_BOUND / 2, self.u < INFINITE_BOUND / 2
        rows = np.concatenate([self.C[lo], -self.C[hi]])
        bounds = np.concatenate([self.l[lo], -self.u[hi]])
        try:
            x, _, _, _, multipliers, _ = quadprog.solve_qp(self.H, -self.g, rows.T, bounds, 0)
        except ValueError:  # "constraints are inconsistent": cannot happen with the slacks, but never raise
            return np.full(len(self.g), np.nan), True
        self.z[:] = 0.0
        self.z[lo] -= multipliers[: lo.sum()]
        self.z[hi] += multipliers[lo.sum():]
        return x, False

    def _proxsuite(self) -> tuple[np.ndarray, bool]:
        from proxsuite import proxqp

        H, g, C = self.H, self.g, self.C
        if self.qp is None:
            qp = proxqp.dense.QP(len(g), 0, len(self.l))
            qp.settings.eps_abs = self.tolerance
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = 1000
            qp.init(H, g, self.A, self.b, C, self.l, self.u)
            qp.solve()
            # warm-start from the last solution from now on (set only after a first solve:
            # proxsuite 0.8 crashes when this is set before any result exists)
            qp.settings.initial_guess = proxqp.WARM_START_WITH_PREVIOUS_RESULT
            self.qp = qp
        else:
            self.qp.update(H, g, self.A, self.b, C, self.l, self.u)
            self.qp.solve()
        results = self.qp.results
        x = results.x.copy()
        self.z[:] = results.z
        failed = results.info.status != proxqp.PROXQP_SOLVED or not np.all(np.isfinite(x))
        if failed:
            self.qp = None  # start afresh next time
        return x, failed


def strict_safety(qp: SlotQP, problem: tuple[Any, ...], x: np.ndarray) -> tuple[np.ndarray, bool, bool]:
    """The lexicographic solve of a step whose rows gave way (module docstring): the least
    slack without the task, then the task's cost with every slack capped at it.

    Returns ``(x, failed, strict)``: ``strict`` when ``x`` comes from ``qp`` (else it is the
    first solution, whose rows gave way only as far as they had to); ``failed`` when the solver
    could not solve the capped problem (then ``x`` is the least-slack solution)."""
    M, N, tau_nom, a_nom, task_jacobian, task_weight, limit, joint_lo, joint_hi, jac, lower, weights = problem
    nv, P = qp.nv, len(lower)

    def solve(jacobian, caps=None):
        return qp.solve(M, N, tau_nom, a_nom, jacobian, task_weight, limit, joint_lo, joint_hi, jac, lower,
                        weights, slack_caps=caps)

    least, failed = solve(None)
    if failed:
        return x, False, False  # keep the first solution, which solved
    used = slice(nv, 2 * nv + P)
    if np.all(x[used] <= least[used] + SLACK_TOLERANCE):
        return x, False, False
    caps = np.full(len(x) - nv, INFINITE_BOUND)
    caps[: nv + P] = np.maximum(least[used], 0.0) + (CAP_MARGIN if qp.solver != "proxsuite" else 0.0)
    strict, failed = solve(task_jacobian, caps)
    if failed:  # the capped problem unsolved: the least-slack solution, solved again, and flagged
        return solve(None)[0], True, True
    return strict, False, True
