"""The simulated rig as a ROS 2 graph over Fast DDS: rates, jitter, servo faults, tracking, CPU.

Targets (idle 2-core machine, the full graph with the recorder writing raw frames and the
shipped R-ViT estimator, ``--hogs``: one normal-priority CPU hog per core): zero servo timeouts
of the controller over 5 minutes, ``/rig/state`` stamps at 200 Hz within 0.5 %, the loop's own
period p99 <= 5.5 ms and max <= 8 ms (measured inside the loop, ``teleop``'s diagnostics); without
hogs, ``/rig/state`` p99 inter-arrival <= 7 ms at a normal-priority subscriber; rig, camera and
recorder together at most 0.8 of a core.

Layouts, each run in turn in this process's run (the machine otherwise idle):

- ``before``: one process per node, rclpy's ``SingleThreadedExecutor``, the Touch X bridge
  publishing every 1 kHz sample (the layout and settings before composition);
- ``separate``: one process per node as ``ros2 run`` starts each now (events executor,
  haptic state at teleop's 200 Hz);
- ``composed``: ours — the rig's five nodes in one ``compose`` process (nice -10), ``teleop``'s
  servo loop in a ``SCHED_FIFO`` process of its own, each simulated peer in its own process (nice
  -10, serving threads ``SCHED_FIFO`` 45: they stand for the devices' own machines); camera,
  recorder and estimator (nice 5) alone, as teleop.launch.py starts them.

Baseline in the same run: the in-process closed loop (simulated clock) on the same stylus
motion gives the reference tracking error. Tracking error (as tests/test_closed_loop.py
defines it): the measured tip (FK of ``/robot/joint_states``) against the tip of the servo
command one period (5 ms) earlier, by header stamps. Tracking ratio: the extent of the measured
tip over ``scale`` x the stylus' extent, both from ``/rig/state`` (1.0: no motion lost). CPU:
user + system time per process over the measured window, in cores. The probe that measures
is a process of its own, listens only to what a user of the rig would (:data:`PROBED`), and
is reported apart from the graph.

Needs ``make ros-env``. ``python benchmarks/bench_ros_graph.py [--duration 300]
[--baseline-duration 60] [--layouts before separate composed] [--hogs] [--checkpoint
models/rvit-mixed.pt | --paper-size rvit [--encoder process] [--encoder-threads 1]] [--json out.json]``
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / 'tests'), str(ROOT / 'benchmarks')]

from dafoes_ros.core.kinematics import elfin3_model  # noqa: E402
from dafoes_ros.devices.touch_x.motion import demo_motion  # noqa: E402
from dafoes_ros.formats import topics  # noqa: E402
from dafoes_ros.msgs import stamp_to_ns  # noqa: E402
from dafoes_ros.nodes.host.inprocess import InProcessHost  # noqa: E402
from dafoes_ros.nodes.host.interface import Node, NodeContext  # noqa: E402
from dafoes_ros.nodes.host.params import load_yaml_overrides  # noqa: E402
from dafoes_ros.nodes.teleop_graph import simulated_teleop  # noqa: E402
from tests.rosgraph import (  # noqa: E402
    RIG_NICE,
    RIG_NODES,
    Graph,
    LiveProbe,
    cpu_hogs,
    cpu_seconds,
    missing_environment,
    sim_overlay,
    start_group,
    start_peers,
    stop_hogs,
    wait_for,
)

SCALE = 0.5  # config/teleop.yaml mapping.scale
SERVO_NS = 5_000_000
#: Topics whose values the probe keeps (for the tracking error).
KEPT = ('/robot/servo_command', '/robot/joint_states')
#: What the probe listens to: what the recorder, the estimator, a haptic-feedback user and a
#: joint-state viewer take (the rig's internal topics stay inside the composed process).
PROBED = (
    '/rig/state',
    '/robot/joint_states',
    '/robot/servo_command',
    '/force/compensated',
    '/force/estimated',
    '/camera/color/image_raw',
    '/diagnostics',
)
IMAGE_TOPIC = '/camera/color/image_raw'
#: A normal-priority subscriber of this topic alone gives the rig state's inter-arrival target.
RIG_STATE = '/rig/state'
#: config/recorder.yaml's topics and types.
_RECORDER = load_yaml_overrides(ROOT / 'config' / 'recorder.yaml', 'recorder')
RECORDER_TOPICS, RECORDER_TYPES = _RECORDER['topics'], _RECORDER['types']


def arrival_figures(arrivals_ns: list[int], window_ns: int) -> dict[str, float]:
    """Rate and inter-arrival p50 / p99 / max (ms) of the arrivals in the last ``window_ns``."""
    arrivals = np.array(arrivals_ns, dtype=np.int64)
    arrivals = arrivals[arrivals >= arrivals[-1] - window_ns] if arrivals.size else arrivals
    if arrivals.size < 3:
        return {'n': int(arrivals.size)}
    gaps = np.diff(arrivals) / 1e6
    return {
        'rate_hz': float((arrivals.size - 1) / ((arrivals[-1] - arrivals[0]) / 1e9)),
        'p50_ms': float(np.median(gaps)),
        'p99_ms': float(np.percentile(gaps, 99)),
        'max_ms': float(gaps.max()),
    }


class MachineLatency:
    """``cyclictest`` (rt-tests) beside the graph: the wake-up latency the machine itself gives a
    ``SCHED_FIFO`` thread above the loop (priority 51, one per CPU, a 5 ms interval, memory locked).

    The loop cannot keep a deadline the machine does not keep for a thread that does nothing:
    its figures stand beside these. Absent without rt-tests (``apt-get install rt-tests``).
    """

    def __init__(self, out: Path, seconds: float) -> None:
        self.out = out
        exe = shutil.which('cyclictest')
        self.process: subprocess.Popen[bytes] | None = None
        if exe:
            duration = str(max(1, int(seconds)))
            command = [exe, '-m', '-p', '51', '-t', '-a', '-i', '5000', '-D', duration, '-q', f'--json={out}']
            self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def result(self) -> dict[str, float] | str:
        """Max wake-up latency per CPU (ms), or why there is none."""
        if self.process is None:
            return 'cyclictest not installed (apt-get install rt-tests)'
        if self.process.wait(30) != 0 or not self.out.exists():
            return f'cyclictest failed (exit {self.process.returncode}; it needs SCHED_FIFO)'
        threads = json.loads(self.out.read_text())['thread'].values()
        return {f'cpu{t["cpu"]}': t['max'] / 1e3 for t in threads}


def _histogram(values: dict[str, str]) -> dict[float, int]:
    pairs = (item.split(':') for item in values.get('loop_period_histogram_ms', '').split())
    return {float(ms): int(n) for ms, n in pairs}


def window_figures(first: dict[str, str], last: dict[str, str]) -> dict[str, Any]:
    """The loop's periods and holds between two of teleop's diagnostics (the measured window only).

    From the difference of the period histograms: cycles, p99 and the highest bin (ms, the lower
    edges of 0.25 ms bins); from the difference of the hold counters: cycles held, by cause.
    """
    before, after = _histogram(first), _histogram(last)
    periods = {ms: after[ms] - before.get(ms, 0) for ms in sorted(after) if after[ms] > before.get(ms, 0)}
    total = sum(periods.values())
    seen, p99 = 0, float('nan')
    for ms, n in periods.items():
        seen += n
        if seen >= 0.99 * total:
            p99 = ms + 0.25
            break
    holds = {
        k[5:]: int(v) - int(first.get(k, 0))
        for k, v in last.items()
        if k.startswith('hold_') and int(v) > int(first.get(k, 0))
    }
    return {'cycles': total, 'p99_ms': p99, 'max_bin_ms': max(periods, default=float('nan')), 'holds': holds}


def tracking(commands: list[tuple[int, list[float]]], measured: list[tuple[int, list[float]]]) -> np.ndarray:
    """Per measured sample after the first tenth: |tip(measured) - tip(command one period before)| (mm)."""
    robot = elfin3_model()
    if not commands or not measured:
        return np.array([])
    c_stamps = np.array([t for t, _ in commands])
    c_tips = np.array([robot.fk(np.array(q)).translation for _, q in commands])
    errors = []
    for t, q in measured[len(measured) // 10 :]:
        i = int(np.searchsorted(c_stamps, t - SERVO_NS, side='right')) - 1
        if i >= 0:
            errors.append(float(np.linalg.norm(robot.fk(np.array(q)).translation - c_tips[i])) * 1e3)
    return np.array(errors)


def tracking_ratio(rig: list[list[float]]) -> float:
    """Extent of the measured tip over ``SCALE`` x the stylus' extent (largest axis each), from RigState."""
    stylus = float(np.ptp(np.array(rig)[:, 3:], axis=0).max()) if rig else 0.0
    if stylus == 0.0:
        return float('nan')
    return float(np.ptp(np.array(rig)[:, :3], axis=0).max() / (SCALE * stylus))


