"""Contact localization: where on the robot body each collision happened."""
