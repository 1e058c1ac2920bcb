"""The force_estimator node on the in-process host, fed by the synthetic source."""

from __future__ import annotations

import dataclasses
import logging
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dafoes_ros.core.haptic_feedback import HapticFeedback, HapticFeedbackConfig
from dafoes_ros.core.kinematics import as_se3
from dafoes_ros.devices.common import Level
from dafoes_ros.errors import ModelError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.formats.scene import rig_state_vector
from dafoes_ros.learning.evaluation.contact import NOISE_KEY
from dafoes_ros.learning.inference import LiveForceEstimator, export
from dafoes_ros.learning.inference.frame_encoder import ThreadedEncoder
from dafoes_ros.learning.inference.ood import IMAGE_LIMIT
from dafoes_ros.learning.models import FORMAT_VERSION, load_checkpoint, save_checkpoint
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.force_estimator import ForceEstimator, ForceEstimatorConfig
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode
from tests.test_inference_live import write_checkpoint

ROOT = Path(__file__).resolve().parents[1]
SOURCE_STATE, SOURCE_IMAGE = '/source/state', '/source/image'
SOURCE = {'camera.width': 96, 'camera.height': 64, 'state_topic': SOURCE_STATE, 'image_topic': SOURCE_IMAGE}
MAX_FEEDBACK_N = 0.2
FEEDBACK = {'feedback_enabled': True, 'feedback.scale': 1.0, 'feedback.max_force_n': MAX_FEEDBACK_N,
            'feedback.dead_band_n': 0.0, 'device': 'cpu'}


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_checkpoint(tmp_path_factory.mktemp('ckpt'))


class Relay(Node):
    """Forwards the source's state and frames to the estimator's topics while switched on,
    and records, in delivery order, what it forwarded and what the estimator published."""

    NAME = 'relay'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.forward = {'state': True, 'image': True}
        self.log: list[tuple[str, int, Any]] = []
        self._pubs = {
            'state': ctx.create_publisher('dafoes_msgs/msg/RigState', topics.RIG_STATE),
            'image': ctx.create_publisher('sensor_msgs/msg/Image', topics.CAMERA_IMAGE),
        }
        ctx.create_subscription('dafoes_msgs/msg/RigState', SOURCE_STATE, lambda m: self._relay('state', m))
        ctx.create_subscription('sensor_msgs/msg/Image', SOURCE_IMAGE, lambda m: self._relay('image', m))
        for kind, topic in (('estimate', topics.FORCE_ESTIMATED), ('feedback', topics.HAPTIC_FEEDBACK)):
            ctx.create_subscription('geometry_msgs/msg/WrenchStamped', topic, self._recorder(kind))

    def _recorder(self, kind: str) -> Callable[[Any], None]:
        return lambda msg: self.log.append((kind, self.ctx.now_ns(), msg))

    def _relay(self, kind: str, msg: Any) -> None:
        if self.forward[kind]:
            self.log.append((kind, self.ctx.now_ns(), msg))
            self._pubs[kind].publish(msg)

    def publish(self, kind: str, msg: Any) -> None:
        """Publish ``msg`` as if it came from the source (deliver with ``host.spin_once``)."""
        self._pubs[kind].publish(msg)

    def entries(self, kind: str) -> list[tuple[int, Any]]:
        return [(t, m) for k, t, m in self.log if k == kind]


_HOSTS: list[InProcessHost] = []


@pytest.fixture(autouse=True)
def _hosts_shut_down() -> Iterator[None]:
    """Every host :func:`rig` made is shut down after its test: no encoder thread outlives it."""
    yield
    while _HOSTS:
        _HOSTS.pop().shutdown()


def rig(checkpoint: Path, **params: Any) -> tuple[InProcessHost, ForceEstimator, Relay]:
    host = InProcessHost()
    _HOSTS.append(host)
    host.add_node(SyntheticSourceNode, parameters=SOURCE)
    relay = host.add_node(Relay)
    node = host.add_node(ForceEstimator, parameters={'checkpoint': str(checkpoint), 'encoder': 'inline',
                                                     'precision': 'float32', 'backend': 'torch', **params})
    return host, node, relay


