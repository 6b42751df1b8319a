"""rswa recorder: rosbag2 MCAP bags of the rswa topics: the recorder node, replay, bag reading and repair."""
