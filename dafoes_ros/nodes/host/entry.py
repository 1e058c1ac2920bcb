"""``ros2 run`` entry points: ``main = ros_main(MyNode)`` in each node module."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from dafoes_ros.nodes.host.interface import Node
from dafoes_ros.nodes.lifecycle import Transition


class LifecycleClientLike(Protocol):
    """What ``lifecycle`` uses of a lifecycle client."""

    node: str

    def __enter__(self) -> LifecycleClientLike: ...

    def __exit__(self, *exc: object) -> None: ...

    def ready(self) -> bool:
        """True once the node's lifecycle services answer."""

    def change(self, transition: Transition) -> bool:
        """Ask for ``transition``; True if the node made it."""

    def state(self) -> str:
        """The node's state label."""


def ros_main(node_cls: type[Node]) -> Callable[[Sequence[str] | None], int]:
    """Return a ``main(argv)`` that runs ``node_cls`` under rclpy (imported only then).

    ``main`` returns the exit status, which the console script passes to ``sys.exit``.
    """

    def main(argv: Sequence[str] | None = None) -> int:
        from dafoes_ros.nodes.host.rclpy_host import run_node

        return run_node(node_cls, argv)

    main.__doc__ = f'Run the {node_cls.NAME} node under rclpy.'
    return main


def run_composed(
    node_classes: Sequence[type[Node]],
    argv: Sequence[str],
    *,
    executor: str,
    realtime_priority: int = 0,
    nice: int = 0,
    cpus: Sequence[int] = (),
) -> int:
    """Run ``node_classes`` in this process on one rclpy executor (imported only now)."""
    from dafoes_ros.nodes.host.rclpy_host import run_nodes

    return run_nodes(
        node_classes, argv, executor=executor, realtime_priority=realtime_priority, nice=nice, cpus=cpus
    )


def lifecycle_client(node: str, timeout_s: float) -> LifecycleClientLike:
    """A client of ``node``'s lifecycle services (rclpy imported only now)."""
    from dafoes_ros.nodes.host.rclpy_host import LifecycleClient

    return LifecycleClient(node, timeout_s)
