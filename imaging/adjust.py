"""Joint adjustment of every photograph's plane homography over all overlaps at once.

Each image i has an initial map G0_i from its pixels to the plane (from the logged pose,
or chained from a neighbour's when it has none). The adjustment finds for every image a
small correcting similarity C_i of the plane about its footprint centre c_i, so that
matched features land on the same plane point in both images, while each logged pose
pulls its image back with a prior whose scale is the pose uncertainty. All images are
solved together (Gauss-Newton over NPAR parameters per image, Huber-reweighted), so errors do
not pile up along a row as they do when images are chained one after another.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from imaging.features import PairMatch

ITERATIONS = 8
HUBER_SIGMAS = 2.0
"""Residuals beyond this many match sigmas are down-weighted (Huber)."""
ROTATION_SIGMA_RAD = 0.002
"""Prior on a footprint's in-plane rotation: the camera does not roll, so a pose error
turns a near square-on footprint very little (yaw and pitch errors shift it)."""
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


NPAR = 4
"""Per image: scale, rotation and translation of its footprint in the plane (a similarity).

That is what a pose error does to a near square-on photo (position: shift and scale; yaw,
pitch: shift; roll-free camera: little rotation); the keystone terms a full homography adds
are left to the pose, since overlaps alone pin them too weakly."""


def _core(params: np.ndarray) -> np.ndarray:
    s, theta, tx, ty = params
    return np.array([[1 + s, -theta, tx], [theta, 1 + s, ty], [0.0, 0.0, 1.0]])


def _correction(params: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """C_i as a (3, 3) map of absolute plane coordinates."""
    shift, back = np.eye(3), np.eye(3)
    shift[:2, 2] = -centre
    back[:2, 2] = centre
    return back @ _core(params) @ shift


def _local(params: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C(q) (n, 2) for local points q (n, 2), and its Jacobian (n, 2, NPAR)."""
    x, y = q[:, 0], q[:, 1]
    out = apply_h(_core(params), q)
    jac = np.zeros((len(q), 2, NPAR))
    jac[:, 0, 0], jac[:, 1, 0] = x, y
    jac[:, 0, 1], jac[:, 1, 1] = -y, x
    jac[:, 0, 2] = 1.0
    jac[:, 1, 3] = 1.0
    return out, jac


def _transfer(pi: np.ndarray, pj: np.ndarray, qi: np.ndarray, qj: np.ndarray,
              ci: np.ndarray, cj: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual (n, 2): i's corrected point carried back through j's correction into j's
    initial frame, less j's point; with its Jacobians (n, 2, NPAR) for i and for j.

    Measured in j's initial frame, the residual does not change when every image is scaled
    about one point together, so that mode is left to the priors. (The Jacobian for j must
    be taken at the carried point z, not at j's own point: the difference is a term in the
    residual itself that would make a shrink look like an improvement.)"""
    xi, ji = _local(pi, qi)
    core_j = _core(pj)
    z = apply_h(np.linalg.inv(core_j), xi + ci - cj)
    _, jz = _local(pj, z)
    # C_j(z) = y  =>  dz = -A_j^-1 dC_j/dparams (z) for the similarity's linear part A_j
    jj = np.einsum("ab,nbk->nak", np.linalg.inv(core_j[:2, :2]), jz)
    return z - qj, ji, jj


def adjust(initial: list[np.ndarray], centres: list[np.ndarray], half_sizes: list[float],
           prior_sigma: list[float | None], matches: list[PairMatch],
           match_sigma: float) -> Adjusted:
    """Solve all corrections together.

    initial: G0_i (3, 3) per image; centres: footprint centres (2,) and half_sizes (plane
    units) per image; prior_sigma: how far (plane units) the pose lets a footprint corner
    move, None for no pose; match_sigma: expected match error in plane units.
    """
    n = len(initial)
    params = np.zeros((n, NPAR))
    q0 = [(apply_h(initial[m.i], m.points_i) - centres[m.i],
           apply_h(initial[m.j], m.points_j) - centres[m.j]) for m in matches]
    prior_w = np.zeros((n, NPAR))
    for k, (sigma, half) in enumerate(zip(prior_sigma, half_sizes, strict=True)):
        if sigma is None:
            s = FREE_SIGMA_FACTOR * half
            prior_w[k] = (np.array([half, half, 1.0, 1.0]) / s) ** 2
        else:
            prior_w[k] = [(half / sigma) ** 2, ROTATION_SIGMA_RAD**-2, sigma**-2, sigma**-2]

    def residuals() -> list[np.ndarray]:
        return [np.linalg.norm(_transfer(params[m.i], params[m.j], qi, qj, centres[m.i],
                                         centres[m.j])[0], axis=1)
                for m, (qi, qj) in zip(matches, q0, strict=True)]

    before = residuals()
    for _ in range(ITERATIONS):
        normal = np.diag(prior_w.ravel())
        rhs = -(prior_w * params).ravel()
        for m, (qi, qj) in zip(matches, q0, strict=True):
            r, ji, jj = _transfer(params[m.i], params[m.j], qi, qj, centres[m.i],
                                  centres[m.j])
            dist = np.linalg.norm(r, axis=1)
            w = np.where(dist <= HUBER_SIGMAS * match_sigma, 1.0,
                         HUBER_SIGMAS * match_sigma / np.maximum(dist, 1e-30))
            w = w / match_sigma**2
            si = slice(NPAR * m.i, NPAR * m.i + NPAR)
            sj = slice(NPAR * m.j, NPAR * m.j + NPAR)
            normal[si, si] += np.einsum("n,nka,nkb->ab", w, ji, ji)
            normal[sj, sj] += np.einsum("n,nka,nkb->ab", w, jj, jj)
            cross = np.einsum("n,nka,nkb->ab", w, ji, jj)
            normal[si, sj] -= cross
            normal[sj, si] -= cross.T
            rhs[si] -= np.einsum("n,nka,nk->a", w, ji, r)
            rhs[sj] += np.einsum("n,nka,nk->a", w, jj, r)
        # OpenCV's Cholesky, not LAPACK's: OpenBLAS wakes its threads even for this
        # 4n x 4n system and they spin afterwards (2-3x the adjustment's CPU, 25-100 ms a
        # solve instead of under 1 ms on a loaded machine); the normal matrix is SPD
        ok, step = cv2.solve(normal, rhs[:, None], flags=cv2.DECOMP_CHOLESKY)
        if not ok:  # not positive definite: cannot happen with the priors, but be exact
            step = np.linalg.solve(normal, rhs)
        step = step.reshape(n, NPAR)
        params += step
        if np.max(np.abs(step[:, 2:4])) < 1e-6 * max(match_sigma, 1e-12):
            break
    maps = tuple(_correction(params[k], centres[k]) @ initial[k] for k in range(n))
    return Adjusted(maps, tuple(before), tuple(residuals()))
