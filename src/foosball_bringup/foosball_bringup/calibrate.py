"""Calibrate the camera to the table: the homography from table metres to image pixels,
through the four corners of the field, written as YAML (the format of
foosball_core.calibration.Calibration, docs/camera.md).

The corners are found automatically (the green field's quadrilateral, each edge refined to a
fraction of a pixel), or given on the command line in calibration order: the field corners
(0, 0), (L, 0), (L, W), (0, W) of the table frame, i.e. with the home goal on the left of the
image, bottom-left, bottom-right, top-right, top-left.

  foosball calibrate frame.png -o config/real_camera_calibration.yaml
  foosball calibrate frame.png --corners 31,350 610,347 607,14 35,12 -o my_calibration.yaml
  foosball calibrate --synthetic -o /tmp/synthetic_calibration.yaml

Every calibration is checked against the table's geometry in the picture before it is
written (foosball_vision.calibration_check): the fitted field's aspect and size, and the rod
lines where the calibration puts them, whose distance is the reprojection error. A result that
does not fit is refused (exit 2) with what was found; `--force` writes it anyway.

The image may also be a video file (its first frame is used). `--synthetic` renders a frame
of the simulator's camera (config/camera.yaml) instead, as a check of the detection: it
prints how far the result is from the synthetic camera's own calibration.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_OUTPUT = 'real_camera_calibration.yaml'  # in config/


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('image', nargs='?', help='image (or video: first frame) of the table')
    parser.add_argument('--corners', nargs=4, metavar='U,V',
                        help='the field corners in pixels, bottom-left, bottom-right, '
                             'top-right, top-left (table (0,0), (L,0), (L,W), (0,W))')
    parser.add_argument('--refine', action='store_true',
                        help='refine the given --corners to sub-pixel edges of the field')
    parser.add_argument('--synthetic', action='store_true',
                        help="calibrate on a frame of the simulator's synthetic camera")
    parser.add_argument('--camera', help='synthetic camera parameters (default: '
                                         'config/camera.yaml); with --synthetic')
    parser.add_argument('--edge-offset', type=float, default=None, metavar='PX',
                        help='pixels the visible field edge lies outside the true one (default '
                             '0; with --synthetic the synthetic camera drawing\'s 0.77)')
    parser.add_argument('--table', help='table description (default: config/table.yaml)')
    parser.add_argument('-o', '--output',
                        help=f'calibration YAML to write (default: config/{DEFAULT_OUTPUT})')
    parser.add_argument('--debug-image', metavar='PNG',
                        help='also write the image with the fitted field drawn: corners, '
                             'outline, centre line and rod lines where the calibration puts '
                             'them (written also when the check refuses the calibration)')
    parser.add_argument('--force', action='store_true',
                        help="write the calibration even when it does not fit the table's "
                             'geometry in the image')


def parse_corner(text: str) -> tuple[float, float]:
    try:
        u, v = (float(part) for part in text.split(','))
    except ValueError:
        raise ValueError(f'a corner is U,V in pixels, got {text!r}') from None
    return u, v


def read_image(path: str):
    """The image at path, or the first frame of a video; None when neither can be read."""
    import cv2

    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is not None:
        return image
    capture = cv2.VideoCapture(path)
    try:
        ok, frame = capture.read()
    finally:
        capture.release()
    return frame if ok else None


def run(args: argparse.Namespace) -> int:
    import sys

    import cv2
    import numpy as np

    from foosball_core.calibration import Calibration, field_corners
    from foosball_core.table import config_dir, load_table
    from foosball_vision.calibration_check import check_calibration
    from foosball_vision.detector import (
        SYNTHETIC_EDGE_OFFSET_PX,
        FieldNotFoundError,
        detect_field_corners,
        refine_field_corners,
    )

    def fail(message: str) -> int:
        print(f'foosball calibrate: {message}', file=sys.stderr)
        return 2

    table = load_table(args.table)
    truth = None
    if args.synthetic:
        if args.image:
            return fail('give an image or --synthetic, not both')
        from foosball_sim.camera import SyntheticCamera, load_camera_config
        from foosball_sim.physics import TablePhysics

        camera = SyntheticCamera(table, load_camera_config(args.camera))
        image = camera.capture(TablePhysics(table))
        truth = camera.calibration
        source = 'a synthetic camera frame'
        edge_offset = SYNTHETIC_EDGE_OFFSET_PX if args.edge_offset is None else args.edge_offset
    else:
        if not args.image:
            return fail('give an image of the table (or --synthetic)')
        image = read_image(args.image)
        if image is None:
            return fail(f'cannot read an image from {args.image}')
        source = args.image
        edge_offset = args.edge_offset or 0.0
    height, width = image.shape[:2]

    try:
        if args.corners:
            corners = np.array([parse_corner(text) for text in args.corners])
            if args.refine:
                corners = refine_field_corners(image, corners, edge_offset)
            method = 'given corners' + (', refined' if args.refine else '')
        else:
            corners = detect_field_corners(image, edge_offset_px=edge_offset)
            method = 'detected corners'
        field_size = (table.field.length, table.field.width)
        calibration = Calibration.from_correspondences(
            field_corners(table), corners, width, height, field_size)
    except FieldNotFoundError as error:
        return fail(f'{error}; give the corners with --corners U,V U,V U,V U,V')
    except ValueError as error:
        return fail(str(error))

    check = check_calibration(image, calibration, table)
    if args.debug_image:
        cv2.imwrite(args.debug_image, draw_fitted_field(image, calibration, table, corners))
    print(f'check: {check.summary()}')
    if not check.ok:
        text = '; '.join(check.problems)
        if not args.force:
            hint = ('give the corners with --corners U,V U,V U,V U,V (bottom-left, '
                    'bottom-right, top-right, top-left of the field)' if not args.corners
                    else 'check the order and values of --corners')
            return fail(f'the {method} do not fit the table: {text}. Nothing written; {hint}, '
                        'or --force to write it anyway')
        print(f'warning: the {method} do not fit the table ({text}); written anyway (--force)')

    output = Path(args.output) if args.output else config_dir() / DEFAULT_OUTPUT
    header = (f'Camera-to-table calibration computed by `foosball calibrate` from {source}\n'
              f'({method}, {width} x {height}). Format: docs/camera.md. homography maps\n'
              'table-frame metres (x, y, 1) to w * (u, v, 1); field_corners_px lists the\n'
              'field corners (0,0), (L,0), (L,W), (0,W).')
    calibration.save_yaml(output, header=header)
    labels = ('(0, 0)', '(L, 0)', '(L, W)', '(0, W)')
    for label, (u, v) in zip(labels, corners, strict=True):
        print(f'corner {label:>7}: u {u:8.2f}  v {v:8.2f}')
    scale = np.sqrt(abs(np.linalg.det(calibration.homography[:2, :2])))
    print(f'{method}; {scale:.1f} px/m at the origin ({1000 / scale:.2f} mm per pixel)')
    if truth is not None:
        xs, ys = np.meshgrid(np.linspace(0, field_size[0], 25), np.linspace(0, field_size[1], 15))
        points = np.stack((xs.ravel(), ys.ravel()), axis=1)
        error = np.linalg.norm(calibration.pixel_to_table(truth.table_to_pixel(points)) - points,
                               axis=1)
        print(f"against the synthetic camera's own calibration: max {error.max() * 1000:.3f} "
              f'mm, mean {error.mean() * 1000:.3f} mm over the field')
    print(f'wrote {output}')
    return 0


def draw_fitted_field(image, calibration, table, corners):
    """The image with the field as the calibration sees it: the corners found, the outline,
    the centre line and the rod lines (magenta), to be compared with the picture."""
    import cv2
    import numpy as np

    drawing = image.copy()
    length, width = table.field.length, table.field.width

    def line(points, colour) -> None:
        pixels = np.rint(calibration.table_to_pixel(np.asarray(points, float)) * 16)
        cv2.polylines(drawing, [pixels.astype(np.int32)], False, colour, 1, cv2.LINE_AA, 4)

    line([(0, 0), (length, 0), (length, width), (0, width), (0, 0)], (255, 0, 255))
    line([(length / 2, 0), (length / 2, width)], (255, 0, 255))
    for rod_x in sorted({float(x) for x in np.asarray(table.rod_x_table).ravel()}):
        line([(rod_x, 0), (rod_x, width)], (255, 0, 255))
    for u, v in np.asarray(corners, float):
        cv2.circle(drawing, (round(u * 16), round(v * 16)), 6 * 16, (0, 255, 255), 1,
                   cv2.LINE_AA, 4)
    return drawing
