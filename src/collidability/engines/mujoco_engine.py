"""MuJoCo as a second physics engine, built from the same Pinocchio model as the reference.

The MuJoCo model is generated from the robot's Pinocchio model, which was built from the URDF
with its ``package://`` meshes resolved and its locked joints removed. So the two engines share:

- the kinematic tree: each joint's placement in its parent (``model.jointPlacements``) and axis;
- every body's mass, centre of mass and inertia about it (``model.inertias``), set explicitly
  (MuJoCo infers nothing from the geoms), and the joints' armature;
- gravity (``model.gravity``), the time step (the config's dt) and the integrator (``rk4`` is
  MuJoCo's RK4; ``euler`` its semi-implicit Euler);
- the collision geometry: primitives as primitives, meshes as MuJoCo meshes from the vertices
  and triangles Pinocchio loaded (MuJoCo collides with their convex hulls, as the clearance
  metric does).

What does not carry over, or differs:

- **Joint position limits** are hard (soft-constraint) stops in MuJoCo; the Pinocchio engine has
  none and only records crossings.
- **URDF damping and friction** act in neither engine: Eq. 40 has none, and the MuJoCo joints
  get zero damping and friction loss so that both integrate the same plant.
- **Obstacles** are mocap bodies (spheres, planes for half-spaces, and each primitive as its `Shape.geometry`: a box, capsule, cylinder, ellipsoid or a mesh of its hull): MuJoCo moves them along their paths, and they push the links
  through contact, but as kinematic bodies they do not yield. Links do not collide with each
  other (Pinocchio's engine has no self-contact either; the safety filter keeps links apart).
- Joints must be 1-DoF revolute or prismatic (continuous joints map to unlimited hinges).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError
from ..obstacles import PrimitiveBlock
from ..obstacles.scene import primitive_shape
from .base import Engine

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - the extra is missing
    raise CollidabilityError('the MuJoCo engine needs MuJoCo: pip install "collidability[mujoco]"') from exc

LINK_CONTYPE, OBSTACLE_CONAFFINITY = 1, 1  # links touch obstacles only (module docstring)


def _rotation_from_z(normal: np.ndarray) -> np.ndarray:
    """(3, 3) a rotation taking +z to the unit vector ``normal``."""
    return np.asarray(pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), normal).matrix())


def _quat_wxyz(rotation: np.ndarray) -> list[float]:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return [float(w), float(x), float(y), float(z)]


def _joint_axes(model: pin.Model) -> list[tuple[str, np.ndarray]]:
    """(``"hinge"`` or ``"slide"``, axis in the joint frame) per joint, from its motion subspace."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model), np.zeros(model.nv))
    out = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.nv != 1:
            raise CollidabilityError(f"MuJoCo engine: joint {model.names[jid]!r} ({joint.shortname()}) has "
                                     f"{joint.nv} DoF; only 1-DoF revolute and prismatic joints carry over")
        motion = np.asarray(data.joints[jid].S).reshape(6)  # [linear; angular]
        if np.linalg.norm(motion[3:]) > 0.5:
            out.append(("hinge", motion[3:] / np.linalg.norm(motion[3:])))
        else:
            out.append(("slide", motion[:3] / np.linalg.norm(motion[:3])))
    return out


#: MuJoCo's geom type of each ``Shape.geometry`` type but ``mesh`` and ``half_space``.
_GEOM_TYPES = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "box": mujoco.mjtGeom.mjGEOM_BOX,
               "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
               "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID}


def _geom_size(kind_name: str, parameters: dict) -> list[float]:
    """MuJoCo's ``size`` of a ``Shape.geometry``: half sizes, ``[radius, half length, 0]``, the semi-axes."""
    if kind_name == "sphere":
        return [float(parameters["radius"]), 0.0, 0.0]
    if kind_name == "box":
        return np.asarray(parameters["half_extents"], float).tolist()
    if kind_name == "ellipsoid":
        return np.asarray(parameters["radii"], float).tolist()
    return [float(parameters["radius"]), float(parameters["half_length"]), 0.0]


