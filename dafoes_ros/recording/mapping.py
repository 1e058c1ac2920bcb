"""Topic and type mapping: which topics and fields of a bag fill the state, the force and the image.

A mapping file (YAML, ``config/mappings/``; the template documents every key) says, for a
bag this project did not record:

- ``layout``: ``rig`` (the rig's 26 values, paper Eq. 1, written as a DaFoEs scene) or
  ``generalized`` (the 54 slots of :mod:`dafoes_ros.formats.generalized`, written as a
  dVRK-layout clip, for other robots);
- ``state``: a list of sources, each filling one slot group from one topic's field (a
  ``JointState``'s ``position``, a ``PoseStamped``'s ``pose``, a ``WrenchStamped``'s
  ``wrench``, any numeric field by its dotted path, ``indices`` picking elements) or from a
  TF edge (``tf: {parent, child}`` on a ``tf2_msgs/TFMessage`` topic); or the native
  ``dafoes_msgs/RigState`` topic filling all 26 (``native: true``);
- ``clock``: the topic whose stamps are the rows (default: the first state source's);
  every other source is sampled at each row by its latest message at or before the row,
  within ``tolerance_ms``;
- ``force``: the ``WrenchStamped`` topic of the label, its ``frame`` (what the numbers are
  expressed in; recorded, not transformed) and a per-axis ``sign`` (sign conventions);
- ``image``: an ``Image`` (any encoding of :data:`~dafoes_ros.recording.frames.ENCODINGS`)
  or ``CompressedImage`` topic, its ``camera_info`` topic;
- ``extrinsics``: the camera pose ``base`` -> ``camera`` (default: the CameraInfo frame)
  from the static transforms (``topic``, default ``/tf_static``).

A slot group takes as many values as it has; fewer values fill its first slots from
``offset`` (the rest stay zero: e.g. six joints, then the jaw at offset 6). Pure: no I/O but reading the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dafoes_ros.errors import BagError
from dafoes_ros.formats import generalized, topics
from dafoes_ros.formats.scene import (
    HAPTIC_JOINTS,
    HAPTIC_ORIENTATION,
    HAPTIC_POSITION,
    ROBOT_JOINTS,
    ROBOT_ORIENTATION,
    ROBOT_POSITION,
    STATE_COLUMNS,
)
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.recording.bag_reader import MissingTopicError

LAYOUTS = ('rig', 'generalized')
RIG_STATE_TYPE = 'dafoes_msgs/msg/RigState'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')
INFO_TYPE = 'sensor_msgs/msg/CameraInfo'
TF_TYPE = 'tf2_msgs/msg/TFMessage'

#: Slot groups per layout: name -> slice of the state vector.
SLOTS: dict[str, dict[str, slice]] = {
    'rig': {
        'robot_pose': slice(ROBOT_POSITION.start, ROBOT_ORIENTATION.stop),
        'robot_position': ROBOT_POSITION,
        'robot_orientation': ROBOT_ORIENTATION,
        'robot_joints': ROBOT_JOINTS,
        'haptic_pose': slice(HAPTIC_POSITION.start, HAPTIC_ORIENTATION.stop),
        'haptic_position': HAPTIC_POSITION,
        'haptic_orientation': HAPTIC_ORIENTATION,
        'haptic_joints': HAPTIC_JOINTS,
    },
    'generalized': {
        'pose': slice(generalized.POSITION.start, generalized.ORIENTATION.stop),
        'force_sensor_force': generalized.FORCE_SENSOR_FORCE,
        'force_sensor_torque': generalized.FORCE_SENSOR_TORQUE,
        **generalized.FINE_GROUPS,
    },
}
STATE_SIZES = {'rig': len(STATE_COLUMNS), 'generalized': generalized.STATE_SIZE}
#: The slot groups a state needs before a row counts (the rest may stay zero).
REQUIRED = {'rig': ('robot_position', 'robot_orientation'), 'generalized': ('position', 'orientation')}


class MappingError(BagError):
    """A mapping file that is wrong, or a field a message lacks."""


class MappingMismatchError(MappingError, MissingTopicError):
    """A bag that lacks a topic its mapping names, or holds it with another type."""


@dataclass(frozen=True)
class StateSource:
    """One slot group filled from one topic's field (or a TF edge)."""

    slots: str
    topic: str
    field: str = ''
    indices: tuple[int, ...] | None = None
    #: (parent, child) of a TF edge on ``topic`` (a TFMessage topic).
    tf: tuple[str, str] | None = None
    scale: float = 1.0
    #: First slot of the group to fill.
    offset: int = 0


