"""The Touch X haptic TCP protocol, version 1 (docs/protocols/touch_x.md): bytes <-> messages.

Frame: ``'TX' | version u8 | type u8 | length u16 | payload | CRC-32 u32``, little-endian,
the CRC-32 (IEEE, as ``zlib.crc32``) over version, type, length and payload. The haptic PC
sends HELLO, STATE and HEARTBEAT; the robot side answers HELLO_ACK and sends FEEDBACK and
HEARTBEAT. A FEEDBACK names the STATE it answers (``state_seq``); :class:`SentStates` turns that
into the feedback's age on the sender's own clock.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

from dafoes_ros.errors import ProtocolError
from dafoes_ros.protocols.framing import FrameFormat, MessageDecoder, RawFrame

#: Protocol versions this implementation speaks.
SUPPORTED_VERSIONS = (1,)
PROTOCOL_VERSION = max(SUPPORTED_VERSIONS)
MAGIC = b'TX'
SEQ_MODULO = 1 << 32
MAX_NAME_BYTES = 32
#: Largest accepted deviation of a STATE quaternion's norm from 1.
QUATERNION_NORM_TOLERANCE = 1e-2
#: STATEs whose send time :class:`SentStates` keeps by default: 4 s at the Touch X's 1 kHz.
SENT_STATES_KEPT = 4096

HELLO = 0x01
HELLO_ACK = 0x02
STATE = 0x10
FEEDBACK = 0x20
HEARTBEAT = 0x30

ACK_ACCEPTED = 0
ACK_UNSUPPORTED_VERSION = 1

_HELLO = struct.Struct('<BBH')
_HELLO_ACK = struct.Struct('<BB')
_STATE = struct.Struct('<IQB3d4d6d')
_FEEDBACK = struct.Struct('<II3d')
_HEARTBEAT = struct.Struct('<IQ')

FORMAT = FrameFormat(
    name='touch_x',
    magic=MAGIC,
    header=struct.Struct('<BBH'),
    type_field=1,
    length_field=2,
    checksum=zlib.crc32,
    checksum_struct=struct.Struct('<I'),
    payload_lengths={
        HELLO: (_HELLO.size, _HELLO.size + MAX_NAME_BYTES),
        HELLO_ACK: (_HELLO_ACK.size, _HELLO_ACK.size),
        STATE: (_STATE.size, _STATE.size),
        FEEDBACK: (_FEEDBACK.size, _FEEDBACK.size),
        HEARTBEAT: (_HEARTBEAT.size, _HEARTBEAT.size),
    },
)

#: Types the robot side receives, and the haptic PC side receives.
FROM_HAPTIC = frozenset({HELLO, STATE, HEARTBEAT})
TO_HAPTIC = frozenset({HELLO_ACK, FEEDBACK, HEARTBEAT})


class TouchXProtocolError(ProtocolError):
    """Bytes on the Touch X link are not a valid frame, or a value cannot be sent."""


@dataclass(frozen=True)
class Hello:
    """Opens a session: the versions the haptic PC speaks, its rate and a device name."""

    min_version: int
    max_version: int
    rate_hz: int
    name: str = ''


@dataclass(frozen=True)
class HelloAck:
    """The robot side's answer: the version chosen, or a refusal status."""

    version: int
    status: int = ACK_ACCEPTED


@dataclass(frozen=True)
class State:
    """One haptic sample: stylus pose (m, quaternion xyzw), 6 joints (rad), buttons."""

    seq: int
    timestamp_ns: int
    buttons: int
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    joints: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Feedback:
    """Force to render on the stylus (N, haptic device frame) and the STATE it answers (``state_seq``)."""

    seq: int
    state_seq: int
    force: tuple[float, float, float]


@dataclass(frozen=True)
class Heartbeat:
    """Keeps a quiet link alive; either side sends it."""

    seq: int
    timestamp_ns: int


Message = Hello | HelloAck | State | Feedback | Heartbeat


class SentStates:
    """When each of the last ``capacity`` STATEs was sent, by sequence number.

    A FEEDBACK names the STATE it answers; its age is the time since that STATE was sent,
    on the sender's clock alone (the two sides' clocks are never compared). Pure: the caller
    passes its clock's readings. The slots are allocated once, so recording a STATE at the
    device rate allocates nothing; ``capacity`` is a power of two, so that they follow the
    sequence across its wrap.
    """

    def __init__(self, capacity: int = SENT_STATES_KEPT) -> None:
        if capacity < 1 or capacity & (capacity - 1):
            raise ValueError(f'touch_x: SentStates capacity must be a power of two, got {capacity}')
        self._seqs = [-1] * capacity
        self._times = [0] * capacity

    def clear(self) -> None:
        """Forget every STATE (a new session)."""
        n = len(self._seqs)
        self._seqs[:] = [-1] * n

    def record(self, seq: int, sent_ns: int) -> None:
        """STATE ``seq`` was sent at ``sent_ns``."""
        slot = seq % len(self._seqs)
        self._seqs[slot] = seq
        self._times[slot] = sent_ns

    def sent_ns(self, seq: int) -> int | None:
        """When STATE ``seq`` was sent, or None if it is not among the last ``capacity``."""
        slot = seq % len(self._seqs)
        return self._times[slot] if self._seqs[slot] == seq else None

    def age_ns(self, feedback: Feedback, now_ns: int) -> int | None:
        """How long ago the STATE that ``feedback`` answers was sent (None: not a STATE kept)."""
        sent = self.sent_ns(feedback.state_seq)
        return None if sent is None else now_ns - sent


