"""Managed (lifecycle) nodes: configure connects, activate starts work, errors go to ``on_error``.

The states and transitions of ROS 2 managed nodes (design.ros2.org, "Managed nodes"):
``unconfigured --configure--> inactive --activate--> active --deactivate--> inactive
--cleanup--> unconfigured``, ``shutdown`` from any of them to ``finalized``. A transition
callback (``on_configure`` ...) fails by raising a :class:`~dafoes_ros.errors.DafoesError`:
then ``on_error`` runs and the node is ``unconfigured`` again (``finalized`` if ``on_error``
fails too). :meth:`LifecycleNode.run_transition` is that logic, once; the hosts drive it — the
in-process host through :class:`LifecycleDriver`, the rclpy host through rclpy's
``LifecycleNode`` (so ``ros2 lifecycle set`` and ``ros2 run dafoes_ros lifecycle`` work) — and
set :attr:`LifecycleNode.trigger`, which runs a transition now (on the executor thread);
:meth:`LifecycleNode.request` asks for one from anywhere (a device fault seen by a loop:
``deactivate``, whose failure is the error transition).
With the parameter ``autostart`` the host configures and activates the node once it is built;
a failed configure (a device not up yet: launch starts every process at once) is tried again
every :data:`AUTOSTART_RETRY_S` until the node was active once.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum

from dafoes_ros.errors import DafoesError, HostError
from dafoes_ros.nodes.host.interface import Node, NodeContext, Timer

#: Seconds between two configure attempts of an autostarting node whose configure failed.
AUTOSTART_RETRY_S = 1.0


class State(StrEnum):
    """The primary states of a managed node."""

    UNCONFIGURED = 'unconfigured'
    INACTIVE = 'inactive'
    ACTIVE = 'active'
    FINALIZED = 'finalized'


class Transition(StrEnum):
    """The transitions a user (or the node) asks for."""

    CONFIGURE = 'configure'
    ACTIVATE = 'activate'
    DEACTIVATE = 'deactivate'
    CLEANUP = 'cleanup'
    SHUTDOWN = 'shutdown'


#: Transition -> (states it starts from, state it reaches on success).
TRANSITIONS: dict[Transition, tuple[tuple[State, ...], State]] = {
    Transition.CONFIGURE: ((State.UNCONFIGURED,), State.INACTIVE),
    Transition.ACTIVATE: ((State.INACTIVE,), State.ACTIVE),
    Transition.DEACTIVATE: ((State.ACTIVE,), State.INACTIVE),
    Transition.CLEANUP: ((State.INACTIVE,), State.UNCONFIGURED),
    Transition.SHUTDOWN: ((State.UNCONFIGURED, State.INACTIVE, State.ACTIVE), State.FINALIZED),
}


class LifecycleNode(Node):
    """Base of a managed node (see the module docstring); override the ``on_*`` callbacks."""

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.state = State.UNCONFIGURED
        #: Why the last transition failed (empty if none).
        self.last_error = ''
        #: Configure and activate once built (the host does it).
        self.autostart = bool(ctx.declare_parameter('autostart', False, 'configure and activate at start'))
        #: Runs a transition now and returns the state reached (executor thread); set by the host.
        self.trigger: Callable[[Transition], State] = self._no_host
        self._autostart_timer: Timer | None = None

    def request(self, transition: Transition) -> None:
        """Ask for ``transition`` from any thread; it runs on the executor."""
        self.ctx.post(lambda: self._request(transition))

    def _request(self, transition: Transition) -> None:
        if self.state in TRANSITIONS[transition][0]:  # else overtaken by another transition
            self.trigger(transition)

    def autostart_step(self) -> None:
        """Configure (if unconfigured) and activate; try again every :data:`AUTOSTART_RETRY_S` until active.

        The host posts the first step once it drives the node (``autostart``).
        """
        if self.state is State.UNCONFIGURED:
            self.trigger(Transition.CONFIGURE)
        if self.state is State.INACTIVE:
            self.trigger(Transition.ACTIVATE)
        if self.state is State.ACTIVE:
            if self._autostart_timer is not None:
                self._autostart_timer.cancel()
                self._autostart_timer = None
        elif self._autostart_timer is None and self.state is not State.FINALIZED:
            self._autostart_timer = self.ctx.create_timer(AUTOSTART_RETRY_S, self.autostart_step)

    def _no_host(self, transition: Transition) -> State:
        raise HostError(f'node {self.ctx.name!r}: no host drives its lifecycle (asked to {transition})')

    # -- callbacks to override ------------------------------------------------------------
    def on_configure(self) -> None:
        """Connect and self-check; raise :class:`DafoesError` to fail."""

    def on_activate(self) -> None:
        """Start the node's work."""

    def on_deactivate(self) -> None:
        """Stop the work, keep the connections."""

    def on_cleanup(self) -> None:
        """Release what configure took."""

    def on_shutdown(self) -> None:
        """Release everything (from any state)."""

    def on_error(self, error: str) -> None:
        """Bring the node to a safe, unconfigured state after a failed transition."""

    # -- the state machine ------------------------------------------------------------------
    def run_transition(self, transition: Transition) -> State:
        """Run ``transition``'s callback and move to the state it leads to; return the new state.

        Raises:
            HostError: ``transition`` is not possible from the current state.

        """
        sources, target = TRANSITIONS[transition]
        if self.state not in sources:
            raise HostError(
                f'node {self.ctx.name!r}: cannot {transition} from {self.state} '
                f'(possible from {", ".join(sources)})'
            )
        callback = getattr(self, f'on_{transition}')
        try:
            callback()
        except DafoesError as exc:
            self.last_error = f'{transition} failed: {exc}'
            self.ctx.logger.error('%s', self.last_error)
            try:
                self.on_error(self.last_error)
            except DafoesError as again:
                self.ctx.logger.error('error processing failed: %s', again)
                self.state = State.FINALIZED
                return self.state
            self.state = State.UNCONFIGURED
            return self.state
        self.state = target
        self.ctx.logger.info('%s: %s', transition, target)
        return self.state


class LifecycleDriver:
    """Drives a :class:`LifecycleNode` on a host without rclpy (the in-process host)."""

    def __init__(self, node: LifecycleNode) -> None:
        self.node = node
        node.trigger = node.run_transition
        if node.autostart:
            node.ctx.post(node.autostart_step)

    def trigger(self, transition: Transition | str) -> State:
        """Run ``transition`` now; return the node's new state."""
        return self.node.run_transition(Transition(transition))
