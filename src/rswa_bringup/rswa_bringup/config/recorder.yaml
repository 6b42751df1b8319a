# The recorder's knobs, at their declared defaults: `ros2 param describe /rswa_recorder NAME` says what
# each does. Edit a copy of this directory and pass it: train.launch.py params_dir:=DIR.
/**:
  ros__parameters:
    weights_every: 10
    compression: zstd
    split_megabytes: 0
    split_seconds: 0.0
    queue_megabytes: 256
