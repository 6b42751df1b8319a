<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_ros</name>
  <version>0.1.0</version>
  <description>The ROS 2 glue the rswa nodes share: topic names and QoS, message conversion, parameters, and the node main().</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rswa_msgs</exec_depend>
  <exec_depend>rswa_core</exec_depend>
  <!-- Python libraries from pip, by rosdistro's keys and rosdep/rswa.yaml's (README, "Native ROS 2"). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-safetensors-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
