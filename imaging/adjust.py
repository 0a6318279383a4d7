"""Joint adjustment of every photograph's plane homography over all overlaps at once.

Each image i has an initial map G0_i from its pixels to the plane (from the logged pose,
or chained from a neighbour's when it has none). The adjustment finds for every image a
small correcting homography C_i of the plane about its footprint centre c_i, so that
matched features land on the same plane point in both images, while each logged pose
pulls its image back with a prior whose scale is the pose uncertainty. All images are
solved together (Gauss-Newton over 8 parameters per image, Huber-reweighted), so errors do
not pile up along a row as they do when images are chained one after another.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imaging.features import PairMatch

ITERATIONS = 8
HUBER_SIGMAS = 2.0
"""Residuals beyond this many match sigmas are down-weighted (Huber)."""
FREE_SIGMA_FACTOR = 1e3
"""An image without a pose prior gets one this much weaker, only to keep the system regular."""


@dataclass(frozen=True, slots=True)
class Adjusted:
    """Result: final maps G_i (image px -> plane), residuals per pair before and after."""

    maps: tuple[np.ndarray, ...]
    residual_before: tuple[np.ndarray, ...]
    """Per pair: (n,) distance between the two images' plane points, plane units."""
    residual_after: tuple[np.ndarray, ...]


def apply_h(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a homography (3, 3) to points (n, 2)."""
    q = np.column_stack((pts, np.ones(len(pts)))) @ h.T
    return q[:, :2] / q[:, 2:]


def _correction(params: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """C_i as a (3, 3) homography of absolute plane coordinates."""
    a, b, c, d, tx, ty, g, h = params
    core = np.array([[1 + a, b, tx], [c, 1 + d, ty], [g, h, 1.0]])
    shift, back = np.eye(3), np.eye(3)
    shift[:2, 2] = -centre
    back[:2, 2] = centre
    return back @ core @ shift


def _local(params: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """X - c (n, 2) and its Jacobian (n, 2, 8) for local points q (n, 2)."""
    a, b, c, d, tx, ty, g, h = params
    x, y = q[:, 0], q[:, 1]
    num_x = (1 + a) * x + b * y + tx
    num_y = c * x + (1 + d) * y + ty
    den = g * x + h * y + 1.0
    out = np.column_stack((num_x / den, num_y / den))
    jac = np.zeros((len(q), 2, 8))
    jac[:, 0, 0], jac[:, 0, 1], jac[:, 0, 4] = x / den, y / den, 1 / den
    jac[:, 1, 2], jac[:, 1, 3], jac[:, 1, 5] = x / den, y / den, 1 / den
    jac[:, 0, 6], jac[:, 0, 7] = -out[:, 0] * x / den, -out[:, 0] * y / den
    jac[:, 1, 6], jac[:, 1, 7] = -out[:, 1] * x / den, -out[:, 1] * y / den
    return out, jac


def adjust(initial: list[np.ndarray], centres: list[np.ndarray], half_sizes: list[float],
           prior_sigma: list[float | None], matches: list[PairMatch],
           match_sigma: float) -> Adjusted:
    """Solve all corrections together.

    initial: G0_i (3, 3) per image; centres: footprint centres (2,) and half_sizes (plane
    units) per image; prior_sigma: how far (plane units) the pose lets a footprint corner
    move, None for no pose; match_sigma: expected match error in plane units.
    """
    n = len(initial)
    params = np.zeros((n, 8))
    q0 = [(apply_h(initial[m.i], m.points_i) - centres[m.i],
           apply_h(initial[m.j], m.points_j) - centres[m.j]) for m in matches]
    prior_w = np.zeros((n, 8))
    for k, (sigma, half) in enumerate(zip(prior_sigma, half_sizes, strict=True)):
        s = sigma if sigma is not None else FREE_SIGMA_FACTOR * half
        scales = np.array([half, half, half, half, 1.0, 1.0, half * half, half * half])
        prior_w[k] = (scales / s) ** 2

    def residuals() -> list[np.ndarray]:
        out = []
        for m, (qi, qj) in zip(matches, q0, strict=True):
            xi = _local(params[m.i], qi)[0] + centres[m.i]
            xj = _local(params[m.j], qj)[0] + centres[m.j]
            out.append(np.linalg.norm(xi - xj, axis=1))
        return out

    before = residuals()
    for _ in range(ITERATIONS):
        normal = np.diag(prior_w.ravel())
        rhs = -(prior_w * params).ravel()
        for m, (qi, qj) in zip(matches, q0, strict=True):
            xi, ji = _local(params[m.i], qi)
            xj, jj = _local(params[m.j], qj)
            r = (xi + centres[m.i]) - (xj + centres[m.j])  # (n, 2)
            dist = np.linalg.norm(r, axis=1)
            w = np.where(dist <= HUBER_SIGMAS * match_sigma, 1.0,
                         HUBER_SIGMAS * match_sigma / np.maximum(dist, 1e-30))
            w = w / match_sigma**2
            si, sj = slice(8 * m.i, 8 * m.i + 8), slice(8 * m.j, 8 * m.j + 8)
            normal[si, si] += np.einsum("n,nka,nkb->ab", w, ji, ji)
            normal[sj, sj] += np.einsum("n,nka,nkb->ab", w, jj, jj)
            cross = np.einsum("n,nka,nkb->ab", w, ji, jj)
            normal[si, sj] -= cross
            normal[sj, si] -= cross.T
            rhs[si] -= np.einsum("n,nka,nk->a", w, ji, r)
            rhs[sj] += np.einsum("n,nka,nk->a", w, jj, r)
        step = np.linalg.solve(normal, rhs).reshape(n, 8)
        params += step
        if np.max(np.abs(step[:, 4:6])) < 1e-6 * max(match_sigma, 1e-12):
            break
    maps = tuple(_correction(params[k], centres[k]) @ initial[k] for k in range(n))
    return Adjusted(maps, tuple(before), tuple(residuals()))
