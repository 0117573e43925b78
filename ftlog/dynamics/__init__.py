"""Robot models from URDF and vectorized rigid-body dynamics over all frames at once."""
