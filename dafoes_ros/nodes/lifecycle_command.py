"""``ros2 run dafoes_ros lifecycle NODE TRANSITION [TRANSITION ...]``: drive a managed node.

What ``ros2 lifecycle set NODE TRANSITION`` does, for machines without ros2cli: each
transition (``configure``, ``activate``, ``deactivate``, ``cleanup``, ``shutdown``) is asked of
the node's ``~/change_state`` service in turn; the command stops at the first one refused and
prints the state the node is in (``~/get_state``). ``get`` only prints the state.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from dafoes_ros.nodes.host.entry import lifecycle_client
from dafoes_ros.nodes.lifecycle import Transition

#: Seconds to wait for the node's lifecycle services, and for each answer.
WAIT_S = 10.0


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """The node name and the transitions (``get``: none)."""
    parser = argparse.ArgumentParser(prog='lifecycle', description=__doc__.split('\n\n')[1])
    parser.add_argument('node', help='the managed node, e.g. teleop, /teleop or elfin_driver')
    choices = [t.value for t in Transition] + ['get']
    parser.add_argument(
        'transitions', nargs='+', choices=choices, metavar='TRANSITION', help=', '.join(choices)
    )
    parser.add_argument('--timeout', type=float, default=WAIT_S, help='seconds per service call')
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Ask for each transition; 0 when all were done, 1 at the first refused, 2 when unreachable."""
    args = parse(list(sys.argv[1:] if argv is None else argv))
    with lifecycle_client(args.node.lstrip('/'), args.timeout) as client:
        if not client.ready():
            print(
                f'lifecycle: no lifecycle services of /{args.node.lstrip("/")} within {args.timeout} s',
                file=sys.stderr,
            )
            return 2
        for name in args.transitions:
            if name != 'get' and not client.change(Transition(name)):
                print(f'lifecycle: {name} refused; /{client.node}: {client.state()}', file=sys.stderr)
                return 1
        print(f'/{client.node}: {client.state()}')
    return 0
