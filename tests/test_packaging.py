"""The two ROS packages: colcon discovery, package.xml, setup.py, executables, launch files."""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import pkgutil
import py_compile
import re
import runpy
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import setuptools
from catkin_pkg.package import parse_package

import dafoes_ros.nodes
from dafoes_ros.nodes.host import Node

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILES = sorted((ROOT / 'launch').glob('*.launch.py'))


@pytest.fixture(scope='module')
def setup_py() -> tuple[dict[str, Any], dict[str, Any]]:
    """(globals of setup.py, keyword arguments it passes to ``setup``), without building."""
    captured: dict[str, Any] = {}
    cwd = Path.cwd()
    original = setuptools.setup
    setuptools.setup = lambda **kwargs: captured.update(kwargs)  # type: ignore[assignment]
    try:
        os.chdir(ROOT)  # setup.py globs data files relative to the repository root
        namespace = runpy.run_path(str(ROOT / 'setup.py'))
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    return namespace, captured


def colcon_list(cwd: Path, tmp_path: Path, *args: str) -> list[list[str]]:
    """Rows of ``colcon list --topological-order`` run in ``cwd``, isolated from user settings."""
    colcon = Path(sys.executable).with_name('colcon')
    result = subprocess.run(
        [str(colcon), '--log-base', str(tmp_path / 'log'), 'list', '--topological-order', *args],
        cwd=cwd,
        env={**os.environ, 'COLCON_HOME': str(tmp_path / 'colcon_home')},
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return [line.split('\t') for line in result.stdout.splitlines()]


def test_colcon_finds_both_packages_msgs_first(tmp_path: Path) -> None:
    assert colcon_list(ROOT, tmp_path) == [
        ['dafoes_msgs', 'dafoes_msgs', '(ros.ament_cmake)'],
        ['dafoes_ros', '.', '(ros.ament_python)'],
    ]


def test_colcon_in_a_workspace_with_the_documented_base_paths(tmp_path: Path) -> None:
    workspace = tmp_path / 'ws'
    (workspace / 'src').mkdir(parents=True)
    (workspace / 'src' / 'dafoes_ros').symlink_to(ROOT, target_is_directory=True)
    paths = ('src/dafoes_ros', 'src/dafoes_ros/dafoes_msgs')
    assert colcon_list(workspace, tmp_path, '--base-paths', *paths) == [
        ['dafoes_msgs', 'src/dafoes_ros/dafoes_msgs', '(ros.ament_cmake)'],
        ['dafoes_ros', 'src/dafoes_ros', '(ros.ament_python)'],
    ]
    assert 'colcon build --base-paths ' + ' '.join(paths) in (ROOT / 'colcon_defaults.yaml').read_text()


@pytest.mark.parametrize(
    ('folder', 'name', 'build_type'),
    [('.', 'dafoes_ros', 'ament_python'), ('dafoes_msgs', 'dafoes_msgs', 'ament_cmake')],
)
def test_package_xml_is_valid_format_3(folder: str, name: str, build_type: str) -> None:
    package = parse_package(ROOT / folder / 'package.xml')
    package.validate()
    assert (package.package_format, package.name, package.version) == (3, name, '0.1.0')
    assert package.get_build_type() == build_type


def test_dafoes_ros_depends_on_dafoes_msgs_and_rclpy() -> None:
    package = parse_package(ROOT / 'package.xml')
    build = {d.name for d in package.build_depends}
    run = {d.name for d in package.exec_depends}
    assert 'dafoes_msgs' in build & run
    assert {'rclpy', 'launch', 'launch_ros', 'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs'} <= run


def test_every_message_package_the_nodes_use_is_a_declared_dependency() -> None:
    used = set()
    for path in (ROOT / 'dafoes_ros').rglob('*.py'):
        used |= set(re.findall(r"'([a-z0-9_]+)/msg/[A-Z][A-Za-z0-9]*'", path.read_text(encoding='utf-8')))
    package = parse_package(ROOT / 'package.xml')
    declared = {d.name for d in package.exec_depends} | {d.name for d in package.build_depends}
    assert {'tf2_msgs', 'sensor_msgs', 'dafoes_msgs'} <= used
    assert used <= declared, f'used but not in package.xml: {sorted(used - declared)}'


def test_dafoes_msgs_is_an_interface_package() -> None:
    package = parse_package(ROOT / 'dafoes_msgs' / 'package.xml')
    assert 'rosidl_interface_packages' in {g.name for g in package.member_of_groups}
    assert 'rosidl_default_generators' in {d.name for d in package.buildtool_depends}
    assert 'rosidl_default_runtime' in {d.name for d in package.exec_depends}
    cmake = (ROOT / 'dafoes_msgs' / 'CMakeLists.txt').read_text(encoding='utf-8')
    assert 'rosidl_generate_interfaces(${PROJECT_NAME}' in cmake
    assert 'ament_package()' in cmake


def test_setup_installs_the_ament_resource_launch_config_and_msg_files(
    setup_py: tuple[dict[str, Any], dict[str, Any]],
) -> None:
    _, kwargs = setup_py
    data = {dest: sorted(files) for dest, files in kwargs['data_files']}
    assert data['share/ament_index/resource_index/packages'] == ['resource/dafoes_ros']
    assert (ROOT / 'resource' / 'dafoes_ros').is_file()
    assert data['share/dafoes_ros'] == ['package.xml']
    assert data['share/dafoes_ros/launch'] == sorted(str(p.relative_to(ROOT)) for p in LAUNCH_FILES)
    assert data['share/dafoes_ros/launch'], 'no launch file installed'
    assert 'config/recorder.yaml' in data['share/dafoes_ros/config']
    assert data['share/dafoes_ros/msg'] == sorted(
        str(p.relative_to(ROOT)) for p in (ROOT / 'dafoes_msgs' / 'msg').glob('*.msg')
    )
    assert kwargs['name'] == 'dafoes_ros'


def test_console_scripts_cover_every_node_executable_and_dafoes(
    setup_py: tuple[dict[str, Any], dict[str, Any]],
) -> None:
    namespace, kwargs = setup_py
    executables: dict[str, str] = namespace['NODE_EXECUTABLES']
    scripts = kwargs['entry_points']['console_scripts']
    assert scripts == [
        'dafoes = dafoes_ros.cli.main:main',
        *(f'{name} = {module}:main' for name, module in executables.items()),
    ]
    for name, module in executables.items():
        main = importlib.import_module(module).main
        assert callable(main), f'{module}.main'
        assert inspect.signature(main).bind(), f'{name}: main() must run without arguments'


def _node_classes() -> dict[str, tuple[str, type[Node]]]:
    """Every Node subclass defined in the dafoes_ros.nodes modules: NAME -> (module, class)."""
    found: dict[str, tuple[str, type[Node]]] = {}
    for info in pkgutil.walk_packages(dafoes_ros.nodes.__path__, 'dafoes_ros.nodes.'):
        if info.name.startswith('dafoes_ros.nodes.host'):
            continue  # the host itself: importing rclpy_host would import rclpy
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            own_name = inspect.isclass(value) and 'NAME' in vars(value)  # not a base (LifecycleNode)
            if own_name and issubclass(value, Node) and value.__module__ == info.name:
                found[value.NAME] = (info.name, value)
    return found


def test_every_node_class_has_an_executable(setup_py: tuple[dict[str, Any], dict[str, Any]]) -> None:
    executables: dict[str, str] = setup_py[0]['NODE_EXECUTABLES']
    nodes = _node_classes()
    assert nodes, 'no Node subclass found under dafoes_ros.nodes'
    missing = sorted(f'{name} ({module})' for name, (module, _) in nodes.items() if name not in executables)
    assert not missing, f'add to NODE_EXECUTABLES in setup.py: {missing}'
    for name, (module, _) in nodes.items():
        assert executables[name] == module


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_only_the_rclpy_host_imports_rclpy() -> None:
    ros_modules = ('rclpy', 'rcl_interfaces', 'rosidl_runtime_py', 'launch', 'launch_ros')
    for path in sorted((ROOT / 'dafoes_ros').rglob('*.py')):
        rel = path.relative_to(ROOT).as_posix()
        imports = _imports(path)
        ros = sorted(n for n in imports if n.split('.')[0] in ros_modules)
        if rel != 'dafoes_ros/nodes/host/rclpy_host.py':
            assert not ros, f'{rel} imports {ros}'
        if rel != 'dafoes_ros/nodes/host/entry.py':
            assert 'dafoes_ros.nodes.host.rclpy_host' not in imports, rel


@pytest.mark.parametrize('package', ['protocols', 'devices', 'core', 'formats', 'recording', 'learning'])
def test_the_layers_below_the_nodes_never_import_them(package: str) -> None:
    """DESIGN.md's layers: topic names, formats and the converter live below the nodes."""
    for path in sorted((ROOT / 'dafoes_ros' / package).rglob('*.py')):
        nodes = sorted(n for n in _imports(path) if n.split('.')[:2] == ['dafoes_ros', 'nodes'])
        assert not nodes, f'{path.relative_to(ROOT)} imports {nodes}'


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_compiles_and_names_installed_executables_and_configs(
    path: Path, tmp_path: Path, setup_py: tuple[dict[str, Any], dict[str, Any]]
) -> None:
    py_compile.compile(str(path), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    tree = ast.parse(path.read_text(encoding='utf-8'))
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description' for n in tree.body)
    keywords = [k for n in ast.walk(tree) if isinstance(n, ast.Call) for k in n.keywords]
    named = [k.value.value for k in keywords if k.arg == 'executable' and isinstance(k.value, ast.Constant)]
    assert named, f'{path.name} starts no node'
    executables: dict[str, str] = setup_py[0]['NODE_EXECUTABLES']
    assert set(named) <= set(executables), f'{path.name}: unknown executables {set(named) - set(executables)}'
    packages = {k.value.value for k in keywords if k.arg == 'package' and isinstance(k.value, ast.Constant)}
    assert packages <= {'dafoes_ros'}
    in_fstrings = {id(part) for n in ast.walk(tree) if isinstance(n, ast.JoinedStr) for part in n.values}
    configs = [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in in_fstrings
    ]
    for name in (c for c in configs if c.endswith('.yaml')):
        assert (ROOT / 'config' / name).is_file(), f'{path.name}: config/{name} missing'


def test_record_launch_starts_the_source_and_the_recorder() -> None:
    tree = ast.parse((ROOT / 'launch' / 'record.launch.py').read_text(encoding='utf-8'))
    named = {
        k.value.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        for k in n.keywords
        if k.arg == 'executable' and isinstance(k.value, ast.Constant)
    }
    assert named == {'synthetic_source', 'recorder'}
