# lifecycle_msgs, as far as the rclpy host uses it (ROS 2 Jazzy, rosidl-generated classes).
