<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_runner</name>
  <version>0.1.0</version>
  <description>Where rswa's processes run and how they stop: a distributed run's processes (distributed; its nodes: rswa_bringup), one process on this machine or on a Ray cluster (placement, supervise), a local run in one process, and experiment grids of local runs.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rswa_msgs</exec_depend>
  <exec_depend>rswa_core</exec_depend>
  <exec_depend>rswa_ros</exec_depend>
  <exec_depend>rswa_analysis</exec_depend>
  <exec_depend>rswa_bringup</exec_depend>
  <!-- started as processes (the learner, actor and recorder nodes) or imported (a local run seeded from a bag) -->
  <exec_depend>rswa_recorder</exec_depend>
  <exec_depend>rswa_learner</exec_depend>
  <exec_depend>rswa_actor</exec_depend>
  <!-- Python libraries from pip, by rosdistro's keys and rosdep/rswa.yaml's (README, "Native ROS 2"). -->
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ray-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
