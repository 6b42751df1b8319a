<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_learner</name>
  <version>0.1.0</version>
  <description>RSWA ensemble-critic learner (TD3, SAC, PPO): the algorithm core in plain PyTorch, the learner and recorder nodes, and the rswa CLI.</description>
  <maintainer email="rswa@example.org">rswa developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rswa_msgs</exec_depend>
  <!-- torch, numpy, safetensors, pyyaml come from pip: rosdep keys python3-torch etc. are not on every distro. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