class _Recorder(Node):
    """In-process probe: servo commands and measured joints with their stamps, the tips of RigState."""

    NAME = 'probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.commands: list[tuple[int, list[float]]] = []
        self.measured: list[tuple[int, list[float]]] = []
        self.rig: list[list[float]] = []
        joint = 'sensor_msgs/msg/JointState'
        ctx.create_subscription(joint, topics.ROBOT_SERVO_COMMAND, self._into(self.commands), depth=100)
        ctx.create_subscription(joint, topics.ROBOT_JOINT_STATES, self._into(self.measured), depth=100)
        ctx.create_subscription('dafoes_msgs/msg/RigState', topics.RIG_STATE, self._rig, depth=100)

    @staticmethod
    def _into(out: list[tuple[int, list[float]]]) -> Any:
        return lambda msg: out.append((stamp_to_ns(msg.header.stamp), [float(v) for v in msg.position]))

    def _rig(self, msg: Any) -> None:
        r, h = msg.robot_pose.position, msg.haptic_pose.position
        self.rig.append([r.x, r.y, r.z, h.x, h.y, h.z])


def in_process_reference(seconds: float) -> dict[str, float]:
    """The closed loop on the in-process host (simulated clock), the demo square of touch_x_sim."""
    logging.disable(logging.WARNING)  # the square's corners touch the box: clamps are logged
    try:
        loop = simulated_teleop(InProcessHost(), demo_motion(), teleop_parameters={'mapping.deadman': True})
        probe = loop.host.add_node(_Recorder)
        try:
            loop.host.run_for(seconds)
        finally:
            loop.close()
    finally:
        logging.disable(logging.NOTSET)
    errors = tracking(probe.commands, probe.measured)
    return {
        'tracking_median_mm': float(np.median(errors)),
        'tracking_p99_mm': float(np.percentile(errors, 99)),
        'tracking_ratio': tracking_ratio(probe.rig),
    }


