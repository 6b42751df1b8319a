# The robot's knobs, at their declared defaults: `ros2 param describe /rswa_mujoco_robot NAME` says what
# each does. Edit a copy of this directory and pass it: deploy.launch.py params_dir:=DIR.
/**:
  ros__parameters:
    rate: -1.0
    seed: 0
    command_type: std_msgs/msg/Float64MultiArray
    state_reliability: reliable
