"""``dafoes sim``: simulate clips on the simulated rig, record them as bags, convert them to scenes.

Each clip runs the real nodes against the simulated devices and the phantom physics
(:mod:`dafoes_ros.sim.rig`), is recorded by the ``recorder`` node into ``OUT/bags/`` and
converted by ``bag2dataset``'s converter into ``OUT/scenes/``, with the ground truth
(``sim_truth.csv``, ``sim.yaml``) added to each scene folder. Scene parameters come from
``--scene`` (YAML, see :mod:`dafoes_ros.sim.scene`); the options override a few of them.

``--feedback --checkpoint CKPT`` closes the haptic loop (``force_estimator`` with the checkpoint
-> ``touch_x_bridge`` -> the simulated Touch X, whose force pushes the operator's hand model;
:mod:`dafoes_ros.sim.rig`): each clip is a feedback session, recorded with ``/force/estimated``
and ``/haptic/force_feedback``, and unless ``--no-baseline`` the same clip (same seed) is also
run without feedback into ``OUT/baseline/``. The loop's figures (contact-onset-to-rendered-force
latency, the peak true contact force with and without feedback, the stability check of
:mod:`dafoes_ros.sim.haptic_loop`) are printed and written to ``OUT/feedback_summary.json``; what
the simulated device rendered at each step, with the hand's deflection, to ``OUT/<clip>_rendered.csv``;
the true, estimated and rendered force against time with the contacts shaded to
``OUT/feedback_<clip>.png``. ``--encoder-latency-ms``, ``--dds-latency-ms`` and
``--link-latency-ms`` set the modelled delays of :mod:`dafoes_ros.sim.delays` (defaults: theirs).

``--rig psm`` simulates the dVRK-like rig instead (:mod:`dafoes_ros.sim.psm_rig`: the PSM
grasping, pulling and pushing; ``--scene`` is then a :mod:`dafoes_ros.sim.psm_scene` file) and
writes dVRK clips (``labels_N.txt``, ``imageset_N/``, ``metadata_N.yaml``, ``sim_truth_N.csv``)
into ``OUT/dvrk/``. ``--benchmark cpu|full`` generates the whole benchmark of both domains
(:mod:`dafoes_ros.sim.benchmark`): ``OUT/dafoes/`` (bags, scenes) and ``OUT/dvrk/``,
with ``OUT/benchmark.yaml`` listing what was made and the gate's verdict
(:mod:`dafoes_ros.sim.gate`: state-only baselines per side; a benchmark they solve is written,
marked ``valid: false`` with the reason, and the command exits with status 3).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from dafoes_ros.cli.options import claim_out
from dafoes_ros.learning.constants import CONTACT_N
from dafoes_ros.progress import progress
from dafoes_ros.sim.benchmark import SIZES, benchmark_parts
from dafoes_ros.sim.delays import LoopDelays
from dafoes_ros.sim.haptic_loop import (
    FAST_REVERSAL_S,
    MAX_FAST_REVERSALS,
    LoopMetrics,
    loop_metrics,
    rendered_arrays,
)
from dafoes_ros.sim.looks import DOMAINS
from dafoes_ros.sim.psm_scene import PsmSceneConfig, load_psm_scene
from dafoes_ros.sim.psm_scene import validate as validate_psm
from dafoes_ros.sim.scene import SceneConfig, SceneError, load_scene, validate

if TYPE_CHECKING:  # the rigs and the converter load when a clip is simulated, not for --help
    from dafoes_ros.sim.psm_rig import PsmClip
    from dafoes_ros.sim.rig import Clip, FeedbackOptions

#: What a simulation writes into ``--out`` (``--overwrite`` deletes these; the per-clip figures and
#: rendered-force files of ``--feedback`` are rewritten in place).
RESULT = ('bags', 'scenes', 'baseline', 'dvrk', 'dafoes', 'benchmark.yaml', 'feedback_summary.json')
#: Exit status of ``--benchmark`` when the gate refuses the benchmark (the data are still written).
INVALID_BENCHMARK_STATUS = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dafoes sim``."""
    parser.add_argument('--scene', type=Path, help='scene YAML (default: the default scene)')
    parser.add_argument(
        '--rig',
        choices=('elfin3', 'psm'),
        default='elfin3',
        help='elfin3: the DaFoEs rig, recorded as bags and scenes (default); '
        'psm: the dVRK-like rig, written as dVRK clips',
    )
    parser.add_argument(
        '--benchmark',
        choices=sorted(SIZES),
        help='generate the benchmark of both domains at this size (see above)',
    )
    parser.add_argument('--clips', type=int, default=1, help='number of clips (default 1)')
    parser.add_argument(
        '--out', type=Path, default=Path('sim_output'), help='output folder (default sim_output)'
    )
    parser.add_argument('--duration', type=float, help='seconds per clip (overrides operator.duration_s)')
    parser.add_argument('--domain', choices=sorted(DOMAINS), help='visual domain (overrides camera.domain)')
    parser.add_argument('--seed', type=int, help='seed of the first clip (overrides seed)')
    parser.add_argument('--no-convert', action='store_true', help='record the bags only')
    parser.add_argument(
        '--feedback', action='store_true', help='close the haptic loop (needs --checkpoint; see above)'
    )
    parser.add_argument('--checkpoint', type=Path, help='force_estimator checkpoint of --feedback')
    parser.add_argument(
        '--no-baseline', action='store_true', help='with --feedback: skip the same clip without feedback'
    )
    parser.add_argument(
        '--overwrite', action='store_true', help="replace an earlier simulation's results in --out"
    )
    delays = LoopDelays()
    for flag, default, what in (
        ('--encoder-latency-ms', delays.encoder_ms, "the frame encoder's latency (bench_models.py)"),
        ('--dds-latency-ms', delays.dds_ms, 'each DDS hop (state -> estimator, estimator -> bridge)'),
        ('--link-latency-ms', delays.link_ms, 'the Touch X link (bench_haptic_links.py p99)'),
    ):
        parser.add_argument(flag, type=float, default=default, metavar='MS',
                            help=f'with --feedback: {what} (default {default:g} ms; sim/delays.py)')


