"""A camera's calibration: the homography from table metres to image pixels, and its file.

The tracker on the real table and the simulator's synthetic camera share this type, so it
lives in core with numpy alone (no OpenCV): the homography through point pairs is the
normalised direct linear transform. docs/camera.md describes the YAML file.

A real lens bends straight lines: with a LensDistortion (OpenCV's plumb_bob model, from a
checkerboard: `foosball calibrate --intrinsics`, saved as a ROS camera_info YAML), the
homography maps table metres to the pixels of the ideal (undistorted) image, and the lens maps
those to the real image's pixels; table_to_pixel and pixel_to_table go all the way.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from foosball_core.config import load_yaml_mapping
from foosball_core.table import TABLE_FRAME, Table

CALIBRATION_FILE = 'camera_calibration.yaml'
_CORNER_TOLERANCE_PX = 0.5  # homography and listed field corners must agree this well


def field_corners(table: Table) -> np.ndarray:
    """(4, 2) table-frame field corners in calibration order: (0,0), (L,0), (L,W), (0,W)."""
    return rectangle_corners(table.field.length, table.field.width)


def rectangle_corners(length: float, width: float) -> np.ndarray:
    return np.array([(0.0, 0.0), (length, 0.0), (length, width), (0.0, width)])


def apply_homography(matrix: np.ndarray, points: Any) -> np.ndarray:
    """Map (..., 2) points through a 3x3 homography; the result has the input's shape."""
    array = np.asarray(points, dtype=float)
    if array.ndim == 0 or array.shape[-1] != 2:
        raise ValueError(f'expected points of shape (2,) or (N, 2), got {array.shape}')
    flat = array.reshape(-1, 2)
    mapped = flat @ matrix[:2, :2].T + matrix[:2, 2]
    mapped /= (flat @ matrix[2, :2] + matrix[2, 2])[:, None]
    return mapped.reshape(array.shape)


UNDISTORT_ITERATIONS = 20  # fixed-point steps of the inverse lens model (OpenCV uses 5)


