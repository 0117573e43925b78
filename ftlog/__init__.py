"""ftlog: collisions from six-axis force/torque sensor recordings."""

__version__ = "0.1.0"
