"""The passivity controller on the rendered force (core/passivity.py): it never injects energy."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from dafoes_ros.core.haptic_feedback import HapticFeedback, HapticFeedbackConfig
from dafoes_ros.core.passivity import PassivityConfig, PassivityController
from dafoes_ros.devices.touch_x.motion import Vec3
from dafoes_ros.errors import ParameterError

DT_NS = 1_000_000  # the Touch X servo period
STEPS = 3000

Command = Callable[[int, np.ndarray], 'tuple[float, float, float] | None']


def _motion(rng: np.random.Generator) -> np.ndarray:
    """A stylus path (m): a 2 Hz press-and-release along y plus hand tremor."""
    t = np.arange(STEPS) * DT_NS * 1e-9
    y = -0.004 * (1 - np.cos(2 * math.pi * 2.0 * t)) + 2e-4 * np.sin(2 * math.pi * 9.0 * t)
    xz = rng.normal(0.0, 2e-5, size=(STEPS, 2)).cumsum(axis=0)
    return np.stack([xz[:, 0], y, xz[:, 1]], axis=1)


def _step(k: int, _path: np.ndarray) -> tuple[float, float, float]:
    return (0.0, 1.5 if (k // 150) % 2 else 0.0, 0.0)


def _oscillation(k: int, _path: np.ndarray) -> tuple[float, float, float]:
    return (0.0, 0.8 + 0.7 * math.sin(2 * math.pi * 10.0 * k * DT_NS * 1e-9), 0.0)


def _noise(k: int, _path: np.ndarray) -> tuple[float, float, float]:
    r = np.random.default_rng(k)
    return tuple(float(v) for v in r.normal(0.0, 1.0, 3))  # type: ignore[return-value]


def _delayed_spring(k: int, path: np.ndarray) -> tuple[float, float, float]:
    """A stiff spring on the depth, 100 ms late: active (it pushes back harder than it was pressed)."""
    past = path[max(0, k - 100)]
    return (0.0, 800.0 * max(0.0, -float(past[1])), 0.0)


def _stale(k: int, path: np.ndarray) -> tuple[float, float, float] | None:
    return None if (k // 40) % 3 == 0 else _delayed_spring(k, path)


@pytest.mark.parametrize(
    'command', [_step, _oscillation, _noise, _delayed_spring, _stale], ids=lambda f: f.__name__.strip('_')
)
@pytest.mark.parametrize('max_energy_j', [0.0, 0.001])
@pytest.mark.parametrize('every', [1, 5], ids=['each_step', 'held'])
def test_the_observed_energy_never_goes_negative(command: Command, max_energy_j: float, every: int) -> None:
    """Recomputed from what was rendered, not read from the controller.

    ``held``: a command arrives every 5 steps (the estimator's 200 Hz) and is ramped to.
    """
    path = _motion(np.random.default_rng(1))
    pc = PassivityController(PassivityConfig(max_energy_j=max_energy_j, max_force_n=1.5))
    energy = pc.initial_energy_j
    lowest = energy
    active = 0.0  # what the commands alone would have returned to the hand
    for k in range(STEPS):
        arrival = k - k % every
        cmd = command(arrival, path)
        position = tuple(path[k])
        force = np.array(pc.update(k * DT_NS, position, cmd, command_ns=arrival * DT_NS))  # type: ignore[arg-type]
        assert np.linalg.norm(force) <= 1.5 + 1e-12
        if k:
            v = (path[k] - path[k - 1]) / (DT_NS * 1e-9)
            energy -= float(force @ v) * DT_NS * 1e-9
            active -= float(np.asarray(cmd or (0.0, 0.0, 0.0)) @ v) * DT_NS * 1e-9
            lowest = min(lowest, energy)
    assert lowest >= -1e-12
    if command is _delayed_spring:
        assert active < 0  # the sequence is adversarial: rendered as commanded it injects energy
        assert pc.counts['damped'] + pc.counts['faded'] > 0


def test_stale_renders_zero_at_once_and_a_passive_spring_is_rendered_as_is() -> None:
    pc = PassivityController(PassivityConfig(damping_n_s_m=0.0, max_energy_j=0.0, reserve_j=0.0))
    assert pc.update(0, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)) == (0.0, 1.0, 0.0)
    assert pc.update(DT_NS, (0.0, 0.0, 0.0), None) == (0.0, 0.0, 0.0)
    assert pc.counts['stale'] == 1
    # pressing into a spring and releasing it along the same path: nothing to correct
    ys = np.concatenate([np.linspace(0, -0.002, 200), np.linspace(-0.002, 0, 200)])
    for k, y in enumerate(ys, start=2):
        cmd = (0.0, 500.0 * -float(y), 0.0)
        assert pc.update(k * DT_NS, (0.0, float(y), 0.0), cmd) == pytest.approx(cmd)
    assert pc.counts['damped'] == 0


def test_a_relaxed_hand_on_a_delayed_spring_rings_without_the_controller_and_settles_with_it() -> None:
    """1 kHz: a 0.25 kg, 300 N/m, 6 N s/m hand pressing into a 450 N/m spring rendered 50 ms late."""

    def swing_n(config: PassivityConfig) -> float:
        """Peak-to-peak rendered force over the last 2 s of 4 s."""
        pc = PassivityController(config)
        x, v, forces = 0.0, 0.0, []
        intent = -0.004
        history = [0.0] * 50
        for k in range(4000):
            history.append(x)
            cmd = (0.0, 450.0 * max(0.0, -history[-51]), 0.0)
            f = pc.update(k * DT_NS, (0.0, x, 0.0), cmd)[1]
            a = (f - 6.0 * v - 300.0 * (x - intent)) / 0.25
            v += a * 1e-3
            x += v * 1e-3
            forces.append(f)
        return float(np.ptp(forces[2000:]))

    assert swing_n(PassivityConfig(enabled=False)) > 1.0  # sustained ringing, to the clamp
    assert swing_n(PassivityConfig()) < 0.05


def test_a_command_arriving_every_5_ms_is_ramped_to_and_a_zero_renders_at_once() -> None:
    pc = PassivityController(PassivityConfig(damping_n_s_m=0.0))
    still = (0.0, 0.0, 0.0)
    rendered = []
    for k in range(20):  # 0.1 N more every 5 ms, the stylus at rest
        arrival = k - k % 5
        command = (0.0, 0.1 * (arrival // 5), 0.0)
        rendered.append(pc.update(k * DT_NS, still, command, command_ns=arrival * DT_NS)[1])
    # no step of 0.1 N: 0.02 N per 1 ms step, each command reached one arrival interval late
    assert rendered[10:15] == pytest.approx([0.12, 0.14, 0.16, 0.18, 0.2])
    assert np.diff(rendered[6:]) == pytest.approx(np.full(13, 0.02))
    for k in range(20, 25):
        assert pc.update(k * DT_NS, still, still, command_ns=20 * DT_NS) == still  # removed at once
    # the next command, 5 ms later, is ramped to from zero
    assert pc.update(25 * DT_NS, still, (0.0, 0.5, 0.0), command_ns=25 * DT_NS)[1] == pytest.approx(0.1)


def _press_and_leave(pc: PassivityController, command: float, velocity: Vec3) -> list[Vec3]:
    """40 steps pressing down then 40 leaving at ``velocity`` (m/s, its y negated), ``command`` up (N)."""
    position, forces = np.zeros(3), []
    for k in range(80):
        sign = -1.0 if k < 40 else 1.0
        position = position + np.array([velocity[0], sign * velocity[1], velocity[2]]) * DT_NS * 1e-9
        cmd = (0.0, command, 0.0) if k >= 10 else None
        forces.append(pc.update(k * DT_NS, tuple(position), cmd))  # type: ignore[arg-type]
    return forces


def test_the_contact_damper_starts_from_zero_acts_along_the_force_and_never_pulls() -> None:
    """The stylus reaches a contact at 40 mm/s, then leaves it at 40 mm/s.

    The store unbounded and no fading: what is rendered is the damper's doing (the press puts in
    more than the release takes back).
    """
    config = PassivityConfig(max_energy_j=0.0, reserve_j=0.0)
    rate = config.damping_rate_n_per_s * DT_NS * 1e-9  # the damper's largest change per step
    fy = [f[1] for f in _press_and_leave(PassivityController(config), 0.5, (0.0, 0.04, 0.0))]
    # full damping would add 10 N s/m x 40 mm/s = 0.4 N at once; it grows by at most 0.02 N a step
    assert fy[10] == pytest.approx(0.5 + rate) and fy[29] == pytest.approx(0.5 + 0.4)
    assert np.diff(fy[10:40]).max() <= rate + 1e-12
    assert fy[79] == pytest.approx(0.5 - 0.4)  # leaving: it lessens the force, 20 steps to turn
    # a small command: the damper cancels it as the stylus leaves, never pulls, and never more than doubles it
    small = _press_and_leave(PassivityController(config), 0.05, (0.0, 0.04, 0.0))
    assert max(f[1] for f in small) == pytest.approx(0.1)
    assert min(f[1] for f in small[10:]) >= -1e-12 and small[79] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    # moving across the force, as in free motion: no drag
    across = _press_and_leave(PassivityController(config), 0.5, (0.1, 0.0, 0.1))
    assert all(f == pytest.approx((0.0, 0.5, 0.0)) for f in across[10:])


def test_the_estimator_side_zeroes_estimates_outside_the_training_data() -> None:
    feedback = HapticFeedback(HapticFeedbackConfig(force_frame='base', dead_band_n=0.0))
    force, s = np.array([0.0, 0.0, -3.0]), 100 * DT_NS
    feedback.update(0, 0, force)
    assert any(feedback.update(s, s, force).force)
    assert feedback.update(2 * s, 2 * s, force, outside=True).force == (0.0, 0.0, 0.0)  # at once
    assert feedback.counts['outside'] == 1
    feedback.update(3 * s, 3 * s, force)
    assert any(feedback.update(4 * s, 4 * s, force).force)  # back once inside


@pytest.mark.parametrize('field', ['max_force_n', 'max_energy_j', 'damping_n_s_m', 'damping_rate_n_per_s'])
def test_parameters_out_of_range_are_refused(field: str) -> None:
    with pytest.raises(ParameterError, match=field):
        PassivityConfig(**{field: -1.0})  # type: ignore[arg-type]
