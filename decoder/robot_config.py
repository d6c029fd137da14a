"""Robot configuration: the YAML file that says which robot the decoder drives and how.

A robot config names the kinematic model (an example-robot-data description or a URDF file),
the arms (joints, tool frame), the grippers, the home pose, the limits at 100 % speed override,
the servo rate, the user frames, the task primitives (:class:`Primitives`) and the CANopen
node id of every actuated joint. Loading is
strict: an unknown key, a missing key or a bad value raises :class:`RobotConfigError` whose
message starts with ``file:line:`` of the offending YAML node.

Units are SI throughout: metres, seconds, radians (prismatic joints: metres and m/s).
Frames: ``base`` is the robot base frame named by ``base_frame``; user frames are given in it.

Example (the shipped ``decoder/robots/baxter.yaml`` is the complete reference)::

    model: {description: baxter_description, urdf: urdf/baxter.urdf}
    base_frame: base
    arms:
      left:
        tool_frame: left_gripper
        joints: [{name: left_s0, node_id: 11}, ...]
    home: {left_s0: 0.2, ...}
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import located_yaml
from decoder.errors import DecoderError
from located_yaml import Node

__all__ = [
    "RESERVED_FRAMES",
    "ROBOTS_DIR",
    "ArmSpec",
    "DrivesConfig",
    "GripPrimitive",
    "GripperSpec",
    "JointSpec",
    "Limits",
    "LinearPrimitive",
    "ModelSpec",
    "Primitives",
    "RobotConfig",
    "RobotConfigError",
    "RotatePrimitive",
    "SingularityLimits",
    "UserFrame",
    "load_robot_config",
    "parse_robot_config",
    "quat_xyzw_to_matrix",
    "shipped_robots",
]

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"
"""Directory of the shipped robot configs (``<name>.yaml``)."""

RESERVED_FRAMES = frozenset({"base", "tool"})
"""Frame names a JOG understands without a user frame; a user frame may not take them."""

_RESERVED_ARMS = frozenset({"both", "all"})
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_MAX_NODE_ID = 127


class RobotConfigError(DecoderError, ValueError):
    """A robot config is invalid. ``str(err)`` is ``"file:line: message"``."""

    def __init__(self, file: str, line: int | None, message: str) -> None:
        self.file = file
        self.line = line
        self.message = message
        where = f"{file}:{line}" if line is not None else file
        super().__init__(f"{where}: {message}")


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class ModelSpec:
    """Where the kinematic model comes from.

    Either ``description`` is an example-robot-data description directory (e.g.
    ``baxter_description``) and ``urdf`` the file inside it (``urdf/baxter.urdf``), found with
    :func:`decoder.kinematics.find_urdf`; or ``description`` is None and ``urdf_path`` is the
    URDF file itself (given relative to the YAML file, stored resolved).
    """

    description: str | None
    urdf: str
    urdf_path: Path | None


@dataclass(frozen=True)
class JointSpec:
    """One actuated joint: its URDF name and the CANopen node id of its drive (1..127)."""

    name: str
    node_id: int


@dataclass(frozen=True)
class ArmSpec:
    """A serial arm: its actuated joints (base to tip) and the URDF frame of its tool (TCP)."""

    name: str
    joints: tuple[JointSpec, ...]
    tool_frame: str

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)


@dataclass(frozen=True)
class GripperSpec:
    """The gripper on ``arm``: its joints and their open and closed positions (rad or m)."""

    arm: str
    joints: tuple[JointSpec, ...]
    open: tuple[float, ...]
    closed: tuple[float, ...]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)


@dataclass(frozen=True)
class Limits:
    """Motion limits at 100 % speed override.

    - ``joint_position_margin`` (rad): the servo loop keeps every joint this far inside its
      URDF position limits.
    - ``joint_velocity`` (rad/s or m/s): per-joint overrides of the URDF velocity limit.
    - ``joint_acceleration`` (rad/s² or m/s²): per joint, ``joint_acceleration_default`` for
      the joints not listed.
    - ``max_linear_speed`` (m/s, TCP), ``max_angular_speed`` (rad/s, about the TCP): the
      Cartesian caps that the speed override scales. 0.25 m/s is the reduced speed of
      ISO 10218-1.
    - ``linear_acceleration`` (m/s²), ``angular_acceleration`` (rad/s²): the Cartesian ramps.
    - ``halt_distance`` (m): a HALT (category 2 stop) brings the TCP to rest within it; it
      must be at least the braking distance ``max_linear_speed²/(2·linear_acceleration)``.
    """

    joint_position_margin: float = 0.1
    joint_velocity: Mapping[str, float] = field(default_factory=dict)
    joint_acceleration_default: float = 4.0
    joint_acceleration: Mapping[str, float] = field(default_factory=dict)
    max_linear_speed: float = 0.25
    max_angular_speed: float = 1.0
    linear_acceleration: float = 1.0
    angular_acceleration: float = 4.0
    halt_distance: float = 0.05

    def acceleration_of(self, joint: str) -> float:
        """Acceleration limit of ``joint`` (rad/s² or m/s²)."""
        return self.joint_acceleration.get(joint, self.joint_acceleration_default)


@dataclass(frozen=True)
class SingularityLimits:
    """Singularity handling on the arm Jacobian's condition number κ = σmax/σmin.

    Motion that increases κ is scaled down linearly from 1 at ``decelerate`` to 0 at ``halt``
    (MoveIt Servo's defaults 17 and 30). The damped least squares uses the damping
    λ² = ``damping``² · (1 − (σmin/``damping_onset``)²) when σmin < ``damping_onset``, else 0.
    """

    decelerate: float = 17.0
    halt: float = 30.0
    damping: float = 0.05
    damping_onset: float = 0.04


@dataclass(frozen=True)
class UserFrame:
    """A named frame given in the base frame: origin ``xyz`` (m), orientation ``quat_xyzw``."""

    name: str
    xyz: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]

    @property
    def rotation(self) -> np.ndarray:
        """base_R_frame, 3×3."""
        return quat_xyzw_to_matrix(self.quat_xyzw)


@dataclass(frozen=True)
class DrivesConfig:
    """The ``drives:`` section, for every drive of the robot: the simulated ones' dynamics
    and the master's bring-up. (One simulated drive's own parameters, node id and limits
    included, are :class:`decoder.can.drive_sim.DriveParams`, built from this.)

    - ``following_error_window`` (rad or m): a drive faults (EMCY) when its actual position
      lags its setpoint by more than this.
    - ``lag_time_constant`` (s): the first-order lag with which a drive follows its setpoint.
    - ``eds``: the EDS every drive must match at bring-up (identity, device type), a path
      relative to the YAML file; None (key absent): the shipped simulated drive's.
    - ``heartbeat_ms`` (ms): the producer heartbeat time the master writes to each drive
      (0x1017) and consumes at (a node silent for 3 periods is lost).
    - ``sdo_timeout`` (s): how long the bring-up waits for each SDO response.
    """

    following_error_window: float = 0.1
    lag_time_constant: float = 0.01
    eds: Path | None = None
    heartbeat_ms: int = 100
    sdo_timeout: float = 0.3


@dataclass(frozen=True)
class LinearPrimitive:
    """A straight tool translation (BI_APPROACH, BI_MOVE_AWAY, BI_INSERT, BI_EXTRACT).

    Every moved TCP travels ``distance`` (m) along the unit ``axis`` given in ``frame``
    (``"base"`` or a user frame name: the axis in base is ``base_R_frame @ axis``), keeping
    its orientation, at ``speed`` (0..1] × ``max_linear_speed`` × override at most.
    """

    frame: str
    axis: tuple[float, float, float]
    distance: float
    speed: float


@dataclass(frozen=True)
class RotatePrimitive:
    """ROTATE: turn the working direction by ``angle`` (rad) about the vertical (base +z).

    ``dir=left`` turns by +angle (counter-clockwise seen from above), ``right`` by −angle.
    ``pivot``: ``"midpoint"`` rotates the moved tools about the vertical line through the
    midpoint of their TCPs (both grippers of a dual-arm robot, keeping their relative pose;
    one arm alone turns about its own TCP), ``"base"`` about the base z axis (a single arm
    swinging about its base, the nearest thing to a torso turn on a robot without one).
    ``speed`` (0..1] scales both the TCP speed cap and the angular speed cap.
    """

    angle: float
    pivot: str
    speed: float


@dataclass(frozen=True)
class GripPrimitive:
    """OPEN_GRIPPERS / CLOSE_GRIPPERS / GRIP: finger joints at ``speed`` (0..1] × their
    velocity limit × override, a joint-space trapezoid."""

    speed: float = 1.0


@dataclass(frozen=True)
class Primitives:
    """Parameters of the task primitives (``primitives:`` section; every key optional).

    YAML form (the defaults)::

        primitives:
          approach:  {axis: [0, 0, -1], distance: 0.05, speed: 1.0}   # frame: base
          move_away: {axis: [0, 0, 1], distance: 0.05, speed: 1.0}
          insert:    {frame: base, axis: [0, 0, -1], distance: 0.02, speed: 0.25}
          extract:   {frame: base, axis: [0, 0, 1], distance: 0.02, speed: 0.25}
          rotate:    {angle: 0.2618, pivot: midpoint, speed: 1.0}
          grip:      {speed: 1.0}
    """

    approach: LinearPrimitive = LinearPrimitive("base", (0.0, 0.0, -1.0), 0.05, 1.0)
    move_away: LinearPrimitive = LinearPrimitive("base", (0.0, 0.0, 1.0), 0.05, 1.0)
    insert: LinearPrimitive = LinearPrimitive("base", (0.0, 0.0, -1.0), 0.02, 0.25)
    extract: LinearPrimitive = LinearPrimitive("base", (0.0, 0.0, 1.0), 0.02, 0.25)
    rotate: RotatePrimitive = RotatePrimitive(math.radians(15.0), "midpoint", 1.0)
    grip: GripPrimitive = GripPrimitive()


ROTATE_PIVOTS = ("midpoint", "base")
"""Values of ``primitives.rotate.pivot``."""


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot config. See the module docstring for the YAML form."""

    name: str
    source: Path
    model: ModelSpec
    base_frame: str
    arms: Mapping[str, ArmSpec]
    grippers: Mapping[str, GripperSpec]
    home: Mapping[str, float]
    limits: Limits
    singularity: SingularityLimits
    servo_rate_hz: float
    default_speed_override: float
    default_jog_ttl: float
    user_frames: Mapping[str, UserFrame]
    drives: DrivesConfig
    primitives: Primitives
    lines: Mapping[tuple[str | int, ...], int] = field(
        default_factory=dict, repr=False, compare=False
    )
    """Line (1-based) of every YAML node, by key path, for error messages (see ``where``)."""

    def actuated_joints(self) -> tuple[JointSpec, ...]:
        """Every arm and gripper joint, in ``node_id`` order: the *drive vector* order."""
        joints = [j for a in self.arms.values() for j in a.joints]
        joints += [j for g in self.grippers.values() for j in g.joints]
        return tuple(sorted(joints, key=lambda j: j.node_id))

    def where(self, *path: str | int) -> str:
        """``file:line`` of the YAML node at ``path`` (or of its nearest ancestor)."""
        for n in range(len(path), -1, -1):
            line = self.lines.get(tuple(path[:n]))
            if line is not None:
                return f"{self.source}:{line}"
        return str(self.source)

    def error(self, path: tuple[str | int, ...], message: str) -> RobotConfigError:
        """A :class:`RobotConfigError` located at the YAML node at ``path``."""
        for n in range(len(path), -1, -1):
            line = self.lines.get(tuple(path[:n]))
            if line is not None:
                return RobotConfigError(str(self.source), line, message)
        return RobotConfigError(str(self.source), None, message)


