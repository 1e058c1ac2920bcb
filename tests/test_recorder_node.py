"""The recorder node in the in-process host, fed by the synthetic source; and ``dafoes record``."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from bagcheck import bag_info, mcap_messages, rosbags_messages, stamp_ns, topic_counts

from dafoes_ros.cli.main import main as dafoes
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.recorder import RecorderNode
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode

REPO = Path(__file__).resolve().parents[1]
SMALL = {'camera.width': 64, 'camera.height': 48}


def run_graph(
    tmp_path: Path, seconds: float, **recorder: object
) -> tuple[InProcessHost, SyntheticSourceNode, RecorderNode]:
    host = InProcessHost()
    source = host.add_node(SyntheticSourceNode, parameters=SMALL)
    node = host.add_node(
        RecorderNode, parameters={'output_dir': str(tmp_path), 'bag_name': 'graph', **recorder}
    )
    host.run_for(seconds)
    host.shutdown()
    return host, source, node


def test_nothing_is_lost_on_shutdown(tmp_path: Path) -> None:
    host, source, node = run_graph(
        tmp_path, 2.0, **{'session.material': 'dragonskin_20', 'session.position': 'P2'}
    )
    bag = tmp_path / 'graph'
    assert source.published == {
        topics.RIG_STATE: 400,
        topics.FORCE_COMPENSATED: 400,
        topics.CAMERA_IMAGE: 60,
        topics.CAMERA_INFO: 60,
    }
    messages = rosbags_messages(bag)
    assert topic_counts(messages) == source.published
    assert node.counts() == {**source.published, topics.TF_STATIC: 0}  # no camera pose published here
    assert topic_counts(mcap_messages(bag)) == source.published
    stats = host.stats()
    assert all(stats[topic]['recorder.dropped'] == 0 for topic in source.published)
    assert all(t == stamp_ns(msg) for _, t, msg in messages)  # received at the host time it was stamped
    info = bag_info(bag)
    assert info['custom_data']['material'] == 'dragonskin_20' and info['custom_data']['position'] == 'P2'
    types = {
        t['topic_metadata']['name']: t['topic_metadata']['type'] for t in info['topics_with_message_count']
    }
    assert types[topics.RIG_STATE] == 'dafoes_msgs/msg/RigState'
    assert types[topics.CAMERA_IMAGE] == 'sensor_msgs/msg/Image'


def test_a_static_transform_published_before_the_recorder_starts_is_recorded(tmp_path: Path) -> None:
    host = InProcessHost()
    source = host.add_node(SyntheticSourceNode, parameters=SMALL)
    transform = source.ctx.msg('geometry_msgs/msg/TransformStamped')
    tf = source.ctx.msg('tf2_msgs/msg/TFMessage', transforms=[transform])
    tf.transforms[0].child_frame_id = 'camera_color_optical_frame'
    source.ctx.create_publisher('tf2_msgs/msg/TFMessage', topics.TF_STATIC, 1, latched=True).publish(tf)
    host.run_for(0.1)
    node = host.add_node(RecorderNode, parameters={'output_dir': str(tmp_path), 'bag_name': 'late'})
    host.run_for(0.1)
    host.shutdown()
    assert node.counts()[topics.TF_STATIC] == 1
    [(_, _, msg)] = [m for m in rosbags_messages(tmp_path / 'late') if m[0] == topics.TF_STATIC]
    assert msg.transforms[0].child_frame_id == 'camera_color_optical_frame'


def test_sqlite3_split_by_duration(tmp_path: Path) -> None:
    _, source, _ = run_graph(tmp_path, 1.0, storage='sqlite3', max_bag_duration_s=0.25)
    bag = tmp_path / 'graph'
    info = bag_info(bag)
    assert info['storage_identifier'] == 'sqlite3' and len(info['relative_file_paths']) == 4
    assert topic_counts(rosbags_messages(bag)) == source.published


def test_chosen_topics_and_types(tmp_path: Path) -> None:
    _, _, node = run_graph(
        tmp_path,
        0.5,
        topics=[topics.FORCE_COMPENSATED, topics.CAMERA_INFO],
        types=['geometry_msgs/msg/WrenchStamped', 'sensor_msgs/msg/CameraInfo'],
    )
    assert node.counts() == {topics.FORCE_COMPENSATED: 100, topics.CAMERA_INFO: 15}


@pytest.mark.parametrize(
    ('parameters', 'message'),
    [
        ({'topics': ['/a', '/b'], 'types': ['std_msgs/msg/String']}, 'types has 1 entries for 2 topics'),
        ({'topics': ['/unknown']}, r"no known type for topic\(s\) \['/unknown'\]"),
        ({'topics': ['/rig/state', '/rig/state']}, 'lists a topic twice'),
        ({'storage': 'rosbag1'}, "node 'recorder': storage must be one of"),
        ({'max_bag_size': 1.5}, "parameter 'max_bag_size' expects integer"),
        ({'rates_hz': [200.0, 30.0]}, r'rates_hz needs one rate >= 0 per topic \(5\), got \[200.0, 30.0\]'),
        ({'queue_seconds': 0.0}, 'depth >= 1 and queue_seconds > 0 needed, got 100 and 0.0'),
        ({'diagnostics_period_s': -1.0}, 'diagnostics_period_s must be >= 0'),
    ],
)
def test_bad_parameters_name_node_and_parameter(tmp_path: Path, parameters: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        InProcessHost().add_node(RecorderNode, parameters={'output_dir': str(tmp_path), **parameters})


def test_config_file_configures_both_nodes(tmp_path: Path) -> None:
    doc = yaml.safe_load((REPO / 'config' / 'recorder.yaml').read_text())
    doc['recorder']['ros__parameters'].update(output_dir=str(tmp_path), bag_name='cfg', storage='sqlite3')
    doc['synthetic_source']['ros__parameters']['camera'] = {'width': 32, 'height': 24}
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump(doc))
    with InProcessHost(param_files=[params]) as host:
        source = host.add_node(SyntheticSourceNode)
        node = host.add_node(RecorderNode)
        host.run_for(0.2)
    assert source.camera.model.width == 32 and node.config.storage == 'sqlite3'
    assert node.counts() == {**source.published, topics.TF_STATIC: 0}
    assert node.config.latched_topics == (topics.TF_STATIC,) and (tmp_path / 'cfg' / 'cfg_0.db3').is_file()


def test_dafoes_record_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / 'small.yaml'
    params.write_text(
        yaml.safe_dump({'synthetic_source': {'ros__parameters': {'camera': {'width': 32, 'height': 24}}}})
    )
    argv = [
        'record',
        '--duration',
        '0.5',
        '--out',
        str(tmp_path),
        '--name',
        'cli',
        '--params',
        str(params),
        '--material',
        'ecoflex_00_30',
        '--clip-id',
        'E_S_P1_07',
        '--notes',
        'first try',
    ]
    assert dafoes(argv) == 0
    out = capsys.readouterr().out
    assert f'bag: {tmp_path / "cli"}' in out and '100 recorded / 100 published' in out
    custom = bag_info(tmp_path / 'cli')['custom_data']
    assert (custom['material'], custom['clip_id'], custom['notes']) == (
        'ecoflex_00_30',
        'E_S_P1_07',
        'first try',
    )
    assert dafoes([*argv[:5], '--name', 'cli']) == 1  # the bag exists: a clear error, not a traceback
    assert 'cli exists already' in capsys.readouterr().err
