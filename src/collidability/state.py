"""Everything computed from (q, v) in one pass of Pinocchio, read by measures and controllers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ._kinematics_kernel import adopt_step, damped_pseudo_inverse, task_jacobian_derivative
from .engines._chain_kernel import joint_placements, state_terms
from .errors import CollidabilityError, check_finite
from .robot import Robot
from .vec3 import cross

if TYPE_CHECKING:
    from .engines.chain import ChainDynamics

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def motion_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spatial motion cross product ``a x b`` on the first axis (size 6: linear, angular).

    ``(v1, w1) x (v2, w2) = (w1 x v2 + v1 x w2, w1 x w2)``; broadcasts over trailing axes.
    """
    v1, w1 = a[:3], a[3:]
    v2, w2 = b[:3], b[3:]
    lin = cross(w1, v2, axis=0) + cross(v1, w2, axis=0)
    ang = cross(w1, w2, axis=0)
    return np.concatenate([lin, ang], axis=0)


class KernelBuffers(NamedTuple):
    """What the compiled step reads and writes of a :class:`RobotState` (its owner's bundle).

    Attributes:
        frame: (13,) the end-effector frame: its parent joint, then its placement in that joint's
            frame (rotation row-major, translation [m]).
        terms: the flat buffer the compiled pass writes: joint poses, ``M``, ``N``, the joint
            Jacobians and their rates, the frame's pose, Jacobian and drift (views of it are the
            state's arrays).
        ee_mask: (nv,) the joints that move the end-effector.
    """

    frame: np.ndarray
    terms: np.ndarray
    ee_mask: np.ndarray


@dataclass(frozen=True)
class DampingPolicy:
    """Damped least-squares pseudo-inverse below a manipulability threshold.

    ``J^+ = J^T (J J^T + lambda^2 I)^{-1}`` with
    ``lambda^2 = max_damping^2 (1 - (H / threshold)^2)`` when ``H = sqrt(det(J J^T)) < threshold``,
    else ``lambda = 0`` (the exact pseudo-inverse of Eq. 3). Units of ``max_damping`` follow J
    (m for a position task).
    """

    threshold: float = 1e-3
    max_damping: float = 0.05


