"""The batch engine in blocks: a session of any length read once, analyzed in overlapping
blocks of frames (vectorized inside each) with bounded memory, the state that crosses a
block's edges carried exactly."""
