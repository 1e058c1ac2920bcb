"""dafoes_msgs: .msg files, the rosbags typestore, CDR round trips, the CMake interface list."""

from __future__ import annotations

import itertools
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.base import Nodetype

from dafoes_ros.errors import MessageError
from dafoes_ros.msgs import (
    PROJECT_TYPES,
    deserialize,
    msg_dir,
    new_message,
    ns_to_stamp,
    serialize,
    stamp_to_ns,
    typestore,
)
from dafoes_ros.msgs.typestore import _NUMPY_DTYPES

MSGS = Path(__file__).resolve().parents[1] / 'dafoes_msgs'
MSG_FILES = sorted((MSGS / 'msg').glob('*.msg'))

#: Standard types the project publishes or records (DESIGN.md, dafoes_ros.formats.topics).
STANDARD_TYPES = (
    'builtin_interfaces/msg/Time',
    'std_msgs/msg/Header',
    'std_msgs/msg/String',
    'sensor_msgs/msg/Image',
    'sensor_msgs/msg/CameraInfo',
    'sensor_msgs/msg/JointState',
    'geometry_msgs/msg/WrenchStamped',
    'geometry_msgs/msg/PoseStamped',
    'diagnostic_msgs/msg/DiagnosticArray',
)


def sample(typename: str, counter: itertools.count[int]) -> Any:
    """A message of ``typename`` with every field set to a distinct non-default value."""
    _, fields = typestore().fielddefs[typename]
    return new_message(typename, **{name: _value(node, counter) for name, node in fields})


def _value(node: tuple[Any, Any], counter: itertools.count[int]) -> Any:
    kind, arg = node
    if kind == Nodetype.BASE:
        base = arg[0]
        k = next(counter)
        if base in ('string', 'wstring'):
            return f'value-{k}'
        if base == 'bool':
            return True
        if base in ('float32', 'float64'):
            return k + 0.5
        return k % 100 + 1
    if kind == Nodetype.NAME:
        return sample(arg, counter)
    sub, count = arg
    length = count if kind == Nodetype.ARRAY else 3
    items = [_value(sub, counter) for _ in range(length)]
    if sub[0] == Nodetype.BASE and sub[1][0] in _NUMPY_DTYPES:
        return np.array(items, dtype=_NUMPY_DTYPES[sub[1][0]])
    return items


def assert_same(left: Any, right: Any, path: str = 'msg') -> None:
    """Field-by-field equality of two messages (numpy arrays compared element-wise)."""
    if hasattr(left, '__dataclass_fields__'):
        assert type(left) is type(right), path
        for name in left.__dataclass_fields__:
            assert_same(getattr(left, name), getattr(right, name), f'{path}.{name}')
    elif isinstance(left, np.ndarray):
        assert isinstance(right, np.ndarray) and left.dtype == right.dtype, path
        np.testing.assert_array_equal(left, right, err_msg=path)
    elif isinstance(left, list):
        assert isinstance(right, list) and len(left) == len(right), path
        for i, (a, b) in enumerate(zip(left, right, strict=True)):
            assert_same(a, b, f'{path}[{i}]')
    else:
        assert left == right, path


def test_every_msg_file_parses_into_its_own_type() -> None:
    assert [p.stem for p in MSG_FILES] == ['ForcepsCommand', 'ForcepsState', 'HapticState', 'RigState']
    for path in MSG_FILES:
        name = f'dafoes_msgs/msg/{path.stem}'
        types = get_types_from_msg(path.read_text(encoding='utf-8'), name)
        assert list(types) == [name]
    assert sorted(PROJECT_TYPES) == [f'dafoes_msgs/msg/{p.stem}' for p in MSG_FILES]


@pytest.mark.parametrize('typename', [*PROJECT_TYPES, *STANDARD_TYPES])
def test_cdr_round_trip_with_non_default_values(typename: str) -> None:
    msg = sample(typename, itertools.count(1))
    data = serialize(msg)
    assert data[:4] == b'\x00\x01\x00\x00'  # CDR little endian encapsulation, as rmw writes
    back = deserialize(data, typename)
    assert_same(msg, back)
    assert serialize(back) == data
    # The values really differ from the defaults, so the round trip carried them.
    assert serialize(new_message(typename)) != data


