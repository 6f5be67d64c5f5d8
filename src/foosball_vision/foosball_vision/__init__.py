"""camera_node (V4L2 device or video file) and tracker_node (ball detection and filtering)."""
