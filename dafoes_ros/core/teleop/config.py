"""Configuration of the teleoperation core (also the ``teleop`` node's parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field

from dafoes_ros.core.forceps_map import ForcepsMapConfig
from dafoes_ros.core.kinematics import DiffIKConfig, ToolConfig
from dafoes_ros.errors import ParameterError

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class MappingConfig:
    """Leader -> follower motion mapping.

    Attributes:
        scale: Follower tip displacement per leader stylus displacement.
        leader_to_follower_rpy: Rotation from the haptic device frame to the robot base frame
            (fixed-axis roll, pitch, yaw, rad); calibrated on the rig.
        orientation: Also map the stylus' orientation changes to the forceps.
        max_speed: Largest tip target speed (m/s): faster leader motion is rate limited.
        max_angular_speed: Largest tip target angular speed (rad/s).
        deadman: False: holding the clutch button lets the operator reposition the stylus
            without moving the robot. True: the robot follows only while it is held.

    """

    scale: float = 0.5
    leader_to_follower_rpy: Vec3 = (0.0, 0.0, 0.0)
    orientation: bool = True
    max_speed: float = 0.1
    max_angular_speed: float = 1.0
    deadman: bool = False


@dataclass(frozen=True)
class WorkspaceConfig:
    """Axis-aligned box in the robot base frame that the forceps tip may not leave.

    Attributes:
        centre: Calibrated centre of the box (m); default: the tip at ``ELFIN3_HOME``
            (0.30 m in front of the base, 0.04 m above it), where the Elfin3 reaches the
            whole default box with margin, forceps vertical or tilted up to 20 deg
            (tests/test_teleop_workspace_reach.py checks both). A box moved elsewhere on the
            rig must be checked the same way: 0.15 m farther out, the elbow is stretched.
        size: Edge lengths along base x, y, z (m); the paper's 150 x 100 x 30 mm.
        target_margin: Targets are clamped this far inside the box (m), so the small error
            of one IK step never carries a command across the boundary.

    """

    centre: Vec3 = (0.30, 0.0, 0.04)
    size: Vec3 = (0.150, 0.100, 0.030)
    target_margin: float = 0.0005


@dataclass(frozen=True)
class SafetyConfig:
    """Watchdogs.

    Attributes:
        leader_timeout_s: Leader silent longer than this -> hold position. The leader
            reference is kept through the hold: when samples resume, the target continues
            from the same reference, rate limited by ``mapping.max_speed``, so the arm catches
            up with the stylus smoothly and no stylus motion is lost. The default, 20 ms,
            suits the haptic stream teleop receives: published at 200 Hz (5 ms, the servo
            rate) and carried over DDS, where inter-arrival times of 10-15 ms are common.
            20 ms is 4 missed samples, so ordinary jitter seldom holds the arm, while a cut
            link holds it at most 25 ms (5 servo cycles) after the last sample; until then
            the target moves at most ``max_speed * leader_timeout_s`` (2 mm at 0.1 m/s).
            (The former 4 ms, 4 samples of a 1 kHz stream, is shorter than one 200 Hz
            sample interval.)
        rereference_timeout_s: Leader silent longer than this -> also drop the leader
            reference: when samples resume, the stylus and the arm are re-referenced where
            they are (as after a clutch), instead of the arm catching up with whatever the
            stylus did during a long outage. Counted as ``leader_rereferenced``.
        force_limit_n: Compensated force magnitude above this -> stop until re-engaged.

    """

    leader_timeout_s: float = 0.02
    rereference_timeout_s: float = 0.5
    force_limit_n: float = 8.0


@dataclass(frozen=True)
class GraspConfig:
    """Forceps grasp command: the linear pressure map, then limits.

    Attributes:
        map: The pressure -> grasp -> motor map of the forceps.
        grasp_min: Smallest grasp commanded (0 = fully open).
        grasp_max: Largest grasp commanded (1 = fully closed).
        max_rate: Largest grasp change per second.
        timeout_s: Forceps state older than this -> hold the grasp.

    """

    map: ForcepsMapConfig = field(default_factory=ForcepsMapConfig)
    grasp_min: float = 0.0
    grasp_max: float = 1.0
    max_rate: float = 4.0
    timeout_s: float = 0.2


@dataclass(frozen=True)
class TeleopConfig:
    """Everything the teleoperation core needs (nested names become ``a.b`` parameters)."""

    period_s: float = 0.005
    mapping: MappingConfig = field(default_factory=MappingConfig)
    workspace: WorkspaceConfig = field(default_factory=WorkspaceConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    ik: DiffIKConfig = field(default_factory=DiffIKConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)

    def __post_init__(self) -> None:
        positive = {
            'period_s': self.period_s,
            'mapping.scale': self.mapping.scale,
            'mapping.max_speed': self.mapping.max_speed,
            'mapping.max_angular_speed': self.mapping.max_angular_speed,
            'safety.leader_timeout_s': self.safety.leader_timeout_s,
            'safety.rereference_timeout_s': self.safety.rereference_timeout_s,
            'safety.force_limit_n': self.safety.force_limit_n,
            'grasp.max_rate': self.grasp.max_rate,
            'grasp.timeout_s': self.grasp.timeout_s,
            **{f'workspace.size[{i}]': s for i, s in enumerate(self.workspace.size)},
        }
        for name, value in positive.items():
            if not value > 0:
                raise ParameterError(f'teleop: parameter {name!r} must be positive, got {value!r}')
        if not self.safety.rereference_timeout_s >= self.safety.leader_timeout_s:
            raise ParameterError(
                f'teleop: safety.rereference_timeout_s ({self.safety.rereference_timeout_s}) must be '
                f'at least safety.leader_timeout_s ({self.safety.leader_timeout_s})'
            )
        if not 0 <= self.workspace.target_margin < min(self.workspace.size) / 2:
            raise ParameterError(
                f'teleop: workspace.target_margin ({self.workspace.target_margin}) must be in '
                f'[0, half the smallest box edge)'
            )
        if not 0.0 <= self.grasp.grasp_min < self.grasp.grasp_max <= 1.0:
            raise ParameterError(
                f'teleop: need 0 <= grasp.grasp_min ({self.grasp.grasp_min}) < '
                f'grasp.grasp_max ({self.grasp.grasp_max}) <= 1'
            )
