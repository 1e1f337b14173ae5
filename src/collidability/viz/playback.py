"""A self-contained meshcat playback (``playback.html``) and a live viewer.

The HTML is built without a meshcat server: :class:`RecordingWindow` takes meshcat's
commands as the server would, keeps its scene tree, and writes the same static HTML the
server's ``get_scene`` returns (the viewer's JavaScript inlined), so the file opens offline.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation
from meshcat.servers.tree import SceneTree, find_node, walk
from meshcat.servers.zmqserver import VIEWER_ROOT, create_command
from pinocchio.visualize import MeshcatVisualizer

from ..errors import CollidabilityError
from ..obstacles import ConvexMesh, Shape, as_scene
from .regions import region_faces

HALF_SPACE_DRAWN_SIDE = 2.0  # [m]: the square drawn for a half-space (it is unbounded)
HALF_SPACE_CAMERA_GAP = 0.3  # [m]: the camera starts at least this far on a half-space's free side
CLOUD_POINTS_DRAWN = 20000  # a point cloud draws at most this many of its points (an even subsample)
CLOUD_POINT_SIZE = 0.006  # [m]
CLOUD_SPHERE_OPACITY = 0.2  # a cloud's cover spheres, faint so that its points show
REGION_FACE_THICKNESS = 0.004  # [m]: a workspace box's face, drawn as a thin slab

_HTML = """<!DOCTYPE html>
<html>
<head><meta charset=utf-8><title>{title}</title></head>
<body>
<div id="meshcat-pane"></div>
<script>
window.__playbackErrors = [];
window.addEventListener("error", function (e) {{ window.__playbackErrors.push(String(e.message)); }});
</script>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
</script>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</body>
</html>
"""


class RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: records commands into a scene tree."""

    def __init__(self) -> None:
        self.tree = SceneTree()

    def send(self, command) -> None:
        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p] if "path" in data else []
        kind = data["type"]
        if kind == "set_animation":
            find_node(self.tree, []).animation = packed
            return
        node = find_node(self.tree, path)
        if kind == "set_transform":
            node.transform = packed
        elif kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()

    def static_html(self, title: str = "collidability playback") -> str:
        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(create_command(node.object))
            for prop in node.properties:
                commands.append(create_command(prop))
            if node.transform is not None:
                commands.append(create_command(node.transform))
            if node.animation is not None:
                commands.append(create_command(node.animation))
        mainminjs = (Path(VIEWER_ROOT) / "main.min.js").read_text()
        return _HTML.format(title=title, mainminjs=mainminjs, commands="\n".join(commands))


def _colour(rgb: tuple[float, float, float]) -> int:
    return int(rgb[0] * 255) << 16 | int(rgb[1] * 255) << 8 | int(rgb[2] * 255)


