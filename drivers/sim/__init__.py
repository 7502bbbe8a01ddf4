"""The simulated apartment: scenes, generator, world model, SimRobot (see README.md)."""
