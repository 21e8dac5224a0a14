"""Robot models: one folder per robot; Go1 is the default."""
