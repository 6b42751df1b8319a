<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_bench</name>
  <version>0.1.0</version>
  <description>rswa's benchmarks, each printing JSON that names its machine: the learner's updates, FLOPs per update, the distribution tax, DDS transport, the actor loop, the recorder, a policy node and robot-bag conversion. `rswa bench` runs them.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rswa_msgs</exec_depend>
  <exec_depend>rswa_core</exec_depend>
  <exec_depend>rswa_ros</exec_depend>
  <exec_depend>rswa_recorder</exec_depend>
  <exec_depend>rswa_actor</exec_depend>
  <exec_depend>rswa_sim</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <!-- Python libraries from pip, by rosdistro's keys and rosdep/rswa.yaml's (README, "Native ROS 2"). -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
