"""The rclpy host: runs one node class as a real ROS 2 node (``ros2 run dafoes_ros <name>``).

A thin adapter of :class:`~dafoes_ros.nodes.host.interface.NodeContext` onto
``rclpy.node.Node``. Nodes see the same messages on both hosts: the rosbags objects of
:mod:`dafoes_ros.msgs`. Publishers send them as CDR bytes (``publish`` of serialized data)
and subscriptions take raw CDR and deserialize it, so only the type support of each
message class is taken from the ROS installation. Parameters are declared with dynamic
typing and then checked by :mod:`~dafoes_ros.nodes.host.params`, so a wrong type in a
parameter file gives the same error as on the in-process host.

Only ``dafoes_ros.nodes.host.entry`` imports this module, and only when a node runs.
"""

from __future__ import annotations

import array
import importlib
import logging
import queue
import signal
import sys
import time
from collections.abc import Callable, Collection, Sequence
from typing import Any, TypeVar

import rclpy
import rclpy.lifecycle
import rclpy.node
from lifecycle_msgs.msg import Transition as TransitionMsg
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle.managed_entity import ManagedEntity
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions

from dafoes_ros.errors import DafoesError, HostError
from dafoes_ros.msgs import deserialize, new_message, ns_to_stamp, serialize
from dafoes_ros.nodes.host.checks import check_depth, check_message, check_period
from dafoes_ros.nodes.host.interface import DEFAULT_DEPTH, Node, Timer
from dafoes_ros.nodes.host.local_bus import LocalBus, LocalSubscription
from dafoes_ros.nodes.host.params import ParamValue, check_default, check_value, declare_dataclass
from dafoes_ros.nodes.lifecycle import TRANSITIONS, LifecycleNode, State, Transition
from dafoes_ros.realtime.loop import PeriodicLoop
from dafoes_ros.realtime.process import configure_interpreter, freeze_heap, realtime_process, set_niceness

C = TypeVar('C')

#: Exit status of a node stopped by a project error (bad parameter, device down, ...).
EXIT_ERROR = 1

#: Longest wait of the executor before it checks for Ctrl-C, seconds.
WAKE_S = 0.1

#: Longest wait for a ``/diagnostics`` subscriber before a node's fatal error is published, seconds.
FATAL_MATCH_S = 2.0

#: Seconds the executor still spins after a stop request, taking what already arrived.
DRAIN_S = 0.5

#: Longest wait at shutdown for subscribers to acknowledge the last messages, seconds.
FLUSH_S = 1.0

#: Executors :func:`run_nodes` can use, and the default.
EXECUTORS = ('events', 'single')
DEFAULT_EXECUTOR = 'events'


def message_class(msg_type: str) -> Any:
    """The rosidl Python class of ``msg_type`` (``pkg/msg/Name``), as ``get_message`` finds it.

    Raises:
        HostError: Malformed name, or the package is not installed in this ROS environment.

    """
    parts = msg_type.split('/')
    if len(parts) != 3 or not all(parts):
        raise HostError(f'message type {msg_type!r} is not of the form pkg/msg/Name')
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError) as exc:
        raise HostError(f'message type {msg_type!r} is not available to rclpy: {exc}') from None


class _RcutilsHandler(logging.Handler):
    """Forwards ``logging`` records to the node's rcutils logger (``/rosout``, console)."""

    def __init__(self, ros_logger: Any) -> None:
        super().__init__(logging.DEBUG)
        self._ros = ros_logger

    def emit(self, record: logging.LogRecord) -> None:
        # One call line per severity: rcutils keys its per-call-site state on the caller's
        # line and refuses a call site whose severity changes between calls.
        text = self.format(record)
        if record.levelno >= logging.CRITICAL:
            self._ros.fatal(text)
        elif record.levelno >= logging.ERROR:
            self._ros.error(text)
        elif record.levelno >= logging.WARNING:
            self._ros.warning(text)
        elif record.levelno >= logging.INFO:
            self._ros.info(text)
        else:
            self._ros.debug(text)


