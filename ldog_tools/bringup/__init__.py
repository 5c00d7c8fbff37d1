"""Running a walk: ``ldog_walk`` (nodes as processes or composed), the in-process runner, process
handling, the progress monitor and the Foxglove bridge."""
