"""The launch files only describe: their imports, and what they start evaluated against stand-ins.

ROS launch is not installed here, so :func:`evaluate` runs a launch file against stand-ins of
the part of the ``launch`` / ``launch_ros`` API the files use, with given launch arguments,
and returns the processes it would start: executable, arguments, parameter files and dict
parameters. :func:`start_on_host` then builds the nodes of one such process on the
in-process host from those files, as ``ros2 run`` (or ``compose``) would read them.
"""

from __future__ import annotations

import ast
import contextlib
import os
import runpy
import sys
import types
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from dafoes_ros.errors import ParameterError
from dafoes_ros.nodes import compose
from dafoes_ros.nodes.host import InProcessHost
from dafoes_ros.nodes.host.params import load_yaml_overrides, type_name
from tests.test_device_configs import EXECUTABLES, PEERS, _node_class

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'dafoes_ros'
LAUNCH_FILES = sorted((ROOT / 'launch').glob('*.launch.py'))
#: The executable that runs several nodes in one process; its arguments name them.
COMPOSE = 'compose'
#: Top-level modules a launch file may import besides the standard library.
LAUNCH_MODULES = frozenset({'launch', 'launch_ros'})


# -- stand-ins of the launch API -------------------------------------------------------------
Arguments = Mapping[str, str]


class _Substitution:
    def resolve(self, args: Arguments) -> str:
        raise NotImplementedError


def resolve(value: Any, args: Arguments) -> str:
    """A substitution (or a list of them and strings, concatenated, as launch does) as text."""
    if isinstance(value, str):
        return value
    if isinstance(value, _Substitution):
        return value.resolve(args)
    if isinstance(value, (list, tuple)):
        return ''.join(resolve(v, args) for v in value)
    raise AssertionError(f'not a substitution: {value!r}')


class LaunchConfiguration(_Substitution):
    def __init__(self, name: str) -> None:
        self.name = name

    def resolve(self, args: Arguments) -> str:
        assert self.name in args, f'launch argument {self.name!r} is used but not declared'
        return args[self.name]


class FindPackageShare(_Substitution):
    """The share directory of the package: the checkout stands for it (setup.py installs config/ there)."""

    def __init__(self, package: str) -> None:
        self.package = package

    def resolve(self, args: Arguments) -> str:
        assert self.package == PACKAGE, self.package
        return str(ROOT)


class PathJoinSubstitution(_Substitution):
    def __init__(self, substitutions: Sequence[Any]) -> None:
        self.parts = list(substitutions)

    def resolve(self, args: Arguments) -> str:
        return os.path.join(*(resolve(p, args) for p in self.parts))


class ParameterValue:
    def __init__(self, value: Any, *, value_type: Any = None) -> None:
        assert value_type is str, 'the stand-in types string parameter values only'
        self.value = value

    def resolve(self, args: Arguments) -> str:
        return resolve(self.value, args)


class _Condition:
    def __init__(self, predicate: Any, *, negate: bool = False) -> None:
        self.predicate, self.negate = predicate, negate

    def holds(self, args: Arguments) -> bool:
        text = resolve(self.predicate, args).lower()
        assert text in ('true', 'false', '1', '0'), f'launch refuses the condition value {text!r}'
        return (text in ('true', '1')) != self.negate


class _Action:
    def __init__(self, *args: Any, condition: _Condition | None = None, **kwargs: Any) -> None:
        self.args, self.kwargs, self.condition = args, kwargs, condition

    def runs(self, args: Arguments) -> bool:
        return self.condition is None or self.condition.holds(args)


class DeclareLaunchArgument(_Action):
    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.name = name
        self.default = kwargs.get('default_value')


