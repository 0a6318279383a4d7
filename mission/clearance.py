"""Exact distances from positions and straight segments to the nearest cloud point (P1).

The planner's pose constraint, the plan verification and ``check-mission`` all call
these, so there is one idea of "clearance" in the code base. Distances are meters to
the nearest obstacle *point* (no surface model), found with a KD-tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True, slots=True)
class ClearanceIndex:
    """A KD-tree over the obstacle points that can matter, and what it answers.

    ``reach_m``: points farther than this from the region the index was cropped to
    were left out, so a returned clearance is exact up to ``reach_m`` and means
    "at least ``reach_m``" beyond it (``inf`` when nothing was cropped).
    """

    tree: cKDTree
    reach_m: float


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
        points = points[((points >= lo) & (points <= hi)).all(axis=1)]
    else:
        reach_m = math.inf
    if len(points) == 0:  # nothing near: every query is "at least reach"
        points = np.full((1, 3), 1e12)
    return ClearanceIndex(cKDTree(points, balanced_tree=False, compact_nodes=False), reach_m)


def _as_index(tree_or_points: ClearanceIndex | cKDTree | np.ndarray) -> ClearanceIndex:
    if isinstance(tree_or_points, ClearanceIndex):
        return tree_or_points
    if isinstance(tree_or_points, cKDTree):
        return ClearanceIndex(tree_or_points, math.inf)
    return clearance_index(tree_or_points)


def clearance_m(tree_or_points: ClearanceIndex | cKDTree | np.ndarray,
                positions_m: np.ndarray) -> np.ndarray:
    """(n,) distance from each of ``positions_m`` (n, 3) to the nearest obstacle point.

    Capped at the index's ``reach_m`` (a cropped index cannot see farther).

    >>> clearance_m(np.array([[0.0, 0.0, 0.0]]), np.array([[3.0, 4.0, 0.0]])).tolist()
    [5.0]
    """
    index = _as_index(tree_or_points)
    positions = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    if len(positions) == 0:
        return np.zeros(0)
    distance, _ = index.tree.query(positions, k=1, distance_upper_bound=index.reach_m)
    return np.minimum(distance, index.reach_m)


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
