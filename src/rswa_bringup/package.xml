<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rswa_bringup</name>
  <version>0.1.0</version>
  <description>Launch files and parameter files for rswa: train.launch.py (a learner, N actors and the recorder) and deploy.launch.py (the policy node, and a MuJoCo robot), from one description of the nodes that `rswa train` starts too.</description>
  <maintainer email="maintainers@users.noreply.rswa.example">rswa maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rswa_core</exec_depend>
  <!-- what the launch files start -->
  <exec_depend>rswa_learner</exec_depend>
  <exec_depend>rswa_actor</exec_depend>
  <exec_depend>rswa_recorder</exec_depend>
  <exec_depend>rswa_sim</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- Python libraries from pip, by rosdistro's keys (README, "Native ROS 2"). -->
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
