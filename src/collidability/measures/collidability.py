"""The collidability measure (Section 2, Eqs. 10-34), vectorised over link-obstacle pairs.

All pair computations happen in the expanded ellipsoid's unit-sphere coordinates (Eq. 10):
``X = Q x_c`` and ``V = Q v_c`` with ``Q = diag(1 / (r_i + r_j)) R_i^T`` and
``x_c = x_jc - x_ic`` (Eq. 12). With ``D = r_i + r_j`` (3,), world vectors are ``R_i D X``.

Per pair (conventions and corrections: docs/reading.md):

- collision branch (Eq. 16): ``b = V.X < 0`` and ``b^2 - |V|^2 (|X|^2 - 1) >= 0``;
  ``t_p`` by Eq. 18 and ``c_ij = 1 / (t_p |v_c|)`` (Eqs. 19-21 reduce to ``|x_ip - x_jp| =
  t_p |v_c|``). Near the rim of the collision cone Eq. 18's square root has an unbounded
  slope, so ``c_ij`` is continuous there but its gradient is not bounded; see ``rim_smoothing``.
- spline branch (Eqs. 22-32): ``V`` rotated towards ``-X`` in the plane of ``V`` and ``X``
  until it grazes the unit sphere gives ``V_b``; ``|x_ib - x_jb| = t_b |v_b|`` with
  ``t_b = sqrt(|X|^2 - 1) / |V|`` (Eq. 25); ``phi`` is the world angle between ``v_c`` and
  ``v_b`` (Eq. 29). Eq. 31's derivative term is zero, so Eq. 32 is the smoothstep
  ``g(phi) = g(0) (1 - 3 s^2 + 2 s^3)``, ``s = phi / phi_max``, and ``c_ij = 0`` past ``phi_max``.

Cases the paper leaves open:

- distances below ``distance_floor`` use the tangent line of ``1/d`` (finite, C1);
- penetration (``|X| <= 1``): ``c_ij = 2 / floor + (1 - |X|) min(D) / floor^2``, which
  continues the head-on collision branch at ``|X| = 1`` and grows with depth;
- no relative motion: ``c_ij`` is multiplied by ``w = 3 s^2 - 2 s^3``, ``s = |v_c| / still_speed``,
  below ``still_speed`` (C1, and 0 at rest);
- ``v_c`` anti-parallel to ``X`` (moving straight away): any axis perpendicular to ``X``.

Rim blend (our addition, not in the paper): the paper's ``c_ij`` is continuous at the rim of the
collision cone, but not C1: inside, Eq. 18's square root gives it an unbounded slope. With
``w = disc / a = 1 - p^2`` in [0, 1], where ``p`` is the ray's miss distance from the centre in
unit-sphere coordinates (0 on the cone's axis, 1 on its rim), pairs with ``w < eps`` take
``c = c_rim + beta (c_collision - c_rim)``, ``beta = 3 r^2 - 2 r^3``, ``r = w / eps``, where
``c_rim = 1 / (t_b |v_b|)`` is the spline branch's value at ``phi = 0`` (the grazing
direction nearest ``v_c``). At ``w = 0`` value and gradient equal the spline branch's (whose
Eq. 32 slope is 0 there); at ``w = eps`` they equal the collision branch's. So ``c_ij`` is C1
across the rim and its gradient is bounded; its slope in the band scales like ``1/sqrt(eps)``.
``eps = 0`` is the paper's Eq. 18 exactly; the default ``eps = 1`` blends across the whole
cone, so Eq. 18 holds exactly on the cone's axis (a head-on approach) and at its rim. A
narrower band is crossed in a few milliseconds when a link swings across a ray, which sends
spikes through ``gdot``; docs/reproduction.md compares the widths.

The control loop runs the compiled kernel (reverse-mode gradients). Its plain numpy form,
:mod:`collidability.reference.collidability` (gradients by the complex step), is what
``backend="numpy"`` runs; :mod:`collidability.reference.paper` transcribes Eqs. 10-33 literally,
per pair, for the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import CollidabilityError
from ..geometry.ellipsoid import Ellipsoid
from ..proximity import LinkEllipsoids
from ..robot import Robot
from ..state import RobotState
from ..vec3 import cross
from ._collidability_kernel import NEAREST_POINT, SPHERES_ONLY, collidability_and_gradient
from ._collidability_numpy import (  # the numpy form of the pair function: backend="numpy"
    BRANCH_NAMES,  # noqa: F401 - the branch labels are part of this module's interface
    COLLISION,  # noqa: F401
    PENETRATION,
    SPLINE,  # noqa: F401
    ZERO,  # noqa: F401
    _to_unit_sphere,
    nearest_shape_points,
    pair_values,
    pair_values_and_gradients,
)
from .base import Measure, MeasureResult, SceneSample

DEFAULT_PHI_MAX = np.pi / 2
DEFAULT_DISTANCE_FLOOR = 0.01
DEFAULT_STILL_SPEED = 0.01
DEFAULT_RIM_SMOOTHING = 1.0  # blend across the whole cone (docs/reproduction.md: why)
#: How half-spaces, boxes and capsules enter C, and the compiled kernel's code of each (docs/reading.md).
SHAPE_READINGS = {"spheres": SPHERES_ONLY, "nearest_point": NEAREST_POINT}


def check_measure_parameters(phi_max: float, distance_floor: float, still_speed: float,
                             rim_smoothing: float) -> None:
    """The collidability parameters' valid ranges, as :class:`CollidabilityError` messages."""
    checks = (("phi_max", phi_max, 0 < phi_max <= np.pi, "in (0, pi] rad"),
              ("distance_floor", distance_floor, distance_floor > 0, "> 0 m"),
              ("still_speed", still_speed, still_speed > 0, "> 0 m/s"),
              ("rim_smoothing", rim_smoothing, 0 <= rim_smoothing <= 1, "in [0, 1]"))
    for name, value, ok, valid in checks:
        if not (np.isfinite(value) and ok):
            raise CollidabilityError(f"{name} must be {valid}, got {value}")


