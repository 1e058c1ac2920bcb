"""Touch X protocol v1: frame layout, round trips, validation, versions, fuzzing and recovery."""

from __future__ import annotations

import math
import struct
import zlib

import pytest
from fuzzing import drain, fuzz_stream
from hypothesis import given, settings
from hypothesis import strategies as st

from dafoes_ros.protocols import touch_x as tx

FUZZ_INPUTS = 100_000

STATE = tx.State(
    seq=41,
    timestamp_ns=1_700_000_000_123_456_789,
    buttons=3,
    position=(0.01, -0.02, 0.03),
    orientation=(0.0, 0.0, math.sin(0.25), math.cos(0.25)),
    joints=(0.1, -0.2, 0.3, -0.4, 0.5, -0.6),
)


def _state(seq: int) -> tx.State:
    return tx.State(seq, 1000 + seq, seq & 3, STATE.position, STATE.orientation, STATE.joints)


def test_state_frame_layout_is_the_documented_one() -> None:
    frame = tx.encode(STATE)
    assert frame[:2] == b'TX'
    version, msg_type, length = struct.unpack_from('<BBH', frame, 2)
    assert (version, msg_type, length) == (1, 0x10, 117)
    assert len(frame) == 2 + 4 + 117 + 4
    (crc,) = struct.unpack_from('<I', frame, len(frame) - 4)
    assert crc == zlib.crc32(frame[2:-4])
    seq, stamp, buttons = struct.unpack_from('<IQB', frame, 6)
    assert (seq, stamp, buttons) == (41, STATE.timestamp_ns, 3)
    assert struct.unpack_from('<3d', frame, 6 + 13) == STATE.position


@pytest.mark.parametrize(
    'msg',
    [
        STATE,
        tx.Feedback(7, 41, (0.5, -1.0, 2.25)),
        tx.Heartbeat(3, 123456789),
        tx.Hello(1, 3, 1000, 'touch_x_left'),
        tx.HelloAck(1),
        tx.HelloAck(0, tx.ACK_UNSUPPORTED_VERSION),
    ],
)
def test_round_trip_through_the_stream_decoder_in_small_chunks(msg: tx.Message) -> None:
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC | tx.TO_HAPTIC)
    frame = tx.encode(msg) * 2
    out = []
    for i in range(0, len(frame), 5):
        decoder.feed(frame[i : i + 5])
        out += drain(decoder, tx.TouchXProtocolError)[0]
    assert out == [msg, msg]


def test_sequence_and_timestamp_extremes_survive() -> None:
    msg = tx.State(2**32 - 1, 2**64 - 1, 255, STATE.position, STATE.orientation, STATE.joints)
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    decoder.feed(tx.encode(msg))
    assert decoder.next_message() == msg


@pytest.mark.parametrize(
    ('field', 'value', 'text'),
    [
        ('position', (math.nan, 0.0, 0.0), 'position must be finite'),
        ('orientation', (0.0, 0.0, 0.0, 2.0), 'norm'),
        ('joints', (math.inf, 0, 0, 0, 0, 0), 'joints must be finite'),
        ('seq', 2**32, 'cannot encode'),
    ],
)
def test_invalid_values_are_refused_when_encoding(field: str, value: object, text: str) -> None:
    fields = {**STATE.__dict__, field: value}
    with pytest.raises(tx.TouchXProtocolError, match=text):
        tx.encode(tx.State(**fields))


def test_a_received_state_with_nan_is_a_protocol_error_then_the_stream_goes_on() -> None:
    bad = tx.encode(STATE)
    payload = bytearray(bad[6:-4])
    struct.pack_into('<d', payload, 13, math.nan)
    body = bad[2:6] + bytes(payload)
    forged = b'TX' + body + struct.pack('<I', zlib.crc32(body))
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    decoder.feed(forged + tx.encode(STATE))
    with pytest.raises(tx.TouchXProtocolError, match='position must be finite'):
        decoder.next_message()
    assert decoder.next_message() == STATE


def test_a_corrupted_frame_fails_its_crc_and_the_next_one_is_read() -> None:
    frame = bytearray(tx.encode(STATE))
    frame[30] ^= 0x01
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    decoder.feed(bytes(frame) + tx.encode(_state(42)))
    out, errors = drain(decoder, tx.TouchXProtocolError)
    assert out == [_state(42)]
    assert errors >= 1


def test_types_of_the_other_direction_are_refused() -> None:
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    decoder.feed(tx.encode(tx.Feedback(1, 1, (0.0, 0.0, 0.0))))
    with pytest.raises(tx.TouchXProtocolError, match='unexpected message type 0x20'):
        decoder.next_message()


def test_frames_of_another_version_are_refused_except_the_handshake() -> None:
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    decoder.feed(tx.encode(STATE, version=2) + tx.encode(tx.Hello(2, 2, 1000), version=2))
    with pytest.raises(tx.TouchXProtocolError, match='version 2'):
        decoder.next_message()
    assert decoder.next_message() == tx.Hello(2, 2, 1000)


def test_version_negotiation_picks_the_highest_common_version() -> None:
    assert tx.negotiate(tx.Hello(1, 5, 1000)) == 1
    assert tx.negotiate(tx.Hello(2, 5, 1000)) is None


