"""rswa learner: the RSWA algorithm core (rswa_learner.core, plain PyTorch) and its ROS 2 nodes."""

__version__ = "0.1.0"
