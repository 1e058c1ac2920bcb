"""The feedback's age where it is rendered: quantiles of the recent ages, and the sender's counts."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from stepclock import StepClock

from dafoes_ros.devices.touch_x.client import TouchXServer, TouchXServerConfig
from dafoes_ros.devices.touch_x.feedback_age import FeedbackAges
from dafoes_ros.devices.touch_x.motion import demo_motion
from dafoes_ros.devices.touch_x.sender import SenderConfig
from dafoes_ros.devices.touch_x.sim import SimulatedTouchX

MS = 1_000_000


def test_quantiles_are_nearest_rank_over_the_most_recent_ages() -> None:
    ages = FeedbackAges(kept=100)
    assert ages.snapshot() == {'feedback_age_samples': 0}
    for k in range(1, 101):  # 1 .. 100 ms
        ages.add(k * MS)
    values = ages.snapshot()
    assert values == {
        'feedback_age_samples': 100,
        'feedback_age_p50_ms': '50.000',
        'feedback_age_p99_ms': '99.000',
        'feedback_age_max_ms': '100.000',
        'feedback_age_max_ever_ms': '100.000',
    }
    for _ in range(100):  # the window moves on; the largest age ever stays
        ages.add(2 * MS)
    values = ages.snapshot()
    assert (values['feedback_age_p99_ms'], values['feedback_age_max_ms']) == ('2.000', '2.000')
    assert values['feedback_age_max_ever_ms'] == '100.000' and ages.count == 200
    with pytest.raises(ValueError, match='kept'):
        FeedbackAges(kept=0)


class Link:
    """The bridge's server on a step clock and the simulated Touch X, 1 ms per step each."""

    def __init__(self) -> None:
        self.clock = StepClock()
        self.server = TouchXServer(TouchXServerConfig(port=0), clock_ns=self.clock)
        self.server.connect()
        config = SenderConfig(port=self.server.port, feedback_timeout_s=0.01)
        self.sim = SimulatedTouchX(config, demo_motion())

    def pump(self, ms: int) -> None:
        for _ in range(ms):
            self.sim.step()
            self.clock.ns += MS
            self.server.poll(0.002)

    def close(self) -> None:
        self.sim.stop()
        self.server.disconnect()


@pytest.fixture
def link() -> Iterator[Link]:
    rig = Link()
    rig.pump(50)
    assert rig.server.peer_connected and rig.sim.sender.connected
    yield rig
    rig.close()


def _age_ms(link: Link) -> float:
    ordered = link.sim.sender.feedback_ages.recent()
    assert ordered, 'no feedback age measured'
    return ordered[-1] / MS


def test_a_stamped_feedback_answers_the_state_received_by_its_stamp(link: Link) -> None:
    stamp = link.clock.ns - 20 * MS  # an estimate of the input of 20 ms ago
    link.server.send_feedback((0.5, 0.0, 0.0), stamp_ns=stamp)
    link.pump(2)
    (record,) = link.sim.feedback
    answered = next(s for s in link.sim.sent if s.seq == record.state_seq)
    assert answered.seq < link.sim.sent[-1].seq - 15
    assert 20.0 <= _age_ms(link) <= 23.0  # on the device's own clock: 20 ms and the link's few steps
    counts = link.sim.sender.counters
    assert (counts['feedback'], counts['feedback_stale'], counts['feedback_unmatched']) == (1, 1, 0)


def test_an_unstamped_feedback_answers_the_newest_state(link: Link) -> None:
    link.server.send_feedback((0.5, 0.0, 0.0))
    link.pump(2)
    assert link.sim.feedback[-1].state_seq >= link.sim.sent[-1].seq - 3
    assert _age_ms(link) <= 3.0
    assert link.sim.sender.counters['feedback_stale'] == 0  # within feedback_timeout_s (10 ms)


def test_a_stamp_older_than_every_state_kept_names_the_oldest(link: Link) -> None:
    link.server.send_feedback((0.5, 0.0, 0.0), stamp_ns=1)
    link.pump(2)
    assert link.sim.feedback[-1].state_seq == link.sim.sent[0].seq  # 50 states: all still kept
    assert _age_ms(link) >= 40.0  # the first state, sent once the session was up


def test_a_state_the_device_no_longer_knows_is_counted_unmatched(link: Link) -> None:
    link.sim.sender.sent_states.clear()  # as after a reconnect
    link.server.send_feedback((0.5, 0.0, 0.0))
    link.pump(2)
    counts = link.sim.sender.counters
    assert (counts['feedback'], counts['feedback_unmatched']) == (1, 1)
    assert link.sim.sender.feedback_ages.count == 0
    assert link.sim.rendered_force != (0.0, 0.0, 0.0)  # rendered all the same, as before


def test_the_sender_reports_the_ages_the_commands_and_the_rendered_force(link: Link) -> None:
    for _ in range(5):
        link.server.send_feedback((0.0, 0.0, 1.2), stamp_ns=link.clock.ns - 5 * MS)
        link.pump(3)
    values = link.sim.sender.diagnostic_values()
    assert values['connected'] is True and values['feedback'] == 5
    assert values['feedback_age_samples'] == 5
    assert 5.0 <= float(str(values['feedback_age_p50_ms'])) <= 8.0
    assert values['feedback_force_max_N'] == '1.2000'
    assert 0.0 < float(str(values['rendered_force_max_N'])) <= 3.0
    assert len(str(values['rendered_force_N']).split()) == 3
