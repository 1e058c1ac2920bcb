"""Contact metrics on hand-made predictions with known answers, and the bootstrap over clips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dafoes_ros.learning.data.label_frame import express_labels
from dafoes_ros.learning.evaluation import ClipPredictions
from dafoes_ros.learning.evaluation.baselines import baselines, state_only_baselines
from dafoes_ros.learning.evaluation.contact import (
    CONTACT_MARGIN,
    CONTACT_N,
    action_peaks,
    actions,
    contact_metrics,
    in_contact,
    out_of_contact_noise,
    out_of_contact_samples,
)


def _clip() -> tuple[np.ndarray, np.ndarray]:
    """10 samples along z: out of contact, a press peaking at 2 N, out, a press peaking at 1 N."""
    fz = np.array([0.0, 0.1, 1.0, 2.0, 1.5, 0.2, 0.0, 0.5, 1.0, 0.4])
    target = np.zeros((10, 3))
    target[:, 2] = fz
    pred = target.copy()
    pred[3, 2] = 1.0  # the first press's maximum underestimated by 1 N
    pred[8, 2] = 1.5  # the second's overestimated by 0.5 N
    pred[0, 0] = 0.4  # a false touch out of contact (0.4 N along x)
    pred[6, 1] = 0.2  # an error out of contact, below the threshold
    return pred, target


def test_actions_and_their_maxima() -> None:
    _, target = _clip()
    assert actions(target) == [(2, 5), (7, 10)]
    assert action_peaks(target).tolist() == [3, 8]
    assert actions(np.zeros((5, 3))) == []
    assert actions(np.full((4, 3), 1.0)) == [(0, 4)]  # in contact from the first to the last sample


def test_in_contact_action_peak_and_false_force_rate() -> None:
    pred, target = _clip()
    got = contact_metrics([(pred, target)])
    # in contact: rows 2, 3, 4, 7, 8, 9 (|F| > 0.3 N); errors there: 1.0 and 0.5 along z
    assert got['in_contact_samples'] == 6
    assert got['in_contact_rmse_N']['z'] == pytest.approx(math.sqrt((1.0 + 0.25) / 6))
    assert got['in_contact_rmse_N']['x'] == 0.0
    assert got['in_contact_rmse_N']['overall'] == pytest.approx(math.sqrt(1.25 / 18))
    assert got['actions'] == 2
    assert got['action_peak_rmse_N']['z'] == pytest.approx(math.sqrt((1.0 + 0.25) / 2))
    assert got['action_peak_magnitude_mae_N'] == pytest.approx(0.75)
    # out of contact: rows 0, 1, 5, 6; only row 0's 0.4 N exceeds the threshold
    assert got['false_force_rate'] == pytest.approx(1 / 4)
    assert got['in_contact_fraction'] == pytest.approx(0.6)
    assert got['contact_threshold_N'] == CONTACT_N
    assert got['ci95']['in_contact_rmse_N']['z'] is None  # one clip: no interval over clips


def test_metrics_pool_clips_by_sample_not_by_clip() -> None:
    pred, target = _clip()
    quiet = (np.zeros((30, 3)), np.zeros((30, 3)))  # a clip without contact and without error
    got = contact_metrics([(pred, target), quiet])
    assert got['in_contact_rmse_N']['z'] == pytest.approx(math.sqrt(1.25 / 6))  # unchanged by the quiet clip
    assert got['false_force_rate'] == pytest.approx(1 / 34)
    assert math.isnan(contact_metrics([quiet])['in_contact_rmse_N']['z'])


def test_bootstrap_interval_over_clips_holds_the_truth_and_is_seeded() -> None:
    rng = np.random.default_rng(3)
    true_rmse = 0.5
    clips = []
    for _ in range(40):
        target = np.zeros((200, 3))
        target[50:150, 2] = np.hanning(100) * 3.0 + 0.5  # one press per clip, always above the threshold
        pred = target + rng.normal(0.0, true_rmse, target.shape) * (np.arange(200) >= 50)[:, None] \
            * (np.arange(200) < 150)[:, None]
        clips.append((pred, target))
    got = contact_metrics(clips)
    low, high = got['ci95']['in_contact_rmse_N']['overall']
    assert low < true_rmse < high
    assert low < got['in_contact_rmse_N']['overall'] < high
    assert high - low < 0.1  # 40 clips of 100 in-contact samples: a tight interval
    assert contact_metrics(clips)['ci95'] == got['ci95']  # same seed, same interval
    other = contact_metrics(clips, seed=1)['ci95']['in_contact_rmse_N']['overall']
    assert other != [low, high]
    # resampling clips, not samples: one clip far worse than the others widens the interval
    bad = [(t + 5.0 * (p - t), t) if i == 0 else (p, t) for i, (p, t) in enumerate(clips)]
    wide = contact_metrics(bad)['ci95']['in_contact_rmse_N']['overall']
    assert wide[1] - wide[0] > 2 * (high - low)


def test_baselines_per_source_and_the_benchmark_hook(tmp_path: Path) -> None:
    pred, target = _clip()
    clips = [ClipPredictions('rig', 'a', np.arange(10), target, pred[None]),
             ClipPredictions('psm', 'b', np.arange(10), 2 * target, pred[None])]
    got = baselines(clips, {'force_mean': [0.0, 0.0, 0.5]})
    assert set(got) == {'rig', 'psm'}  # never pooled across sources
    contact = in_contact(target)
    zero = got['rig']['zero']
    assert zero['in_contact_rmse_N']['z'] == pytest.approx(math.sqrt(np.mean(target[contact, 2] ** 2)))
    assert zero['false_force_rate'] == 0.0
    # the mean (0.5 N along z) is itself above the threshold: a false touch at every sample out of contact
    assert got['rig']['training_mean']['false_force_rate'] == 1.0
    assert got['psm']['zero']['action_peak_rmse_N']['z'] == pytest.approx(math.sqrt((16 + 4) / 2))

    scenes = tmp_path / 'bench' / 'dafoes' / 'scenes'
    scenes.mkdir(parents=True)
    assert state_only_baselines(scenes, 'dafoes') == {}
    (tmp_path / 'bench' / 'benchmark.yaml').write_text(
        'size: cpu\nbaselines:\n  dafoes:\n'
        '    ridge: {in_contact_rmse_N: 0.41}\n    knn: {in_contact_rmse_N: 0.3}\n')
    assert state_only_baselines(scenes, 'dafoes') == {'ridge': {'in_contact_rmse_N': 0.41},
                                                       'knn': {'in_contact_rmse_N': 0.3}}
    assert state_only_baselines(scenes, 'dvrk') == {}


def test_a_label_changes_frame_with_the_tool_orientation() -> None:
    states = np.zeros((2, 54))
    states[:, 9:13] = Rotation.from_euler('z', [[90], [180]], degrees=True).as_quat()
    tool = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    base = express_labels(tool, states, 'tool', 'base')
    np.testing.assert_allclose(base, [[0.0, 1.0, 0.0], [0.0, -2.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(express_labels(base, states, 'base', 'tool'), tool, atol=1e-12)
    np.testing.assert_array_equal(express_labels(tool, states, 'tool', 'tool'), tool)
    with pytest.raises(ValueError, match='label frames'):
        express_labels(tool, states, 'tip', 'base')


def test_out_of_contact_noise_is_the_percentile_of_the_estimate_where_the_label_is_out() -> None:
    pred, target = _clip()
    noise = out_of_contact_noise([(pred, target)], percentile=100.0, margin=0)
    assert noise['samples'] == 4  # rows 0, 1, 5, 6 are at or below CONTACT_N
    assert noise['abs_force_N'] == pytest.approx(0.4)  # the false touch, the largest out of contact
    median = out_of_contact_noise([(pred, target)], percentile=50.0, margin=0)['abs_force_N']
    assert median == pytest.approx(0.2)  # of 0.1, 0.2, 0.2, 0.4
    pressed = np.full((3, 3), 1.0)
    assert out_of_contact_noise([(pressed, pressed)]) == {
        'percentile': 99.0, 'abs_force_N': None, 'samples': 0, 'margin_samples': CONTACT_MARGIN}


def test_out_of_contact_noise_leaves_out_the_edges_of_each_contact_clip_by_clip() -> None:
    pred, target = _clip()  # contacts at rows 2-4 and 7-9
    assert out_of_contact_samples(target, 1).tolist() == [True] + [False] * 9
    assert out_of_contact_samples(target, 0).tolist() == [True, True, False, False, False, True, True,
                                                          False, False, False]
    quiet = np.zeros((10, 3))
    assert out_of_contact_samples(quiet, 3).all()  # no contact: every sample is out
    lagging = pred.copy()
    lagging[5, 2] = 0.9  # the first press's force, one sample late
    noise = out_of_contact_noise([(lagging, target)], percentile=100.0, margin=1)
    assert noise['samples'] == 1 and noise['abs_force_N'] == pytest.approx(0.4)
    unmasked = out_of_contact_noise([(lagging, target)], percentile=100.0, margin=0)
    assert unmasked['abs_force_N'] == pytest.approx(0.9)
    # clips are masked one by one: a contact at the end of one clip does not reach into the next
    two = out_of_contact_noise([(pred, target), (quiet, quiet)], percentile=100.0, margin=1)
    assert two['samples'] == 11
