"""GRIP-R: on-robot runtime for object-goal navigation on a Jetbot-class robot."""

__version__ = "0.1.0"
