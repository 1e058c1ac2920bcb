"""Metrics of contact: in contact, at each action's force maximum, false force out of contact,
with bootstrap 95 % intervals over clips.

Definitions (forces [N, 3] in newtons, rows in time order within one clip; |F| the norm):

- **in contact**: a sample whose label has ``|F| > CONTACT_N`` (0.3 N: 15 times the simulated
  label noise of 0.02 N, below the lightest touch that the F/T sensor resolves on the rig);
- **in-contact RMSE**: the RMSE over the in-contact samples only (a clip spends much of its
  time out of contact, where predicting zero is easy);
- **action**: a contiguous run of in-contact samples of one clip; its **force maximum** is its
  sample of largest label |F|. ``action_peak_rmse_N`` is the RMSE of the prediction at those
  samples (one per action), ``action_peak_magnitude_mae_N`` the mean of
  ``| |F_pred| - |F| |`` there. Unlike the paper's peak metric
  (:func:`~dafoes_ros.learning.evaluation.metrics.peak_rmse`: extrema 150 readings apart,
  which out of contact land on noise), each press counts once, at its peak;
- **false-force rate**: the fraction of out-of-contact samples where the prediction has
  ``|F_pred| > CONTACT_N``: the estimate a haptic device would render as a touch that is not;
- **out-of-contact noise** (:func:`out_of_contact_noise`): the :data:`NOISE_PERCENTILE`-th
  percentile of ``|F_pred|`` over the out-of-contact samples at least :data:`CONTACT_MARGIN`
  samples away from any in-contact one, the estimator's own figure for the haptic feedback's
  dead band (``dead_band_n`` = the feedback's ``scale`` times it). The margin leaves out the
  edges of each contact, where an estimate that lags or leads the label is the contact's own
  force a little late or early, not noise at rest (the haptic benchmark judges those edges on
  their own: :mod:`dafoes_ros.sim.haptic_loop`);

Every figure is a ratio of sums over samples, so it is computed from per-clip sums. The 95 %
intervals are percentile bootstrap intervals over clips (:func:`bootstrap`): the clips are
resampled with replacement (samples of a clip are correlated in time; clips are the
independent units), :data:`RESAMPLES` times with a fixed seed, so a summary is reproducible.
With fewer than two clips there is no interval (None).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.ndimage import binary_dilation

from dafoes_ros.learning.constants import CONTACT_N
from dafoes_ros.learning.evaluation.metrics import AXES

#: Bootstrap resamples of the clips, and the seed of their draws.
RESAMPLES = 1000
SEED = 0
#: Columns of a clip's sums: samples, squared error per axis; the same in contact and at the
#: actions' maxima (with the absolute magnitude error there); out-of-contact samples and false ones.
_N, _SQ, _NC, _SQC, _NP, _SQP, _MAG, _NF, _FF = 0, slice(1, 4), 4, slice(5, 8), 8, slice(9, 12), 12, 13, 14
_COLUMNS = 15
#: Percentile of the out-of-contact |F_pred| that :func:`out_of_contact_noise` reports.
NOISE_PERCENTILE = 99.0
#: Checkpoint key of the figure (an optional extra: no format change).
NOISE_KEY = 'out_of_contact_noise'
#: Samples either side of a contact left out of the out-of-contact noise: 0.1 s at the rig
#: camera's 30 Hz, the tail after a contact that the haptic benchmark counts with the contact
#: (``dafoes_ros.sim.haptic_loop.TAIL_S``).
CONTACT_MARGIN = 3


def in_contact(force: np.ndarray) -> np.ndarray:
    """Mask of the samples whose |F| exceeds :data:`CONTACT_N`."""
    return np.linalg.norm(np.asarray(force, dtype=np.float64), axis=-1) > CONTACT_N


def out_of_contact_samples(target: np.ndarray, margin: int = CONTACT_MARGIN) -> np.ndarray:
    """Mask of the samples of one clip out of contact and more than ``margin`` samples from any
    in-contact one."""
    contact = in_contact(target)
    if margin <= 0:
        return ~contact
    return ~binary_dilation(contact, iterations=margin)


def out_of_contact_noise(clips: Sequence[tuple[np.ndarray, np.ndarray]], percentile: float = NOISE_PERCENTILE,
                         margin: int = CONTACT_MARGIN) -> dict[str, Any]:
    """``{'percentile', 'abs_force_N', 'samples', 'margin_samples'}``: the percentile of |pred| over
    the samples of ``clips`` ``[(pred, target)]`` out of contact by :func:`out_of_contact_samples`
    (``abs_force_N`` None without such samples)."""
    out = [np.asarray(p, dtype=np.float64).reshape(-1, 3)[out_of_contact_samples(t, margin)]
           for p, t in clips]
    magnitude = np.linalg.norm(np.concatenate(out), axis=1) if out else np.zeros(0)
    figure = float(np.percentile(magnitude, percentile)) if len(magnitude) else None
    return {'percentile': percentile, 'abs_force_N': figure, 'samples': len(magnitude),
            'margin_samples': margin}


def actions(target: np.ndarray) -> list[tuple[int, int]]:
    """The ``(start, stop)`` row ranges of the contiguous in-contact runs of one clip."""
    mask = np.concatenate([[False], in_contact(target), [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(mask))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def action_peaks(target: np.ndarray) -> np.ndarray:
    """Row of each action's force maximum (largest label |F| of the run)."""
    norm = np.linalg.norm(np.asarray(target, dtype=np.float64), axis=-1)
    return np.asarray([a + int(np.argmax(norm[a:b])) for a, b in actions(target)], dtype=np.int64)