@dataclass(frozen=True)
class TopicMapping:
    """What fills the state, the label and the frames (see the module docstring)."""

    layout: str = 'rig'
    #: Native: the state is the ``dafoes_msgs/RigState`` on ``clock``.
    native: bool = True
    clock: str = topics.RIG_STATE
    state: tuple[StateSource, ...] = ()
    tolerance_ms: float = 20.0
    force_topic: str = topics.FORCE_COMPENSATED
    force_frame: str = 'forceps_tip'
    force_sign: tuple[float, float, float] = (1.0, 1.0, 1.0)
    image_topic: str = topics.CAMERA_IMAGE
    info_topic: str = topics.CAMERA_INFO
    tf_static_topic: str = topics.TF_STATIC
    base_frame: str = 'elfin_base_link'
    camera_frame: str = ''
    source: str = 'default mapping'

    @property
    def state_size(self) -> int:
        return STATE_SIZES[self.layout]

    def topics(self) -> dict[str, tuple[str, ...]]:
        """Every topic the mapping reads -> the types it accepts there (camera info, static TF optional)."""
        out: dict[str, tuple[str, ...]] = {}
        if self.native:
            out[self.clock] = (RIG_STATE_TYPE,)
        for s in self.state:
            if s.tf is not None:
                out[s.topic] = (TF_TYPE,)
            else:
                out.setdefault(s.topic, ())
        out[self.force_topic] = (WRENCH_TYPE,)
        out[self.image_topic] = IMAGE_TYPES
        return out


def _where(source: str, key: str) -> str:
    return f'{source}: {key}'


def _pair(value: Any, where: str) -> tuple[str, str]:
    if not isinstance(value, dict) or set(value) != {'parent', 'child'}:
        raise MappingError(f'{where} must be {{parent: FRAME, child: FRAME}}, got {value!r}')
    return str(value['parent']), str(value['child'])


def _state_source(item: Any, layout: str, where: str) -> StateSource:
    if not isinstance(item, dict):
        raise MappingError(f'{where} must be a mapping, got {item!r}')
    unknown = set(item) - {'slots', 'topic', 'field', 'indices', 'tf', 'scale', 'offset'}
    if unknown:
        raise MappingError(f'{where}: unknown keys {sorted(unknown)}')
    slots = str(item.get('slots', ''))
    if slots not in SLOTS[layout]:
        raise MappingError(f'{where}.slots: {slots!r} is not a slot group of the {layout} layout '
                           f'(known: {", ".join(SLOTS[layout])})')
    tf = _pair(item['tf'], f'{where}.tf') if 'tf' in item else None
    topic = str(item.get('topic', '/tf' if tf else ''))
    if not topic:
        raise MappingError(f'{where}: needs a topic (or tf: {{parent, child}})')
    indices = item.get('indices')
    if indices is not None and not (isinstance(indices, list) and all(isinstance(i, int) for i in indices)):
        raise MappingError(f'{where}.indices must be a list of integers, got {indices!r}')
    size = len(range(STATE_SIZES[layout])[SLOTS[layout][slots]])
    offset = item.get('offset', 0)
    if not isinstance(offset, int) or not 0 <= offset < size:
        raise MappingError(f'{where}.offset must be an integer in 0..{size - 1}, got {offset!r}')
    return StateSource(slots=slots, topic=topic, field=str(item.get('field', '')),
                       indices=tuple(indices) if indices is not None else None, tf=tf,
                       scale=float(item.get('scale', 1.0)), offset=offset)


