# The topic env of the MuJoCo InvertedPendulum robot node (ros2 run rswa_sim mujoco_robot), the same
# observation, reward and termination as Gymnasium's InvertedPendulum-v5. Train with
#   --set env=ros:src/rswa_sim/config/inverted_pendulum.yaml --set eval_episodes=0 --set stop_at_return=null
# Topic and service names are relative: an actor's robot_namespace parameter puts them under its robot.
observation:
  - topic: joint_states
    type: sensor_msgs/msg/JointState
    joints: [slider, hinge]
    fields: [position, velocity]
action:
  topic: command
  type: std_msgs/msg/Float64MultiArray
  low: [-3.0]
  high: [3.0]
reward: rswa_sim.tasks:pendulum_upright
terminated: rswa_sim.tasks:pendulum_fell
reset: {service: reset, type: std_srvs/srv/Trigger}
max_episode_steps: 1000
period: 0.04      # the robot's control period (25 Hz)
timeout: 2.0