def run_layout(
    layout: str,
    seconds: float,
    work: Path,
    checkpoint: Path,
    bags: Path,
    *,
    images: bool = True,
    hogs: bool = False,
    estimator: dict[str, object] | None = None,
) -> dict[str, Any]:
    """Run the whole graph in ``layout`` for ``seconds``, recording into ``bags``; its figures.
    ``estimator``: parameters of ``force_estimator`` over the overlay's."""
    work.mkdir(parents=True)
    before = {'touch_x_bridge': {'poll_rate_hz': 1000.0, 'publish_all': True}} if layout == 'before' else {}
    into: dict[str, dict[str, object]] = {'recorder': {'output_dir': str(bags / layout)},
                                          'force_estimator': dict(estimator or {})}
    if not images:  # the recorder's default topics but the raw frames (28 MB/s)
        kept = [(t, m) for t, m in zip(RECORDER_TOPICS, RECORDER_TYPES, strict=True) if t != IMAGE_TOPIC]
        into['recorder'] |= {'topics': [t for t, _ in kept], 'types': [m for _, m in kept]}
    overlay = sim_overlay(work, checkpoint, **before, **into)
    group = 'composed' if layout == 'composed' else 'separate'
    executor = 'single' if layout == 'before' else None
    nice = RIG_NICE if layout == 'composed' else 0
    hog_processes = cpu_hogs(os.cpu_count() or 1) if hogs else []
    with Graph(work) as graph:
        probe = graph.start(
            'probe', str(ROOT / 'tests' / 'rosgraph_probe.py'), str(work / 'probe.json'), *PROBED
        )
        subscriber = graph.start(
            'subscriber', str(ROOT / 'tests' / 'rosgraph_probe.py'), str(work / 'subscriber.json'), RIG_STATE
        )
        (recorder, estimator) = start_group(
            graph, 'apps', ('recorder', 'force_estimator'), 'separate', overlay, executor=executor
        )
        rig = start_group(graph, 'rig', RIG_NODES, group, overlay, nice=nice, executor=executor)
        wait_for(lambda: 'model from' in estimator.text() and 'recording' in recorder.text(), 120)
        time.sleep(1.0)
        (camera,) = start_group(graph, 'camera', ('camera',), 'separate', overlay, executor=executor)
        peers = start_peers(graph, overlay)
        time.sleep(5.0)  # connections up, arm settled
        measured = [p for p in graph.processes]
        live = LiveProbe(work / 'probe.json')
        cpu0, t0 = {p.name: cpu_seconds(p) for p in measured}, time.monotonic()
        loop0 = live.status('teleop')
        latency = MachineLatency(work / 'cyclictest.json', seconds)
        reports, end = [], time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:  # the estimator's 1 s reports, one every 5 s
            time.sleep(min(left, 5.0))
            reports.append(live.status('force_estimator'))
        cpu = {p.name: (cpu_seconds(p) - cpu0[p.name]) / (time.monotonic() - t0) for p in measured}
        window = window_figures(loop0, live.status('teleop'))
        machine = latency.result()
        died = graph.dead()
        ended = [p for p in graph.processes if p.popen.poll() is not None]
        last_words = {p.name: p.text().splitlines()[-15:] for p in ended}
        for p in [*peers, camera]:
            graph.stop(p)
        time.sleep(0.5)
        for p in [*rig, estimator, recorder, probe, subscriber]:
            graph.stop(p)
    stop_hogs(hog_processes)
    data = json.loads((work / 'probe.json').read_text())
    alone = json.loads((work / 'subscriber.json').read_text())
    window_ns = int(seconds * 1e9)
    rates = {
        topic: arrival_figures(data['arrivals'][topic], window_ns)
        for topic in PROBED[:-1]
        if not topic.startswith('/robot/')
    }
    rates[f'{RIG_STATE} alone'] = arrival_figures(alone['arrivals'][RIG_STATE], window_ns)
    logs = '\n'.join(p.text() for p in graph.processes)
    controller = data['diagnostic_values'].get('elfin_sim', {})
    teleop_values = data['diagnostic_values'].get('teleop', {})
    stamped = {t: list(zip(data['stamps'][t], data['values'][t], strict=True)) for t in PROBED if t in KEPT}
    errors = tracking(stamped['/robot/servo_command'], stamped['/robot/joint_states'])
    graph_cpu = {k: v for k, v in cpu.items() if k not in ('probe', 'subscriber')}
    return {
        'layout': layout,
        'seconds': seconds,
        'died': died,
        'last_words': last_words,
        'rates': rates,
        'faults': {
            'servo_timeouts': int(controller.get('servo_timeouts', -1)),
            'max_push_gap_s': controller.get('max_push_gap_s', ''),
        },
        'loop': {k: v for k, v in teleop_values.items() if k.startswith('loop_')},
        'holds': {k: v for k, v in teleop_values.items() if k.startswith('hold_')},
        'window': window,
        'machine_latency_ms': machine,
        'hogs': len(hog_processes),
        'tracking_median_mm': float(np.median(errors)) if errors.size else float('nan'),
        'tracking_p99_mm': float(np.percentile(errors, 99)) if errors.size else float('nan'),
        'tracking_ratio': tracking_ratio(data['values']['/rig/state']),
        'cpu_cores': cpu,
        'graph_cpu_cores': sum(graph_cpu.values()),
        'rig_and_peers_cpu_cores': sum(
            v for k, v in graph_cpu.items() if k not in ('recorder', 'force_estimator', 'camera')
        ),
        'realtime': 'SCHED_FIFO' in logs,
        'estimator': estimator_figures(reports),
    }