def test_rig_state_holds_the_26_values_of_paper_eq1() -> None:
    store = typestore()
    names = [name for name, _ in store.fielddefs['dafoes_msgs/msg/RigState'][1]]
    assert names == ['header', 'robot_pose', 'robot_joints', 'haptic_pose', 'haptic_joints']
    pose = sum(len(store.fielddefs[f'geometry_msgs/msg/{t}'][1]) for t in ('Point', 'Quaternion'))
    msg = new_message('dafoes_msgs/msg/RigState')
    assert 2 * pose + msg.robot_joints.size + msg.haptic_joints.size == 26


def test_defaults_and_constants() -> None:
    haptic = new_message('dafoes_msgs/msg/HapticState')
    assert haptic.joints.shape == (6,) and haptic.joints.dtype == np.float64
    assert (haptic.buttons, haptic.seq, haptic.header.frame_id) == (0, 0, '')
    assert haptic.BUTTON_CLUTCH == 1 and haptic.BUTTON_WHITE == 2
    joint_state = new_message('sensor_msgs/msg/JointState', name=['j1'])
    assert joint_state.name == ['j1'] and joint_state.position.shape == (0,)


def test_unknown_type_and_field_are_named() -> None:
    with pytest.raises(MessageError, match="unknown message type 'dafoes_msgs/msg/Nope'"):
        new_message('dafoes_msgs/msg/Nope')
    with pytest.raises(MessageError, match=r"ForcepsCommand has no field\(s\) \['gripp'\]"):
        new_message('dafoes_msgs/msg/ForcepsCommand', gripp=1.0)


@pytest.mark.parametrize('ns', [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789])
def test_stamp_conversion_round_trips(ns: int) -> None:
    stamp = ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert stamp_to_ns(stamp) == ns


def test_cmakelists_lists_every_msg_file_and_the_dependencies() -> None:
    cmake = (MSGS / 'CMakeLists.txt').read_text(encoding='utf-8')
    listed = re.findall(r'"(msg/[A-Za-z0-9_]+\.msg)"', cmake)
    assert listed == [f'msg/{p.name}' for p in MSG_FILES]
    used = {
        m.group(1)
        for p in MSG_FILES
        for m in re.finditer(r'^\s*([a-z_]+)/[A-Z]\w*', p.read_text(encoding='utf-8'), re.MULTILINE)
    }
    assert used == {'std_msgs', 'geometry_msgs'}
    deps = re.search(r'DEPENDENCIES ([\w ]+)\n', cmake)
    assert deps is not None and set(deps.group(1).split()) == used
    for package in used:
        assert f'find_package({package} REQUIRED)' in cmake
    root = ET.parse(MSGS / 'package.xml').getroot()
    assert used <= {d.text for d in root.findall('depend')}


def test_msg_dir_prefers_dafoes_msgs_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for path in MSG_FILES:
        shutil.copy(path, tmp_path)
    monkeypatch.setenv('DAFOES_MSGS_DIR', str(tmp_path))
    assert msg_dir() == tmp_path
    monkeypatch.delenv('DAFOES_MSGS_DIR')
    assert msg_dir() == MSGS / 'msg'


def test_msg_dir_without_msg_files_is_an_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('DAFOES_MSGS_DIR', str(tmp_path))
    with pytest.raises(MessageError, match=r'DAFOES_MSGS_DIR=.* holds no dafoes_msgs \.msg files'):
        msg_dir()


def test_broken_msg_file_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for path in MSG_FILES:
        shutil.copy(path, tmp_path)
    (tmp_path / 'Broken.msg').write_text('float64[ x\n', encoding='utf-8')
    monkeypatch.setenv('DAFOES_MSGS_DIR', str(tmp_path))
    with pytest.raises(MessageError, match=r'Broken\.msg: cannot parse message definition'):
        typestore.__wrapped__()