def force(msg: Any) -> np.ndarray:
    f = msg.wrench.force
    return np.array([f.x, f.y, f.z])


def replay(checkpoint: Path, log: list[tuple[str, int, Any]]) -> list[tuple[int, np.ndarray]]:
    """Feed a fresh live estimator what the node received, in the same order."""
    live = LiveForceEstimator.from_file(checkpoint)
    frame: tuple[np.ndarray, int] | None = None
    seen_frame = False
    out = []
    for kind, _, msg in log:
        if kind == 'image':
            frame = (np.asarray(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3),
                     stamp_to_ns(msg.header.stamp))
            seen_frame = True
        elif kind == 'state':
            stamp = stamp_to_ns(msg.header.stamp)
            if not seen_frame:  # the node estimates once frames come; the states count already
                live.update_state(stamp, rig_state_vector(msg))
                continue
            image, image_ns = frame if frame is not None else (None, None)
            result = live.step(stamp, rig_state_vector(msg), image, image_ns)
            frame = None
            if result is not None:
                out.append((stamp, result))
    return out


def test_one_estimate_per_state_after_warm_up_equal_to_the_live_estimator(checkpoint: Path) -> None:
    host, node, relay = rig(checkpoint, device='cpu')
    host.run_for(0.6)
    states = [stamp_to_ns(m.header.stamp) for _, m in relay.entries('state')]
    estimates = relay.entries('estimate')
    assert len(states) == 120 and len(relay.entries('image')) == 18
    first = states.index(stamp_to_ns(estimates[0][1].header.stamp))
    assert [stamp_to_ns(m.header.stamp) for _, m in estimates] == states[first:]  # one each, same stamp
    assert 5 * 6 <= first <= 5 * 7 + 7  # five frames of warm-up: 5 x 6-7 states, after the first frame
    assert all(m.header.frame_id == 'forceps_tip' for _, m in estimates)
    expected = replay(checkpoint, relay.log)
    assert [s for s, _ in expected] == states[first:]
    got = [force(m) for _, m in estimates]
    np.testing.assert_allclose(got, [f for _, f in expected], rtol=1e-6, atol=1e-9)
    assert np.ptp([force(m) for _, m in estimates], axis=0).min() > 0  # the estimate moves
    assert node.counts['estimates'] == len(estimates) and node.counts['warming_up'] > 0
    assert not relay.entries('feedback')  # feedback is off by default


def test_feedback_is_clamped_then_zeroed_when_the_estimate_goes_stale(checkpoint: Path) -> None:
    host, node, relay = rig(checkpoint, **FEEDBACK)
    host.run_for(0.5)
    estimates = relay.entries('estimate')
    feedback = relay.entries('feedback')
    assert all(m.header.frame_id == 'touch_x_base' for _, m in feedback)
    stamps = {stamp_to_ns(m.header.stamp) for _, m in feedback}
    assert {stamp_to_ns(m.header.stamp) for _, m in estimates} <= stamps  # one per estimate, same stamp
    magnitudes = np.linalg.norm([force(m) for _, m in feedback], axis=1)
    assert magnitudes.max() <= MAX_FEEDBACK_N + 1e-12 and magnitudes[-1] > 0.5 * MAX_FEEDBACK_N
    assert node.feedback.counts['clamped'] > 0 and node.feedback.counts['stale'] > 0  # zero before warm-up
    core = HapticFeedback(HapticFeedbackConfig(scale=1.0, max_force_n=MAX_FEEDBACK_N, dead_band_n=0.0))
    tips = {stamp_to_ns(m.header.stamp): as_se3(rig_state_vector(m)[:7]).rotation
            for _, m in relay.entries('state')}
    by_stamp = {stamp_to_ns(m.header.stamp): force(m) for _, m in feedback}
    for t, m in estimates:  # the node's feedback is the core's, fed the same estimates and tip poses
        stamp = stamp_to_ns(m.header.stamp)
        rendered = core.update(t, stamp, force(m), tips[stamp]).force
        np.testing.assert_allclose(by_stamp[stamp], rendered, atol=1e-12)
    relay.forward['state'] = relay.forward['image'] = False  # the rig goes silent
    cut = host.now_ns
    host.run_for(0.2)
    after = [(t, force(m)) for t, m in relay.entries('feedback') if t > cut]
    zeros = [t for t, f in after if not f.any()]
    assert zeros and zeros[0] - cut <= 0.05e9 + 0.01e9  # stale timeout + one watchdog period
    assert all(not f.any() for t, f in after if t >= zeros[0])
    assert len(after) >= 10  # the watchdog keeps the stylus at zero