#: The estimator's timings (``/diagnostics``, ms) the report shows.
ESTIMATOR_TIMINGS = ('encode_ms', 'frame_to_estimate_ms', 'state_callback_ms', 'window_spacing_ms')


def estimator_figures(reports: list[dict[str, str]]) -> dict[str, Any]:
    """Over the estimator's sampled 1 s reports: the median of each timing's mean, the largest p99
    and max, and its settings."""
    out: dict[str, Any] = {'reports': len(reports)}
    for name in ESTIMATOR_TIMINGS:
        means = [float(r[f'{name}_mean']) for r in reports if f'{name}_mean' in r]
        if means:
            out[f'{name}_median_of_means'] = float(np.median(means))
            out[f'{name}_worst_p99'] = max(float(r[f'{name}_p99']) for r in reports if f'{name}_p99' in r)
            out[f'{name}_worst_max'] = max(float(r[f'{name}_max']) for r in reports if f'{name}_max' in r)
    for key in ('backend', 'encoder', 'encoder_threads'):
        values = {r[key].split(';')[0] for r in reports if key in r}
        if values:
            out[key] = ', '.join(sorted(values))
    counted = [r for r in reports if 'estimates' in r]
    for key in ('estimates', 'states_dropped', 'window_stretched'):  # counters since the start: their growth
        if len(counted) > 1:
            out[key] = int(counted[-1].get(key, 0)) - int(counted[0].get(key, 0))
    return out


