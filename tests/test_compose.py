"""``compose``: several node executables in one process (its registry and command line)."""

from __future__ import annotations

import importlib
from typing import Any

import pytest

from dafoes_ros.nodes import compose
from tests.test_packaging import setup_py  # noqa: F401 - the fixture


def test_the_registry_names_every_node_executable_of_setup_py_with_its_class(
    setup_py: tuple[dict[str, Any], dict[str, Any]],  # noqa: F811 - the fixture
) -> None:
    executables: dict[str, str] = setup_py[0]['NODE_EXECUTABLES']
    assert set(compose.NODES) == set(executables) - {'compose', 'lifecycle'}  # the two that run no node
    for name, target in compose.NODES.items():
        module, _ = target.split(':')
        assert module == executables[name]
        cls = compose.node_class(name)
        assert name == cls.NAME
        assert f'Run the {name} node' in (importlib.import_module(module).main.__doc__ or '')


def test_the_command_line_splits_nodes_options_and_ros_arguments() -> None:
    args, ros = compose.parse(
        ['teleop', 'elfin_driver', '--realtime-priority', '40', '--ros-args', '-p', 'a:=1']
    )
    assert (args.nodes, args.executor, args.realtime_priority) == (['teleop', 'elfin_driver'], 'events', 40)
    assert ros == ['--ros-args', '-p', 'a:=1']


@pytest.mark.parametrize(
    ('argv', 'message'),
    [
        (['teleop', 'teleop'], 'named twice'),
        (['teleop', '--realtime-priority', '120'], 'must be 0-99'),
        (['teleop', '--executor', 'multi'], 'invalid choice'),
        ([], 'required'),
    ],
)
def test_a_bad_command_line_is_refused_with_the_reason(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        compose.parse(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_an_unknown_node_is_refused_before_ros_starts(capsys: pytest.CaptureFixture[Any]) -> None:
    assert compose.main(['teleop', 'teleoperator']) == 2
    err = capsys.readouterr().err
    assert "'teleoperator' is not a node of dafoes_ros" in err and 'touch_x_bridge' in err