def test_no_estimate_while_the_camera_is_lost_then_a_fresh_window(checkpoint: Path) -> None:
    host, node, relay = rig(checkpoint, device='cpu')
    host.run_for(0.4)
    relay.forward['image'] = False
    cut = host.now_ns
    host.run_for(0.4)
    late = [t for t in estimate_stamps(relay) if t > cut]
    assert late and max(late) <= cut + 0.2e9 + 0.034e9  # frame_timeout_s after the last frame
    assert node.counts['stale_frames'] > 0
    relay.forward['image'] = True
    resumed = host.now_ns
    host.run_for(0.3)
    back = [t for t in estimate_stamps(relay) if t > resumed]
    assert back and min(back) - resumed >= 4 * 0.033e9  # warms up again on new frames


def estimate_stamps(relay: Relay) -> list[int]:
    return [stamp_to_ns(m.header.stamp) for _, m in relay.entries('estimate')]


def image_message(relay: Relay, **fields: Any) -> Any:
    """A black 96x64 rgb8 frame, ``fields`` changed."""
    msg = relay.ctx.msg('sensor_msgs/msg/Image', height=64, width=96, encoding='rgb8', step=96 * 3,
                        data=np.zeros(96 * 64 * 3, dtype=np.uint8))
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.mark.parametrize(('params', 'fields', 'match'), [
    ({}, {'encoding': 'mono8'}, r"encoding 'mono8' not supported"),
    ({'image_width': 96, 'image_height': 64}, {'width': 80, 'step': 240}, r'image is 80x64, expected 96x64'),
    ({}, {'step': 192}, r'needs step >= 288'),
])
def test_bad_frames_are_dropped_counted_and_logged(
    checkpoint: Path, caplog: pytest.LogCaptureFixture, params: dict[str, Any], fields: dict[str, Any],
    match: str,
) -> None:
    host, node, relay = rig(checkpoint, device='cpu', **params)
    with caplog.at_level(logging.ERROR, logger='dafoes.force_estimator'):
        for _ in range(2):
            relay.publish('image', image_message(relay, **fields))
            host.spin_once()
    assert node.counts['bad_frames'] == 2 and node.counts['frames_accepted'] == 0
    assert len(caplog.records) == 1  # logged once per second per kind, every one counted
    assert caplog.records[0].getMessage().startswith(topics.CAMERA_IMAGE)
    assert re.search(match, caplog.records[0].getMessage())
    relay.publish('image', image_message(relay))
    host.spin_once()
    assert node.counts['bad_frames'] == 2 and node.counts['frames_accepted'] == 1  # a good frame is kept


def test_bad_state_is_dropped_counted_and_the_window_restarts(checkpoint: Path) -> None:
    host, node, relay = rig(checkpoint, device='cpu')
    host.run_for(0.4)
    before = node.counts['estimates']
    assert before > 0
    _, last = relay.entries('state')[-1]
    bad = dataclasses.replace(last)
    bad.robot_joints = np.full(6, np.nan)
    relay.publish('state', bad)
    host.spin_once()
    assert node.counts['bad_states'] == 1 and node.counts['estimates'] == before
    host.run_for(0.05)
    assert node.counts['estimates'] == before  # warming up again


