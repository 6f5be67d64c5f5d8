# Tracker parameters with the LEARNED ball detector for recorded footage analysed offline
# (tournament videos, a labelled clip): config/vision_net.yaml's network, each picture seen
# four times (as it is and mirrored left-right, upside down and both; the network was trained
# on all of them) and the scores averaged. That costs four passes per picture: about 4 x
# config/vision_net.yaml's time, far over the 120 fps table's frame, so the table keeps
# config/vision_net.yaml (or config/vision.yaml's colour detector).
# foosball bench tracker --vision-config config/vision_net_footage.yaml ...
#
# Chosen on the Leonhart clip 01 alone (tracker, 30 fps; fewest misses plus false frames, in %):
#   flips 0, threshold 0.7 (config/vision_net.yaml)   found 87.0 %, false 10.5 %: 23.5
#   flips 2, threshold 0.6 / 0.7                      93.5 / 8.9, 90.7 / 3.6:     15.4, 12.9
#   flips 3, threshold 0.6 / 0.65 / 0.7 / 0.75 / 0.8  94.3 / 6.9, 93.5 / 3.3, 91.9 / 2.0,
#                                                     88.6 / 1.6, 80.1 / 1.6:    12.6, 9.8,
#                                                                                10.1, 13.0, 21.5
# and measured once on the held-out clip 02 (docs/vision.md, "Real footage").
ball_detector: net
net:
  model: ''               # the ONNX file; '' is models/ball_detector.onnx
  threshold: 0.65         # ball probability (averaged over the four pictures) of the best cell
  tracked_threshold: 0.0  # ... in the region of interest next to a live track (0: the same)
  roi_margin_px: 6        # pixels added around the tracker's region of interest
  context_diameters: 2.0  # ball diameters of picture the network sees around a region
  search_parts: 1         # the whole-image search in one piece (footage pans and cuts)
  flips: 3                # mirror images averaged with the picture: left-right, up-down, both
camera:
  # Edited footage: a cut puts the ball anywhere, so a lost ball is searched for everywhere,
  # not only within filter.max_speed of where it was last seen (config/vision.yaml).
  continuous: false
