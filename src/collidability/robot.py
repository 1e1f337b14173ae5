"""A robot model for torque control: Pinocchio model, collision and visual geometry, task setup."""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .errors import InvalidFrame, InvalidJoint, RobotLoadError
from .robot_registry import RobotSpec, example_robot_data_share, robot_spec
from .tasks import TASKS, Task, make_task

TaskKind = Literal["position", "pose", "position_xy"]
# Rows of the 6-D LOCAL_WORLD_ALIGNED frame Jacobian (linear, angular) that each task keeps.
TASK_ROWS: dict[str, tuple[int, ...]] = {kind: cls.rows for kind, cls in TASKS.items()}
TASK_DIMENSION = {kind: len(rows) for kind, rows in TASK_ROWS.items()}

# Joint types whose single velocity DoF the kinematic Hessian code handles.
_ONE_DOF_JOINTS = ("JointModelR", "JointModelP")
#: ``locked_joints`` value that locks every joint not on the chain from the root to the end-effector.
OFF_CHAIN = "off_chain"
#: A link with neither collision nor visual geometry gets an ellipsoid from its URDF inertia when it
#: weighs at least this much [kg]; a lighter one is a frame, not a body (tool frames, flanges).
MIN_BODY_MASS = 0.01
MIN_INERTIA_SEMI_AXIS = 0.005  # [m] the inertia ellipsoid's thinnest semi-axis


def off_chain_joints(model: pin.Model, end_effector: str) -> list[str]:
    """The moving joints of ``model`` that do not move the frame ``end_effector``."""
    chain = set(model.supports[model.frames[find_frame_id(model, end_effector)].parentJoint])
    return [model.names[j] for j in range(1, model.njoints) if j not in chain]


def inertia_ellipsoid(mass: float, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The uniform solid ellipsoid with a body's ``mass`` [kg] and ``inertia`` (3, 3) about its
    centre of mass [kg m^2]: ``(semi-axes (3,) [m], rotation (3, 3) of its axes in the inertia's
    frame)``. From ``I_1 = m (b^2 + c^2) / 5`` and its two twins; a semi-axis that the inertia
    leaves at or below zero (a rod, a plate) gets :data:`MIN_INERTIA_SEMI_AXIS`."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    total = moments.sum()
    squared = 5.0 / (2.0 * mass) * (total - 2.0 * moments)
    semi_axes = np.sqrt(np.maximum(squared, MIN_INERTIA_SEMI_AXIS ** 2))
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return semi_axes, axes


def complete_collision_geometry(model: pin.Model, collision: pin.GeometryModel, visual: pin.GeometryModel,
                                description) -> list[str]:
    """Give every moving URDF link (a body frame that some joint of the URDF moves) with no
    collision geometry the best geometry the URDF has, so that no link is left out of avoidance
    and clearance without a word.

    - visual geometry only: its visual shapes serve as collision geometry;
    - no geometry, mass >= :data:`MIN_BODY_MASS`: its inertia ellipsoid
      (:func:`inertia_ellipsoid`, a ``coal.Ellipsoid`` at the centre of mass);
    - neither: a frame, not a body; left out.

    Links fixed to the world (a base drawn with visual geometry only, such as the paper arm's) are
    left as the URDF gives them: no joint can move them away from an obstacle.

    Returns one note per link so treated (the run prints them and keeps them in ``metrics.json``).
    """
    import coal

    with_collision = {int(g.parentFrame) for g in collision.geometryObjects}
    visual_by_frame: dict[int, list] = {}
    for g in visual.geometryObjects:
        visual_by_frame.setdefault(int(g.parentFrame), []).append(g)
    inertials = {} if description is None else {link.name: link.inertial for link in description.robot.links}
    visual_only, from_inertia = [], []
    for fid, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY or fid in with_collision or frame.parentJoint == 0:
            continue
        if fid in visual_by_frame:
            for g in visual_by_frame[fid]:
                collision.addGeometryObject(pin.GeometryObject(g))
            visual_only.append(frame.name)
            continue
        inertial = inertials.get(frame.name)
        if inertial is None or inertial.mass is None or inertial.mass < MIN_BODY_MASS:
            continue
        inertia = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), dtype=float)
        semi_axes, axes = inertia_ellipsoid(float(inertial.mass), inertia)
        origin = np.asarray(inertial.origin if inertial.origin is not None else np.eye(4), dtype=float)
        link_from_ellipsoid = pin.SE3(origin[:3, :3] @ axes, origin[:3, 3])
        collision.addGeometryObject(pin.GeometryObject(
            f"{frame.name}_inertia_ellipsoid", int(frame.parentJoint), fid, frame.placement * link_from_ellipsoid,
            coal.Ellipsoid(*semi_axes)))
        from_inertia.append(f"{frame.name} ({inertial.mass:.3g} kg, semi-axes {np.round(semi_axes, 4).tolist()} m)")
    notes = []
    if visual_only:
        notes.append(f"links with visual geometry only, whose visual shapes serve as their collision geometry: "
                     f"{', '.join(visual_only)}")
    if from_inertia:
        notes.append(f"links with no geometry but a mass >= {MIN_BODY_MASS} kg, whose inertia ellipsoid serves as their "
                     f"collision geometry (ellipsoids.overrides.<link> changes it): {', '.join(from_inertia)}")
    return notes


