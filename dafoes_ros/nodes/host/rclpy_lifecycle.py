"""A client of a managed node's lifecycle services (``lifecycle_msgs``), for ``lifecycle``."""

from __future__ import annotations

import rclpy
import rclpy.node
from lifecycle_msgs.msg import Transition as TransitionMsg
from lifecycle_msgs.srv import ChangeState, GetState

from dafoes_ros.nodes.lifecycle import Transition

#: Our transitions as lifecycle_msgs ids.
TRANSITION_IDS = {
    Transition.CONFIGURE: TransitionMsg.TRANSITION_CONFIGURE,
    Transition.ACTIVATE: TransitionMsg.TRANSITION_ACTIVATE,
    Transition.DEACTIVATE: TransitionMsg.TRANSITION_DEACTIVATE,
    Transition.CLEANUP: TransitionMsg.TRANSITION_CLEANUP,
    Transition.SHUTDOWN: TransitionMsg.TRANSITION_UNCONFIGURED_SHUTDOWN,
}


class LifecycleClient:
    """Calls ``/<node>/change_state`` and ``/<node>/get_state`` (a context manager: rclpy init/shutdown)."""

    def __init__(self, node: str, timeout_s: float) -> None:
        self.node = node
        self._timeout = timeout_s
        rclpy.init()
        self._ros = rclpy.node.Node('dafoes_lifecycle')
        self._change = self._ros.create_client(ChangeState, f'/{node}/change_state')
        self._get = self._ros.create_client(GetState, f'/{node}/get_state')

    def __enter__(self) -> LifecycleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self._ros.destroy_node()
        rclpy.try_shutdown()

    def ready(self) -> bool:
        """True once both services are there (waits up to the timeout)."""
        return bool(
            self._change.wait_for_service(timeout_sec=self._timeout)
            and self._get.wait_for_service(timeout_sec=self._timeout)
        )

    def change(self, transition: Transition) -> bool:
        """Ask for ``transition``; True if the node made it."""
        request = ChangeState.Request()
        request.transition.id = TRANSITION_IDS[transition]
        future = self._change.call_async(request)
        rclpy.spin_until_future_complete(self._ros, future, timeout_sec=self._timeout)
        result = future.result()
        return bool(result is not None and result.success)

    def state(self) -> str:
        """The node's state label (``unknown`` without an answer)."""
        future = self._get.call_async(GetState.Request())
        rclpy.spin_until_future_complete(self._ros, future, timeout_sec=self._timeout)
        result = future.result()
        return 'unknown' if result is None else str(result.current_state.label)
