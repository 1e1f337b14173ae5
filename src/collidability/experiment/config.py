"""The experiment YAML schema, validated into typed objects.

Unknown keys, wrong types and bad values raise one :class:`ConfigError` that lists every
problem by key path (``obstacles[1].motion.velocity: ...``). Relative paths resolve
against the config file's folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationError, field_validator, model_validator

from ..control.lookahead import LookaheadSettings
from ..control.safety import SafetySettings
from ..errors import ConfigError
from ..robot_registry import bundled_data_dir

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
_SAFETY = SafetySettings()  # the safety block's defaults
_LOOKAHEAD = LookaheadSettings()  # and its look-ahead's


class _Strict(BaseModel):
    # allow_inf_nan=False: a NaN or inf anywhere (an obstacle's velocity, a gain) is refused by key path
    model_config = ConfigDict(extra="forbid", frozen=False, allow_inf_nan=False)


class RobotConfig(_Strict):
    """``name`` (registry) or ``urdf`` (path); frames, locked joints, initial state, gravity, limits.

    ``locked_joints`` lists joints to lock, or is ``off_chain``: every joint that does not move the
    end-effector. ``locked_q`` gives locked joints' values [rad or m] (0 when not given).
    ``initial_q`` takes nq configuration values, or nv joint angles (continuous joints as
    angles); neutral when omitted, and within the URDF's position limits. ``torque_limits``
    default to the URDF effort limits.
    """

    name: str | None = None
    urdf: str | None = None
    end_effector: str | None = None
    locked_joints: list[str] | Literal["off_chain"] | None = None
    locked_q: dict[str, float] | None = None
    initial_q: list[float] | None = None
    initial_dq: list[float] | None = None
    gravity: Vec3 = [0.0, 0.0, -9.81]
    torque_limits: float | list[float] | None = None

    @model_validator(mode="after")
    def _one_source(self) -> RobotConfig:
        if (self.name is None) == (self.urdf is None):
            raise ValueError("give exactly one of 'name' (a registry robot) or 'urdf' (a file path)")
        return self


class EllipsoidOverride(_Strict):
    center: Vec3 = [0.0, 0.0, 0.0]
    radii: Vec3
    rpy: Vec3 = [0.0, 0.0, 0.0]

    @field_validator("radii")
    @classmethod
    def _positive(cls, v: list[float]) -> list[float]:
        if any(r <= 0 for r in v):
            raise ValueError("radii must be positive")
        return v


class EllipsoidsConfig(_Strict):
    """``method`` (mvee or spheroid) or a ``file``, then per-link ``overrides``; ``links`` to use."""

    method: Literal["mvee", "spheroid"] = "mvee"
    file: str | None = None
    overrides: dict[str, EllipsoidOverride] = {}
    links: list[str] | None = None


class BangBangConfig(_Strict):
    type: Literal["bang_bang"]
    start: Vec3 | None = None
    duration: float = Field(gt=0)
    displacement: Vec3 | None = None
    acceleration: Vec3 | None = None

    @model_validator(mode="after")
    def _one_of(self) -> BangBangConfig:
        if (self.displacement is None) == (self.acceleration is None):
            raise ValueError("give exactly one of 'displacement' or 'acceleration'")
        return self


class MinimumJerkConfig(_Strict):
    type: Literal["minimum_jerk"]
    start: Vec3 | None = None
    duration: float = Field(gt=0)
    displacement: Vec3


class WaypointsConfig(_Strict):
    type: Literal["waypoints"]
    times: list[float] = Field(min_length=2)
    positions: list[Vec3] = Field(min_length=2)
    relative: bool = Field(True, description="positions are offsets from the start end-effector position")


TrajectoryConfig = Annotated[BangBangConfig | MinimumJerkConfig | WaypointsConfig, Field(discriminator="type")]


class TaskConfig(_Strict):
    kind: Literal["position", "pose", "position_xy"] = "position"
    trajectory: TrajectoryConfig
    end_rotation_rpy: Vec3 | None = Field(None, description="pose task: final orientation offset (world rpy)")

    @model_validator(mode="after")
    def _planar_has_no_z(self) -> TaskConfig:
        if self.kind != "position_xy":
            return self
        tc = self.trajectory
        vectors: list[list[float]] = [v for v in (getattr(tc, name, None) for name in ("start", "displacement",
                                                                                       "acceleration")) if v]
        vectors += list(getattr(tc, "positions", None) or [])
        if any(v[2] != 0.0 for v in vectors):
            raise ValueError("a position_xy task controls x and y only, but the trajectory has a z component; "
                             "set it to 0, or use kind: position")
        return self


class StaticMotionConfig(_Strict):
    type: Literal["static"]
    position: Vec3


class UniformMotionConfig(_Strict):
    type: Literal["uniform"]
    start: Vec3
    velocity: Vec3


class WaypointMotionConfig(_Strict):
    type: Literal["waypoints"]
    times: list[float] = Field(min_length=2)
    positions: list[Vec3] = Field(min_length=2)


MotionConfig = Annotated[StaticMotionConfig | UniformMotionConfig | WaypointMotionConfig,
                         Field(discriminator="type")]


def _check_gain_sign(key: str, value: float | list[float], positive: bool) -> float | list[float]:
    values = value if isinstance(value, list) else [value]
    if any((v <= 0) if positive else (v < 0) for v in values):
        raise ValueError(f"{key} must be {'> 0' if positive else '>= 0'} (a gain of the other sign drives the "
                         f"error away instead of to zero), got {value}")
    return value


class ObstacleConfig(_Strict):
    name: str | None = None
    radius: float = Field(gt=0)
    motion: MotionConfig


class DampingConfig(_Strict):
    threshold: float = Field(1e-3, ge=0)
    max_damping: float = Field(0.05, ge=0)


class LookaheadConfig(_Strict):
    """The look-ahead supervisor around the safety filter (ours, not the paper's): the fields of
    :class:`collidability.control.lookahead.LookaheadSettings`, whose defaults these are."""

    enabled: bool = _LOOKAHEAD.enabled
    horizon: PositiveFloat = _LOOKAHEAD.horizon
    check_period: PositiveFloat = _LOOKAHEAD.check_period
    resume_check_period: PositiveFloat = _LOOKAHEAD.resume_check_period
    switch_clearance: float = _LOOKAHEAD.switch_clearance
    resume_clearance: float = _LOOKAHEAD.resume_clearance
    hold_damping: PositiveFloat = _LOOKAHEAD.hold_damping
    prediction_dt: PositiveFloat | None = _LOOKAHEAD.prediction_dt
    spread_steps: Annotated[int, Field(ge=1)] | None = _LOOKAHEAD.spread_steps

    @model_validator(mode="after")
    def _ordered(self) -> LookaheadConfig:
        if self.resume_clearance < self.switch_clearance:
            raise ValueError(f"resume_clearance ({self.resume_clearance} m) must be >= switch_clearance "
                             f"({self.switch_clearance} m)")
        if self.prediction_dt is not None and self.prediction_dt > self.horizon:
            raise ValueError(f"prediction_dt ({self.prediction_dt} s) must be <= horizon ({self.horizon} s): "
                             "the prediction would take no step")
        return self


class SafetyConfig(_Strict):
    """The safety filter around the paper's law (ours, not the paper's): ``enabled``, the fields of
    :class:`collidability.control.safety.SafetySettings`, whose defaults these are, and its
    ``lookahead`` supervisor (:class:`LookaheadConfig`)."""

    enabled: bool = False
    priority: Literal["task", "safety"] = _SAFETY.priority
    clearance_margin: float = Field(_SAFETY.clearance_margin, ge=0)
    self_collision: bool = _SAFETY.self_collision
    self_clearance_margin: float = Field(_SAFETY.self_clearance_margin, ge=0)
    joint_limits: bool = _SAFETY.joint_limits
    joint_limit_margin: float = Field(_SAFETY.joint_limit_margin, ge=0)
    speed_limit_scale: float = Field(_SAFETY.speed_limit_scale, gt=0, le=1)
    activation_distance: PositiveFloat = _SAFETY.activation_distance
    horizon: PositiveFloat = _SAFETY.horizon
    self_activation_distance: PositiveFloat = _SAFETY.self_activation_distance
    barrier_gain: PositiveFloat = _SAFETY.barrier_gain
    joint_limit_gain: PositiveFloat = _SAFETY.joint_limit_gain
    slack_weight: PositiveFloat = _SAFETY.slack_weight
    max_pair_rows: int = Field(_SAFETY.max_pair_rows, ge=1)
    solver: Literal["quadprog", "proxsuite"] = _SAFETY.solver
    lookahead: LookaheadConfig = LookaheadConfig()


class ControllerConfig(_Strict):
    """The subtask ``g = alpha_avoid grad(measure) + alpha_manipulability grad H`` and the gains."""

    measure: Literal["collidability", "min_distance", "none"] = "collidability"
    alpha_avoid: float = -0.292
    alpha_manipulability: float = 0.1
    kp: float | list[float] = 100.0
    kv: float | list[float] = 20.0
    kn: float | list[float] = 10.0
    phi_max: float = Field(1.5707963267948966, gt=0, le=3.141592653589793)
    distance_floor: float = Field(0.01, gt=0)
    still_speed: float = Field(0.01, gt=0)
    rim_smoothing: float = Field(1.0, ge=0, le=1)
    # Not in the paper: collidability leaves out pairs farther than this [m]; None sums every pair.
    influence_distance: PositiveFloat | None = None
    min_distance_geometry: Literal["ellipsoid", "collision"] = "ellipsoid"
    gdot_filter_time: float = Field(0.0, ge=0)
    # Not in the paper: |g_i| <= limit_i by scaling g; None keeps the paper's law.
    subtask_speed_limit: Literal["urdf"] | PositiveFloat | list[PositiveFloat] | None = None
    damping: DampingConfig = DampingConfig()
    safety: SafetyConfig = SafetyConfig()

    @field_validator("kp")
    @classmethod
    def _kp_positive(cls, v: float | list[float]) -> float | list[float]:
        return _check_gain_sign("kp", v, positive=True)

    @field_validator("kv", "kn")
    @classmethod
    def _damping_gains(cls, v: float | list[float], info) -> float | list[float]:
        return _check_gain_sign(info.field_name, v, positive=False)

    @field_validator("alpha_avoid")
    @classmethod
    def _avoid_descends(cls, v: float) -> float:
        if v > 0:
            raise ValueError(f"alpha_avoid must be <= 0: the subtask descends the measure (Section 4's alpha_1 < 0); "
                             f"{v} > 0 would climb it, toward the obstacles")
        return v

    @field_validator("alpha_manipulability")
    @classmethod
    def _manipulability_ascends(cls, v: float) -> float:
        if v < 0:
            raise ValueError(f"alpha_manipulability must be >= 0: the subtask climbs manipulability (Section 4's "
                             f"alpha_2 > 0); {v} < 0 would drive the arm toward singular poses")
        return v


class SimulationConfig(_Strict):
    dt: float = Field(1e-3, gt=0)
    duration: float = Field(gt=0)
    integrator: Literal["euler", "rk4"] = "rk4"
    #: the physics engine: Pinocchio's ABA (the reference) or MuJoCo (pip install "collidability[mujoco]")
    engine: Literal["pinocchio", "mujoco"] = "pinocchio"


class OutputsConfig(_Strict):
    dir: str = "results"
    plots: bool = True
    playback: bool = True
    playback_fps: float = Field(30.0, gt=0)
    playback_geometry: Literal["auto", "visual", "collision"] = "auto"


class ExperimentConfig(_Strict):
    """A whole experiment; ``source`` is the file it came from (for relative paths)."""

    name: str = "experiment"
    description: str = ""
    robot: RobotConfig
    ellipsoids: EllipsoidsConfig = EllipsoidsConfig()
    task: TaskConfig
    obstacles: list[ObstacleConfig] = []
    controller: ControllerConfig = ControllerConfig()
    simulation: SimulationConfig
    outputs: OutputsConfig = OutputsConfig()
    source: str | None = Field(None, exclude=True)

    @model_validator(mode="after")
    def _unique_obstacle_names(self) -> ExperimentConfig:
        names = [oc.name or f"obstacle{i + 1}" for i, oc in enumerate(self.obstacles)]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"obstacle names must be unique (the log and the metrics name obstacles by them); "
                             f"{repeated} repeat in {names}")
        return self

    def resolve(self, path: str) -> Path:
        """``path`` relative to the config file's folder (or as given when absolute)."""
        p = Path(path).expanduser()
        if p.is_absolute() or self.source is None:
            return p
        return (Path(self.source).parent / p).resolve()


