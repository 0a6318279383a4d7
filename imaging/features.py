"""Feature matching between overlapping photographs: SIFT on a reduced copy, ratio test,
a gate around where the logged poses predict the match, and RANSAC on a homography.

Coordinates returned are full-resolution pixels (OpenCV centres), whatever the reduction.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mission.errors import InputError

REDUCTION = 4
"""Features are found on the image decoded at 1/REDUCTION per side (libjpeg's own scaling).
1/8 registers the demo in a third of the time, but with 3 cm pose noise its worst tile was
off by 103 px against 18 px at 1/4 (docs/mosaic.md)."""
_REDUCED_FLAG = {1: cv2.IMREAD_GRAYSCALE, 2: cv2.IMREAD_REDUCED_GRAYSCALE_2,
                 4: cv2.IMREAD_REDUCED_GRAYSCALE_4, 8: cv2.IMREAD_REDUCED_GRAYSCALE_8}
MAX_FEATURES = 2500
RATIO = 0.8
"""Lowe's ratio test."""
RANSAC_PX = 6.0
"""RANSAC reprojection threshold, full-resolution pixels."""
MIN_INLIERS = 20
MAX_MATCHES_PER_PAIR = 300
"""Inliers kept per pair for the adjustment (evenly spread by random subsampling)."""
WORKERS = 2


@dataclass(frozen=True, slots=True)
class Features:
    """Keypoints (n, 2) full-resolution px and SIFT descriptors (n, 128) float32, and the
    image's size (width, height) px."""

    points: np.ndarray
    descriptors: np.ndarray
    size: tuple[int, int] = (0, 0)


@dataclass(frozen=True, slots=True)
class PairMatch:
    """RANSAC inliers between images i and j: points (n, 2) in each, full-resolution px."""

    i: int
    j: int
    points_i: np.ndarray
    points_j: np.ndarray
    homography_ji: np.ndarray
    """(3, 3) image j px -> image i px (RANSAC fit)."""
    candidates: int


def detect(path: Path) -> Features:
    """SIFT features of one photograph (decoded reduced)."""
    data = np.fromfile(path, np.uint8)
    gray = cv2.imdecode(data, _REDUCED_FLAG[REDUCTION]) if data.size else None
    if gray is None:
        raise InputError(f"{path}: corrupt or not an image (cannot be decoded)")
    sift = cv2.SIFT_create(nfeatures=MAX_FEATURES)
    keypoints, desc = sift.detectAndCompute(gray, None)
    size = (gray.shape[1] * REDUCTION, gray.shape[0] * REDUCTION)
    if desc is None:
        return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32), size)
    pts = np.array([k.pt for k in keypoints], float) * REDUCTION + (REDUCTION - 1) / 2
    return Features(pts, desc, size)


def detect_all(paths: list[Path]) -> list[Features]:
    """Features of every photograph, two at a time (OpenCV releases the GIL)."""
    with ThreadPoolExecutor(WORKERS) as pool:
        return list(pool.map(detect, paths))


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    q = np.column_stack((pts, np.ones(len(pts)))) @ h.T
    return q[:, :2] / q[:, 2:]


def _inside(pts: np.ndarray, size: tuple[int, int], margin: float) -> np.ndarray:
    """(n,) bool: points within the image of ``size`` (w, h) widened by ``margin`` px."""
    return ((pts[:, 0] > -margin) & (pts[:, 0] < size[0] + margin)
            & (pts[:, 1] > -margin) & (pts[:, 1] < size[1] + margin))


def _in_overlap(fi: Features, fj: Features, predicted_ji: np.ndarray,
                gate_px: float) -> Features:
    """Only j's features that can pass the gate: those the poses put inside image i
    (widened by the gate). Each is still compared with all of i's features, so the ratio
    test and the result are unchanged; matching costs the overlap's share of j."""
    keep = _inside(_apply(predicted_ji, fj.points), fi.size, gate_px) if len(fj.points) \
        else np.zeros(0, bool)
    return Features(fj.points[keep], fj.descriptors[keep], fj.size)


def two_nearest(query: np.ndarray, train: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray]:
    """For each query descriptor (n, 128): the index of its nearest train descriptor (m >= 2)
    and the L2 distances to the nearest and the second nearest.

    What BFMatcher's knnMatch(k=2) gives, as one matrix product (cv2.gemm) instead of its
    pair-by-pair loop: three times less CPU. OpenCV's SIFT descriptors are whole numbers
    with a norm of about 512, so |q|^2 + |t|^2 - 2 q.t is exact in float32 and the result is
    BFMatcher's to the bit (checked on the demo's 120 000 queries)."""
    d2 = cv2.gemm(query, train, -2.0, None, 0.0, flags=cv2.GEMM_2_T)
    d2 += np.einsum("ij,ij->i", query, query)[:, None]
    d2 += np.einsum("ij,ij->i", train, train)[None, :]
    rows = np.arange(len(query))
    best = np.argmin(d2, axis=1)
    first = d2[rows, best]
    d2[rows, best] = np.inf
    second = d2.min(axis=1)
    return best, np.sqrt(np.maximum(first, 0.0)), np.sqrt(np.maximum(second, 0.0))


def match_pair(i: int, j: int, fi: Features, fj: Features, predicted_ji: np.ndarray | None,
               gate_px: float, rng: np.random.Generator,
               on_plane: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
               ) -> PairMatch | None:
    """Match two photographs; None below MIN_INLIERS. ``predicted_ji`` (3, 3), when the
    poses give one, maps j px to i px and gates the candidates to ``gate_px``;
    ``on_plane(points_i, points_j) -> (n,) bool`` keeps only matches on the plane."""
    if predicted_ji is not None and fi.size[0] > 0 and fj.size[0] > 0:
        fj = _in_overlap(fi, fj, predicted_ji, gate_px)
    if len(fi.points) < MIN_INLIERS or len(fj.points) < MIN_INLIERS:
        return None
    nearest, first, second = two_nearest(fj.descriptors, fi.descriptors)
    # in float64, as the test on knnMatch's Python floats was
    good = np.flatnonzero(first.astype(float) < RATIO * second.astype(float))
    if len(good) < MIN_INLIERS:
        return None
    pj = fj.points[good]
    pi = fi.points[nearest[good]]
    if predicted_ji is not None:
        near = np.linalg.norm(_apply(predicted_ji, pj) - pi, axis=1) < gate_px
        pj, pi = pj[near], pi[near]
        if len(pj) < MIN_INLIERS:
            return None
    if on_plane is not None:
        keep = on_plane(pi, pj)
        pj, pi = pj[keep], pi[keep]
        if len(pj) < MIN_INLIERS:
            return None
    h, inliers = cv2.findHomography(pj, pi, cv2.USAC_MAGSAC, RANSAC_PX, maxIters=5000,
                                    confidence=0.999)
    if h is None or inliers is None or int(inliers.sum()) < MIN_INLIERS:
        return None
    keep = inliers.ravel().astype(bool)
    pi, pj = pi[keep], pj[keep]
    if len(pi) > MAX_MATCHES_PER_PAIR:
        pick = rng.choice(len(pi), MAX_MATCHES_PER_PAIR, replace=False)
        pi, pj = pi[pick], pj[pick]
    return PairMatch(i, j, pi, pj, h, len(good))