def _with_overrides(scene: Any, args: argparse.Namespace, timed: str) -> Any:
    """``scene`` with ``--duration`` (on its section ``timed``), ``--domain`` and ``--seed`` applied."""
    if args.duration is not None:
        section = dataclasses.replace(getattr(scene, timed), duration_s=args.duration)
        scene = dataclasses.replace(scene, **{timed: section})
    if args.domain is not None:
        scene = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, domain=args.domain))
    if args.seed is not None:
        scene = dataclasses.replace(scene, seed=args.seed)
    return scene


def scene_with_overrides(args: argparse.Namespace) -> SceneConfig:
    """The scene file with the command-line overrides applied and validated."""
    scene: SceneConfig = _with_overrides(load_scene(args.scene), args, 'operator')
    validate(scene, 'command line')
    return scene


def psm_scene_with_overrides(args: argparse.Namespace) -> PsmSceneConfig:
    """The dVRK-like scene file with the command-line overrides applied and validated."""
    scene: PsmSceneConfig = _with_overrides(load_psm_scene(args.scene), args, 'task')
    validate_psm(scene, 'command line')
    return scene


def simulate_psm(scene: PsmSceneConfig, clips: int, out: Path) -> list[PsmClip]:
    """Simulate ``clips`` dVRK-like clips of ``scene`` into the dVRK folder ``out``."""
    from dafoes_ros.sim.psm_rig import simulate_psm_clip

    if clips < 1:
        raise SceneError(f'--clips must be >= 1, got {clips}')
    out.mkdir(parents=True, exist_ok=True)
    results = []
    bars = progress(range(clips), desc='simulating (psm)', unit='clip')
    for index in bars:
        clip = simulate_psm_clip(scene, index, out, f'psm{scene.seed + index:04d}')
        bars.set_postfix(clip=clip.name, realtime=f'{scene.task.duration_s / clip.wall_s:.2f}x')
        results.append(clip)
    return results


