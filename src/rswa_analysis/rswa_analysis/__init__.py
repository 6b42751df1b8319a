"""rswa analysis: reports, learning curves and run labels, from run directories; no ROS."""
