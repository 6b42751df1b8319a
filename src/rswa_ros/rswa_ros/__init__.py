"""ROS 2 glue shared by the rswa nodes and tools: topics and QoS, message conversion, parameters, node main()."""
