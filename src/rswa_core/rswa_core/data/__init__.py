"""Transitions, the buffers that hold them, the adder that makes them, and running normalisation."""