def build_scene(vis: meshcat.Visualizer, robot, ellipsoids, log, obstacles, fps: float = 30.0,
                geometry: str = "auto", regions: Sequence[tuple[np.ndarray, np.ndarray]] = ()) -> Animation:
    """Robot meshes, ellipsoids (group ``ellipsoids``, hideable), obstacles and paths, animated.

    ``obstacles`` is the run's :class:`~collidability.obstacles.Scene` (or the radii of sphere
    obstacles): each obstacle is a node moved by the log's poses, its shape drawn in its frame
    (a sphere, a box, a capsule; a half-space as a 2 m square slab whose top face is the plane).

    ``regions``: the world-frame boxes ``(lower, upper)`` the filter keeps a point of the arm
    inside (:meth:`SafetyFilter.regions`, e.g. ``controller.safety.workspace``): each finite face
    is drawn as a faint red pane (group ``workspace``), open sides spanning the end-effector's path.

    ``geometry`` picks the robot geometry drawn: ``"visual"``, ``"collision"`` or ``"auto"``
    (visual, unless a visual mesh is a Collada ``.dae`` file: meshcat 0.3.2's viewer rotates
    ``Z_UP`` Collada meshes out of place, so those robots are drawn with their collision meshes).
    """
    if geometry == "auto":
        dae = any(g.meshPath.lower().endswith(".dae") for g in robot.visual_model.geometryObjects)
        geometry = "collision" if dae else "visual"
    if geometry not in ("visual", "collision"):
        raise CollidabilityError(f"unknown playback geometry {geometry!r}; valid choices: 'auto', 'visual', 'collision'")
    geom_model = robot.visual_model if geometry == "visual" else robot.collision_model
    # Pinocchio's visualizer loads only the visual model's meshes: hand it the one we draw.
    viz = MeshcatVisualizer(robot.model, robot.collision_model, geom_model)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName="robot")
    visual_data = geom_model.createData()
    data = robot.model.createData()
    ell_names = [n for n in robot.link_names if n in ellipsoids]
    for name in ell_names:
        e = ellipsoids[name]
        vis["ellipsoids"][name].set_object(
            mg.Ellipsoid(e.radii), mg.MeshLambertMaterial(color=0x3388FF, opacity=0.25, transparent=True))
    palette = [(0.1, 0.7, 0.3), (0.9, 0.4, 0.1), (0.6, 0.2, 0.8), (0.2, 0.6, 0.9), (0.8, 0.8, 0.1)]
    scene = as_scene(obstacles)
    in_cloud = {int(i) for cloud in scene.point_clouds for i in cloud.indices}
    colours: dict[object, tuple[float, float, float]] = {}
    for k, obstacle in enumerate(scene.obstacles):
        key = _piece_of(obstacle) or k  # a mesh's convex pieces share its colour
        colour = colours.setdefault(key, palette[len(colours) % len(palette)])
        _draw_shape(vis["obstacles"][f"obstacle{k + 1}"], obstacle.shape, colour,
                    opacity=CLOUD_SPHERE_OPACITY if k in in_cloud else None)
    for r, (lower, upper) in enumerate(regions):
        for f, (axis, _, low, high) in enumerate(region_faces(lower, upper, log.x_e[: log.steps])):
            size = high - low
            size[axis] = REGION_FACE_THICKNESS
            T = np.eye(4)
            T[:3, 3] = 0.5 * (low + high)
            node = vis["workspace"][f"region{r + 1}"][f"face{f + 1}"]
            node.set_object(mg.Box(size.tolist()), mg.MeshLambertMaterial(color=0xE04040, opacity=0.18,
                                                                          transparent=True))
            node.set_transform(T)
    for cloud in (c for c in scene.point_clouds if len(c.indices)):  # in the first sphere's frame: it carries them
        _draw_points(vis["obstacles"][f"obstacle{int(cloud.indices[0]) + 1}"]["points"], cloud.offsets)
    if log.steps > 1:
        vis["paths"]["end_effector"].set_object(
            mg.Line(mg.PointsGeometry(log.x_e.T.astype(np.float32)), mg.LineBasicMaterial(color=0xFF2222)))
        vis["paths"]["desired"].set_object(
            mg.Line(mg.PointsGeometry(log.x_d.T.astype(np.float32)), mg.LineBasicMaterial(color=0x222222)))
    # Frame the arm: meshcat's camera sits in a y-up frame, (x, y, z)_three = (x, z, -y)_world.
    extent = max(float(np.max(np.linalg.norm(log.x_e[: log.steps], axis=1))) if log.steps else 1.0, 0.5)
    start = scene.sample(0.0)
    planes = start.half_spaces
    corners = [np.array([sx * 1.5, sy * 1.1, 0.9]) * extent for sx, sy in ((1, 1), (-1, 1), (1, -1), (-1, -1))]
    free = [c for c in corners if np.all(planes.normals @ c >= planes.offsets + HALF_SPACE_CAMERA_GAP)] or corners[:1]
    target = log.x_e[: log.steps].mean(axis=0) if log.steps else np.zeros(3)
    # the first view from the free side of every wall and floor with the fewest boxes in front of the arm
    halves = [scene.obstacles[int(i)].shape.bounding_half_extents for i in start.primitives.indices]
    camera_world = min(free, key=lambda c: _boxes_crossed(c, target, start.primitives, halves))
    for normal, offset in zip(planes.normals, planes.offsets):  # none: pushed onto the free sides
        camera_world = camera_world + max(0.0, offset + HALF_SPACE_CAMERA_GAP - float(normal @ camera_world)) * normal
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(camera_world[0]), float(camera_world[2]), float(-camera_world[1])])
    duration = float(log.t[log.steps - 1]) if log.steps else 0.0
    n_frames = max(1, int(duration * fps) + 1)
    steps = np.clip(np.round(np.linspace(0, max(log.steps - 1, 0), n_frames)).astype(int), 0, max(log.steps - 1, 0))
    animation = Animation(default_framerate=fps)
    nodes = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in geom_model.geometryObjects]
    for frame_index, k in enumerate(steps):
        q = log.q[k]
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, geom_model, visual_data)
        with animation.at_frame(vis, frame_index) as frame:
            for geom, node, oMg in zip(geom_model.geometryObjects, nodes, visual_data.oMg):
                # As pinocchio's MeshcatVisualizer.updatePlacements: scale applied on the right.
                T = oMg.homogeneous @ np.diag(np.append(np.asarray(geom.meshScale, dtype=float), 1.0))
                frame[node].set_transform(T)
            for name in ell_names:
                info = robot.link(name)
                oMl = data.oMi[info.joint_id] * info.joint_from_link
                world = ellipsoids[name].transformed(oMl.rotation, oMl.translation)
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = world.rotation, world.center
                frame["ellipsoids"][name].set_transform(T)
            for j in range(len(scene)):
                x, y, z, w = log.obstacle_quaternions[k, j]
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = pin.Quaternion(w, x, y, z).toRotationMatrix(), log.obstacle_centers[k, j]
                frame["obstacles"][f"obstacle{j + 1}"].set_transform(T)
    return animation


