# Synthetic camera of the simulator (foosball_sim.camera.SyntheticCamera), loaded by
# foosball_sim.camera.load_camera_config(); sim_node uses it when camera_enabled is true.
# A top-down view of the table as the real table's overhead camera sees it. Frame rate: one
# image per physics step (physics.rate in table.yaml, 120 fps). Table geometry comes from
# table.yaml; only the camera's own parameters live here. Missing keys keep the defaults of
# foosball_sim.camera.CameraConfig, which these values equal. docs/camera.md explains each.
# After changing the image size or margin, regenerate camera_calibration.yaml with
#   python -m foosball_sim.camera

width: 640            # image width, pixels
height: 360           # image height, pixels
margin_px: 12         # border around the field where the walls are drawn; the field is
                      # scaled to fit inside it, aspect kept, centred
noise_stddev: 0.0     # gaussian sensor noise per pixel and channel, intensity units (0-255);
                      # 0 renders clean frames; a few units resembles a cheap camera
motion_blur: false    # smear the ball along its motion while the shutter is open
exposure: 0.004166666666666667  # shutter time, s (1/240: half the frame period); <= 1/rate
latency_frames: 0     # capture() returns the image from this many frames earlier; set it
                      # to the lag measured on the real camera (exposure, USB, driver)
ball_bgr: [0, 140, 255]  # ball colour, BGR (orange: hue ~16 of OpenCV's 0-180)
