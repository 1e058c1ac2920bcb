"""The small host interface every node is written against (DESIGN.md, layer 6).

A node class receives a :class:`NodeContext` and uses only it: parameters, publishers,
subscriptions, timers, the clock, logging and messages. Two hosts implement it: the
in-process host with a simulated clock (:mod:`dafoes_ros.nodes.host.inprocess`) and the
rclpy adapter (:mod:`dafoes_ros.nodes.host.rclpy_host`). On both, messages are the rosbags
objects of :mod:`dafoes_ros.msgs` (build them with ``ctx.msg``; ``ns_to_stamp`` for stamps).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection
from typing import Any, ClassVar, Protocol, TypeVar

from dafoes_ros.nodes.host.params import ParamValue
from dafoes_ros.realtime.loop import LoopStats
from dafoes_ros.realtime.process import SchedulingReport

C = TypeVar('C')

#: Sensor-data style default queue depth.
DEFAULT_DEPTH = 10


class Publisher(Protocol):
    """Publishes messages of one type on one topic."""

    topic: str

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` to every subscription of the topic."""


class Timer(Protocol):
    """A periodic callback."""

    def cancel(self) -> None:
        """Stop the timer; it never fires again."""


class Loop(Protocol):
    """A started-on-demand real-time loop (:meth:`NodeContext.create_loop`)."""

    stats: LoopStats

    def start(self) -> SchedulingReport:
        """Start running cycles; return the scheduling the loop got."""

    def stop(self) -> None:
        """Stop after the current cycle."""


class NodeContext(Protocol):
    """What a node may use of its host."""

    @property
    def name(self) -> str:
        """The node's name."""

    @property
    def logger(self) -> logging.Logger:
        """Logger with ``debug``/``info``/``warning``/``error``."""

    def declare_parameter(self, name: str, default: ParamValue, description: str = '') -> ParamValue:
        """Declare a parameter typed by ``default``; return its value (override or default).

        Raises:
            ParameterError: The override has another type than the default.

        """

    def declare_config(self, cls: type[C], *, prefix: str = '', exclude: Collection[str] = ()) -> C:
        """Declare one parameter per field of the dataclass ``cls`` (but ``exclude``); return the instance."""

    def create_publisher(
        self, msg_type: str, topic: str, depth: int = DEFAULT_DEPTH, *, latched: bool = False
    ) -> Publisher:
        """Create a publisher of ``msg_type`` (e.g. ``sensor_msgs/msg/Image``).

        With ``latched`` (transient-local durability, as ``/tf_static``) the last ``depth``
        messages are kept and delivered to latched subscriptions created later.
        """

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
        """Subscribe; with ``raw`` the callback receives CDR bytes instead of a message.

        With ``latched`` (transient-local) it also receives what latched publishers kept.
        ``on_lost`` is called with the number of messages newly lost before delivery, where
        the host can tell: its queue dropped them, or the middleware reported them lost.
        ``on_matched`` is called with the number of publishers the subscription is matched
        with, each time it changes (the middleware's matched event; in process: publishers of
        the topic). What a publisher sent before it matched is never delivered (volatile).
        """

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        """Call ``callback`` every ``period_s`` seconds of the host clock."""

    def now_ns(self) -> int:
        """Current time of the host clock, integer nanoseconds."""

    def msg(self, msg_type: str, **fields: Any) -> Any:
        """Build a message of ``msg_type`` for this host, fields at defaults unless given."""

    def post(self, callback: Callable[[], None]) -> None:
        """Run ``callback`` on the executor thread soon; safe to call from any thread."""

    def add_on_shutdown(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` once when the host shuts the node down."""

    def create_loop(
        self, name: str, period_s: float, cycle: Callable[[int], None], *, priority: int = 0
    ) -> Loop:
        """A real-time loop calling ``cycle(now_ns)`` every ``period_s`` once started.

        On the rclpy host: a thread of its own on absolute deadlines, asking for ``SCHED_FIFO``
        at ``priority``; an exception escaping ``cycle`` is raised again on the executor
        thread. On the in-process host: a timer of the simulated clock (deterministic).
        """


class Node:
    """Base of every node class: holds the context and declares the executable name."""

    #: Default node name (and ``ros2 run`` executable name).
    NAME: ClassVar[str]

    def __init__(self, ctx: NodeContext) -> None:
        self.ctx = ctx
