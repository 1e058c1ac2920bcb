"""TeleopController: mapping, clutch, workspace, rate limit, watchdogs, guard, counters."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from dafoes_ros.core.kinematics import ELFIN3_HOME, DiffIKStep, elfin3_model
from dafoes_ros.core.teleop import (
    MappingConfig,
    Mode,
    SafetyConfig,
    TeleopCommand,
    TeleopConfig,
    TeleopController,
    WorkspaceConfig,
)
from dafoes_ros.devices.touch_x.motion import demo_motion
from dafoes_ros.errors import ParameterError

PERIOD_NS = 5_000_000
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


class Rig:
    """Drives a controller cycle by cycle with a scripted leader."""

    def __init__(self, config: TeleopConfig | None = None) -> None:
        self.ctrl = TeleopController(config or TeleopConfig())
        self.now = 0
        self.ctrl.on_joints(ELFIN3_HOME, self.now)
        self.start = self.ctrl.robot.fk(ELFIN3_HOME).translation.copy()

    def cycle(
        self, leader: np.ndarray | None, *, clutch: bool = False, quat: np.ndarray = IDENTITY
    ) -> TeleopCommand:
        self.now += PERIOD_NS
        if leader is not None:
            self.ctrl.on_leader(leader, quat, clutch, self.now)
        command = self.ctrl.step(self.now)
        assert command is not None
        return command

    def hold_leader(self, leader: np.ndarray, cycles: int, **kw: object) -> TeleopCommand:
        for _ in range(cycles):
            command = self.cycle(leader, **kw)  # type: ignore[arg-type]
        return command


def test_waits_for_measured_joints() -> None:
    ctrl = TeleopController()
    assert ctrl.step(0) is None
    assert ctrl.mode is Mode.WAITING
    assert not ctrl.on_joints(np.full(6, np.nan), 0)
    assert not ctrl.on_joints(np.array([0.0, 3.0, 0.0, 0.0, 0.0, 0.0]), 0)  # joint 2 beyond 2.35
    assert ctrl.counts['joints_invalid'] == 2
    assert ctrl.step(0) is None


def test_scaled_and_rotated_mapping() -> None:
    yaw90 = replace(TeleopConfig().mapping, scale=0.5, leader_to_follower_rpy=(0.0, 0.0, math.pi / 2))
    rig = Rig(TeleopConfig(mapping=yaw90))
    rig.hold_leader(np.zeros(3), 2)
    command = rig.hold_leader(np.array([0.02, 0.0, 0.0]), 200)  # leader +x 20 mm
    moved = command.tip_pose[:3] - rig.start
    assert moved == pytest.approx([0.0, 0.01, 0.0], abs=2e-5)  # follower +y 10 mm
    assert command.mode is Mode.FOLLOWING


def test_orientation_follows_the_stylus() -> None:
    rig = Rig()
    rig.hold_leader(np.zeros(3), 2)
    turn = np.array([0.0, 0.0, math.sin(0.1), math.cos(0.1)])  # 0.2 rad about the device z
    command = rig.hold_leader(np.zeros(3), 200, quat=turn)
    robot = rig.ctrl.robot
    start_rot = robot.fk(ELFIN3_HOME).rotation
    rot = robot.fk(command.joints).rotation
    delta = rot @ start_rot.T  # in the base frame
    assert math.atan2(delta[1, 0], delta[0, 0]) == pytest.approx(0.2, abs=1e-3)


def test_clutch_repositions_without_moving_the_robot() -> None:
    rig = Rig()
    rig.hold_leader(np.zeros(3), 2)
    engaged = rig.hold_leader(np.array([0.01, 0.0, 0.0]), 100)
    clutched = rig.hold_leader(np.array([-0.05, 0.03, 0.0]), 50, clutch=True)
    assert clutched.mode is Mode.CLUTCHED
    assert np.array_equal(clutched.joints, engaged.joints)
    released = rig.cycle(np.array([-0.05, 0.03, 0.0]))
    assert np.allclose(released.joints, engaged.joints, atol=1e-9)  # no jump on release
    after = rig.hold_leader(np.array([-0.04, 0.03, 0.0]), 100)  # +10 mm from the new reference
    assert after.tip_pose[:3] - engaged.tip_pose[:3] == pytest.approx([0.005, 0.0, 0.0], abs=2e-5)


def test_workspace_box_clamps_the_target() -> None:
    config = TeleopConfig(workspace=WorkspaceConfig(size=(0.15, 0.1, 0.03)))  # centred on the home tip
    rig = Rig(config)
    rig.hold_leader(np.zeros(3), 2)
    command = rig.hold_leader(np.array([0.0, 0.0, 1.0]), 200)  # 0.5 m up, far out of the box
    assert command.tip_pose[2] == pytest.approx(config.workspace.centre[2] + 0.015 - 0.0005, abs=1e-5)
    assert 'workspace_clamped' in command.events
    assert rig.ctrl.counts['workspace_clamped'] >= 200


def test_rate_limit_bounds_the_tip_speed() -> None:
    mapping = replace(TeleopConfig().mapping, max_speed=0.05)
    rig = Rig(TeleopConfig(mapping=mapping))
    rig.hold_leader(np.zeros(3), 2)
    tips = [rig.cycle(np.array([0.1, 0.0, 0.0])).tip_pose[:3] for _ in range(40)]
    steps = np.linalg.norm(np.diff(np.array(tips), axis=0), axis=1)
    assert steps.max() <= 0.05 * 0.005 * 1.01
    assert steps.mean() > 0.05 * 0.005 * 0.9
    assert rig.ctrl.counts['rate_limited'] == 40


def test_silent_leader_holds_and_resumes_without_jump() -> None:
    rig = Rig(TeleopConfig(safety=SafetyConfig(leader_timeout_s=0.01)))
    rig.hold_leader(np.zeros(3), 2)
    last = rig.cycle(np.array([0.02, 0.0, 0.0]))
    held = [rig.cycle(None) for _ in range(10)]
    # target still ahead: the arm keeps moving while the leader is fresh, then holds
    assert [c.mode for c in held[:2]] == [Mode.FOLLOWING, Mode.FOLLOWING]
    assert all(c.mode is Mode.STALE for c in held[2:])
    assert all(np.array_equal(c.joints, held[2].joints) for c in held[2:])
    assert not np.array_equal(held[1].joints, last.joints)
    assert rig.ctrl.counts['leader_lost'] == 1
    # A short outage keeps the reference: the arm catches up with the stylus, rate limited.
    max_step = TeleopConfig().mapping.max_speed * 0.005
    back = [rig.cycle(np.array([0.05, 0.0, 0.0])) for _ in range(100)]
    tips = np.array([held[-1].tip_pose[:3]] + [c.tip_pose[:3] for c in back])
    assert np.linalg.norm(np.diff(tips, axis=0), axis=1).max() <= max_step * 1.001  # no jump
    assert back[-1].tip_pose[:3] - rig.start == pytest.approx([0.025, 0.0, 0.0], abs=2e-5)
    assert rig.ctrl.counts['leader_rereferenced'] == 0


def test_long_outage_re_references_the_leader() -> None:
    rig = Rig()
    rereference_s = TeleopConfig().safety.rereference_timeout_s
    rig.hold_leader(np.zeros(3), 2)
    before = rig.hold_leader(np.array([0.02, 0.0, 0.0]), 100)
    assert before.tip_pose[:3] - rig.start == pytest.approx([0.01, 0.0, 0.0], abs=2e-5)
    held = [rig.cycle(None) for _ in range(round(rereference_s / 0.005) + 10)]
    assert held[-1].mode is Mode.STALE
    assert np.array_equal(held[-1].joints, held[10].joints)
    assert rig.ctrl.counts['leader_lost'] == 1
    assert rig.ctrl.counts['leader_rereferenced'] == 1
    # The stylus moved 30 mm meanwhile: the arm does not chase it, it starts again from here.
    resumed = rig.cycle(np.array([0.05, 0.0, 0.0]))
    assert resumed.mode is Mode.FOLLOWING
    assert np.allclose(resumed.joints, held[-1].joints, atol=1e-9)
    after = rig.hold_leader(np.array([0.06, 0.0, 0.0]), 100)
    assert after.tip_pose[:3] - held[-1].tip_pose[:3] == pytest.approx([0.005, 0.0, 0.0], abs=2e-5)
    assert rig.ctrl.counts['leader_rereferenced'] == 1


def test_a_long_gap_between_samples_re_references_even_without_cycles() -> None:
    rig = Rig()
    rig.hold_leader(np.zeros(3), 2)
    before = rig.hold_leader(np.array([0.02, 0.0, 0.0]), 100)
    rig.now += round(TeleopConfig().safety.rereference_timeout_s * 1e9) + PERIOD_NS  # no cycle ran
    resumed = rig.cycle(np.array([0.05, 0.0, 0.0]))
    assert np.allclose(resumed.joints, before.joints, atol=1e-9)
    assert rig.ctrl.counts['leader_rereferenced'] == 1


def _jittered_arrivals(rng: np.random.Generator, duration_s: float) -> np.ndarray:
    """Arrival times (s) of a 200 Hz stream over DDS: 2-15 ms apart, now and then a 30 ms gap."""
    gaps = rng.uniform(0.002, 0.015, int(duration_s / 0.002))
    gaps[rng.random(gaps.size) < 0.04] = 0.030
    times = np.cumsum(gaps)
    return times[times < duration_s]


def test_jittery_leader_stream_is_tracked_at_scale() -> None:
    """Stale holds from jitter keep the reference: the tip draws scale x the stylus square."""
    rpy = (math.pi / 2, 0.0, 0.0)  # the Touch X frame (y up) into the base frame, as the sim rig
    mapping = replace(TeleopConfig().mapping, leader_to_follower_rpy=rpy, deadman=True)
    config = TeleopConfig(mapping=mapping)
    rig = Rig(config)
    side, lap_s, laps = 0.04, 4.0, 2
    motion = demo_motion(side_m=side, period_s=lap_s)
    arrivals = _jittered_arrivals(np.random.default_rng(7), laps * lap_s + 0.5)
    assert np.diff(arrivals).max() > config.safety.leader_timeout_s  # some gaps do hold the arm
    lf = pin.rpy.rpyToMatrix(*rpy)
    origin = np.array(motion.sample(0.0).position)
    expected, tips, times = [], [], []
    latency_s = 0.001
    k = 0
    for cycle in range(1, round((laps * lap_s + 0.5) / 0.005)):
        rig.now = cycle * PERIOD_NS
        while k < arrivals.size and arrivals[k] * 1e9 <= rig.now:
            sample = motion.sample(arrivals[k] - latency_s)
            rig.ctrl.on_leader(
                np.array(sample.position), IDENTITY, bool(sample.buttons & 1), round(arrivals[k] * 1e9)
            )
            k += 1
        command = rig.ctrl.step(rig.now)
        assert command is not None
        stylus = np.array(motion.sample(rig.now * 1e-9).position) - origin
        expected.append(rig.start + config.mapping.scale * lf @ stylus)
        tips.append(command.tip_pose[:3])
        times.append(rig.now * 1e-9)
    counts = rig.ctrl.counts
    assert counts['leader_lost'] > 5, dict(counts)  # jitter did trip the watchdog
    assert counts['leader_rereferenced'] == 0
    tips_a, expected_a, t = np.array(tips), np.array(expected), np.array(times)
    tip_side = config.mapping.scale * side
    # at every corner (the stylus at rest there), the tip is where scale x stylus puts it
    for corner_s in np.arange(1, 4 * laps + 1) * lap_s / 4:
        i = int(np.argmin(np.abs(t - (corner_s + 0.05))))
        assert np.linalg.norm(tips_a[i] - expected_a[i]) <= 0.05 * tip_side, corner_s
    # and the tip travels the whole square: its path is scale x the stylus path
    path = np.linalg.norm(np.diff(tips_a, axis=0), axis=1).sum()
    assert path == pytest.approx(np.linalg.norm(np.diff(expected_a, axis=0), axis=1).sum(), rel=0.05)
    assert path > 4 * laps * tip_side
    extent = tips_a.max(axis=0) - tips_a.min(axis=0)
    assert extent[:2] == pytest.approx([tip_side, tip_side], rel=0.05)


def test_force_over_limit_stops_until_reengaged() -> None:
    rig = Rig(TeleopConfig(safety=SafetyConfig(force_limit_n=5.0)))
    rig.hold_leader(np.zeros(3), 2)
    rig.hold_leader(np.array([0.01, 0.0, 0.0]), 5)
    assert not rig.ctrl.on_force(np.array([0.0, 4.0, 4.0]), rig.now)  # 5.66 N
    stopped = rig.hold_leader(np.array([0.03, 0.0, 0.0]), 20)
    assert stopped.mode is Mode.STOPPED
    assert rig.ctrl.counts['force_stop'] == 1
    assert not rig.ctrl.reengage()  # still pressing
    assert rig.ctrl.counts['reengage_refused'] == 1
    assert rig.ctrl.on_force(np.array([0.0, 0.0, 1.0]), rig.now)
    assert rig.cycle(np.array([0.03, 0.0, 0.0])).mode is Mode.STOPPED  # force low is not enough
    rig.ctrl.on_joints(stopped.joints, rig.now)
    assert rig.ctrl.reengage()
    resumed = rig.cycle(np.array([0.03, 0.0, 0.0]))
    assert resumed.mode is Mode.FOLLOWING
    assert np.allclose(resumed.joints, stopped.joints, atol=1e-9)


def test_non_finite_force_stops() -> None:
    rig = Rig()
    rig.hold_leader(np.zeros(3), 2)
    rig.ctrl.on_force(np.array([np.nan, 0.0, 0.0]), rig.now)
    assert rig.cycle(np.zeros(3)).mode is Mode.STOPPED
    assert rig.ctrl.counts['force_invalid'] == 1


class _WildIK:
    """An IK that proposes absurd joints: the guard must refuse them all."""

    def __init__(self, proposal: np.ndarray) -> None:
        self.proposal = proposal

    def step(self, q_last: np.ndarray, target: object) -> DiffIKStep:
        return DiffIKStep(self.proposal, False, False, False, 1.0)


@pytest.mark.parametrize(
    ('proposal', 'reason'),
    [
        (ELFIN3_HOME + np.array([0.0, 0.0, 0.0, 0.0, 0.0, np.nan]), 'refused_non_finite'),
        (np.array([*ELFIN3_HOME[:4], 2.6, ELFIN3_HOME[5]]), 'refused_joint_limit'),  # joint 5 > 2.56
        (ELFIN3_HOME + 0.2, 'refused_velocity'),
    ],
)
def test_guard_refuses_what_the_ik_gets_wrong(proposal: np.ndarray, reason: str) -> None:
    rig = Rig()
    rig.ctrl.ik = _WildIK(proposal)  # type: ignore[assignment]
    command = rig.hold_leader(np.array([0.01, 0.0, 0.0]), 3)
    assert np.array_equal(command.joints, ELFIN3_HOME)
    assert reason in command.events
    assert rig.ctrl.counts[reason] == 3


def test_guard_refuses_leaving_the_box() -> None:
    rig = Rig()
    robot = elfin3_model()
    q = ELFIN3_HOME.copy()
    centre_z = rig.ctrl.workspace.centre[2]
    for _ in range(200):  # walk joint 2 until the tip leaves the 30 mm slab
        q[1] += 0.001
        if abs(robot.fk(q).translation[2] - centre_z) > 0.016:
            break
    start = q.copy()
    start[1] -= 0.004
    rig.ctrl.on_joints(start, rig.now)
    rig.ctrl.on_driver_refusal('test')  # resynchronise on the measured joints
    rig.ctrl.ik = _WildIK(q)  # type: ignore[assignment]
    command = rig.hold_leader(np.zeros(3), 2)
    assert 'refused_workspace' in command.events
    assert rig.ctrl.workspace.contains(robot.fk(command.joints).translation)
    assert rig.ctrl.counts['driver_refused'] == 1


def test_invalid_leader_samples_are_counted_and_ignored() -> None:
    ctrl = TeleopController()
    assert not ctrl.on_leader(np.array([np.nan, 0, 0]), IDENTITY, False, 0)
    assert not ctrl.on_leader(np.zeros(3), np.zeros(4), False, 0)
    assert not ctrl.on_leader(np.array([1e9, 0, 0]), IDENTITY, False, 0)
    assert ctrl.on_leader(np.zeros(3), IDENTITY * 3.0, False, 0)
    assert ctrl.counts['leader_invalid'] == 3


@pytest.mark.parametrize(
    ('config', 'name'),
    [
        (lambda: TeleopConfig(period_s=0.0), 'period_s'),
        (lambda: TeleopConfig(mapping=MappingConfig(scale=-1.0)), 'mapping.scale'),
        (lambda: TeleopConfig(workspace=WorkspaceConfig(size=(0.15, 0.0, 0.03))), r'workspace.size\[1\]'),
        (lambda: TeleopConfig(safety=SafetyConfig(leader_timeout_s=0.0)), 'safety.leader_timeout_s'),
        (
            lambda: TeleopConfig(safety=SafetyConfig(leader_timeout_s=0.1, rereference_timeout_s=0.05)),
            'safety.rereference_timeout_s',
        ),
    ],
)
def test_bad_configuration_names_the_parameter(config: object, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        config()  # type: ignore[operator]


def test_too_large_step_is_backed_off_not_dropped() -> None:
    rig = Rig()
    rig.ctrl.ik = _WildIK(ELFIN3_HOME + 0.02)  # type: ignore[assignment]
    command = rig.cycle(np.zeros(3))
    assert 'refused_velocity' in command.events
    assert command.joints - ELFIN3_HOME == pytest.approx(np.full(6, 0.005))  # a quarter step
