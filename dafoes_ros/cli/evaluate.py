"""``dafoes evaluate CHECKPOINT --out DIR [--config EXPERIMENT.yaml] [--source PATH [--format FORMAT] ...]``.

Writes ``summary.json`` (per dataset and clip: RMSE per axis and overall, mean relative error,
the paper's peak RMSE, mean and std over passes; the in-contact RMSE, the error at each action's
force maximum and the false-force rate out of contact, with bootstrap 95 % intervals over clips
(:mod:`dafoes_ros.learning.evaluation.contact`); the label frame of each dataset; beside them the
baselines: no force, the training mean force, and the benchmark's state-only baselines when its
``benchmark.yaml`` has them (:mod:`dafoes_ros.learning.evaluation.baselines`); per dataset how
far its samples lie outside the training data, warned when far (:mod:`dafoes_ros.learning.inference.ood`;
the predictions are clamped as the live estimator clamps them, ``clamp``); the out-of-contact
noise, the 99th percentile of |F_pred| where the label is out of contact (0.1 s from any
contact), and the haptic feedback's dead band it sets at the default scale
(``out_of_contact_noise``; ``--store-dead-band`` also writes the figure into the checkpoint,
where ``force_estimator`` takes its dead band from); the inference rate), ``predictions.csv``
and one force-evolution PNG per clip.

The clips are split as in training (the config's data section, ``--held-out`` replacing its
held-out clips); ``--split`` picks which part is evaluated, ``all`` for every clip (e.g. a
dataset of one clip per source, whose test part is empty under the random split).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dafoes_ros.cli.options import (
    DEVICE_HELP,
    add_backend_arguments,
    add_renamed,
    add_source_arguments,
    claim_out,
    sources_from_args,
)
from dafoes_ros.errors import ModelError
from dafoes_ros.learning.constants import PEAK_DISTANCE

if TYPE_CHECKING:
    from torch.utils.data import Dataset

    from dafoes_ros.learning.data import DatasetStats, DataSplits, ForceDataset, VisualConfig
    from dafoes_ros.learning.evaluation import ClipPredictions
    from dafoes_ros.learning.models import ForceModel

log = logging.getLogger('dafoes.evaluate')

SPLITS = ('test', 'val', 'train', 'all')
#: The model card's encoder backend section, written beside the summary.
CARD_FILE = 'model_card_backend.md'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument('checkpoint', type=Path, help='a best.pt or last.pt of dafoes train')
    parser.add_argument('--out', type=Path, required=True,
                        help='folder for summary.json, predictions.csv and plots/ (an earlier evaluation '
                             'there is refused unless --overwrite)')
    parser.add_argument('--overwrite', action='store_true',
                        help="replace an earlier evaluation's files in OUT (those above)")
    parser.add_argument('--config', type=Path, help='experiment YAML (its data section is used)')
    add_source_arguments(parser, 'data.sources')
    parser.add_argument('--split', choices=SPLITS, default='test', help='which clips to evaluate')
    parser.add_argument('--held-out', nargs='+', metavar='CLIP',
                        help='test clips, as SOURCE/CLIP or CLIP; replace data.held_out_clips '
                             '(default: the config\'s, else one clip per source drawn by data.seed)')
    parser.add_argument('--passes', type=int, default=5, help='passes over the test set (paper: 5)')
    parser.add_argument('--rate-passes', type=int, default=1000,
                        help='forward passes timed for the inference rate (paper: 1000; 0 skips)')
    parser.add_argument('--peak-distance', type=int, default=PEAK_DISTANCE,
                        help='minimum distance between extrema, in readings')
    parser.add_argument('--batch-size', type=int, default=64, help='samples per forward pass')
    add_renamed(parser, parser.add_argument('--loader-workers', type=int, default=0, metavar='N',
                                            help='data loader worker processes, 0: load in this process'),
                '--workers')
    parser.add_argument('--device', default='auto', help=DEVICE_HELP)
    parser.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    parser.add_argument('--store-dead-band', action='store_true',
                        help="write the out-of-contact noise into the checkpoint (force_estimator's "
                             'feedback dead band)')
    add_backend_arguments(parser)


def _with_stats(ds: ForceDataset, stats: DatasetStats, occlude: tuple[str, ...],
                exclude: frozenset[str] = frozenset()) -> ForceDataset:
    """The same samples normalized with the checkpoint's statistics (not the evaluation data's),
    without the clips named in ``exclude``."""
    from dafoes_ros.learning.data import ForceDataset

    clips = [c for c in ds.clips if c.key not in exclude]
    return ForceDataset(clips, stats, window=ds.window, frames=ds.frames, visual=ds.visual, augment=None,
                        sources=ds.sources, occlude=occlude, seed=ds.seed)


def _noise_entry(clips: list[ClipPredictions]) -> dict[str, Any]:
    """The out-of-contact noise of the (clamped) mean predictions and the dead band it sets."""
    from dafoes_ros.core.haptic_feedback import HapticFeedbackConfig, dead_band_from_noise
    from dafoes_ros.learning.evaluation.contact import out_of_contact_noise

    noise = out_of_contact_noise([(c.mean_prediction, c.target) for c in clips])
    scale = HapticFeedbackConfig.scale
    band = None if noise['abs_force_N'] is None else dead_band_from_noise(noise['abs_force_N'], scale)
    return {**noise, 'feedback_scale': scale, 'feedback_dead_band_n': band}


def trained_clips(checkpoint: Mapping[str, Any]) -> frozenset[str]:
    """The clips a checkpoint was trained or validated on (its recorded split; empty without)."""
    split = checkpoint.get('split') or {}
    return frozenset([*split.get('train', ()), *split.get('val', ())])


def constant_baseline(clips: list[ClipPredictions], normalization: Mapping[str, Any]) -> dict[str, Any]:
    """RMSE of always predicting the training mean force (the checkpoint's), over ``clips``."""
    from dafoes_ros.learning.evaluation.metrics import rmse

    target = np.concatenate([c.target for c in clips])
    mean = np.asarray(normalization['force_mean'], dtype=np.float64)
    return {'predictor': 'training mean force', 'force_N': mean.tolist(),
            'rmse_N': rmse(np.broadcast_to(mean, target.shape), target)}


def _empty_hint(split: str, splits: DataSplits) -> str:
    """Why a part of the split is empty and what to ask for instead."""
    sizes = {name: len(getattr(splits, name)) for name in ('train', 'val', 'test')}
    held = ', '.join(f'{name} {n}' for name, n in sizes.items())
    why = {
        'test': ' (the random split holds a clip out only from a source with two clips or more)',
        'val': ' (validation needs two training clips or more, and data.val_fraction > 0)',
    }.get(split, '')
    return f'{why}; samples per split: {held}. Give --split all to evaluate every clip'


def _choose_backend(args: argparse.Namespace, model: ForceModel, ckpt: Mapping[str, Any], test: Dataset,
                    train: Dataset, visual: VisualConfig) -> dict[str, Any]:
    """Apply ``--backend`` (after qualifying int8 on ``test`` with ``--int8``); its summary entry."""
    from dafoes_ros.learning.evaluation.int8 import calibration_frames, qualify_int8
    from dafoes_ros.learning.inference.backend import ENGINES, choose_backend

    reports = []
    if args.int8:
        if args.backend == 'torch':
            raise ModelError('evaluate: --int8 needs --backend onnxruntime, openvino or auto')
        calibration = calibration_frames(train if len(train) else test, visual)  # type: ignore[arg-type]
        for engine in ENGINES if args.backend == 'auto' else (args.backend,):
            report = qualify_int8(model, test, ckpt['normalization'], visual, calibration, engine=engine,
                                  batch_size=args.batch_size)
            reports.append(report)
            if not report.passed:
                log.warning('%s int8 encoder refused: in-contact RMSE %+.1f %% (%.4f -> %.4f N)', engine,
                            report.rise * 100, report.rmse_contact_float32_n, report.rmse_contact_int8_n)
    passed = any(r.passed for r in reports)
    if reports and not passed:
        log.warning('evaluating %s without int8', args.backend)
    backend = choose_backend(model, args.backend, force_std=ckpt['normalization']['force_std'],
                             device=next(model.parameters()).device, int8=passed)
    return {'backend': backend.name, 'compute': backend.compute, 'description': backend.describe(),
            'parity_n': backend.parity_n, 'int8': [r.to_dict() for r in reports] or None}


def run(args: argparse.Namespace) -> int:
    """Evaluate; returns 0 on success."""
    from torch.utils.data import ConcatDataset

    from dafoes_ros import progress
    from dafoes_ros.learning.data import DatasetStats, VisualConfig, build_datasets
    from dafoes_ros.learning.data.builder import source_name
    from dafoes_ros.learning.data.label_frame import DESCRIPTIONS as LABEL_DESCRIPTIONS
    from dafoes_ros.learning.evaluation import inference_rate, predict, summarize, write_report
    from dafoes_ros.learning.evaluation.baselines import baselines, state_only_baselines
    from dafoes_ros.learning.evaluation.evaluate import ood_tally
    from dafoes_ros.learning.evaluation.rate import streaming_rate
    from dafoes_ros.learning.evaluation.report import PLOTS_DIR, PREDICTIONS_FILE, SUMMARY_FILE
    from dafoes_ros.learning.inference.ood import CLAMP_MULTIPLE, OodReference
    from dafoes_ros.learning.models import load_checkpoint, model_from_checkpoint
    from dafoes_ros.learning.training import resolve_device
    from dafoes_ros.learning.training.experiment import data_config, read_yaml

    claim_out(args.out, (SUMMARY_FILE, PREDICTIONS_FILE, PLOTS_DIR), 'evaluation', overwrite=args.overwrite)
    ckpt = load_checkpoint(args.checkpoint)
    model = model_from_checkpoint(ckpt, device=resolve_device(args.device), source=str(args.checkpoint))
    doc = read_yaml(args.config).get('data') or {} if args.config else {}
    if args.source:
        doc = {**doc, 'sources': sources_from_args(args.source)}
    if args.held_out:
        doc = {**doc, 'held_out_clips': list(args.held_out)}
    if not doc.get('sources'):
        raise ModelError('evaluate: no data sources (give --config with data.sources, or --source)')
    occlude = tuple(ckpt['state_layout'].get('occlude', ()))
    data = dataclasses.replace(
        data_config(doc, str(args.config or 'command line')),
        visual=VisualConfig.from_dict(ckpt['image_pipeline']), window=model.config.window,
        images=model.config.uses_images, occlude=occlude, augment=False,
    )
    try:
        stats = DatasetStats.from_dict(ckpt['normalization'])
        splits = build_datasets(data, progress=progress.active())
    except ValueError as exc:
        raise ModelError(f'evaluate: {exc}') from None
    parts = [splits.train, splits.val, splits.test] if args.split == 'all' else [getattr(splits, args.split)]
    exclude = trained_clips(ckpt) if args.split == 'test' else frozenset()
    leaked = sorted(c.key for c in splits.test.clips if c.key in exclude) if exclude else []
    if leaked:
        log.warning('test clips the checkpoint trained or validated on, left out: %s', ', '.join(leaked))
    parts = [_with_stats(p, stats, occlude, exclude) for p in parts if len(p)]
    parts = [p for p in parts if len(p)]
    if not parts:
        hint = _empty_hint(args.split, splits)
        raise ModelError(f'evaluate: the {args.split} split holds no samples{hint}')
    dataset: Dataset = ConcatDataset(parts)
    ood = OodReference.from_checkpoint(ckpt)
    missing = OodReference.missing_image_statistics(ckpt, str(args.checkpoint))
    if missing:
        log.warning('%s', missing)
    train = _with_stats(splits.train, stats, occlude, frozenset())
    summary_backend = _choose_backend(args, model, ckpt, dataset, train, data.visual)
    clips = predict(model, dataset, ckpt['normalization'], passes=args.passes, batch_size=args.batch_size,
                    num_workers=args.loader_workers, visual=data.visual, progress=None, ood=ood)
    summary = {
        'checkpoint': str(args.checkpoint),
        'model': model.config.name,
        'split': args.split,
        'passes': args.passes,
        'peak_distance': args.peak_distance,
        'encoder_backend': summary_backend,
        **summarize(clips, args.peak_distance),
        'baseline': constant_baseline(clips, ckpt['normalization']),
        'baselines': baselines(clips, ckpt['normalization']),
    }
    for source in data.sources:
        entry = summary['datasets'].get(source_name(source))
        if entry is not None:
            entry['label_frame'] = LABEL_DESCRIPTIONS[data.label_frame or source.label_frame]
            entry['state_only_baselines'] = state_only_baselines(Path(source.path), source.format)
    for name in summary['datasets']:
        warning = ood_tally([c for c in clips if c.source == name]).warning(f'evaluate: test set {name}')
        if warning:
            log.warning('%s', warning)
    summary['clamp'] = {'low_N': ood.force_low.tolist(), 'high_N': ood.force_high.tolist(),
                        'range_from': ood.range_from, 'multiple': CLAMP_MULTIPLE}
    if args.rate_passes > 0:
        summary['inference'] = {**inference_rate(model, passes=args.rate_passes),
                                'streaming': streaming_rate(model, passes=args.rate_passes),
                                'device': str(next(model.parameters()).device)}
    summary['out_of_contact_noise'] = _noise_entry(clips)
    if args.store_dead_band:
        from dafoes_ros.learning.evaluation.contact import NOISE_KEY
        from dafoes_ros.learning.models import save_checkpoint

        measured = {**summary['out_of_contact_noise'], 'measured_on': [str(s.path) for s in data.sources]}
        save_checkpoint(args.checkpoint, {**ckpt, NOISE_KEY: measured})
    file = write_report(summary, clips, args.out, plots=not args.no_plots)
    if model.config.uses_images:
        from dafoes_ros.learning.evaluation.int8 import card_section

        (args.out / CARD_FILE).write_text(card_section(summary_backend))
    overall = summary['overall']
    constant = summary['baseline']['rmse_N']['overall']
    print(f"{model.config.name}: RMSE {overall['rmse_N']['overall']:.4f} N over {overall['samples']} samples "
          f"({len(clips)} clips; constant predictor {constant:.4f} N); "
          f"peak RMSE {overall['peak_rmse_N']['overall']:.4f} N; summary: {file}")
    return 0
