# Leonhart table, black-green, of the kickertech foosball-dataset (YouTube aAXxONJDB0A,
# (c) Mattis Losch / ABKICKERN TV): the tournament camera above the home (near) goal end, 1920x1080.
# It describes the camera, not the images. Made by hand on clip 01 (never on the held-out clip 02):
# table frame: x from the near goal end (bottom of the image) to the far one, y from right to left.
# 1. On leonhart/black-green/01/pictures/156.jpg: the felt's side edges fitted as straight lines
#    through the hue step wall -> felt of every 5th row (u = -0.1398 v + 672.10 on the left,
#    u = 0.03033 v + 1268.02 on the right, rms 1.1 / 1.5 px), the far felt edge read at v 220.0
#    (left) and 221.5 (right) beside the goal; the near felt edge is hidden behind the near wall:
#    the near corners are where the diagonals through the field centre meet the side lines, the
#    centre being the harmonic conjugate of the side lines' vanishing point on the centre line
#    between the centre circle's near and far crossings (v 642.5 and 508.0): (938.6, 574.1).
# 2. The shot pans during the video: clip 01 frames 156-234 are this shot, 241-367 are
#    (-56, -9) px from it, 374-459 (-39, -3.9) px, and clip 02 (-40, -3) px for nearly all its
#    frames (phase correlation against frame 156). The corners are moved by (-39.0, -3.9), to the
#    shot of clip 01 frames 374-459 (felt side edges re-fitted on 01/420.jpg: within 3 px).
#    Felt corners (0,0), (L,0), (L,W), (0,W): (1259.4, 998.8), (1235.7, 217.6), (602.3, 216.1), (493.3, 996.4).
# 3. Lifted to the ball-centre plane (17.5 mm up, as the tracker's calibrations are): the camera
#    pose from the felt homography with square pixels, the principal point at the image centre and
#    the focal length from |r1| = |r2| (5019 px), camera at x -3.21, y 0.13, z 3.10 m.
# Known limits: no lens model (the far felt edge bows by about 7 px); the rods of config/table.yaml
# (75 + 150 k mm), placed at their fitted height (87 mm), land within 5 px of rods k = 2, 3
# (k = 0-7 from the near end) and 11-23 px (15-35 mm) from k = 0, 1, 5, 6, 7, so the field length
# or rod pitch of this table differs from config/table.yaml's, or the lens is not ideal: the
# 'near a rod' split is approximate at those rods. Frames of another shot are off by the pan.
frame: table
image_width: 1920
image_height: 1080
homography:
- [197.36631844749178, -1126.1447750380778, 1259.9052908057752]
- [-615.6712679921206, 0.8420419579747987, 985.3748766333294]
- [0.175825514883557, 0.0068716977010425395, 1.0]
field_size: [1.2, 0.68]
field_corners_px:
- [1259.9052908057752, 985.3748766333294]
- [1235.9673566979436, 203.60963281322083]
- [601.2901618773974, 203.2980093060109]
- [491.82864927687314, 981.3618024483452]
