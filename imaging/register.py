"""Place every photograph on the plane: initial maps from the logged poses (or a chain of
feature homographies without them), feature matches over all overlaps, joint adjustment.

Every photograph ends up registered, placed by its pose alone (listed), or rejected with a
reason (listed); an image with neither a pose nor an overlap is bad input.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from imaging.adjust import Adjusted, adjust, apply_h
from imaging.features import WORKERS, Features, PairMatch, detect_all, match_pair
from imaging.image_set import Photo
from imaging.pinhole import PlaneFrame, plane_to_image
from mission.errors import InputError

MIN_OVERLAP_SHARE = 0.03
"""Pairs whose predicted footprints share less than this of the smaller one are not tried."""
GATE_SIGMAS = 4.0
"""A match further than this many pose sigmas (both poses' errors together) from where
the poses predict it is dropped: it cannot be the same point of the plane. This also
keeps repeating patterns (masonry courses 0.3 m apart) from matching the wrong block."""
MIN_GATE_PX = 40.0
MATCH_SIGMA_PX = 1.5
"""Expected match error, full-resolution image pixels."""
PLANE_CLUSTER_M = 0.02
"""Width of the parallax cluster taken as the plane of interest (see _plane_filter)."""
CLUSTER_SUPPORT = 0.3
"""The rearmost cluster with at least this share of the densest one's matches wins."""


def _plane_filter(gi: np.ndarray, gj: np.ndarray, ci: np.ndarray, cj: np.ndarray,
                  gate_m: float) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Keep the matches that lie on the plane of interest, not on a surface in front.

    A match's two plane points differ by the pose error (the same for every match of the
    pair) plus a parallax along the baseline that grows with the point's height in front
    of the plane: the wall around a recessed window, a frame, a pillar. Along the baseline
    the matches form clusters, one per surface; the plane of interest is the rearmost
    cluster (nothing of the object lies behind its plane) with real support, within
    ``gate_m`` of where the poses put it. ``ci, cj`` are the camera positions projected on
    the plane.
    """
    base = cj - ci
    length = float(np.linalg.norm(base))

    def keep(pi: np.ndarray, pj: np.ndarray) -> np.ndarray:
        d = apply_h(gi, pi) - apply_h(gj, pj)
        if length < 1e-6 or len(d) == 0:
            return np.ones(len(d), bool)
        along = d @ (base / length)
        across = d @ np.array([-base[1], base[0]]) / length
        order = np.sort(along[np.abs(along) <= gate_m])
        if len(order) == 0:
            return np.zeros(len(d), bool)
        ends = np.searchsorted(order, order + PLANE_CLUSTER_M, side="right")
        counts = ends - np.arange(len(order))
        start = int(np.argmax(counts >= CLUSTER_SUPPORT * counts.max()))
        lo = order[start]
        sel = (along >= lo) & (along <= lo + PLANE_CLUSTER_M)
        mid = np.median(across[sel])
        return sel & (np.abs(across - mid) <= PLANE_CLUSTER_M)

    return keep


@dataclass(frozen=True, slots=True)
class Registration:
    """Where every photograph went."""

    mode: str
    """"poses+features" or "features only"."""
    used: tuple[int, ...]
    """Indices (into photos) placed on the plane."""
    maps: dict[int, np.ndarray]
    """Photo index -> (3, 3) image px -> plane (m, or reference px without a plane)."""
    rejected: dict[int, str]
    how: dict[int, str]
    """Photo index -> "features" (matched to a neighbour) or "pose only" (no match)."""
    matches: tuple[PairMatch, ...]
    adjusted: Adjusted | None
    plane_units: str


def _corners(photo: Photo) -> np.ndarray:
    w, h = photo.intr.width_px, photo.intr.height_px
    return np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)


def _pose_map(photo: Photo, plane: PlaneFrame) -> np.ndarray | None:
    """image px -> plane for a posed photo; None if a corner ray misses the plane."""
    h = plane_to_image(plane, photo.pose, photo.intr)
    g = np.linalg.inv(h)
    q = np.column_stack((_corners(photo), np.ones(4))) @ g.T
    # h's last row gives the depth, so the exact inverse maps a pixel to (a, b, 1) / depth
    if not np.all(q[:, 2] > 0):
        return None
    return g / g[2, 2]


def footprint(g: np.ndarray, photo: Photo) -> np.ndarray:
    """The photo's four corners on the plane (4, 2)."""
    return apply_h(g, _corners(photo))


def _overlap_share(a: np.ndarray, b: np.ndarray) -> float:
    area, _ = cv2.intersectConvexConvex(a.astype(np.float32), b.astype(np.float32))
    smaller = min(cv2.contourArea(a.astype(np.float32)), cv2.contourArea(b.astype(np.float32)))
    return float(area) / smaller if smaller > 0 else 0.0


def _in_extent(poly: np.ndarray, extent: tuple[float, float, float, float]) -> bool:
    a0, b0, a1, b1 = extent
    box = np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]])
    return _overlap_share(poly, box) > 0.0


