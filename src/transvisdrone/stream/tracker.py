"""ByteTrack-style multi-object tracking (Zhang et al., ECCV 2022) on scipy's Hungarian solver.

A compact re-implementation: the maintained ByteTrack packages either pull in a second OpenCV
(`opencv-python` beside our headless build) or a whole tracking framework. Per frame, tracks are
predicted by a constant-velocity Kalman filter on (cx, cy, aspect, height), then associated by
IoU in two rounds: high-score detections with all tracks (lost ones included), then low-score
detections with the remaining tracked ones, which is how ByteTrack keeps objects through frames
where their score dips. Unmatched high-score detections start tentative tracks, confirmed on
their second hit; tracks unseen for `max_lost` frames are dropped, so memory stays bounded.

On a moving camera (`camera_motion`), each frame's estimate of the camera's own motion
(`stream.camera_motion`) moves every predicted track with the image before association, as BoT-SORT's
camera-motion compensation does: a tiny drone keeps its track while the camera pans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..inference.postprocess import Detections
from ..metrics.match import pairwise_iou
from .camera_motion import CameraMotion

_POS_STD, _VEL_STD = 1.0 / 20, 1.0 / 160  # ByteTrack's Kalman noise, relative to box height


def _xyxy_to_xyah(box: np.ndarray) -> np.ndarray:
    w, h = box[2] - box[0], max(box[3] - box[1], 1e-6)
    return np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2, w / h, h])


def _xyah_to_xyxy(m: np.ndarray) -> np.ndarray:
    w, h = m[2] * m[3], m[3]
    return np.array([m[0] - w / 2, m[1] - h / 2, m[0] + w / 2, m[1] + h / 2])


def _assign(cost: np.ndarray, max_cost: float) -> tuple[list[tuple[int, int]], list[int], list[int]]:
    """Hungarian assignment keeping pairs with cost <= max_cost: (pairs, unmatched rows, unmatched cols)."""
    pairs: list[tuple[int, int]] = []
    if cost.size:
        rows, cols = linear_sum_assignment(cost)
        pairs = [(r, c) for r, c in zip(rows, cols, strict=True) if cost[r, c] <= max_cost]
    matched_r, matched_c = {r for r, _ in pairs}, {c for _, c in pairs}
    return (pairs, [r for r in range(cost.shape[0]) if r not in matched_r],
            [c for c in range(cost.shape[1]) if c not in matched_c])


@dataclass
class Track:
    """One track: Kalman state (cx, cy, a, h and their velocities) and bookkeeping."""

    track_id: int
    mean: np.ndarray
    covariance: np.ndarray
    hits: int = 1
    last_frame: int = 0
    confirmed: bool = False
    lost: bool = False

    @classmethod
    def start(cls, track_id: int, box_xyxy: np.ndarray, frame: int) -> Track:
        m = _xyxy_to_xyah(box_xyxy)
        h = m[3]
        std = np.array([2 * _POS_STD * h, 2 * _POS_STD * h, 1e-2, 2 * _POS_STD * h,
                        10 * _VEL_STD * h, 10 * _VEL_STD * h, 1e-5, 10 * _VEL_STD * h])
        return cls(track_id, np.r_[m, np.zeros(4)], np.diag(std ** 2), last_frame=frame)

    def predict(self) -> None:
        h = self.mean[3]
        motion = np.eye(8)
        motion[:4, 4:] = np.eye(4)
        q = np.diag(np.r_[[_POS_STD * h, _POS_STD * h, 1e-2, _POS_STD * h],
                          [_VEL_STD * h, _VEL_STD * h, 1e-5, _VEL_STD * h]] ** 2)
        if self.lost:
            self.mean[7] = 0.0  # as ByteTrack: a lost track's height stops changing
        self.mean = motion @ self.mean
        self.covariance = motion @ self.covariance @ motion.T + q

    def update(self, box_xyxy: np.ndarray, frame: int) -> None:
        h = self.mean[3]
        r = np.diag(np.array([_POS_STD * h, _POS_STD * h, 1e-1, _POS_STD * h]) ** 2)
        proj = self.covariance[:4, :4] + r
        gain = np.linalg.solve(proj, self.covariance[:4, :]).T  # P H^T S^-1 with H = [I 0]
        self.mean = self.mean + gain @ (_xyxy_to_xyah(box_xyxy) - self.mean[:4])
        self.covariance = self.covariance - gain @ proj @ gain.T
        self.hits += 1
        self.last_frame, self.lost = frame, False
        self.confirmed = self.confirmed or self.hits >= 2

    def warp(self, affine: np.ndarray) -> None:
        """Move the state with the image: Array[2, 3] maps the previous frame's pixels to this one's (a
        rotation and uniform scale R, a shift t): centre to R c + t, velocity to R v, height and its rate
        times the scale."""
        linear = affine[:, :2]
        scale = float(np.sqrt(abs(np.linalg.det(linear))))
        transform = np.zeros((8, 8))
        transform[:2, :2] = transform[4:6, 4:6] = linear
        transform[2, 2] = transform[6, 6] = 1.0
        transform[3, 3] = transform[7, 7] = scale
        self.mean = transform @ self.mean
        self.mean[:2] += affine[:, 2]
        self.covariance = transform @ self.covariance @ transform.T

    @property
    def box_xyxy(self) -> np.ndarray:
        return _xyah_to_xyxy(self.mean[:4])


class ByteTracker:
    """Links per-frame detections into tracks with integer ids (starting at 1).

    Args:
        high_threshold: Score of "high" detections (first association, can start tracks).
        low_threshold: Lowest score considered; detections in [low, high) only continue tracks.
        new_track_threshold: Minimum score to start a track.
        match_iou: Minimum IoU of the first association (ByteTrack: 0.2, i.e. cost 0.8).
        low_match_iou: Minimum IoU of the second, low-score association (ByteTrack: 0.5).
        max_lost: Frames a track may go unmatched before it is dropped (ByteTrack: 30).
        camera_motion: Estimates the camera's motion from the frames given to `update` and moves the
            predicted tracks with it (None: no compensation).
    """

    def __init__(self, high_threshold: float = 0.5, low_threshold: float = 0.1, new_track_threshold: float = 0.6,
                 match_iou: float = 0.2, low_match_iou: float = 0.5, max_lost: int = 30,
                 camera_motion: CameraMotion | None = None) -> None:
        self.high, self.low, self.new = high_threshold, low_threshold, new_track_threshold
        self.match_iou, self.low_match_iou, self.max_lost = match_iou, low_match_iou, max_lost
        self.camera_motion = camera_motion
        self.tracks: list[Track] = []
        self.next_id = 1
        self.started = False

    @classmethod
    def for_threshold(cls, conf: float, low: float | None = None, camera_motion: bool = False) -> ByteTracker:
        """ByteTrack's settings around a detector score threshold `conf`: high = conf, new tracks from
        conf + 0.1, low-score detections down to `low` (default min(0.1, conf)) continue tracks; with
        `camera_motion`, compensated for the camera's motion (`CameraMotion()`)."""
        return cls(high_threshold=conf, low_threshold=min(0.1, conf) if low is None else min(low, conf),
                   new_track_threshold=conf + 0.1, camera_motion=CameraMotion() if camera_motion else None)

    def _associate(self, tracks: list[Track], boxes: np.ndarray, min_iou: float,
                   frame: int) -> tuple[dict[int, int], list[Track], list[int]]:
        """Match `tracks` to detection `boxes`: ({detection: track id}, unmatched tracks, unmatched detections)."""
        cost = 1.0 - pairwise_iou(np.array([t.box_xyxy for t in tracks]).reshape(-1, 4), boxes)
        pairs, free_tracks, free_dets = _assign(cost, 1.0 - min_iou)
        for t, d in pairs:
            tracks[t].update(boxes[d], frame)
        return ({d: tracks[t].track_id for t, d in pairs if tracks[t].confirmed}, [tracks[t] for t in free_tracks],
                free_dets)

    def update(self, detections: Detections, frame: int, image: np.ndarray | None = None,
               warp: np.ndarray | None = None) -> tuple[Detections, np.ndarray]:
        """Associate one frame's detections (scores >= `low_threshold`) with the tracks.

        Args:
            detections: The frame's detections, original pixels.
            frame: The frame's index in the source (gaps, e.g. dropped frames, age tracks by the gap).
            image: The frame (BGR or grey uint8), for `camera_motion`; ignored without it.
            warp: The camera's motion from the previous frame (Array[2, 3], previous pixels to this
                frame's), given instead of `image`; None: estimated from `image`, or no compensation.

        Returns:
            (kept, track_ids): the high-score detections and the low-score ones that continued a
            track, and per kept detection its track id (-1 for a tentative track's first frame).
        """
        if warp is None and image is not None and self.camera_motion is not None:
            warp = self.camera_motion(image)
        for track in self.tracks:
            track.predict()
            if warp is not None:
                track.warp(warp)
        scores, boxes = detections.scores, detections.boxes_xyxy
        high = np.flatnonzero(scores >= self.high)
        low = np.flatnonzero((scores >= self.low) & (scores < self.high))
        confirmed = [t for t in self.tracks if t.confirmed]
        ids, free_tracks, free_high = self._associate(confirmed, boxes[high], self.match_iou, frame)
        ids = {int(high[d]): i for d, i in ids.items()}
        still_tracked = [t for t in free_tracks if not t.lost]
        low_ids, _, _ = self._associate(still_tracked, boxes[low], self.low_match_iou, frame)
        ids.update({int(low[d]): i for d, i in low_ids.items()})
        tentative = [t for t in self.tracks if not t.confirmed]
        remaining = high[free_high]
        new_ids, stale, free_new = self._associate(tentative, boxes[remaining], 1.0 - 0.7, frame)
        ids.update({int(remaining[d]): i for d, i in new_ids.items()})
        stale_ids = {t.track_id for t in stale}
        self.tracks = [t for t in self.tracks if t.track_id not in stale_ids]  # unconfirmed and unmatched: drop
        for d in free_new:
            if scores[remaining[d]] >= self.new:
                track = Track.start(self.next_id, boxes[remaining[d]], frame)
                # as ByteTrack, tracks of the stream's first frame are confirmed at once
                track.confirmed = not self.started
                if track.confirmed:
                    ids[int(remaining[d])] = track.track_id
                self.tracks.append(track)
                self.next_id += 1
        self.started = True
        for track in self.tracks:
            track.lost = track.last_frame < frame
        self.tracks = [t for t in self.tracks if frame - t.last_frame <= self.max_lost]
        keep = np.array(sorted(set(high.tolist()) | set(ids)), dtype=np.int64)
        kept = Detections(boxes[keep], scores[keep], detections.classes[keep])
        return kept, np.array([ids.get(int(k), -1) for k in keep], dtype=np.int64)
