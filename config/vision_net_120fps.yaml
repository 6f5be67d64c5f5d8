# The LEARNED ball detector within the table camera's 120 fps budget: config/vision_net.yaml
# with a cheaper whole-image search (tracker_node -p vision_config:=config/vision_net_120fps.yaml).
# A stride-8 network at a fifth of the model's cost (models/ball_proposals.onnx) proposes where
# the ball may be; the model (models/ball_detector.onnx) checks its 3 best peaks, and the
# tracker's prediction where its region of interest has grown larger than such a check or
# the last frame ended without the ball; a lost ball only within the tracker's reach
# (camera.continuous, config/vision.yaml). Measured (docs/vision.md, "The learned ball
# detector"): on the simulator camera (seeds 6061 and 7373, no choice made on them), frame
# p99 1.26-1.93 ms at 640 x 360 and 1.78-2.98 ms at 1280 x 720 on one core of an AMD EPYC
# (Zen 5, whose speed drifted; 3.1-3.4 and 4.1-4.7 ms on an earlier CPU before the reach),
# 99.6-99.8 % of the balls found; on the held-out Leonhart clip 02 (30 fps, pans and cuts)
# 82.7 % found and 14.5 % false against config/vision_net_footage.yaml's 91.3 % and 10.0 %:
# for footage, that config is the more accurate. Only what differs from config/vision.yaml
# is here; missing keys keep the defaults.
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
  runtime: auto           # onnxruntime (where installed: both locks pin it) or opencv (dnn)
  proposal_model: models/ball_proposals.onnx  # proposes where the whole-image search looks
  proposal_threshold: 0.2 # proposer's probability at least, for a peak to be checked
  proposals: 3            # peaks checked by the model, best first, in one pass
