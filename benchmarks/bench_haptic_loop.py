"""The haptic feedback loop on the simulated rig: models x grips x modelled delays, against no feedback.

Each clip of the default scene (palpations and pushes of 0.8-4 N, ``--seconds`` long, seeds
``--seed`` onwards over the phantom positions) is simulated once without feedback, then with the
loop closed (``force_estimator`` -> ``touch_x_bridge`` -> simulated Touch X with its passivity
controller -> the operator's hand model) for every checkpoint, grip (firm, relaxed) and delay of
``--delays-ms``: the delay added to the feedback hop (estimator -> device), beside the modelled
DDS and Touch X link delays (:mod:`dafoes_ros.sim.delays`). One table per model, a row per grip
and delay, over the clips:

- stable contacts: contacts with at most ``MAX_FAST_REVERSALS`` fast reversals of the rendered
  force (:mod:`dafoes_ros.sim.haptic_loop`), all contacts counted;
- the peak true contact force without and with feedback (mean of clips) and the reduction of
  their sum (target: at least 30 %), with its 95 % bootstrap interval over the clips;
- out of contact: the largest rendered force, and the longest run above 0.1 N (target: 50 ms);
- contacts felt before their onset, estimates zeroed as outside the training data;
- the ceiling: the reduction a faithful estimate could give at the loop's static equilibrium,
  with the model's dead band, the grip and ``feedback.scale`` (:mod:`dafoes_ros.sim.feedback_ceiling`;
  none for the stand-in, whose estimate is not the contact force).

``spring`` as a checkpoint is the depth-spring stand-in (3 N/mm,
:func:`~dafoes_ros.sim.haptic_loop.depth_spring_checkpoint`).

    python benchmarks/bench_haptic_loop.py [--checkpoints models/rvit-rig.pt models/fc-rig.pt]
        [--clips 3] [--seconds 12] [--delays-ms 0 50 100] [--scale 0.3] [--no-passivity]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from dafoes_ros.cli.sim import clip_metrics
from dafoes_ros.core.haptic_feedback import HapticFeedbackConfig, rendered_dead_band
from dafoes_ros.devices.touch_x.hand import HandConfig
from dafoes_ros.learning.evaluation.contact import NOISE_KEY, clip_draws, interval95
from dafoes_ros.learning.models import load_checkpoint
from dafoes_ros.sim.delays import LoopDelays
from dafoes_ros.sim.feedback_ceiling import equilibrium_peak, loading_curve
from dafoes_ros.sim.haptic_loop import (
    MAX_FAST_REVERSALS,
    OUT_OF_CONTACT_MAX_S,
    OUT_OF_CONTACT_N,
    LoopMetrics,
    depth_spring_checkpoint,
)
from dafoes_ros.sim.physics import PhantomModel
from dafoes_ros.sim.rig import TELEOP_SCALE, FeedbackOptions, simulate_clip
from dafoes_ros.sim.scene import SceneConfig, validate

RELAXED = HandConfig(enabled=True, mass_kg=0.25, stiffness_n_m=300.0, damping_n_s_m=6.0)
GRIPS = {'firm': HandConfig(enabled=True), 'relaxed': RELAXED}
SHIPPED = (Path('models/rvit-rig.pt'), Path('models/fc-rig.pt'))
Curve = tuple[np.ndarray, np.ndarray]


def _spring(scene: SceneConfig, index: int, work: Path) -> Path:
    position = scene.phantom.positions[index % len(scene.phantom.positions)]
    model = PhantomModel(scene.phantom.config(position, scene.phantom.placement(scene.seed + index)))
    return depth_spring_checkpoint(work / f'spring{index}.pt', float(model.config.geometry.top_centre[2]))


def _dead_band(checkpoint: str, scale: float) -> float:
    """The dead band (N, at the device) ``force_estimator`` renders ``checkpoint`` with."""
    stored = {} if checkpoint == 'spring' else load_checkpoint(Path(checkpoint)).get(NOISE_KEY) or {}
    return rendered_dead_band(HapticFeedbackConfig(scale=scale), stored.get('abs_force_N'))


def _ceiling(curves: list[Curve], hand: HandConfig, scale: float, band: float) -> float:
    """The reduction (%) of the summed peaks at the static equilibrium of a faithful estimate."""
    peaks = [equilibrium_peak(c, hand_stiffness_n_m=hand.stiffness_n_m, motion_scale=TELEOP_SCALE,
                              feedback_scale=scale, dead_band_n=band) for c in curves]
    return 100 * (1 - sum(peaks) / sum(float(c[1][-1]) for c in curves))


def _row(grip: str, delay: float, runs: list[tuple[LoopMetrics, LoopMetrics, int, float]],
         ceiling: float | None) -> str:
    base = np.array([b.peak_contact_n for b, _, _, _ in runs])
    with_fb = np.array([m.peak_contact_n for _, m, _, _ in runs])
    stable = sum(m.stable_contacts for _, m, _, _ in runs)
    contacts = sum(len(m.contacts) for _, m, _, _ in runs)
    outside_n = max(m.out_of_contact_max_n for _, m, _, _ in runs)
    longest = max(m.out_of_contact_longest_s for _, m, _, _ in runs)
    early = sum(m.felt_before_onset for _, m, _, _ in runs)
    fast = max(m.max_fast_reversals for _, m, _, _ in runs)
    reduction = 100 * (1 - with_fb.sum() / base.sum())
    draws = clip_draws(len(runs))
    interval = interval95(100 * (1 - with_fb[draws].sum(axis=1) / base[draws].sum(axis=1)), len(runs))
    spread = '' if interval is None else f' [{round(interval[0])}, {round(interval[1])}]'
    bound = '-' if ceiling is None else f'{ceiling:.0f} %'
    return (f'| {grip} | {delay:.0f} | {stable}/{contacts} | {fast} | {base.mean():.2f} | '
            f'{with_fb.mean():.2f} | {reduction:.0f} %{spread} | {bound} | '
            f'{outside_n:.3f} | {1e3 * longest:.0f} | {early} | '
            f'{sum(r[2] for r in runs)} | {sum(r[3] for r in runs):.0f} |')  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument('--checkpoints', nargs='+', default=[str(p) for p in SHIPPED])
    parser.add_argument('--clips', type=int, default=3)
    parser.add_argument('--seconds', type=float, default=12.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--delays-ms', type=float, nargs='+', default=[0.0, 50.0, 100.0])
    parser.add_argument('--encoder-latency-ms', type=float, default=0.0)
    parser.add_argument('--scale', type=float, default=None,
                        help='feedback.scale of force_estimator (default: the node\'s own)')
    parser.add_argument('--no-passivity', action='store_true', help='no passivity control')
    args = parser.parse_args()
    scene = SceneConfig()
    scene = dataclasses.replace(
        scene, seed=args.seed, operator=dataclasses.replace(scene.operator, duration_s=args.seconds)
    )
    validate(scene, 'bench_haptic_loop')
    overrides = {} if args.scale is None else {'feedback.scale': args.scale}
    with tempfile.TemporaryDirectory(prefix='bench_haptic_') as tmp:
        work = Path(tmp)
        clips = range(args.clips)
        without = [simulate_clip(scene, i, work / 'without', name=f'c{i}') for i in clips]
        base = [clip_metrics(clip) for clip in without]
        curves = [loading_curve(clip.truth_array()) for clip in without]
        scale = HapticFeedbackConfig.scale if args.scale is None else args.scale
        print(f'{args.clips} clips of {args.seconds:.0f} s, default scene, seeds {args.seed}+; passivity '
              f'{"off" if args.no_passivity else "on"}; feedback.scale {scale}; '
              f'stable: <= {MAX_FAST_REVERSALS} fast reversal per '
              f'contact; out of contact: longest run above {OUT_OF_CONTACT_N} N '
              f'(target <= {1e3 * OUT_OF_CONTACT_MAX_S:.0f} ms)')  # fmt: skip
        for checkpoint in args.checkpoints:
            print(f'\n{checkpoint}\n')
            band = _dead_band(checkpoint, scale)
            print(f'dead band {band:.3f} N at the device\n')
            print('| grip | delay ms | stable contacts | max fast rev | peak without N | peak with N | '
                  'reduction [95 %] | ceiling | out-of-contact max N | longest > 0.1 N ms | felt early | '
                  'zeroed outside | wall s |')
            print('|---|---|---|---|---|---|---|---|---|---|---|---|---|')  # fmt: skip
            for grip, hand in GRIPS.items():
                for delay in args.delays_ms:
                    delays = LoopDelays(encoder_ms=args.encoder_latency_ms, feedback_ms=delay)
                    runs = []
                    for index in range(args.clips):
                        ckpt = _spring(scene, index, work) if checkpoint == 'spring' else Path(checkpoint)
                        passive = not args.no_passivity
                        options = FeedbackOptions(ckpt, hand=hand, delays=delays, passivity=passive,
                                                  estimator_parameters=overrides)
                        start = time.perf_counter()
                        out = work / f'{Path(checkpoint).stem}-{grip}-{delay:.0f}'
                        clip = simulate_clip(scene, index, out, name=f'c{index}', feedback=options)
                        assert clip.feedback is not None
                        zeroed = clip.feedback.feedback_counts.get('outside', 0)
                        runs.append((base[index], clip_metrics(clip), zeroed, time.perf_counter() - start))
                    # the stand-in's estimate is its own spring, not the contact force: no ceiling
                    ceiling = None if checkpoint == 'spring' else _ceiling(curves, hand, scale, band)
                    print(_row(grip, delay, runs, ceiling), flush=True)


if __name__ == '__main__':
    main()
