"""The rosbags typestore of this project: ROS 2 Jazzy types plus ``dafoes_msgs``.

The ``.msg`` files under ``dafoes_msgs/msg`` are the single source of truth. They are
found, in order, in ``$DAFOES_MSGS_DIR``, next to this source tree (a checkout), in the
``share/dafoes_msgs/msg`` folder of an ament prefix (a ROS install), or in the
``share/dafoes_ros/msg`` data folder that ``setup.py`` installs.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from dafoes_ros.errors import MessageError

PACKAGE = 'dafoes_msgs'

#: Project message types, by full ROS name.
PROJECT_TYPES = (
    'dafoes_msgs/msg/ForcepsCommand',
    'dafoes_msgs/msg/ForcepsState',
    'dafoes_msgs/msg/HapticState',
    'dafoes_msgs/msg/RigState',
)

_NUMPY_DTYPES = {
    'bool': np.bool_,
    'byte': np.uint8,
    'char': np.uint8,
    'int8': np.int8,
    'uint8': np.uint8,
    'int16': np.int16,
    'uint16': np.uint16,
    'int32': np.int32,
    'uint32': np.uint32,
    'int64': np.int64,
    'uint64': np.uint64,
    'float32': np.float32,
    'float64': np.float64,
}


def _candidate_dirs() -> list[Path]:
    env = os.environ.get('DAFOES_MSGS_DIR')
    dirs = [Path(env)] if env else []
    dirs.append(Path(__file__).resolve().parents[2] / PACKAGE / 'msg')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / PACKAGE / 'msg')
    dirs.append(Path(sys.prefix) / 'share' / 'dafoes_ros' / 'msg')
    return dirs


def msg_dir() -> Path:
    """Return the folder holding the ``dafoes_msgs`` ``.msg`` files.

    Raises:
        MessageError: ``$DAFOES_MSGS_DIR`` is set but holds none, or no candidate folder does.

    """
    env = os.environ.get('DAFOES_MSGS_DIR')
    if env and not (Path(env) / 'RigState.msg').is_file():
        raise MessageError(f'DAFOES_MSGS_DIR={env!r} holds no dafoes_msgs .msg files (RigState.msg)')
    candidates = _candidate_dirs()
    for folder in candidates:
        if (folder / 'RigState.msg').is_file():
            return folder
    tried = ', '.join(str(c) for c in candidates)
    raise MessageError(f'dafoes_msgs .msg files not found; looked in: {tried}')


@cache
def typestore() -> Typestore:
    """Return the shared Jazzy typestore with every ``dafoes_msgs`` type registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    folder = msg_dir()
    types: dict[str, Any] = {}
    for path in sorted(folder.glob('*.msg')):
        name = f'{PACKAGE}/msg/{path.stem}'
        try:
            types.update(get_types_from_msg(path.read_text(encoding='utf-8'), name))
        except Exception as exc:  # rosbags raises its own parse errors; name the file.
            raise MessageError(f'{path}: cannot parse message definition: {exc}') from exc
    store.register(types)
    return store


#: ROS defaults of the base types that are not integers.
_BASE_DEFAULTS: dict[str, Any] = {'string': '', 'wstring': '', 'bool': False, 'float32': 0.0, 'float64': 0.0}


def _default_maker(node: tuple[Any, Any]) -> Callable[[], Any]:
    """A function returning a fresh ROS default of the field type ``node`` (built once per type)."""
    kind, arg = node
    if kind == 1:  # BASE: immutable, shared
        base = arg[0]
        value: Any = _BASE_DEFAULTS.get(base, 0)
        return lambda: value
    if kind == 2:  # NAME
        return _factory(arg)
    sub, count = arg
    if sub[0] == 1 and sub[1][0] in _NUMPY_DTYPES:
        length, dtype = (count if kind == 3 else 0), _NUMPY_DTYPES[sub[1][0]]
        return lambda: np.zeros(length, dtype=dtype)
    if kind == 3:
        element = _default_maker(sub)
        return lambda: [element() for _ in range(count)]
    return list


@cache
def _factory(typename: str) -> Callable[..., Any]:
    """``new_message`` for one type: its field names and default makers looked up once."""
    store = typestore()
    if typename not in store.fielddefs:
        raise MessageError(f'unknown message type {typename!r}')
    cls = store.types[typename]
    makers = [(name, _default_maker(node)) for name, node in store.fielddefs[typename][1]]
    names = frozenset(name for name, _ in makers)

    def build(**fields: Any) -> Any:
        if not names.issuperset(fields):
            unknown = sorted(set(fields) - names)
            raise MessageError(f'{typename} has no field(s) {unknown}; fields are {[n for n, _ in makers]}')
        return cls(**{name: fields[name] if name in fields else make() for name, make in makers})

    return build


def new_message(typename: str, **fields: Any) -> Any:
    """Build a message with every field at its ROS default, then apply ``fields``.

    Args:
        typename: Full type name, e.g. ``geometry_msgs/msg/WrenchStamped``.
        **fields: Field values to set.

    Raises:
        MessageError: Unknown type or field name.

    """
    return _factory(typename)(**fields)


def serialize(message: Any, typename: str | None = None) -> bytes:
    """Serialize ``message`` to CDR (little endian) bytes."""
    name = typename or message.__msgtype__
    return bytes(typestore().serialize_cdr(message, name))


def deserialize(data: bytes | memoryview, typename: str) -> Any:
    """Deserialize CDR bytes into a message of ``typename``."""
    return typestore().deserialize_cdr(data, typename)


def stamp_to_ns(stamp: Any) -> int:
    """Convert a ``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Any:
    """Convert integer nanoseconds to a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return new_message('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)
