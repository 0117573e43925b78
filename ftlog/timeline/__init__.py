"""Time lines: estimate what the recording samples (joint clocks, velocities, accelerations
with their steps and kinks, continuous joints unwrapped, sliding contacts) and put the joint
states on the wrench's clock as one frame table (:func:`~ftlog.timeline.frames.build_frames`)."""
