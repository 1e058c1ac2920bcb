"""Small synthetic session bags for the converter tests (written with the project's writer).

Values are functions of the stamp, so a test can check any labels row or frame against the
stamp it carries: the state's ``robot_p.x`` is the stamp in seconds, the force is linear in
time (``fx = t``, ``fy = 2 t``, ``fz = -t``), and each frame's pixels encode its sequence number.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dafoes_ros.formats import topics
from dafoes_ros.msgs import new_message, ns_to_stamp, serialize
from dafoes_ros.recording.bag_writer import BagOptions, BagWriter

T0 = 1_700_000_000_000_000_000
S = 1_000_000_000

STATE = (topics.RIG_STATE, 'dafoes_msgs/msg/RigState')
FORCE = (topics.FORCE_COMPENSATED, 'geometry_msgs/msg/WrenchStamped')
IMAGE = (topics.CAMERA_IMAGE, 'sensor_msgs/msg/Image')
INFO = (topics.CAMERA_INFO, 'sensor_msgs/msg/CameraInfo')


@dataclass(frozen=True)
class Record:
    """One message to write: topic, type, receive time, message."""

    topic: str
    msgtype: str
    recv_ns: int
    msg: Any


def seconds(stamp_ns: int) -> float:
    """Stamp relative to ``T0``, in seconds."""
    return (stamp_ns - T0) / S


def state_msg(stamp_ns: int) -> Any:
    """A RigState whose values follow its stamp."""
    t = seconds(stamp_ns)
    msg = new_message('dafoes_msgs/msg/RigState')
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.robot_pose.position.x = t
    msg.robot_pose.orientation.w = 1.0
    msg.haptic_pose.orientation.w = 1.0
    msg.robot_joints[:] = np.arange(6) * 0.1 + t
    msg.haptic_joints[:] = -np.arange(6) * 0.1
    return msg


def force_msg(stamp_ns: int) -> Any:
    """A WrenchStamped with force ``(t, 2t, -t)``."""
    t = seconds(stamp_ns)
    msg = new_message('geometry_msgs/msg/WrenchStamped')
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = t, 2 * t, -t
    return msg


def frame_pixels(seq: int, width: int, height: int, channels: int) -> np.ndarray:
    """Pixels of frame ``seq``: channel c of pixel (y, x) is ``(seq + 7 y + 3 x + 50 c) % 256``."""
    y, x = np.mgrid[0:height, 0:width]
    planes = [(seq + 7 * y + 3 * x + 50 * c) % 256 for c in range(channels)]
    return np.stack(planes, axis=-1).astype(np.uint8)


def image_msg(
    stamp_ns: int, seq: int, *, width: int = 16, height: int = 12, encoding: str = 'rgb8', pad: int = 0
) -> Any:
    """An Image of ``frame_pixels(seq)`` with ``pad`` bytes of padding per row."""
    channels = 1 if encoding == 'mono8' else 3
    pixels = frame_pixels(seq, width, height, channels).reshape(height, width * channels)
    rows = np.hstack([pixels, np.full((height, pad), 255, dtype=np.uint8)])
    msg = new_message(
        'sensor_msgs/msg/Image',
        height=height,
        width=width,
        encoding=encoding,
        step=width * channels + pad,
        data=rows.reshape(-1),
    )
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def info_msg(stamp_ns: int, width: int = 16, height: int = 12) -> Any:
    """A CameraInfo with a plausible pinhole model."""
    msg = new_message('sensor_msgs/msg/CameraInfo', width=width, height=height, distortion_model='plumb_bob')
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.k[:] = [100.0, 0, width / 2, 0, 100.0, height / 2, 0, 0, 1]
    msg.d = np.array([0.1, -0.01, 0.0, 0.0, 0.0])
    return msg


def periodic(
    rate_hz: float, duration_s: float, start_ns: int = T0, jitter_ns: int = 0, seed: int = 0
) -> list[int]:
    """Stamps at ``rate_hz`` over ``duration_s``, each moved by up to ``jitter_ns``."""
    n = round(duration_s * rate_hz)
    base = start_ns + np.round(np.arange(n) * S / rate_hz).astype(np.int64)
    if jitter_ns:
        base += np.random.default_rng(seed).integers(-jitter_ns, jitter_ns + 1, n)
    return [int(t) for t in base]


def session(
    duration_s: float = 1.0,
    *,
    camera_hz: float = 30.0,
    state_hz: float = 200.0,
    frame_stamps: Iterable[int] | None = None,
    state_stamps: Iterable[int] | None = None,
    force_stamps: Iterable[int] | None = None,
    info: bool = True,
    **image: Any,
) -> list[Record]:
    """Records of a session, received at their stamps (frames 1 ms late); sorted by receive time."""
    frames = periodic(camera_hz, duration_s) if frame_stamps is None else list(frame_stamps)
    states = periodic(state_hz, duration_s) if state_stamps is None else list(state_stamps)
    forces = (
        periodic(state_hz, duration_s, start_ns=T0 + 1_300_000)
        if force_stamps is None
        else list(force_stamps)
    )
    records = [Record(*STATE, t, state_msg(t)) for t in states]
    records += [Record(*FORCE, t, force_msg(t)) for t in forces]
    records += [Record(*IMAGE, t + 1_000_000, image_msg(t, i, **image)) for i, t in enumerate(frames)]
    if info:
        records.append(Record(*INFO, T0, info_msg(T0, image.get('width', 16), image.get('height', 12))))
    return sorted(records, key=lambda r: r.recv_ns)


def write_bag(
    path: Path,
    records: Iterable[Record],
    *,
    custom_data: Mapping[str, str] | None = None,
    storage: str = 'mcap',
    max_bag_size: int = 0,
) -> Path:
    """Write ``records`` (in the given order) to a new bag at ``path``."""
    options = BagOptions(storage=storage, max_bag_size=max_bag_size)
    with BagWriter(path, options=options, custom_data=custom_data) as writer:
        conns: dict[str, Any] = {}
        for rec in records:
            if rec.topic not in conns:
                conns[rec.topic] = writer.add_connection(rec.topic, rec.msgtype)
            writer.write(conns[rec.topic], rec.recv_ns, serialize(rec.msg, rec.msgtype))
    return path