def mimic_joints(description) -> dict[str, tuple[str, float, float]]:
    """``{joint: (the joint it mimics, multiplier, offset)}`` from the URDF's ``<mimic>`` tags."""
    if description is None:
        return {}
    return {j.name: (j.mimic.joint, float(j.mimic.multiplier if j.mimic.multiplier is not None else 1.0),
                     float(j.mimic.offset or 0.0)) for j in description.robot.joints if j.mimic is not None}


def find_frame_id(model: pin.Model, name: str) -> int:
    """Frame id of ``name``, preferring a BODY frame when a joint frame has the same name."""
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    if not matches:
        raise InvalidFrame(name, sorted({f.name for f in model.frames}))
    for kind in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
        for i in matches:
            if model.frames[i].type == kind:
                return i
    return matches[0]


def _resolve_package_uri(filename: str, urdf_dir: Path, package_dirs: Sequence[Path]) -> list[Path]:
    """The candidate files a URDF mesh ``filename`` can denote (package://, file://, relative)."""
    if filename.startswith("package://"):
        rel = filename[len("package://") :]
        return [Path(d) / rel for d in package_dirs]
    if filename.startswith("file://"):
        return [Path(filename[len("file://") :])]
    p = Path(filename)
    return [p] if p.is_absolute() else [urdf_dir / p]


