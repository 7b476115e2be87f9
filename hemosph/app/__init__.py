"""Application layer: the command line, the main job, the sweep and the pytest plugin. May import everything."""
