"""Intra-process delivery between the nodes composed in one process.

rclcpp has intra-process communication; rclpy does not, so in a Python process that composes
several nodes every message between them would be serialized, handed to the middleware and
deserialized again. The :class:`LocalBus` of a composed process lets a publisher hand its
message object straight to the subscriptions of the same process, on one condition that
keeps the graph's behaviour exactly as without it: **each message takes one path**. When the
topic has no matched subscription outside the process, the message goes only to the local
subscribers, as the object itself (raw subscribers get its CDR bytes); when it has one, the
message goes only through the middleware, which also delivers it to the local subscribers.
Local subscribers keep their middleware subscription, so publishers of other processes reach
them as always.

Delivery is synchronous but never re-entrant: a message published from inside a local
callback is queued and delivered when the callback returns, in publication order. A
subscriber must not modify a message it received (several subscribers share it).
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dafoes_ros.msgs import serialize


@dataclass(frozen=True)
class LocalSubscription:
    """One subscription of a composed node: its callback and whether it takes CDR bytes."""

    msg_type: str
    callback: Callable[[Any], None]
    raw: bool


class LocalBus:
    """The local subscriptions of one process, by resolved topic name (see the module docstring)."""

    def __init__(self) -> None:
        self._subscriptions: defaultdict[str, list[LocalSubscription]] = defaultdict(list)
        self._queue: deque[tuple[list[LocalSubscription], Any, str]] = deque()
        self._delivering = False
        #: Messages delivered within the process (not through the middleware), per topic.
        self.delivered: defaultdict[str, int] = defaultdict(int)

    def subscribe(self, topic: str, subscription: LocalSubscription) -> None:
        """Register a subscription of this process on the resolved ``topic``."""
        self._subscriptions[topic].append(subscription)

    def local_count(self, topic: str) -> int:
        """How many subscriptions of this process the resolved ``topic`` has."""
        return len(self._subscriptions.get(topic, ()))

    def deliver(self, topic: str, msg_type: str, msg: Any) -> None:
        """Hand ``msg`` to every local subscription of ``topic`` (queued if called from one)."""
        self.delivered[topic] += 1
        self._queue.append((self._subscriptions[topic], msg, msg_type))
        if self._delivering:
            return
        self._delivering = True
        try:
            while self._queue:
                subscriptions, message, typename = self._queue.popleft()
                data: bytes | None = None
                for sub in subscriptions:
                    if sub.raw:
                        data = serialize(message, typename) if data is None else data
                        sub.callback(data)
                    else:
                        sub.callback(message)
        finally:
            self._delivering = False
            self._queue.clear()