class RobotState:
    """Kinematics and dynamics at (q, v), computed once by :meth:`update`.

    After ``update(q, v)`` (all in the world frame unless stated):

    - ``M`` (nv, nv): joint-space inertia from CRBA.
    - ``N`` (nv,): ``C(q, v) v + G(q)`` from ``nonLinearEffects`` (Eq. 40).
    - ``J`` (m, nv): task Jacobian of the end-effector in LOCAL_WORLD_ALIGNED (Eq. 2).
    - ``task_drift`` (m,): ``Jdot v`` in LOCAL_WORLD_ALIGNED (Eq. 35).
    - ``ee_position`` (3,), ``ee_rotation`` (3, 3): end-effector pose.
    - ``J_pinv`` (nv, m), ``manipulability`` ``H``, ``damped``: the (damped) pseudo-inverse.

    ``joint_jacobians`` is Pinocchio's WORLD-frame ``data.J`` and ``joint_jacobians_dot`` its time
    derivative ``data.dJ`` (so a joint's spatial acceleration is ``J qddot + dJ v``); ``joint_poses``
    (njoints, 4, 4) the joints' WORLD placements ``data.oMi`` as homogeneous matrices
    (:meth:`joint_placement` as ``pin.SE3``). :meth:`jacobian_hessian` and
    :meth:`task_jacobian_derivative` give second-order kinematics on demand, cached per update.
    Arrays are owned by the state and overwritten by the next ``update``: copy what you keep.

    ``backend="compiled"`` (the default) computes all of it in one compiled pass
    (:func:`collidability.engines._chain_kernel.state_terms`) when every joint is a revolute,
    prismatic or continuous one; otherwise, or with ``backend="python"``, by six Pinocchio calls (the
    reference; ``tests/test_engines.py`` holds the two together). ``self.backend`` says which
    runs. The compiled pass does not fill Pinocchio's ``data``: read placements from
    ``joint_poses``, not from ``state.data.oMi``.

    Args:
        robot: the arm.
        damping: when and how much the pseudo-inverse is damped near singular poses
            (:class:`DampingPolicy`; its defaults when ``None``).
        backend: ``compiled`` or ``python`` (above).
    """

    def __init__(self, robot: Robot, damping: DampingPolicy | None = None, backend: str = "compiled") -> None:
        from .engines import BACKENDS
        from .engines import _chain_kernel as chain_kernel
        from .engines.chain import ChainDynamics, unsupported_reason

        if backend not in BACKENDS:
            raise CollidabilityError(f"unknown state backend {backend!r}; valid choices: {list(BACKENDS)}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.damping = damping or DampingPolicy()
        nv, m = robot.nv, robot.task_dim
        n = robot.model.njoints
        self._chain = ChainDynamics(robot.model) if backend == "compiled" and unsupported_reason(robot.model) is None \
            else None
        self.backend = "compiled" if self._chain is not None else "python"
        offsets = chain_kernel.state_offsets(n, nv)
        self._terms = np.zeros(offsets[-1])
        self.joint_poses = self._terms[offsets[0]: offsets[1]].reshape(n, 4, 4)
        self.joint_poses[0] = np.eye(4)
        frame = robot.model.frames[robot.end_effector_id]
        self._frame = np.concatenate([[float(frame.parentJoint)], np.asarray(frame.placement.rotation).ravel(),
                                      frame.placement.translation])
        self._frame_pose = self._terms[offsets[5]: offsets[6]].reshape(4, 4)
        self._frame_jacobian = self._terms[offsets[6]: offsets[7]].reshape(6, nv)
        self._frame_drift = self._terms[offsets[7]: offsets[8]]
        self.q = np.zeros(robot.nq)
        self.v = np.zeros(nv)
        self.M = self._terms[offsets[1]: offsets[2]].reshape(nv, nv)
        self.N = self._terms[offsets[2]: offsets[3]]
        self.J = np.zeros((m, nv))
        self.task_drift = np.zeros(m)
        self.ee_position = np.zeros(3)
        self.ee_rotation = np.eye(3)
        self.J_pinv = np.zeros((nv, m))
        self.JJt_inv = np.zeros((m, m))
        self.manipulability = 0.0
        self.damping_lambda2 = 0.0
        self.damped = False
        self.joint_jacobians = self._terms[offsets[3]: offsets[4]].reshape(6, nv)
        self.joint_jacobians_dot = self._terms[offsets[4]: offsets[5]].reshape(6, nv)
        self._ee_mask = robot.joint_support[robot.end_effector_joint]
        self._task_rows = robot.task_rows
        self._task_rows_array = np.arange(6)[robot.task_rows].astype(np.int64)
        self._eye_m = np.eye(m)
        self._hessian: np.ndarray | None = None
        self._task_hessian: np.ndarray | None = None

    @property
    def chain(self) -> ChainDynamics | None:
        """The compiled chain that updates this state (``None`` on the Python backend)."""
        return self._chain

    @property
    def kernel_buffers(self) -> KernelBuffers:
        """The buffers the compiled step reads and writes (:class:`KernelBuffers`)."""
        return KernelBuffers(self._frame, self._terms, self._ee_mask)

    def update(self, q: npt.ArrayLike, v: npt.ArrayLike) -> RobotState:
        """CRBA, the non-linear effects, the joint Jacobians with their time variation and the
        end-effector's terms at (q, v), compiled or by Pinocchio (see the class docstring)."""
        model, data = self.model, self.data
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        check_finite("q", q, model.nq)
        check_finite("v", v, model.nv)
        self.q[:] = q
        self.v[:] = v
        rows = self._task_rows
        if self._chain is not None:
            chain = self._chain
            state_terms(chain.model_int, chain.model_float, chain.work, chain.scratch, self.q, self.v, self._frame,
                        self._terms)
            self.ee_position[:] = self._frame_pose[:3, 3]
            self.ee_rotation[:] = self._frame_pose[:3, :3]
            self.J[:] = self._frame_jacobian[rows]
            self.task_drift[:] = self._frame_drift[rows]
        else:  # Pinocchio's calls, the reference
            self.M[:] = pin.crba(model, data, q)
            self.N[:] = pin.nonLinearEffects(model, data, q, v)
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
            oMf = pin.updateFramePlacement(model, data, self.robot.end_effector_id)
            self.ee_position[:] = oMf.translation
            self.ee_rotation[:] = oMf.rotation
            fid = self.robot.end_effector_id
            self.J[:] = pin.getFrameJacobian(model, data, fid, _LWA)[rows]
            self.task_drift[:] = pin.getFrameJacobianTimeVariation(model, data, fid, _LWA)[rows] @ v
            self.joint_jacobians[:] = data.J
            self.joint_jacobians_dot[:] = data.dJ
            self._copy_joint_poses()
        self._update_pseudo_inverse()
        self._hessian = None
        self._task_hessian = None
        return self

    def adopt_compiled_step(self, q: np.ndarray, v: np.ndarray, manipulability: float) -> RobotState:
        """Complete the state from what the compiled loop wrote into this state's own buffers at
        (q, v): it fills the pass's outputs, ``J``, ``J_pinv``, ``JJt_inv`` and ``ee_position``
        directly (:class:`collidability.compiled_loop.CompiledLoop`); this sets the rest as
        :meth:`update` would (``q``, ``v``, ``ee_rotation``, ``task_drift``, the damping)."""
        adopt_step(q, v, self._frame_pose, self._frame_drift, self._task_rows_array, self.q, self.v, self.ee_rotation,
                   self.task_drift)
        policy = self.damping
        self.manipulability = float(manipulability)
        self.damped = self.manipulability < policy.threshold
        ratio = self.manipulability / policy.threshold
        self.damping_lambda2 = policy.max_damping * policy.max_damping * (1.0 - ratio * ratio) if self.damped else 0.0
        self._hessian = None
        self._task_hessian = None
        return self

    def _update_pseudo_inverse(self) -> None:
        policy = self.damping
        self.manipulability, self.damping_lambda2 = damped_pseudo_inverse(
            self.J, policy.threshold, policy.max_damping, self.JJt_inv, self.J_pinv)
        self.damped = self.manipulability < policy.threshold


    # ---- placements and Jacobians -------------------------------------------------------

    def _copy_joint_poses(self) -> None:
        for jid in range(1, self.model.njoints):
            self.joint_poses[jid] = self.data.oMi[jid].homogeneous

    def place(self, q: npt.ArrayLike) -> RobotState:
        """Only the joints' placements (``joint_poses``) at ``q``, for distance checks along a
        logged path: the other quantities are left as they were."""
        q = np.asarray(q, dtype=float)
        check_finite("q", q, self.model.nq)
        if self._chain is not None:
            chain = self._chain
            joint_placements(chain.model_int, chain.model_float, chain.work, q, self.joint_poses)
        else:
            pin.forwardKinematics(self.model, self.data, q)
            self._copy_joint_poses()
        return self

    def joint_placement(self, joint_id: int) -> pin.SE3:
        """World placement ``oMi`` of a joint, from ``joint_poses``."""
        return pin.SE3(self.joint_poses[joint_id])

    def link_placement(self, link: str) -> pin.SE3:
        """World placement of any frame (link) of the model."""
        frame = self.model.frames[self.robot.frame_id(link)]
        return self.joint_placement(frame.parentJoint) * frame.placement

    def link_jacobians(self, joint_ids: npt.ArrayLike) -> np.ndarray:
        """(L, 6, nv) WORLD-frame Jacobians (linear at the world origin, angular) of the joints."""
        masks = self.robot.joint_support[np.asarray(joint_ids, dtype=int)]  # (L, nv)
        return self.joint_jacobians[None, :, :] * masks[:, None, :]

    def point_jacobians(self, joint_ids: npt.ArrayLike, points_world: npt.ArrayLike) -> np.ndarray:
        """(L, 3, nv) Jacobians of world points rigidly attached to the given joints.

        Column k is ``v_k + w_k x p`` with ``(v_k, w_k)`` the WORLD-frame column of DoF k.
        """
        points = np.asarray(points_world, dtype=float).reshape(-1, 3)
        jac = self.link_jacobians(joint_ids)
        return jac[:, :3, :] + cross(jac[:, 3:, :], points[:, :, None], axis=1)

    def point_jacobian(self, link: str, point_world: npt.ArrayLike) -> np.ndarray:
        """(3, nv) Jacobian of a world point fixed to ``link`` (any frame name)."""
        jid = self.model.frames[self.robot.frame_id(link)].parentJoint
        return self.point_jacobians([jid], np.asarray(point_world, dtype=float)[None])[0]

    # ---- second order ---------------------------------------------------------------------

    def jacobian_hessian(self) -> np.ndarray:
        """(6, nv, nv) ``H[:, j, k] = d J[:, j] / d q_k`` of the WORLD joint Jacobian columns.

        For 1-DoF joints, ``dJ_j/dq_k = J_k x J_j`` (motion cross) when DoF k supports DoF j,
        and 0 otherwise.
        """
        if self._hessian is None:
            J = self.joint_jacobians
            cross = motion_cross(J[:, None, :], J[:, :, None])  # [:, j, k] = J_k x J_j
            self._hessian = cross * self.robot.dof_ancestor.T[None, :, :]
        return self._hessian

    def task_jacobian_derivative(self) -> np.ndarray:
        """(m, nv, nv) ``d J[:, j] / d q_k`` of the LOCAL_WORLD_ALIGNED task Jacobian ``J``.

        Computed by the compiled kernel :func:`collidability._kinematics_kernel.task_jacobian_derivative`;
        :func:`collidability.reference.kinematics.task_jacobian_derivative` is the numpy version it
        is tested against.
        """
        if self._task_hessian is None:
            out = np.empty((len(self._task_rows), self.robot.nv, self.robot.nv))
            task_jacobian_derivative(self.joint_jacobians, self.robot.dof_ancestor, self._ee_mask, self.ee_position,
                                     self._task_rows_array, out)
            self._task_hessian = out
        return self._task_hessian

