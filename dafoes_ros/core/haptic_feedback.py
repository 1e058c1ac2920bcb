"""Estimated tip force -> the force rendered on the Touch X stylus (pure, no I/O).

Per estimate, in this order:

1. **Validity**: a non-finite force (or tip orientation) gives zero (``invalid``); an estimate
   older than ``stale_timeout_s`` at the time it is rendered gives zero (``stale``), and so does
   one whose input lies outside the training data (``outside``,
   :func:`dafoes_ros.learning.inference.ood.outside`). Each
   resets the filter and the rate limiter: removing force is always allowed at once.
2. **Frame**: with ``force_frame='tip'`` the estimate is in forceps-tip axes (the paper's label
   frame) and is first rotated into the robot base frame by the tip orientation; then into
   the haptic device frame by ``R_lf^T``, the inverse of the teleop's leader -> follower
   rotation (``leader_to_follower_rpy``, the same fixed-axis roll, pitch, yaw as the
   ``teleop`` parameter ``mapping.leader_to_follower_rpy``: set both from one calibration).
   The force is the reaction of the tissue on the tool, rendered as is (pressing down into
   the phantom pushes the stylus up).
3. **Scale**: rendered newtons per estimated newton (``scale``).
4. **Low-pass**: first order, cut-off ``cutoff_hz`` (0: off), on the estimate stamps; it
   starts at the first estimate after a reset.
5. **Dead band**: magnitudes up to ``dead_band_n`` give zero (``dead_band``); above, the
   magnitude is reduced by ``dead_band_n`` (no step at the edge). It is set from the estimator's
   measured out-of-contact noise (:func:`dead_band_from_noise`: ``scale`` times the 99th
   percentile of its |estimate| out of contact), so that the noise of a model at rest is not felt.
6. **Clamp**: magnitude at most ``max_force_n`` (``clamped``), direction kept.
7. **Rate limit**: the rendered force changes by at most ``max_rate_n_per_s`` per second of
   the caller's clock (``rate_limited``); after a reset it ramps up from zero.

Touch X limits (3D Systems' published figures, approximate, not checked against a datasheet):
about 7.9 N peak force, about 1.75 N continuous. The default ``max_force_n`` (1.5 N) stays below the
continuous figure; the ``touch_x_bridge`` and the haptic PC clamp again on their own.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dafoes_ros.core.teleop.config import Vec3
from dafoes_ros.devices.touch_x.motion import clamp_force
from dafoes_ros.errors import ParameterError

#: Approximate Touch X continuous force (N); ``max_force_n`` may not exceed it.
TOUCH_X_CONTINUOUS_N = 1.75
#: Approximate Touch X peak force (N), for reference.
TOUCH_X_PEAK_N = 7.9
#: Frames an estimate may be expressed in.
FORCE_FRAMES = ('tip', 'base')
ZERO: Vec3 = (0.0, 0.0, 0.0)


def dead_band_from_noise(noise_n: float, scale: float) -> float:
    """The rendered dead band (N) that hides an estimator's out-of-contact noise ``noise_n`` (N)."""
    return scale * noise_n


def _vec3(x: np.ndarray) -> Vec3:
    return float(x[0]), float(x[1]), float(x[2])


@dataclass(frozen=True)
class HapticFeedbackConfig:
    """Parameters of the haptic feedback (the ``force_estimator`` parameters ``feedback.*``).

    Attributes:
        leader_to_follower_rpy: Haptic device frame -> robot base frame (rad), as in teleop.
        force_frame: ``tip`` (forceps-tip axes, rotated by the tip orientation) or ``base``.
        scale: Rendered N per estimated N.
        cutoff_hz: Low-pass cut-off (Hz); 0 turns the filter off.
        dead_band_n: Rendered magnitudes up to this are zero (N).
        max_force_n: Largest rendered magnitude (N), at most the Touch X continuous force.
        max_rate_n_per_s: Largest change of the rendered force per second (N/s).
        stale_timeout_s: An estimate older than this renders zero (s).

    """

    leader_to_follower_rpy: Vec3 = (0.0, 0.0, 0.0)
    force_frame: str = 'tip'
    scale: float = 0.3
    cutoff_hz: float = 15.0
    dead_band_n: float = 0.05
    max_force_n: float = 1.5
    max_rate_n_per_s: float = 20.0
    stale_timeout_s: float = 0.05

    def __post_init__(self) -> None:
        checks = {
            'scale': self.scale > 0,
            'cutoff_hz': self.cutoff_hz >= 0,
            'dead_band_n': self.dead_band_n >= 0,
            'max_force_n': 0 < self.max_force_n <= TOUCH_X_CONTINUOUS_N,
            'max_rate_n_per_s': self.max_rate_n_per_s > 0,
            'stale_timeout_s': self.stale_timeout_s > 0,
        }
        for name, ok in checks.items():
            if not (ok and math.isfinite(getattr(self, name))):
                raise ParameterError(
                    f'haptic feedback: parameter feedback.{name} = {getattr(self, name)!r} out of range '
                    f'(scale, max_rate, stale_timeout > 0; cutoff, dead_band >= 0; '
                    f'0 < max_force_n <= {TOUCH_X_CONTINUOUS_N} N, the Touch X continuous force)'
                )
        if self.force_frame not in FORCE_FRAMES:
            raise ParameterError(
                f'haptic feedback: parameter feedback.force_frame must be one of {FORCE_FRAMES}, '
                f'got {self.force_frame!r}'
            )
        if len(self.leader_to_follower_rpy) != 3 or not all(map(math.isfinite, self.leader_to_follower_rpy)):
            raise ParameterError(
                f'haptic feedback: parameter feedback.leader_to_follower_rpy needs 3 finite angles, '
                f'got {self.leader_to_follower_rpy!r}'
            )


