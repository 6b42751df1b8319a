<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_tools</name>
  <version>0.1.0</version>
  <description>The rswa command line and operator tools: train and experiment (over rswa_runner), report and plot (over rswa_analysis), bench (over rswa_bench), monitor, topic tools, Foxglove bridge.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rswa_msgs</exec_depend>
  <exec_depend>rswa_core</exec_depend>
  <exec_depend>rswa_ros</exec_depend>
  <exec_depend>rswa_recorder</exec_depend>
  <exec_depend>rswa_actor</exec_depend>
  <exec_depend>rswa_sim</exec_depend>
  <exec_depend>rswa_analysis</exec_depend>
  <exec_depend>rswa_runner</exec_depend>
  <exec_depend>rswa_bench</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <!-- Python libraries from pip, by rosdistro's keys and rosdep/rswa.yaml's (README, "Native ROS 2"). -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
