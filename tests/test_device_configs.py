"""Every device node loads its config/<node>.yaml on the in-process host and runs against its peer."""

from __future__ import annotations

import ast
import contextlib
import importlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.elfin.sim import ElfinSimController
from dafoes_ros.devices.forceps.sim import SimulatedEsp32
from dafoes_ros.devices.sri_ft.sim import FtSimBox
from dafoes_ros.formats import topics
from dafoes_ros.nodes.device_node import DeviceRunner
from dafoes_ros.nodes.host import InProcessHost, Node
from dafoes_ros.nodes.host.params import load_yaml_overrides

ROOT = Path(__file__).resolve().parents[1]
Peer = Callable[[contextlib.ExitStack], dict[str, Any]]


def _node_executables() -> dict[str, str]:
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'NODE_EXECUTABLES':
            return dict(ast.literal_eval(node.value))
    raise AssertionError('setup.py defines no NODE_EXECUTABLES')


def _elfin_controller(stack: contextlib.ExitStack) -> dict[str, Any]:
    return {'elfin.port': stack.enter_context(ElfinSimController()).port}


def _ft_box(stack: contextlib.ExitStack) -> dict[str, Any]:
    box = stack.enter_context(FtSimBox())
    return {'sensor.host': '127.0.0.1', 'sensor.port': box.port}


def _esp32(stack: contextlib.ExitStack) -> dict[str, Any]:
    return {'forceps.port': stack.enter_context(SimulatedEsp32()).port}


#: Device node -> the overrides that point it at its simulated peer (started on the stack).
PEERS: dict[str, Peer] = {
    'elfin_driver': _elfin_controller,
    'elfin_sim': lambda _: {'port': 0},
    'ft_sensor': _ft_box,
    'touch_x_bridge': lambda _: {'server.port': 0},
    'forceps_bridge': _esp32,
    'camera': lambda _: {'camera.source': 'sim'},
}
EXECUTABLES = _node_executables()


def _node_class(name: str) -> type[Node]:
    module = importlib.import_module(EXECUTABLES[name])
    return next(v for v in vars(module).values() if isinstance(v, type) and getattr(v, 'NAME', '') == name)


def test_every_node_built_on_the_device_runner_has_a_peer_here() -> None:
    def source(module: str) -> str:
        return (ROOT / f'{module.replace(".", "/")}.py').read_text(encoding='utf-8')

    devices = {name for name, module in EXECUTABLES.items() if 'DeviceRunner(' in source(module)}
    assert devices == set(PEERS) - {'elfin_sim'}


@pytest.fixture
def stack() -> Iterator[contextlib.ExitStack]:
    with contextlib.ExitStack() as s:
        yield s


@pytest.mark.parametrize('name', sorted(PEERS))
def test_the_node_loads_its_parameter_file_and_runs_against_its_peer(
    name: str, stack: contextlib.ExitStack
) -> None:
    path = ROOT / 'config' / f'{name}.yaml'
    overrides = PEERS[name](stack)
    host = stack.enter_context(InProcessHost(param_files=[path]))
    node = host.add_node(_node_class(name), parameters=overrides)  # unknown or mistyped names raise
    declared = host.contexts[name].parameters.values
    from_file = load_yaml_overrides(path, name)
    assert set(from_file) == set(declared), f'{path.name} must list every parameter of {name}'
    assert {k: v for k, v in declared.items() if k not in overrides} == {
        k: list(v) if isinstance(v, tuple) else v for k, v in from_file.items() if k not in overrides
    }
    device = getattr(node, 'device', None)
    if device is None:  # the simulated controller: a server on loopback
        assert node.port > 0  # type: ignore[attr-defined]
        return
    assert isinstance(device, DeviceRunner)
    if name in host.lifecycles:  # a managed node connects at configure
        host.lifecycles[name].trigger('configure')
    got: list[Any] = []
    host.contexts[name].create_subscription(
        'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, got.append
    )
    host.run_for(0.05)
    device.publish_diagnostics()
    host.run_for(0.001)
    status = got[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert values['state'] == 'connected', status.message
    assert status.level in (Level.OK, Level.WARN)
    assert {'published', 'device_errors', 'connects', 'connection_losses'} <= set(values)
