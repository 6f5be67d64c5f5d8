# The proposal network of the whole-image search for the 120 fps table (net.proposal_model in
# config/vision_net_120fps.yaml; models/ball_proposals.onnx): where the ball may be, and
# models/ball_detector.onnx checks its best peaks. Channels 8-24: on the field of a 640 x 360
# frame (376 x 212 network px, ONNX Runtime, one core) p50 0.83 ms, against 1.68 ms for
# config/train/ball_detector_fast.yaml's 16-32 and 4.55 ms for the model. A third stride-2
# layer (cells 8 network px apart), then two dilated layers: the same receptive field (63 px)
# and the same data as config/train/ball_detector.yaml, whose cached patches it can reuse
# (copy runs/train/ball_detector/patches_*.npz into the run directory; 456 s here):
#   foosball train config/train/ball_proposals.yaml
# Patches of the simulator's camera, of the independent footage (camera, lens, light and ball
# drawn at random per clip) and of public labelled real frames, recoloured, blurred, noised and
# JPEG-compressed at random (foosball_learning.ball_detector). The real frames come from the
# kickertech foosball dataset, cloned into data/ (docs/vision.md, "Real footage"):
#   git clone https://github.com/kickertech/foosball-dataset data/foosball-dataset
# HELD OUT: data/foosball-dataset/data/leonhart/black-green/02 (frames 460-844) is never
# trained or tuned on; `foosball bench tracker --footage` reports on it.
algorithm: ball_detector
seed: 1
ball_diameter: 10.0
channels: [8, 16, 24, 24, 24]
strided: 3
dilations: [1, 2]
sim_frames: 3000
footage_clips: 36
footage_frames: 30
min_visible: 0.4
steps: 10000
batch_size: 128
learning_rate: 0.003
threads: 1
real:
  # Leonhart table, white ball on pale green felt, 1920x1080 (clip 01 only).
  # augment: mild keeps the real camera's own colours (no hue turn, a third of the exposure
  # range): on clip 01 this took the frames found from 48 % to 85 % (docs/vision.md).
  - images: data/foosball-dataset/data/leonhart/black-green/01/pictures
    labels: data/foosball-dataset/data/leonhart/black-green/01/out/YOLO_darknet
    copies: 24
    augment: mild
  # Vector table, yellow ball: small crops around the ball.
  - images: data/foosball-dataset/data/vector/black-white/01/pictures
    labels: data/foosball-dataset/data/vector/black-white/01/out/YOLO_darknet
    copies: 2
    augment: mild
weight_decay: 0.0005
# Hard negatives: every 2000 steps the network's 6 best false peaks of each real frame.
mining_every: 2000
mining_per_frame: 6
mining_copies: 2
