"""Readers: normalize recordings (MCAP, ROS bags; one file or several) into one frame table."""
