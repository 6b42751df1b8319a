"""ROS 2 glue: thin nodes that turn messages into core calls and back."""
