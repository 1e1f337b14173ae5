"""Robots the toolkit knows by name: arms shipped by example-robot-data and URDFs in ``robots/``.

example-robot-data lays its robots out as ``<share>/example-robot-data/robots/<package>/...``,
and its ``package://example-robot-data/...`` URIs resolve against ``<share>``. Where ``<share>``
is depends on how it was installed; :func:`robot_search_folders` tries, in order:

1. the folders in ``$COLLIDABILITY_ROBOT_PATH`` (``os.pathsep``-separated): each a prefix (with
   ``share/example-robot-data/robots``), a share folder, or the ``robots`` folder itself;
2. example-robot-data's own Python API (``example_robot_data.getModelPath``, older releases
   and some distribution builds);
3. the pip wheel's layout (``<site-packages>/cmeel.prefix/share``);
4. conda (``$CONDA_PREFIX/share``), the running Python's prefix (``sys.prefix/share``);
5. ROS and Pinocchio's package paths (``$ROS_PACKAGE_PATH``, ``$AMENT_PREFIX_PATH``) and
   robotpkg's ``/opt/openrobots/share``.

Each arm is taken from the first place that has its URDF; ``collidability robots`` says where.
"""

from __future__ import annotations

import importlib.metadata
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .errors import RobotLoadError, _choices

#: Extra folders to search for example-robot-data's robots (``os.pathsep``-separated).
ROBOT_PATH_VARIABLE = "COLLIDABILITY_ROBOT_PATH"
_ERD = Path("example-robot-data") / "robots"


@dataclass(frozen=True)
class RobotSpec:
    """How to load one named robot.

    Attributes:
        name: Registry name, e.g. ``"panda"``.
        urdf: Path of the URDF file.
        end_effector: Default end-effector frame.
        locked_joints: Joints locked by default (e.g. grippers).
        source: ``"example-robot-data"`` or ``"robots/"``.
        description: One line for ``collidability robots``.
        package_dirs: Folders that ``package://`` URIs resolve against.
        found_by: Which search found it (``"pip wheel"``, ``"$COLLIDABILITY_ROBOT_PATH"``, ...).
    """

    name: str
    urdf: Path
    end_effector: str
    locked_joints: tuple[str, ...] = ()
    source: str = "example-robot-data"
    description: str = ""
    package_dirs: tuple[Path, ...] = field(default_factory=tuple)
    found_by: str = ""


def _share_of(folder: Path) -> Path | None:
    """The share folder of ``folder`` (a prefix, a share folder, or ``.../example-robot-data/robots``)
    that holds ``example-robot-data/robots``, if any."""
    folder = folder.expanduser()
    candidates = [folder, folder / "share"]
    if folder.name == "robots" and folder.parent.name == "example-robot-data":
        candidates.append(folder.parent.parent)
    for share in candidates:
        if (share / _ERD).is_dir():
            return share.resolve()
    return None


def _api_share() -> Path | None:
    try:
        import example_robot_data  # type: ignore[import-not-found]
    except ImportError:
        return None
    get = getattr(example_robot_data, "getModelPath", None)
    if get is None:
        return None
    try:
        # getModelPath(subpath) returns the folder that holds 'subpath' (its share/robots parent)
        found = Path(get("panda_description/urdf/panda.urdf"))
    except Exception:  # noqa: BLE001 - an old API that cannot find its data: try the next place
        return None
    for candidate in (found, found.parent):
        share = _share_of(candidate)
        if share is not None:
            return share
    return None


def _pip_share() -> Path | None:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    return _share_of(Path(str(dist.locate_file("cmeel.prefix/share"))))


def _env_folders(variable: str) -> list[Path]:
    return [Path(p) for p in os.environ.get(variable, "").split(os.pathsep) if p]


def robot_search_folders() -> list[tuple[str, Path]]:
    """``(how found, share folder)`` for every place that holds example-robot-data's robots,
    in search order (module docstring), without repeats."""
    places: list[tuple[str, Path | None]] = []
    places += [(f"${ROBOT_PATH_VARIABLE}", _share_of(p)) for p in _env_folders(ROBOT_PATH_VARIABLE)]
    places.append(("example_robot_data Python API", _api_share()))
    places.append(("pip wheel", _pip_share()))
    if os.environ.get("CONDA_PREFIX"):
        places.append(("conda ($CONDA_PREFIX)", _share_of(Path(os.environ["CONDA_PREFIX"]))))
    places.append(("sys.prefix", _share_of(Path(sys.prefix))))
    places += [("$ROS_PACKAGE_PATH", _share_of(p)) for p in _env_folders("ROS_PACKAGE_PATH")]
    places += [("$AMENT_PREFIX_PATH", _share_of(p)) for p in _env_folders("AMENT_PREFIX_PATH")]
    places.append(("robotpkg", _share_of(Path("/opt/openrobots"))))
    seen: set[Path] = set()
    out = []
    for how, share in places:
        if share is not None and share not in seen:
            seen.add(share)
            out.append((how, share))
    return out


