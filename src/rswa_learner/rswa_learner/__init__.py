"""rswa learner: the learner node, the RSWA trainer (rswa_core) fed over DDS."""
