"""The RSWA algorithm core: plain PyTorch and numpy, no ROS import.

Equation numbers (eq. N) refer to section 3 of the RSWA paper; docs/algorithm.md lists
every reading of an ambiguous equation and the config option that selects the other one.
"""