@pytest.mark.parametrize('backend', ['auto', 'openvino'])
def test_the_encoder_backend_is_chosen_and_reported(checkpoint: Path, backend: str) -> None:
    host, node, relay = rig(checkpoint, backend=backend)
    arrays: list[Any] = []
    relay.ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, arrays.append)
    host.run_for(1.0)
    status = next(s for a in arrays for s in a.status if s.name == 'force_estimator')
    values = {kv.key: kv.value for kv in status.values}
    assert values['backend'] == node.estimator.backend.describe()
    assert node.counts['estimates'] > 100
    if backend == 'openvino':
        assert values['backend'].startswith('openvino float32; parity')
    else:
        assert 'auto' in values['backend'] and 'onnxruntime float32' in values['backend']


@pytest.mark.own_process  # an OpenVINO encoder on two threads: see tests/test_inference_int8.py
def test_the_encoder_gets_its_own_thread_count(checkpoint: Path) -> None:
    for params, threads in (({'encoder_threads': 2}, 2), ({}, 1)):
        _, node, _ = rig(checkpoint, backend='openvino', encoder='thread', cpu_threads=1, **params)
        engine = node.estimator.model.encoder
        assert isinstance(node.encoder, ThreadedEncoder) and node.encoder.threads == threads
        assert isinstance(engine, export.ExportedEncoder) and engine.threads == threads
        node.encoder.close()
    with pytest.raises(ParameterError, match='parameter encoder_threads must be >= 0, got -1'):
        rig(checkpoint, encoder_threads=-1)


def test_an_unknown_backend_is_refused_naming_the_parameter(checkpoint: Path) -> None:
    with pytest.raises(ParameterError, match=r"parameter backend must be one of .*got 'cuda'"):
        rig(checkpoint, backend='cuda')


def test_diagnostics_report_counts_latency_and_feedback_limits(checkpoint: Path) -> None:
    host, _, relay = rig(checkpoint, **FEEDBACK)
    arrays: list[Any] = []
    relay.ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, arrays.append)
    host.run_for(1.0)
    array = next(a for a in arrays if any(s.name == 'force_estimator' for s in a.status))
    status = array.status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == 0 and status.message == 'estimating'
    end = stamp_to_ns(array.header.stamp)
    sent_before = {k: sum(t < end for t, _ in relay.entries(k)) for k in ('state', 'image')}
    assert int(values['states_received']) == sent_before['state'] > 190
    assert int(values['frames_received']) == sent_before['image'] > 28
    assert int(values['estimates']) > 150 and int(values['feedback_clamped']) > 0
    assert 0 < float(values['state_callback_ms_mean']) <= float(values['state_callback_ms_max'])
    assert 0 < float(values['encode_ms_mean']) <= float(values['encode_ms_max'])
    assert values['encoder'] == 'inline'
    assert values['backend'].startswith('torch float32')
    assert 0 < float(values['frame_age_ms_mean']) <= 1000 / 30 + 5  # the newest frame, from 30 Hz
    assert float(values['frame_to_estimate_ms_max']) <= 5 + 1e-6  # the next 200 Hz state takes it


def test_the_dead_band_comes_from_the_checkpoints_measured_noise(checkpoint: Path, tmp_path: Path) -> None:
    measured = tmp_path / 'measured.pt'
    save_checkpoint(measured, {**load_checkpoint(checkpoint), NOISE_KEY: {'abs_force_N': 0.8}})
    params = {**FEEDBACK, 'feedback.scale': 0.3, 'feedback.dead_band_n': 0.05}
    host, node, relay = rig(measured, **params)
    assert node.feedback.config.dead_band_n == pytest.approx(0.24)  # 0.3 x 0.8 N
    arrays: list[Any] = []
    relay.ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, arrays.append)
    host.run_for(1.0)
    values = {kv.key: kv.value for a in arrays for s in a.status for kv in s.values}
    assert float(values['feedback_dead_band_N']) == pytest.approx(0.24)
    _, own, _ = rig(measured, **params, feedback_dead_band_from_checkpoint=False)
    assert own.feedback.config.dead_band_n == 0.05
    _, unmeasured, _ = rig(checkpoint, **params)
    assert unmeasured.feedback.config.dead_band_n == 0.05


