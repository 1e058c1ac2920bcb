"""The operator's hand on the simulated stylus: a spring-damper that the rendered force pushes.

The scripted motion is the operator's *intent* (where they mean the stylus to be). Holding
the stylus, the hand and arm behave about that intent as a mass-spring-damper, so the force
the device renders deflects the stylus from it; the stylus position sent is intent plus
deflection ``d``::

    m d'' + b d' + k d = F_rendered          (haptic device frame, per axis)

The operator is assumed to compensate their own arm's dynamics in free motion (the intent is
tracked exactly while nothing pushes), so with no rendered force ``d`` stays exactly zero and
a session is the one without feedback. Pressing into tissue, the rendered reaction pushes the
stylus back and the tip presses less deep as the rendered force grows, as a surgeon's hand
yields to the felt force. The constants are assumptions within the range published for the
human hand gripping a stylus or handle (stiffness a few hundred N/m, damping a few N s/m,
effective mass of hand and stylus a few hundred grams: e.g. Hogan 1985; Tsuji et al. 1995;
Kuchenbecker, Park and Niemeyer 2003), not identified on the DaFoEs rig; docs/simulated_rig.md.

Standard library only, like the rest of the sender side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dafoes_ros.devices.link import require_positive_fields
from dafoes_ros.devices.touch_x.motion import Vec3
from dafoes_ros.errors import ParameterError

ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class HandConfig:
    """The hand model (parameters ``hand.*`` of ``touch_x_sim``); ``enabled`` false: no model.

    Attributes:
        enabled: Render the force on the simulated stylus (False: feedback is only recorded).
        mass_kg: Effective mass of the hand, fingers and stylus (kg).
        stiffness_n_m: Grip stiffness about the intended position (N/m).
        damping_n_s_m: Grip damping (N s/m).
        max_step_s: Longest integration step (s); longer intervals are split.

    """

    enabled: bool = False
    mass_kg: float = 0.5
    stiffness_n_m: float = 800.0
    damping_n_s_m: float = 20.0
    max_step_s: float = 0.001

    def __post_init__(self) -> None:
        require_positive_fields('touch_x hand model', self, ('mass_kg', 'stiffness_n_m', 'max_step_s'))
        if not self.damping_n_s_m >= 0:
            raise ParameterError(
                f'touch_x hand model: damping_n_s_m must be >= 0, got {self.damping_n_s_m!r}'
            )

    @property
    def natural_hz(self) -> float:
        """Undamped natural frequency (Hz)."""
        return math.sqrt(self.stiffness_n_m / self.mass_kg) / (2 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """``b / (2 sqrt(k m))``."""
        return self.damping_n_s_m / (2 * math.sqrt(self.stiffness_n_m * self.mass_kg))


class OperatorHand:
    """Integrates the deflection of the stylus from the operator's intent (semi-implicit Euler)."""

    def __init__(self, config: HandConfig) -> None:
        self.config = config
        self.deflection: Vec3 = ZERO
        self.velocity: Vec3 = ZERO

    def reset(self) -> None:
        """Back on the intent, at rest."""
        self.deflection = ZERO
        self.velocity = ZERO

    def advance(self, dt_s: float, force: Vec3) -> Vec3:
        """Integrate ``dt_s`` seconds under the constant ``force`` (N); return the deflection (m)."""
        if dt_s <= 0:
            return self.deflection
        cfg = self.config
        steps = max(1, math.ceil(dt_s / cfg.max_step_s - 1e-9))
        h = dt_s / steps
        d, v = list(self.deflection), list(self.velocity)
        for _ in range(steps):
            for i in range(3):
                a = (force[i] - cfg.damping_n_s_m * v[i] - cfg.stiffness_n_m * d[i]) / cfg.mass_kg
                v[i] += a * h
                d[i] += v[i] * h
        self.deflection = (d[0], d[1], d[2])
        self.velocity = (v[0], v[1], v[2])
        return self.deflection
