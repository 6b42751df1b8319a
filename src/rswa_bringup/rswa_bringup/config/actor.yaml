# The actor's knobs, at their declared defaults: `ros2 param describe /rswa_actor_0 NAME` says what
# each does. Edit a copy of this directory and pass it: train.launch.py params_dir:=DIR.
/**:
  ros__parameters:
    batch_size: 64
    status_period: 1.0
    flow_timeout: 3.0