def _piece_of(obstacle) -> str | None:
    """The mesh a convex piece came from: the name ``<mesh>_<k>`` of a ``ConvexMesh`` less its
    number (the builder names a split mesh's pieces so), else ``None``."""
    stem, _, number = obstacle.name.rpartition("_")
    return stem if isinstance(obstacle.shape, ConvexMesh) and stem and number.isdigit() else None


def _draw_points(node, offsets: np.ndarray) -> None:
    """A cloud's points (N, 3) in ``node``'s frame, at most ``CLOUD_POINTS_DRAWN`` of them (an even
    subsample beyond)."""
    stride = max(1, -(-len(offsets) // CLOUD_POINTS_DRAWN))
    drawn = np.ascontiguousarray(offsets[::stride].T, dtype=np.float32)
    colours = np.full(drawn.shape, 0.15, dtype=np.float32)
    node.set_object(mg.PointCloud(drawn, colours, size=CLOUD_POINT_SIZE))


def _draw_shape(node, shape: Shape, rgb: tuple[float, float, float], opacity: float | None = None) -> None:
    """``shape`` under ``node`` (its frame), in the colour ``rgb`` (``opacity``: its default),
    built from its ``Shape.geometry``."""
    kind, p = shape.geometry()
    if kind == "sphere":
        node["shape"].set_object(mg.Sphere(p["radius"]), mg.MeshLambertMaterial(
            color=_colour(rgb), opacity=0.8 if opacity is None else opacity, transparent=True))
        return
    material = mg.MeshLambertMaterial(color=_colour(rgb), opacity=0.6, transparent=True)
    if kind == "box":
        node["shape"].set_object(mg.Box((2.0 * np.asarray(p["half_extents"])).tolist()), material)
        return
    if kind == "capsule":  # meshcat's cylinder runs along its y axis: turned onto z, and two caps
        node["shape"]["body"].set_object(mg.Cylinder(max(2.0 * p["half_length"], 1e-6), p["radius"]), material)
        node["shape"]["body"].set_transform(_y_to_z())
        for name, z in (("cap_top", p["half_length"]), ("cap_bottom", -p["half_length"])):
            node["shape"][name].set_object(mg.Sphere(p["radius"]), material)
            T = np.eye(4)
            T[2, 3] = z
            node["shape"][name].set_transform(T)
        return
    if kind == "cylinder":
        node["shape"]["body"].set_object(mg.Cylinder(2.0 * p["half_length"], p["radius"]), material)
        node["shape"]["body"].set_transform(_y_to_z())
        return
    if kind == "ellipsoid":
        node["shape"].set_object(mg.Ellipsoid(list(p["radii"])), material)
        return
    if kind == "mesh":
        node["shape"].set_object(mg.TriangularMeshGeometry(p["vertices"], p["triangles"]), material)
        return
    if kind != "half_space":
        raise CollidabilityError(f"the playback cannot draw a {type(shape).__name__} (geometry {kind!r}); it draws "
                                 "sphere, box, capsule, cylinder, ellipsoid, mesh and half_space geometries")
    normal = np.asarray(p["normal"], dtype=float)
    side, thickness = HALF_SPACE_DRAWN_SIDE, 0.01
    node["shape"].set_object(mg.Box([side, side, thickness]),
                             mg.MeshLambertMaterial(color=0x999999, opacity=0.35, transparent=True))
    T = np.eye(4)  # the slab's +z along the normal, its top face on the plane
    T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), normal).matrix()
    T[:3, 3] = -0.5 * thickness * normal
    node["shape"].set_transform(T)


