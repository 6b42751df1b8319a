<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_core</name>
  <version>0.1.0</version>
  <description>The RSWA algorithm core and trainer in plain PyTorch, no ROS: ensembles, TD3/SAC/PPO, buffers, environments, policy inference, the run directory and checkpoints.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Python libraries from pip, by rosdistro's keys and rosdep/rswa.yaml's (README, "Native ROS 2"). -->
  <exec_depend>python3-dm-control-pip</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-safetensors-pip</exec_depend>
  <exec_depend>python3-tensorboard-pip</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
