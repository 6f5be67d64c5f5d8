# Tracker parameters for a WHITE ball (tracker_node -p vision_config:=config/vision_white_ball.yaml;
# foosball bench tracker uses it for the independent footage's white ball). Only what differs
# from config/vision.yaml (the orange ball's) is here; missing keys keep the defaults.
#
# A white ball under one lamp is grey on its shaded side and in the rods' shadows, so the
# band reaches down to value 150 and saturation 70; steel rods and white lines are as grey, so
# a blob must cover at least 35 % of the ball's area (rod pieces between moving players do
# not). Measured on the independent footage (foosball_evaluation.footage, 640 x 360, seed 11,
# 4 s, calibration through the ball-plane corners with the lens): this band and area find
# 87.5 % of the visible balls (66 % within 10 mm of a rod), no false detection, median error
# 1.99 mm, p95 5.86 mm; the band [0, 0, 200]-[180, 50, 255] found 72 % (22 % near rods) with a
# 3.3 mm median (its centroid sits on the ball's lit side).

detector:
  ball_hsv_low: [0, 0, 150]
  ball_hsv_high: [180, 70, 255]
  min_area_ratio: 0.35