def _add_geom(spec, body, geometry_object, index: int) -> None:
    import coal

    shape, placement = geometry_object.geometry, geometry_object.placement
    geom = body.add_geom()
    geom.name = f"link_geom_{index}"
    geom.pos, geom.quat = placement.translation.tolist(), _quat_wxyz(placement.rotation)
    geom.contype, geom.conaffinity = LINK_CONTYPE, 0
    if isinstance(shape, coal.Cylinder):
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [shape.radius, shape.halfLength, 0.0]
    elif isinstance(shape, coal.Capsule):
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_CAPSULE, [shape.radius, shape.halfLength, 0.0]
    elif isinstance(shape, coal.Box):
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_BOX, np.asarray(shape.halfSide, float).tolist()
    elif isinstance(shape, coal.Sphere):
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_SPHERE, [shape.radius, 0.0, 0.0]
    elif isinstance(shape, coal.Ellipsoid):
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_ELLIPSOID, np.asarray(shape.radii, float).tolist()
    elif hasattr(shape, "vertices") and hasattr(shape, "num_vertices"):  # a BVH or convex mesh
        vertices = np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
        mesh = spec.add_mesh()
        mesh.name = f"link_mesh_{index}"
        mesh.uservert = vertices.ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX  # unused: inertias are explicit
        geom.type, geom.meshname = mujoco.mjtGeom.mjGEOM_MESH, mesh.name
    else:
        raise CollidabilityError(f"MuJoCo engine: collision geometry {geometry_object.name!r} is a "
                                 f"{type(shape).__name__}, which has no MuJoCo counterpart here; valid: "
                                 "cylinder, capsule, box, sphere, ellipsoid, mesh")


