# The lifecycle_msgs/msg names the rclpy host uses (ROS 2 Jazzy, rosidl-generated classes).

class Transition:
    TRANSITION_CONFIGURE: int
    TRANSITION_CLEANUP: int
    TRANSITION_ACTIVATE: int
    TRANSITION_DEACTIVATE: int
    TRANSITION_UNCONFIGURED_SHUTDOWN: int
    id: int
    label: str

class State:
    id: int
    label: str
