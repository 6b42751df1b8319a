<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_learner</name>
  <version>0.1.0</version>
  <description>The rswa learner node: the RSWA trainer (rswa_core) fed by transition batches over DDS; publishes policy weights, flow control and stats.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rswa_msgs</exec_depend>
  <exec_depend>rswa_core</exec_depend>
  <exec_depend>rswa_ros</exec_depend>
  <exec_depend>rswa_recorder</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