def rendered_dead_band(config: HapticFeedbackConfig, noise_n: float | None) -> float:
    """The dead band (N) to render with: the one that hides the estimator's measured
    out-of-contact noise ``noise_n`` at ``config.scale``, else ``config.dead_band_n``."""
    return config.dead_band_n if noise_n is None else dead_band_from_noise(noise_n, config.scale)


@dataclass(frozen=True)
class FeedbackCommand:
    """What to render: the force in the haptic device frame (N) and what limited it."""

    force: Vec3
    events: tuple[str, ...] = ()


class HapticFeedback:
    """Turns force estimates into safe Touch X forces; every limit is counted in ``counts``."""

    def __init__(self, config: HapticFeedbackConfig) -> None:
        self.config = config
        self.follower_to_leader = pin.rpy.rpyToMatrix(*config.leader_to_follower_rpy).T
        self.counts: Counter[str] = Counter()
        self._filtered = np.zeros(3)
        self._filter_ns: int | None = None
        self._output = np.zeros(3)
        self._output_ns: int | None = None
        self._last_estimate_ns: int | None = None

    def reset(self) -> None:
        """Zero the filter and the rate limiter (the next force ramps up from zero)."""
        self._filtered = np.zeros(3)
        self._filter_ns = None
        self._output = np.zeros(3)
        self._output_ns = None

    def is_stale(self, now_ns: int, stamp_ns: int | None) -> bool:
        """Whether an estimate stamped ``stamp_ns`` (None: none yet) is too old at ``now_ns``."""
        return stamp_ns is None or now_ns - stamp_ns > self.config.stale_timeout_s * 1e9

    def update(
        self,
        now_ns: int,
        stamp_ns: int,
        force: np.ndarray,
        base_from_tip: np.ndarray | None = None,
        *,
        outside: bool = False,
    ) -> FeedbackCommand:
        """Render one estimate.

        Args:
            now_ns: The caller's clock now (ns); the rate limit and staleness use it.
            stamp_ns: Stamp of the estimate (ns); the filter uses the spacing of stamps.
            force: The estimate (N), in ``config.force_frame`` axes.
            base_from_tip: Tip orientation in the base frame (3x3); needed for ``force_frame='tip'``.
            outside: The estimate's input lies outside the training data: render zero.

        Raises:
            ValueError: ``force_frame='tip'`` and no ``base_from_tip`` given (a caller bug).

        """
        f = np.asarray(force, dtype=np.float64).reshape(3)
        if self.config.force_frame == 'tip':
            if base_from_tip is None:
                raise ValueError("haptic feedback: force_frame 'tip' needs the tip orientation")
            f = np.asarray(base_from_tip, dtype=np.float64).reshape(3, 3) @ f
        if not np.isfinite(f).all():
            return self._zero('invalid')
        if self.is_stale(now_ns, stamp_ns):
            return self._zero('stale')
        if outside:
            return self._zero('outside')
        self._last_estimate_ns = stamp_ns
        target = self._low_pass(stamp_ns, self.config.scale * (self.follower_to_leader @ f))
        events: list[str] = []
        target = self._dead_band(target, events)
        clamped, was_clamped = clamp_force(_vec3(target), self.config.max_force_n)
        if was_clamped:
            events.append('clamped')
        self._output = self._rate_limit(now_ns, np.asarray(clamped), events)
        self.counts.update(events)
        self.counts['rendered'] += 1
        return FeedbackCommand(_vec3(self._output), tuple(events))

    def watchdog(self, now_ns: int) -> FeedbackCommand | None:
        """Zero (counted ``stale``) when the last estimate is too old at ``now_ns``, else None."""
        if self.is_stale(now_ns, self._last_estimate_ns):
            return self._zero('stale')
        return None

    def _zero(self, reason: str) -> FeedbackCommand:
        self.reset()
        self.counts[reason] += 1
        return FeedbackCommand(ZERO, (reason,))

    def _low_pass(self, stamp_ns: int, x: np.ndarray) -> np.ndarray:
        cutoff = self.config.cutoff_hz
        if cutoff > 0:
            dt = 0.0 if self._filter_ns is None else max(0, stamp_ns - self._filter_ns) * 1e-9
            alpha = 1.0 if self._filter_ns is None else 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
            x = self._filtered + alpha * (x - self._filtered)
        self._filtered = x
        self._filter_ns = stamp_ns
        return x

    def _dead_band(self, x: np.ndarray, events: list[str]) -> np.ndarray:
        band = self.config.dead_band_n
        norm = float(np.linalg.norm(x))
        if norm <= band:
            if band > 0:
                events.append('dead_band')
            return np.zeros(3)
        return x * ((norm - band) / norm)

    def _rate_limit(self, now_ns: int, x: np.ndarray, events: list[str]) -> np.ndarray:
        dt = 0.0 if self._output_ns is None else max(0, now_ns - self._output_ns) * 1e-9
        self._output_ns = now_ns
        step = x - self._output
        distance = float(np.linalg.norm(step))
        largest = self.config.max_rate_n_per_s * dt
        if distance <= largest:
            return x
        events.append('rate_limited')
        return self._output + step * (largest / distance)
