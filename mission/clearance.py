"""Exact distances from positions and straight segments to the nearest cloud point (P1).

The planner's pose constraint, the plan verification and ``check-mission`` all call
these, so there is one idea of "clearance" in the code base. Distances are meters to
the nearest obstacle *point* (no surface model), found with a KD-tree.

scipy.spatial is imported when the first index is built, not with this module: it is
0.35 s of CPU, and fly-mission (which checks a path without a cloud) never needs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


@dataclass(frozen=True, slots=True)
class ClearanceIndex:
    """A KD-tree over the obstacle points that can matter, and what it answers.

    ``reach_m``: points farther than this from the region the index was cropped to
    were left out, so a returned clearance is exact up to ``reach_m`` and means
    "at least ``reach_m``" beyond it (``inf`` when nothing was cropped). A query a
    distance ``d`` outside the region is exact only up to ``reach_m - d`` (a point
    farther from the region may have been left out), and is capped there.
    """

    tree: cKDTree
    reach_m: float
    region_min_m: np.ndarray | None = None
    region_max_m: np.ndarray | None = None


def in_box(points_m: np.ndarray, lo_m: np.ndarray, hi_m: np.ndarray) -> np.ndarray:
    """(n,) bool: the points (n, 3) lie in the axis-aligned box [lo, hi] (bounds included).

    Column by column: about four times faster than ``((p >= lo) & (p <= hi)).all(1)`` on
    a C-ordered (n, 3) array, whose reductions run over a length-3 axis.

    >>> in_box(np.array([[0.0, 0, 0], [2, 0, 0]]), np.zeros(3), np.ones(3)).tolist()
    [True, False]
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    mask = p[:, 0] >= lo_m[0]
    mask &= p[:, 0] <= hi_m[0]
    for a in (1, 2):
        column = p[:, a]
        mask &= column >= lo_m[a]
        mask &= column <= hi_m[a]
    return mask


def bounds_m(points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3,), (3,) the axis-aligned bounds of (n, 3) points, column by column (fast).

    >>> [b.tolist() for b in bounds_m(np.array([[0.0, 5, 1], [2, -1, 1]]))]
    [[0.0, -1.0, 1.0], [2.0, 5.0, 1.0]]
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    return (np.array([p[:, a].min() for a in range(3)]),
            np.array([p[:, a].max() for a in range(3)]))


def clearance_index(points: np.ndarray, region_min_m: np.ndarray | None = None,
                    region_max_m: np.ndarray | None = None,
                    reach_m: float = math.inf) -> ClearanceIndex:
    """Index ``points`` (n, 3); with a region, keep only points within ``reach_m`` of it.

    Cropping is what makes the index cheap on big clouds: clearance beyond ``reach_m``
    is never needed by a check against a smaller epsilon.
    """
    points = np.asarray(points, dtype=float)
    if region_min_m is not None and math.isfinite(reach_m):
        lo = np.asarray(region_min_m, dtype=float) - reach_m
        hi = np.asarray(region_max_m, dtype=float) + reach_m
        points = points[in_box(points, lo, hi)]
    else:
        reach_m = math.inf
    if len(points) == 0:  # nothing near: every query is "at least reach"
        points = np.full((1, 3), 1e12)
    from scipy.spatial import cKDTree  # noqa: PLC0415 (see the module docstring)

    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    if not math.isfinite(reach_m):
        return ClearanceIndex(tree, reach_m)
    return ClearanceIndex(tree, reach_m, np.asarray(region_min_m, dtype=float),
                          np.asarray(region_max_m, dtype=float))


def _as_index(tree_or_points: ClearanceIndex | cKDTree | np.ndarray) -> ClearanceIndex:
    if isinstance(tree_or_points, ClearanceIndex):
        return tree_or_points
    if hasattr(tree_or_points, "query"):  # a cKDTree (without importing scipy for it)
        return ClearanceIndex(tree_or_points, math.inf)
    return clearance_index(tree_or_points)


def clearance_m(tree_or_points: ClearanceIndex | cKDTree | np.ndarray,
                positions_m: np.ndarray) -> np.ndarray:
    """(n,) distance from each of ``positions_m`` (n, 3) to the nearest obstacle point.

    Capped at the index's ``reach_m`` (a cropped index cannot see farther), less how
    far the position lies outside the cropped region.

    >>> clearance_m(np.array([[0.0, 0.0, 0.0]]), np.array([[3.0, 4.0, 0.0]])).tolist()
    [5.0]
    """
    index = _as_index(tree_or_points)
    positions = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    if len(positions) == 0:
        return np.zeros(0)
    distance, _ = index.tree.query(positions, k=1, distance_upper_bound=index.reach_m)
    cap = np.full(len(positions), index.reach_m)
    if index.region_min_m is not None:
        outside = np.maximum(np.maximum(index.region_min_m - positions,
                                        positions - index.region_max_m), 0.0)
        cap = np.maximum(cap - np.linalg.norm(outside, axis=1), 0.0)
    return np.minimum(distance, cap)


def segment_clearance_m(tree_or_points: ClearanceIndex | cKDTree | np.ndarray,
                        a_m: np.ndarray, b_m: np.ndarray, step_m: float) -> np.ndarray:
    """(m,) a lower bound of the clearance along each straight segment a[i] -> b[i].

    Each segment (m, 3 ends) is sampled at a spacing of at most ``step_m``, ends
    included; between samples the distance to a point set can drop by at most half
    the spacing, so the bound is the smallest sample distance less half the spacing.

    >>> segment_clearance_m(np.array([[0.0, 1.0, 0.0]]), np.array([[-1.0, 0, 0]]),
    ...                     np.array([[1.0, 0, 0]]), 0.5).round(3).tolist()
    [0.75]
    """
    if not step_m > 0:
        raise ValueError(f"step_m must be positive, got {step_m}")
    index = _as_index(tree_or_points)
    a = np.asarray(a_m, dtype=float).reshape(-1, 3)
    b = np.asarray(b_m, dtype=float).reshape(-1, 3)
    if len(a) == 0:
        return np.zeros(0)
    length = np.linalg.norm(b - a, axis=1)
    pieces = np.maximum(1, np.ceil(length / step_m)).astype(int)
    owner = np.repeat(np.arange(len(a)), pieces + 1)
    first = np.concatenate([[0], np.cumsum(pieces + 1)[:-1]])
    k = np.arange(len(owner)) - np.repeat(first, pieces + 1)
    t = k / np.repeat(pieces, pieces + 1)
    samples = a[owner] + t[:, None] * (b - a)[owner]
    distance = clearance_m(index, samples)
    worst = np.full(len(a), np.inf)
    np.minimum.at(worst, owner, distance)
    return worst - 0.5 * length / pieces
