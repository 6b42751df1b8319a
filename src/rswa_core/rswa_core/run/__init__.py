"""A run: the trainer both drivers share, its data schedule, its directory, checkpoints, statistics and export."""