@dataclass(frozen=True, eq=False)
class LensDistortion:
    """A lens: camera matrix K (fx, fy, cx, cy in pixels) and the plumb_bob coefficients
    (k1, k2, p1, p2, k3) relating ideal pinhole pixels to the real image's pixels."""

    camera_matrix: np.ndarray
    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        matrix = np.array(self.camera_matrix, dtype=float)
        if matrix.shape != (3, 3) or not np.isfinite(matrix).all() or matrix[0, 0] <= 0 \
                or matrix[1, 1] <= 0:
            raise ValueError('camera_matrix must be a finite 3x3 matrix with fx, fy > 0')
        matrix.setflags(write=False)
        coefficients = [float(c) for c in np.asarray(self.coefficients, float).ravel()]
        if len(coefficients) not in (4, 5) or not np.isfinite(coefficients).all():
            raise ValueError('distortion coefficients must be 4 or 5 finite numbers '
                             f'(k1, k2, p1, p2[, k3]), got {self.coefficients!r}')
        object.__setattr__(self, 'camera_matrix', matrix)
        coefficients += [0.0] * (5 - len(coefficients))
        object.__setattr__(self, 'coefficients', tuple(coefficients))

    def _normalised(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.camera_matrix
        y = (pixels[:, 1] - k[1, 2]) / k[1, 1]
        x = (pixels[:, 0] - k[0, 2] - k[0, 1] * y) / k[0, 0]
        return x, y

    def _pixels(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        k = self.camera_matrix
        return np.stack((k[0, 0] * x + k[0, 1] * y + k[0, 2], k[1, 1] * y + k[1, 2]), axis=-1)

    def distort(self, pixels: Any) -> np.ndarray:
        """Real-image pixels of ideal (undistorted) pixels; (2,) or (N, 2), same shape."""
        array = np.asarray(pixels, dtype=float)
        x, y = self._normalised(array.reshape(-1, 2))
        k1, k2, p1, p2, k3 = self.coefficients
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return self._pixels(xd, yd).reshape(array.shape)

    def undistort(self, pixels: Any) -> np.ndarray:
        """Ideal pixels of real-image pixels (the inverse of distort, by iteration)."""
        array = np.asarray(pixels, dtype=float)
        xd, yd = self._normalised(array.reshape(-1, 2))
        k1, k2, p1, p2, k3 = self.coefficients
        x, y = xd.copy(), yd.copy()
        for _ in range(UNDISTORT_ITERATIONS):
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            x, y = ((xd - 2 * p1 * x * y - p2 * (r2 + 2 * x * x)) / radial,
                    (yd - p1 * (r2 + 2 * y * y) - 2 * p2 * x * y) / radial)
        return self._pixels(x, y).reshape(array.shape)

    def distort_point(self, u: float, v: float) -> tuple[float, float]:
        """distort for one pixel, in plain floats (the tracker's per-frame path)."""
        (fx, skew, cx), (_, fy, cy) = self._k
        y = (v - cy) / fy
        x = (u - cx - skew * y) / fx
        k1, k2, p1, p2, k3 = self.coefficients
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return fx * xd + skew * yd + cx, fy * yd + cy

    def undistort_point(self, u: float, v: float) -> tuple[float, float]:
        """undistort for one pixel, in plain floats."""
        (fx, skew, cx), (_, fy, cy) = self._k
        yd = (v - cy) / fy
        xd = (u - cx - skew * yd) / fx
        k1, k2, p1, p2, k3 = self.coefficients
        x, y = xd, yd
        for _ in range(UNDISTORT_ITERATIONS):
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            x, y = ((xd - 2 * p1 * x * y - p2 * (r2 + 2 * x * x)) / radial,
                    (yd - p1 * (r2 + 2 * y * y) - 2 * p2 * x * y) / radial)
        return fx * x + skew * y + cx, fy * y + cy

    @cached_property
    def _k(self) -> list[list[float]]:
        return self.camera_matrix[:2].tolist()

    def scaled(self, sx: float, sy: float) -> LensDistortion:
        """The same lens on an image scaled by (sx, sy)."""
        return LensDistortion(np.diag((sx, sy, 1.0)) @ self.camera_matrix, self.coefficients)

    # --- ROS camera_info YAML (camera_calibration_parsers' format) --------------------------

    def camera_info(self, width: int, height: int, name: str = 'camera') -> dict[str, Any]:
        """The camera_info YAML mapping of this lens for images of width x height."""
        k = self.camera_matrix
        projection = np.hstack((k, np.zeros((3, 1))))
        return {
            'image_width': int(width), 'image_height': int(height), 'camera_name': name,
            'camera_matrix': {'rows': 3, 'cols': 3, 'data': k.ravel().tolist()},
            'distortion_model': 'plumb_bob',
            'distortion_coefficients': {'rows': 1, 'cols': 5, 'data': list(self.coefficients)},
            'rectification_matrix': {'rows': 3, 'cols': 3,
                                     'data': np.eye(3).ravel().tolist()},
            'projection_matrix': {'rows': 3, 'cols': 4, 'data': projection.ravel().tolist()},
        }

    @classmethod
    def from_camera_info(cls, data: Mapping[str, Any]) -> tuple[LensDistortion, int, int]:
        """The lens and image size of a camera_info YAML mapping."""
        model = data.get('distortion_model', 'plumb_bob')
        if model not in ('plumb_bob', 'rational_polynomial'):
            raise ValueError(f'distortion_model {model!r} is not supported (plumb_bob)')
        matrix = np.asarray(data['camera_matrix']['data'], dtype=float).reshape(3, 3)
        coefficients = list(data['distortion_coefficients']['data'])[:5]
        return cls(matrix, coefficients), int(data['image_width']), int(data['image_height'])


def load_camera_info(path: str | Path) -> tuple[LensDistortion, int, int]:
    """A ROS camera_info YAML file: the lens and the image size it was calibrated at."""
    path = Path(path)
    data = load_yaml_mapping(path)
    try:
        return LensDistortion.from_camera_info(data)
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f'{path}: malformed camera_info: {error!r}') from error


def save_camera_info(path: str | Path, lens: LensDistortion, width: int, height: int,
                     name: str = 'camera', header: str | None = None) -> Path:
    path = Path(path)
    text = yaml.safe_dump(lens.camera_info(width, height, name), sort_keys=False,
                          default_flow_style=None)
    if header:
        text = ''.join(f'# {line}'.rstrip() + '\n' for line in header.splitlines()) + text
    path.write_text(text)
    return path


@dataclass(frozen=True, eq=False)
class Calibration:
    """A camera's table-to-image mapping: a homography from table metres to pixels.

    homography @ (x, y, 1) = w * (u, v, 1), normalised so that homography[2, 2] == 1. Pixel
    coordinates follow OpenCV (u right, v down, integers at pixel centres). field_size
    (length, width in metres) is known when the calibration describes the whole field; it
    gives the field corners' pixels that the YAML file lists for people and tools.
    """

    homography: np.ndarray
    width: int
    height: int
    field_size: tuple[float, float] | None = None
    lens: LensDistortion | None = None  # None: an ideal lens (the homography is the camera)

    def __post_init__(self) -> None:
        matrix = np.array(self.homography, dtype=float)
        if matrix.shape != (3, 3) or not np.isfinite(matrix).all():
            raise ValueError(f'homography must be a finite 3x3 matrix, got shape {matrix.shape}')
        if abs(matrix[2, 2]) < 1e-12 or abs(np.linalg.det(matrix / matrix[2, 2])) < 1e-12:
            raise ValueError(
                'homography is degenerate (not invertible or maps the table origin to infinity)'
            )
        matrix /= matrix[2, 2]
        matrix.setflags(write=False)
        object.__setattr__(self, 'homography', matrix)
        if (
            int(self.width) != self.width
            or int(self.height) != self.height
            or self.width <= 0
            or self.height <= 0
        ):
            raise ValueError(
                f'image size must be positive integers, got {self.width} x {self.height}'
            )
        object.__setattr__(self, 'width', int(self.width))
        object.__setattr__(self, 'height', int(self.height))
        if self.field_size is not None:
            length, width = (float(v) for v in self.field_size)
            if not (length > 0 and width > 0):
                raise ValueError(f'field_size must be positive, got {self.field_size!r}')
            object.__setattr__(self, 'field_size', (length, width))

    @cached_property
    def _inverse(self) -> np.ndarray:
        inverse = np.linalg.inv(self.homography)
        inverse /= inverse[2, 2]
        inverse.setflags(write=False)
        return inverse

    def table_to_pixel(self, points: Any) -> np.ndarray:
        """Pixels (u, v) of table-frame points (x, y) in metres; (2,) or (N, 2), same shape."""
        pixels = apply_homography(self.homography, points)
        return pixels if self.lens is None else self.lens.distort(pixels)

    def pixel_to_table(self, pixels: Any) -> np.ndarray:
        """Table-frame points (x, y) in metres of pixels (u, v); (2,) or (N, 2), same shape."""
        if self.lens is not None:
            pixels = self.lens.undistort(pixels)
        return apply_homography(self._inverse, pixels)

    @property
    def field_corners_px(self) -> np.ndarray:
        """(4, 2) pixels of the field corners (0,0), (L,0), (L,W), (0,W)."""
        if self.field_size is None:
            raise ValueError('calibration has no field_size, so no field corners')
        return self.table_to_pixel(rectangle_corners(*self.field_size))

    # --- construction and files -----------------------------------------------------------

    @classmethod
    def from_correspondences(
        cls,
        table_points: Any,
        pixel_points: Any,
        width: int,
        height: int,
        field_size: tuple[float, float] | None = None,
        lens: LensDistortion | None = None,
    ) -> Calibration:
        """The homography through four (or, least squares, more) table/pixel point pairs,
        e.g. the field corners picked in an image (real-image pixels: with a lens, they are
        undistorted first)."""
        src = np.asarray(table_points, dtype=np.float64).reshape(-1, 2)
        dst = np.asarray(pixel_points, dtype=np.float64).reshape(-1, 2)
        if len(src) < 4 or src.shape != dst.shape:
            raise ValueError(
                f'need at least four matching point pairs, got {len(src)} table '
                f'and {len(dst)} pixel points'
            )
        if lens is not None:
            dst = lens.undistort(dst)
        return cls(find_homography(src, dst), width, height, field_size, lens)

    def to_dict(self) -> dict[str, Any]:
        """The YAML layout: frame, image size, homography and (with field_size) field corners."""
        data: dict[str, Any] = {
            'frame': TABLE_FRAME,
            'image_width': self.width,
            'image_height': self.height,
            'homography': self.homography.tolist(),
        }
        if self.field_size is not None:
            data['field_size'] = list(self.field_size)
            data['field_corners_px'] = self.field_corners_px.tolist()
        if self.lens is not None:
            data['lens'] = {'camera_matrix': self.lens.camera_matrix.tolist(),
                            'distortion_coefficients': list(self.lens.coefficients)}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Calibration:
        """Inverse of to_dict. The homography may be left out when field_size and
        field_corners_px are given; when both are there they must agree."""
        frame = data.get('frame', TABLE_FRAME)
        if frame != TABLE_FRAME:
            raise ValueError(f'calibration frame must be {TABLE_FRAME!r}, got {frame!r}')
        width, height = data['image_width'], data['image_height']
        field_size = data.get('field_size')
        corners = data.get('field_corners_px')
        if field_size is not None:
            field_size = tuple(float(v) for v in field_size)
            if len(field_size) != 2:
                raise ValueError(f'field_size must be [length, width], got {field_size!r}')
        if corners is not None:
            corners = np.asarray(corners, dtype=float)
            if corners.shape != (4, 2):
                raise ValueError(f'field_corners_px must be 4 x 2, got {corners.shape}')
        lens = None
        if data.get('lens') is not None:
            lens = LensDistortion(np.asarray(data['lens']['camera_matrix'], dtype=float),
                                  data['lens']['distortion_coefficients'])
        if 'homography' in data:
            calibration = cls(
                np.asarray(data['homography'], dtype=float), width, height, field_size, lens
            )
        elif corners is not None and field_size is not None:
            return cls.from_correspondences(
                rectangle_corners(*field_size), corners, width, height, field_size, lens
            )
        else:
            raise ValueError('calibration needs a homography, or field_size and field_corners_px')
        if corners is not None and field_size is not None:
            error = np.abs(calibration.field_corners_px - corners).max()
            if error > _CORNER_TOLERANCE_PX:
                raise ValueError(
                    f'field_corners_px disagree with the homography by {error:.2f} px'
                )
        return calibration

    def save_yaml(self, path: str | Path, header: str | None = None) -> Path:
        """Write the calibration as YAML (see docs/camera.md), optionally under a comment."""
        path = Path(path)
        text = yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)
        if header:
            text = ''.join(f'# {line}'.rstrip() + '\n' for line in header.splitlines()) + text
        path.write_text(text)
        return path

    @classmethod
    def load_yaml(cls, path: str | Path) -> Calibration:
        path = Path(path)
        data = load_yaml_mapping(path)
        try:
            return cls.from_dict(data)
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f'{path}: malformed camera calibration: {error!r}') from error