def load_mapping(path: Path) -> TopicMapping:
    """Read and check a mapping file.

    Raises:
        MappingError: Not YAML, unknown keys, an unknown layout or slot group, a missing topic.

    """
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MappingError(f'mapping {path}: cannot read it ({exc})') from None
    if not isinstance(doc, dict):
        raise MappingError(f'mapping {path}: expected a mapping at the top level')
    src = f'mapping {path}'
    unknown = set(doc) - {'layout', 'state', 'clock', 'tolerance_ms', 'force', 'image', 'extrinsics'}
    if unknown:
        raise MappingError(f'{src}: unknown keys {sorted(unknown)}')
    layout = str(doc.get('layout', 'rig'))
    if layout not in LAYOUTS:
        raise MappingError(f'{src}: layout must be one of {LAYOUTS}, got {layout!r}')
    state = doc.get('state')
    native = isinstance(state, dict) and bool(state.get('native'))
    sources: tuple[StateSource, ...] = ()
    if native:
        if layout != 'rig':
            raise MappingError(f'{src}: a native RigState state needs layout: rig')
        clock = str(state.get('topic', topics.RIG_STATE))
    else:
        if not isinstance(state, list) or not state:
            raise MappingError(f'{src}: state must be a list of sources or {{native: true, topic: ...}}')
        sources = tuple(_state_source(item, layout, f'{src}: state[{i}]') for i, item in enumerate(state))
        clock = str(doc.get('clock', sources[0].topic))
        filled = {s.slots for s in sources}
        for need in REQUIRED[layout]:
            covered = any(SLOTS[layout][need].start >= SLOTS[layout][f].start
                          and SLOTS[layout][need].stop <= SLOTS[layout][f].stop for f in filled)
            if not covered:
                raise MappingError(f'{src}: no state source fills {need!r} (required for a {layout} state)')
    force = doc.get('force') or {}
    image = doc.get('image') or {}
    extr = doc.get('extrinsics') or {}
    for name, section, keys in (('force', force, {'topic', 'frame', 'sign'}),
                                ('image', image, {'topic', 'camera_info'}),
                                ('extrinsics', extr, {'topic', 'base', 'camera'})):
        if not isinstance(section, dict) or set(section) - keys:
            raise MappingError(f'{src}: {name} takes the keys {sorted(keys)}, got {section!r}')
    if 'topic' not in force or 'topic' not in image:
        raise MappingError(f'{src}: force.topic and image.topic are required')
    sign = tuple(float(v) for v in force.get('sign', (1, 1, 1)))
    if len(sign) != 3 or any(v not in (-1.0, 1.0) for v in sign):
        raise MappingError(f'{src}: force.sign must be three of 1 or -1, got {force.get("sign")!r}')
    return TopicMapping(
        layout=layout, native=native, clock=clock, state=sources,
        tolerance_ms=float(doc.get('tolerance_ms', 20.0)),
        force_topic=str(force['topic']), force_frame=str(force.get('frame', 'unspecified')),
        force_sign=(sign[0], sign[1], sign[2]),
        image_topic=str(image['topic']), info_topic=str(image.get('camera_info', '')),
        tf_static_topic=str(extr.get('topic', topics.TF_STATIC)), base_frame=str(extr.get('base', '')),
        camera_frame=str(extr.get('camera', '')), source=str(path),
    )


def check_bag(mapping: TopicMapping, available: dict[str, str], bag: str) -> None:
    """Raise one :class:`MappingMismatchError` listing every topic the mapping names that ``bag``
    lacks or holds with another type; ``available`` is the bag's topic -> type."""
    problems = []
    for topic, types in mapping.topics().items():
        if topic not in available:
            problems.append(f'topic {topic!r} not found')
        elif types and available[topic] not in types:
            problems.append(f'{topic!r} carries {available[topic]}, expected {" or ".join(types)}')
    if problems:
        listing = ', '.join(f'{t} ({m})' for t, m in sorted(available.items()))
        raise MappingMismatchError(f'{bag}: the mapping ({mapping.source}) does not fit: '
                                   f'{"; ".join(problems)}. The bag has: {listing}')


