"""Compensation and collision detection on the external wrench of a whole session."""
