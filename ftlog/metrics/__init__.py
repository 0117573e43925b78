"""Scoring against ground truth: position and force errors, the accuracy factor."""
