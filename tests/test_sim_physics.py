"""Validation of the phantom contact model: force against depth, layers, friction, surface sag."""

from __future__ import annotations

import numpy as np
import pytest

from dafoes_ros.sim.physics import (
    ContactSimulator,
    PhantomConfig,
    PhantomGeometry,
    PhantomModel,
    SimError,
    gao_weight,
    surface_sag,
)

DEPTHS = np.linspace(0.0, 7e-3, 141)  # to 2.8 tip radii: the large-deformation branch
STRUCTURES = {
    'E': ('ecoflex_00_30', ''),
    'D': ('dragonskin_20', ''),
    'E+D': ('ecoflex_00_30', 'dragonskin_20'),
    'D+E': ('dragonskin_20', 'ecoflex_00_30'),
}


def model(base: str, top: str = '', *, position: int = 3) -> PhantomModel:
    geometry = PhantomGeometry(top_thickness=0.003 if top else 0.0, position=position)
    return PhantomModel(PhantomConfig(geometry, base, top))


@pytest.mark.parametrize('name', STRUCTURES)
def test_force_grows_strictly_with_depth_in_the_documented_range(name: str) -> None:
    m = model(*STRUCTURES[name])
    forces = np.array([m.normal_force(d) for d in DEPTHS])
    assert forces[0] == 0.0
    assert np.all(np.diff(forces) > 0)
    # docs/simulated_rig.md: 1 mm gives 0.36 N (Ecoflex) to 1.75 N (DragonSkin) with the datasheets' moduli.
    assert 0.25 < m.normal_force(1e-3) < 2.5


def test_stiffer_material_gives_more_force_at_the_same_depth() -> None:
    soft, stiff = model('ecoflex_00_30'), model('dragonskin_20')
    for depth in DEPTHS[1:]:
        ratio = stiff.normal_force(depth) / soft.normal_force(depth)
        assert ratio == pytest.approx(49.0 / 10.0, rel=0.05)  # scales with E: 100 % moduli 49 and 10 psi


def test_double_layer_lies_between_its_materials_and_moves_towards_the_substrate() -> None:
    soft, stiff, layered = (
        model('ecoflex_00_30'),
        model('dragonskin_20'),
        model('ecoflex_00_30', 'dragonskin_20'),
    )
    for depth in (0.2e-3, 1e-3, 2e-3, 5e-3):
        assert soft.normal_force(depth) < layered.normal_force(depth) < stiff.normal_force(depth)
    # shallow: mostly the stiff top layer; deep: more of the soft substrate
    shallow = layered.normal_force(0.1e-3) / stiff.normal_force(0.1e-3)
    deep = layered.normal_force(5e-3) / stiff.normal_force(5e-3)
    assert shallow > deep
    assert gao_weight(1e9, 0.49) == pytest.approx(1.0, abs=1e-6)
    assert gao_weight(0.0, 0.49) == 0.0


def test_depth_for_force_inverts_the_force_law() -> None:
    m = model('dragonskin_20', 'ecoflex_00_30')
    for force in (0.1, 1.0, 4.0):
        assert m.normal_force(m.depth_for_force(force)) == pytest.approx(force, rel=1e-6)


def test_drag_force_is_coulomb_friction_once_sliding() -> None:
    m = model('ecoflex_00_30')
    sim = ContactSimulator(m)
    top = m.config.geometry.top_centre
    depth = 0.8e-3
    start = top + np.array([-0.01, 0.0, -depth])
    sim.step(start)
    stick = []
    for dx in np.arange(1, 201) * 1e-4:  # 20 mm drag along +x
        state = sim.step(start + np.array([dx, 0.0, 0.0]))
        stick.append(not state.sliding)
        normal = state.force[2]
        tangential = np.linalg.norm(state.force[:2])
        assert tangential <= m.friction * normal * (1 + 1e-9)
    assert stick[0] and not stick[-1]
    assert normal == pytest.approx(m.normal_force(depth))
    assert tangential == pytest.approx(m.friction * normal, rel=1e-9)
    assert state.force[0] < 0 and abs(state.force[1]) < 1e-12  # opposes the motion
    # while sticking the tangential force is elastic: it grows with the displacement
    first = ContactSimulator(m)
    first.step(start)
    small = [np.linalg.norm(first.step(start + np.array([dx, 0, 0])).force[:2]) for dx in (1e-5, 2e-5)]
    assert small[1] == pytest.approx(2 * small[0], rel=1e-6)


def test_lifting_off_releases_the_contact() -> None:
    m = model('dragonskin_20')
    sim = ContactSimulator(m)
    top = m.config.geometry.top_centre
    assert sim.step(top + np.array([0, 0, -5e-4])).force[2] > 0
    assert np.all(sim.step(top + np.array([0, 0, 1e-3])).force == 0)
    beside = top + np.array([0.2, 0, -5e-4])  # outside the block's footprint
    assert np.all(sim.step(beside).force == 0)


def test_positions_are_one_centimetre_apart() -> None:
    centres = [model('ecoflex_00_30', position=k).config.geometry.top_centre for k in range(1, 6)]
    assert np.allclose(np.diff(np.array(centres)[:, 0]), 0.01)


def test_surface_sag_is_continuous_and_decays() -> None:
    a, depth = 1e-3, 4e-4
    r = np.linspace(0.0, 10 * a, 1001)
    sag = surface_sag(r, depth, a)
    assert sag[0] == pytest.approx(depth)
    assert np.all(np.diff(sag) < 0)
    assert surface_sag(np.array([a * (1 - 1e-9), a * (1 + 1e-9)]), depth, a) == pytest.approx([depth / 2] * 2)


def test_invalid_phantoms_are_refused_with_the_field_named() -> None:
    with pytest.raises(SimError, match='position'):
        PhantomConfig(PhantomGeometry(position=6))
    with pytest.raises(SimError, match='top_thickness'):
        PhantomConfig(PhantomGeometry(top_thickness=0.0), top_material='dragonskin_20')
    with pytest.raises(SimError, match='unknown material'):
        PhantomConfig(base_material='jelly')
