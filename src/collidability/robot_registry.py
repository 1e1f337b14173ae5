"""Robots the toolkit knows by name: arms shipped by example-robot-data and URDFs in ``robots/``.

example-robot-data (>= 6) ships its URDFs and meshes as installed data under
``<prefix>/share/example-robot-data/robots``; its ``package://example-robot-data/...``
URIs resolve against ``<prefix>/share``.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from .errors import RobotLoadError, _choices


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
    """

    name: str
    urdf: Path
    end_effector: str
    locked_joints: tuple[str, ...] = ()
    source: str = "example-robot-data"
    description: str = ""
    package_dirs: tuple[Path, ...] = field(default_factory=tuple)


@lru_cache(maxsize=1)
def example_robot_data_share() -> Path:
    """The ``share`` folder that holds ``example-robot-data/robots``."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover
        raise RobotLoadError("example-robot-data is not installed: pip install example-robot-data") from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():  # pragma: no cover
        raise RobotLoadError(f"example-robot-data's robots folder was not found under {share}")
    return share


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
    """Every named robot, example-robot-data arms first."""
    specs: dict[str, RobotSpec] = {}
    share = example_robot_data_share()
    for name, (rel, ee, locked, desc) in _ERD_ARMS.items():
        specs[name] = RobotSpec(
            name, share / "example-robot-data" / "robots" / rel, ee, locked, "example-robot-data", desc, (share,)
        )
    robots_dir = bundled_data_dir("robots")
    for name, (fname, ee, desc) in _BUNDLED.items():
        specs[name] = RobotSpec(name, robots_dir / fname, ee, (), "robots/", desc, (robots_dir,))
    return specs


def robot_spec(name: str) -> RobotSpec:
    """The spec of a named robot, or a :class:`RobotLoadError` listing the names."""
    specs = registry()
    if name not in specs:
        raise RobotLoadError(f"unknown robot name {name!r}; {_choices(specs)} (or give a path to a .urdf file)")
    return specs[name]