def _normalising_transform(points: np.ndarray) -> np.ndarray:
    """The similarity moving points to their centroid, mean distance sqrt(2) (Hartley)."""
    centre = points.mean(axis=0)
    spread = np.sqrt(((points - centre) ** 2).sum(axis=1)).mean()
    scale = np.sqrt(2.0) / spread if spread > 0 else 1.0
    return np.array([[scale, 0.0, -scale * centre[0]],
                     [0.0, scale, -scale * centre[1]],
                     [0.0, 0.0, 1.0]])


def find_homography(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The 3x3 homography mapping (N, 2) source points onto target points (N >= 4; exact for
    four, least squares in the normalised algebraic error for more)."""
    source = np.asarray(source, dtype=np.float64).reshape(-1, 2)
    target = np.asarray(target, dtype=np.float64).reshape(-1, 2)
    from_norm, to_norm = _normalising_transform(source), _normalising_transform(target)
    ones = np.ones((len(source), 1))
    src = np.hstack([source, ones]) @ from_norm.T
    dst = np.hstack([target, ones]) @ to_norm.T
    rows = []
    for (x, y, w), (u, v, t) in zip(src, dst, strict=True):
        rows.append([0, 0, 0, -t * x, -t * y, -t * w, v * x, v * y, v * w])
        rows.append([t * x, t * y, t * w, 0, 0, 0, -u * x, -u * y, -u * w])
    _, singular, vh = np.linalg.svd(np.asarray(rows))
    if len(singular) < 8 or singular[7] < 1e-12 * singular[0]:
        raise ValueError('no homography through these points (are three collinear?)')
    normalised = vh[-1].reshape(3, 3)
    matrix = np.linalg.inv(to_norm) @ normalised @ from_norm
    if abs(matrix[2, 2]) < 1e-12:
        raise ValueError('no homography through these points (are three collinear?)')
    return matrix / matrix[2, 2]
