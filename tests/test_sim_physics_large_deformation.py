"""The phantom's moduli and large-deformation indentation, checked against independent numbers.

Independent numbers: Smooth-On's datasheet figures (100 % moduli of 10 and 49 psi), the analytic
Hertz force of a sphere (small depths), and Dimitriadis et al. (2002)'s bonded-layer coefficients
recomputed from their general formula in Poisson's ratio.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dafoes_ros.sim.physics import (
    MATERIALS,
    PSI,
    PhantomConfig,
    PhantomGeometry,
    PhantomModel,
    indentation_shape,
    thickness_correction,
)

RADIUS = 0.0025


def model(base: str, top: str = '', *, base_thickness: float = 0.013) -> PhantomModel:
    geometry = PhantomGeometry(base_thickness=base_thickness, top_thickness=0.003 if top else 0.0)
    return PhantomModel(PhantomConfig(geometry, base, top, tip_radius=RADIUS))


def hertz(material: str, depth: float) -> float:
    """The analytic Hertz force of a rigid sphere on an elastic half-space."""
    m = MATERIALS[material]
    e_star = m.youngs_modulus_pa / (1.0 - m.poisson**2)
    return 4.0 / 3.0 * e_star * math.sqrt(RADIUS) * depth**1.5


def test_moduli_follow_the_datasheets_through_the_neo_hookean_conversion() -> None:
    for name, modulus_100_psi in (('ecoflex_00_30', 10.0), ('dragonskin_20', 49.0)):
        s100 = modulus_100_psi * PSI
        lam = 2.0  # 100 % strain
        mu = s100 / (lam - lam**-2)  # uniaxial neo-Hookean nominal stress
        assert MATERIALS[name].youngs_modulus_pa == pytest.approx(3.0 * mu, rel=1e-12)
    # inside the small-strain moduli reported in the literature, far below the tensile strengths
    assert 0.05e6 < MATERIALS['ecoflex_00_30'].youngs_modulus_pa < 0.13e6 < 200 * PSI
    assert 0.3e6 < MATERIALS['dragonskin_20'].youngs_modulus_pa < 0.6e6 < 550 * PSI


@pytest.mark.parametrize('material', sorted(MATERIALS))
def test_small_depths_are_hertz(material: str) -> None:
    half_space = model(material, base_thickness=10.0)  # a 10 m block: no thickness effect
    for depth in (1e-6, 1e-5, 2.5e-5):
        assert half_space.normal_force(depth) == pytest.approx(hertz(material, depth), rel=0.02)
    # the 13 mm block adds Dimitriadis' first-order term 1.133 sqrt(R d) / h
    block = model(material)
    depth = 1e-5
    chi = math.sqrt(RADIUS * depth) / 0.013
    assert block.normal_force(depth) / hertz(material, depth) == pytest.approx(1 + 1.133 * chi, rel=0.01)


def test_thickness_correction_has_dimitriadis_bonded_coefficients() -> None:
    # Dimitriadis et al. (2002), bonded sample: alpha0, beta0 as functions of nu, then the series
    nu = 0.5
    alpha = -(1.2876 - 1.4678 * nu + 1.3442 * nu**2) / (1.0 - nu)
    beta = (0.6387 - 1.0277 * nu + 1.5164 * nu**2) / (1.0 - nu)
    pi = math.pi
    c1 = -2.0 * alpha / pi
    c2 = 4.0 * alpha**2 / pi**2
    c3 = -8.0 / pi**3 * (alpha**3 + 4.0 * pi**2 * beta / 15.0)
    c4 = 16.0 * alpha / pi**4 * (alpha**3 + 3.0 * pi**2 * beta / 5.0)
    for chi in (0.02, 0.1, 0.2, 0.3):
        # the chi^4 term's sign differs between the paper's general and numeric forms; its size does not
        series = 1.0 + c1 * chi + c2 * chi**2 + c3 * chi**3 + abs(c4) * chi**4
        assert thickness_correction(chi) == pytest.approx(series, rel=1e-3)
    # and the model applies it: block over half-space at the same depth
    for depth in (0.5e-3, 2e-3, 5e-3):
        chi = math.sqrt(RADIUS * depth) / 0.013
        ratio = model('ecoflex_00_30').normal_force(depth) / model(
            'ecoflex_00_30', base_thickness=1e3
        ).normal_force(depth)
        assert ratio == pytest.approx(thickness_correction(chi), rel=1e-3)


def test_the_large_deformation_branch_is_smooth_and_monotone() -> None:
    x = np.linspace(1e-4, 3.2, 3201)
    f = np.array([indentation_shape(v) for v in x])
    slope = np.gradient(f, x)
    curvature = np.gradient(slope, x)
    assert np.all(np.diff(f) > 0)
    assert np.all(slope > 0)
    at = np.searchsorted(x, 1.0)
    # value, slope and curvature continuous where the sphere is buried (x = d / R = 1)
    eps = 1e-6
    left, right = indentation_shape(1 - eps), indentation_shape(1 + eps)
    assert right == pytest.approx(left, abs=1e-5)
    assert slope[at + 2] == pytest.approx(slope[at - 2], rel=1e-2)
    assert curvature[at + 5] == pytest.approx(curvature[at - 5], rel=0.05)
    # softer than Hertz (neo-Hookean); local exponent d ln F / d ln d from Hertz's 1.5 down to about
    # 1.3 at x = 1, then rising again past x = 2 towards the deep regime's 2
    assert np.all(f <= 4.0 / 3.0 * x**1.5 + 1e-12)
    exponent = x * slope / f
    assert exponent[10] == pytest.approx(1.5, abs=0.01)
    assert np.all((exponent[500:-2] > 1.2) & (exponent[500:-2] < 1.5))
    assert np.all(np.diff(exponent[2100:-2]) > 0)
    assert indentation_shape(1e3) / indentation_shape(5e2) == pytest.approx(4.0, rel=0.02)


def test_depths_at_the_paper_forces_are_millimetres() -> None:
    eco, ds = model('ecoflex_00_30'), model('dragonskin_20')
    assert 3.5e-3 < eco.depth_for_force(4.0) < 5.5e-3  # several mm, within the model's validity
    assert 2.0e-3 < eco.depth_for_force(2.0) < 4.0e-3
    assert 1.2e-3 < ds.depth_for_force(4.0) < 2.5e-3
    assert eco.depth_for_force(7.0) < 3.2 * RADIUS  # the scene's largest force stays in range


@pytest.mark.parametrize('force', [0.8, 2.0, 4.0, 7.0])
def test_double_layers_lie_between_their_two_materials(force: float) -> None:
    soft, stiff = model('ecoflex_00_30').depth_for_force(force), model('dragonskin_20').depth_for_force(force)
    for base, top in (('ecoflex_00_30', 'dragonskin_20'), ('dragonskin_20', 'ecoflex_00_30')):
        depth = model(base, top).depth_for_force(force)
        assert stiff < depth < soft