def report(result: dict[str, Any], reference: dict[str, float]) -> None:
    """Print one layout's figures."""
    r = result
    print(f'\n== {r["layout"]} ({r["seconds"]:.0f} s){" died: " + str(r["died"]) if r["died"] else ""}')
    for name, lines in r['last_words'].items():
        print(f'  {name} ended on its own; its last lines:\n' + '\n'.join(f'    {line}' for line in lines))
    for topic, f in r['rates'].items():
        if 'rate_hz' in f:
            print(
                f'  {topic:26s} {f["rate_hz"]:7.1f} Hz  p50 {f["p50_ms"]:6.2f}  p99 {f["p99_ms"]:6.2f}  '
                f'max {f["max_ms"]:7.2f} ms'
            )
        else:
            print(f'  {topic:26s} {f["n"]} messages')
    print(
        f'  servo timeouts of the controller {r["faults"]["servo_timeouts"]} '
        f'(longest gap between pushes {r["faults"]["max_push_gap_s"]} s); CPU hogs {r["hogs"]}'
    )
    loop = r['loop']
    if loop:
        get = loop.get
        print(
            f'  servo loop ({get("loop_scheduling", "")}): period p99 {get("loop_period_p99_ms")} ms, '
            f'max {get("loop_period_max_ms")} ms, overruns {get("loop_overruns")} '
            f'in {get("loop_cycles")} cycles; longest late wake {get("loop_lateness_max_ms")} ms, '
            f'longest cycle {get("loop_work_max_ms")} ms'
        )
        print(f'  period histogram (ms:cycles): {loop.get("loop_period_histogram_ms")}')
        print(f'  slowest cycle, start-up included (ms): {loop.get("loop_slowest_cycle_ms")}')
        machine = r['machine_latency_ms']
        if isinstance(machine, dict):
            machine = ', '.join(f'{cpu} {ms:.3f} ms' for cpu, ms in sorted(machine.items()))
        print(f'  the machine itself (cyclictest, FIFO 51, 5 ms): longest wake-up latency {machine}')
        w = r['window']
        held = ', '.join(f'{k} {v}' for k, v in sorted(w['holds'].items())) or 'none'
        print(
            f'  measured window: {w["cycles"]} cycles, period p99 {w["p99_ms"]:.2f} ms, longest in the '
            f'{w["max_bin_ms"]:.2f} ms bin; cycles held: {held}'
        )
        holds = ', '.join(f'{k[5:]} {v}' for k, v in sorted(r['holds'].items()))
        print(f'  cycles the loop held the arm (by cause, whole run, start-up included): {holds or "none"}')
    est = r['estimator']
    timings = '; '.join(
        f'{name} mean {est[f"{name}_median_of_means"]:.2f}, p99 {est[f"{name}_worst_p99"]:.2f}, '
        f'max {est[f"{name}_worst_max"]:.2f}'
        for name in ESTIMATOR_TIMINGS
        if f'{name}_median_of_means' in est
    )
    print(
        f'  force_estimator ({est.get("backend", "?")}; encoder {est.get("encoder", "?")}, '
        f'{est.get("encoder_threads", "?")} threads), '
        f'over {est["reports"]} of its 1 s reports (median of the means, the worst p99 and max, ms): '
        f'{timings or "no timings"}; estimates {est.get("estimates", "?")}, '
        f'of them with a stretched window {est.get("window_stretched", "?")}, '
        f'states dropped {est.get("states_dropped", "?")} (between the first and the last report)'
    )
    base = reference['tracking_median_mm']
    ratio = f'the in-process loop: {base:.3f} mm'
    if base > 0:
        ratio = f'{r["tracking_median_mm"] / base:.2f}x the in-process loop'
    print(
        f'  tracking error median {r["tracking_median_mm"]:.3f} mm, p99 {r["tracking_p99_mm"]:.3f} mm '
        f'({ratio}); tracking ratio {r["tracking_ratio"]:.3f}'
    )
    if not r['tracking_ratio'] > 0.5:
        print('  WARNING: the arm did not follow the stylus: this run measured no teleoperation')
    cpu = ', '.join(f'{k} {v:.3f}' for k, v in sorted(r['cpu_cores'].items(), key=lambda kv: -kv[1]))
    print(
        f'  CPU (cores): graph {r["graph_cpu_cores"]:.3f} '
        f'(rig + peers {r["rig_and_peers_cpu_cores"]:.3f}); {cpu}'
        f'{"; servo loop SCHED_FIFO" if r["realtime"] else ""}'
    )


