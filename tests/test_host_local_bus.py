"""The intra-process bus of composed nodes: order, no re-entrancy, raw subscribers, errors."""

from __future__ import annotations

from typing import Any

import pytest

from dafoes_ros.msgs import deserialize, new_message
from dafoes_ros.nodes.host.local_bus import LocalBus, LocalSubscription

WRENCH = 'geometry_msgs/msg/WrenchStamped'


def wrench(fx: float) -> Any:
    msg = new_message(WRENCH)
    msg.wrench.force.x = fx
    return msg


def test_each_local_subscription_gets_the_message_and_raw_ones_its_cdr_bytes() -> None:
    bus, seen, raw = LocalBus(), [], []
    bus.subscribe('/f', LocalSubscription(WRENCH, seen.append, raw=False))
    bus.subscribe('/f', LocalSubscription(WRENCH, raw.append, raw=True))
    assert bus.local_count('/f') == 2 and bus.local_count('/g') == 0
    message = wrench(1.5)
    bus.deliver('/f', WRENCH, message)
    assert seen == [message]
    assert deserialize(raw[0], WRENCH).wrench.force.x == 1.5
    assert bus.delivered['/f'] == 1


def test_a_message_published_from_a_callback_waits_until_the_callback_returns() -> None:
    bus, log = LocalBus(), []

    def first(msg: Any) -> None:
        log.append(('first', msg.wrench.force.x))
        if msg.wrench.force.x == 1.0:
            bus.deliver('/g', WRENCH, wrench(2.0))
            log.append(('first done', 1.0))

    bus.subscribe('/f', LocalSubscription(WRENCH, first, raw=False))
    bus.subscribe(
        '/g', LocalSubscription(WRENCH, lambda m: log.append(('second', m.wrench.force.x)), raw=False)
    )
    bus.deliver('/f', WRENCH, wrench(1.0))
    assert log == [('first', 1.0), ('first done', 1.0), ('second', 2.0)]


def test_an_error_in_a_callback_reaches_the_publisher_and_drops_what_was_queued() -> None:
    bus, later = LocalBus(), []

    def failing(msg: Any) -> None:
        bus.deliver('/g', WRENCH, wrench(3.0))
        raise ValueError('bad callback')

    bus.subscribe('/f', LocalSubscription(WRENCH, failing, raw=False))
    bus.subscribe('/g', LocalSubscription(WRENCH, later.append, raw=False))
    with pytest.raises(ValueError, match='bad callback'):
        bus.deliver('/f', WRENCH, wrench(1.0))
    assert later == []
    bus.deliver('/g', WRENCH, wrench(4.0))  # the bus works on afterwards
    assert [m.wrench.force.x for m in later] == [4.0]