def test_hello_name_is_bounded_and_utf8() -> None:
    with pytest.raises(tx.TouchXProtocolError, match='longer than 32'):
        tx.encode(tx.Hello(1, 1, 1000, 'x' * 33))
    assert tx.parse_payload(tx.HELLO, struct.pack('<BBH', 1, 1, 500) + 'bras gauche é'.encode()) == tx.Hello(
        1, 1, 500, 'bras gauche é'
    )
    with pytest.raises(tx.TouchXProtocolError, match='UTF-8'):
        tx.parse_payload(tx.HELLO, struct.pack('<BBH', 1, 1, 500) + b'\xff\xfe')


@pytest.mark.timeout(120)
def test_fuzz_100k_inputs_robot_side_only_protocol_errors_and_recovery() -> None:
    seeds = [tx.encode(_state(k)) for k in (0, 1, 2**31)]
    seeds += [tx.encode(tx.Hello(1, 1, 1000, 'sim')), tx.encode(tx.Heartbeat(5, 6))]
    seeds.append(seeds[0][:50] + seeds[1])
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    result = fuzz_stream(
        decoder,
        tx.TouchXProtocolError,
        seeds=seeds,
        magic=tx.MAGIC,
        valid=lambda i: (tx.encode(_state(i)), _state(i)),
        inputs=FUZZ_INPUTS,
        seed=20240501,
    )
    assert result.protocol_errors > FUZZ_INPUTS // 10  # the mutations did produce bad frames
    assert result.first_frame_lost == 0


@pytest.mark.timeout(120)
def test_fuzz_100k_inputs_haptic_side_only_protocol_errors_and_recovery() -> None:
    def feedback(i: int) -> tx.Feedback:
        return tx.Feedback(i, i + 1, (0.1 * (i % 7), -0.5, 1.0))

    seeds = [tx.encode(feedback(k)) for k in (0, 3)] + [
        tx.encode(tx.HelloAck(1)),
        tx.encode(tx.Heartbeat(1, 2)),
    ]
    decoder = tx.TouchXDecoder(tx.TO_HAPTIC)
    result = fuzz_stream(
        decoder,
        tx.TouchXProtocolError,
        seeds=seeds,
        magic=tx.MAGIC,
        valid=lambda i: (tx.encode(feedback(i)), feedback(i)),
        inputs=FUZZ_INPUTS,
        seed=77,
    )
    assert result.protocol_errors > FUZZ_INPUTS // 10
    assert result.first_frame_lost == 0


@settings(max_examples=500, deadline=None, derandomize=True)
@given(st.sampled_from(sorted(tx.FORMAT.payload_lengths)), st.binary(max_size=160))
def test_hypothesis_payload_parser_raises_only_its_error(msg_type: int, payload: bytes) -> None:
    kinds = {tx.STATE: tx.State, tx.FEEDBACK: tx.Feedback, tx.HEARTBEAT: tx.Heartbeat, tx.HELLO: tx.Hello}
    kinds[tx.HELLO_ACK] = tx.HelloAck
    try:
        msg = tx.parse_payload(msg_type, payload)
    except tx.TouchXProtocolError:
        return
    assert isinstance(msg, kinds[msg_type])


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.binary(max_size=140), max_size=10))
def test_hypothesis_chunk_streams_then_a_valid_frame(chunks: list[bytes]) -> None:
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    for chunk in chunks:
        decoder.feed(chunk)
        drain(decoder, tx.TouchXProtocolError)
    decoder.feed(tx.encode(STATE))
    assert drain(decoder, tx.TouchXProtocolError)[0][-1] == STATE


def test_a_long_stream_fed_in_recv_sized_chunks_loses_no_frame() -> None:
    frames = [tx.encode(_state(k)) for k in range(1500)]  # ~190 kB: frames straddle the chunks
    data = b''.join(frames)
    decoder = tx.TouchXDecoder(tx.FROM_HAPTIC)
    out = []
    for start in range(0, len(data), 65536):
        decoder.feed(data[start : start + 65536])
        out += drain(decoder, tx.TouchXProtocolError)[0]
    assert [s.seq for s in out] == list(range(1500))
    assert decoder.skipped == 0


def test_a_feedback_is_as_old_as_the_state_it_answers_was_sent() -> None:
    sent = tx.SentStates(capacity=8)
    for seq in range(10):
        sent.record(seq, 1_000 * seq)
    assert sent.age_ns(tx.Feedback(0, 7, (0.0, 0.0, 0.0)), 9_500) == 2_500
    assert sent.sent_ns(9) == 9_000
    assert sent.sent_ns(1) is None  # overwritten by seq 9: older than the 8 kept
    assert sent.age_ns(tx.Feedback(0, 12, (0.0, 0.0, 0.0)), 9_500) is None  # never sent
    sent.clear()
    assert sent.sent_ns(9) is None


def test_sent_states_follow_the_sequence_across_its_wrap() -> None:
    sent = tx.SentStates(capacity=4)
    seqs = [(tx.SEQ_MODULO - 2 + k) % tx.SEQ_MODULO for k in range(4)]  # ..., 2^32 - 1, 0, 1
    for k, seq in enumerate(seqs):
        sent.record(seq, 10 * k)
    assert [sent.sent_ns(s) for s in seqs] == [0, 10, 20, 30]
    for capacity in (0, 5):  # a power of two divides 2^32: no two of the last `capacity` share a slot
        with pytest.raises(ValueError, match='power of two'):
            tx.SentStates(capacity=capacity)
