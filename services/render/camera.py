"""A camera that follows the subject: it looks at the smoothed pelvis position from the
subject's right side (a sagittal view, walking to the right of the image), turning with the
smoothed heading, so gait reads the same whichever way the subject walks."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from services.body import rotations as rot
from services.render.result import RenderInput

YFOV_DEG = 40.0
DISTANCE_PER_HEIGHT = 2.5  # camera distance in subject heights: the body fills ~55 % of the view
ELEVATION_DEG = 12.0
AZIMUTH_FROM_HEADING_DEG = -62.0  # the subject's right, a little in front
TARGET_HEIGHT_FRAC = 0.5  # aim at half the standing height
POSITION_SMOOTH_S = 0.5  # Gaussian σ of the followed pelvis path
HEADING_SMOOTH_S = 1.5  # and of the heading the camera turns with


@dataclass(frozen=True)
class CameraPath:
    """Per video frame: eye (K, 3) and target (K, 3), world m."""

    eye: np.ndarray
    target: np.ndarray
    yfov: float = math.radians(YFOV_DEG)

    def pose(self, k: int) -> np.ndarray:
        """Camera-to-world transform of frame k (pyrender: the camera looks along its −z)."""
        back = self.eye[k] - self.target[k]
        back = back / np.linalg.norm(back)
        right = np.cross([0.0, 0.0, 1.0], back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, back, self.eye[k]
        return m


def follow_camera(inp: RenderInput, idx: np.ndarray) -> CameraPath:
    """The camera path for the result frames `idx` (smoothed over the whole session)."""
    sigma = max(POSITION_SMOOTH_S * inp.fps, 1e-3)
    root = inp.joint_pos[:, 0]
    xy = gaussian_filter1d(root[:, :2], sigma, axis=0, mode="nearest")
    heading = np.unwrap(rot.heading_angle(inp.joint_quat[:, 0]))
    heading = gaussian_filter1d(heading, max(HEADING_SMOOTH_S * inp.fps, 1e-3), mode="nearest")
    az = heading[idx] + math.radians(AZIMUTH_FROM_HEADING_DEG)
    el = math.radians(ELEVATION_DEG)
    dist = DISTANCE_PER_HEIGHT * inp.height_m
    target = np.column_stack([xy[idx], np.full(len(idx), TARGET_HEIGHT_FRAC * inp.height_m)])
    offset = dist * np.column_stack([math.cos(el) * np.cos(az), math.cos(el) * np.sin(az),
                                     np.full(len(idx), math.sin(el))])
    return CameraPath(eye=target + offset, target=target)
