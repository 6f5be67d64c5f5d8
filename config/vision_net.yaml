# Tracker parameters with the LEARNED ball detector (foosball_vision.ball_net; models/
# ball_detector.onnx): tracker_node -p vision_config:=config/vision_net.yaml, or
# foosball bench tracker --vision-config config/vision_net.yaml. Only what differs from
# config/vision.yaml is here; missing keys keep the defaults (the filter's, the camera's).
#
# For a real camera whose ball has no colour band of its own (`foosball calibrate --ball`):
# the network was trained on balls of many colours, a real white ball on pale felt and a real
# yellow one among them, and needs no band, no felt colour and no rod mask. On the project's
# own renders the colour detector of config/vision.yaml is better (docs/vision.md, "The
# learned ball detector": figures of both on both kinds of footage).
ball_detector: net
net:
  model: ''               # the ONNX file; '' is models/ball_detector.onnx
  # 0.7: on the training clip (Leonhart 01) fewest misses plus false frames of 0.5 and 0.7
  threshold: 0.7          # ball probability of the best cell, at least (whole-image search)
  tracked_threshold: 0.0  # ... in the region of interest next to a live track (0: the same)
  roi_margin_px: 6        # pixels added around the tracker's region of interest
  context_diameters: 2.0  # ball diameters of picture the network sees around a region
  search_parts: 1         # the whole-image search in this many bands, one per frame: a lost
                         # ball costs 1/N of it per frame, found again within N frames