def qos_profile(depth: int, latched: bool) -> QoSProfile:
    """KEEP_LAST ``depth``; transient-local durability when ``latched`` (as ``/tf_static``)."""
    if latched:
        return QoSProfile(depth=depth, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(depth=depth)


class _RclpyPublisher:
    """Publishes CDR bytes, or hands the message to the subscriptions of its own process.

    A message on a volatile (not latched) topic without a matched subscription reaches no one,
    so it is dropped before serialization (``/robot/ee_pose`` without a viewer, say). In a
    composed process (``bus`` given), a volatile topic whose every matched subscription is in
    this process is delivered within it (:mod:`~dafoes_ros.nodes.host.local_bus`).
    :attr:`count` counts the messages that went out, either way.
    """

    def __init__(
        self,
        node: rclpy.node.Node,
        msg_type: str,
        topic: str,
        depth: int,
        latched: bool,
        bus: LocalBus | None,
    ) -> None:
        self.topic = topic
        self.msg_type = msg_type
        self._pub = node.create_publisher(message_class(msg_type), topic, qos_profile(depth, latched))
        warm_up(msg_type)
        self._resolved = self._pub.topic_name
        self._latched = latched
        self._bus = bus
        #: Messages published so far (logged at shutdown, so a bag can be checked against it).
        self.count = 0

    def publish(self, msg: Any) -> None:
        check_message(self.topic, self.msg_type, msg)
        if not self._latched:
            matched = self._pub.get_subscription_count()
            local = self._bus.local_count(self._resolved) if self._bus is not None else 0
            if matched <= local:
                if local and self._bus is not None:
                    self._bus.deliver(self._resolved, self.msg_type, msg)
                    self.count += 1
                return
        self._pub.publish(serialize(msg, self.msg_type))
        self.count += 1

    def flush(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for every subscriber to acknowledge what was sent (reliable QoS)."""
        return bool(self._pub.wait_for_all_acked(Duration(nanoseconds=max(0, int(timeout_s * 1e9)))))


def warm_up(msg_type: str) -> None:
    """Build, serialize and deserialize one ``msg_type`` message now.

    rosbags generates a type's code on its first use (about 0.1 s): done while the node is
    built, not in the first callback of a running loop.
    """
    deserialize(serialize(new_message(msg_type), msg_type), msg_type)


def _from_ros(value: Any, default: ParamValue) -> Any:
    """A parameter value as plain Python, as the in-process host would have it.

    rclpy returns numeric arrays as ``array.array``, and an empty YAML list as unset (rcl
    cannot type it), which for a list parameter means the empty list.
    """
    if value is None and isinstance(default, list):
        return []
    return value.tolist() if isinstance(value, array.array) else value


def override_source(args: Sequence[str]) -> str:
    """Where the overrides of a node come from, for error messages (its ``--params-file``s)."""
    files = [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == '--params-file']
    return f'params file(s) {", ".join(files)}' if files else 'ROS parameter overrides'


class RclpyContext:
    """The :class:`~dafoes_ros.nodes.host.interface.NodeContext` of one rclpy node.

    ``post`` wakes the executor from another thread: through a guard condition, or through
    ``executor.create_task`` when the executor given has no guard conditions (rclpy's events
    executor queues tasks thread-safely). The contexts of a composed process share one
    :class:`~dafoes_ros.nodes.host.local_bus.LocalBus`.
    """

    def __init__(
        self,
        node: rclpy.node.Node,
        source: str = 'ROS parameter overrides',
        executor: Executor | None = None,
        bus: LocalBus | None = None,
    ) -> None:
        self.node = node
        self._source = source
        self._logger = logging.getLogger(f'dafoes.{node.get_name()}')
        self._logger.handlers = [_RcutilsHandler(node.get_logger())]
        self._logger.setLevel(logging.DEBUG)
        self._logger.propagate = False
        self._posted: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._wake: Callable[[], object]
        if executor is not None and not isinstance(executor, SingleThreadedExecutor):
            self._wake = lambda: executor.create_task(self._run_posted)
        else:
            self._wake = node.create_guard_condition(self._run_posted).trigger
        self.shutdown_callbacks: list[Callable[[], None]] = []
        self.publishers: list[_RclpyPublisher] = []
        self.loops: list[PeriodicLoop] = []
        self._bus = bus
        self._system_time = not node.get_parameter('use_sim_time').value

    @property
    def name(self) -> str:
        return self.node.get_name()

    @property
    def logger(self) -> logging.Logger:
        return self._logger

    def declare_parameter(self, name: str, default: ParamValue, description: str = '') -> ParamValue:
        default = check_default(self.name, name, default)
        descriptor = ParameterDescriptor(description=description, dynamic_typing=True)
        value = _from_ros(self.node.declare_parameter(name, default, descriptor).value, default)
        return check_value(self.name, name, default, value, self._source)

    def declare_config(self, cls: type[C], *, prefix: str = '', exclude: Collection[str] = ()) -> C:
        return declare_dataclass(self.declare_parameter, cls, prefix, exclude)

    def create_publisher(
        self, msg_type: str, topic: str, depth: int = DEFAULT_DEPTH, *, latched: bool = False
    ) -> _RclpyPublisher:
        publisher = _RclpyPublisher(self.node, msg_type, topic, depth, latched, self._bus)
        self.publishers.append(publisher)
        return publisher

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
        check_depth(self.name, topic, depth)
        warm_up(msg_type)

        def on_raw(data: bytes) -> None:
            callback(data if raw else deserialize(data, msg_type))

        events = None
        if on_lost is not None or on_matched is not None:
            # rclpy.event_handler (Jazzy) by name: the check environment's rclpy predates it.
            handlers = importlib.import_module('rclpy.event_handler')
            events = handlers.SubscriptionEventCallbacks(
                message_lost=None if on_lost is None else lambda info: on_lost(int(info.total_count_change)),
                matched=None if on_matched is None else lambda info: on_matched(int(info.current_count)),
            )
        qos = qos_profile(depth, latched)
        sub = self.node.create_subscription(
            message_class(msg_type), topic, on_raw, qos, event_callbacks=events, raw=True
        )
        if self._bus is not None and not latched:
            self._bus.subscribe(sub.topic_name, LocalSubscription(msg_type, callback, raw))

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        check_period(self.name, period_s)
        return self.node.create_timer(period_s, callback)

    def now_ns(self) -> int:
        """The node's ROS time: the system clock, unless ``use_sim_time`` makes it ``/clock``'s.

        Without simulated time, rclpy's ROS clock reads the system clock; reading it directly
        spares a ``Time`` object per call (called several times per message).
        """
        if self._system_time:
            return time.time_ns()
        return int(self.node.get_clock().now().nanoseconds)

    def msg(self, msg_type: str, **fields: Any) -> Any:
        return new_message(msg_type, **fields)

    def post(self, callback: Callable[[], None]) -> None:
        self._posted.put(callback)
        self._wake()

    def _run_posted(self) -> None:
        while not self._posted.empty():
            self._posted.get_nowait()()

    def add_on_shutdown(self, callback: Callable[[], None]) -> None:
        self.shutdown_callbacks.append(callback)

    def create_loop(
        self, name: str, period_s: float, cycle: Callable[[int], None], *, priority: int = 0
    ) -> PeriodicLoop:
        """A :class:`PeriodicLoop` thread stamped with this node's clock; what escapes ``cycle``
        is raised again on the executor thread (the process stops, reporting it)."""

        def reraise(exc: BaseException) -> None:
            def again() -> None:
                raise exc

            self.post(again)

        loop = PeriodicLoop(
            f'{self.name}.{name}',
            period_s,
            cycle,
            priority=priority,
            stamp_clock=self.now_ns,
            on_error=reraise,
        )
        self.loops.append(loop)
        return loop

    def shutdown(self) -> None:
        """Run what was posted, then the shutdown callbacks in the order they were added.

        Last, log how many messages each publisher sent (``published: /topic=N ...``).
        """
        for loop in self.loops:  # no cycle runs while the node shuts down
            loop.stop()
        self._run_posted()
        for callback in self.shutdown_callbacks:
            callback()
        # What was published reaches its subscribers before the publishers go: a large message
        # (a camera frame) still in flight would otherwise be lost with the last ones.
        deadline = time.monotonic() + FLUSH_S
        unacked = [p.topic for p in self.publishers if not p.flush(deadline - time.monotonic())]
        if unacked:
            self._logger.warning('not acknowledged by every subscriber at shutdown: %s', ', '.join(unacked))
        counts = ' '.join(f'{p.topic}={p.count}' for p in self.publishers)
        self._logger.info('published: %s', counts or '(no publishers)')


def make_executor(kind: str) -> Executor:
    """The executor named ``kind``: ``events`` (rclpy's C++ events executor) or ``single``.

    ``events`` dispatches timers and subscriptions from C++ with a fraction of the
    per-callback cost of the Python ``SingleThreadedExecutor``, which matters for a process
    running several 200 Hz nodes; both run every callback in one thread.

    Raises:
        HostError: Unknown ``kind``.

    """
    if kind == 'events':
        # rclpy.experimental (rclpy >= 7.1 on Jazzy); imported by name: the type stubs of the
        # check environment predate it. It returns an object typed as an Executor.
        events: Executor = importlib.import_module('rclpy.experimental').EventsExecutor()
        return events
    if kind == 'single':
        return SingleThreadedExecutor()
    raise HostError(f'executor {kind!r} is not one of {", ".join(EXECUTORS)}')


def run_node(node_cls: type[Node], argv: Sequence[str] | None = None) -> int:
    """Run ``node_cls`` under rclpy until Ctrl-C, SIGTERM or ROS shutdown; return the exit status.

    ``argv`` (default ``sys.argv``) may carry ``--ros-args`` (remappings, ``--params-file``).
    A :class:`~dafoes_ros.errors.DafoesError` is logged and gives :data:`EXIT_ERROR`; any
    other exception propagates after the node is shut down.
    """
    return run_nodes([node_cls], argv)


def run_nodes(
    node_classes: Sequence[type[Node]],
    argv: Sequence[str] | None = None,
    *,
    executor: str = DEFAULT_EXECUTOR,
    realtime_priority: int = 0,
    nice: int = 0,
    cpus: Sequence[int] = (),
) -> int:
    """Run several node classes in this process on one executor (ROS 2 composition).

    Each node is a separate ``rclpy.node.Node`` (its own name, parameters and ``/rosout``
    logger) built from the same ``--ros-args``: a parameters file gives each node its own
    ``<name>:`` section. The nodes' code is the same as when each runs alone. Shutdown runs
    each node's shutdown callbacks in the reverse order of construction; a
    :class:`~dafoes_ros.errors.DafoesError` in any node stops all of them with
    :data:`EXIT_ERROR`. ``realtime_priority`` > 0 asks for ``SCHED_FIFO`` for the executor and
    the middleware's threads once the nodes are built (a real-time loop of a node asks for its
    own, higher one); ``nice`` and ``cpus`` set the whole process's share of the CPUs (the rig's
    executors up, the estimator down), see :mod:`dafoes_ros.realtime.process`. A managed node
    (:class:`~dafoes_ros.nodes.lifecycle.LifecycleNode`) runs as an rclpy ``LifecycleNode``:
    ``ros2 lifecycle set`` drives it, and with its ``autostart`` parameter it configures and
    activates itself.
    """
    args = list(sys.argv if argv is None else argv)
    # Before any thread starts, so that every thread inherits them.
    settings = [configure_interpreter(), set_niceness(nice, cpus)]
    # rclpy's own SIGINT handler shuts the context down at once, so shutdown callbacks could
    # no longer publish (a final stop command, say). Ctrl-C and SIGTERM (``ros2 launch``
    # escalates to it) only ask the spin loop to stop: the callback running when the signal
    # arrives finishes, then the nodes shut down. The short spin timeout bounds the wait.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    source = override_source(args)
    spinner = make_executor(executor)
    stop = _StopRequest(spinner)
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    ros_nodes: list[rclpy.node.Node] = []
    contexts: list[RclpyContext] = []
    bus = LocalBus() if len(node_classes) > 1 else None
    status = 0
    try:
        for node_cls in node_classes:
            lifecycle = issubclass(node_cls, LifecycleNode)
            ros_node = (
                rclpy.lifecycle.LifecycleNode(node_cls.NAME) if lifecycle else rclpy.node.Node(node_cls.NAME)
            )
            ros_nodes.append(ros_node)
            ctx = RclpyContext(ros_node, source, spinner, bus)
            contexts.append(ctx)
            node = node_cls(ctx)
            if isinstance(node, LifecycleNode) and isinstance(ros_node, rclpy.lifecycle.LifecycleNode):
                manage(node, ros_node)
            spinner.add_node(ros_node)
            # Also the node's first /rosout message, which costs ~10 ms: not in the running loop.
            ctx.logger.info('%s ready', ctx.name)
        log = contexts[0].logger
        log.info('process: %s, %s', ', '.join(s for s in settings if s), freeze_heap())
        if realtime_priority > 0:
            scheduling = realtime_process(realtime_priority)
            log.log(logging.INFO if scheduling.granted else logging.WARNING, 'executor: %s', scheduling.text)
        while rclpy.ok() and not stop.requested:
            spinner.spin_once(timeout_sec=WAKE_S)
        # What already arrived is taken before the nodes shut down: a subscription's messages,
        # acknowledged by the middleware but not yet handed to a callback, would be lost (a
        # recorder stopped right after its sources would miss their last messages).
        deadline = time.monotonic() + DRAIN_S
        while rclpy.ok() and time.monotonic() < deadline:
            spinner.spin_once(timeout_sec=0.01)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except DafoesError as exc:
        (contexts[-1].logger if contexts else logging.getLogger('dafoes')).error('%s', exc)
        if ros_nodes:
            report_fatal(ros_nodes[-1], str(exc))
        status = EXIT_ERROR
    finally:
        try:
            _shutdown(contexts)
        finally:
            spinner.shutdown()
            for ros_node in reversed(ros_nodes):
                ros_node.destroy_node()
            rclpy.try_shutdown()
    return status


class _Managed(ManagedEntity):
    """Hands rclpy's lifecycle transitions to :meth:`LifecycleNode.run_transition` (one state machine).

    The node has already run its ``on_error`` when a transition failed, so rclpy's error
    processing only reports where it ended.
    """

    def __init__(self, node: LifecycleNode) -> None:
        self.node = node

    def _run(self, transition: Transition) -> TransitionCallbackReturn:
        reached = self.node.run_transition(transition)
        ok = reached is TRANSITIONS[transition][1]
        return TransitionCallbackReturn.SUCCESS if ok else TransitionCallbackReturn.ERROR

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run(Transition.CONFIGURE)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run(Transition.ACTIVATE)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run(Transition.DEACTIVATE)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run(Transition.CLEANUP)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run(Transition.SHUTDOWN)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        ok = self.node.state is State.UNCONFIGURED
        return TransitionCallbackReturn.SUCCESS if ok else TransitionCallbackReturn.FAILURE


def manage(node: LifecycleNode, ros_node: rclpy.lifecycle.LifecycleNode) -> None:
    """Let rclpy's lifecycle services (``ros2 lifecycle set``) and the node's own requests drive ``node``."""
    ros_node.add_managed_entity(_Managed(node))
    triggers: dict[Transition, Callable[[], object]] = {
        Transition.CONFIGURE: ros_node.trigger_configure,
        Transition.ACTIVATE: ros_node.trigger_activate,
        Transition.DEACTIVATE: ros_node.trigger_deactivate,
        Transition.CLEANUP: ros_node.trigger_cleanup,
        Transition.SHUTDOWN: ros_node.trigger_shutdown,
    }

    def trigger(transition: Transition) -> State:
        triggers[transition]()  # rclpy's state machine calls back into node.run_transition
        return node.state

    node.trigger = trigger
    if node.autostart:
        node.ctx.post(node.autostart_step)


def report_fatal(node: rclpy.node.Node, text: str) -> None:
    """Publish the error that stops ``node`` on ``/diagnostics`` (level ERROR) for monitors.

    Waits up to :data:`FATAL_MATCH_S` for a subscriber to match the new publisher, then a
    moment for delivery: the process exits right after.
    """
    diagnostics = message_class('diagnostic_msgs/msg/DiagnosticArray')
    publisher = node.create_publisher(diagnostics, '/diagnostics', QoSProfile(depth=1))
    deadline = time.monotonic() + FATAL_MATCH_S
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    status = {
        'level': 2,
        'name': node.get_name(),
        'message': f'stopped: {text}',
        'hardware_id': '',
        'values': [],
    }
    array = new_message(
        'diagnostic_msgs/msg/DiagnosticArray',
        header=new_message('std_msgs/msg/Header', stamp=ns_to_stamp(time.time_ns()), frame_id=''),
        status=[new_message('diagnostic_msgs/msg/DiagnosticStatus', **status)],
    )
    publisher.publish(serialize(array, 'diagnostic_msgs/msg/DiagnosticArray'))
    time.sleep(0.1)


class _StopRequest:
    """Signal handler: note the request and wake the executor (no exception mid-callback)."""

    def __init__(self, executor: Executor) -> None:
        self.requested = False
        self._executor = executor

    def __call__(self, signum: int, frame: object) -> None:
        self.requested = True
        self._executor.wake()


def _shutdown(contexts: Sequence[RclpyContext]) -> None:
    """Shut each context down, last built first; re-raise the first failure after all ran."""
    failure: BaseException | None = None
    for ctx in reversed(contexts):
        try:
            ctx.shutdown()
        except Exception as exc:
            ctx.logger.error('shutdown failed: %s', exc)
            failure = failure or exc
    if failure is not None:
        raise failure


#: Our transitions as lifecycle_msgs ids.
TRANSITION_IDS = {
    Transition.CONFIGURE: TransitionMsg.TRANSITION_CONFIGURE,
    Transition.ACTIVATE: TransitionMsg.TRANSITION_ACTIVATE,
    Transition.DEACTIVATE: TransitionMsg.TRANSITION_DEACTIVATE,
    Transition.CLEANUP: TransitionMsg.TRANSITION_CLEANUP,
    Transition.SHUTDOWN: TransitionMsg.TRANSITION_UNCONFIGURED_SHUTDOWN,
}


class LifecycleClient:
    """Calls ``/<node>/change_state`` and ``/<node>/get_state`` (``ros2 run dafoes_ros lifecycle``;
    a context manager: rclpy init and shutdown)."""

    def __init__(self, node: str, timeout_s: float) -> None:
        self.node = node
        self._timeout = timeout_s
        rclpy.init()
        self._ros = rclpy.node.Node('dafoes_lifecycle')
        self._change = self._ros.create_client(ChangeState, f'/{node}/change_state')
        self._get = self._ros.create_client(GetState, f'/{node}/get_state')

    def __enter__(self) -> LifecycleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self._ros.destroy_node()
        rclpy.try_shutdown()

    def ready(self) -> bool:
        """True once both services are there (waits up to the timeout)."""
        return bool(
            self._change.wait_for_service(timeout_sec=self._timeout)
            and self._get.wait_for_service(timeout_sec=self._timeout)
        )

    def change(self, transition: Transition) -> bool:
        """Ask for ``transition``; True if the node made it."""
        request = ChangeState.Request()
        request.transition.id = TRANSITION_IDS[transition]
        future = self._change.call_async(request)
        rclpy.spin_until_future_complete(self._ros, future, timeout_sec=self._timeout)
        result = future.result()
        return bool(result is not None and result.success)

    def state(self) -> str:
        """The node's state label (``unknown`` without an answer)."""
        future = self._get.call_async(GetState.Request())
        rclpy.spin_until_future_complete(self._ros, future, timeout_sec=self._timeout)
        result = future.result()
        return 'unknown' if result is None else str(result.current_state.label)
