"""How much force feedback can lower a press's peak at best: the static equilibrium of the loop.

A faithful estimate (the true contact force, no lag) rendered at ``feedback_scale`` (less the
dead band) pushes the operator's hand back by ``rendered / k_hand``; the teleop moves the tip by
``motion_scale`` times that, so the tip presses less deep and the force falls. At equilibrium
the peak force ``F`` solves

    F = f(d0 - motion_scale * max(feedback_scale * F - dead_band, 0) / k_hand)

where ``f`` is the press's own loading curve (force against depth, from the session without
feedback) and ``d0`` the depth it reached there. The fall is a ceiling for the loop as built:
the hand has had the time to settle (the dynamics, the delays, the filter and the rate limit
only take from it), the estimate is exact, and the rendered force acts along the press (the
Touch X's up is the tip's out of the tissue). Its ratio ``motion_scale * feedback_scale * k / k_hand``
(``k`` the contact's stiffness) is the loop gain: for the same reduction, a stiffer grip needs
a proportionally larger ``feedback_scale``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq


def loading_curve(truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth (m, increasing) and |F| (N) of the press that reaches the session's largest force,
    from its onset to that peak; ``truth`` is N x 5 (stamp, depth, fx, fy, fz), as
    :meth:`dafoes_ros.sim.rig.Clip.truth_array`.

    Raises:
        ValueError: the session never touches.

    """
    depth = truth[:, 1]
    force = np.linalg.norm(truth[:, 2:5], axis=1)
    peak = int(np.argmax(force))
    if force[peak] <= 0.0 or depth[peak] <= 0.0:
        raise ValueError('feedback ceiling: the session has no contact')
    free = np.flatnonzero(depth[: peak + 1] <= 0.0)
    start = int(free[-1]) + 1 if len(free) else 0
    d, f = depth[start : peak + 1], force[start : peak + 1]
    order = np.argsort(d, kind='stable')
    return np.concatenate([[0.0], d[order]]), np.concatenate([[0.0], np.maximum.accumulate(f[order])])


def equilibrium_peak(curve: tuple[np.ndarray, np.ndarray], *, hand_stiffness_n_m: float, motion_scale: float,
                     feedback_scale: float, dead_band_n: float = 0.0) -> float:
    """The peak force (N) at which a faithful estimate's rendered force holds the press (see the
    module docstring); ``curve`` from :func:`loading_curve`, ``dead_band_n`` at the device."""
    depth, force = curve
    reached = float(depth[-1])

    def residual(f: float) -> float:
        rendered = max(feedback_scale * f - dead_band_n, 0.0)
        return f - float(np.interp(reached - motion_scale * rendered / hand_stiffness_n_m, depth, force))

    top = float(force[-1])
    if residual(top) <= 0.0:  # the rendered force moves nothing (inside the dead band)
        return top
    return float(brentq(residual, 0.0, top, xtol=1e-6))
