"""``ros2 run dafoes_ros compose NODE [NODE ...] [--executor events|single] --ros-args ...``.

ROS 2 composition for this package's nodes: the named node executables run in one process
on one executor, as ``examples_rclpy_executors/composed.py`` composes a talker and a
listener. The node classes are the ones each executable runs alone; composing changes the
process layout, not a line of node code. Every node reads its own ``<name>:`` section of
the ``--params-file``s. Messages between composed nodes still go through the middleware
(Fast DDS delivers them within the process), so every topic stays visible to the graph.

The rig uses it for its device nodes (``touch_x_bridge``, ``teleop``, ``ft_sensor``, ...):
one process, no inter-process hops between haptic state, force and the servo loop
(``teleop``'s own real-time thread). ``--nice``/``--cpus`` lower a process that must not
compete with the rig (the launch file runs the estimator and the recorder through it).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from dafoes_ros.errors import HostError
from dafoes_ros.nodes.host.entry import run_composed
from dafoes_ros.nodes.host.interface import Node

#: The node executables of this package: name -> ``module:Class`` (setup.py installs each).
NODES = {
    'camera': 'dafoes_ros.nodes.camera:Camera',
    'elfin_driver': 'dafoes_ros.nodes.elfin_driver:ElfinDriver',
    'elfin_sim': 'dafoes_ros.nodes.elfin_sim:ElfinSim',
    'force_estimator': 'dafoes_ros.nodes.force_estimator:ForceEstimator',
    'forceps_bridge': 'dafoes_ros.nodes.forceps_bridge:ForcepsBridge',
    'forceps_sim': 'dafoes_ros.nodes.forceps_sim:ForcepsSim',
    'ft_compensation': 'dafoes_ros.nodes.ft_compensation:FtCompensation',
    'ft_sensor': 'dafoes_ros.nodes.ft_sensor:FtSensor',
    'ft_sim': 'dafoes_ros.nodes.ft_sim:FtSim',
    'recorder': 'dafoes_ros.nodes.recorder:RecorderNode',
    'synthetic_source': 'dafoes_ros.nodes.synthetic_source:SyntheticSourceNode',
    'teleop': 'dafoes_ros.nodes.teleop:Teleop',
    'touch_x_bridge': 'dafoes_ros.nodes.touch_x_bridge:TouchXBridge',
    'touch_x_sim': 'dafoes_ros.nodes.touch_x_sim:TouchXSim',
}


def node_class(name: str) -> type[Node]:
    """The node class of executable ``name``.

    Raises:
        HostError: ``name`` is not one of this package's node executables.

    """
    if name not in NODES:
        known = ', '.join(sorted(NODES))
        raise HostError(f'compose: {name!r} is not a node of dafoes_ros (one of: {known})')
    module, cls = NODES[name].split(':')
    found: type[Node] = getattr(importlib.import_module(module), cls)
    return found


def parse(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    """Split ``argv`` (without the program name) into our options (``nodes``, ``executor``,
    ``realtime_priority``) and the ROS arguments."""
    ours, ros = list(argv), []
    if '--ros-args' in ours:
        at = ours.index('--ros-args')
        ours, ros = ours[:at], ours[at:]
    parser = argparse.ArgumentParser(prog='compose', description=__doc__.split('\n\n')[1])
    parser.add_argument('nodes', nargs='+', metavar='NODE', help='node executables to run in this process')
    parser.add_argument(
        '--executor',
        choices=('events', 'single'),
        default='events',
        help='rclpy executor (default: %(default)s)',
    )
    parser.add_argument(
        '--realtime-priority',
        type=int,
        default=0,
        metavar='N',
        help='SCHED_FIFO priority 1-99 of the executor and middleware threads if the OS allows it '
        "(default: 0, normal scheduling; a node's real-time loop asks for its own)",
    )
    parser.add_argument(
        '--nice',
        type=int,
        default=0,
        metavar='N',
        help='add N to the niceness of the process, -20..19 (negative: a larger CPU share; default: 0)',
    )
    parser.add_argument(
        '--cpus',
        type=_cpu_list,
        default=(),
        metavar='LIST',
        help='run on these CPUs only, e.g. 1 or 0,1 (default: all)',
    )
    args = parser.parse_args(ours)
    if len(set(args.nodes)) != len(args.nodes):
        parser.error(f'a node is named twice: {args.nodes}')
    if not 0 <= args.realtime_priority <= 99:
        parser.error(f'--realtime-priority must be 0-99, got {args.realtime_priority}')
    if not -20 <= args.nice <= 19:
        parser.error(f'--nice must be -20..19, got {args.nice}')
    return args, ros


def _cpu_list(text: str) -> tuple[int, ...]:
    try:
        cpus = tuple(int(c) for c in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a comma-separated list of CPU numbers: {text!r}') from None
    if any(c < 0 for c in cpus):
        raise argparse.ArgumentTypeError(f'CPU numbers are >= 0: {text!r}')
    return cpus


def main(argv: Sequence[str] | None = None) -> int:
    """Run the named nodes in one process until Ctrl-C or SIGTERM; return the exit status."""
    args, ros_args = parse(list(sys.argv[1:] if argv is None else argv))
    try:
        classes = [node_class(name) for name in args.nodes]
    except HostError as exc:
        print(exc, file=sys.stderr)
        return 2
    return run_composed(
        classes,
        ['compose', *ros_args],
        executor=args.executor,
        realtime_priority=args.realtime_priority,
        nice=args.nice,
        cpus=args.cpus,
    )