def test_config_file_holds_the_defaults_and_loads(checkpoint: Path) -> None:
    with InProcessHost(param_files=[ROOT / 'config' / 'force_estimator.yaml']) as host:
        node = host.add_node(ForceEstimator, parameters={'checkpoint': str(checkpoint)})
        assert node.config == ForceEstimatorConfig(checkpoint=str(checkpoint))


def test_missing_or_incompatible_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    missing = tmp_path / 'missing.pt'
    expected = f"node 'force_estimator': parameter checkpoint: checkpoint {missing}: no such file"
    with pytest.raises(ModelError, match=re.escape(expected)):
        InProcessHost().add_node(ForceEstimator, parameters={'checkpoint': str(missing)})
    other = write_checkpoint(tmp_path, version=FORMAT_VERSION + 1)
    with pytest.raises(ModelError, match=f'format version {FORMAT_VERSION + 1}'):
        InProcessHost().add_node(ForceEstimator, parameters={'checkpoint': str(other)})
    with pytest.raises(ParameterError, match=r'parameter checkpoint \(a \.pt file\) is required'):
        InProcessHost().add_node(ForceEstimator)
    with pytest.raises(ParameterError, match="parameter device must be one of"):
        InProcessHost().add_node(ForceEstimator, parameters={'checkpoint': str(other), 'device': 'gpu'})
    with pytest.raises(ParameterError, match=r'feedback\.max_force_n = 5\.0 out of range'):
        InProcessHost().add_node(ForceEstimator, parameters={'checkpoint': str(other),
                                                             'feedback.max_force_n': 5.0})


def test_a_modelled_encoder_latency_delays_the_frames_not_the_estimates(checkpoint: Path) -> None:
    host, node, relay = rig(checkpoint, encoder_latency_ms=25.0, diagnostics_period_s=10.0)
    host.run_for(0.8)
    states = [stamp_to_ns(m.header.stamp) for _, m in relay.entries('state')]
    estimates = estimate_stamps(relay)
    assert estimates == states[states.index(estimates[0]):]  # still one per state
    latency = node.timings.samples['frame_to_estimate_ms']
    assert min(latency) >= 25.0 and max(latency) <= 30.0 + 1e-6  # encoder + the next 5 ms state
    assert min(node.timings.samples['frame_age_ms']) >= 25.0  # the frame used is that old at least
    assert node.encoder.superseded == 0  # faster than the 33 ms camera period: no frame waits
    spacing = node.timings.samples['window_spacing_ms']
    assert spacing and max(spacing) == pytest.approx(1000 / 30, abs=0.5)  # every frame, 30 Hz apart


def test_a_window_stretched_by_superseded_frames_renders_no_feedback_and_warns(checkpoint: Path) -> None:
    # a 60 ms encoder against the 33 ms camera: every other frame is superseded, the window's
    # frames are 33 or 67 ms apart, where the model learnt 33 ms
    host, node, relay = rig(checkpoint, **FEEDBACK, encoder_latency_ms=60.0, diagnostics_period_s=0.25)
    arrays: list[Any] = []
    relay.ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, arrays.append)
    host.run_for(1.5)
    assert node.encoder.superseded > 0 and node.estimator.window_spacing_ms > 50.0
    estimates = node.counts['estimates']
    assert estimates > 100 and node.counts['window_stretched'] == estimates
    rendered = np.array([force(m) for _, m in relay.entries('feedback')])
    assert len(rendered) >= estimates and not rendered.any()
    assert node.feedback.counts['outside'] == estimates
    status = next(s for s in arrays[-1].status if s.name == 'force_estimator')
    assert status.level == Level.WARN and 'further apart than 50 ms' in status.message
    values = {kv.key: kv.value for kv in status.values}
    assert values['window_stretched'] == values['estimates'] != '0'
    # without the limit the same estimates are rendered
    host, node, relay = rig(checkpoint, **FEEDBACK, encoder_latency_ms=60.0, max_window_spacing_ms=0.0)
    host.run_for(1.5)
    assert node.counts['window_stretched'] == 0 and node.counts['estimates'] > 100
    assert np.array([force(m) for _, m in relay.entries('feedback')]).any()
    # every frame encoded (25 ms): 33 ms apart, within the limit
    host, node, relay = rig(checkpoint, **FEEDBACK, encoder_latency_ms=25.0)
    host.run_for(1.5)
    assert node.estimator.window_spacing_ms == pytest.approx(1000 / 30, abs=0.5)
    assert node.counts['window_stretched'] == 0
    with pytest.raises(ParameterError, match='max_window_spacing_ms must be >= 0'):
        rig(checkpoint, max_window_spacing_ms=-1.0)


