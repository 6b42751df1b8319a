<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_sim</name>
  <version>0.1.0</version>
  <description>A MuJoCo robot behind ROS 2 topics (JointState out, commands in, a reset service): what the rswa topic env trains against in place of real hardware, and a template for your own robot.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rswa_ros</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <!-- Python libraries from pip, by rosdistro's keys and rosdep/rswa.yaml's (README, "Native ROS 2"). -->
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
