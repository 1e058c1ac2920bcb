"""The simulated rig as a real ROS 2 graph: every node a process (or composed) over Fast DDS.

Needs the environment of ``make ros-env`` (see tests/rosgraph.py); ``make test`` builds it and
sets ``DAFOES_REQUIRE_ROS=1``, so there a missing environment fails instead of skipping.
Functional checks only: rates, latency and CPU are measured by benchmarks/bench_ros_graph.py.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from dafoes_ros.learning.data import VisualConfig
from tests.rosgraph import (
    RIG_NICE,
    RIG_NODES,
    ROOT,
    SIM_CAMERA_EXTRINSICS,
    Graph,
    LiveProbe,
    Process,
    cpu_hogs,
    missing_environment,
    node_params,
    realtime_allowed,
    sim_overlay,
    start_group,
    start_peers,
    stop_hogs,
    wait_for,
)
from tests.rosgraph_probe import TOPICS as PROBE_TOPICS

pytestmark = pytest.mark.ros_graph


#: Niceness of the estimator (teleop.launch.py's estimator_nice default).
ESTIMATOR_NICE = 5
#: Seconds the rig servos with the whole graph running (counted by the loop's own cycles).
RUN_S = 8.0
#: Topics the default recorder config records (config/recorder.yaml).
RECORDED = (
    '/rig/state',
    '/force/compensated',
    '/camera/color/image_raw',
    '/camera/color/camera_info',
    '/tf_static',
)
#: The recorded topics the composed rig publishes.
RIG_RECORDED = ('/rig/state', '/force/compensated')
#: What the probe listens to: every topic but the servo command, which therefore stays inside the
#: composed rig process, and the image, which then has the recorder as its only subscriber: a
#: publisher sends nothing before its first subscriber matched, so the bag must hold exactly what
#: the camera sent.
PROBED = tuple(t for t in PROBE_TOPICS if t not in ('/robot/servo_command', '/camera/color/image_raw'))
#: One normal-priority CPU hog per core beside the graph (DAFOES_GRAPH_HOGS=1), and the shipped
#: R-ViT instead of a small random R-CNN (DAFOES_GRAPH_RVIT=1): the rig as it is used, which this
#: 2-core machine does not sustain yet (docs/realtime.md); off in `make test`.
HOGS = os.environ.get('DAFOES_GRAPH_HOGS', '0') == '1'
RVIT = os.environ.get('DAFOES_GRAPH_RVIT', '0') == '1'
#: Rate of the simulated Touch X in this test (see the session fixture).
TOUCH_X_SIM_RATE_HZ = 250.0
#: The model the graph estimates with: the shipped R-ViT (models/README.md).
SHIPPED_RVIT = ROOT / 'models' / 'rvit-mixed.pt'
#: A quarter of the rig's frame size: the functional checks are the same, and the bag stays
#: small (full frames and 5-minute runs: benchmarks/bench_ros_graph.py).
SMALL_CAMERA = {'width': 320, 'height': 240, 'cx': 159.5, 'cy': 119.5}
# The simulated Touch X sends at 250 Hz, not the device's 1 kHz: the bridge publishes the newest
# sample at 200 Hz either way, and at 1 kHz the Python stand-in and its decoding take a third of
# this machine's 2 cores at real-time priority (a peer stands in for another machine; it is
# not what is under test). benchmarks/bench_ros_graph.py runs it at 1 kHz.
SIM_HAPTIC = {'sender': {'rate_hz': TOUCH_X_SIM_RATE_HZ}}


@pytest.fixture(scope='module')
def ros_ready() -> None:
    reason = missing_environment()
    if reason is not None:
        if os.environ.get('DAFOES_REQUIRE_ROS') == '1':
            pytest.fail(f'DAFOES_REQUIRE_ROS=1 but {reason}')
        pytest.skip(reason)


def rcnn_checkpoint(directory: Path) -> Path:
    """A small, randomly initialised RCNN checkpoint whose pipeline zooms towards the tool tip:
    the estimator needs frames (its worker thread) and the calibration (CameraInfo and the
    latched /tf_static from the camera process)."""
    sys.path.insert(0, str(ROOT / 'tests'))
    from tests.test_inference_live import write_checkpoint

    return write_checkpoint(directory, 'rcnn', visual=VisualConfig(crop=200, size=32, zoom=1.5))


def start_estimator(graph: Graph, overlay: Path) -> Process:
    """``force_estimator`` in a process of its own at :data:`ESTIMATOR_NICE`, as the launch file starts it."""
    niced = ('--nice', str(ESTIMATOR_NICE))
    return graph.start('force_estimator', 'compose', 'force_estimator', *niced,
                       params=node_params('force_estimator', overlay))  # fmt: skip


@pytest.fixture(scope='module')
def session(ros_ready: None, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """Run the simulated graph once as the launch file does — recorder, estimator (niced), camera
    alone, the rig composed, the peers a process each — with :data:`HOGS` and :data:`RVIT`."""
    work = tmp_path_factory.mktemp('graph')
    refused = realtime_allowed()
    if refused is not None:
        print(f'real-time priority refused here ({refused}): the graph runs without the CPU hogs')
    model = SHIPPED_RVIT if RVIT else rcnn_checkpoint(work)
    overlay = sim_overlay(work, model, camera={'camera': SMALL_CAMERA}, touch_x_sim=SIM_HAPTIC)
    probe_out = work / 'probe.json'
    live = LiveProbe(probe_out)
    hogs = []
    with Graph(work) as graph:
        probe = graph.start('probe', str(ROOT / 'tests' / 'rosgraph_probe.py'), str(probe_out), *PROBED)
        recorder = graph.start('recorder', 'recorder', params=node_params('recorder', overlay))
        ready = wait_for(lambda: live.status('recorder') != {}, 60)  # up and discovered
        hogs = cpu_hogs(os.cpu_count() or 1) if refused is None and HOGS else []
        try:
            # The rig at teleop.launch.py's rig_nice; its servo loop: a SCHED_FIFO process of its own.
            (rig,) = start_group(graph, 'rig', RIG_NODES, 'composed', overlay, nice=RIG_NICE)
            # The rig publishes its state and force once the peers are up: the recorder must have
            # matched its publishers by then (what a publisher sends before is never delivered).
            matched = wait_for(lambda: all(int(live.status('recorder').get(f'{t}.publishers', 0)) >= 1
                                           for t in RIG_RECORDED), 60)  # fmt: skip
            camera = graph.start('camera', 'camera', params=node_params('camera', overlay))
            peers = start_peers(graph, overlay)  # a process each: they stand in for other machines
            # active: the loop may servo (how much it follows the stylus is reported, not awaited)
            servoing = wait_for(lambda: live.status('teleop').get('lifecycle') == 'active', 90)
            # The estimator joins a running graph: the camera pose reaches it only as /tf_static's
            # latched sample (and the recorder is the camera's first subscriber, so the bag holds
            # every frame the camera published).
            estimator = start_estimator(graph, overlay)
            estimating = wait_for(lambda: live.arrivals('/force/estimated') >= 50, 120)
            def cycles() -> int:
                return int(live.status('teleop').get('loop_cycles', 0))

            start = cycles()
            ran = wait_for(lambda: cycles() - start >= RUN_S * 200, 60)
            died = graph.dead()
            status: dict[str, int | None] = {}
            for p in [*peers, camera]:
                status[p.name] = graph.stop(p)
            status[estimator.name] = graph.stop(estimator)
            status[rig.name] = graph.stop(rig)
        finally:
            stop_hogs(hogs)
        status[recorder.name] = graph.stop(recorder)  # last: every message sent is acknowledged first
        status[probe.name] = graph.stop(probe)
        yield {
            'work': work,
            'ready': {'recorder': ready, 'matched': matched, 'servoing': servoing, 'estimating': estimating,
                      'ran': ran},
            'hogs': len(hogs),
            'died': died,
            'status': status,
            'processes': {p.name: p for p in graph.processes},
            'probe': json.loads(probe_out.read_text()),
            'bag': work / 'bags' / 'session',
        }


def published(processes: dict[str, Process]) -> dict[str, int]:
    """Messages per topic that the nodes logged at shutdown, over all processes."""
    total: dict[str, int] = {}
    for p in processes.values():
        for topic, n in p.published().items():
            total[topic] = total.get(topic, 0) + n
    return total


def test_every_process_ran_and_stopped_cleanly_on_sigint(session: dict[str, Any]) -> None:
    assert all(session['ready'].values()), session['ready']
    assert session['died'] == []
    assert session['status'] == dict.fromkeys(session['status'], 0)
    for name, process in session['processes'].items():
        text = process.text()
        assert 'Traceback' not in text and '[FATAL]' not in text, f'{name}:\n{text[-2000:]}'


def test_every_custom_message_type_crosses_process_boundaries(session: dict[str, Any]) -> None:
    arrivals = session['probe']['arrivals']
    sent = published(session['processes'])
    for topic in ('/haptic/state', '/rig/state', '/forceps/state', '/forceps/command'):
        assert len(arrivals[topic]) > 0.5 * sent[topic] > 0, topic
    haptic = np.array(session['probe']['values']['/haptic/state'])
    assert np.isfinite(haptic).all() and np.ptp(haptic, axis=0).max() > 1e-3  # the stylus moved


def test_the_estimated_force_is_published(session: dict[str, Any]) -> None:
    assert len(session['probe']['arrivals']['/force/estimated']) >= 50
    assert session['probe']['diagnostics']['force_estimator'].startswith('0:')
    log = session['processes']['force_estimator'].text()
    assert 'encoder thread' in log and 'tool-tip zoom on' in log  # calibrated from another process


def test_the_servo_loop_runs_apart_and_every_dropped_cycle_is_surfaced(session: dict[str, Any]) -> None:
    # The loop runs in a SCHED_FIFO process of its own; what it could not keep is counted where
    # it happens (the controller's servo timeouts on the wall clock, the loop's overruns) and
    # seen by the rig: each timeout makes the next PushServoJ fail, which the client counts (on
    # time or late). The figures are printed: on this 2-core
    # machine the whole simulated graph (Python peers, the estimator) does not leave the loop zero
    # misses (docs/realtime.md).
    print(f'CPU hogs beside the graph: {session["hogs"]}')
    values = session['probe']['diagnostic_values']
    teleop, controller, link = values['teleop'], values['elfin_sim'], values['elfin3']
    print('servo loop:', {k: v for k, v in teleop.items() if k.startswith(('loop_', 'hold_', 'late_'))})
    print('controller:', {k: v for k, v in controller.items() if 'gap' in k or 'timeout' in k})
    assert teleop['lifecycle'] == 'active' and teleop['loop_process'] == 'own'
    assert teleop['loop_scheduling'].startswith('SCHED_FIFO') == (realtime_allowed() is None)
    assert int(teleop['loop_cycles']) >= RUN_S * 200
    # each drop is counted on both sides: the controller's timeouts, and on the rig the Fail reply
    # of the next push or, when the link was lost meanwhile (late replies), its reconnect
    surfaced = int(link['fail_replies']) > 0 or int(link['connects']) > 1
    assert int(controller['servo_timeouts']) == 0 or surfaced, (link, controller)
    assert len(session['probe']['arrivals']['/robot/joint_states']) > 0


def test_the_bag_holds_every_message_published_on_its_topics(session: dict[str, Any]) -> None:
    from tests.bagcheck import bag_info, mcap_messages, topic_counts

    bag = session['bag']
    info = bag_info(bag)  # metadata.yaml written: the bag was closed
    in_bag = topic_counts(mcap_messages(bag))
    sent = published(session['processes'])
    assert info['message_count'] == sum(in_bag.values())
    assert {t: in_bag.get(t, 0) for t in RECORDED} == {t: sent[t] for t in RECORDED}
    assert min(in_bag['/rig/state'], in_bag['/force/compensated']) > 0.25 * RUN_S * 200
    assert in_bag['/camera/color/image_raw'] > 0.25 * RUN_S * 30 and in_bag['/tf_static'] == 1


def test_the_bag_converts_and_carries_the_camera_extrinsics(session: dict[str, Any]) -> None:
    out = session['work'] / 'scenes'
    dafoes = Path(sys.executable).parent / 'dafoes'
    run = subprocess.run(
        [str(dafoes), 'bag2dataset', str(session['bag']), '--out', str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    (scene,) = [p for p in out.iterdir() if p.is_dir()]
    meta = yaml.safe_load((scene / 'scene.yaml').read_text())
    pose = np.array(meta['camera_extrinsics']['T_base_camera']).reshape(4, 4)
    assert pose[:3, 3] == pytest.approx(SIM_CAMERA_EXTRINSICS['xyz'])
    assert pose[:3, :3] == pytest.approx(np.diag([1.0, -1.0, -1.0]))  # 180 deg about x: looking down
    labels = (scene / 'labels.csv').read_text().splitlines()
    assert len(labels) > 0.25 * RUN_S * 200 and math.isfinite(float(labels[-1].split(',')[-1]))


# -- bad input and faults on the real graph --------------------------------------------------


@pytest.fixture
def graph(ros_ready: None, tmp_path: Path) -> Iterator[Graph]:
    with Graph(tmp_path) as g:
        yield g


def _diagnostics_probe(graph: Graph) -> Process:
    probe = graph.start('probe', str(ROOT / 'tests' / 'rosgraph_probe.py'), str(graph.workdir / 'probe.json'))
    time.sleep(2.0)  # up and discovered before the process under test starts
    return probe


def _stopped_probe(graph: Graph, probe: Process) -> dict[str, Any]:
    assert graph.stop(probe) == 0
    data: dict[str, Any] = json.loads((graph.workdir / 'probe.json').read_text())
    return data


def test_a_missing_message_type_stops_the_recorder_clearly_and_leaves_no_bag(graph: Graph) -> None:
    # The product environment without the test underlay: tf2_msgs/msg/TFMessage is not there.
    graph.env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in graph.env['AMENT_PREFIX_PATH'].split(os.pathsep) if 'test_support' not in p
    )
    graph.env['PYTHONPATH'] = os.pathsep.join(
        p for p in graph.env['PYTHONPATH'].split(os.pathsep) if 'test_support' not in p
    )
    probe = _diagnostics_probe(graph)
    overlay = sim_overlay(graph.workdir, None)
    recorder = graph.start('recorder', 'recorder', params=node_params('recorder', overlay))
    assert recorder.popen.wait(60) == 1
    text = recorder.text()
    assert "message type 'tf2_msgs/msg/TFMessage' is not available to rclpy" in text, text
    assert 'Traceback' not in text
    assert not (graph.workdir / 'bags').exists()  # no empty bag folder left behind
    status = _stopped_probe(graph, probe)['diagnostics'].get('recorder', '')
    assert status.startswith('2:stopped:') and 'tf2_msgs/msg/TFMessage' in status


def test_a_wrong_parameter_file_names_the_parameter_and_the_file(graph: Graph) -> None:
    wrong = graph.workdir / 'teleop_wrong.yaml'
    wrong.write_text('teleop:\n  ros__parameters:\n    period_s: 5\n')  # an integer for a double
    probe = _diagnostics_probe(graph)
    teleop = graph.start('teleop', 'teleop', params=[ROOT / 'config' / 'teleop.yaml', wrong])
    assert teleop.popen.wait(60) == 1
    text = teleop.text()
    assert 'period_s' in text and str(wrong) in text and 'double' in text, text
    assert _stopped_probe(graph, probe)['diagnostics'].get('teleop', '').startswith('2:stopped:')


def test_teleop_started_before_its_controller_configures_once_it_is_up_and_reconnects(graph: Graph) -> None:
    # launch starts every process at once: the autostarting teleop retries configure until the
    # controller answers, then its Elfin3 I/O thread reconnects a lost link (the loop holds meanwhile).
    overlay = sim_overlay(graph.workdir, None)
    probe_out = graph.workdir / 'probe.json'
    live = LiveProbe(probe_out)
    probe = graph.start('probe', str(ROOT / 'tests' / 'rosgraph_probe.py'), str(probe_out), '/diagnostics')
    assert wait_for(lambda: live.snapshot()['arrivals'] != {}, 30)
    teleop = graph.start('teleop', 'teleop', params=node_params('teleop', overlay))
    # (spawning the servo process takes seconds on a loaded 2-core machine)
    assert wait_for(lambda: 'configure failed' in live.status('teleop').get('last_error', ''), 90)
    assert live.status('teleop')['lifecycle'] == 'unconfigured'
    peer = graph.start('elfin_sim', 'elfin_sim', params=node_params('elfin_sim', overlay))
    assert wait_for(lambda: live.status('teleop').get('lifecycle') == 'active', 90), teleop.text()
    assert wait_for(lambda: int(live.status('elfin3').get('connects', '0')) >= 1, 30)
    before = int(live.status('elfin3')['connects'])
    assert graph.stop(peer) == 0  # the controller goes away ...
    assert wait_for(lambda: live.status('elfin3').get('state') == 'lost', 30), live.status('elfin3')
    graph.start('elfin_sim_again', 'elfin_sim', params=node_params('elfin_sim', overlay))
    reconnected = wait_for(lambda: int(live.status('elfin3').get('connects', '0')) > before, 60)
    assert reconnected, live.status('elfin3')
    assert wait_for(lambda: live.status('elfin3').get('state') == 'connected', 60)
    assert live.status('teleop')['lifecycle'] == 'active'
    assert int(live.status('teleop').get('hold_not_connected', '0')) > 0  # held while the link was down
    assert graph.dead() == ['elfin_sim (exit 0)']
    assert graph.stop(probe) == 0


# -- the managed Elfin3 driver ----------------------------------------------------------------

#: The target the commander publishes (rad), and how fast the simulated controller moves its
#: joints (rad/s): 13 s or more from the home pose of config/sim.yaml, so that the arm is still on
#: its way when the driver is deactivated and holds short of the target.
DRIVER_TARGET = np.array([0.3, 0.4, 1.4, -0.3, 1.8, 0.3])
SLOW_ELFIN_SIM = {'sim': {'max_velocity_rad_s': [0.02] * 6}, 'diagnostics_period_s': 0.25}


def _rad(status: dict[str, str], key: str) -> np.ndarray:
    """A joint vector of the simulated controller's status (``joints_rad``, ``target_rad``)."""
    return np.array([float(q) for q in status[key].split()])