def _format_location(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("bang_bang", "minimum_jerk", "waypoints", "static", "uniform") and out.endswith(
                ("trajectory", "motion")):
            continue  # the discriminator tag pydantic inserts
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def validation_message(exc: ValidationError, source: str) -> str:
    lines = [f"invalid experiment config {source}:"]
    for err in exc.errors():
        loc = _format_location(tuple(err["loc"]))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "union_tag_invalid":
            msg = f"{msg}"
        lines.append(f"  {loc}: {msg} (got {err.get('input')!r})" if err["type"] != "missing"
                     else f"  {loc}: required key is missing")
    return "\n".join(lines)


def config_from_dict(data: dict, source: str = "<dict>") -> ExperimentConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"invalid experiment config {source}: the top level must be a mapping")
    try:
        config = ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(validation_message(exc, source)) from None
    config.source = source
    return config


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (plain YAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                first = seen.get(key)
                seen[key] = key_node.start_mark
            except TypeError:  # an unhashable key: SafeLoader says so below
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} is given twice (first on line {first.line + 1}); give each key once",
                    key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def load_config(path: str | Path | None = None) -> ExperimentConfig:
    """Read and validate a YAML experiment; ``None`` loads the bundled paper experiment."""
    path = Path(path) if path is not None else default_config_path()
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = yaml.load(path.read_text(), Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as exc:
        raise ConfigError(f"malformed YAML in {path}: {exc}") from None
    return config_from_dict(data, str(path.resolve()))


def default_config_path() -> Path:
    """The paper's experiment, ``configs/choi_kim_4link.yaml``, bundled with the package."""
    return bundled_data_dir("configs") / "choi_kim_4link.yaml"


def bundled_configs() -> list[Path]:
    return sorted(bundled_data_dir("configs").glob("*.yaml"))
