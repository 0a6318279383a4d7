"""Stage 7 on a planned wall: it passes, and each check reports its own failure records."""

import dataclasses

import numpy as np
import pytest

from mission.cloud import read_cloud
from mission.config import load_mission_config
from planner import verify as V
from planner.pipeline import plan_mission
from tests.scenes import wall_config, wall_scene


@pytest.fixture(scope="module")
def wall(tmp_path_factory):
    scene = wall_scene(seed=4)
    config = load_mission_config(wall_config(tmp_path_factory.mktemp("wall"), scene))
    points = read_cloud(config.cloud_path, config.cloud)
    plan = plan_mission(points, config)
    fp = plan.path
    idx = fp.pose[fp.capture]
    views = (plan.poses.poses.view_centre_uv_m[idx], plan.poses.poses.view_half_m[idx])
    return points, config, fp, views


def _verify(wall, waypoints=None, yaw=None, views=True, config=None):
    points, cfg, fp, plan_views = wall
    return V.verify_plan(points, config or cfg,
                         fp.waypoints_m if waypoints is None else waypoints, fp.capture,
                         fp.yaw_rad if yaw is None else yaw, plan_views if views else None)


def test_the_plan_passes_with_and_without_views(wall):
    for views in (True, False):
        result = _verify(wall, views=views)
        assert result.passed, [str(f) for f in result.failures]
        assert result.coverage >= 0.995 and result.components == 1
        assert result.total_points == min(30_000, result.total_points)


def test_an_image_looking_away_fails_with_its_row_and_margins(wall):
    _, _, fp, _ = wall
    rows = np.flatnonzero(fp.capture)
    yaw = fp.yaw_rad.copy()
    yaw[rows[2]] += np.pi
    result = _verify(wall, yaw=yaw)
    mine = [f for f in result.failures if f.subject == "image"]
    assert mine and {f.index for f in mine} == {2}
    assert {f.row for f in mine} == {int(rows[2])}
    assert {"P4", "P6", "P7"} <= {f.constraint for f in mine}
    for f in mine:
        assert f.margin < 0 and f.unit == V.UNITS[f.constraint]
        assert str(f).startswith(f"image 2: {f.constraint} {V.NAMES[f.constraint]} margin ")
    # the rest of the images keep their footprints' overlaps and their own margins
    assert all((v[np.arange(len(v)) != 2] >= -1e-9).all() for v in result.pose_margins.values())