def _lifecycle(graph: Graph, *transitions: str) -> list[str]:
    """Run the installed ``lifecycle elfin_driver TRANSITION...`` to its end (exit status 0); its lines."""
    run = graph.start(f'lifecycle_{"_".join(transitions)}', 'lifecycle', 'elfin_driver', *transitions)
    assert run.popen.wait(60) == 0, run.text()
    return run.text().splitlines()


def test_the_elfin_driver_servos_only_while_active_as_the_lifecycle_command_sets_it(graph: Graph) -> None:
    # launch/elfin_driver.launch.py sim:=true with autostart off: the driver waits unconfigured
    # while a controller of the user's own already publishes a target; `lifecycle` drives it.
    commander = {'positions': DRIVER_TARGET.tolist(), 'rate_hz': 50.0}
    driver_params = {'autostart': False, 'diagnostics_period_s': 0.25}
    overlay = sim_overlay(graph.workdir, None, elfin_sim=SLOW_ELFIN_SIM, elfin_driver=driver_params,
                          servo_commander=commander)  # fmt: skip
    probe_out = graph.workdir / 'probe.json'
    live = LiveProbe(probe_out)
    joint_states = '/robot/joint_states'
    probe = str(ROOT / 'tests' / 'rosgraph_probe.py')
    graph.start('probe', probe, str(probe_out), '/diagnostics', joint_states)
    assert wait_for(lambda: live.snapshot()['arrivals'] != {}, 30)
    graph.start('elfin_sim', 'elfin_sim', params=node_params('elfin_sim', overlay))
    driver_process = graph.start('elfin_driver', 'elfin_driver', params=node_params('elfin_driver', overlay))

    def driver() -> dict[str, str]:
        return live.status('elfin3')

    def sim() -> dict[str, str]:
        return live.status('elfin_sim')

    assert wait_for(lambda: driver().get('lifecycle') == 'unconfigured' and sim() != {}, 60), graph.dead()
    home = _rad(sim(), 'joints_rad')
    graph.start('servo_commander', str(ROOT / 'tests' / 'rosgraph_commander.py'), params=[overlay])
    # not configured: the commands are counted, never pushed; the controller is not even connected
    assert wait_for(lambda: int(driver().get('inactive_commands', 0)) >= 10, 30), driver()
    unconfigured, idle = driver(), sim()
    assert unconfigured['lifecycle'] == 'unconfigured'
    assert unconfigured['commands'] == unconfigured['inactive_commands']
    assert unconfigured['servo_pushes'] == '0' and live.arrivals(joint_states) == 0
    assert idle['pushes'] == '0' and idle['connections'] == '0' and idle['mode'] == 'idle'
    assert _rad(idle, 'joints_rad').tolist() == home.tolist()

    assert '/elfin_driver: active' in _lifecycle(graph, 'configure', 'activate')

    def servoing() -> bool:  # the target reached the controller, and the arm is on its way
        status = sim()
        if status.get('mode') != 'servo':
            return False
        on_its_way = np.abs(_rad(status, 'joints_rad') - home).max() > 0.01
        return on_its_way and np.allclose(_rad(status, 'target_rad'), DRIVER_TARGET, atol=1e-4)

    assert wait_for(servoing, 30), (sim(), driver())
    assert driver()['lifecycle'] == 'active' and live.arrivals(joint_states) > 0
    progress = (_rad(sim(), 'joints_rad') - home) / (DRIVER_TARGET - home)
    assert ((progress > 0) & (progress < 1)).all(), progress  # every joint towards its target

    assert '/elfin_driver: inactive' in _lifecycle(graph, 'deactivate')

    def settled() -> bool:  # every push the driver made arrived, and the controller left online control
        d, s = driver(), sim()
        arrived = d.get('servo_pushes') == s.get('pushes')
        return arrived and d.get('lifecycle') == 'inactive' and s.get('mode') == 'idle'

    assert wait_for(settled, 30), (sim(), driver())
    held, inactive = sim(), driver()
    # a second later (the controller's own clock) and with more commands received: no push, no motion
    assert wait_for(lambda: float(sim()['time_s']) > float(held['time_s']) + 1.0, 30)
    more = int(inactive['inactive_commands']) + 10
    assert wait_for(lambda: int(driver()['inactive_commands']) >= more, 30), driver()
    later, still = sim(), driver()
    assert later['pushes'] == held['pushes'] == still['servo_pushes'], (later, still)
    assert later['mode'] == 'idle'
    assert _rad(later, 'joints_rad').tolist() == _rad(held, 'joints_rad').tolist()  # the arm holds ...
    progress = (_rad(later, 'joints_rad') - home) / (DRIVER_TARGET - home)
    assert ((progress > 0) & (progress < 0.9)).all(), progress  # ... short of the target

    assert _lifecycle(graph, 'get')[-1] == '/elfin_driver: inactive'
    assert 'Traceback' not in driver_process.text()
    stopped = graph.stop_all()  # the lifecycle commands ended with 0 already
    assert stopped == dict.fromkeys(stopped, 0), stopped
    measured = json.loads(probe_out.read_text())['values'][joint_states][-1]
    assert measured == pytest.approx(_rad(later, 'joints_rad'), abs=1e-4)  # still published, held


