"""Where the rods are in the picture: a camera pose from the calibration, and an occluder mask.

Plain numpy and OpenCV, no rclpy. The calibration's homography maps one plane (the ball-centre
plane, docs/vision.md) to the ideal pixels; it cannot place anything above that plane, such as
the rods (their axes `player.axis_height` above the felt). With the camera matrix K that the
calibration's lens carries, the homography decomposes into a pose, H ~ K [r1 r2 t]: r1 and r2
are the plane's axes in the camera frame, t its origin, and r3 = r1 x r2 its normal, so a
point h above the plane is seen at

    K [r1 r2 r3 t] (x, y, h, 1)  ~  H (x, y, 1) + (h / s) K r3

(s: the homography's scale, the sign of r3 chosen towards the camera). The rods are steel
cylinders along the table's y at their table x; each is drawn as the silhouette the camera
sees (the cylinder's width across the line of sight) through the lens, into a mask of
pixels where a rod covers whatever lies below it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from foosball_core.calibration import Calibration
from foosball_core.table import Table

_log = logging.getLogger(__name__)
NO_LENS_WARNING = (
    'rod mask off: the calibration has no lens (camera matrix) to place the rods in the '
    'picture with, so rods are not masked as occluders; add one with `foosball calibrate '
    '--camera-info FILE` (a checkerboard calibration) or estimate it from the field\'s '
    'straight edges with `foosball calibrate --lens plumb-line`')


@dataclass(frozen=True)
class PlanePose:
    """A camera's projection of points above a calibration's plane.

    `matrix` (3 x 4) maps (x, y, h, 1), h metres above the plane towards the camera, to ideal
    (undistorted) homogeneous pixels; at h = 0 it is the homography. `centre` is the camera's
    centre in the same frame (x, y, height above the plane). `orthogonality` is |r1 . r2| and
    `aspect` | |r1| / |r2| - 1 | before they were made orthonormal: both 0 for a homography
    that agrees with the camera matrix, larger when they disagree (a wrong lens, a
    calibration that does not describe a plane through that camera)."""

    matrix: np.ndarray
    centre: np.ndarray
    orthogonality: float
    aspect: float

    def project(self, points: np.ndarray, calibration: Calibration) -> np.ndarray:
        """(N, 2) real-image pixels (lens applied) of (N, 3) points (x, y, h above the plane)."""
        points = np.asarray(points, float).reshape(-1, 3)
        homogeneous = np.hstack((points, np.ones((len(points), 1)))) @ self.matrix.T
        pixels = homogeneous[:, :2] / homogeneous[:, 2:3]
        return pixels if calibration.lens is None else calibration.lens.distort(pixels)


def plane_pose(calibration: Calibration, camera_matrix: np.ndarray | None = None
               ) -> PlanePose | None:
    """The pose of the calibration's plane in front of the camera, from its homography and a
    camera matrix (default: the calibration's lens'); None without one (a homography alone
    does not say how far the camera is)."""
    if camera_matrix is None:
        if calibration.lens is None:
            return None
        camera_matrix = calibration.lens.camera_matrix
    k = np.asarray(camera_matrix, float)
    h = np.asarray(calibration.homography, float)
    a = np.linalg.solve(k, h)
    n1, n2 = np.linalg.norm(a[:, 0]), np.linalg.norm(a[:, 1])
    if not (n1 > 0 and n2 > 0):
        return None
    scale = 2.0 / (n1 + n2)
    if a[2, 2] < 0:  # the plane's origin (and the field) in front of the camera: depth > 0
        scale = -scale
    r1, r2, t = a[:, 0] * scale, a[:, 1] * scale, a[:, 2] * scale
    orthogonality = abs(float(r1 @ r2))
    aspect = abs(n1 / n2 - 1.0)
    # The nearest rotation to [r1 r2 r1 x r2] (polar decomposition).
    u, _, vt = np.linalg.svd(np.column_stack((r1, r2, np.cross(r1, r2))))
    rotation = u @ vt
    if np.linalg.det(rotation) < 0:
        rotation = u @ np.diag((1.0, 1.0, -1.0)) @ vt
    normal = rotation[:, 2]
    centre = -rotation.T @ t  # the camera centre in plane coordinates
    if centre[2] < 0:  # the normal pointing away from the camera: heights go the other way
        normal = -normal
        centre = centre * np.array((1.0, 1.0, -1.0))
    matrix = np.column_stack((h[:, 0], h[:, 1], (k @ normal) / scale, h[:, 2]))
    return PlanePose(matrix, centre, orthogonality, aspect)


def rod_silhouettes(table: Table, pose: PlanePose, calibration: Calibration,
                    rod_diameter: float, plane_height: float, samples: int = 33
                    ) -> list[np.ndarray]:
    """Per rod, the (2 * samples, 2) pixel outline of its silhouette across the table (a
    little beyond the field's sides): the cylinder's two edges seen from the camera centre,
    `plane_height` being the calibration plane's height above the felt."""
    height = table.player.axis_height - plane_height
    radius = rod_diameter / 2
    width = table.field.width
    ys = np.linspace(-0.1 * width, 1.1 * width, samples)
    outlines = []
    for x in np.sort(table.rod_x_table.ravel()):
        axis = np.column_stack((np.full(samples, x), ys, np.full(samples, height)))
        sight = axis - pose.centre
        across = np.cross(np.array((0.0, 1.0, 0.0)), sight)  # perpendicular to rod and sight
        across /= np.linalg.norm(across, axis=1, keepdims=True)
        near = pose.project(axis + radius * across, calibration)
        far = pose.project(axis - radius * across, calibration)
        outlines.append(np.vstack((near, far[::-1])))
    return outlines


def rod_mask(table: Table, calibration: Calibration, rod_diameter: float,
             plane_height: float, margin_px: float = 0.0,
             pose: PlanePose | None = None) -> np.ndarray | None:
    """uint8 mask of the calibration's image size, 255 where a rod covers what is below it,
    grown by `margin_px` all round; None, with a logged warning, when the calibration gives
    no pose (no lens)."""
    pose = pose if pose is not None else plane_pose(calibration)
    if pose is None:
        _log.warning(NO_LENS_WARNING)
        return None
    mask = np.zeros((calibration.height, calibration.width), np.uint8)
    polygons = [np.rint(outline * 16).astype(np.int32)
                for outline in rod_silhouettes(table, pose, calibration, rod_diameter,
                                               plane_height)
                if np.isfinite(outline).all()]
    cv2.fillPoly(mask, polygons, 255, cv2.LINE_8, 4)
    grow = math.ceil(margin_px)
    if grow > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1,) * 2)
        mask = cv2.dilate(mask, kernel)
    return mask
