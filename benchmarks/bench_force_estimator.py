"""force_estimator: time per state message through the node, against the live estimator alone.

Records ``--seconds`` of the synthetic source (200 Hz state, 30 Hz rgb8 frames of the
camera's size), then feeds the same messages (a) to the ``force_estimator`` node on the
in-process host, with haptic feedback on, and (b) straight to
:class:`~dafoes_ros.learning.inference.LiveForceEstimator` with the frames already decoded.
Prints milliseconds per state for both, the node's overhead ratio, and both against the
5 ms state period. The model is a small one built here (random weights): the figures show
the node's own cost, not a paper model's latency (``bench_models`` measures those).

    python benchmarks/bench_force_estimator.py [--model rvit] [--seconds 3] [--width 848 --height 480]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dafoes_ros.formats import topics
from dafoes_ros.formats.scene import rig_state_vector
from dafoes_ros.learning.data import DatasetStats, VisualConfig
from dafoes_ros.learning.inference import LiveForceEstimator
from dafoes_ros.learning.models import ModelConfig, build_model, make_checkpoint, save_checkpoint
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.force_estimator import ForceEstimator
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode

SMALL = dict(image_size=64, feature_dim=64, resnet_depth=18, vit_patch_size=16, vit_dim=64, vit_depth=2,
             vit_heads=2, vit_mlp_dim=128)


class Tape(Node):
    """Records state and image messages in order, and publishes them again on demand."""

    NAME = 'tape'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.messages: list[tuple[str, Any]] = []
        self.pubs = {
            'state': ctx.create_publisher('dafoes_msgs/msg/RigState', topics.RIG_STATE),
            'image': ctx.create_publisher('sensor_msgs/msg/Image', topics.CAMERA_IMAGE),
        }
        ctx.create_subscription('dafoes_msgs/msg/RigState', '/tape/state', self._recorder('state'))
        ctx.create_subscription('sensor_msgs/msg/Image', '/tape/image', self._recorder('image'))

    def _recorder(self, kind: str) -> Callable[[Any], None]:
        return lambda msg: self.messages.append((kind, msg))


def write_checkpoint(folder: Path, name: str) -> Path:
    torch.manual_seed(0)
    model = build_model(ModelConfig(name=name, **SMALL)).eval()  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    stats = DatasetStats.compute([rng.normal(0.0, 1.0, (50, 54))], [rng.normal(0.0, 1.0, (50, 3))])
    visual = VisualConfig(crop=300, size=64)
    ckpt = make_checkpoint(model, normalization=stats.to_dict(), image_pipeline=visual.to_dict(),
                           state_layout={'size': 54, 'occluded_indices': []})
    return save_checkpoint(folder / f'{name}.pt', ckpt)


def record(seconds: float, width: int, height: int) -> list[tuple[str, Any]]:
    host = InProcessHost()
    params = {'camera.width': width, 'camera.height': height, 'state_topic': '/tape/state',
              'image_topic': '/tape/image'}
    host.add_node(SyntheticSourceNode, parameters=params)
    tape = host.add_node(Tape)
    host.run_for(seconds)
    return tape.messages


def through_node(checkpoint: Path, messages: list[tuple[str, Any]]) -> tuple[float, int]:
    host = InProcessHost()
    tape = host.add_node(Tape)
    node = host.add_node(ForceEstimator, parameters={'checkpoint': str(checkpoint), 'device': 'cpu',
                                                     'feedback_enabled': True, 'encoder': 'inline',
                                                     'precision': 'float32'})
    start = time.perf_counter()
    for kind, msg in messages:
        tape.pubs[kind].publish(msg)
        host.spin_once()
    return time.perf_counter() - start, node.counts['estimates']


def direct(checkpoint: Path, messages: list[tuple[str, Any]]) -> tuple[float, int]:
    live = LiveForceEstimator.from_file(checkpoint)
    inputs: list[tuple[int, np.ndarray, np.ndarray | None]] = []
    frame = None
    for kind, msg in messages:
        if kind == 'image':
            frame = np.asarray(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3)
        elif frame is not None or inputs:
            inputs.append((stamp_to_ns(msg.header.stamp), rig_state_vector(msg), frame))
            frame = None
    start = time.perf_counter()
    outputs = sum(live.step(*step) is not None for step in inputs)
    return time.perf_counter() - start, outputs


def main() -> None:
    """Parse arguments, run both paths, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--model', default='rvit', choices=['fc', 'cnn', 'vit', 'rcnn', 'rvit'])
    parser.add_argument('--seconds', type=float, default=3.0)
    parser.add_argument('--width', type=int, default=848)
    parser.add_argument('--height', type=int, default=480)
    args = parser.parse_args()
    messages = record(args.seconds, args.width, args.height)
    states = sum(kind == 'state' for kind, _ in messages)
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint = write_checkpoint(Path(tmp), args.model)
        direct(checkpoint, messages[:40])  # warm-up (allocations, first-call costs)
        node_s, node_n = through_node(checkpoint, messages)
        live_s, live_n = direct(checkpoint, messages)
    print(f'{args.model}, {args.width}x{args.height} frames, {states} states, '
          f'torch threads {torch.get_num_threads()}')
    print(f'node:           {1e3 * node_s / states:7.3f} ms per state ({node_n} estimates)')
    print(f'live estimator: {1e3 * live_s / states:7.3f} ms per state ({live_n} estimates, frames decoded)')
    print(f'node / live: {node_s / live_s:.2f}x; '
          f'the node takes {100 * node_s / states / 0.005:.0f}% of the 5 ms state period')


if __name__ == '__main__':
    main()