def validate_urdf(urdf: Path, package_dirs: Sequence[Path]):
    """Parse ``urdf`` with yourdfpy and check every mesh it references exists.

    Returns the ``yourdfpy.URDF`` object. Raises :class:`RobotLoadError` naming the file,
    the XML line, or the link and mesh at fault.
    """
    import lxml.etree
    import yourdfpy

    if not urdf.is_file():
        raise RobotLoadError(f"URDF file not found: {urdf}")
    try:
        lxml.etree.parse(str(urdf))
    except lxml.etree.XMLSyntaxError as exc:
        raise RobotLoadError(f"malformed XML in {urdf}: {exc}") from exc
    try:
        description = yourdfpy.URDF.load(
            str(urdf), build_scene_graph=False, load_meshes=False, build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises several types; name the file either way
        raise RobotLoadError(f"invalid URDF {urdf}: {type(exc).__name__}: {exc}") from exc
    for link in description.robot.links:
        for kind, elements in (("collision", link.collisions), ("visual", link.visuals)):
            for element in elements:
                mesh = element.geometry.mesh if element.geometry is not None else None
                if mesh is None:
                    continue
                candidates = _resolve_package_uri(mesh.filename, urdf.parent, package_dirs)
                if not any(c.is_file() for c in candidates):
                    raise RobotLoadError(
                        f"link {link.name!r} {kind} mesh {mesh.filename!r} not found; looked in: "
                        + ", ".join(str(c) for c in candidates)
                    )
    return description


@dataclass(frozen=True)
class LinkInfo:
    """A link (URDF body) and the joint that moves it.

    Attributes:
        name: Link (body frame) name.
        frame_id: Pinocchio frame id of the link.
        joint_id: Pinocchio joint that the link is rigidly attached to (0: the fixed base).
        joint_from_link: Placement of the link frame in the joint frame.
        geometry_ids: Collision geometry objects attached to this link.
    """

    name: str
    frame_id: int
    joint_id: int
    joint_from_link: pin.SE3
    geometry_ids: tuple[int, ...]


class Robot:
    """A Pinocchio model with collision and visual geometry, an end-effector and a task kind.

    Build one with :meth:`load` (a registry name or a URDF path). Locked joints are removed
    by :func:`pinocchio.buildReducedModel` at the configuration ``locked_q`` (neutral by default).

    Attributes:
        model: The (reduced) kinematic and dynamic model.
        collision_model, visual_model: Geometry in the reduced model's joint frames.
        end_effector: End-effector frame name; ``end_effector_id`` its frame id.
        task: the primary :class:`~collidability.tasks.Task` (``position`` m = 3, ``pose`` m = 6,
            ``position_xy`` m = 2 for planar arms); :meth:`with_task` gives the same robot with
            another one, without reloading.
        torque_limits: |tau_i| bound per velocity DoF in [N m] (URDF effort limits by default).
        links: Every link with collision geometry, in model order.
        notes: What :meth:`load` did that a user should know: links given geometry
            (:func:`complete_collision_geometry`), mimic joints locked.
        urdf: The URDF file it came from (``None`` when built in code); ``name`` the robot's name;
            ``package_dirs`` the folders ``package://`` URIs resolve in; ``description`` the
            ``yourdfpy.URDF`` that validated the file, if any. The constructor takes all of these
            as they are; :meth:`load` fills them from a file.
    """

    def __init__(
        self,
        model: pin.Model,
        collision_model: pin.GeometryModel,
        visual_model: pin.GeometryModel,
        end_effector: str,
        task: TaskKind | Task = "position",
        urdf: Path | None = None,
        name: str | None = None,
        package_dirs: Sequence[Path] = (),
        torque_limits: npt.ArrayLike | None = None,
        description=None,
    ) -> None:
        self.description = description  # the yourdfpy.URDF that validated the file, if any
        self.notes: list[str] = []
        if not isinstance(task, Task) and task not in TASKS:
            raise RobotLoadError(f"unknown task kind {task!r}; valid choices: {sorted(TASKS)}")
        self.model = model
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.task: Task = make_task(task)
        self.urdf = urdf
        self.name = name or model.name
        self.package_dirs = tuple(Path(p) for p in package_dirs)
        for jid in range(1, model.njoints):
            shortname = model.joints[jid].shortname()
            if model.joints[jid].nv != 1 or not shortname.startswith(_ONE_DOF_JOINTS):
                raise InvalidJoint(
                    model.names[jid], self.joint_names,
                    reason=f"joint {model.names[jid]!r} is {shortname}; only 1-DoF revolute, continuous "
                    "and prismatic joints are supported (lock it with locked_joints)",
                )
        if not any(f.name == end_effector for f in model.frames):
            raise InvalidFrame(end_effector, sorted({f.name for f in model.frames}), what="end-effector frame")
        self.end_effector = end_effector
        self.end_effector_id = find_frame_id(model, end_effector)
        self.end_effector_joint = model.frames[self.end_effector_id].parentJoint
        if torque_limits is None:
            torque_limits = np.asarray(model.effortLimit, dtype=float).copy()
        self.torque_limits = np.asarray(torque_limits, dtype=float).reshape(model.nv)
        if np.any(self.torque_limits <= 0):
            bad = [self.joint_names[i] for i in np.flatnonzero(self.torque_limits <= 0)]
            raise RobotLoadError(f"torque limits must be positive; joints {bad} have {self.torque_limits}")
        self.joint_support = self._joint_support_masks()
        self.dof_ancestor = self._dof_ancestor_matrix()
        self.links = self._collect_links()

    @property
    def nq(self) -> int:
        """The configuration's size (continuous joints take two: cos, sin)."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """The number of velocity DoFs (torques, ``dq``)."""
        return self.model.nv

    @property
    def task_dim(self) -> int:
        """The primary task's rows ``m`` (3 position, 6 pose, 2 planar position)."""
        return self.task.dim

    @property
    def task_rows(self) -> np.ndarray:
        """Rows of the 6-D frame Jacobian that the task keeps."""
        return np.asarray(self.task.rows)

    def with_task(self, task: TaskKind | Task) -> Robot:
        """The same robot (model, geometry and limits shared, not copied) with another primary task.
        Build a new :class:`RobotState` for it: the state sizes its Jacobian by the task."""
        other = copy.copy(self)
        other.task = make_task(task)
        return other

    def with_link_ellipsoid(self, name: str, center: npt.ArrayLike, rotation: npt.ArrayLike,
                            radii: npt.ArrayLike) -> Robot:
        """The same robot (model shared) with the link ``name``, a body frame without collision
        geometry, given a ``coal.Ellipsoid`` of semi-axes ``radii`` [m] at ``center`` [m] with axes
        ``rotation`` (3, 3), both in the link frame: how ``ellipsoids.overrides`` adds a link that
        the URDF gives no geometry and too little mass to count as a body."""
        import coal

        fid = next((i for i, f in enumerate(self.model.frames) if f.name == name and f.type == pin.FrameType.BODY),
                   None)
        if fid is None:
            raise InvalidFrame(name, sorted(f.name for f in self.model.frames if f.type == pin.FrameType.BODY),
                               what="link")
        frame = self.model.frames[fid]
        other = copy.copy(self)
        other.collision_model = self.collision_model.copy()
        other.collision_model.addGeometryObject(pin.GeometryObject(
            f"{name}_override_ellipsoid", int(frame.parentJoint), fid,
            frame.placement * pin.SE3(np.asarray(rotation, dtype=float), np.asarray(center, dtype=float)),
            coal.Ellipsoid(*np.asarray(radii, dtype=float))))
        other.links = other._collect_links()
        return other

    @property
    def joint_names(self) -> list[str]:
        """The kept joints' names, in model order (the universe left out)."""
        return list(self.model.names)[1:]

    @property
    def link_names(self) -> list[str]:
        """Links with collision geometry (the ones that get an ellipsoid)."""
        return [link.name for link in self.links]

    @property
    def urdf_links(self) -> list[str]:
        """Every link of the URDF, as yourdfpy parsed it (locked ones included)."""
        return [link.name for link in self.description.robot.links] if self.description is not None else []

    @property
    def urdf_joints(self) -> list[tuple[str, str]]:
        """Every joint of the URDF as (name, type), as yourdfpy parsed it."""
        if self.description is None:
            return []
        return [(joint.name, joint.type) for joint in self.description.robot.joints]

    @property
    def moving_links(self) -> list[LinkInfo]:
        """Links with collision geometry that some joint moves (not the fixed base)."""
        return [link for link in self.links if link.joint_id != 0]

    def link(self, name: str) -> LinkInfo:
        """The :class:`LinkInfo` of a link with collision geometry; :class:`InvalidFrame` otherwise."""
        for link in self.links:
            if link.name == name:
                return link
        raise InvalidFrame(name, self.link_names, what="link with collision geometry")

    def frame_id(self, name: str) -> int:
        """The Pinocchio frame id of ``name``; :class:`InvalidFrame` names the valid ones."""
        return find_frame_id(self.model, name)

    def joint_id(self, name: str) -> int:
        """The Pinocchio joint id of ``name``; :class:`InvalidJoint` names the valid ones."""
        if not self.model.existJointName(name):
            raise InvalidJoint(name, self.joint_names)
        return self.model.getJointId(name)

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration (nq,): zero angles and offsets."""
        return pin.neutral(self.model)

    def limited_coordinates(self) -> tuple[np.ndarray, list[str]]:
        """``(mask (nq,), joint name per q index)``: the configuration coordinates of 1-DoF joints
        with finite position limits (``upper > lower``); continuous joints' (cos, sin) have none."""
        model = self.model
        names = [""] * model.nq
        one = np.zeros(model.nq, bool)
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            if joint.nq == 1:
                one[joint.idx_q] = True
                names[joint.idx_q] = model.names[jid]
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        return one & np.isfinite(lower) & np.isfinite(upper) & (upper > lower), names

    def _joint_support_masks(self) -> np.ndarray:
        """(njoints, nv) 0/1: column k is 1 iff DoF k moves joint j."""
        masks = np.zeros((self.model.njoints, self.model.nv))
        for jid in range(1, self.model.njoints):
            for sid in self.model.supports[jid]:
                if sid == 0:
                    continue
                j = self.model.joints[sid]
                masks[jid, j.idx_v : j.idx_v + j.nv] = 1.0
        return masks

    def _dof_ancestor_matrix(self) -> np.ndarray:
        """(nv, nv) 0/1: A[k, j] = 1 iff DoF k is DoF j or moves it (k supports j)."""
        nv = self.model.nv
        ancestor = np.zeros((nv, nv))
        for jid in range(1, self.model.njoints):
            j = self.model.joints[jid]
            ancestor[:, j.idx_v] = self.joint_support[jid]
        return ancestor

    def _collect_links(self) -> list[LinkInfo]:
        by_frame: dict[int, list[int]] = {}
        for gid, geom in enumerate(self.collision_model.geometryObjects):
            by_frame.setdefault(int(geom.parentFrame), []).append(gid)
        links = []
        for fid in sorted(by_frame, key=lambda f: (self.model.frames[f].parentJoint, f)):
            frame = self.model.frames[fid]
            links.append(LinkInfo(frame.name, fid, int(frame.parentJoint), pin.SE3(frame.placement),
                                  tuple(by_frame[fid])))
        return links

    @classmethod
    def load(
        cls,
        robot: str | os.PathLike,
        end_effector: str | None = None,
        locked_joints: Sequence[str] | str | None = None,
        task: TaskKind | Task = "position",
        locked_q: dict[str, float] | None = None,
        package_dirs: Sequence[str | os.PathLike] = (),
        torque_limits: npt.ArrayLike | None = None,
    ) -> Robot:
        """Load a robot by registry name (``"panda"``) or URDF path.

        Args:
            robot: A name from :func:`collidability.robot_registry.registry` or a ``.urdf`` path.
            end_effector: End-effector frame; the registry default for named robots.
            locked_joints: Joints to lock, or ``"off_chain"`` (:data:`OFF_CHAIN`: every joint that does
                not move the end-effector); ``None`` takes the registry default (e.g. Panda fingers).
            task: ``"position"``, ``"pose"``, ``"position_xy"`` or a :class:`~collidability.tasks.Task`.
            locked_q: Values of locked joints [rad or m]; 0 (neutral) when not given.
            package_dirs: Extra folders for ``package://`` URIs; example-robot-data's is always added.
            torque_limits: Override of the URDF effort limits [N m], one per kept DoF.

        Links without collision geometry get the URDF's visual geometry or their inertia ellipsoid
        (:func:`complete_collision_geometry`). A ``<mimic>`` joint is locked (at its relation to the
        joint it follows, evaluated at that joint's locked or neutral value); ``notes`` says so.
        """
        spec: RobotSpec | None = None
        text = os.fspath(robot)
        if not text.lower().endswith((".urdf", ".xml")) and os.sep not in text and "/" not in text:
            spec = robot_spec(text)
            urdf = spec.urdf
        else:
            urdf = Path(text).expanduser().resolve()
        dirs = [Path(p) for p in package_dirs] + [urdf.parent]
        if spec is not None:
            dirs = list(spec.package_dirs) + dirs
        if spec is None or spec.source != "example-robot-data":  # an arm found there brings its share
            share = example_robot_data_share()
            dirs += [share] if share is not None else []
        description = validate_urdf(urdf, dirs)
        try:
            full_model = pin.buildModelFromUrdf(str(urdf))
            str_dirs = [str(d) for d in dirs]
            collision = pin.buildGeomFromUrdf(full_model, str(urdf), pin.COLLISION, package_dirs=str_dirs)
            visual = pin.buildGeomFromUrdf(full_model, str(urdf), pin.VISUAL, package_dirs=str_dirs)
        except (RuntimeError, ValueError) as exc:
            raise RobotLoadError(f"Pinocchio could not load {urdf}: {exc}") from exc
        notes = complete_collision_geometry(full_model, collision, visual, description)
        if end_effector is None:
            end_effector = spec.end_effector if spec is not None else None
        if end_effector is not None and not any(f.name == end_effector for f in full_model.frames):
            raise InvalidFrame(end_effector, sorted({f.name for f in full_model.frames}), what="end-effector frame")
        names = list(full_model.names)[1:]
        if locked_joints is None:
            locked_joints = spec.locked_joints if spec is not None else ()
        elif isinstance(locked_joints, str):
            if locked_joints != OFF_CHAIN:
                raise InvalidJoint(locked_joints, [OFF_CHAIN], reason=f"locked_joints is the string {locked_joints!r}; "
                                   f"give a list of joint names ({names}) or {OFF_CHAIN!r}")
            if end_effector is None:
                raise RobotLoadError(f"locked_joints: {OFF_CHAIN} needs the end-effector frame; give end_effector")
            locked_joints = off_chain_joints(full_model, end_effector)
        locked_joints = list(locked_joints)
        for jn in locked_joints:
            if not full_model.existJointName(jn):
                raise InvalidJoint(jn, names)
        q_ref = pin.neutral(full_model)
        for jn, value in (locked_q or {}).items():
            if jn not in locked_joints:
                raise InvalidJoint(jn, list(locked_joints), reason=f"locked_q names {jn!r}, which is not locked")
            q_ref[full_model.joints[full_model.getJointId(jn)].idx_q] = value
        for jn, (leader, multiplier, offset) in mimic_joints(description).items():
            if jn not in names or jn in (locked_q or {}):
                continue
            leader_value = q_ref[full_model.joints[full_model.getJointId(leader)].idx_q] \
                if full_model.existJointName(leader) else 0.0
            value = multiplier * leader_value + offset  # a locked mimic joint keeps the relation too
            q_ref[full_model.joints[full_model.getJointId(jn)].idx_q] = value
            if jn not in locked_joints:
                locked_joints.append(jn)
                notes.append(f"joint {jn!r} mimics {leader!r}; it is locked at {value:.4g} (the mimic relation at "
                             f"{leader!r} = {leader_value:.4g}; Pinocchio's URDF model would move it freely)")
        lock_ids = [full_model.getJointId(jn) for jn in locked_joints]
        if lock_ids:
            _rename_joints_named_like_links(full_model, lock_ids)
            model, (collision, visual) = pin.buildReducedModel(full_model, [collision, visual], lock_ids, q_ref)
        else:
            model = full_model
        if end_effector is None:
            end_effector = model.frames[len(model.frames) - 1].name
        robot_ = cls(model, collision, visual, end_effector, task=task, urdf=urdf,
                     name=spec.name if spec else urdf.stem, package_dirs=dirs, torque_limits=torque_limits,
                     description=description)
        robot_.notes = notes
        return robot_


def _rename_joints_named_like_links(model: pin.Model, joint_ids: Sequence[int]) -> None:
    """Rename each of ``joint_ids`` that shares its name with a link to ``"<name> (joint)"``, with
    its joint frame: ``pin.buildReducedModel`` turns a locked joint into a frame of its name and
    then finds it by name alone, which fails ("Several frames match") when a link has that name
    too (SO-100's ``gripper``)."""
    bodies = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    for jid in joint_ids:
        name = model.names[jid]
        if name not in bodies:
            continue
        model.names[jid] = f"{name} (joint)"
        for fid, frame in enumerate(model.frames):
            if frame.name == name and frame.type == pin.FrameType.JOINT:
                frame.name = f"{name} (joint)"
                model.frames[fid] = frame
