"""steering-sysid: identification and position-control design for steering systems."""

__version__ = "0.1.0"
