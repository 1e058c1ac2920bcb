"""The static ceiling of force feedback: the closed form of a linear contact, the dead band, the curve."""

from __future__ import annotations

import numpy as np
import pytest

from dafoes_ros.sim.feedback_ceiling import equilibrium_peak, loading_curve


def _truth(depth_mm: list[float], stiffness_n_per_mm: float = 0.6) -> np.ndarray:
    """Truth rows (stamp, depth, fx, fy, fz) of a linear contact along z."""
    d = np.asarray(depth_mm) * 1e-3
    rows = np.zeros((len(d), 5))
    rows[:, 0] = np.arange(len(d)) * 5_000_000
    rows[:, 1] = d
    rows[:, 4] = stiffness_n_per_mm * np.maximum(d, 0.0) * 1e3
    return rows


def test_a_linear_contact_gives_the_closed_form_equilibrium() -> None:
    curve = loading_curve(_truth([0, 0.5, 1.0, 1.5, 2.0, 1.0, 0.0]))
    k, hand, motion, scale, band = 600.0, 800.0, 0.5, 0.3, 0.02  # N/m, N/m, -, -, N
    # F = k (d0 - motion (scale F - band) / hand), so
    # F = k (d0 + motion band / hand) / (1 + k motion scale / hand)
    expected = k * (2e-3 + motion * band / hand) / (1 + k * motion * scale / hand)
    peak = equilibrium_peak(curve, hand_stiffness_n_m=hand, motion_scale=motion, feedback_scale=scale,
                            dead_band_n=band)
    assert peak == pytest.approx(expected, rel=1e-5)
    assert 1 - peak / 1.2 == pytest.approx(0.1, abs=0.01)  # about 10 % lower than 1.2 N
    # the loop gain: a grip 4 times stiffer needs a scale 4 times larger for the same equilibrium
    stiffer = equilibrium_peak(curve, hand_stiffness_n_m=4 * hand, motion_scale=motion,
                               feedback_scale=4 * scale, dead_band_n=4 * band)
    assert stiffer == pytest.approx(peak, rel=1e-5)


def test_a_force_inside_the_dead_band_moves_nothing() -> None:
    curve = loading_curve(_truth([0, 1.0, 2.0]))
    assert equilibrium_peak(curve, hand_stiffness_n_m=800.0, motion_scale=0.5, feedback_scale=0.3,
                            dead_band_n=0.5) == pytest.approx(1.2)


def test_the_curve_is_the_press_that_reaches_the_peak_from_its_onset() -> None:
    # a light press (1 mm), out, then the largest (3 mm): the curve starts at the second onset
    depth, force = loading_curve(_truth([0, 1.0, 0.0, -0.5, 0.5, 3.0, 2.0]))
    assert depth.tolist() == pytest.approx([0.0, 0.5e-3, 3e-3])
    assert force.tolist() == pytest.approx([0.0, 0.3, 1.8])
    with pytest.raises(ValueError, match='no contact'):
        loading_curve(_truth([0, -1.0, 0.0]))
