"""Operating the robot: launch, the link emulator it places, timeline, teleop, spy, viewer, render, logs."""
