"""The camera's own motion from one frame to the next, for tracking on a moving camera (the camera-motion
compensation of BoT-SORT, Aharon et al. 2022).

Per frame: the grey frame shrunk to at most `max_side` pixels, corners of the previous one
(`cv2.goodFeaturesToTrack`) followed into it by pyramidal Lucas-Kanade optical flow
(`cv2.calcOpticalFlowPyrLK`), and a partial affine model fitted to them by RANSAC
(`cv2.estimateAffinePartial2D`): rotation, uniform scale and translation, four degrees of freedom. That
model because an airborne camera looks at a far scene, whose motion from frame to frame is pan and tilt
(translation), roll (rotation) and zoom (scale); a homography's eight degrees of freedom overfit the few
corners a frame of mostly sky has, and an affine model's shear is no motion of a camera. A moving drone's
corners are a few outliers to it. A frame with too little texture to follow (sky only: fewer than
`min_points` corners followed, or fewer RANSAC inliers) gives no estimate, and the tracker then predicts
without compensation. The cost is measured in `benchmarks/tracking.md`.
"""

from __future__ import annotations

import cv2
import numpy as np


class CameraMotion:
    """Estimates, per frame, the warp of the previous frame's pixels onto this one's.

    Args:
        max_side: Longer side of the grey frame the motion is estimated on.
        max_corners: Corners followed per frame.
        min_points: Fewest corners followed, and fewest RANSAC inliers, for an estimate.
    """

    def __init__(self, max_side: int = 320, max_corners: int = 200, min_points: int = 12) -> None:
        self.max_side, self.max_corners, self.min_points = max_side, max_corners, min_points
        self.previous: np.ndarray | None = None
        self.shape: tuple[int, ...] | None = None

    def reset(self) -> None:
        """Forget the previous frame (the next one starts a new video)."""
        self.previous, self.shape = None, None

    def __call__(self, frame: np.ndarray) -> np.ndarray | None:
        """The next frame (BGR (H, W, 3) or grey (H, W) uint8) -> Array[2, 3] float64 mapping the previous frame's
        pixels (x, y) to this one's as `A @ [x, y, 1]`, or None: the first frame of a video (or of a new size),
        or too little texture to follow."""
        grey = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        scale = min(1.0, self.max_side / max(grey.shape))
        small = grey if scale == 1.0 else cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        previous, self.previous = self.previous, small
        same_video = self.shape == frame.shape[:2]
        self.shape = frame.shape[:2]
        if previous is None or not same_video:
            return None
        warp = self._estimate(previous, small)
        if warp is None:
            return None
        warp[:, 2] /= scale  # the linear part is the same at every scale; the shift is in small pixels
        return warp

    def _estimate(self, previous: np.ndarray, current: np.ndarray) -> np.ndarray | None:
        corners = cv2.goodFeaturesToTrack(previous, self.max_corners, qualityLevel=0.01, minDistance=4, blockSize=3)
        if corners is None or len(corners) < self.min_points:
            return None
        followed, status, _ = cv2.calcOpticalFlowPyrLK(previous, current, corners, None)
        found = status.reshape(-1) == 1
        if found.sum() < self.min_points:
            return None
        warp, inliers = cv2.estimateAffinePartial2D(corners[found], followed[found], method=cv2.RANSAC,
                                                    ransacReprojThreshold=1.0)
        if warp is None or inliers is None or int(inliers.sum()) < self.min_points:
            return None
        return warp.astype(np.float64)
