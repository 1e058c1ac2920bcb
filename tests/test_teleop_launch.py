"""launch/teleop.launch.py, evaluated against stand-ins of the ROS launch API (ROS is not installed).

For every combination of its arguments: what it starts, that every file exists, that every
node accepts the parameters its process gives it (built on the in-process host), and that
the values config/sim.yaml repeats from other files (and from ``ELFIN3_HOME``) agree.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
from pathlib import Path
from typing import Any

import pytest

from dafoes_ros.core.kinematics import ELFIN3_HOME
from dafoes_ros.errors import ParameterError
from dafoes_ros.nodes import compose
from dafoes_ros.nodes.ft_compensation import FtCompensation
from dafoes_ros.nodes.ft_sim import FtSim, compensation_tool_model, package_file, tool_model
from dafoes_ros.nodes.host import InProcessHost
from dafoes_ros.nodes.host.params import load_yaml_overrides, type_name
from tests.test_launch_files import (
    COMPOSE,
    WIRING,
    Process,
    _check_process,
    declared_arguments,
    describe,
    environment,
    evaluate,
    file_overrides,
    resolve,
    start_on_host,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
SIM_FILE = str(CONFIG / 'sim.yaml')

RIG = ('touch_x_bridge', 'teleop', 'ft_sensor', 'ft_compensation', 'forceps_bridge')
PEERS = ('elfin_sim', 'ft_sim', 'touch_x_sim', 'forceps_sim')
SWITCHES = ('sim', 'composed', 'recorder', 'estimator')
COMBINATIONS = [
    dict(zip(SWITCHES, values, strict=True)) for values in itertools.product(('true', 'false'), repeat=4)
]


def _id(combination: dict[str, str]) -> str:
    return ','.join(f'{k}={v}' for k, v in combination.items())


@functools.cache
def _description() -> Any:
    return describe(ROOT / 'launch' / 'teleop.launch.py')


@functools.cache
def _started(**arguments: str) -> tuple[Process, ...]:
    return tuple(evaluate(_description(), **arguments))


def test_arguments_and_their_defaults() -> None:
    declared = declared_arguments(_description())
    defaults = {name: resolve(a.default, {}) for name, a in declared.items()}
    assert defaults == {
        'sim': 'false',
        'composed': 'true',
        'rig_nice': '-10',
        'realtime_priority': '0',
        'peer_nice': '-10',
        'recorder_nice': '0',
        'estimator_nice': '5',
        'fastdds_profile': str(CONFIG / 'fastdds.xml'),
        'recorder': 'false',
        'estimator': 'false',
        'checkpoint': load_yaml_overrides(CONFIG / 'force_estimator.yaml', 'force_estimator')['checkpoint'],
    }
    assert (ROOT / defaults['checkpoint']).is_file()  # the shipped model
    assert [p.nodes for p in _started()] == [RIG, ('camera',)]


def test_every_process_gets_the_fast_dds_profile_and_the_priorities() -> None:
    import xml.etree.ElementTree as ET

    env = environment(_description())
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': str(CONFIG / 'fastdds.xml')}
    root = ET.parse(env['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()  # a well-formed profile
    assert root.tag.endswith('dds')
    assert environment(_description(), fastdds_profile='') == {'FASTRTPS_DEFAULT_PROFILES_FILE': ''}
    started = {p.nodes: p for p in _started(sim='true', recorder='true', estimator='true')}
    options = {n: compose.parse(p.arguments)[0] for n, p in started.items() if p.executable == COMPOSE}
    assert (options[RIG].nice, options[RIG].realtime_priority) == (-10, 0)  # the loop is real-time
    assert all(options[(peer,)].nice == -10 for peer in PEERS)  # a process each
    assert options[('force_estimator',)].nice == 5 and options[('recorder',)].nice == 0


@pytest.mark.parametrize('combination', COMBINATIONS, ids=_id)
def test_each_combination_starts_every_node_once_from_its_files(combination: dict[str, str]) -> None:
    started = _started(**combination)
    sim, composed = combination['sim'] == 'true', combination['composed'] == 'true'
    nodes = [n for p in started for n in p.nodes]
    assert len(nodes) == len(set(nodes)), f'a node starts twice: {nodes}'
    expected = {*RIG, 'camera', *(PEERS if sim else ())}
    expected |= {'recorder'} if combination['recorder'] == 'true' else set()
    expected |= {'force_estimator'} if combination['estimator'] == 'true' else set()
    assert set(nodes) == expected
    composed_processes = [p.nodes for p in started if p.executable == COMPOSE and len(p.nodes) > 1]
    assert composed_processes == ([RIG] if composed else [])
    alone = {p.nodes for p in started if len(p.nodes) == 1}
    assert {(peer,) for peer in PEERS} <= alone if sim else True  # each peer: a machine of its own
    for process in started:
        _check_process(process)
        own = [str(CONFIG / f'{n}.yaml') for n in process.nodes]
        with_sim = sim and process.nodes[0] in (*RIG, *PEERS, 'camera')
        assert list(process.files) == own + ([SIM_FILE] if with_sim else [])
        if process.overrides:  # the one dict: force_estimator's checkpoint, alone in its process
            assert process.nodes == ('force_estimator',) and dict(process.overrides).keys() == {'checkpoint'}


def test_checkpoint_argument_reaches_the_estimator_only() -> None:
    started = _started(estimator='true', checkpoint='runs/rvit/best.pt')
    assert [dict(p.overrides) for p in started if p.overrides] == [{'checkpoint': 'runs/rvit/best.pt'}]


def _processes() -> list[Process]:
    """Every distinct process of every combination of the switches (in order of appearance)."""
    return list(dict.fromkeys(p for combination in COMBINATIONS for p in _started(**combination)))


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.test_inference_live import write_checkpoint

    return write_checkpoint(tmp_path_factory.mktemp('ckpt'))


@pytest.mark.parametrize('process', _processes(), ids=Process.label)
def test_every_node_of_the_process_accepts_its_parameters(
    process: Process, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    wiring = dict(WIRING)
    if 'force_estimator' in process.nodes:  # a real checkpoint (written once, when needed)
        checkpoint = request.getfixturevalue('checkpoint')
        wiring['force_estimator'] = lambda _stack, _tmp: {'checkpoint': str(checkpoint)}
    with contextlib.ExitStack() as stack:
        built = start_on_host(process, stack, tmp_path, wiring=wiring)
    assert list(built) == list(process.nodes)


def _sim_parameters(composed: str) -> dict[str, dict[str, Any]]:
    """Per node, what its files give it with ``sim:=true`` (values only)."""
    return {
        node: {k: v for k, (v, _) in file_overrides(p.files, node).items()}
        for p in _started(sim='true', composed=composed)
        for node in p.nodes
    }


@pytest.mark.parametrize('composed', ['true', 'false'])
def test_sim_points_each_client_at_its_peer(composed: str) -> None:
    p = _sim_parameters(composed)
    elfin, driver, box, sensor = p['elfin_sim'], p['teleop'], p['ft_sim'], p['ft_sensor']
    assert (driver['elfin.host'], driver['elfin.port']) == (elfin['host'], elfin['port'])
    assert (sensor['sensor.host'], sensor['sensor.port']) == (box['host'], box['port'])
    bridge, sender = p['touch_x_bridge'], p['touch_x_sim']
    assert (sender['sender.host'], sender['sender.port']) == (
        bridge['server.bind_host'],
        bridge['server.port'],
    )
    assert sender['sender.host'] == bridge['server.peer_host']
    assert p['forceps_bridge']['forceps.port'] == p['forceps_sim']['link'] != ''
    assert p['forceps_bridge']['forceps.transport'] == 'serial'
    assert p['elfin_sim']['sim.initial_joints_rad'] == pytest.approx(
        [float(v) for v in ELFIN3_HOME], abs=1e-9
    )
    assert p['camera']['camera.source'] == 'sim'
    assert p['teleop']['mapping.deadman'] is True and p['teleop']['autostart'] is True
    assert package_file(p['ft_sim']['compensation_file']) == CONFIG / 'ft_compensation.yaml'


def test_sim_file_sets_only_parameters_of_the_nodes_own_files() -> None:
    driver = evaluate(describe(ROOT / 'launch' / 'elfin_driver.launch.py'), sim='true')
    started = {n for p in (*_started(sim='true'), *driver) for n in p.nodes}
    sections = set(_sections(Path(SIM_FILE)))
    assert sections <= started, f'config/sim.yaml names nodes no sim:=true starts: {sections - started}'
    for name in sections:
        own = load_yaml_overrides(CONFIG / f'{name}.yaml', name)
        for key, value in load_yaml_overrides(SIM_FILE, name).items():
            assert key in own, f'sim.yaml sets {name}.{key}, which config/{name}.yaml does not list'
            assert type_name(value) == type_name(own[key]), f'{name}.{key}: {value!r} vs {own[key]!r}'


def _sections(path: Path) -> list[str]:
    from dafoes_ros.nodes.host import param_yaml

    doc = param_yaml.load(path.read_text(encoding='utf-8'))
    assert '/**' not in doc, f'{path.name}: a /** section would reach every node'
    return list(doc)


def _flat(obj: Any, prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value, name = getattr(obj, f.name), f'{prefix}{f.name}'
        if dataclasses.is_dataclass(value):
            out.update(_flat(value, f'{name}.'))
        else:
            out[name] = list(value) if isinstance(value, tuple) else value
    return out


def _tool_model_of(box: FtSim) -> dict[str, Any]:
    return tool_model(_flat(box.config))


def test_simulated_box_weighs_the_tool_as_ft_compensation_models_it(tmp_path: Path) -> None:
    sim = {n: p for p in _started(sim='true', composed='false') for n in p.nodes}
    with contextlib.ExitStack() as stack:
        box = start_on_host(sim['ft_sim'], stack, tmp_path)['ft_sim']
        host = stack.enter_context(InProcessHost(param_files=sim['ft_compensation'].files))
        compensation = host.add_node(FtCompensation)
        expected = tool_model(host.contexts['ft_compensation'].parameters.values)
    assert _tool_model_of(box) == expected and len(expected) == 9
    assert box.config.load == compensation.config.load


def _compensation_file(tmp_path: Path, **load: str) -> Path:
    text = (CONFIG / 'ft_compensation.yaml').read_text(encoding='utf-8')
    for key, value in load.items():
        old = next(line for line in text.splitlines() if line.strip().startswith(f'{key}:'))
        text = text.replace(old, f'{old[: old.index(key)]}{value}')
    path = tmp_path / 'compensation.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def test_ft_sim_takes_its_tool_model_from_compensation_file_but_for_what_it_sets(tmp_path: Path) -> None:
    path = _compensation_file(
        tmp_path, mass='mass: 0.25', com='com: [0.01, -0.005, 0.06]', tip_xyz='tip_xyz: [0.0, 0.0, 0.3]'
    )
    loaded = compensation_tool_model(str(path))[1]
    assert (loaded.load.mass, loaded.load.com, loaded.tool.tip_xyz) == (
        0.25,
        (0.01, -0.005, 0.06),
        (0.0, 0.0, 0.3),
    )
    with InProcessHost(param_files=[CONFIG / 'ft_sim.yaml']) as host:  # its own file: all defaults
        box = host.add_node(FtSim, parameters={'port': 0, 'compensation_file': str(path)})
        assert (box.config.load, box.config.tool, box.config.gravity) == (
            loaded.load,
            loaded.tool,
            loaded.gravity,
        )
    with InProcessHost() as host:  # a value set to other than the default wins, leaf by leaf
        box = host.add_node(FtSim, parameters={'port': 0, 'compensation_file': str(path), 'load.mass': 0.5})
        assert (
            box.config.load == dataclasses.replace(loaded.load, mass=0.5) and box.config.tool == loaded.tool
        )
    with InProcessHost() as host:  # relative: under the package share directory (the checkout here)
        box = host.add_node(FtSim, parameters={'port': 0, 'compensation_file': 'config/ft_compensation.yaml'})
        with InProcessHost(param_files=[CONFIG / 'ft_compensation.yaml']) as other:
            compensation = other.add_node(FtCompensation)
            expected = tool_model(other.contexts['ft_compensation'].parameters.values)
        assert _tool_model_of(box) == expected and compensation.config.load == box.config.load


@pytest.mark.parametrize(
    ('change', 'match'),
    [
        ({'mass': 'mass: 1'}, r"'load\.mass' expects double, got integer 1 \(from .*compensation\.yaml\)"),
        ({'mass': 'mas: 0.1'}, r"unknown parameter\(s\) \['load\.mas'\] \(from .*compensation\.yaml\)"),
        ({'mass': 'mass: -1.0'}, r'load\.mass must be >= 0'),
    ],
    ids=['mistyped', 'misspelt', 'refused'],
)
def test_ft_sim_refuses_a_wrong_compensation_file(tmp_path: Path, change: dict[str, str], match: str) -> None:
    path = _compensation_file(tmp_path, **change)
    with (
        InProcessHost() as host,
        pytest.raises(ParameterError, match=r'parameter compensation_file: .*' + match),
    ):
        host.add_node(FtSim, parameters={'port': 0, 'compensation_file': str(path)})


def test_ft_sim_names_a_missing_or_empty_compensation_file(tmp_path: Path) -> None:
    for path, match in [
        ('config/no_such.yaml', r'config/no_such\.yaml: not found in the dafoes_ros share directories'),
        (str(tmp_path / 'none.yaml'), r'none\.yaml: cannot read parameter file'),
        (str(CONFIG / 'teleop.yaml'), r"teleop\.yaml: holds no 'ft_compensation' parameters"),
    ]:
        with InProcessHost() as host, pytest.raises(ParameterError, match=match):
            host.add_node(FtSim, parameters={'port': 0, 'compensation_file': path})


@pytest.mark.parametrize(
    ('node', 'old', 'new', 'match'),
    [
        ('teleop', 'deadman: true', 'deadmann: true', r"'mapping\.deadmann' \(from .*sim\.yaml\)"),
        (
            'touch_x_sim',
            'port: 5600',
            'port: 5600.0',
            r"'sender\.port' expects integer, got double .*sim\.yaml",
        ),
    ],
    ids=['misspelt', 'mistyped'],
)
def test_a_wrong_sim_file_is_refused_naming_parameter_and_file(
    tmp_path: Path, node: str, old: str, new: str, match: str
) -> None:
    text = Path(SIM_FILE).read_text(encoding='utf-8')
    assert text.count(old) == 1, old
    copy = tmp_path / 'sim.yaml'
    copy.write_text(text.replace(old, new), encoding='utf-8')
    process = next(p for p in _started(sim='true', composed='true') if node in p.nodes)
    wrong = dataclasses.replace(
        process, files=tuple(str(copy) if f == SIM_FILE else f for f in process.files)
    )
    with contextlib.ExitStack() as stack, pytest.raises(ParameterError, match=match):
        start_on_host(wrong, stack, tmp_path)
