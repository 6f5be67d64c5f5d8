"""Calibrate the camera to the table: the homography from table metres to image pixels,
through the four corners of the field, written as YAML (the format of
foosball_core.calibration.Calibration, docs/camera.md).

The corners are found automatically (foosball_vision.field_detection: the felt is the dominant
colour around the image centre, whatever its colour; its quadrilateral, each edge refined to a
fraction of a pixel on the felt/wall step, the table's direction settled by its rods; the home
end is the left or bottom end of the picture unless --home-end says otherwise), or given
on the command line in calibration order: the field corners (0, 0), (L, 0), (L, W), (0, W)
of the table frame, i.e. with the home goal on the left of the image, bottom-left,
bottom-right, top-right, top-left.

  foosball calibrate frame.png -o config/real_camera_calibration.yaml
  foosball calibrate frame.png --corners 31,350 610,347 607,14 35,12 -o my_calibration.yaml
  foosball calibrate --synthetic -o /tmp/synthetic_calibration.yaml

Every calibration is checked against the table's geometry before it is written
(foosball_vision.calibration_check), in the table frame: the picture warped through the
calibration, the corner order (not mirrored), the field's size, and the rods as straight
not-felt lines where the calibration (with the rods' height above the felt) puts them, whose
distance in mm is the reprojection error. A result that does not fit is refused (exit 2) with
what was found; `--force` writes it anyway.

A real lens bends the field's edges: `--intrinsics` computes the camera matrix and the lens
distortion from checkerboard pictures (OpenCV's calibrateCamera, plumb_bob model) and writes
them as a ROS camera_info YAML; `--camera-info FILE` then makes the field calibration on the
undistorted picture and stores the lens in it, so that the tracker undistorts what it finds.

  foosball calibrate --intrinsics board*.png --board 9x6 --square 0.025 -o camera_info.yaml
  foosball calibrate frame.png --camera-info camera_info.yaml -o real_camera_calibration.yaml

Without a checkerboard, `--lens plumb-line` estimates the lens from the picture itself
(foosball_vision.plumb_line): the felt edges, the rods and the centre line are straight, so
k1 (and k2 where the picture determines it) of the radial model are fitted to make them so,
with the principal point at the image centre and the focal length the image diagonal. It
prints k1, k2 and how far the features' points lie off straight lines before and after (px
rms), finds (or takes) the corners in the undistorted picture and stores the lens in the
calibration as --camera-info does (a lens that straightens them by under 20 % is not stored: no
measurable distortion).

  foosball calibrate frame.png --lens plumb-line -o real_camera_calibration.yaml

`--ball CLIP` learns the ball's colour instead (foosball_vision.ball_colour): from a clip
of the ball rolling on the table (a video or a directory of frames; or one frame and
`--click U,V` on the ball) it fits the ball's HSV band and the felt's, prints the share of
the ball's, felt's, lines' and players' pixels inside the ball's band, warns where the felt
or players overlap, and writes a vision config (default config/real_vision.yaml).

  foosball calibrate --ball clip.mp4 -o config/my_vision.yaml

The image may also be a video file or a directory of frames of a fixed camera: the automatic
corners are then found on `--frames` frames spread over it (15 by default), and each corner is
the median over the frames whose corners the check accepts (a player's arm, the ball or a
leak of the felt region spoils a corner of a single frame, not the same one in every frame).

  foosball calibrate clip.mp4 -o config/real_camera_calibration.yaml

`--synthetic` renders a frame
of the simulator's camera (config/camera.yaml) instead, as a check of the detection: it
prints how far the result is from the synthetic camera's own calibration.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_OUTPUT = 'real_camera_calibration.yaml'  # in config/
DEFAULT_FRAMES = 15  # of a clip (docs/vision.md: Leonhart medians of 15 frames, held out too)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('image', nargs='?',
                        help='image of the table, or a video or a directory of frames of a '
                             'fixed camera (see --frames)')
    parser.add_argument('--frames', type=int, default=DEFAULT_FRAMES, metavar='N',
                        help='a video or a directory: the automatic corners found on N frames '
                             'spread over it, each corner the median of the frames whose '
                             'corners the check accepts (players, the ball and leaks spoil '
                             f'single frames; default {DEFAULT_FRAMES}; --corners, --lens and '
                             '--camera-info take the first frame)')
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
    parser.add_argument('--camera-info', metavar='YAML',
                        help='the lens (camera_info YAML from --intrinsics): the field is found '
                             'in the undistorted picture and the lens stored in the calibration')
    parser.add_argument('--lens', choices=('none', 'plumb-line'), default='none',
                        help="the lens without a checkerboard: 'plumb-line' fits the radial "
                             "distortion that makes the field's edges, rods and centre line "
                             'straight in this picture and stores it in the calibration '
                             "(default 'none': an ideal lens, or --camera-info)")
    parser.add_argument('--home-end', choices=('left', 'right', 'top', 'bottom'),
                        help='automatic corners: the end of the picture the home goal '
                             '(table x = 0) is at (default: left when the table lies across '
                             'the picture, bottom when it runs up it)')
    parser.add_argument('--intrinsics', nargs='+', metavar='IMAGE',
                        help='instead: compute the lens from checkerboard pictures and write '
                             'a camera_info YAML (default output config/camera_info.yaml)')
    parser.add_argument('--board', default='9x6', metavar='COLSxROWS',
                        help="the checkerboard's inner corners (default 9x6)")
    parser.add_argument('--square', type=float, default=0.025, metavar='M',
                        help="the checkerboard's square size in metres (default 0.025)")
    parser.add_argument('--ball', metavar='CLIP',
                        help="instead: learn the ball's colour from CLIP (a video, or a "
                             'directory of frames, of the ball rolling on the table: found as '
                             'the moving compact blob against the still table), say how well '
                             'it separates from the felt, lines and players, and write a '
                             'vision config (default output config/real_vision.yaml)')
    parser.add_argument('--calibration', metavar='YAML',
                        help="with --ball: the camera's calibration (foosball calibrate's "
                             'output): the moving ball is looked for on the field only, at '
                             'about the size the calibration gives it (the people around a '
                             'table move too)')
    parser.add_argument('--click', metavar='U,V',
                        help="with --ball: the ball's pixel in the clip's first frame, instead "
                             'of finding the moving ball (a still ball, or a single picture)')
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


def read_frames(path: str, count: int) -> list:
    """The image at path (one frame), the first frame of a video where count is 1, or up to
    `count` frames spread evenly over a video or a directory of frames
    (foosball_vision.ball_colour.read_clip); [] when none can be read."""
    import cv2

    from foosball_vision.ball_colour import ClipError, read_clip

    if Path(path).is_file() and (count == 1 or cv2.haveImageReader(path)):
        # a picture, or a video's first frame
        image = read_image(path)
        return [image] if image is not None else []
    try:
        return read_clip(path, max_frames=count)
    except (ClipError, OSError):
        return []


def run(args: argparse.Namespace) -> int:
    import sys
    from dataclasses import replace

    import cv2
    import numpy as np

    from foosball_core.calibration import Calibration, field_corners
    from foosball_core.table import config_dir, load_table
    from foosball_vision.calibration_check import check_calibration
    from foosball_vision.field_corners import (
        SYNTHETIC_EDGE_OFFSET_PX,
        FieldNotFoundError,
        refine_field_corners,
    )
    from foosball_vision.field_detection import FieldNotFoundError as FeltNotFoundError
    from foosball_vision.field_detection import detect_field_corners, detect_field_over_frames

    def fail(message: str) -> int:
        print(f'foosball calibrate: {message}', file=sys.stderr)
        return 2

    if args.ball:
        return run_ball(args, fail)
    if args.click or args.calibration:
        return fail(f"{'--click' if args.click else '--calibration'} goes with --ball CLIP")
    if args.intrinsics:
        return run_intrinsics(args, fail)
    table = load_table(args.table)
    truth = None
    if args.synthetic:
        if args.image:
            return fail('give an image or --synthetic, not both')
        from foosball_sim.camera import SyntheticCamera, load_camera_config
        from foosball_sim.physics import TablePhysics

        camera = SyntheticCamera(table, load_camera_config(args.camera))
        image = camera.capture(TablePhysics(table))
        frames = [image]
        truth = camera.calibration
        source = 'a synthetic camera frame'
        edge_offset = SYNTHETIC_EDGE_OFFSET_PX if args.edge_offset is None else args.edge_offset
    else:
        if not args.image:
            return fail('give an image of the table (or --synthetic)')
        if args.frames < 1:
            return fail(f'--frames must be at least 1, got {args.frames}')
        one = bool(args.corners or args.camera_info or args.lens != 'none')  # the first frame
        frames = read_frames(args.image, 1 if one else args.frames)
        if not frames:
            return fail(f'cannot read an image from {args.image}')
        image = frames[0]
        source = args.image
        edge_offset = args.edge_offset or 0.0
    height, width = image.shape[:2]
    lens = None
    if args.lens == 'plumb-line':
        if args.camera_info:
            return fail('give --camera-info FILE or --lens plumb-line, not both')
        try:
            lens = estimate_plumb_line_lens(image, table, args, edge_offset)
        except (FieldNotFoundError, FeltNotFoundError) as error:
            return fail(f'{error}; give the corners with --corners U,V U,V U,V U,V')
        except ValueError as error:
            return fail(f'--lens plumb-line: {error}')
        if lens is not None:
            original = image
            k = lens.camera_matrix
            image = cv2.undistort(original, k, np.array(lens.coefficients), None, k)
    if args.camera_info:
        from foosball_core.calibration import load_camera_info

        try:
            lens, info_width, info_height = load_camera_info(args.camera_info)
        except (OSError, ValueError) as error:
            return fail(str(error))
        if (info_width, info_height) != (width, height):
            lens = lens.scaled(width / info_width, height / info_height)
        original = image
        k = lens.camera_matrix
        image = cv2.undistort(original, k, np.array(lens.coefficients), None, k)
    detection = None  # detect_field_corners' on a single picture, with its own check
    try:
        if args.corners:
            corners = np.array([parse_corner(text) for text in args.corners])
            if lens is not None:  # given in the picture as it is: to the undistorted one
                corners = lens.undistort(corners)
            if args.refine:
                corners = refine_field_corners(image, corners, edge_offset)
            method = 'given corners' + (', refined' if args.refine else '')
        elif len(frames) > 1 and lens is None:  # a fixed camera: the median over frames
            over = detect_field_over_frames(frames, table, args.home_end,
                                            edge_offset_px=edge_offset)
            corners, image = over.corners, frames[over.frame_index]
            print(f'frames: {over.accepted} of {over.tried} accepted by the check; each corner '
                  f'their median (spread {over.spread_px:.1f} px)')
            method = f'detected corners, median of {over.accepted} frames'
        else:  # found in the picture as it is (undistorted inside, through the lens)
            detection = detect_field_corners(original if lens is not None else image, table,
                                             args.home_end, lens=lens,
                                             edge_offset_px=edge_offset)
            corners = detection.corners
            method = 'detected corners' + ('' if detection.felt_model == 'colour' else
                                           f' (felt model: {detection.felt_model})')
        field_size = (table.field.length, table.field.width)
        calibration = Calibration.from_correspondences(
            field_corners(table), corners, width, height, field_size)
    except (FieldNotFoundError, FeltNotFoundError) as error:
        return fail(f'{error}; give the corners with --corners U,V U,V U,V U,V')
    except ValueError as error:
        return fail(str(error))

    if detection is not None and lens is None:  # checked on this picture, these corners
        check = detection.check
    else:
        check = check_calibration(image, calibration, table)  # the ideal picture and pixels
        if detection is not None:  # what its own check adds (a second model's field refused)
            added = tuple(p for p in detection.check.problems if p not in check.problems)
            check = replace(check, problems=(*check.problems, *added))
    if lens is not None:
        calibration = Calibration(calibration.homography, width, height, field_size, lens)
        image, corners = original, lens.distort(corners)
    if args.debug_image:
        cv2.imwrite(args.debug_image, draw_fitted_field(image, calibration, table, corners))
    print(f'check: {check.summary()}')
    if check.ok and not check.shift_decided:
        print('warning: the picture gives no camera pose (a tilted view whose focal length '
              'cannot be found, or a camera far off the table), so the check cannot tell '
              'this field from one shifted along the table by part of a rod pitch: compare '
              'the rod lines of --debug-image with the picture')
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


def estimate_plumb_line_lens(image, table, args: argparse.Namespace, edge_offset: float):
    """--lens plumb-line: the lens from the picture's straight features (the corners given,
    or detected in the picture as it is), printed with how straight they are before/after."""
    import numpy as np

    from foosball_vision.field_detection import detect_field_corners
    from foosball_vision.plumb_line import MIN_GAIN, estimate_lens

    if args.corners:
        corners = np.array([parse_corner(text) for text in args.corners])
    else:
        corners = detect_field_corners(image, table, args.home_end,
                                       edge_offset_px=edge_offset).corners
    estimate = estimate_lens(image, corners, table)
    print(f'lens (plumb-line): {estimate.summary()}')
    if estimate.at_bound:
        print(f'warning: the lens fit ran to its bound (k1 {estimate.k1:+.1f}): the straight '
              'features found do not determine the lens (too few, or not the field\'s edges '
              'and rods: see --debug-image); calibrated without a lens')
        return None
    if not estimate.significant:
        print('warning: the lens straightens the features by under '
              f'{MIN_GAIN:.0%}: no measurable distortion, calibrated without a lens')
        return None
    return estimate.lens


def run_ball(args: argparse.Namespace, fail) -> int:
    """--ball CLIP: the ball's colour band from a clip (foosball_vision.ball_colour), its
    separation from the felt, lines and players, and a vision config with the new bands."""
    import yaml

    from foosball_core.config import load_yaml_mapping
    from foosball_core.table import config_dir
    from foosball_vision.ball_colour import (
        ClipError,
        learn_ball_look,
        read_clip,
        report_lines,
        vision_config,
    )

    try:
        click = parse_corner(args.click) if args.click else None
    except ValueError:
        return fail(f'--click is U,V in pixels, got {args.click!r}')
    try:
        frames = read_clip(args.ball)
        field, radius = ball_search_area(args, frames[0].shape[1], frames[0].shape[0])
        look = learn_ball_look(frames, click, field=field, ball_radius_px=radius)
    except (ClipError, CalibrationFileError) as error:
        return fail(str(error))
    print(f'{args.ball}: {len(frames)} frames of {frames[0].shape[1]} x {frames[0].shape[0]}'
          + (f', ball clicked at {args.click} in the first frame' if click else ''))
    for line in report_lines(look):
        print(line)
    for warning in look.warnings:
        print(f'warning: {warning}')
    unsaturated = look.band.low[0] == 0 and look.band.high[0] == 180
    base = load_yaml_mapping(config_dir() / 'vision.yaml')
    if unsaturated:  # a white or grey ball: the white ball's shape settings (rod mask, ...)
        white = load_yaml_mapping(config_dir() / 'vision_white_ball.yaml')
        base['detector'] = {**(base.get('detector') or {}), **(white.get('detector') or {})}
    output = Path(args.output) if args.output else config_dir() / 'real_vision.yaml'
    header = (f'# Vision config written by `foosball calibrate --ball {args.ball}`: the ball '
              f'band from {look.ball_frames} frames\n# ({look.ball_pixels} ball pixels), the '
              'felt band from the still table. Inside the ball band: '
              + ', '.join(f'{name} {look.inside[name]:.1%}' for name in look.inside)
              + '.\n# Other keys: config/vision.yaml'
              + (' and config/vision_white_ball.yaml' if unsaturated else '')
              + ' (docs/vision.md). Use: tracker_node -p vision_config:=THIS_FILE\n')
    body = yaml.safe_dump(vision_config(look, base), sort_keys=False, default_flow_style=None)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(header + body)
    print(f'wrote {output}')
    return 0


class CalibrationFileError(ValueError):
    """--calibration names no readable calibration."""


def ball_search_area(args: argparse.Namespace, width: int, height: int):
    """(field mask, ball radius in px) from --calibration, scaled to the clip's size; (None,
    None) without one."""
    if not args.calibration:
        return None, None
    from foosball_core.table import load_table
    from foosball_vision.tracking import BallTracker, load_calibration, scale_calibration

    try:
        calibration = scale_calibration(load_calibration(args.calibration), width, height)
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise CalibrationFileError(f'--calibration {args.calibration}: {error}') from None
    tracker = BallTracker(calibration, table=load_table(args.table))
    return tracker.field_mask(), tracker.ball_radius_px


def run_intrinsics(args: argparse.Namespace, fail) -> int:
    """--intrinsics: the lens from checkerboard pictures, written as camera_info YAML."""
    import cv2
    import numpy as np

    from foosball_core.calibration import LensDistortion, save_camera_info
    from foosball_core.table import config_dir

    try:
        cols, rows = (int(n) for n in args.board.lower().split('x'))
    except ValueError:
        return fail(f'--board is COLSxROWS of inner corners (e.g. 9x6), not {args.board!r}')
    if cols < 3 or rows < 3 or not args.square > 0:
        return fail('--board needs at least 3x3 inner corners and --square a positive size')
    board = np.zeros((rows * cols, 3), np.float32)
    board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * args.square
    object_points, image_points, size, used = [], [], None, []
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    for path in args.intrinsics:
        image = read_image(path)
        if image is None:
            print(f'skipped {path}: not an image')
            continue
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if size is not None and grey.shape[::-1] != size:
            print(f'skipped {path}: {grey.shape[1]} x {grey.shape[0]}, the others are '
                  f'{size[0]} x {size[1]}')
            continue
        found, corners = cv2.findChessboardCorners(grey, (cols, rows))
        if not found:
            print(f'skipped {path}: no {cols}x{rows} checkerboard found')
            continue
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
        size = grey.shape[::-1]
        object_points.append(board)
        image_points.append(corners)
        used.append(path)
    if len(used) < 3:
        return fail(f'the checkerboard was found in {len(used)} of {len(args.intrinsics)} '
                    'pictures; at least 3 (better 10 or more, tilted and in every part of '
                    'the image) are needed')
    rms, matrix, distortion, _, _ = cv2.calibrateCamera(object_points, image_points, size,
                                                        None, None)
    lens = LensDistortion(matrix, distortion.ravel()[:5])
    output = Path(args.output) if args.output else config_dir() / 'camera_info.yaml'
    save_camera_info(output, lens, size[0], size[1], header=(
        f'Camera intrinsics computed by `foosball calibrate --intrinsics` from {len(used)}\n'
        f'pictures of a {cols}x{rows} checkerboard ({args.square:g} m squares); RMS '
        f'reprojection error {rms:.3f} px.\nFormat: ROS camera_info YAML (plumb_bob).'))
    k1, k2, p1, p2, k3 = lens.coefficients
    print(f'checkerboard found in {len(used)} of {len(args.intrinsics)} pictures '
          f'({size[0]} x {size[1]})')
    print(f'fx {matrix[0, 0]:.1f}  fy {matrix[1, 1]:.1f}  cx {matrix[0, 2]:.1f}  '
          f'cy {matrix[1, 2]:.1f}  k1 {k1:.4f}  k2 {k2:.4f}  p1 {p1:.4f}  p2 {p2:.4f}  '
          f'k3 {k3:.4f}')
    print(f'RMS reprojection error {rms:.3f} px')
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
