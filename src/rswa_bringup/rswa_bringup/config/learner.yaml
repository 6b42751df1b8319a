# The learner's knobs, at their declared defaults: `ros2 param describe /rswa_learner NAME` says what
# each does. Edit a copy of this directory and pass it: train.launch.py params_dir:=DIR.
/**:
  ros__parameters:
    publish_every: 50
    stats_period: 1.0
    max_lead_steps: 0
    heartbeat_timeout: 5.0