def psm_line(clip: PsmClip, seconds: float) -> str:
    """The printed line of one dVRK-like clip."""
    kinds = ', '.join(
        f'{k} {sum(a.kind == k for a in clip.script.actions)}'
        for k in dict.fromkeys(a.kind for a in clip.script.actions)
    )
    warn = f'  warning: {clip.ik_failures} IK solves missed their tolerance\n' if clip.ik_failures else ''
    return (
        f'{clip.name}: {seconds:.1f} s simulated in {clip.wall_s:.1f} s, {clip.rows} rows, '
        f'{kinds}, position {clip.metadata["position"]}, material {clip.metadata["material"]}, '
        f'peak {clip.peak_force_n:.2f} N, {clip.slips} slip steps\n  labels: {clip.labels}\n{warn}'
    )


def run_benchmark(size: str, out: Path, seed: int) -> int:
    """Generate the benchmark of both domains into ``out`` and write ``out/benchmark.yaml``."""
    from dafoes_ros.sim.gate import benchmark_gate, gate_lines

    if (out / 'benchmark.yaml').exists():
        raise SceneError(f'{out / "benchmark.yaml"} exists: choose another --out, or give --overwrite')
    rig, dvrk = benchmark_parts(size, seed)
    summary: dict[str, Any] = {'size': size, 'seed': seed, 'sizes': dataclasses.asdict(SIZES[size]),
                               'dafoes': {}, 'dvrk': {}}
    no_contact: list[str] = []
    for part in rig:
        results = simulate(part.scene, part.clips, out / 'dafoes')
        idle = [c.bag.name for c, _ in results if np.abs(c.truth_array()[:, 2:]).max(initial=0.0) < CONTACT_N]
        no_contact += idle
        summary['dafoes'][part.name] = {
            'clips': len(results), 'seed': part.scene.seed, 'no_contact': idle,
            'scenes': [str(scene_dir) for _, scene_dir in results],
            'faults': sum(sum(c.faults().values()) for c, _ in results),
        }
        sys.stdout.write(f'rig {part.name}: {len(results)} clips in {out / "dafoes" / "scenes"}\n')
    for part in dvrk:
        clips = simulate_psm(part.scene, part.clips, out / 'dvrk')
        idle = [c.name for c in clips if c.peak_force_n < CONTACT_N]
        no_contact += idle
        summary['dvrk'][part.name] = {
            'clips': [c.name for c in clips], 'seed': part.scene.seed, 'no_contact': idle,
            'ik_failures': sum(c.ik_failures for c in clips), 'slip_steps': sum(c.slips for c in clips),
        }
        sys.stdout.write(f'dvrk {part.name}: {len(clips)} clips in {out / "dvrk"}\n')
    if no_contact:
        sys.stdout.write(f'warning: {len(no_contact)} clip(s) never above {CONTACT_N} N: {no_contact}\n')
    summary.update(benchmark_gate(out, seed))
    sys.stdout.write(gate_lines(summary['gate']))
    (out / 'benchmark.yaml').write_text(yaml.safe_dump(summary, sort_keys=False), encoding='utf-8')
    sys.stdout.write(f'benchmark: {out / "benchmark.yaml"}\n')
    if not summary['gate']['valid']:
        sys.stderr.write('error: the benchmark is not valid (solvable from the state alone): '
                         + '; '.join(summary['gate']['reasons']) + '\n')
        return INVALID_BENCHMARK_STATUS
    return 0


def clip_name(scene: SceneConfig, index: int) -> str:
    """Bag and clip id of clip ``index``: domain and seed (``dafoes0003``)."""
    return f'{scene.camera.domain.replace("_", "")}{scene.seed + index:04d}'


def simulate(
    scene: SceneConfig,
    clips: int,
    out: Path,
    *,
    convert: bool = True,
    feedback: FeedbackOptions | None = None,
    first_index: int = 0,
) -> list[tuple[Clip, Path | None]]:
    """Simulate ``clips`` clips of ``scene`` into ``out``; return each clip and its scene folder.

    Clip indices start at ``first_index`` (seed ``scene.seed + index``, its phantom position);
    with ``feedback`` each is a feedback session.
    """
    from dafoes_ros.recording.converter import ConvertConfig, convert_bag
    from dafoes_ros.sim.rig import simulate_clip, write_ground_truth

    if clips < 1:
        raise SceneError(f'--clips must be >= 1, got {clips}')
    results: list[tuple[Clip, Path | None]] = []
    bars = progress(range(first_index, first_index + clips), desc='simulating', unit='clip')
    for index in bars:
        name = clip_name(scene, index)
        if (out / 'bags' / name).exists():
            raise SceneError(
                f'{out / "bags" / name} exists: choose another --out or --seed, or give --overwrite'
            )
        clip = simulate_clip(scene, index, out / 'bags', name=name, feedback=feedback)
        scene_dir = None
        if convert:
            result = convert_bag(clip.bag, out / 'scenes', ConvertConfig(progress=False))
            write_ground_truth(clip, scene, result.scene_dir)
            scene_dir = result.scene_dir
        bars.set_postfix(clip=name, realtime=f'{scene.operator.duration_s / clip.wall_s:.2f}x')
        results.append((clip, scene_dir))
    return results


