"""Stage 3 on known scenes: margins of a clear wall; a pillar that must block a pose; the
re-cut rung around a pillar."""

import numpy as np
import pytest

from mission.cloud import read_cloud
from mission.config import load_mission_config
from planner import constraints as C
from planner.cells import members_of
from planner.grid import rays_blocked
from planner.output import path_pitch_rad
from planner.pipeline import plan_mission
from planner.poses import RECUT, CandidateLattice
from planner.verify import verify_plan
from tests.scenes import wall_config, wall_scene


@pytest.fixture(scope="module")
def clear_plan(tmp_path_factory):
    scene = wall_scene(seed=4)
    config = load_mission_config(wall_config(tmp_path_factory.mktemp("wall"), scene))
    return plan_mission(read_cloud(config.cloud_path, config.cloud), config), config


def test_every_cell_gets_a_feasible_pose(clear_plan):
    plan, config = clear_plan
    poses = plan.poses.poses
    assert len(poses) == len(plan.cells) == 16 and not plan.poses.rejected
    for name in C.NAMES:
        assert (poses.margins[name] >= -1e-9).all(), name
    p = config.planner
    assert (poses.distance_m >= p.desired_distance_m - 1e-9).all()
    assert (poses.distance_m <= p.max_distance_m + 1e-9).all()
    # square-on wall: facing -y
    assert np.allclose(poses.yaw_rad, -np.pi / 2, atol=0.2)


def test_pillar_blocks_the_square_on_pose(tmp_path):
    scene = wall_scene(seed=5, pillar_xy_m=(1.03, 2.5))
    config = load_mission_config(wall_config(tmp_path, scene))
    points = read_cloud(config.cloud_path, config.cloud)
    plan = plan_mission(points, config)
    cells = plan.cells
    # the cell straight behind the pillar, seen square-on at the working distance
    cell = int(np.argmin(np.abs(cells.centre_uv_m[:, 0] - (plan.plane.to_plane(
        np.array([[1.03, 0, 3.0]]))[0, 0])) + np.abs(cells.centre_uv_m[:, 1] - 0.0)))
    naive = plan.plane.to_world(cells.centre_uv_m[cell:cell + 1],
                                config.planner.desired_distance_m)
    targets = plan.plane.to_world(plan.samples.uv_m[cells.samples_of(cell)])
    hidden = rays_blocked(plan.grid, np.repeat(naive, len(targets), 0), targets, 0.12, 0.015)
    assert hidden.mean() > 0.05  # the pillar hides part of the cell from there
    mine = np.flatnonzero(plan.poses.poses.cell == cell)
    fixed = any(f.cell == cell for f in plan.poses.fixes)
    assert len(mine) >= 1 or any(r.cell == cell for r in plan.poses.rejected)
    if len(mine):
        assert (plan.poses.poses.margins["P5"][mine] >= 0).all()
        assert (plan.poses.poses.margins["P1"][mine] >= 0).all()
        moved = np.linalg.norm(plan.poses.poses.position_m[mine] - naive, axis=1).min()
        assert moved > 0.05 or fixed


def test_recut_views_around_a_pillar_instead_of_rejecting(tmp_path):
    """A floor-to-ceiling pillar 1.5 m in front of the wall hides a vertical strip of
    every cell behind it from every pose: without the re-cut (and no split) those cells
    are rejected for P5; re-cut, each keeps the part its best pose sees and the rest gets
    its own view, and the verification on the actual images passes."""
    scene = wall_scene(seed=5, pillar_xy_m=(2.0, 1.5))
    config = load_mission_config(wall_config(tmp_path, scene))
    points = read_cloud(config.cloud_path, config.cloud)
    bare = plan_mission(points, config, CandidateLattice(split_depth=0, recut_depth=0))
    assert {r.constraint for r in bare.poses.rejected} == {"P5"}
    stuck = {r.cell for r in bare.poses.rejected}
    plan = plan_mission(points, config, CandidateLattice(split_depth=0))
    poses = plan.poses.poses
    assert not plan.poses.rejected
    assert {f.cell for f in plan.poses.fixes} == stuck
    assert (plan.poses.rung[np.isin(poses.cell, list(stuck))] == RECUT).all()
    assert (poses.margins["P5"] >= 0).all()
    for cell in stuck:  # the cell's samples are all in some view of it
        mine = np.flatnonzero(poses.cell == cell)
        _, members = members_of(plan.samples, poses.view_centre_uv_m[mine],
                                poses.view_half_m[mine])
        assert set(plan.cells.samples_of(cell)) <= set(members)
    fp = plan.path
    idx = fp.pose[fp.capture]
    ver = verify_plan(points, config, fp.waypoints_m, fp.capture, fp.yaw_rad,
                      (poses.view_centre_uv_m[idx], poses.view_half_m[idx]),
                      pitch_rad=path_pitch_rad(plan))
    assert ver.passed, ver.failures[:3]
