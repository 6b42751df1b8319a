"""A MuJoCo robot behind ROS 2 topics: what the topic env trains against in place of real hardware."""