def clip_metrics(clip: Clip) -> LoopMetrics:
    """The haptic loop's figures of ``clip`` (no rendered force for a clip without feedback)."""
    if clip.feedback is None:
        return loop_metrics(clip.plant.truth, np.zeros(0), np.zeros((0, 3)))
    return loop_metrics(clip.plant.truth, *rendered_arrays(clip.feedback.rendered))


def feedback_summary(scene: SceneConfig, index: int, clip: Clip, baseline: Clip | None) -> dict[str, Any]:
    """One clip's entry of ``feedback_summary.json``: the figures, with and without feedback."""
    if clip.feedback is None:
        raise ValueError(f'{clip.bag}: not a feedback session')
    metrics = clip_metrics(clip)
    without = clip_metrics(baseline).peak_contact_n if baseline is not None else None
    return {
        'clip': clip.bag.name,
        'seed': scene.seed + index,
        'position': clip.position,
        'bag': str(clip.bag),
        'baseline_bag': str(baseline.bag) if baseline is not None else None,
        'peak_contact_n': {'with_feedback': metrics.peak_contact_n, 'without_feedback': without},
        'latency_s': {
            'mean': metrics.latency_s_mean,
            'max': metrics.latency_s_max,
            'felt_before_onset': metrics.felt_before_onset,
        },
        'stability': {
            'criterion': (
                f'at most {MAX_FAST_REVERSALS} rendered-force reversal(s) within {FAST_REVERSAL_S} s '
                'of the previous one per contact (sim/haptic_loop.py)'
            ),
            'max_fast_reversals': metrics.max_fast_reversals,
            'max_reversals': metrics.max_reversals,
            'hf_fraction_max': metrics.hf_fraction_max,
            'stable': metrics.stable,
        },
        'peak_rendered_n': metrics.peak_rendered_n,
        'contacts': metrics.to_dict()['contacts'],
        'contact_breaks': metrics.breaks,
        'estimator': {
            'parameters': clip.feedback.estimator_parameters,
            'counts': clip.feedback.estimator_counts,
            'feedback_counts': clip.feedback.feedback_counts,
        },
        'teleop_faults': clip.faults(),
    }


def write_rendered(clip: Clip, path: Path) -> Path:
    """What the simulated Touch X rendered at each step, and the hand's deflection, as CSV."""
    if clip.feedback is None:
        raise ValueError(f'{clip.bag}: not a feedback session')
    lines = ['timestamp_ns,fx,fy,fz,dx_m,dy_m,dz_m']
    lines += [
        f'{r.stamp_ns},' + ','.join(f'{v:.9g}' for v in (*r.force, *r.deflection))
        for r in clip.feedback.rendered
    ]
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def summary_lines(entry: dict[str, Any]) -> str:
    """The figures of one feedback session as printed lines."""
    peak, lat, stab = entry['peak_contact_n'], entry['latency_s'], entry['stability']
    without = f'{peak["without_feedback"]:.3f} N' if peak['without_feedback'] is not None else 'not run'
    latency = (
        f'{lat["mean"] * 1e3:.1f} ms mean, {lat["max"] * 1e3:.1f} ms max'
        if lat['mean'] is not None
        else 'none measured'
    )
    if lat['felt_before_onset']:
        latency += f' ({lat["felt_before_onset"]} contact(s) with a force rendered before the onset)'
    return (
        f'  haptic loop: peak contact force {peak["with_feedback"]:.3f} N with feedback, {without} without;'
        f' contact-onset-to-rendered-force latency {latency};'
        f' {len(entry["contacts"])} contacts, at most {stab["max_fast_reversals"]} fast'
        f' ({stab["max_reversals"]} in all) rendered-force reversals per contact:'
        f' {"stable" if stab["stable"] else "OSCILLATING"}; HF fraction {stab["hf_fraction_max"]:.3f}\n'
    ) + _zeroed_line(entry['estimator'])