def register(photos: list[Photo], plane: PlaneFrame | None,
             extent: tuple[float, float, float, float] | None, pose_sigma_m: float,
             seed: int = 0, refine: bool = True) -> Registration:
    """Register all photos (see module doc); ``refine=False`` places posed photos by their
    poses alone (no features, no adjustment: the baseline the refinement is measured by)."""
    with_pose = plane is not None and any(p.pose is not None for p in photos)
    maps: dict[int, np.ndarray] = {}
    rejected: dict[int, str] = {}
    if with_pose:
        for k, photo in enumerate(photos):
            if photo.pose is None:
                continue
            g = _pose_map(photo, plane)
            if g is None:
                rejected[k] = "its view does not meet the plane of interest in every corner"
            elif extent is not None and not _in_extent(footprint(g, photo), extent):
                rejected[k] = "its logged pose sees nothing of the area of interest"
            else:
                maps[k] = g
    if not refine:
        if not with_pose:
            raise InputError("--no-refine needs poses (--flight) and a plane (--plan)")
        missing = [photos[k].path.name for k in range(len(photos))
                   if k not in maps and k not in rejected]
        if missing:
            raise InputError(f"{photos[0].path.parent}: --no-refine: {missing[0]} has no "
                             "logged pose")
        used = tuple(sorted(maps))
        empty = Adjusted(tuple(maps[k] for k in used), (), ())
        return Registration("poses only", used, maps, rejected,
                            dict.fromkeys(used, "pose only"), (), empty, "m")
    features: list[Features] = detect_all([p.path for p in photos])
    gate_m = GATE_SIGMAS * pose_sigma_m * np.sqrt(2.0)
    placed = [k for k in maps]
    pixel_m = (float(np.median([np.sqrt(abs(np.linalg.det(_jacobian(maps[k], photos[k]))))
                                for k in placed])) if placed else 1.0)
    gate_px = max(gate_m / pixel_m, MIN_GATE_PX)
    candidates = []
    for i in range(len(photos)):
        for j in range(i + 1, len(photos)):
            if i in rejected or j in rejected:
                continue
            predicted = plane_test = None
            if i in maps and j in maps:
                if _overlap_share(footprint(maps[i], photos[i]),
                                  footprint(maps[j], photos[j])) < MIN_OVERLAP_SHARE:
                    continue
                predicted = np.linalg.inv(maps[i]) @ maps[j]
                ci, cj = (plane.to_plane(photos[k].pose.position[None])[0] for k in (i, j))
                plane_test = _plane_filter(maps[i], maps[j], ci, cj, gate_m)
            candidates.append((i, j, predicted, plane_test))
    with ThreadPoolExecutor(WORKERS) as pool:
        found = list(pool.map(
            lambda c: match_pair(c[0], c[1], features[c[0]], features[c[1]], c[2], gate_px,
                                 np.random.default_rng([seed, c[0], c[1]]), c[3]),
            candidates))
    matches = [m for m in found if m is not None]
    if not with_pose:
        degree = np.zeros(len(photos), int)
        for m in matches:
            degree[m.i] += 1
            degree[m.j] += 1
        ref = int(np.argmax(degree))
        maps[ref] = np.eye(3)
    _chain(maps, matches, rejected)
    for k, photo in enumerate(photos):
        if k not in maps and k not in rejected:
            why = "no pose in the flight log" if with_pose else "no pose (feature-only mode)"
            raise InputError(f"{photo.path}: {why} and no overlap with any registered image: "
                             "cannot be placed")
    used = tuple(sorted(maps))
    index = {k: n for n, k in enumerate(used)}
    live = [PairMatch(index[m.i], index[m.j], m.points_i, m.points_j, m.homography_ji,
                      m.candidates) for m in matches if m.i in index and m.j in index]
    matched = {m.i for m in live} | {m.j for m in live}
    how = {k: ("features" if index[k] in matched else "pose only") for k in used}
    initial = [maps[k] for k in used]
    prints = [footprint(maps[k], photos[k]) for k in used]
    centres = [p.mean(axis=0) for p in prints]
    halves = [float(np.max(np.abs(p - c))) for p, c in zip(prints, centres, strict=True)]
    gsd = [float(np.sqrt(abs(np.linalg.det(_jacobian(maps[k], photos[k]))))) for k in used]
    if with_pose:
        sigmas = [pose_sigma_m if photos[k].pose is not None else None for k in used]
    else:
        sigmas = [1e-6 * halves[n] if np.allclose(maps[k], np.eye(3)) else None
                  for n, k in enumerate(used)]
    result = adjust(initial, centres, halves, sigmas, live, MATCH_SIGMA_PX * float(np.median(gsd)))
    final = {k: result.maps[n] for n, k in enumerate(used)}
    return Registration("poses+features" if with_pose else "features only", used, final,
                        rejected, how, tuple(live), result,
                        "m" if with_pose else "reference image px")


def _jacobian(g: np.ndarray, photo: Photo) -> np.ndarray:
    """d(plane)/d(pixel) (2, 2) at the image centre."""
    c = np.array([[(photo.intr.width_px - 1) / 2, (photo.intr.height_px - 1) / 2]])
    e = 1.0
    p0 = apply_h(g, c)[0]
    return np.column_stack((apply_h(g, c + [e, 0])[0] - p0, apply_h(g, c + [0, e])[0] - p0))


def _chain(maps: dict[int, np.ndarray], matches: list[PairMatch],
           rejected: dict[int, str]) -> None:
    """Give unplaced photos a map through a matched, placed neighbour (breadth first)."""
    links: dict[int, list[tuple[int, np.ndarray]]] = {}
    for m in matches:
        # homography_ji: j px -> i px
        links.setdefault(m.i, []).append((m.j, m.homography_ji))
        links.setdefault(m.j, []).append((m.i, np.linalg.inv(m.homography_ji)))
    queue = deque(maps)
    while queue:
        k = queue.popleft()
        for other, h_other_to_k in links.get(k, []):
            if other in maps or other in rejected:
                continue
            g = maps[k] @ h_other_to_k
            maps[other] = g / g[2, 2]
            queue.append(other)


def source_gsd(reg: Registration, photos: list[Photo]) -> list[float]:
    """Per used photo: plane units per image pixel at its centre (its own resolution)."""
    return [float(np.sqrt(abs(np.linalg.det(_jacobian(reg.maps[k], photos[k])))))
            for k in reg.used]