def _searched() -> str:
    return (f"${ROBOT_PATH_VARIABLE}, example-robot-data's Python API, its pip wheel, $CONDA_PREFIX/share, "
            f"{sys.prefix}/share, $ROS_PACKAGE_PATH, $AMENT_PREFIX_PATH and /opt/openrobots/share")


def example_robot_data_share() -> Path | None:
    """The first share folder that holds ``example-robot-data/robots``, or ``None``."""
    folders = robot_search_folders()
    return folders[0][1] if folders else None


def bundled_data_dir(kind: str) -> Path:
    """``robots`` or ``configs``: inside the installed wheel, or at the repository root."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_data" / kind, here.parents[1] / kind):
        if candidate.is_dir():
            return candidate
    raise RobotLoadError(f"the bundled {kind}/ folder was not found next to {here}")  # pragma: no cover


# (relative URDF path, end-effector, locked joints, description)
_ERD_ARMS: dict[str, tuple[str, str, tuple[str, ...], str]] = {
    "panda": (
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        ("panda_finger_joint1", "panda_finger_joint2"),
        "Franka Emika Panda, 7 DoF, fingers locked",
    ),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", (), "Universal Robots UR5, 6 DoF"),
    "kinova": (
        "kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        (),
        "Kinova Jaco2 j2s6s200, 6 DoF (3 continuous joints), fingers fixed in the URDF",
    ),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef", (), "UFactory xArm7, 7 DoF"),
    "z1": ("z1_description/urdf/z1.urdf", "gripperStator", ("jointGripper",), "Unitree Z1, 6 DoF, gripper locked"),
    "talos_left_arm": (
        "talos_data/robots/talos_left_arm.urdf",
        "arm_left_7_link",
        ("gripper_left_joint",),
        "PAL Talos left arm, 6 DoF, gripper locked",
    ),
}

# (file in robots/, end-effector, description)
_BUNDLED: dict[str, tuple[str, str, str]] = {
    "choi_kim_4link": ("choi_kim_4link.urdf", "end_effector", "The paper's 4-link arm: yaw + 3 pitch, 1 m, 10 kg links"),
    "planar_3link": ("planar_3link.urdf", "end_effector", "Planar 3-link arm (0.5 m links), for fast tests"),
}


def registry() -> dict[str, RobotSpec]:
    """Every named robot that was found, example-robot-data arms first."""
    specs: dict[str, RobotSpec] = {}
    folders = robot_search_folders()
    for name, (rel, ee, locked, desc) in _ERD_ARMS.items():
        for how, share in folders:
            urdf = share / _ERD / rel
            if urdf.is_file():
                specs[name] = RobotSpec(name, urdf, ee, locked, "example-robot-data", desc, (share,), how)
                break
    robots_dir = bundled_data_dir("robots")
    for name, (fname, ee, desc) in _BUNDLED.items():
        specs[name] = RobotSpec(name, robots_dir / fname, ee, (), "robots/", desc, (robots_dir,), "bundled")
    return specs


def robot_spec(name: str) -> RobotSpec:
    """The spec of a named robot, or a :class:`RobotLoadError` that lists the names (and, for an
    example-robot-data arm that was not found, where it was looked for)."""
    specs = registry()
    if name in specs:
        return specs[name]
    if name in _ERD_ARMS:
        raise RobotLoadError(
            f"robot {name!r} comes from example-robot-data, whose {_ERD_ARMS[name][0]} was not found; searched "
            f"{_searched()}. Install it (pip install example-robot-data, or conda install -c conda-forge "
            f"example-robot-data), or add the folder that holds example-robot-data/robots to ${ROBOT_PATH_VARIABLE}")
    raise RobotLoadError(f"unknown robot name {name!r}; {_choices(specs)} (or give a path to a .urdf file)")