def _checked_pairs(**inputs: tuple[npt.ArrayLike, tuple[int, ...]]) -> list[np.ndarray]:
    """The inputs as float arrays, each of its trailing shape with one common batch shape (or
    none: shared by every pair); errors name the input, its shape and the valid shapes."""
    arrays, batch = {}, None
    for name, (value, tail) in inputs.items():
        array = np.asarray(value, dtype=float)
        lead = array.shape[:array.ndim - len(tail)]
        if array.ndim < len(tail) or array.shape[array.ndim - len(tail):] != tail:
            raise CollidabilityError(f"pair_collidability: {name} has shape {array.shape}; expected {tail} or "
                                     f"(P, {', '.join(map(str, tail))}) for P pairs".replace(", )", ")"))
        if not np.all(np.isfinite(array)):
            raise CollidabilityError(f"pair_collidability: {name} has non-finite entries")
        if lead:
            if batch is not None and lead != batch[1]:
                raise CollidabilityError(f"pair_collidability: {name} has batch shape {lead} but {batch[0]} has "
                                         f"{batch[1]}; give every batched input the same leading shape, or none")
            batch = (name, lead)
        arrays[name] = array
    return list(arrays.values())


def pair_collidability(
    link_center: npt.ArrayLike,
    link_rotation: npt.ArrayLike,
    link_radii: npt.ArrayLike,
    obstacle_center: npt.ArrayLike,
    obstacle_radius: npt.ArrayLike,
    relative_velocity: npt.ArrayLike,
    phi_max: float = DEFAULT_PHI_MAX,
    distance_floor: float = DEFAULT_DISTANCE_FLOOR,
    still_speed: float = DEFAULT_STILL_SPEED,
    rim_smoothing: float = DEFAULT_RIM_SMOOTHING,
):
    """Collidability ``c_ij`` of one link ellipsoid and one obstacle sphere (Eqs. 10-33).

    All inputs are in the world frame; a leading batch dimension gives an array.

    Args:
        link_center: (3,) ellipsoid centre ``x_ic`` [m].
        link_rotation: (3, 3) rotation from the ellipsoid's axes to the world (``R_i``).
        link_radii: (3,) semi-axes [m].
        obstacle_center: (3,) sphere centre ``x_jc`` [m].
        obstacle_radius: sphere radius ``r_j`` [m].
        relative_velocity: (3,) ``v_c`` of Eq. 14 (obstacle minus link centre) [m/s].
        phi_max: Angular spline interval of Eq. 30 [rad].
        distance_floor: Below this predicted distance [m], ``1/d`` continues as its tangent.
        still_speed: Below this ``|v_c|`` [m/s] the value fades smoothly to 0.
        rim_smoothing: Width ``eps`` (in ``w = disc / a = 1 - p^2``, ``p`` the ray's miss
            distance in unit-sphere coordinates) of the band inside the collision cone's rim
            where the collision branch is blended into the rim value (0: Eq. 18 exactly).
    """
    check_measure_parameters(phi_max, distance_floor, still_speed, rim_smoothing)
    link_center, link_rotation, link_radii, obstacle_center, obstacle_radius, relative_velocity = _checked_pairs(
        link_center=(link_center, (3,)), link_rotation=(link_rotation, (3, 3)), link_radii=(link_radii, (3,)),
        obstacle_center=(obstacle_center, (3,)), obstacle_radius=(obstacle_radius, ()),
        relative_velocity=(relative_velocity, (3,)))
    if np.any(link_radii <= 0):
        raise CollidabilityError(f"pair_collidability: link_radii must be > 0 m, got {link_radii.tolist()}")
    if np.any(obstacle_radius < 0):
        raise CollidabilityError(f"pair_collidability: obstacle_radius must be >= 0 m, got {obstacle_radius.tolist()}")
    x_c = obstacle_center - link_center
    X, V, D = _to_unit_sphere(link_rotation, link_radii, obstacle_radius, x_c, relative_velocity)
    values, _, _ = pair_values(X, V, D, phi_max, distance_floor, still_speed, rim_smoothing)
    return float(values) if np.ndim(values) == 0 else values