def _zeroed_line(estimator: dict[str, Any]) -> str:
    """A line on the estimates the feedback rendered as zero for lying outside what the model
    learnt ('' when none did)."""
    counts, zeroed = estimator['counts'], estimator['feedback_counts'].get('outside', 0)
    if not zeroed:
        return ''
    estimates = counts.get('estimates', 0)
    line = f'  feedback zero for {zeroed} of {estimates} estimates: outside what the model learnt'
    if stretched := counts.get('window_stretched', 0):
        line += (f' ({stretched} estimates with a stretched frame window: frames superseded, the encoder '
                 'slower than the camera)')
    return line + '\n'


def run(args: argparse.Namespace) -> int:
    """Simulate, record and convert; print one line per clip."""
    from dafoes_ros.sim.feedback_plot import plot_feedback
    from dafoes_ros.sim.rig import FeedbackOptions, simulate_clip

    if args.overwrite:
        claim_out(args.out, RESULT, 'simulation', overwrite=True)
    if args.benchmark is not None:
        if args.scene is not None or args.rig != 'elfin3' or args.feedback:
            raise SceneError('--benchmark makes the scenes of both rigs: drop --scene, --rig and --feedback')
        return run_benchmark(args.benchmark, args.out, args.seed or 0)
    if args.rig == 'psm':
        if args.feedback or args.no_convert:
            raise SceneError('--rig psm writes dVRK clips: --feedback and --no-convert do not apply')
        psm = psm_scene_with_overrides(args)
        for clip in simulate_psm(psm, args.clips, args.out / 'dvrk'):
            sys.stdout.write(psm_line(clip, psm.task.duration_s))
        return 0
    scene = scene_with_overrides(args)
    options = None
    if args.feedback:
        if args.checkpoint is None:
            raise SceneError('--feedback needs --checkpoint (a force_estimator checkpoint)')
        delays = LoopDelays(encoder_ms=args.encoder_latency_ms, dds_ms=args.dds_latency_ms,
                            link_ms=args.link_latency_ms)
        options = FeedbackOptions(args.checkpoint, delays=delays)
    elif args.checkpoint is not None:
        raise SceneError('--checkpoint is only used with --feedback')
    results = simulate(scene, args.clips, args.out, convert=not args.no_convert, feedback=options)
    summaries = []
    for index, (clip, scene_dir) in enumerate(results):
        counts = ', '.join(f'{topic} {n}' for topic, n in clip.recorded.items())
        sys.stdout.write(
            f'{clip.bag.name}: {scene.operator.duration_s:.1f} s simulated in {clip.wall_s:.1f} s, '
            f'{len(clip.script.actions)} actions, position {clip.position}\n  {counts}\n'
            + (f'  scene: {scene_dir}\n' if scene_dir else '')
            + (f'  warning: the clip left its script: {clip.faults()}\n' if clip.faults() else '')
        )
        if options is not None:
            baseline = None
            if not args.no_baseline:
                baseline = simulate_clip(scene, index, args.out / 'baseline', name=clip.bag.name)
            summaries.append(feedback_summary(scene, index, clip, baseline))
            summaries[-1]['rendered_csv'] = str(
                write_rendered(clip, args.out / f'{clip.bag.name}_rendered.csv')
            )
            summaries[-1]['figure'] = str(plot_feedback(clip, args.out))
            summaries[-1]['delays_ms'] = dataclasses.asdict(options.delays)
            sys.stdout.write(summary_lines(summaries[-1]))
    if options is not None:
        file = args.out / 'feedback_summary.json'
        file.write_text(json.dumps({'sessions': summaries}, indent=2) + '\n', encoding='utf-8')
        sys.stdout.write(f'feedback summary: {file}\n')
    return 0
