"""rswa's bring-up: what a run and a deployment start, for `ros2 launch` and for `rswa train`."""