def quat_xyzw_to_matrix(q: tuple[float, float, float, float] | np.ndarray) -> np.ndarray:
    """Rotation matrix of the unit quaternion (x, y, z, w) (Hamilton convention)."""
    x, y, z, w = (float(c) for c in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# --------------------------------------------------------------------------- loader


def shipped_robots() -> tuple[str, ...]:
    """Names of the shipped robot configs (``decoder/robots/<name>.yaml``)."""
    return tuple(sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml")))


def load_robot_config(name_or_path: str | Path) -> RobotConfig:
    """Load and validate a robot config.

    ``name_or_path`` is a shipped robot name (``"baxter"``, ``"ur5"``, ``"ur10"``) or a path
    to a YAML file. Raises :class:`RobotConfigError` (``file:line: message``) for any
    invalid content and for a missing file.
    """
    text_name = str(name_or_path)
    if (
        isinstance(name_or_path, str)
        and _NAME_RE.match(text_name)
        and not text_name.endswith((".yaml", ".yml"))
    ):
        path = ROBOTS_DIR / f"{text_name}.yaml"
        if not path.is_file():
            raise RobotConfigError(
                text_name,
                None,
                f"no shipped robot config named {text_name!r} (shipped: "
                f"{', '.join(shipped_robots())}; or give a path to a YAML file)",
            )
    else:
        path = Path(name_or_path)
    try:
        text = located_yaml.read_text(path)
    except OSError as exc:
        raise RobotConfigError(str(path), None, f"cannot read robot config: {exc}") from exc
    except located_yaml.LocatedError as exc:
        raise _config_error(exc) from None
    return parse_robot_config(text, path)


def parse_robot_config(text: str, source: Path) -> RobotConfig:
    """Validate the YAML ``text`` of a robot config read from ``source`` (used to locate
    errors and to resolve a relative URDF path)."""
    file = str(source)
    try:
        doc = located_yaml.parse(text, file, syntax="invalid YAML")
        if doc.root is None:
            raise RobotConfigError(file, 1, "empty robot config")
        return doc.run(_build, doc.root, source, doc.lines)
    except located_yaml.LocatedError as exc:
        raise _config_error(exc) from None


def _config_error(exc: located_yaml.LocatedError) -> RobotConfigError:
    """The first problem (in line order) as a RobotConfigError; any others follow it, one a
    line, in its message."""
    first, *rest = exc.problems
    return RobotConfigError(first.file, first.line,
                            "\n".join([first.message, *(str(p) for p in rest)]))


_TOP_REQUIRED = {"model", "base_frame", "arms", "home"}
_TOP_OPTIONAL = {
    "name",
    "grippers",
    "limits",
    "singularity",
    "servo_rate_hz",
    "default_speed_override",
    "default_jog_ttl",
    "user_frames",
    "drives",
    "primitives",
}


def _build(top: Node, source: Path, lines: dict[tuple[str | int, ...], int]) -> RobotConfig:
    f = top.fields(required=_TOP_REQUIRED, optional=_TOP_OPTIONAL)
    name = _name(f["name"], "robot name") if "name" in f else source.stem
    model = _model(f["model"], source)
    base_frame = f["base_frame"].string()

    node_ids: dict[int, Node] = {}
    joint_seen: dict[str, Node] = {}

    def joint_list(node: Node) -> tuple[JointSpec, ...]:
        items = node.sequence()
        if not items:
            raise node.error(f"{node.dotted}: needs at least one joint")
        out = []
        for item in items:
            jf = item.fields(required=("name", "node_id"))
            jname = jf["name"].string()
            if jname in joint_seen:
                raise jf["name"].error(
                    f"{jf['name'].dotted}: joint {jname!r} is already listed at line "
                    f"{joint_seen[jname].line}"
                )
            joint_seen[jname] = jf["name"]
            node_id = jf["node_id"].integer(low=1, high=_MAX_NODE_ID)
            if node_id in node_ids:
                raise jf["node_id"].error(
                    f"{jf['node_id'].dotted}: node_id {node_id} is already used at line "
                    f"{node_ids[node_id].line}"
                )
            node_ids[node_id] = jf["node_id"]
            out.append(JointSpec(jname, node_id))
        return tuple(out)

    arms: dict[str, ArmSpec] = {}
    arms_node = f["arms"]
    arm_items = arms_node.mapping()
    if not arm_items:
        raise arms_node.error("arms: needs at least one arm")
    for arm_name, arm_node in arm_items.items():
        _check_name(arms_node, arm_name, "arm name")
        if arm_name in _RESERVED_ARMS:
            raise arms_node.key_error(
                arm_name, f"arms: {arm_name!r} is reserved (JOG arm=both); pick another"
            )
        af = arm_node.fields(required=("joints", "tool_frame"))
        arms[arm_name] = ArmSpec(arm_name, joint_list(af["joints"]), af["tool_frame"].string())

    grippers: dict[str, GripperSpec] = {}
    if "grippers" in f and not f["grippers"].is_null:
        for arm_name, g_node in f["grippers"].mapping().items():
            if arm_name not in arms:
                raise f["grippers"].key_error(
                    arm_name, f"grippers: {arm_name!r} is not an arm (arms: {', '.join(arms)})"
                )
            gf = g_node.fields(required=("joints", "open", "closed"))
            joints = joint_list(gf["joints"])
            open_ = gf["open"].numbers(len(joints))
            closed = gf["closed"].numbers(len(joints))
            grippers[arm_name] = GripperSpec(arm_name, joints, open_, closed)

    home: dict[str, float] = {}
    for jname, value in f["home"].mapping().items():
        home[jname] = value.number(unit="rad")
    for arm in arms.values():
        for j in arm.joints:
            if j.name not in home:
                raise f["home"].error(f"home: missing arm joint {j.name!r}")
    for g in grippers.values():
        for j, opened in zip(g.joints, g.open, strict=True):
            home.setdefault(j.name, opened)

    # The sections below do not depend on one another (primitives on the user frames
    # only): each one's error is collected, so a file with several says them all.
    def section(key: str, read: Callable[..., Any], default: Any, *args: Any) -> Any:
        value = top.doc.attempt(read, f[key], *args) if key in f else default
        return default if value is None else value

    limits = section("limits", _limits, Limits(), joint_seen)
    singularity = section("singularity", _singularity, SingularityLimits())
    servo_rate = section("servo_rate_hz", lambda n: n.number(
        low=0.0, low_open=True, high=10_000.0, unit="Hz"), 500.0)
    override = section("default_speed_override", lambda n: n.number(low=0.01, high=1.0), 0.20)
    ttl = section("default_jog_ttl", lambda n: n.number(
        low=0.0, low_open=True, high=10.0, unit="s"), 0.1)
    frames = section("user_frames", _user_frames, None)
    drives = section("drives", _drives, DrivesConfig(), source)
    primitives = Primitives()
    if frames is not None or "user_frames" not in f:  # unknown frames would be said twice
        primitives = section("primitives", _primitives, primitives, frames or {})

    return RobotConfig(
        name=name,
        source=source,
        model=model,
        base_frame=base_frame,
        arms=arms,
        grippers=grippers,
        home=home,
        limits=limits,
        singularity=singularity,
        servo_rate_hz=servo_rate,
        default_speed_override=override,
        default_jog_ttl=ttl,
        user_frames=frames or {},
        drives=drives,
        primitives=primitives,
        lines=dict(lines),
    )


def _check_name(mapping: Node, key: str, what: str) -> None:
    """``key`` of ``mapping`` must be a name (letter, then letters, digits, '_')."""
    if not _NAME_RE.match(key):
        raise mapping.key_error(
            key,
            f"{mapping.dotted}: {what} {key!r} must start with a letter and hold only "
            "letters, digits and '_'",
        )


def _name(node: Node, what: str) -> str:
    """A non-empty string that is a name (letter, then letters, digits, '_')."""
    value = node.string()
    if not _NAME_RE.match(value):
        raise node.error(
            f"{node.dotted}: {what} {value!r} must start with a letter and hold only "
            "letters, digits and '_'"
        )
    return value


def _model(node: Node, source: Path) -> ModelSpec:
    mf = node.fields(required=("urdf",), optional=("description",))
    urdf = mf["urdf"].string()
    if "description" in mf:
        description = mf["description"].string()
        if Path(description).is_absolute() or ".." in Path(description).parts:
            raise mf["description"].error(
                "model.description: expected an example-robot-data description directory name "
                f"such as 'baxter_description', got {description!r}"
            )
        return ModelSpec(description=description, urdf=urdf, urdf_path=None)
    path = Path(urdf)
    if not path.is_absolute():
        path = source.resolve().parent / path
    if not path.is_file():
        raise mf["urdf"].error(
            f"model.urdf: URDF file {str(path)!r} does not exist (a path without "
            "model.description is relative to this YAML file)"
        )
    return ModelSpec(description=None, urdf=urdf, urdf_path=path)


def _per_joint(
    node: Node, joints: Mapping[str, Node], read: Callable[[Node], float]
) -> dict[str, float]:
    out: dict[str, float] = {}
    for jname, value in node.mapping().items():
        if jname not in joints:
            raise value.error(f"{value.dotted}: {jname!r} is not an arm or gripper joint")
        out[jname] = read(value)
    return out


def _limits(node: Node, joints: Mapping[str, Node]) -> Limits:
    d = Limits()
    lf = node.fields(
        optional={
            "joint_position_margin",
            "joint_velocity",
            "joint_acceleration",
            "max_linear_speed",
            "max_angular_speed",
            "linear_acceleration",
            "angular_acceleration",
            "halt_distance",
        },
    )

    def positive(key: str, unit: str, default: float) -> float:
        if key not in lf:
            return default
        return lf[key].number(low=0.0, low_open=True, unit=unit)

    margin = (
        lf["joint_position_margin"].number(low=0.0, high=1.0, unit="rad")
        if "joint_position_margin" in lf
        else d.joint_position_margin
    )
    velocity: dict[str, float] = {}
    if "joint_velocity" in lf:
        velocity = _per_joint(
            lf["joint_velocity"], joints, lambda n: n.number(low=0.0, low_open=True)
        )
    accel_default = d.joint_acceleration_default
    accel: dict[str, float] = {}
    if "joint_acceleration" in lf:
        a_node = lf["joint_acceleration"]
        if a_node.is_scalar:
            accel_default = a_node.number(low=0.0, low_open=True, unit="rad/s²")
        else:
            items = a_node.mapping()
            if "default" in items:
                accel_default = items["default"].number(low=0.0, low_open=True, unit="rad/s²")
            for jname, value in items.items():
                if jname == "default":
                    continue
                if jname not in joints:
                    raise value.error(f"{value.dotted}: {jname!r} is not an arm or gripper joint")
                accel[jname] = value.number(low=0.0, low_open=True)
    v_max = positive("max_linear_speed", "m/s", d.max_linear_speed)
    a_lin = positive("linear_acceleration", "m/s²", d.linear_acceleration)
    halt_distance = positive("halt_distance", "m", d.halt_distance)
    if halt_distance < v_max * v_max / (2.0 * a_lin) - 1e-12:
        at = lf.get("halt_distance") or lf.get("linear_acceleration") or node
        raise at.error(
            f"limits: halt_distance {halt_distance:g} m is shorter than the braking distance "
            f"max_linear_speed²/(2·linear_acceleration) = {v_max * v_max / (2.0 * a_lin):g} m; "
            "raise halt_distance or linear_acceleration"
        )
    return Limits(
        joint_position_margin=margin,
        joint_velocity=velocity,
        joint_acceleration_default=accel_default,
        joint_acceleration=accel,
        max_linear_speed=v_max,
        max_angular_speed=positive("max_angular_speed", "rad/s", d.max_angular_speed),
        linear_acceleration=a_lin,
        angular_acceleration=positive("angular_acceleration", "rad/s²", d.angular_acceleration),
        halt_distance=halt_distance,
    )


def _singularity(node: Node) -> SingularityLimits:
    d = SingularityLimits()
    sf = node.fields(optional={"decelerate", "halt", "damping", "damping_onset"})
    dec = sf["decelerate"].number(low=1.0, low_open=True) if "decelerate" in sf else d.decelerate
    halt = sf["halt"].number(low=1.0, low_open=True) if "halt" in sf else d.halt
    if halt <= dec:
        bad = sf.get("halt") or sf.get("decelerate") or node
        raise bad.error(f"singularity: halt ({halt:g}) must be greater than decelerate ({dec:g})")
    damping = sf["damping"].number(low=0.0) if "damping" in sf else d.damping
    onset = (
        sf["damping_onset"].number(low=0.0, low_open=True)
        if "damping_onset" in sf
        else d.damping_onset
    )
    return SingularityLimits(decelerate=dec, halt=halt, damping=damping, damping_onset=onset)


def _user_frames(node: Node) -> dict[str, UserFrame]:
    frames: dict[str, UserFrame] = {}
    if node.is_null:
        return frames
    for fname, f_node in node.mapping().items():
        _check_name(node, fname, "frame name")
        if fname in RESERVED_FRAMES:
            raise node.key_error(
                fname, f"user_frames: {fname!r} is a built-in frame; pick another name"
            )
        ff = f_node.fields(required=("xyz",), optional=("quat",))
        xyz = ff["xyz"].numbers(3)
        quat: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
        if "quat" in ff:
            quat = ff["quat"].numbers(4)
            norm = math.sqrt(sum(c * c for c in quat))
            if abs(norm - 1.0) > 1e-3:
                raise ff["quat"].error(
                    f"{ff['quat'].dotted}: quaternion (x, y, z, w) must have unit norm, "
                    f"got norm {norm:.6g}"
                )
            quat = tuple(c / norm for c in quat)
        frames[fname] = UserFrame(
            fname, (xyz[0], xyz[1], xyz[2]), (quat[0], quat[1], quat[2], quat[3])
        )
    return frames


def _drives(node: Node, source: Path) -> DrivesConfig:
    d = DrivesConfig()
    df = node.fields(
        optional={"following_error_window", "lag_time_constant", "eds", "heartbeat_ms",
                  "sdo_timeout"},
    )
    window = (
        df["following_error_window"].number(low=0.0, low_open=True, unit="rad")
        if "following_error_window" in df
        else d.following_error_window
    )
    lag = (
        df["lag_time_constant"].number(low=0.0, high=10.0, unit="s")
        if "lag_time_constant" in df
        else d.lag_time_constant
    )
    heartbeat_ms = (
        df["heartbeat_ms"].integer(low=10, high=10_000) if "heartbeat_ms" in df
        else d.heartbeat_ms
    )
    sdo_timeout = (
        df["sdo_timeout"].number(low=0.001, high=10.0, unit="s") if "sdo_timeout" in df
        else d.sdo_timeout
    )
    eds = _eds(df["eds"], source) if "eds" in df else None
    return DrivesConfig(following_error_window=window, lag_time_constant=lag, eds=eds,
                        heartbeat_ms=heartbeat_ms, sdo_timeout=sdo_timeout)


def _eds(node: Node, source: Path) -> Path:
    """drives.eds: an existing EDS file that canopen parses, relative to the YAML file."""
    path = Path(node.string())
    if not path.is_absolute():
        path = source.resolve().parent / path
    if not path.is_file():
        raise node.error(
            f"{node.dotted}: EDS file {str(path)!r} does not exist (relative to this YAML file)"
        )
    from decoder.can.drive_od import load_eds  # canopen, only for a config that names one

    try:
        od = load_eds(path)
    except ValueError as exc:
        raise node.error(f"{node.dotted}: {exc}") from None
    if od.get_variable(0x1018, 1) is None or od.get_variable(0x1000, 0) is None:
        raise node.error(
            f"{node.dotted}: EDS {str(path)!r} has no device type 0x1000 or identity 0x1018"
        )
    return path


_LINEAR_PRIMITIVES = ("approach", "move_away", "insert", "extract")


def _primitives(node: Node, frames: Mapping[str, UserFrame]) -> Primitives:
    d = Primitives()
    if node.is_null:
        return d
    pf = node.fields(optional={*_LINEAR_PRIMITIVES, "rotate", "grip"})

    def speed(items: dict[str, Node], default: float) -> float:
        if "speed" not in items:
            return default
        return items["speed"].number(low=0.0, low_open=True, high=1.0)

    linear: dict[str, LinearPrimitive] = {}
    for key in _LINEAR_PRIMITIVES:
        default: LinearPrimitive = getattr(d, key)
        if key not in pf:
            linear[key] = default
            continue
        lf = pf[key].fields(optional={"frame", "axis", "distance", "speed"})
        frame = default.frame
        if "frame" in lf:
            frame = lf["frame"].string()
            if frame != "base" and frame not in frames:
                known = ", ".join(["base", *frames])
                raise lf["frame"].error(
                    f"{lf['frame'].dotted}: unknown frame {frame!r} (base or a user frame: "
                    f"{known})"
                )
        axis = default.axis
        if "axis" in lf:
            raw = lf["axis"].numbers(3)
            norm = math.sqrt(sum(c * c for c in raw))
            if abs(norm - 1.0) > 1e-3:
                raise lf["axis"].error(
                    f"{lf['axis'].dotted}: axis must be a unit vector, got norm {norm:.6g}"
                )
            axis = (raw[0] / norm, raw[1] / norm, raw[2] / norm)
        distance = (
            lf["distance"].number(low=0.0, low_open=True, high=2.0, unit="m")
            if "distance" in lf
            else default.distance
        )
        linear[key] = LinearPrimitive(frame, axis, distance, speed(lf, default.speed))

    rotate = d.rotate
    if "rotate" in pf:
        rf = pf["rotate"].fields(optional={"angle", "pivot", "speed"})
        angle = (
            rf["angle"].number(low=0.0, low_open=True, high=math.pi, unit="rad")
            if "angle" in rf
            else rotate.angle
        )
        pivot = rotate.pivot
        if "pivot" in rf:
            pivot = rf["pivot"].string()
            if pivot not in ROTATE_PIVOTS:
                raise rf["pivot"].error(
                    f"{rf['pivot'].dotted}: pivot must be one of {', '.join(ROTATE_PIVOTS)}, "
                    f"got {pivot!r}"
                )
        rotate = RotatePrimitive(angle, pivot, speed(rf, rotate.speed))
    grip = d.grip
    if "grip" in pf:
        gf = pf["grip"].fields(optional={"speed"})
        grip = GripPrimitive(speed(gf, grip.speed))
    return Primitives(
        approach=linear["approach"],
        move_away=linear["move_away"],
        insert=linear["insert"],
        extract=linear["extract"],
        rotate=rotate,
        grip=grip,
    )
