"""The haptic loop closed on the simulated rig: estimator -> bridge -> simulated Touch X -> the hand."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dafoes_ros.cli.main import main
from dafoes_ros.cli.sim import summary_lines
from dafoes_ros.core.haptic_feedback import HapticFeedbackConfig
from dafoes_ros.devices.touch_x.hand import HandConfig, OperatorHand
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.force_estimator import ForceEstimatorConfig
from dafoes_ros.nodes.touch_x_sim import TouchXSimConfig
from dafoes_ros.sim.delays import LoopDelays
from dafoes_ros.sim.haptic_loop import (
    MAX_FAST_REVERSALS,
    OUT_OF_CONTACT_N,
    count_fast_reversals,
    count_reversals,
    depth_spring_checkpoint,
    hf_fraction,
    loop_metrics,
    rendered_arrays,
)
from dafoes_ros.sim.physics import PhantomModel
from dafoes_ros.sim.rig import Clip, FeedbackOptions, estimator_parameters, simulate_clip
from dafoes_ros.sim.scene import scene_from_dict
from dafoes_ros.sim.viscoelastic import prony

#: One 3 N palpation near the start pose; a tiny, slow camera (the FC model takes no image).
SCENE_DICT = {
    'phantom': {'positions': [3]},
    'operator': {
        'duration_s': 4.0,
        'actions': ['palpate'],
        'target': 'force',
        'clutch_mm': 0.0,
        'press_speed_mm_s': [10.5, 10.5],
        'hover_mm': [5.0, 5.0],
        'force_n': [3.0, 3.0],
        'dwell_s': [0.3, 0.3],
        'speed_mm_s': 30.0,
        'area_mm': [8.0, 8.0],
        'approach_deg': [0.0, 5.0],
    },
    'camera': {'width': 32, 'height': 24, 'fps': 10.0},
    'seed': 5,
}
SCENE = scene_from_dict(SCENE_DICT)
#: A relaxed grip: soft, light and little damped (the default is a firm one).
RELAXED = HandConfig(enabled=True, mass_kg=0.25, stiffness_n_m=300.0, damping_n_s_m=6.0)
FEEDBACK = HapticFeedbackConfig()


def _surface_z() -> float:
    placement = SCENE.phantom.placement(SCENE.seed)  # the clip's (index 0) placement
    return float(PhantomModel(SCENE.phantom.config(3, placement)).config.geometry.top_centre[2])


@pytest.fixture(scope='module')
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('feedback')


@pytest.fixture(scope='module')
def spring(work: Path) -> Path:
    """An FC checkpoint estimating the contact as 3 N/mm of tip depth (a well-trained stand-in)."""
    return depth_spring_checkpoint(work / 'spring.pt', _surface_z())


@pytest.fixture(scope='module')
def without(work: Path) -> Clip:
    return simulate_clip(SCENE, 0, work / 'without', name='clip')


@pytest.fixture(scope='module')
def with_feedback(work: Path, spring: Path) -> Clip:
    return simulate_clip(SCENE, 0, work / 'with', name='clip', feedback=FeedbackOptions(spring))


def _metrics(clip: Clip):  # type: ignore[no-untyped-def]
    assert clip.feedback is not None
    return loop_metrics(clip.plant.truth, *rendered_arrays(clip.feedback.rendered))


def test_feedback_lowers_the_peak_contact_force_on_the_same_script(
    without: Clip, with_feedback: Clip
) -> None:
    assert with_feedback.script.actions == without.script.actions  # same seed, same plan
    assert with_feedback.faults() == {} and without.faults() == {}
    peak_without = loop_metrics(without.plant.truth, np.zeros(0), np.zeros((0, 3))).peak_contact_n
    metrics = _metrics(with_feedback)
    # the script plans a 3 N (relaxed) press; the viscoelastic press peaks above, below 3 N / g_inf
    assert 3.15 < peak_without < 3.0 / prony(SCENE.phantom.base_material).g_inf
    assert metrics.peak_contact_n < 0.8 * peak_without
    assert len(metrics.contacts) == 1 and metrics.latency_s_max is not None
    assert metrics.latency_s_max < 0.05
    # the hand was pushed back (device y is up) by the force it felt, and only while it felt one
    assert with_feedback.feedback is not None
    rendered = with_feedback.feedback.rendered
    assert max(s.deflection[1] for s in rendered) > 1e-4
    first = next(i for i, s in enumerate(rendered) if any(s.force))
    assert all(s.deflection == (0.0, 0.0, 0.0) for s in rendered[:first])


def test_a_feedback_session_records_the_estimate_and_the_feedback(with_feedback: Clip) -> None:
    recorded = with_feedback.recorded
    assert recorded[topics.RIG_STATE] == 800  # 200 Hz x 4 s
    # the last state may still be on its way to the estimator (the modelled DDS delay)
    assert recorded[topics.RIG_STATE] - 1 <= recorded[topics.FORCE_ESTIMATED] <= 800
    assert recorded[topics.HAPTIC_FEEDBACK] >= recorded[topics.FORCE_ESTIMATED] - 1
    assert with_feedback.feedback is not None
    assert with_feedback.feedback.estimator_counts['estimates'] == recorded[topics.FORCE_ESTIMATED]
    assert len(with_feedback.feedback.estimated) == recorded[topics.FORCE_ESTIMATED]


def test_both_grips_are_stable_with_passivity_control_and_the_relaxed_one_rings_without(
    with_feedback: Clip, work: Path, spring: Path
) -> None:
    firm = _metrics(with_feedback)
    assert firm.stable and firm.max_fast_reversals <= MAX_FAST_REVERSALS
    assert firm.breaks == 0  # the tip never bounced off
    raw = FeedbackOptions(spring, hand=RELAXED, passivity=False)
    ringing = _metrics(simulate_clip(SCENE, 0, work / 'relaxed_raw', name='clip', feedback=raw))
    # the criterion can fail: soft and little damped, the hand and the stiff phantom ring at ~8 Hz
    assert not ringing.stable and ringing.max_fast_reversals > MAX_FAST_REVERSALS
    assert ringing.hf_fraction_max > 2 * firm.hf_fraction_max
    calmed = _metrics(
        simulate_clip(SCENE, 0, work / 'relaxed', name='clip', feedback=FeedbackOptions(spring, hand=RELAXED))
    )
    # the relaxed grip that rings without it is stable with it, by the same criterion
    assert calmed.stable and calmed.max_fast_reversals <= MAX_FAST_REVERSALS
    assert len(calmed.contacts) == 1 and calmed.breaks == 0
    assert calmed.hf_fraction_max < 0.5 * ringing.hf_fraction_max
    assert calmed.out_of_contact_max_n <= OUT_OF_CONTACT_N


def test_the_rendered_force_never_exceeds_the_clamp(work: Path) -> None:
    stiff = depth_spring_checkpoint(work / 'stiff.pt', _surface_z(), stiffness_n_per_mm=30.0)
    options = FeedbackOptions(stiff, estimator_parameters={'feedback.scale': 1.0})
    clip = simulate_clip(SCENE, 0, work / 'clamped', name='clip', feedback=options)
    assert clip.feedback is not None
    assert clip.feedback.feedback_counts['clamped'] > 0  # the estimate asked for more than the clamp
    _, forces = rendered_arrays(clip.feedback.rendered)
    magnitude = np.linalg.norm(forces, axis=1)
    assert magnitude.max() <= FEEDBACK.max_force_n + 1e-9
    assert magnitude.max() > 0.9 * FEEDBACK.max_force_n


def test_the_rendered_force_falls_to_zero_when_the_estimates_stop(
    with_feedback: Clip, work: Path, spring: Path
) -> None:
    [contact] = _metrics(with_feedback).contacts
    cut_s = (contact.onset_ns - with_feedback.plant.truth[0][0]) * 1e-9 + 0.15  # in mid-press
    clip = simulate_clip(
        SCENE, 0, work / 'cut', name='clip', feedback=FeedbackOptions(spring, estimates_until_s=cut_s)
    )
    assert clip.feedback is not None and clip.feedback.cut_ns is not None
    cut = clip.feedback.cut_ns
    stamps, forces = rendered_arrays(clip.feedback.rendered)
    magnitude = np.linalg.norm(forces, axis=1)
    assert magnitude[np.searchsorted(stamps, cut) - 1] > 0.1  # a force was felt when the estimates stopped
    # the last estimate is at most one state (5 ms) before the cut; the watchdog runs every
    # watchdog_period_s; the device renders on its next 1 ms step
    cfg = ForceEstimatorConfig()
    bound_ns = round((FEEDBACK.stale_timeout_s + cfg.watchdog_period_s + 0.005 + 0.001) * 1e9)
    after = stamps >= cut + bound_ns
    assert magnitude[after].max() == 0.0
    zero_at = stamps[np.flatnonzero((stamps >= cut) & (magnitude == 0.0))[0]]
    assert zero_at - cut > round(FEEDBACK.stale_timeout_s * 1e9) - 5_000_000  # not before it is stale
    # the operator still presses then: the zero is the watchdog's, not the end of the contact
    truth = np.array([row[0] for row in clip.plant.truth])
    depth = np.array([row[1] for row in clip.plant.truth])
    assert depth[np.searchsorted(truth, cut + bound_ns)] > 0


def test_feedback_sessions_are_deterministic(with_feedback: Clip, work: Path, spring: Path) -> None:
    again = simulate_clip(SCENE, 0, work / 'again', name='clip', feedback=FeedbackOptions(spring))
    assert again.plant.truth == with_feedback.plant.truth
    assert again.feedback is not None and with_feedback.feedback is not None
    assert again.feedback.rendered == with_feedback.feedback.rendered


def test_the_estimator_encodes_inline_when_it_can() -> None:
    params = estimator_parameters(FeedbackOptions(Path('x.pt')))
    declared = {f.name for f in dataclasses.fields(ForceEstimatorConfig)}
    assert ('encoder' in params) == ('encoder' in declared)
    assert params.get('encoder', 'inline') == 'inline'
    assert params['feedback_enabled'] is True and params['checkpoint'] == 'x.pt'


def test_the_hand_model_is_off_by_default_and_yields_like_a_spring() -> None:
    assert TouchXSimConfig().hand.enabled is False
    hand = OperatorHand(HandConfig(enabled=True))
    assert hand.advance(1.0, (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)  # no force: on the intent
    for _ in range(3000):
        hand.advance(0.001, (0.0, 0.8, 0.0))
    assert hand.deflection[1] == pytest.approx(0.8 / hand.config.stiffness_n_m, rel=1e-3)
    assert hand.deflection[0] == hand.deflection[2] == 0.0
    with pytest.raises(ParameterError, match='stiffness_n_m'):
        HandConfig(stiffness_n_m=0.0)


def test_reversals_and_the_high_frequency_fraction() -> None:
    press = np.concatenate([np.linspace(0, 0.5, 100), np.full(300, 0.5), np.linspace(0.5, 0, 100)])
    assert count_reversals(press) == 1
    assert count_reversals(press + 0.02 * np.sin(np.arange(500))) == 1  # below the hysteresis
    ringing = press.copy()
    ringing[100:400] += 0.1 * np.sin(2 * np.pi * 8 * np.arange(300) / 1000)  # 8 Hz while holding
    assert count_reversals(ringing) == 1 + 2 * 2  # 2.4 cycles: four more reversals
    assert count_fast_reversals(ringing, 1000.0) > MAX_FAST_REVERSALS
    wobble = np.concatenate([np.linspace(0, 0.5, 100), np.full(500, 0.5), np.linspace(0.5, 0, 100)])
    wobble[100:600] += 0.1 * np.sin(2 * np.pi * 2 * np.arange(500) / 1000)  # one 2 Hz cycle: slow
    assert count_reversals(wobble) > 1 and count_fast_reversals(wobble, 1000.0) == 0
    assert hf_fraction(ringing, 1000.0) > 2 * hf_fraction(press, 1000.0)


def _estimate_lag_s(clip: Clip) -> float:
    """How late the logged estimates follow the depth spring on the true depth (s, 1 ms steps)."""
    assert clip.feedback is not None
    truth, estimated = clip.truth_array(), np.array(clip.feedback.estimated)
    spring = -3000.0 * np.maximum(truth[:, 1], 0.0)  # the stand-in's fz: 3 N/mm of depth
    shifts = np.arange(0, 60) * 1_000_000
    errors = [np.mean((np.interp(estimated[:, 0] - d, truth[:, 0], spring) - estimated[:, 3]) ** 2)
              for d in shifts]
    return float(shifts[int(np.argmin(errors))]) * 1e-9


def test_the_modelled_dds_delay_makes_the_estimate_lag_the_truth(
    with_feedback: Clip, work: Path, spring: Path
) -> None:
    options = FeedbackOptions(spring, delays=LoopDelays(dds_ms=21.0))
    later = simulate_clip(SCENE, 0, work / 'dds', name='clip', feedback=options)
    base = _estimate_lag_s(with_feedback)  # the default 1 ms hop, and the state's own path
    assert base >= LoopDelays().dds_ms * 1e-3
    assert _estimate_lag_s(later) - base == pytest.approx(0.020, abs=0.002)


def test_dafoes_sim_feedback_prints_and_writes_the_figures(
    work: Path, spring: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = work / 'scene.yaml'
    scene.write_text(yaml.safe_dump(SCENE_DICT))
    out = work / 'cli'
    argv = ['sim', '--scene', str(scene), '--out', str(out), '--feedback', '--checkpoint', str(spring),
            '--no-convert', '--encoder-latency-ms', '30', '--dds-latency-ms', '2']  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    [entry] = json.loads((out / 'feedback_summary.json').read_text())['sessions']
    peak = entry['peak_contact_n']
    assert peak['with_feedback'] < 0.8 * peak['without_feedback']
    assert entry['stability']['stable'] and entry['latency_s']['max'] < 0.05
    assert f'peak contact force {peak["with_feedback"]:.3f} N with feedback' in text
    assert (out / 'baseline' / entry['clip']).is_dir()
    rendered = np.loadtxt(entry['rendered_csv'], delimiter=',', skiprows=1)
    assert rendered.shape == (4000, 7)  # 1 kHz x 4 s: stamp, force, deflection
    figure = out / f'feedback_{entry["clip"]}.png'
    assert entry['figure'] == str(figure) and figure.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert figure.stat().st_size > 20_000  # three traces and the shaded contact, not an empty canvas
    assert entry['delays_ms'] == {**dataclasses.asdict(LoopDelays()), 'encoder_ms': 30.0, 'dds_ms': 2.0}
    assert entry['estimator']['parameters']['encoder_latency_ms'] == 30.0
    assert main(['sim', '--out', str(work / 'none'), '--feedback']) != 0  # no checkpoint


def test_the_summary_says_why_the_feedback_was_zero() -> None:
    entry = {'peak_contact_n': {'with_feedback': 1.2, 'without_feedback': 1.2},
             'latency_s': {'mean': None, 'max': None, 'felt_before_onset': 0}, 'contacts': [],
             'stability': {'max_fast_reversals': 0, 'max_reversals': 0, 'stable': True,
                           'hf_fraction_max': 0.0},
             'estimator': {'counts': {'estimates': 900}, 'feedback_counts': {'rendered': 900}}}
    assert 'feedback zero' not in summary_lines(entry)
    entry['estimator'] = {'counts': {'estimates': 900, 'window_stretched': 850},
                          'feedback_counts': {'outside': 870, 'rendered': 30}}
    text = summary_lines(entry)
    assert 'feedback zero for 870 of 900 estimates: outside what the model learnt' in text
    assert '(850 estimates with a stretched frame window: frames superseded' in text
