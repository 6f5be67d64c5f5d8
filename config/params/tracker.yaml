# Parameters of tracker_node (ROS 2 params file:
# `--ros-args --params-file config/params/tracker.yaml`). docs/vision.md explains them.
/**:
  ros__parameters:
    vision_config: ''         # '' = config/vision.yaml (detector and filter parameters)
    calibration_file: ''      # '' = config/camera_calibration.yaml (the synthetic camera);
                              # the real table: the file `foosball calibrate` wrote
    table_config: ''          # '' = config/table.yaml (ball size, field bounds)
    opencv_threads: 1         # OpenCV worker threads (1: one core, next to an agent)
    stats_period: 10.0        # s between log lines with frame counts and processing times
    frame_rate: 120.0         # Hz of the camera: an image taking longer than 1/frame_rate is an overrun
    diagnostics_period: 1.0   # s between /diagnostics messages (rate, overruns); 0 = none
