"""Time-domain passivity on the force a haptic device renders (pure, standard library only).

The passivity observer and controller of Hannaford and Ryu, "Time-domain passivity control of
haptic interfaces", IEEE Transactions on Robotics and Automation 18(1):1-10, 2002, in its
impedance form (velocity measured, force commanded), run at the device's servo rate on the
haptic PC (:class:`~dafoes_ros.devices.touch_x.sender.TouchXSender`). At step ``n`` (interval
``dt``), with the stylus velocity ``v`` (difference of the last two positions) and the
commanded force ``F*`` (what the bridge sent, haptic device frame):

* **observer**: the energy the operator has put into the rendered environment,
  ``E(n) = sum_k -F(k) . v(k) dt(k)`` (the rendered force ``F`` acts on the hand, so pushing
  against it puts energy in). A passive environment never returns more than it took:
  ``E >= 0``. A delayed, noisy or learned force estimate may (it releases late, rings).
* **hold**: the command arrives at the estimator's rate (200 Hz), slower than the device renders.
  Held as it comes (zero-order), each new command is a step every 5 ms, while the contact damper
  below changes at every 1 kHz step: the sum is a 200 Hz sawtooth on the rendered force. A new command
  is instead reached by a linear ramp from the one rendered, over the interval between the last
  two arrivals (a first-order hold: one arrival interval late, at most :data:`MAX_HOLD_S`; a caller
  that gives no arrival stamps, or commands that arrive at every step, render each as it is). A
  zero command renders zero at once.
* **contact damping**: while a force is commanded, a damper ``-b (v . u) u`` along the command's
  direction ``u`` is added to it (``damping_n_s_m``). It gives the hand on the stylus the damping
  a stiff rendered contact takes from it, so that the controller below rarely has to act (its
  action is abrupt: the force along ``v`` is cut within a step). It is the damping of a contact,
  not of a switch or of free motion:

  - along the contact's normal only: there is no rendered stiffness across it to stabilise, and
    a viscous drag across it is felt as resistance to free motion (10 N s/m at the 0.1 m/s of a
    free move is 1 N, for an estimate of a few tenths of a newton);
  - its force changes by at most ``damping_rate_n_per_s`` per second, starting from zero when a
    force is first commanded: the stylus reaches a contact moving, and at 39 mm/s the full
    10 N s/m would step the force by 0.39 N within one step;
  - its magnitude is at most the commanded force's: it may cancel the command but never reverse
    it (a damper on a contact's velocity otherwise pulls the stylus back into the contact as it
    leaves: the sticking force of the linear spring-damper contact, which Hunt and Crossley's
    contact law, J. Appl. Mech. 42(2), 1975, removes by letting the damping vanish with the
    contact force; Marhefka and Orin, IEEE Trans. SMC-A 29(6), 1999), and at most double it.

  None of these limits is needed for the observer's bound: the controller acts on the sum.
* **controller**: when the force would make ``E`` negative, a variable damper along ``v``
  dissipates the excess, ``F = F* - alpha v`` with ``alpha = -(E(n-1) - F* . v dt) / (|v|^2 dt)``,
  which leaves ``E(n) = 0`` (counted ``damped``). The damper's force is at most ``|F*|``.
* **clamp**: ``|F| <= max_force_n`` by scaling towards zero (counted ``clamped``); scaling keeps
  ``F . v <= E(n-1) / dt``, so the clamp never breaks the bound.
* **stale**: no command (none yet, or older than the caller's bound) renders zero, which
  exchanges no energy.

``max_energy_j`` bounds the energy the observer may hold: what the operator put in long ago (a
long press, a drag against a biased estimate) is not available to be returned late, which is
the condition that lets a delayed loop ring for several cycles before the controller acts
(0: no bound).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from dafoes_ros.devices.touch_x.motion import Vec3, clamp_force
from dafoes_ros.errors import ParameterError

ZERO: Vec3 = (0.0, 0.0, 0.0)
#: The longest ramp to a new command (s): commands further apart (a late or lost message) are
#: not stretched over the gap. Twice the estimator's 5 ms period.
MAX_HOLD_S = 0.01


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@dataclass(frozen=True)
class PassivityConfig:
    """Parameters of the passivity controller (``passivity.*`` of the Touch X sender).

    Attributes:
        enabled: Run the observer and controller (False: the command is only clamped).
        max_force_n: Largest rendered magnitude (N).
        max_energy_j: Most energy the observer holds (J; 0: unbounded).
        damping_n_s_m: Contact damping while a force is commanded (N s/m).
        reserve_j: Below this observed energy the force fades in proportion (J; 0: no fading).
        damping_rate_n_per_s: Largest change of the contact damper's force per second (N/s; 0: no
            limit); the feedback's own rate limit (``feedback.max_rate_n_per_s``, 20 N/s).

    """

    enabled: bool = True
    max_force_n: float = 3.0
    max_energy_j: float = 0.001
    damping_n_s_m: float = 10.0
    reserve_j: float = 0.001
    damping_rate_n_per_s: float = 20.0

    def __post_init__(self) -> None:
        if not (self.max_force_n > 0 and math.isfinite(self.max_force_n)):
            raise ParameterError(f'passivity: max_force_n must be > 0, got {self.max_force_n!r}')
        if not (self.max_energy_j >= 0 and math.isfinite(self.max_energy_j)):
            raise ParameterError(f'passivity: max_energy_j must be >= 0, got {self.max_energy_j!r}')
        if not (self.damping_n_s_m >= 0 and math.isfinite(self.damping_n_s_m)):
            raise ParameterError(f'passivity: damping_n_s_m must be >= 0, got {self.damping_n_s_m!r}')
        if not (self.damping_rate_n_per_s >= 0 and math.isfinite(self.damping_rate_n_per_s)):
            raise ParameterError(
                f'passivity: damping_rate_n_per_s must be >= 0, got {self.damping_rate_n_per_s!r}'
            )


class PassivityController:
    """Observer and controller of one device; every intervention counted in ``counts``."""

    def __init__(self, config: PassivityConfig) -> None:
        self.config = config
        self.counts: Counter[str] = Counter()
        #: The observed energy (J, >= 0), starting at :attr:`initial_energy_j`.
        self.energy_j = self.initial_energy_j
        #: The force rendered at the last step (N).
        self.force: Vec3 = ZERO
        self._position: Vec3 | None = None
        self._t_ns: int | None = None
        self._clear_hold()

    def _clear_hold(self) -> None:
        #: The held command: where its ramp started, its target, when it began (ns), how long (ns).
        self._hold: tuple[Vec3, Vec3, int, int] | None = None
        self._arrival_ns: int | None = None
        #: The contact damper's force along the command (N).
        self._damper = 0.0

    @property
    def initial_energy_j(self) -> float:
        """The energy the observer starts with: its bound, else the reserve."""
        return self.config.max_energy_j or self.config.reserve_j

    def reset(self) -> None:
        """Forget the motion; the energy back to its initial value (a new session)."""
        self.energy_j = self.initial_energy_j
        self.force = ZERO
        self._position = None
        self._t_ns = None
        self._clear_hold()

    def update(
        self, now_ns: int, position: Vec3 | None, command: Vec3 | None, *, command_ns: int | None = None
    ) -> Vec3:
        """The force to render now.

        Args:
            now_ns: The device clock (ns).
            position: The stylus position now (m, device frame; None: unknown, no velocity).
            command: The commanded force (N, device frame); None when stale or absent.
            command_ns: When ``command`` arrived (ns, device clock); a new stamp is a new command.
                None: every call brings a new command.

        """
        last_ns = self._t_ns
        velocity, dt = self._velocity(now_ns, position)
        if command is None:
            self.counts['stale'] += 1
            self._clear_hold()
            self.force = ZERO
            return ZERO
        force, clamped = clamp_force(command, self.config.max_force_n)
        if self.config.enabled and dt > 0:
            force = self._held(force, now_ns, last_ns, now_ns if command_ns is None else command_ns)
            if any(force):
                force = self._damped(force, velocity, dt)
            else:
                self._damper = 0.0
            force = self._fade(force)
            force = self._passive(force, velocity, dt)
            force, clamped_again = clamp_force(force, self.config.max_force_n)
            clamped = clamped or clamped_again
            self.energy_j -= _dot(force, velocity) * dt
            if self.config.max_energy_j > 0:
                self.energy_j = min(self.energy_j, self.config.max_energy_j)
        if clamped:
            self.counts['clamped'] += 1
        self.force = force
        return force

    def _velocity(self, now_ns: int, position: Vec3 | None) -> tuple[Vec3, float]:
        last, t_last = self._position, self._t_ns
        self._position, self._t_ns = position, now_ns
        if position is None or last is None or t_last is None or now_ns <= t_last:
            return ZERO, 0.0
        dt = (now_ns - t_last) * 1e-9
        return (
            (position[0] - last[0]) / dt,
            (position[1] - last[1]) / dt,
            (position[2] - last[2]) / dt,
        ), dt

    def _held(self, command: Vec3, now_ns: int, last_ns: int | None, arrival_ns: int) -> Vec3:
        """The first-order hold of the command (see the module docstring)."""
        if not any(command):
            self._hold = None
            self._arrival_ns = arrival_ns
            return ZERO
        if arrival_ns != self._arrival_ns:
            start = now_ns if last_ns is None else last_ns  # the ramp's first step ends now
            period = 0 if self._arrival_ns is None else arrival_ns - self._arrival_ns
            period = min(period, round(MAX_HOLD_S * 1e9))
            origin = self._held_at(start)  # None after a zero command: the ramp starts from zero
            self._hold = (ZERO if origin is None else origin, command, start, period)
            self._arrival_ns = arrival_ns
        held = self._held_at(now_ns)
        return command if held is None else held

    def _held_at(self, t_ns: int) -> Vec3 | None:
        if self._hold is None:
            return None
        origin, target, start, period = self._hold
        k = 1.0 if period <= 0 else min(1.0, max(0.0, (t_ns - start) / period))
        return (
            origin[0] + k * (target[0] - origin[0]),
            origin[1] + k * (target[1] - origin[1]),
            origin[2] + k * (target[2] - origin[2]),
        )

    def _damped(self, force: Vec3, velocity: Vec3, dt: float) -> Vec3:
        """``force`` plus the contact damper along it: rate-limited, at most ``|force|``."""
        norm = math.sqrt(_dot(force, force))
        damper = -self.config.damping_n_s_m * _dot(velocity, force) / norm
        rate = self.config.damping_rate_n_per_s * dt
        if rate > 0:
            damper = min(self._damper + rate, max(self._damper - rate, damper))
        self._damper = damper
        k = 1.0 + min(1.0, max(-1.0, damper / norm))
        return (force[0] * k, force[1] * k, force[2] * k)

    def _fade(self, force: Vec3) -> Vec3:
        reserve = self.config.reserve_j
        if reserve <= 0 or self.energy_j >= reserve:
            return force
        self.counts['faded'] += 1
        k = max(0.0, self.energy_j) / reserve
        return (force[0] * k, force[1] * k, force[2] * k)

    def _passive(self, force: Vec3, velocity: Vec3, dt: float) -> Vec3:
        """``force`` with the damper that keeps the observed energy non-negative."""
        after = self.energy_j - _dot(force, velocity) * dt
        speed2 = _dot(velocity, velocity)
        if after >= 0 or speed2 <= 0:
            return force
        self.counts['damped'] += 1
        alpha = -after / (speed2 * dt)
        return tuple(f - alpha * v for f, v in zip(force, velocity, strict=True))  # type: ignore[return-value]