def main() -> int:
    """Run the layouts, print them side by side with the in-process reference."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument(
        '--duration', type=float, default=300.0, help='seconds for composed (default: %(default)s)'
    )
    parser.add_argument(
        '--baseline-duration',
        type=float,
        default=60.0,
        help='seconds for the other layouts (default: %(default)s)',
    )
    parser.add_argument(
        '--layouts',
        nargs='+',
        default=['before', 'separate', 'composed'],
        choices=['before', 'separate', 'composed'],
    )
    parser.add_argument('--json', type=Path, help='also write the figures here')
    parser.add_argument('--no-images', action='store_true', help='the recorder leaves out the raw frames')
    parser.add_argument('--bag-dir', type=Path, help='recorder output (default: a temporary folder)')
    parser.add_argument('--hogs', action='store_true', help='one normal-priority CPU hog per core beside')
    parser.add_argument(
        '--checkpoint', type=Path, help="the estimator's model (default: a small random FC written here)"
    )
    parser.add_argument(
        '--paper-size',
        choices=['rvit', 'rcnn'],
        help='instead, this model at its paper size (random weights: speed only) on OpenVINO int8, '
        'the settings that meet the live targets alone (docs/live_estimator.md)',
    )
    parser.add_argument('--encoder', choices=['thread', 'process'], default='thread',
                        help='with --paper-size')
    parser.add_argument('--encoder-threads', type=int, default=2, help='with --paper-size')
    args = parser.parse_args()
    reason = missing_environment()
    if reason is not None:
        print(f'bench_ros_graph: {reason}', file=sys.stderr)
        return 1
    from tests.test_inference_live import write_checkpoint

    reference = in_process_reference(20.0)
    print(
        f'in-process closed loop (simulated clock, 20 s): tracking error median '
        f'{reference["tracking_median_mm"]:.3f} mm, p99 {reference["tracking_p99_mm"]:.3f} mm; '
        f'tracking ratio {reference["tracking_ratio"]:.3f}'
    )
    results = []
    with tempfile.TemporaryDirectory(prefix='bench_ros_graph_') as tmp:
        # the nodes run in folders of their own: a relative path would not reach them
        checkpoint = args.checkpoint.resolve() if args.checkpoint else write_checkpoint(Path(tmp), 'fc')
        estimator: dict[str, object] = {}
        if args.paper_size:
            from bench_live_estimator import speed_only_int8
            from bench_live_estimator import write_checkpoint as paper_checkpoint

            from dafoes_ros.learning.inference import export

            os.environ[export.CACHE_ENV] = str(Path(tmp) / 'encoders')  # the nodes inherit it
            checkpoint = paper_checkpoint(Path(tmp), args.paper_size)
            speed_only_int8(checkpoint)
            estimator = {'backend': 'openvino', 'int8': True, 'encoder': args.encoder,
                         'encoder_threads': args.encoder_threads}
            print(f'estimator: {args.paper_size} at its paper size, random weights, {estimator}')
        for layout in args.layouts:
            seconds = args.duration if layout == 'composed' else args.baseline_duration
            bags = args.bag_dir or Path(tmp) / 'bags'
            results.append(
                run_layout(
                    layout,
                    seconds,
                    Path(tmp) / layout,
                    checkpoint,
                    bags,
                    images=not args.no_images,
                    hogs=args.hogs,
                    estimator=estimator,
                )
            )
            shutil.rmtree(bags / layout, ignore_errors=True)  # 28 MB/s of camera frames
            report(results[-1], reference)
    if args.json:
        args.json.write_text(json.dumps({'reference': reference, 'layouts': results}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