@dataclass
class CollidabilityResult:
    """A :class:`MeasureResult` with the per-pair detail kept for logging.

    Attributes:
        value, gradient: ``C`` (Eq. 34) and ``dC/dtheta`` (nv,).
        pair_values: (L, K) ``c_ij``: the spheres, then the half-spaces and the primitives the
            measure reads (``CollidabilityMeasure.shape_count``).
        branches: (L, K) labels, see ``BRANCH_NAMES``.
        phi: (L, K) spline angle (meaningful on spline pairs).
    """

    value: float
    gradient: np.ndarray
    pair_values: np.ndarray
    branches: np.ndarray
    phi: np.ndarray

    def as_result(self) -> MeasureResult:
        return MeasureResult(self.value, self.gradient)


class CollidabilityMeasure(Measure):
    """``C(theta) = sum_ij c_ij(theta)`` (Eq. 34) over link ellipsoids and obstacle spheres.

    ``v_c`` uses the link centre's velocity under the primary task's desired joint velocity
    ``thetadot_d = J^+ xdot_d`` (Eqs. 14-15). The gradient is the full derivative of that same
    function of theta: through the link poses and through ``J^+(theta)`` and the link
    Jacobians in ``v_c``, with ``xdot_d`` and the obstacles held fixed. Where the state's
    pseudo-inverse is damped, the damping factor is held fixed too.

    ``influence_distance`` [m] (ours, not the paper's; ``None``, the default, is the paper's sum
    over every pair) leaves out the pairs whose distance bound, the centre distance less the
    link's largest semi-axis and the obstacle's radius, exceeds it. That approximates ``C``: a
    left-out pair's ``c_ij`` is at most ``1 / influence_distance`` (its predicted collision
    distance is at least its separation) and ``tests/test_reliability.py`` bounds the error. It
    makes far obstacles (perception's hundreds) cost next to nothing.

    ``shape_reading`` says how half-spaces, boxes and capsules enter ``C`` (the paper has
    spheres only; docs/reading.md): ``nearest_point`` (the default) stands each, for each link,
    as the sphere at its point nearest the link's ellipsoid centre (a capsule: the sphere of its
    axis there), moving with the shape, and sums its ``c_ij`` as a sphere's; the gradient runs
    through that point's dependence on the link's pose. ``spheres`` leaves those shapes to the
    safety filter. Sphere obstacles give the same ``c_ij`` either way, bit for bit.

    Args:
        robot: the arm.
        ellipsoids: link name -> :class:`~collidability.geometry.Ellipsoid` in the link frame.
        links: the links that take part; every link of ``ellipsoids`` by default.
        phi_max: the spline interval of Eq. 30 [rad].
        distance_floor: below it, ``1/d`` continues as its tangent [m].
        still_speed: below this relative speed ``c_ij`` fades smoothly to 0 [m/s].
        rim_smoothing: the rim blend's width in [0, 1]; 0 is Eq. 18 as printed.
        backend: ``numba`` (the compiled kernel) or ``numpy`` (its reference).
        influence_distance: above [m], or ``None``.
        shape_reading: ``nearest_point`` or ``spheres`` (above).
    """

    name = "collidability"

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], links: list[str] | None = None,
                 phi_max: float = DEFAULT_PHI_MAX, distance_floor: float = DEFAULT_DISTANCE_FLOOR,
                 still_speed: float = DEFAULT_STILL_SPEED,
                 rim_smoothing: float = DEFAULT_RIM_SMOOTHING, backend: str = "numba",
                 influence_distance: float | None = None, shape_reading: str = "nearest_point") -> None:
        if backend not in ("numba", "numpy"):
            raise CollidabilityError(f"backend must be 'numba' or 'numpy', got {backend!r}")
        if shape_reading not in SHAPE_READINGS:
            raise CollidabilityError(f"shape_reading must be one of {', '.join(map(repr, SHAPE_READINGS))}, got "
                                     f"{shape_reading!r}")
        self.shape_reading = shape_reading
        check_measure_parameters(phi_max, distance_floor, still_speed, rim_smoothing)
        if influence_distance is not None and not (np.isfinite(influence_distance) and influence_distance > 0):
            raise CollidabilityError(f"influence_distance must be a finite number of metres > 0 or None, got "
                                     f"{influence_distance}")
        self.influence_distance = np.inf if influence_distance is None else float(influence_distance)
        self.robot = robot
        self.links = LinkEllipsoids(robot, ellipsoids, links)
        self.phi_max = float(phi_max)
        self.distance_floor = float(distance_floor)
        self.still_speed = float(still_speed)
        self.rim_smoothing = float(rim_smoothing)
        self.backend = backend
        self._buffers: tuple | None = None
        self._link_joints = np.ascontiguousarray(self.links.joint_ids, dtype=np.int64)  # the kernel's mount test
        self.last: CollidabilityResult | None = None

    @property
    def reads_shapes(self) -> bool:
        """Whether half-spaces, boxes and capsules enter ``C`` (the ``nearest_point`` reading)."""
        return SHAPE_READINGS[self.shape_reading] == NEAREST_POINT

    def shape_count(self, scene: SceneSample) -> int:
        """How many of the scene's obstacles other than spheres the measure reads (half-spaces,
        then primitives: columns K on of its pair arrays)."""
        return len(scene.half_spaces.offsets) + len(scene.primitives.kinds) if self.reads_shapes else 0

    def evaluate(self, state: RobotState, scene: SceneSample) -> MeasureResult:
        if self.backend == "numba" and len(self.links) and len(scene.spheres.radii) + self.shape_count(scene):
            value, gradient = self._evaluate_compiled(state, scene)  # the control loop's path: no per-pair copies
            return MeasureResult(value, gradient.copy())
        return self.evaluate_detailed(state, scene).as_result()

    def evaluate_detailed(self, state: RobotState, scene: SceneSample) -> CollidabilityResult:
        """Value, gradient and the per-pair detail (values, branches, phi), as copies."""
        links = self.links
        L, K, nv = len(links), len(scene.spheres.radii) + self.shape_count(scene), state.robot.nv
        if L == 0 or K == 0:
            self.penetration = False
            self.last = CollidabilityResult(0.0, np.zeros(nv), np.zeros((L, K)), np.zeros((L, K), np.int8),
                                            np.zeros((L, K)))
            return self.last
        if self.backend == "numba":
            value, gradient = self._evaluate_compiled(state, scene)
            assert self._buffers is not None  # filled by _evaluate_compiled
            values, labels, phi = self._buffers[:3]
            self.last = CollidabilityResult(value, gradient.copy(), values.copy(), labels.copy(), phi.copy())
            return self.last
        links.update(state)
        x_ic = links.centers
        jac = state.link_jacobians(links.joint_ids)  # (L, 6, nv), WORLD
        jac_w = jac[:, 3:, :]
        jac_p = jac[:, :3, :] + cross(jac_w, x_ic[:, :, None], axis=1)  # (L, 3, nv)
        qdot_d = state.J_pinv @ scene.task_velocity  # Eq. 15
        twist = jac @ qdot_d  # (L, 6)
        link_velocity = twist[:, :3] + cross(twist[:, 3:], x_ic)  # (L, 3)
        values, labels, phi, sum_gx, sum_gv, sum_rot = self._pairs_numpy(link_velocity, scene)
        d_velocity = self._link_velocity_jacobian(state, jac, jac_p, twist, x_ic, qdot_d, scene)
        gradient = -(np.einsum("li,lik->k", sum_gx, jac_p) + np.einsum("li,lik->k", sum_rot, jac_w)
                     + np.einsum("li,lik->k", sum_gv, d_velocity))
        return self._finish(values, labels, phi, gradient)

    def _finish(self, values, labels, phi, gradient) -> CollidabilityResult:
        self.penetration = bool(np.any(labels == PENETRATION))
        self.last = CollidabilityResult(float(values.sum()), gradient, values.copy(), labels.copy(), phi.copy())
        return self.last

    def _evaluate_compiled(self, state: RobotState, scene: SceneSample) -> tuple[float, np.ndarray]:
        """``(C, dC/dtheta)`` as the numpy path computes them, from the compiled kernels.

        Per-pair values, branches and phi stay in ``self._buffers``, overwritten by the next call.
        """
        links, robot, nv = self.links, state.robot, state.robot.nv
        links.update(state)
        L, K = len(links), len(scene.spheres.radii) + self.shape_count(scene)
        if self._buffers is None or self._buffers[0].shape != (L, K):
            self._buffers = (np.zeros((L, K)), np.zeros((L, K), np.int8), np.zeros((L, K)), np.zeros((3, L, 3)),
                             np.zeros((L, 3, nv)), np.zeros((L, 3, nv)), np.zeros((L, 3)), np.zeros((nv, nv)),
                             np.zeros(nv))
        gradient = self._buffers[-1]
        half_spaces, primitives = scene.half_spaces, scene.primitives
        total, penetrating = collidability_and_gradient(
            links.centers, links.rotations, links.radii, links.support, robot.dof_ancestor, state.joint_jacobians,
            state.J, state.J_pinv, state.JJt_inv, state.task_jacobian_derivative(),
            np.ascontiguousarray(scene.task_velocity, dtype=float),
            np.ascontiguousarray(scene.spheres.positions, dtype=float),
            np.ascontiguousarray(scene.spheres.velocities, dtype=float),
            np.ascontiguousarray(scene.spheres.radii, dtype=float),
            (self._link_joints, half_spaces.normals, half_spaces.offsets, half_spaces.velocities,
             primitives.kinds, primitives.sizes, primitives.positions, primitives.frames, primitives.velocities,
             primitives.angular_velocities),
            self.kernel_parameters(), *self._buffers)
        self.penetration = penetrating > 0
        return float(total), gradient

    def kernel_parameters(self) -> np.ndarray:
        """``(phi_max, distance_floor, still_speed, rim_smoothing, influence_distance, shape reading)``,
        the compiled kernel's ``params``."""
        return np.array([self.phi_max, self.distance_floor, self.still_speed, self.rim_smoothing,
                         self.influence_distance, SHAPE_READINGS[self.shape_reading]], dtype=float)

    def _pairs_numpy(self, link_velocity, scene):
        """The vectorised numpy reference of the compiled pair kernels (same outputs): the spheres,
        then the shapes' nearest-point spheres (``nearest_shape_points``)."""
        links = self.links
        L, K_s = len(links), len(scene.spheres.radii)
        x_c = scene.spheres.positions[None, :, :] - links.centers[:, None, :]  # (L, K, 3), Eq. 12
        v_c = scene.spheres.velocities[None, :, :] - link_velocity[:, None, :]  # Eq. 14
        radii = np.broadcast_to(scene.spheres.radii, (L, K_s))
        left_out = np.zeros((L, K_s), bool)
        projectors = np.zeros((L, 0, 3, 3))
        if self.shape_count(scene):
            points, projectors, shape_radii, shape_velocities, spins = nearest_shape_points(
                links.centers, scene.half_spaces, scene.primitives)
            x_c = np.concatenate([x_c, points - links.centers[:, None, :]], axis=1)
            v_c = np.concatenate([v_c, shape_velocities - link_velocity[:, None, :]], axis=1)
            radii = np.concatenate([radii, np.broadcast_to(shape_radii, (L, len(shape_radii)))], axis=1)
            mount = np.broadcast_to((links.joint_ids == 0)[:, None], (L, len(shape_radii)))
            left_out = np.concatenate([left_out, mount], axis=1)
        K = x_c.shape[1]
        inside = np.all(x_c == 0.0, axis=2)  # a link centre inside a shape: flat, no gradient
        inside[:, :K_s] = False
        R = np.broadcast_to(links.rotations[:, None], (L, K, 3, 3))
        X, V, D = _to_unit_sphere(R, links.radii[:, None, :], radii, np.where(inside[..., None], 1.0, x_c), v_c)
        values, labels, phi, dX, dV = pair_values_and_gradients(
            X.reshape(-1, 3), V.reshape(-1, 3), D.reshape(-1, 3), self.phi_max, self.distance_floor,
            self.still_speed, self.rim_smoothing)
        if np.isfinite(self.influence_distance):  # the pairs left out (the compiled kernel's test)
            bound = np.linalg.norm(x_c, axis=2) - links.radii.max(axis=1)[:, None] - radii
            left_out = left_out | (bound > self.influence_distance)
        deepest = (2.0 / self.distance_floor + D.min(axis=2) / self.distance_floor**2).reshape(-1)
        inside, left_out = inside.reshape(-1), left_out.reshape(-1)
        values = np.where(inside, deepest, values)
        labels = np.where(inside, PENETRATION, labels)
        flat = left_out | inside
        values, labels, phi = np.where(left_out, 0.0, values), np.where(left_out, ZERO, labels), np.where(flat, 0.0, phi)
        dX, dV = np.where(flat[:, None], 0.0, dX), np.where(flat[:, None], 0.0, dV)
        # World-frame gradients: dc/dx_c = R D^-1 dc/dX (likewise for v_c).
        g_x = np.einsum("lkij,lkj->lki", R, dX.reshape(L, K, 3) / D)
        g_v = np.einsum("lkij,lkj->lki", R, dV.reshape(L, K, 3) / D)
        sum_rot = (cross(x_c, g_x) + cross(v_c, g_v)).sum(axis=1)  # rotation of R_i
        # A shape's point moves with the link centre: dx_c / dx_ic = P - I, and a turning shape's
        # point velocity with it: dv_c / dx_ic = [W]x P (the sums hold -dc/dx_ic).
        sum_gx = g_x.sum(axis=1) - np.einsum("lkij,lkj->li", projectors, g_x[:, K_s:])
        if projectors.shape[1]:
            sum_gx = sum_gx + np.einsum("lkij,lkj->li", projectors, cross(spins[None], g_v[:, K_s:]))
        phi = np.where(labels == PENETRATION, 0.0, phi)
        return (values.reshape(L, K), labels.reshape(L, K), phi.reshape(L, K), sum_gx, g_v.sum(axis=1), sum_rot)

    @staticmethod
    def _link_velocity_jacobian(state, jac, jac_p, twist, x_ic, qdot_d, scene) -> np.ndarray:
        """(L, 3, nv) d/dtheta of each link centre's velocity ``J_p(theta) J^+(theta) xdot_d``."""
        robot = state.robot
        # d(J_link qdot_d)/dq_k at fixed qdot_d: J_k x S_k, S_k = sum_{j >= k on the chain} J_j qdot_d,j.
        partial = np.einsum("lij,kj->lik", jac * qdot_d[None, None, :], robot.dof_ancestor)  # (L, 6, nv)
        J_world = state.joint_jacobians
        d_twist = np.concatenate([
            cross(J_world[None, 3:, :], partial[:, :3, :], axis=1) + cross(J_world[None, :3, :], partial[:, 3:, :], axis=1),
            cross(J_world[None, 3:, :], partial[:, 3:, :], axis=1),
        ], axis=1)
        d_point = d_twist[:, :3] + cross(d_twist[:, 3:], x_ic[:, :, None], axis=1) \
            + cross(twist[:, 3:, None], jac_p, axis=1)
        return d_point + jac_p @ _desired_velocity_jacobian(state, scene.task_velocity, qdot_d)


def _desired_velocity_jacobian(state: RobotState, task_velocity: np.ndarray, qdot_d: np.ndarray) -> np.ndarray:
    """(nv, nv) ``d qdot_d / dq`` of ``qdot_d = J^+ xdot_d`` (Eq. 15) at fixed damping ``lambda``.

    ``J^+ = J^T (J J^T + lambda^2)^-1``, so ``d J^+ y = dJ^T z - J^+ (dJ J^+ y + J dJ^T z)``, ``z = (J J^T + lambda^2)^-1 y``.
    """
    dJ = state.task_jacobian_derivative()  # (m, nv, nv)
    z = state.JJt_inv @ task_velocity
    t1 = np.einsum("rjk,r->jk", dJ, z)
    u = np.einsum("rjk,j->rk", dJ, qdot_d) + state.J @ t1
    return t1 - state.J_pinv @ u