def _boxes_crossed(a: np.ndarray, b: np.ndarray, boxes, halves: list[np.ndarray]) -> int:
    """How many of a sample's primitives (their bounding boxes: ``halves``, each shape's
    ``Shape.bounding_half_extents``) the segment ``a`` to ``b`` crosses (the slab test in each
    shape's frame)."""
    crossed = 0
    for half, position, frame in zip(halves, boxes.positions, boxes.frames):
        if not np.all(np.isfinite(half)):  # a turning half-space: not a box in the way
            continue
        start, step = frame.T @ (a - position), frame.T @ (b - a)
        low, high = 0.0, 1.0
        for i in range(3):
            if abs(step[i]) < 1e-12:
                if abs(start[i]) > half[i]:
                    low, high = 1.0, 0.0
                continue
            t0, t1 = sorted(((-half[i] - start[i]) / step[i], (half[i] - start[i]) / step[i]))
            low, high = max(low, t0), min(high, t1)
        crossed += low <= high
    return crossed


def _y_to_z() -> np.ndarray:
    """(4, 4) the rotation taking meshcat's cylinder axis (+y) to +z."""
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(np.pi / 2, 0.0, 0.0)
    return T


def write_playback(path: str | Path, robot, ellipsoids, log, obstacles, fps: float = 30.0,
                   geometry: str = "auto", regions: Sequence[tuple[np.ndarray, np.ndarray]] = ()) -> Path:
    """Write ``playback.html``: the animated scene, self-contained, opens offline by double-click
    (:func:`build_scene`'s arguments)."""
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    animation = build_scene(vis, robot, ellipsoids, log, obstacles, fps, geometry, regions)
    vis.set_animation(animation, play=True, repetitions=0)
    path = Path(path)
    path.write_text(window.static_html(title=f"collidability: {robot.name}"))
    return path


def view_live(robot, ellipsoids, log, obstacles, fps: float = 30.0, open_browser: bool = True,
              geometry: str = "auto", regions: Sequence[tuple[np.ndarray, np.ndarray]] = ()) -> str:
    """Replay a run in a live meshcat server; returns its URL."""
    vis = meshcat.Visualizer()
    animation = build_scene(vis, robot, ellipsoids, log, obstacles, fps, geometry, regions)
    vis.set_animation(animation, play=True, repetitions=0)
    if open_browser:
        vis.open()
    return vis.url()
