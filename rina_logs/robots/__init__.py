"""Robot models: one folder per robot (Go1 is the default), the model loader, leg kinematics and MJCF edits."""
