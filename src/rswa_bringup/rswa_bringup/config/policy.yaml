# The policy's knobs, at their declared defaults: `ros2 param describe /rswa_policy NAME` says what
# each does. Edit a copy of this directory and pass it: deploy.launch.py params_dir:=DIR.
/**:
  ros__parameters:
    max_obs_age: 0.1
    safe_action: zero
    safety_period: 0.01
    stop_action: [.nan]
    stop_timeout: 5.0
    reliability: auto