class GroupAction(_Action):
    def __init__(self, actions: Sequence[Any], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.actions = list(actions)


class Node(_Action):
    pass


class SetEnvironmentVariable(_Action):
    def __init__(self, name: str, value: Any, **kwargs: Any) -> None:
        super().__init__(name, value, **kwargs)
        self.name, self.value = name, value


class LaunchDescription:
    def __init__(self, entities: Sequence[Any] = ()) -> None:
        self.entities = list(entities)


STANDINS: dict[str, Any] = {
    'launch': types.SimpleNamespace(LaunchDescription=LaunchDescription),
    'launch.actions': types.SimpleNamespace(
        DeclareLaunchArgument=DeclareLaunchArgument,
        GroupAction=GroupAction,
        SetEnvironmentVariable=SetEnvironmentVariable,
    ),
    'launch.conditions': types.SimpleNamespace(
        IfCondition=_Condition, UnlessCondition=lambda predicate: _Condition(predicate, negate=True)
    ),
    'launch.substitutions': types.SimpleNamespace(
        LaunchConfiguration=LaunchConfiguration, PathJoinSubstitution=PathJoinSubstitution
    ),
    'launch_ros': types.ModuleType('launch_ros'),
    'launch_ros.actions': types.SimpleNamespace(Node=Node),
    'launch_ros.parameter_descriptions': types.SimpleNamespace(ParameterValue=ParameterValue),
    'launch_ros.substitutions': types.SimpleNamespace(FindPackageShare=FindPackageShare),
}


@contextlib.contextmanager
def launch_api() -> Iterator[None]:
    """The stand-ins in ``sys.modules`` for the duration (what was there is put back)."""
    saved = {name: sys.modules.get(name) for name in STANDINS}
    sys.modules.update(STANDINS)
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def describe(path: Path) -> LaunchDescription:
    """What ``generate_launch_description`` of the launch file ``path`` returns, on the stand-ins."""
    with launch_api():
        description = runpy.run_path(str(path))['generate_launch_description']()
    assert isinstance(description, LaunchDescription)
    return description


# -- what a launch starts --------------------------------------------------------------------
@dataclass(frozen=True)
class Process:
    """One process a launch starts: ``executable arguments --ros-args --params-file F ... [-p ...]``."""

    executable: str
    arguments: tuple[str, ...]
    files: tuple[str, ...]
    #: Dict parameters (launch_ros writes them under ``/**``: every node of the process).
    overrides: tuple[tuple[str, Any], ...] = ()
    kwargs: tuple[str, ...] = field(default=(), compare=False)

    @property
    def nodes(self) -> tuple[str, ...]:
        """The node names the process runs (``compose``'s own parser reads its arguments)."""
        if self.executable != COMPOSE:
            return (self.executable,)
        options, _ = compose.parse(self.arguments)
        return tuple(options.nodes)

    def label(self) -> str:
        """``executable(node+...)``, then ``+stem`` for each file beyond the nodes' own."""
        extra = ''.join(f'+{Path(f).stem}' for f in self.files if Path(f).stem not in self.nodes)
        return f'{self.executable}({"+".join(self.nodes)}){extra}'


def declared_arguments(description: LaunchDescription) -> dict[str, DeclareLaunchArgument]:
    return {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}


def evaluate(description: LaunchDescription, **given: str) -> list[Process]:
    """The processes ``description`` starts with the launch arguments ``given`` (defaults otherwise)."""
    return _evaluate(description, given)[0]


def environment(description: LaunchDescription, **given: str) -> dict[str, str]:
    """The environment variables ``description`` sets for its processes with the arguments ``given``."""
    return _evaluate(description, given)[1]


def _evaluate(description: LaunchDescription, given: dict[str, str]) -> tuple[list[Process], dict[str, str]]:
    declared = declared_arguments(description)
    assert set(given) <= set(declared), f'undeclared launch arguments {set(given) - set(declared)}'
    args: dict[str, str] = {}
    for name, action in declared.items():
        args[name] = given[name] if name in given else resolve(action.default, args)
    started: list[Process] = []
    env: dict[str, str] = {}

    def visit(entities: Sequence[Any]) -> None:
        for entity in entities:
            if isinstance(entity, DeclareLaunchArgument) or not entity.runs(args):
                continue
            if isinstance(entity, GroupAction):
                visit(entity.actions)
            elif isinstance(entity, Node):
                started.append(_process(entity, args))
            elif isinstance(entity, SetEnvironmentVariable):
                env[entity.name] = resolve(entity.value, args)
            else:
                raise AssertionError(f'no stand-in evaluates {entity!r}')

    visit(description.entities)
    return started, env


def _process(node: Node, args: Arguments) -> Process:
    kw = node.kwargs
    assert kw.get('package') == PACKAGE, kw
    files, overrides = [], {}
    for p in kw.get('parameters', []):
        if isinstance(p, dict):
            overrides.update(
                {k: v.resolve(args) if isinstance(v, ParameterValue) else v for k, v in p.items()}
            )
        else:
            files.append(resolve(p, args))
    arguments = tuple(resolve(a, args) for a in kw.get('arguments', []))
    return Process(kw['executable'], arguments, tuple(files), tuple(overrides.items()), tuple(sorted(kw)))


# -- building the nodes of a process on the in-process host -----------------------------------
Wiring = Callable[[contextlib.ExitStack, Path], dict[str, Any]]


def _peer(peer: Callable[[contextlib.ExitStack], dict[str, Any]]) -> Wiring:
    return lambda stack, _tmp: peer(stack)


#: Node -> the overrides that keep it off real devices and fixed ports (peers started on the stack).
WIRING: dict[str, Wiring] = {
    **{name: _peer(peer) for name, peer in PEERS.items()},
    'ft_sim': lambda _stack, _tmp: {'port': 0},
    'forceps_sim': lambda _stack, tmp: {'link': str(tmp / 'forceps_link')},
    'recorder': lambda _stack, tmp: {'output_dir': str(tmp / 'bags')},
}


def file_overrides(files: Sequence[Path | str], node: str) -> dict[str, tuple[Any, str]]:
    """What ``files`` (in order, later wins) give ``node``, with the file each value comes from."""
    out: dict[str, tuple[Any, str]] = {}
    for path in files:
        out.update((k, (v, str(path))) for k, v in load_yaml_overrides(path, node).items())
    return out


def start_on_host(
    process: Process,
    stack: contextlib.ExitStack,
    tmp_path: Path,
    *,
    wiring: Mapping[str, Wiring] = WIRING,
    extra: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """Build every node of ``process`` on one in-process host with its parameter files; return them.

    Each node gets what the files give its name, the process's dict parameters, then its
    ``wiring`` (which must have the type of the file values it replaces) and ``extra``.

    Raises:
        ParameterError: A node refuses a parameter; for names it does not declare, the
            message names the file each comes from.

    """
    host = stack.enter_context(InProcessHost(param_files=process.files))
    built = {}
    for name in process.nodes:
        from_files = file_overrides(process.files, name)
        wired = wiring[name](stack, tmp_path) if name in wiring else {}
        for key, value in wired.items():
            if key in from_files:
                given, source = from_files[key]
                assert type_name(given) == type_name(value), f'{name}: {key} = {given!r} in {source}'
        parameters = {**dict(process.overrides), **wired, **(extra or {}).get(name, {})}
        try:
            built[name] = host.add_node(_node_class(name), parameters=parameters)
        except ParameterError as exc:
            if 'unknown parameter' not in str(exc):
                raise
            unknown = host.contexts[name].parameters.undeclared()
            where = ', '.join(
                f'{k!r} (from {from_files[k][1] if k in from_files else "the launch"})' for k in unknown
            )
            raise ParameterError(f'node {name!r}: unknown parameter(s) {where}') from None
    return built


# -- tests -----------------------------------------------------------------------------------
def _imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0 and node.module, f'{path.name}: relative import'
            names.add(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, 'id', '') == '__import__':
            raise AssertionError(f'{path.name}: __import__')
    return names


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_imports_only_launch_launch_ros_and_the_standard_library(path: Path) -> None:
    imported = _imported_modules(path)
    assert imported & {'launch', 'launch_ros.actions'}, f'{path.name} uses no launch API'
    allowed = LAUNCH_MODULES | set(sys.stdlib_module_names) | {'__future__'}
    foreign = sorted(m for m in imported if m.split('.')[0] not in allowed)
    assert not foreign, f'{path.name} imports {foreign}: launch files only describe'


def test_the_import_check_catches_a_project_import(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.launch.py'
    bad.write_text(
        'import os\nfrom launch import LaunchDescription\nfrom dafoes_ros.core import kinematics\n'
    )
    with pytest.raises(AssertionError, match=r'dafoes_ros\.core'):
        test_launch_file_imports_only_launch_launch_ros_and_the_standard_library(bad)


def _check_process(process: Process) -> None:
    """Installed executables (compose: each node it names), existing parameter files."""
    assert process.executable in EXECUTABLES, f'{process.executable} is not in setup.py NODE_EXECUTABLES'
    if process.executable == COMPOSE:
        assert process.arguments, 'compose names no node'
        assert 'name' not in process.kwargs, 'a name would rename every node of the composed process'
        # dict parameters reach every node of the process (/**): only for a process of one node
        assert not process.overrides or len(process.nodes) == 1, 'dict parameters in a composed process'
        assert len(set(process.nodes)) == len(process.nodes), process.arguments
    for node in process.nodes:
        assert node in EXECUTABLES and node != COMPOSE, f'{node} is not a node executable of setup.py'
    for f in process.files:
        assert Path(f).is_file(), f'{process.label()}: no parameter file {f}'


def test_record_launch_starts_the_source_and_the_recorder_with_one_file(tmp_path: Path) -> None:
    description = describe(ROOT / 'launch' / 'record.launch.py')
    started = evaluate(description)
    assert [p.nodes for p in started] == [('synthetic_source',), ('recorder',)]
    for process in started:
        _check_process(process)
        assert process.files == (str(ROOT / 'config' / 'recorder.yaml'),) and not process.overrides
        with contextlib.ExitStack() as stack:
            start_on_host(process, stack, tmp_path)
    other = tmp_path / 'session.yaml'
    other.write_text((ROOT / 'config' / 'recorder.yaml').read_text(encoding='utf-8'))
    assert {p.files for p in evaluate(description, params_file=str(other))} == {(str(other),)}