def build_model(robot, obstacle_radii: np.ndarray, obstacle_positions: np.ndarray, dt: float,
                integrator: str = "rk4", half_spaces: tuple[np.ndarray, np.ndarray] | None = None,
                primitives: PrimitiveBlock | None = None) -> mujoco.MjModel:
    """The MuJoCo model of ``robot`` (module docstring) with one mocap sphere per sphere obstacle
    (radii (K_s,) [m] at positions (K_s, 3)), then one mocap plane per half-space of
    ``half_spaces = (normals (K_h, 3), points on each plane (K_h, 3))``, world frame (MuJoCo's
    planes are one-sided half-spaces, their normal the geom's +z), then one mocap box, capsule,
    cylinder or mesh per entry of ``primitives`` (a scene sample's block: MuJoCo's sizes are half
    extents, a capsule's and a cylinder's ``[radius, half length]`` along the geom's z, as ours,
    and a convex mesh is its corners, whose hull MuJoCo collides with)."""
    model = robot.model
    spec = mujoco.MjSpec()
    spec.modelname = robot.name
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = False
    spec.compiler.degree = False  # joint ranges in radians, as Pinocchio's
    spec.option.timestep = float(dt)
    spec.option.gravity = np.asarray(model.gravity.linear, float).tolist()
    spec.option.integrator = {"rk4": mujoco.mjtIntegrator.mjINT_RK4,
                              "euler": mujoco.mjtIntegrator.mjINT_EULER}[integrator]
    bodies = {0: spec.worldbody}
    axes = _joint_axes(model)
    for jid in range(1, model.njoints):
        placement, inertia = model.jointPlacements[jid], model.inertias[jid]
        body = bodies[model.parents[jid]].add_body()
        body.name = model.names[jid] + "_body"
        body.pos, body.quat = placement.translation.tolist(), _quat_wxyz(placement.rotation)
        body.explicitinertial = True
        body.mass = max(float(inertia.mass), 1e-9)
        body.ipos = np.asarray(inertia.lever, float).tolist()
        I = np.asarray(inertia.inertia, float)  # about the centre of mass, joint frame
        body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        kind, axis = axes[jid - 1]
        joint = body.add_joint()
        joint.name = model.names[jid]
        joint.type = mujoco.mjtJoint.mjJNT_HINGE if kind == "hinge" else mujoco.mjtJoint.mjJNT_SLIDE
        joint.axis = axis.tolist()
        iq, iv = model.joints[jid].idx_q, model.joints[jid].idx_v
        lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        bounded = model.joints[jid].nq == 1 and np.isfinite(lower) and np.isfinite(upper) and upper > lower
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE if bounded else mujoco.mjtLimited.mjLIMITED_FALSE
        if bounded:
            joint.range = [float(lower), float(upper)]
        joint.armature = float(model.armature[iv])
        # damping and frictionloss stay at MuJoCo's default, 0 (module docstring)
        bodies[jid] = body
    for index, geometry_object in enumerate(robot.collision_model.geometryObjects):
        _add_geom(spec, bodies[geometry_object.parentJoint], geometry_object, index)
    for k, (radius, position) in enumerate(zip(obstacle_radii, obstacle_positions)):
        body = spec.worldbody.add_body()
        body.name, body.mocap, body.pos = f"obstacle_{k}", True, np.asarray(position, float).tolist()
        geom = body.add_geom()
        geom.name = f"obstacle_geom_{k}"
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_SPHERE, [float(radius), 0.0, 0.0]
        geom.contype, geom.conaffinity = 0, OBSTACLE_CONAFFINITY
    for k, (normal, point) in enumerate(zip(*(half_spaces or (np.zeros((0, 3)), np.zeros((0, 3)))))):
        body = spec.worldbody.add_body()
        body.name, body.mocap, body.pos = f"half_space_{k}", True, np.asarray(point, float).tolist()
        body.quat = _quat_wxyz(_rotation_from_z(np.asarray(normal, float)))
        geom = body.add_geom()
        geom.name = f"half_space_geom_{k}"
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_PLANE, [0.0, 0.0, 1.0]  # infinite for collision
        geom.contype, geom.conaffinity = 0, OBSTACLE_CONAFFINITY
    blocks = primitives if primitives is not None else PrimitiveBlock.empty()
    for k, (kind, size, position, frame) in enumerate(zip(blocks.kinds, blocks.sizes, blocks.positions, blocks.frames)):
        body = spec.worldbody.add_body()
        body.name, body.mocap, body.pos = f"primitive_{k}", True, np.asarray(position, float).tolist()
        body.quat = _quat_wxyz(np.asarray(frame, float))
        geom = body.add_geom()
        geom.name = f"primitive_geom_{k}"
        kind_name, parameters = primitive_shape(int(kind), size).geometry()
        if kind_name == "half_space":  # a turning one: MuJoCo's plane, its z turned onto the normal
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_PLANE, [0.0, 0.0, 1.0]
            geom.quat = _quat_wxyz(_rotation_from_z(np.asarray(parameters["normal"], float)))
        elif kind_name == "mesh":  # its hull's corners (MuJoCo collides with a mesh's hull)
            mesh = spec.add_mesh()
            mesh.name = f"primitive_mesh_{k}"
            mesh.uservert = np.asarray(parameters["vertices"], float).ravel().tolist()
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX  # unused: a mocap body
            geom.type, geom.meshname = mujoco.mjtGeom.mjGEOM_MESH, mesh.name
        else:
            geom.type, geom.size = _GEOM_TYPES[kind_name], _geom_size(kind_name, parameters)
        geom.contype, geom.conaffinity = 0, OBSTACLE_CONAFFINITY
    try:
        return spec.compile()
    except ValueError as exc:
        raise CollidabilityError(f"MuJoCo could not compile the model of {robot.name!r}: {exc}") from exc