# -- the closed haptic loop ------------------------------------------------------------------

#: FEEDBACKs the simulated Touch X must have received before the loop is judged (5 s at 200 Hz).
FEEDBACK_COUNT = 1000
#: Bounds on the feedback's age at the device, from a STATE leaving the Touch X to the FEEDBACK
#: that answers it arriving there (the bridge, teleop, the estimator, two DDS hops, the TCP link
#: both ways): the median within the estimator's own staleness bound (feedback.stale_timeout_s,
#: 50 ms: an older estimate renders zero there), the p99 within the device's (the sender's
#: feedback_timeout_s, 100 ms). Measured on this 2-core machine with the whole graph, over seven
#: runs of about 1000 FEEDBACKs: median 12-20 ms, p99 20-68 ms, max 28-348 ms (one stall); the
#: tail is the estimates the estimator itself found stale, sent as zeros with their stamp.
FEEDBACK_AGE_P50_MS = 50.0
FEEDBACK_AGE_P99_MS = 100.0
#: What the estimator renders at most (config/force_estimator.yaml: feedback.max_force_n), and the
#: device's own clamp (config/touch_x_sim.yaml: sender.max_force_n).
FEEDBACK_MAX_N = 1.5
DEVICE_MAX_N = 3.0


def test_the_force_feedback_reaches_the_touch_x_fresh_and_within_its_clamp(graph: Graph) -> None:
    # The rig graph with feedback on: every estimate goes back to the simulated Touch X, scaled up
    # so that the estimator's 1.5 N clamp acts (the bridge and the device clamp at 3 N only). The
    # frames are encoded in a worker process of the estimator's (spawned from the node's process), on
    # two threads of its own while the state path keeps one.
    model = rcnn_checkpoint(graph.workdir)
    estimator = {'feedback_enabled': True, 'feedback': {'scale': 2.0}, 'encoder': 'process',
                 'encoder_threads': 2}
    overlay = sim_overlay(graph.workdir, model, camera={'camera': SMALL_CAMERA}, touch_x_sim=SIM_HAPTIC,
                          force_estimator=estimator)  # fmt: skip
    probe_out = graph.workdir / 'probe.json'
    live = LiveProbe(probe_out)
    graph.start('probe', str(ROOT / 'tests' / 'rosgraph_probe.py'), str(probe_out), '/diagnostics')
    assert wait_for(lambda: live.snapshot()['arrivals'] != {}, 30)
    start_group(graph, 'rig', RIG_NODES, 'composed', overlay, nice=RIG_NICE)
    graph.start('camera', 'camera', params=node_params('camera', overlay))
    start_peers(graph, overlay)
    start_estimator(graph, overlay)

    def device() -> dict[str, str]:
        return live.status('touch_x_sim')

    arrived = wait_for(lambda: int(device().get('feedback', 0)) >= FEEDBACK_COUNT, 90)
    values, estimated = device(), live.status('force_estimator')
    assert arrived, (values, estimated, graph.dead())
    ages = {k: values[k] for k in values if k.startswith('feedback_age')}
    print('feedback at the Touch X:', ages, {k: values[k] for k in ('feedback', 'feedback_stale')})
    print('estimator feedback:', {k: v for k, v in estimated.items() if k.startswith('feedback_')})
    print('rendered:', {k: v for k, v in values.items() if k.endswith('_N')})
    assert estimated['encoder'] == 'process' and estimated['encoder_state'] == 'running', estimated
    assert int(estimated['encoder_exits']) == 0 and int(estimated['encoder_pid']) > 0
    assert estimated['encoder_threads'] == '2'
    assert int(values['feedback_unmatched']) == 0  # every FEEDBACK names a STATE the device sent
    assert int(values['feedback_age_samples']) >= FEEDBACK_COUNT
    assert float(values['feedback_age_p50_ms']) < FEEDBACK_AGE_P50_MS, ages
    assert float(values['feedback_age_p99_ms']) < FEEDBACK_AGE_P99_MS, ages
    assert int(estimated.get('feedback_clamped', 0)) > 0  # the clamp acted ...
    assert 0.0 < float(values['feedback_force_max_N']) <= FEEDBACK_MAX_N + 1e-4  # ... and held to the device
    # What the device renders is the command through its passivity controller, whose dampers act
    # along the stylus velocity (the demo square moves it): more than the command while it moves,
    # up to the device's own clamp.
    assert 0.0 < float(values['rendered_force_max_N']) <= DEVICE_MAX_N + 1e-4
    assert graph.dead() == []
    assert all(code == 0 for code in graph.stop_all().values())
