# The lifecycle_msgs/srv names the rclpy host uses (ROS 2 Jazzy, rosidl-generated classes).
from lifecycle_msgs.msg import State, Transition

class ChangeState:
    class Request:
        transition: Transition
        def __init__(self) -> None: ...

    class Response:
        success: bool

class GetState:
    class Request:
        def __init__(self) -> None: ...

    class Response:
        current_state: State
