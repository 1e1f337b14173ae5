"""Compiled integration of Eq. 40 for arms of revolute, prismatic and continuous joints.

:class:`ChainDynamics` copies a Pinocchio model's joint placements, axes and inertias into
arrays once; its :meth:`~ChainDynamics.step` is one compiled call per simulation step
(:func:`collidability.engines._chain_kernel.integrate_chain`: four articulated-body passes for
RK4), where :func:`collidability.simulation.integrate_step` makes a dozen Python calls into
Pinocchio. Pinocchio stays the model's source and the reference: ``tests/test_engines.py`` holds
the two to 1e-10 step by step on the paper arm, the Panda, the xArm7 and arms with continuous
joints (the Kinova, TIAGo's arm, PR2's), whose configuration ``(cos, sin)`` takes two entries of ``q``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError
from . import _chain_kernel

# Pinocchio joint models the kernel integrates: (kind, axis); 0 revolute, 1 prismatic, 2 continuous.
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_kind_and_axis(joint, q_neutral: np.ndarray) -> tuple[int, np.ndarray] | None:
    """``(kind, unit axis in the joint frame)`` of a joint the kernel takes, else ``None``.
    ``q_neutral`` is the model's neutral configuration (an unaligned joint's axis is read from
    its motion subspace there, since Pinocchio's Python API does not give every one's axis)."""
    name = joint.shortname()
    for prefix, kind in (("JointModelRUB", 2), ("JointModelR", 0), ("JointModelP", 1)):
        tail = name[len(prefix):]
        if name.startswith(prefix) and tail in _AXES:
            return kind, np.array(_AXES[tail])
    unaligned = {"JointModelRevoluteUnaligned": 0, "JointModelPrismaticUnaligned": 1,
                 "JointModelRevoluteUnboundedUnaligned": 2}
    if name in unaligned:
        data = joint.createData()
        joint.calc(data, q_neutral)
        subspace = np.asarray(data.S, dtype=float).ravel()  # (linear, angular)
        kind = unaligned[name]
        return kind, subspace[:3].copy() if kind == 1 else subspace[3:].copy()
    return None


def unsupported_reason(model: pin.Model) -> str | None:
    """Why :class:`ChainDynamics` cannot integrate ``model`` (``None``: it can)."""
    q_neutral = pin.neutral(model)
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if _joint_kind_and_axis(joint, q_neutral) is None:
            return (f"joint {model.names[jid]!r} is a {joint.shortname()}; the compiled path takes revolute, "
                    "prismatic and continuous joints only")
        previous = model.joints[jid - 1]
        idx_q = previous.idx_q + previous.nq if jid > 1 else 0
        if joint.idx_v != jid - 1 or joint.idx_q != idx_q:
            return f"joint {model.names[jid]!r} is not numbered in tree order (idx_q {joint.idx_q}, idx_v {joint.idx_v})"
    return None


class ChainDynamics:
    """Forward dynamics and one integration step of a Pinocchio ``model`` in compiled code.

    Raises :class:`CollidabilityError` naming the joint if the model has a joint other than a
    revolute, prismatic or continuous one (a free flyer, say), or joints out of tree order:
    :func:`unsupported_reason` says which, for callers that fall back to Pinocchio.
    """

    def __init__(self, model: pin.Model) -> None:
        reason = unsupported_reason(model)
        if reason is not None:
            raise CollidabilityError(f"compiled dynamics: {reason}")
        n = model.njoints
        self.nq, self.nv = model.nq, model.nv
        self.model_int = np.zeros((3, n), dtype=np.int64)
        self.model_int[0] = np.array(model.parents, dtype=np.int64)
        self.model_int[2, 1:] = [model.joints[jid].idx_q for jid in range(1, n)]
        self.model_float = np.zeros((n, _chain_kernel.MODEL_WIDTH))
        self.model_float[0, :3] = model.gravity.linear
        q_neutral = pin.neutral(model)
        for jid in range(1, n):
            placement = model.jointPlacements[jid]
            kind, axis = _joint_kind_and_axis(model.joints[jid], q_neutral)  # type: ignore[misc]
            self.model_int[1, jid] = kind
            row = self.model_float[jid]
            row[0:9] = np.asarray(placement.rotation).ravel()
            row[9:12] = placement.translation
            row[12:15] = axis
            row[15:51] = np.asarray(model.inertias[jid].matrix()).ravel()
        self.work = np.zeros((n, _chain_kernel.WORK_WIDTH))
        self.scratch = np.zeros(_chain_kernel.scratch_size(self.nv))

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``thetaddot = M^-1 (tau - N)`` (nv,), as ``pinocchio.aba``."""
        out = np.empty(self.nv)
        _chain_kernel.aba(self.model_int, self.model_float, self.work, self.scratch, np.asarray(q, float),
                          np.asarray(v, float), np.asarray(tau, float), out)
        return out

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float, method: str = "rk4"
             ) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` after ``dt`` [s] under ``tau`` held constant, as
        :func:`collidability.engines.integration.integrate_step` with the same ``method``."""
        q_next, v_next = np.empty(self.nq), np.empty(self.nv)
        _chain_kernel.integrate_chain(self.model_int, self.model_float, self.work, self.scratch, np.asarray(q, float),
                                      np.asarray(v, float), np.asarray(tau, float), float(dt), method == "rk4",
                                      q_next, v_next)
        return q_next, v_next
