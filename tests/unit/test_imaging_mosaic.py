"""stitch-mosaic's parts on known answers: the joint adjustment recovers known footprint
errors without drifting, and bad input gets one line naming the file and exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from imaging.adjust import adjust, apply_h
from imaging.exif import write_jpeg
from imaging.features import PairMatch, two_nearest

ROOT = Path(__file__).resolve().parents[2]


def _shifted(dx: float, dy: float) -> np.ndarray:
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def test_adjustment_recovers_a_row_without_pile_up():
    # five 1 m photos in a row, 0.6 m apart; true map: px/1000 + 0.6 k. The logged poses
    # are off by known shifts; matches between neighbours are exact.
    rng = np.random.default_rng(1)
    errors = np.array([[0.0, 0.0], [0.03, -0.02], [-0.02, 0.01], [0.025, 0.02], [-0.01, -0.03]])
    true = [np.diag([1e-3, 1e-3, 1.0]) @ _shifted(600.0 * k, 0.0) for k in range(5)]
    initial = [_shifted(*errors[k]) @ true[k] for k in range(5)]
    matches = []
    for k in range(4):
        pi = rng.uniform([600, 0], [1000, 1000], (60, 2))
        pj = pi - (600.0, 0.0)
        matches.append(PairMatch(k, k + 1, pi, pj, np.eye(3), 60))
    centres = [apply_h(g, np.array([[500.0, 500.0]]))[0] for g in initial]
    result = adjust(initial, centres, [0.5] * 5, [0.05] * 5, matches, 1e-4)
    after = [apply_h(g, np.array([[500.0, 500.0]]))[0] for g in result.maps]
    truth = [apply_h(g, np.array([[500.0, 500.0]]))[0] for g in true]
    offsets = np.array(after) - np.array(truth)
    # the overlaps agree afterwards, and what is left of the pose errors is what the poses
    # say together (their mean and trend), far below any single pose's error
    assert max(r.max() for r in result.residual_after) < 1e-4
    np.testing.assert_allclose(offsets.mean(axis=0), errors.mean(axis=0), atol=2e-3)
    assert np.abs(offsets).max() < 0.3 * np.abs(errors).max()
    assert max(r.max() for r in result.residual_before) > 0.02


def _stitch(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "imaging.stitch_cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def _one_error_line(done: subprocess.CompletedProcess, name: str) -> None:
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stitch-mosaic: error: "), done.stderr
    assert name in lines[0]
    assert "Traceback" not in done.stderr


def test_a_folder_without_images(tmp_path: Path):
    (tmp_path / "notes.txt").write_text("no photos here")
    done = _stitch(str(tmp_path), "-o", str(tmp_path / "out"))
    _one_error_line(done, str(tmp_path))
    assert "no images" in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_corrupt_image_is_named(tmp_path: Path):
    rng = np.random.default_rng(0)
    write_jpeg(tmp_path / "IMG_0000.jpg", rng.integers(0, 255, (300, 400, 3), np.uint8),
               0.0246, 3.3e-5, 8.0, None)
    (tmp_path / "IMG_0001.jpg").write_bytes(b"\xff\xd8 this is not a JPEG")
    done = _stitch(str(tmp_path), "-o", str(tmp_path / "out"))
    _one_error_line(done, "IMG_0001.jpg")
    assert "corrupt" in done.stderr


def test_an_image_with_no_pose_and_no_overlap_is_named(tmp_path: Path):
    rng = np.random.default_rng(0)
    for k in range(2):  # two unrelated noise pictures: features, but nothing in common
        write_jpeg(tmp_path / f"IMG_000{k}.jpg", rng.integers(0, 255, (300, 400, 3), np.uint8),
                   0.0246, 3.3e-5, 8.0, None)
    done = _stitch(str(tmp_path), "-o", str(tmp_path / "out"))
    assert done.returncode == 2
    _one_error_line(done, "IMG_000")
    assert "no overlap" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, text", [(["--gsd", "0"], "--gsd"),
                                        (["--format", "jpeg"], "--format")])
def test_bad_options(tmp_path: Path, args: list[str], text: str):
    write_jpeg(tmp_path / "IMG_0000.jpg", np.zeros((30, 40, 3), np.uint8), 0.0246, 3.3e-5,
               8.0, None)
    done = _stitch(str(tmp_path), *args, "-o", str(tmp_path / "out"))
    _one_error_line(done, text)


def test_render_images_needs_a_dry_run_log(tmp_path: Path):
    done = subprocess.run([sys.executable, "-m", "imaging.render_cli", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"render-images: error: {tmp_path / 'sim_state.jsonl'}: missing (render-images needs a "
        "fly-mission --dry-run log directory)"]
    assert not (tmp_path / "images").exists()


def test_two_nearest_is_bfmatcher_to_the_bit():
    # the matrix-product matcher against OpenCV's brute force on real SIFT descriptors
    rng = np.random.default_rng(3)
    base = cv2.GaussianBlur(rng.integers(0, 255, (480, 640), np.uint8), (0, 0), 2.0)
    moved = np.roll(base, (7, 11), axis=(0, 1))
    sift = cv2.SIFT_create(nfeatures=1500)
    _, query = sift.detectAndCompute(base, None)
    _, train = sift.detectAndCompute(moved, None)
    assert len(query) > 300 and len(train) > 300
    nearest, first, second = two_nearest(query, train)
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(query, train, k=2)
    assert np.array_equal(nearest, [m[0].trainIdx for m in knn])
    assert np.array_equal(first, np.float32([m[0].distance for m in knn]))
    assert np.array_equal(second, np.float32([m[1].distance for m in knn]))