def _with_via_point(wall, after: int, point_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The path with a via-point (no image) inserted after row ``after``."""
    _, _, fp, _ = wall
    i = after + 1
    return (np.insert(fp.waypoints_m, i, point_m, axis=0), np.insert(fp.capture, i, False),
            np.insert(fp.yaw_rad, i, fp.yaw_rad[after]))


def test_a_via_point_near_the_wall_fails_clearance_on_both_segments(wall):
    points, cfg, _, views = wall
    waypoints, capture, yaw = _with_via_point(wall, 8, [2.0, 0.2, 3.0])  # 0.2 m off y = 0
    result = V.verify_plan(points, cfg, waypoints, capture, yaw, views)
    # (it is also outside the default flight volume: the wall bounds the cloud)
    assert {(f.constraint, f.subject, f.index) for f in result.failures} == {
        ("P1", "segment", 8), ("P1", "segment", 9), ("volume", "row", 9)}
    seg = [f for f in result.failures if f.subject == "segment"]
    assert {f.index for f in seg} == {8, 9} and {f.row for f in seg} == {9, 10}
    limit = cfg.planner.clearance_m
    for f in seg:
        assert f.unit == "m"
        assert f.margin == pytest.approx(result.segment_clearance_m[f.index] - limit)
        assert -limit <= f.margin < -0.25


def test_a_row_outside_the_flight_volume_is_a_row_failure(wall):
    points, cfg, _, views = wall
    waypoints, capture, yaw = _with_via_point(wall, 8, [3.0, 6.0, 30.0])  # above the ceiling
    result = V.verify_plan(points, cfg, waypoints, capture, yaw, views)
    out = [f for f in result.failures if f.constraint == "volume"]
    assert len(out) == 1 and out[0].subject == "row" and out[0].index == out[0].row == 9
    # default volume: the cloud's bounds (ceiling at 9 m) less the clearance
    assert out[0].margin == pytest.approx(points[:, 2].max() - cfg.planner.clearance_m - 30.0)
    assert out[0].unit == "m" and cfg.planner.flight_volume_max_m is None


def test_dropping_images_fails_overlap_groups_and_coverage(wall):
    points, cfg, fp, views = wall
    rows = np.flatnonzero(fp.capture)
    keep = np.ones(len(fp.waypoints_m), dtype=bool)
    keep[rows] = False
    keep[rows[[0, 11]]] = True  # two images far apart remain (x 5.0, z 1.7 and x 0.9, z 6.3)
    capture = fp.capture[keep]
    picked = np.isin(rows, np.flatnonzero(keep))
    result = V.verify_plan(points, cfg, fp.waypoints_m[keep], capture, fp.yaw_rad[keep],
                           (views[0][picked], views[1][picked]))
    by = {(f.constraint, f.subject) for f in result.failures}
    assert ("P6", "image") in by and ("P8", "plan") in by and ("coverage", "plan") in by
    groups = next(f for f in result.failures if f.constraint == "P8")
    assert groups.margin == 1 - result.components and result.components == 2
    cover = next(f for f in result.failures if f.constraint == "coverage")
    assert cover.index is None and cover.row is None
    assert cover.margin == pytest.approx(result.coverage - 0.995)
    assert result.coverage < 0.5


def test_each_check_is_its_own_function(wall):
    points, cfg, fp, views = wall
    settings = V.VerifySettings()
    ctx = V._context(points, cfg, fp.waypoints_m, fp.capture, fp.yaw_rad, settings)
    seg, failures = V.check_segments(ctx, fp.waypoints_m)
    assert len(seg) == len(fp.waypoints_m) - 1 and not failures
    assert not V.check_flight_volume(ctx, fp.waypoints_m)
    margins, failures = V.check_images(ctx, views)
    assert set(margins) == {"P1", "P2", "P3", "P4", "P5", "P7"} and not failures
    foot, ok, groups, failures = V.check_overlap(ctx)
    assert foot.shape == (int(fp.capture.sum()), 4) and ok.all() and groups == 1
    coverage, covered, tested, failures = V.check_coverage(ctx, settings)
    assert covered / tested == coverage and not failures
    tight = dataclasses.replace(settings, required_coverage=1.0 + 1e-6)
    assert V.check_coverage(ctx, tight)[3][0].constraint == "coverage"


def test_the_sampled_coverage_is_within_its_stated_error(wall):
    points, cfg, fp, views = wall
    rows = np.flatnonzero(fp.capture)
    keep = np.ones(len(fp.waypoints_m), dtype=bool)
    keep[rows[::2]] = False  # every other image: partial coverage
    picked = np.isin(rows, np.flatnonzero(keep))
    args = (points, cfg, fp.waypoints_m[keep], fp.capture[keep], fp.yaw_rad[keep],
            (views[0][picked], views[1][picked]))
    full = V.verify_plan(*args, settings=V.VerifySettings(coverage_points=10**9))
    assert full.coverage_error == 0.0 and 0.3 < full.coverage < 0.99
    for seed in range(3):
        sampled = V.verify_plan(*args, settings=V.VerifySettings(coverage_points=3000,
                                                                  seed=seed))
        assert sampled.total_points == 3000 and 0.005 < sampled.coverage_error < 0.05
        assert abs(sampled.coverage - full.coverage) <= sampled.coverage_error


def test_a_borderline_coverage_is_measured_on_every_point(wall):
    points, cfg, fp, views = wall
    settings = V.VerifySettings(coverage_points=3000)
    ctx = V._context(points, cfg, fp.waypoints_m, fp.capture, fp.yaw_rad, settings)
    coverage, covered, tested, _ = V.check_coverage(ctx, settings)
    assert tested == 3000
    near = dataclasses.replace(settings, required_coverage=coverage)  # right at the verdict
    coverage, covered, tested, _ = V.check_coverage(ctx, near)
    assert tested == len(ctx.inliers) > 3000