def negotiate(hello: Hello) -> int | None:
    """The highest version both sides speak, or None if there is none."""
    common = [v for v in SUPPORTED_VERSIONS if hello.min_version <= v <= hello.max_version]
    return max(common) if common else None


def _check_finite(field: str, values: tuple[float, ...]) -> None:
    if not all(math.isfinite(v) for v in values):
        raise TouchXProtocolError(f'touch_x: {field} must be finite, got {values}')


def _check_quaternion(q: tuple[float, ...]) -> None:
    _check_finite('orientation', q)
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise TouchXProtocolError(f'touch_x: orientation quaternion norm {norm:.4f} is not 1')


def _check_state(msg: State) -> None:
    _check_finite('position', msg.position)
    _check_quaternion(msg.orientation)
    _check_finite('joints', msg.joints)


def _payload(msg: Message) -> tuple[int, bytes]:
    if isinstance(msg, State):
        _check_state(msg)
        return STATE, _STATE.pack(
            msg.seq, msg.timestamp_ns, msg.buttons, *msg.position, *msg.orientation, *msg.joints
        )
    if isinstance(msg, Feedback):
        _check_finite('force', msg.force)
        return FEEDBACK, _FEEDBACK.pack(msg.seq, msg.state_seq, *msg.force)
    if isinstance(msg, Heartbeat):
        return HEARTBEAT, _HEARTBEAT.pack(msg.seq, msg.timestamp_ns)
    if isinstance(msg, Hello):
        name = msg.name.encode('utf-8')
        if len(name) > MAX_NAME_BYTES:
            raise TouchXProtocolError(f'touch_x: HELLO name longer than {MAX_NAME_BYTES} bytes: {msg.name!r}')
        return HELLO, _HELLO.pack(msg.min_version, msg.max_version, msg.rate_hz) + name
    if isinstance(msg, HelloAck):
        return HELLO_ACK, _HELLO_ACK.pack(msg.version, msg.status)
    raise TouchXProtocolError(f'touch_x: cannot encode {type(msg).__name__}')


def encode(msg: Message, version: int = PROTOCOL_VERSION) -> bytes:
    """Encode one message as a frame of protocol ``version``.

    Raises:
        TouchXProtocolError: A value is out of its field's range or not finite.

    """
    try:
        msg_type, payload = _payload(msg)
        return FORMAT.encode((version, msg_type, len(payload)), payload)
    except struct.error as exc:
        raise TouchXProtocolError(f'touch_x: cannot encode {msg!r}: {exc}') from None


def parse_payload(msg_type: int, payload: bytes) -> Message:
    """Parse the payload of a frame whose framing and CRC are already checked.

    Raises:
        TouchXProtocolError: The values are invalid (non-finite, bad quaternion, bad name)
            or the payload has the wrong size for its type.

    """
    try:
        return _parse(msg_type, payload)
    except struct.error as exc:
        raise TouchXProtocolError(f'touch_x: bad payload for type 0x{msg_type:02x}: {exc}') from None


def _parse(msg_type: int, payload: bytes) -> Message:
    if msg_type == STATE:
        v = _STATE.unpack(payload)
        state = State(v[0], v[1], v[2], v[3:6], v[6:10], v[10:16])
        _check_state(state)
        return state
    if msg_type == FEEDBACK:
        seq, state_seq, *force = _FEEDBACK.unpack(payload)
        _check_finite('force', tuple(force))
        return Feedback(seq, state_seq, (force[0], force[1], force[2]))
    if msg_type == HEARTBEAT:
        return Heartbeat(*_HEARTBEAT.unpack(payload))
    if msg_type == HELLO:
        low, high, rate = _HELLO.unpack_from(payload)
        try:
            name = payload[_HELLO.size :].decode('utf-8')
        except UnicodeDecodeError:
            raise TouchXProtocolError('touch_x: HELLO name is not UTF-8') from None
        if low > high:
            raise TouchXProtocolError(f'touch_x: HELLO version range {low}..{high} is empty')
        return Hello(low, high, rate, name)
    if msg_type == HELLO_ACK:
        return HelloAck(*_HELLO_ACK.unpack(payload))
    raise TouchXProtocolError(f'touch_x: unknown message type 0x{msg_type:02x}')


class TouchXDecoder(MessageDecoder[Message]):
    """Stream decoder for one direction of the link.

    Args:
        accept: :data:`FROM_HAPTIC` on the robot side, :data:`TO_HAPTIC` on the haptic PC.
        version: Negotiated version; frames of another version are refused (HELLO and
            HELLO_ACK excepted, which carry the version negotiation itself).

    """

    def __init__(self, accept: frozenset[int], version: int = PROTOCOL_VERSION) -> None:
        super().__init__(FORMAT, accept, TouchXProtocolError, self._frame)
        self.version = version

    def _frame(self, frame: RawFrame) -> Message:
        version = frame.header[0]
        if frame.msg_type not in (HELLO, HELLO_ACK) and version != self.version:
            raise TouchXProtocolError(
                f'touch_x: frame of protocol version {version}, session speaks {self.version}'
            )
        return parse_payload(frame.msg_type, frame.payload)
