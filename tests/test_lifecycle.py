"""Managed nodes: the state machine, failed transitions, error processing, autostart retries."""

from __future__ import annotations

import pytest

from dafoes_ros.errors import DeviceError, HostError
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import NodeContext
from dafoes_ros.nodes.lifecycle import AUTOSTART_RETRY_S, LifecycleNode, State, Transition


class Device(LifecycleNode):
    """Configure fails while ``up`` is false; records the callbacks."""

    NAME = 'device'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.up = True
        self.error_fails = False
        self.calls: list[str] = []

    def on_configure(self) -> None:
        self.calls.append('configure')
        if not self.up:
            raise DeviceError('device at 127.0.0.1:9: connection refused')

    def on_activate(self) -> None:
        self.calls.append('activate')

    def on_deactivate(self) -> None:
        self.calls.append('deactivate')

    def on_error(self, error: str) -> None:
        self.calls.append('error')
        if self.error_fails:
            raise DeviceError('cannot reach a safe state')


def test_transitions_follow_the_managed_node_state_machine() -> None:
    with InProcessHost() as host:
        node = host.add_node(Device)
        drive = host.lifecycles['device']
        assert node.state is State.UNCONFIGURED
        with pytest.raises(HostError, match='cannot activate from unconfigured'):
            drive.trigger('activate')
        assert [drive.trigger(t) for t in ('configure', 'activate', 'deactivate', 'cleanup')] == [
            State.INACTIVE,
            State.ACTIVE,
            State.INACTIVE,
            State.UNCONFIGURED,
        ]
        assert drive.trigger('shutdown') is State.FINALIZED


def test_a_failed_transition_runs_error_processing_and_leaves_the_node_unconfigured() -> None:
    with InProcessHost() as host:
        node = host.add_node(Device)
        node.up = False
        assert host.lifecycles['device'].trigger('configure') is State.UNCONFIGURED
        assert node.calls == ['configure', 'error']
        assert node.last_error == 'configure failed: device at 127.0.0.1:9: connection refused'
        node.error_fails = True
        assert host.lifecycles['device'].trigger('configure') is State.FINALIZED


def test_autostart_configures_and_activates_and_retries_while_the_device_is_down() -> None:
    with InProcessHost() as host:
        node = host.add_node(Device, parameters={'autostart': True})
        node.up = False
        host.run_for(2.5 * AUTOSTART_RETRY_S)
        assert node.state is State.UNCONFIGURED and node.calls.count('configure') == 3  # now, 1 s, 2 s
        node.up = True
        host.run_for(AUTOSTART_RETRY_S)
        assert node.state is State.ACTIVE
        host.run_for(3 * AUTOSTART_RETRY_S)
        assert node.calls.count('configure') == 4 and node.calls.count('activate') == 1  # stopped trying


def test_a_node_asks_for_its_own_transition_on_the_executor() -> None:
    with InProcessHost() as host:
        node = host.add_node(Device, parameters={'autostart': True})
        host.run_for(0.01)
        assert node.state is State.ACTIVE
        node.request(Transition.DEACTIVATE)  # from any thread (a loop that saw a device fault)
        assert node.state is State.ACTIVE  # not before the executor runs it
        host.spin_once()
        assert node.state is State.INACTIVE