class MujocoEngine(Engine):
    """Steps ``robot`` in MuJoCo with ``tau`` through ``qfrc_applied``; obstacles as mocap spheres.

    Each step sets MuJoCo's state to the given ``(q, v)`` and the obstacles to their positions at
    ``t`` (held over the step, like the torque), then calls ``mj_step`` once. ``contacts`` and
    ``penetration`` are read from MuJoCo's contacts of that step.
    """

    name = "mujoco"

    def __init__(self, robot, obstacles, dt: float, integrator: str = "rk4") -> None:
        self.robot, self.obstacles, self.dt = robot, obstacles, float(dt)
        sample = obstacles.sample(0.0)
        self._planes = sample.half_spaces.indices.copy()
        self._others = np.concatenate([self._planes, sample.primitives.indices]).astype(int)  # the mocaps after the spheres
        self._turning_primitives = bool(getattr(obstacles, "turns", False)) and len(sample.primitives.indices) > 0
        self.mj_model = build_model(robot, obstacles.radii, sample.spheres.positions, dt, integrator,
                                    (sample.half_spaces.normals, sample.poses[self._planes, :3]), sample.primitives)
        self.mj_data = mujoco.MjData(self.mj_model)
        model = robot.model
        self._continuous = [(model.joints[j].idx_q, model.joints[j].idx_v) for j in range(1, model.njoints)
                            if model.joints[j].nq == 2]
        self._plain_q = np.array([model.joints[j].idx_q for j in range(1, model.njoints) if model.joints[j].nq == 1],
                                 dtype=int)
        self._plain_v = np.array([model.joints[j].idx_v for j in range(1, model.njoints) if model.joints[j].nq == 1],
                                 dtype=int)
        self._q = np.zeros(model.nq)
        # the same layout (no continuous joint, q's order): qpos is q
        self._same_layout = not self._continuous and np.array_equal(self._plain_q, np.arange(model.nq)) and \
            np.array_equal(self._plain_v, np.arange(model.nq))
        data = self.mj_data  # MjData's arrays are views of its buffers: taken once, not at every step
        self._qpos, self._qvel, self._force, self._mocap_pos = data.qpos, data.qvel, data.qfrc_applied, data.mocap_pos

    def to_mujoco(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's qpos (one angle per joint) from Pinocchio's q (cos, sin for continuous joints)."""
        qpos = np.empty(self.mj_model.nq)
        qpos[self._plain_v] = q[self._plain_q]
        for iq, iv in self._continuous:
            qpos[iv] = np.arctan2(q[iq + 1], q[iq])
        return qpos

    def to_pinocchio(self, qpos: np.ndarray) -> np.ndarray:
        q = self._q.copy()
        q[self._plain_q] = qpos[self._plain_v]
        for iq, iv in self._continuous:
            q[iq], q[iq + 1] = np.cos(qpos[iv]), np.sin(qpos[iv])
        return q

    def step(self, q, v, tau, t):
        data = self.mj_data
        data.time = t
        self._qpos[:] = q if self._same_layout else self.to_mujoco(q)
        self._qvel[:] = v
        self._force[:] = tau
        if len(self.obstacles):
            sample = self.obstacles.sample(t)
            K_s = len(sample.spheres.indices)
            self._mocap_pos[:K_s] = sample.spheres.positions
            if len(self._others):
                self._mocap_pos[K_s:] = sample.poses[self._others, :3]
            if self._turning_primitives:  # their orientations too (x, y, z, w to MuJoCo's w, x, y, z)
                xyzw = sample.poses[sample.primitives.indices, 3:]
                data.mocap_quat[K_s + len(self._planes):] = xyzw[:, [3, 0, 1, 2]]
        mujoco.mj_step(self.mj_model, data)
        ncon = data.ncon
        self.contacts = ncon
        self.penetration = float(max(0.0, -np.min(data.contact.dist[:ncon]))) if ncon else 0.0
        return (self._qpos.copy() if self._same_layout else self.to_pinocchio(self._qpos)), self._qvel.copy()


__all__ = ["MujocoEngine", "build_model"]
