<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- Test support only: the TFMessage interface of ROS 2 Jazzy's tf2_msgs (ros2/geometry2,
       tf2_msgs/msg/TFMessage.msg), which has no wheel on the package registry. Built into a
       separate underlay for the tests over DDS; never installed with dafoes_ros. -->
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>TFMessage of tf2_msgs (Jazzy), for the test environment only.</description>
  <maintainer email="dafoes@example.org">dafoes_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