def clip_sums(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The additive sums of one clip that every figure of the module docstring is a ratio of."""
    p, t = np.asarray(pred, dtype=np.float64), np.asarray(target, dtype=np.float64)
    sq = (p - t) ** 2
    contact = in_contact(t)
    peaks = action_peaks(t)
    out = np.zeros(_COLUMNS)
    out[_N], out[_SQ] = len(t), sq.sum(axis=0)
    out[_NC], out[_SQC] = contact.sum(), sq[contact].sum(axis=0)
    out[_NP], out[_SQP] = len(peaks), sq[peaks].sum(axis=0)
    out[_MAG] = np.abs(np.linalg.norm(p[peaks], axis=1) - np.linalg.norm(t[peaks], axis=1)).sum()
    out[_NF], out[_FF] = (~contact).sum(), (in_contact(p) & ~contact).sum()
    return out


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    num, den = np.asarray(num, dtype=np.float64), np.asarray(den, dtype=np.float64)
    return np.divide(num, den, out=np.full(np.broadcast(num, den).shape, np.nan), where=den > 0)


def _rmse(sq: np.ndarray, n: np.ndarray) -> dict[str, np.ndarray]:
    axes = np.sqrt(_ratio(sq, n[..., None]))
    return {**{a: axes[..., k] for k, a in enumerate(AXES)}, 'overall': np.sqrt(_ratio(sq.sum(-1), 3 * n))}


def figures(sums: np.ndarray) -> dict[str, Any]:
    """The figures from summed clip sums ``[..., 15]`` (arrays over the leading axes; NaN: no sample)."""
    return {
        'rmse_N': _rmse(sums[..., _SQ], sums[..., _N]),
        'in_contact_rmse_N': _rmse(sums[..., _SQC], sums[..., _NC]),
        'action_peak_rmse_N': _rmse(sums[..., _SQP], sums[..., _NP]),
        'action_peak_magnitude_mae_N': _ratio(sums[..., _MAG], sums[..., _NP]),
        'false_force_rate': _ratio(sums[..., _FF], sums[..., _NF]),
        'in_contact_fraction': _ratio(sums[..., _NC], sums[..., _N]),
    }


def _scalars(tree: Any, prefix: str = '') -> dict[str, Any]:
    if isinstance(tree, dict):
        return {k: v for key, sub in tree.items() for k, v in _scalars(sub, f'{prefix}{key}.').items()}
    return {prefix[:-1]: tree}


def clip_draws(n: int, *, resamples: int = RESAMPLES, seed: int = SEED) -> np.ndarray:
    """``[resamples, n]`` indices of ``n`` clips drawn with replacement: the bootstrap's resamples."""
    return np.random.default_rng(seed).integers(0, n, size=(resamples, n))


def interval95(samples: np.ndarray, clips: int) -> list[float] | None:
    """The 95 % percentile interval of a statistic's resampled values (its finite ones), or None
    with fewer than two clips or no finite value."""
    finite = samples[np.isfinite(samples)]
    return [float(v) for v in np.percentile(finite, [2.5, 97.5])] if clips >= 2 and len(finite) else None


def bootstrap(per_clip: np.ndarray, *, resamples: int = RESAMPLES, seed: int = SEED) -> dict[str, Any]:
    """95 % percentile intervals of :func:`figures` over clips resampled with replacement.

    ``per_clip`` is ``[clips, 15]`` (:func:`clip_sums` of each). Returns the same tree as
    :func:`figures` with ``[low, high]`` leaves, or None leaves with fewer than two clips.
    """
    n = len(per_clip)
    values = _scalars(figures(per_clip[clip_draws(n, resamples=resamples, seed=seed)].sum(axis=1)))
    out: dict[str, Any] = {}
    for key, samples in values.items():
        interval = interval95(samples, n)
        node = out
        *parents, leaf = key.split('.')
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = interval
    return out


def contact_metrics(clips: Sequence[tuple[np.ndarray, np.ndarray]], *, resamples: int = RESAMPLES,
                    seed: int = SEED) -> dict[str, Any]:
    """The figures over ``clips`` ``[(pred, target)]`` (pooled samples), their intervals and counts."""
    per_clip = np.stack([clip_sums(p, t) for p, t in clips])
    total = per_clip.sum(axis=0)
    values = {k: ({a: float(x) for a, x in v.items()} if isinstance(v, dict) else float(v))
              for k, v in figures(total).items()}
    return {**values, 'ci95': bootstrap(per_clip, resamples=resamples, seed=seed),
            'in_contact_samples': int(total[_NC]), 'actions': int(total[_NP]),
            'contact_threshold_N': CONTACT_N}
