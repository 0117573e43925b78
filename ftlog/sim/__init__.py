"""Simulated sessions with known ground truth (optional extra ftlog[sim], Pinocchio physics)."""
