# Parameters of camera_node (ROS 2 params file:
# `--ros-args --params-file config/params/camera.yaml`). docs/vision.md explains them.
/**:
  ros__parameters:
    device: /dev/video0       # V4L2 device path, or its index ('0')
    video_file: ''            # a recording to play instead of the device ('' = the device)
    width: 640                # requested image size, pixels (the driver may pick another)
    height: 360
    fps: 120.0                # requested frame rate; a video file plays at its own rate
                              # (this one when the file has none)
    fourcc: MJPG              # requested pixel format ('' = the driver's default)
    frame_id: camera          # header.frame_id of the images
    loop: true                # a video file starts again at its end
    reopen_period: 1.0        # s between attempts to (re)open a missing source
    capture_latency: 0.0      # s subtracted from the receive time for the capture stamp
    report_period: 10.0       # s between log lines with the frame rate really achieved
