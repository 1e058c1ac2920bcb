"""launch/elfin_driver.launch.py, evaluated against stand-ins of the ROS launch API (ROS is not installed).

What it starts with and without ``sim``, that every file exists and every node accepts its
parameters, that config/sim.yaml points the driver at the simulated controller, and that the
driver so launched configures and activates itself and servos the simulated controller.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest

from dafoes_ros.core.kinematics import ELFIN3_HOME
from dafoes_ros.nodes.elfin_driver import ElfinDriver
from dafoes_ros.nodes.elfin_sim import ElfinSim
from dafoes_ros.nodes.host import InProcessHost
from dafoes_ros.nodes.lifecycle import State
from tests.test_elfin_driver import Operator
from tests.test_launch_files import (
    Process,
    _check_process,
    declared_arguments,
    describe,
    evaluate,
    file_overrides,
    resolve,
    start_on_host,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
LAUNCH = ROOT / 'launch' / 'elfin_driver.launch.py'


def _files(*names: str) -> tuple[str, ...]:
    return tuple(str(CONFIG / f'{name}.yaml') for name in names)


def _started(**arguments: str) -> list[Process]:
    return evaluate(describe(LAUNCH), **arguments)


def test_arguments_and_what_each_setting_starts() -> None:
    declared = declared_arguments(describe(LAUNCH))
    assert {name: resolve(a.default, {}) for name, a in declared.items()} == {'sim': 'false'}
    assert [(p.nodes, p.files) for p in _started()] == [(('elfin_driver',), _files('elfin_driver'))]
    assert [(p.nodes, p.files) for p in _started(sim='true')] == [
        (('elfin_sim',), _files('elfin_sim', 'sim')),
        (('elfin_driver',), _files('elfin_driver', 'sim')),
    ]


@pytest.mark.parametrize('sim', ['false', 'true'])
def test_every_node_accepts_its_parameters(sim: str, tmp_path: Path) -> None:
    for process in _started(sim=sim):
        _check_process(process)
        with contextlib.ExitStack() as stack:
            assert list(start_on_host(process, stack, tmp_path)) == list(process.nodes)


def test_the_real_controller_waits_for_an_operator_and_the_simulated_one_autostarts() -> None:
    (real,) = _started()
    assert file_overrides(real.files, 'elfin_driver')['autostart'][0] is False
    started = {p.nodes[0]: file_overrides(p.files, p.nodes[0]) for p in _started(sim='true')}
    driver, peer = started['elfin_driver'], started['elfin_sim']
    assert driver['autostart'][0] is True
    assert (driver['elfin.host'][0], driver['elfin.port'][0]) == (peer['host'][0], peer['port'][0])


def test_the_simulated_driver_activates_itself_and_servos() -> None:
    files = sorted({f for p in _started(sim='true') for f in p.files})
    with InProcessHost(param_files=files) as host:
        peer = host.add_node(ElfinSim, parameters={'port': 0})  # a free port instead of the file's
        driver = host.add_node(ElfinDriver, parameters={'elfin.port': peer.port})
        operator = host.add_node(Operator)
        operator.target = [float(q) for q in ELFIN3_HOME + 0.05]  # it starts in the home pose
        host.run_for(0.2)
        assert driver.state is State.ACTIVE
        assert peer.controller.mode == 'servo' and peer.controller.counters['pushes'] > 30
        assert peer.controller.joints_rad() == pytest.approx(operator.target, abs=1e-6)
