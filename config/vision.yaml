# Parameters of the ball tracker (foosball_vision.tracking.BallTracker, run by tracker_node
# and `foosball bench tracker`), loaded by foosball_vision.tracking.load_vision_config().
# Missing keys keep the defaults of DetectorConfig and FilterConfig, which these values
# equal; unknown keys are errors. docs/vision.md explains the method. SI units (metres,
# seconds) unless a name says px. The ball's size comes from table.yaml, the pixel scale from
# the camera calibration (camera_calibration.yaml, or the file tracker_node is given).

detector:
  # Ball colour band in HSV, OpenCV scales: hue 0-180, saturation and value 0-255. A low
  # hue above the high hue wraps through 0 (a red ball). The band takes an orange ball from
  # the lamp's hot spot down to its shaded side in a dim corner of the table (value 45: under
  # one lamp the far end of a real table is a third as bright) and a motion-blurred ball half
  # blended into the green field (hue ~30); it leaves out red players (hue 0-7: a warm lamp
  # pushes red towards orange; 6-7 was in the band and took red feet for the ball) and the
  # walls' wood (the search is limited to the field). Red blurred into the green felt is
  # orange: a foot's fringe is a ring of ball colour around red (max_foreign refuses it), thin
  # ones the 5 px opening removes. For a white ball see config/vision_white_ball.yaml; for
  # your own ball, `foosball calibrate --ball CLIP` fits this band (docs/vision.md).
  ball_hsv_low: [8, 120, 45]
  ball_hsv_high: [32, 255, 255]
  min_area_ratio: 0.2     # blob area over the expected ball area: lower bound (a ball
                          # half hidden by a foot still counts) ...
  max_area_ratio: 3.0     # ... and upper bound (a motion-blurred ball is longer)
  min_circularity: 0.45   # 4 pi area / perimeter^2 of the blob's convex hull (disc ~0.9,
                          # 2:1 ellipse ~0.8, thin lines and edges far below); the hull:
                          # a highlight that opens a notch into the outline keeps it round
  min_solidity: 0.7       # blob area / hull area (a notched disc 0.75 and up; crescents,
                          # an L of two fringes 0.6, bent edges below)
  max_foreign: 0.03       # share of the enclosed area of another vivid colour (a ring of
                          # orange fringe around a red foot), at most
  max_corner_fill: 0.5    # how far the blob fills its enclosing rectangle's corners, from
                          # the stadium that fits it (a disc, a streak: 0) to the rectangle
                          # (a foot from above: 1), at most; >= 1: off
  open_kernel_px: 5       # morphological opening of the colour mask (removes edges and
                          # fringes up to 4 px wide, and speckle noise); 0 or 1: none
  coarse_radius_px: 4.0   # whole-image search: the image is reduced until the ball is
                          # about this many pixels in radius (640x360: by 2, 1280x720: by 4)
  roi_margin_px: 6        # pixels added around the region of interest searched first
                          # (the predicted position +- gate_sigma sigmas + a ball diameter)
  field_margin: 0.01      # m: blobs mapping farther than this outside the field are ignored
                          # (and only pixels within it, at ball-centre height, are searched)
  # Felt colour: a blob's outline against the felt is the ball's own edge; where a rod, a
  # player or a line cuts it, it is not. A blob with less than min_felt_edge of its outline
  # against the felt is occluded: its centre is the circle (the ball's radius) fitted through
  # the felt part of the outline, not the visible part's centroid.
  felt_hsv_low: [35, 40, 15]
  felt_hsv_high: [95, 255, 255]
  min_felt_edge: 0.9
  max_edge_residual: 1.0  # rms of that circle fit, in ball radii, at most (a loose bound)
  tracked_min_area_ratio: 0.0  # area bound next to a live track's prediction; 0: min_area_ratio
  rod_run_diameters: 0.0  # cut straight runs along the rods longer than this many ball
                          # diameters out of the mask (a grey-white ball); 0: off

filter:
  # Constant-velocity Kalman filter per axis (foosball_vision.kalman.BallFilter).
  measurement_stddev: 0.0006     # m: centroid noise of the detector (~0.3 px at 2 mm/px)
  acceleration_stddev: 6.0       # m/s^2: white-noise acceleration (rolling resistance,
                                 # slopes ~0.4-0.6, damping, soft touches)
  gate_sigma: 4.5                # a measurement further than this many sigmas from the
                                 # prediction is a bounce or kick: the filter restarts on it
  reinit_velocity_stddev: 3.0    # m/s: velocity uncertainty after a restart
  max_speed: 15.0                # m/s: velocity guesses above this are discarded
  coast_time: 0.25               # s a hidden ball is predicted ahead; then held in place
  lost_time: 1.0                 # s without a detection before the track is dropped
  max_position_stddev: 1.0       # m: cap of the growing position_stddev of a hidden ball

camera:
  # When an image's pixels were taken. A moving ball is a streak over the exposure; the
  # detector finds its middle, and /ball's position is carried to the image's stamp.
  exposure: 0.0        # s the shutter is open (the synthetic camera's frames: instant)
  stamp: middle        # which instant of the exposure the image stamp is: start, middle, end
  # One fixed camera without cuts: between frames the ball moves at most filter.max_speed,
  # so a lost ball is searched for only where it can have gone. false: edited footage (cuts).
  continuous: true
