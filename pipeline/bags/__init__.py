"""Robot recordings in and out: `pipe import-bag` (ROS 1/2 bag -> run directory) and `pipe export-bag`."""
