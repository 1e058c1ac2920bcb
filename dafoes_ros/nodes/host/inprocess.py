"""The in-process host: a graph of nodes on one simulated clock, deterministic.

Timers fire at ``start + k * period`` on the simulated clock, earliest first (ties in
creation order). Every publication is queued on each matching subscription (KEEP_LAST with
the subscription's depth: when full, the oldest message is dropped and counted) and all
queued messages are delivered in publication order after each callback, before the clock
moves on (a subscription's ``on_lost`` is called for each message dropped). A latched
publisher (transient-local) keeps its last ``depth`` messages, which a latched subscription
created later receives first. With ``realtime=True`` the host sleeps
so simulated time tracks the wall clock (for loop-deadline measurements), and the garbage
collector runs only in the slack before each deadline (:mod:`.idle_gc`); otherwise it runs
as fast as the callbacks allow.
Exceptions raised by callbacks propagate to the caller of :meth:`InProcessHost.run_for`.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import queue
import time
from collections import deque
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from dafoes_ros.errors import HostError, ParameterError
from dafoes_ros.msgs import new_message, serialize
from dafoes_ros.nodes.host.checks import check_depth, check_message, check_period
from dafoes_ros.nodes.host.idle_gc import IdleCollector
from dafoes_ros.nodes.host.interface import DEFAULT_DEPTH, Node
from dafoes_ros.nodes.host.params import ParameterSet, ParamValue, declare_dataclass, merge_overrides
from dafoes_ros.nodes.lifecycle import LifecycleDriver, LifecycleNode
from dafoes_ros.realtime.loop import PeriodicLoop, SteppedLoop

N = TypeVar('N', bound=Node)
C = TypeVar('C')

#: Default simulated start time: 2023-11-14T22:13:20Z, a plausible ROS time, fixed.
DEFAULT_START_NS = 1_700_000_000_000_000_000


@dataclass
class _Subscription:
    context: InProcessContext
    msg_type: str
    callback: Callable[[Any], None]
    depth: int
    raw: bool
    on_lost: Callable[[int], None] | None = None
    on_matched: Callable[[int], None] | None = None
    queue: deque[tuple[int, Any]] = field(default_factory=deque)
    received: int = 0
    dropped: int = 0


@dataclass
class _Topic:
    name: str
    msg_type: str
    subscriptions: list[_Subscription] = field(default_factory=list)
    #: What each latched publisher of the topic keeps for latched subscriptions to come.
    kept: list[deque[Any]] = field(default_factory=list)
    published: int = 0
    publishers: int = 0

    def matched(self) -> None:
        """Tell the subscriptions that want it how many publishers the topic has now."""
        for sub in self.subscriptions:
            if sub.on_matched is not None:
                sub.on_matched(self.publishers)


class _InProcessPublisher:
    def __init__(self, host: InProcessHost, topic: _Topic, kept: deque[Any] | None) -> None:
        self._host = host
        self._topic = topic
        self._kept = kept
        self.topic = topic.name

    def publish(self, msg: Any) -> None:
        check_message(self.topic, self._topic.msg_type, msg)
        if self._kept is not None:
            self._kept.append(msg)
        self._host._enqueue(self._topic, msg)


class _InProcessTimer:
    def __init__(self, period_ns: int, callback: Callable[[], None], context: InProcessContext) -> None:
        self.period_ns = period_ns
        self.callback = callback
        self.context = context
        self.cancelled = False
        self.fired = 0

    def cancel(self) -> None:
        self.cancelled = True


class InProcessContext:
    """The :class:`~dafoes_ros.nodes.host.interface.NodeContext` of one in-process node."""

    def __init__(self, host: InProcessHost, name: str, overrides: Mapping[str, tuple[Any, str]]) -> None:
        self._host = host
        self._name = name
        self.parameters = ParameterSet(name, overrides)
        self._logger = logging.getLogger(f'dafoes.{name}')
        self.shutdown_callbacks: list[Callable[[], None]] = []

    @property
    def name(self) -> str:
        return self._name

    @property
    def logger(self) -> logging.Logger:
        return self._logger

    def declare_parameter(self, name: str, default: ParamValue, description: str = '') -> ParamValue:
        return self.parameters.declare(name, default)

    def declare_config(self, cls: type[C], *, prefix: str = '', exclude: Collection[str] = ()) -> C:
        return declare_dataclass(self.declare_parameter, cls, prefix, exclude)

    def create_publisher(
        self, msg_type: str, topic: str, depth: int = DEFAULT_DEPTH, *, latched: bool = False
    ) -> _InProcessPublisher:
        entry = self._host._topic(topic, msg_type)
        entry.publishers += 1
        entry.matched()
        kept: deque[Any] | None = None
        if latched:
            check_depth(self._name, topic, depth)
            kept = deque(maxlen=depth)
            entry.kept.append(kept)
        return _InProcessPublisher(self._host, entry, kept)

    def create_subscription(
        self,
        msg_type: str,
        topic: str,
        callback: Callable[[Any], None],
        depth: int = DEFAULT_DEPTH,
        *,
        raw: bool = False,
        latched: bool = False,
        on_lost: Callable[[int], None] | None = None,
        on_matched: Callable[[int], None] | None = None,
    ) -> None:
        check_depth(self._name, topic, depth)
        sub = _Subscription(self, msg_type, callback, depth, raw, on_lost, on_matched)
        entry = self._host._topic(topic, msg_type)
        entry.subscriptions.append(sub)
        if on_matched is not None and entry.publishers:
            on_matched(entry.publishers)
        if latched:
            for kept in entry.kept:
                for msg in kept:
                    self._host._deliver_to(sub, msg)

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> _InProcessTimer:
        check_period(self._name, period_s)
        period_ns = max(1, round(period_s * 1e9))
        timer = _InProcessTimer(period_ns, callback, self)
        self._host._schedule(timer, self._host.now_ns + period_ns)
        return timer

    def now_ns(self) -> int:
        return self._host.now_ns

    def msg(self, msg_type: str, **fields: Any) -> Any:
        return new_message(msg_type, **fields)

    def post(self, callback: Callable[[], None]) -> None:
        self._host._posted.put(callback)

    def add_on_shutdown(self, callback: Callable[[], None]) -> None:
        self.shutdown_callbacks.append(callback)

    def create_loop(
        self, name: str, period_s: float, cycle: Callable[[int], None], *, priority: int = 0
    ) -> SteppedLoop:
        """The loop as a timer of the simulated clock (``priority`` has no meaning here)."""
        return SteppedLoop(PeriodicLoop(name, period_s, cycle), self.create_timer, self.now_ns)


class InProcessHost:
    """Runs nodes in this process on a simulated clock.

    Args:
        start_ns: Simulated time at start.
        realtime: Pace the simulated clock to the wall clock.
        param_files: ROS 2 parameter YAML files applied to every node added.

    """

    def __init__(
        self,
        *,
        start_ns: int = DEFAULT_START_NS,
        realtime: bool = False,
        param_files: Iterable[Path | str] = (),
    ) -> None:
        self.now_ns = start_ns
        self.start_ns = start_ns
        self.realtime = realtime
        self.param_files = list(param_files)
        self.nodes: list[Node] = []
        self.contexts: dict[str, InProcessContext] = {}
        #: The lifecycle of each managed node, by name (trigger transitions with it).
        self.lifecycles: dict[str, LifecycleDriver] = {}
        self.topics: dict[str, _Topic] = {}
        self._timers: list[tuple[int, int, _InProcessTimer]] = []
        self._order = itertools.count()
        self._pending: deque[tuple[int, _Subscription]] = deque()
        self._posted: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._wall_start: float | None = None
        self._closed = False

    # -- graph -------------------------------------------------------------------------
    def add_node(
        self,
        node_cls: type[N],
        *,
        name: str | None = None,
        parameters: Mapping[str, Any] | None = None,
    ) -> N:
        """Create a node of ``node_cls`` named ``name`` (default ``node_cls.NAME``).

        Raises:
            HostError: Name taken or host closed.
            ParameterError: An override has the wrong type or names no parameter.

        """
        if self._closed:
            raise HostError('host is shut down; cannot add nodes')
        node_name = name or node_cls.NAME
        if node_name in self.contexts:
            raise HostError(f'a node named {node_name!r} already runs on this host')
        ctx = InProcessContext(self, node_name, merge_overrides(self.param_files, node_name, parameters))
        self.contexts[node_name] = ctx
        node = node_cls(ctx)
        unused = ctx.parameters.undeclared()
        if unused:
            raise ParameterError(f'node {node_name!r}: unknown parameter(s) {unused}')
        self.nodes.append(node)
        if isinstance(node, LifecycleNode):
            self.lifecycles[node_name] = LifecycleDriver(node)
        return node

    def _topic(self, name: str, msg_type: str) -> _Topic:
        topic = self.topics.get(name)
        if topic is None:
            new_message(msg_type)  # validates the type name
            topic = self.topics[name] = _Topic(name, msg_type)
        elif topic.msg_type != msg_type:
            raise HostError(f'topic {name!r} carries {topic.msg_type}, not {msg_type}')
        return topic

    def _enqueue(self, topic: _Topic, msg: Any) -> None:
        topic.published += 1
        raw: bytes | None = None
        for sub in topic.subscriptions:
            if sub.raw:
                raw = raw if raw is not None else serialize(msg, topic.msg_type)
            self._deliver_to(sub, raw if sub.raw else msg)

    def _deliver_to(self, sub: _Subscription, payload: Any) -> None:
        """Queue ``payload`` (a message, or CDR bytes for a raw subscription) on ``sub``."""
        if sub.raw and not isinstance(payload, bytes):
            payload = serialize(payload, sub.msg_type)
        seq = next(self._order)
        if len(sub.queue) >= sub.depth:
            sub.queue.popleft()
            sub.dropped += 1
            if sub.on_lost is not None:
                sub.on_lost(1)
        sub.queue.append((seq, payload))
        self._pending.append((seq, sub))

    def _schedule(self, timer: _InProcessTimer, at_ns: int) -> None:
        heapq.heappush(self._timers, (at_ns, next(self._order), timer))

    # -- execution ---------------------------------------------------------------------
    def _drain(self) -> None:
        while True:
            while not self._posted.empty():
                self._posted.get_nowait()()
            if not self._pending:
                return
            seq, sub = self._pending.popleft()
            if not sub.queue or sub.queue[0][0] != seq:
                continue  # dropped by KEEP_LAST before delivery
            _, payload = sub.queue.popleft()
            sub.received += 1
            sub.callback(payload)

    def _pace(self, target_ns: int, collector: IdleCollector) -> None:
        if self._wall_start is None:
            self._wall_start = time.perf_counter() - (self.now_ns - self.start_ns) * 1e-9
        deadline = self._wall_start + (target_ns - self.start_ns) * 1e-9
        collector.idle(deadline - time.perf_counter())
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)

    def run_until_ns(self, end_ns: int, *, until: Callable[[], bool] | None = None) -> None:
        """Fire timers and deliver messages until simulated time ``end_ns``.

        Stops early once ``until()`` is true (checked after every timer callback).
        """
        if self._closed:
            raise HostError('host is shut down')
        self._drain()
        if self.realtime:
            with IdleCollector() as collector:
                finished = self._run_timers(end_ns, until, collector)
        else:
            finished = self._run_timers(end_ns, until, None)
        if finished:
            self.now_ns = max(self.now_ns, end_ns)

    def _run_timers(
        self, end_ns: int, until: Callable[[], bool] | None, collector: IdleCollector | None
    ) -> bool:
        """Fire due timers up to ``end_ns``; False when ``until()`` stopped the run early."""
        while self._timers and self._timers[0][0] <= end_ns:
            at_ns, _, timer = heapq.heappop(self._timers)
            if timer.cancelled:
                continue
            if collector is not None:
                self._pace(at_ns, collector)
            self.now_ns = at_ns
            timer.fired += 1
            self._schedule(timer, at_ns + timer.period_ns)
            timer.callback()
            self._drain()
            if until is not None and until():
                return False
        return True

    def due_wall_s(self, at_ns: int) -> float | None:
        """Realtime only: the ``time.perf_counter()`` at which simulated time ``at_ns`` is due
        (None before the first paced step, or without ``realtime``)."""
        if self._wall_start is None:
            return None
        return self._wall_start + (at_ns - self.start_ns) * 1e-9

    def run_for(self, seconds: float, *, until: Callable[[], bool] | None = None) -> None:
        """Advance the simulated clock by ``seconds`` (see :meth:`run_until_ns`)."""
        self.run_until_ns(self.now_ns + round(seconds * 1e9), until=until)

    def spin_once(self) -> None:
        """Deliver posted callbacks and queued messages without moving the clock."""
        self._drain()

    def stats(self) -> dict[str, dict[str, int]]:
        """Per topic: published, and per subscribing node received and dropped counts."""
        out: dict[str, dict[str, int]] = {}
        for name, topic in self.topics.items():
            row = {'published': topic.published}
            for sub in topic.subscriptions:
                row[f'{sub.context.name}.received'] = sub.received
                row[f'{sub.context.name}.dropped'] = sub.dropped
            out[name] = row
        return out

    def shutdown(self) -> None:
        """Deliver what is queued, then run every node's shutdown callbacks (last added first)."""
        if self._closed:
            return
        self._drain()
        self._closed = True
        for ctx in reversed(list(self.contexts.values())):
            for callback in ctx.shutdown_callbacks:
                callback()

    def __enter__(self) -> InProcessHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