def flatten(value: Any) -> np.ndarray:
    """Numbers of a field: a scalar, a sequence, a numpy array, or a geometry message
    (Point/Vector3: x y z; Quaternion: x y z w; Pose/Transform: position + quaternion;
    Wrench: force + torque)."""
    for parts in (('position', 'orientation'), ('translation', 'rotation'), ('force', 'torque')):
        if all(hasattr(value, p) for p in parts):
            return np.concatenate([flatten(getattr(value, p)) for p in parts])
    if all(hasattr(value, c) for c in 'xyzw'):
        return np.array([value.x, value.y, value.z, value.w], dtype=np.float64)
    if all(hasattr(value, c) for c in 'xyz'):
        return np.array([value.x, value.y, value.z], dtype=np.float64)
    return np.asarray(value, dtype=np.float64).reshape(-1)


def resolve(msg: Any, path: str) -> Any:
    """The field at dotted ``path`` of ``msg`` ('' = the message)."""
    value = msg
    for name in [p for p in path.split('.') if p]:
        value = getattr(value, name)
    return value


def extract(msg: Any, source: StateSource, layout: str) -> np.ndarray:
    """The values ``source`` takes from ``msg`` for its slot group.

    Raises:
        MappingError: The field does not exist, is not numeric, or holds more values than the
            slot group (or an index out of range).

    """
    where = f'{source.topic} field {source.field or "(message)"!r}'
    try:
        values = flatten(resolve(msg, source.field))
    except AttributeError as exc:
        raise MappingError(f'{where}: no such field ({exc})') from None
    except (TypeError, ValueError) as exc:
        raise MappingError(f'{where}: not numeric ({exc})') from None
    if source.indices is not None:
        if any(not -len(values) <= i < len(values) for i in source.indices):
            raise MappingError(f'{where}: indices {list(source.indices)} out of range for '
                               f'{len(values)} values')
        values = values[list(source.indices)]
    size = len(range(STATE_SIZES[layout])[SLOTS[layout][source.slots]]) - source.offset
    if len(values) > size:
        raise MappingError(f'{where}: {len(values)} values for {size} slots of group {source.slots!r} '
                           f'from offset {source.offset} (pick some with indices)')
    return values * source.scale


def tf_values(msg: Any, parent: str, child: str) -> list[tuple[int, np.ndarray]]:
    """(stamp, [x y z qx qy qz qw]) of the ``parent`` -> ``child`` transforms in a TFMessage."""
    return [(stamp_to_ns(tf.header.stamp), flatten(tf.transform)) for tf in msg.transforms
            if str(tf.header.frame_id).lstrip('/') == parent.lstrip('/')
            and str(tf.child_frame_id).lstrip('/') == child.lstrip('/')]


@dataclass
class SampledSource:
    """One source's samples in arrival order: stamps and value rows."""

    source: StateSource
    stamps: list[int] = field(default_factory=list)
    values: list[np.ndarray] = field(default_factory=list)


def assemble(clock_stamps: np.ndarray, sources: list[SampledSource], layout: str,
             tolerance_ns: int) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """State rows at each clock stamp: each source's latest sample at or before it (within
    ``tolerance_ns``). Returns ``(rows (N, size), complete (N,) bool, missing per source)``."""
    size = STATE_SIZES[layout]
    rows = np.zeros((len(clock_stamps), size), dtype=np.float64)
    complete = np.ones(len(clock_stamps), dtype=bool)
    missing: dict[str, int] = {}
    for sampled in sources:
        s = sampled.source
        name = f'{s.slots} <- {s.topic}' + (f' ({s.tf[0]} -> {s.tf[1]})' if s.tf else f' {s.field}')
        if not sampled.stamps:
            complete[:] = False
            missing[name] = len(clock_stamps)
            continue
        stamps = np.asarray(sampled.stamps, dtype=np.int64)
        order = np.argsort(stamps, kind='stable')
        stamps = stamps[order]
        idx = np.searchsorted(stamps, clock_stamps, side='right') - 1
        ok = idx >= 0
        ok[ok] = clock_stamps[ok] - stamps[idx[ok]] <= tolerance_ns
        first = range(size)[SLOTS[layout][s.slots]].start + s.offset
        for r in np.flatnonzero(ok):
            v = sampled.values[order[idx[r]]]
            rows[r, first:first + len(v)] = v
        complete &= ok
        if (~ok).any():
            missing[name] = int((~ok).sum())
    return rows, complete, missing
