# DarwinsBuddy/foosball-ai's test clip tests/assets/goal5.mp4 (CC-BY-NC-SA; 108 frames, 1920x1080,
# 25 fps): a fixed camera straight above a retail table (Austrian tournament table, aus.at, red
# and blue players, white corner ramps), wide lens, yellow ball; its last 65 frames after a goal
# have no ball. It describes the camera, not the images (not committed: docs/vision.md says how
# to fetch them). HELD OUT: nothing of this project is trained or tuned on this clip.
# Made by hand on frame 0 (docs/vision.md, "Real footage"):
# 1. The goal mouths' centres at the felt edge, read off the frame at 3x: left (500, 420), right
#    (1315, 455): the table lies turned 2.7 degrees in the image (right end lower); the rods
#    slant by the same 0.047 px per px.
# 2. The side walls' inner edges at the felt read at both ends (top v 170 left, 200 right; bottom
#    663, 685), the end edges through the goal mouths' centres with that slant: corners
#    (0,0), (L,0), (L,W), (0,W) = (489, 663), (1304, 685), (1327, 200), (512, 170),
#    read to about 5 px (the corners themselves are under the white ramps).
# 3. `foosball calibrate goal5.mp4 --corners 489,663 1304,685 1327,200 512,170` accepts them
#    without --force: rod lines found 7 of 8, reprojection error 1.2 mm (0.84 px, median). The
#    same corners with the end edges vertical (500, 663) ... (500, 170) found 5 of 8 and were
#    refused. `--lens plumb-line` found no lens it could trust (k1 at its bound, the features
#    2.18 -> 2.11 px rms), so none is stored. The check refuses the field shifted by half a rod
#    pitch (since 2026-12-25: before, with the camera's place free, 7 of 8 lines matched either
#    way: white lines cross this field, five more lines in the rod profile, and the low camera
#    spreads the rods by parallax, the fitted elevation 1.1, about 0.85 m above the felt), and
#    rotated, mirrored and the strip between two rods.
# Known limits: at the felt plane, not lifted to the ball centre. The check's rod fit puts the
# camera about 0.84 m above the felt (elevation 1.105 for rods 80 mm up), so the ball-centre
# plane, 17.5 mm up, lies 2.1 % farther out from the nadir: the corners 8-12 px, table x at the
# end rods about 11 mm (the near-rod split there; pixel errors and found/false are unaffected).
# No lens model, though the wide lens visibly bows the walls. This table's length and rod pitch
# are taken as config/table.yaml's: the 7 rods found lie 0.2-5.5 px (0.2-8.0 mm) from where
# the calibration and that parallax put them.
frame: table
image_width: 1920
image_height: 1080
homography:
- [697.0598306247595, 33.473647032082894, 489.0000000000001]
- [27.732733111932994, -725.116171883879, 663.0000000000001]
- [0.013721751501604963, -0.0006833640228156962, 1.0]
field_size: [1.2, 0.68]
field_corners_px:
- [489.0000000000001, 663.0000000000001]
- [1304.0, 685.0000000000006]
- [1327.0, 199.99999999999966]
- [512.0, 169.99999999999983]