def test_thread_encoder_keeps_every_state_estimated_while_frames_take_longer(
    checkpoint: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = LiveForceEstimator.encode_frame

    def slow(self: LiveForceEstimator, image: np.ndarray, center: object) -> Any:
        time.sleep(0.06)  # a 60 ms encoder against a 33 ms camera period
        return real(self, image, center)

    monkeypatch.setattr(LiveForceEstimator, 'encode_frame', slow)
    host = InProcessHost(realtime=True)
    host.add_node(SyntheticSourceNode, parameters=SOURCE)
    relay = host.add_node(Relay)
    node = host.add_node(ForceEstimator, parameters={'checkpoint': str(checkpoint), 'encoder': 'thread',
                                                     'precision': 'float32', 'backend': 'torch',
                                                     'frame_timeout_s': 0.5})
    node.timings.history = {}  # every sample, across the diagnostics reports
    try:
        host.run_for(1.5)
    finally:
        host.shutdown()
    states = [stamp_to_ns(m.header.stamp) for _, m in relay.entries('state')]
    estimates = estimate_stamps(relay)
    assert estimates and estimates == states[states.index(estimates[0]):]  # no state waits or is skipped
    assert node.encoder.superseded > 0  # the newest frame won
    assert node.counts['frames_accepted'] > node.encoder.superseded
    # the window's frames are further apart than the camera's: what a recurrent model then sees
    assert max(node.timings.history['window_spacing_ms']) >= 2 * 1000 / 30 - 1


def test_estimates_outside_the_training_data_are_flagged_and_clamped(checkpoint: Path,
                                                                     tmp_path: Path) -> None:
    ckpt = load_checkpoint(checkpoint)
    norm = dict(ckpt['normalization'])
    norm['force_min'], norm['force_max'] = [-0.01] * 3, [0.01] * 3  # clamp: 1.5 x the range, +-0.015 N
    norm['state_mean'] = [m + 100.0 for m in norm['state_mean']]  # every state ~50 training std away
    width = ckpt['model_config']['feature_dim']
    ood = {'feature_mean': [1e3] * width, 'feature_std': [1.0] * width, 'feature_distance_p99': 1.0}
    far = save_checkpoint(tmp_path / 'far.pt', {**ckpt, 'normalization': norm, 'ood': ood})
    host, node, relay = rig(far)
    arrays: list[Any] = []
    relay.ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, arrays.append)
    host.run_for(1.0)
    forces = np.array([force(m) for _, m in relay.entries('estimate')])
    assert len(forces) > 150 and np.abs(forces).max() <= 0.015 + 1e-12
    status = next(s for a in arrays for s in a.status if s.name == 'force_estimator')
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == 1 and 'outside the training data' in status.message
    assert int(values['estimates_clamped']) == int(values['estimates']) == int(values['ood_outside'])
    assert float(values['ood_state_fraction']) == 1.0
    assert float(values['ood_image_distance']) > IMAGE_LIMIT
    assert values['clamp_high_N'] == '0.015 0.015 0.015'
    # the same model within its training data: nothing clamped, nothing outside
    host, node, relay = rig(checkpoint)
    host.run_for(1.0)
    assert node.estimator.ood_tally.samples > 150 and node.estimator.ood_tally.clamped == 0
