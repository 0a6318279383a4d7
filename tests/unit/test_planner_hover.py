"""The planner keeps the vehicle's hover error as a capture margin (issue 9, "position
errors feed back"): worked numbers for the grown views, the margin's source, the demo
plan against it, and the plan with the margin 0 exactly as before."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from mission.cloud import read_cloud
from mission.config import load_camera, load_mission_config, load_planner_params
from mission.errors import ConfigError
from mission.margins import CaptureMargins
from mission.path import read_path_csv
from planner import constraints as C
from planner.cli import main
from planner.output import capture_margins_m
from planner.pipeline import hover_margin_m, plan_mission
from planner.plane import Plane
from planner.poses import SQUARE, CandidateLattice, _candidates, _Targets
from planner.report import _tolerance_text
from tests.numbers import assert_same_numbers
from tests.scenes import wall_config, wall_scene

DATA = Path(__file__).resolve().parents[1] / "data"
CONFIGS = Path(__file__).resolve().parents[2] / "configs"
TAN_H = math.tan(math.radians(15))  # camera.yaml: hfov 30 deg
TAN_V = TAN_H * 3000 / 4000  # 4000 x 3000 px


def _wall() -> Plane:
    """The plane y = 0 facing -y (u = +x along the wall, v = +z up)."""
    return Plane(np.zeros(3), np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]),
                 np.array([0.0, 0.0, 1.0]), np.zeros(0, np.int64), np.zeros((0, 2)), 0.0, 0)


def _one_cell(half_u: float, half_v: float) -> _Targets:
    one = np.zeros(1, np.int64)
    return _Targets(np.zeros((1, 2)), np.array([[half_u, half_v]]), np.array([0, 0]),
                    np.zeros(0, np.int64), one, np.full(1, SQUARE), one, one)


def test_tolerance_is_the_smaller_of_p7_and_the_clearance_left() -> None:
    """P7 0.30 m with P1 0.05 m (+ the 0.20 m step: 0.25 m beyond clearance_m) -> 0.25;
    P7 0.10 m with P1 0.40 m -> 0.10."""
    got = C.capture_tolerance_m(np.array([0.30, 0.10]), np.array([0.05, 0.40]), 0.20)
    assert got == pytest.approx([0.25, 0.10])


def test_radius_is_the_worst_direction_of_the_per_axis_margins() -> None:
    """capture_radius_m is CaptureMargins.radius_m over arrays (along, up, depth, clear):
    along 0.3 with depth 0.4 holds 1 / hypot(1 / 0.3, 1 / 0.4) = 0.12 / 0.5 = 0.24 m (up
    0.6 with it 0.333 m); the same with up 0.3 binding; clearance 0.25 m below both
    pairs; the demo's full cell at 6.5 m (up 0.2008 m, depth 0.999 m: the footprint's
    shrinking, 0.2008 / tan(vfov / 2)) 0.1969 m, though its tolerance is 0.2008 m. A
    margin <= 0 gives the pair's smaller one: broken candidates rank below all others."""
    rows = np.array([[0.3, 0.6, 0.4, 1.0], [0.6, 0.3, 0.4, 1.0], [0.8, 0.9, 3.0, 0.25],
                     [0.2679, 0.2008, 0.999, 0.6464]])
    got = C.capture_radius_m(rows)
    assert got == pytest.approx([0.24, 0.24, 0.25, 0.19686], abs=1e-5)
    assert got == pytest.approx([CaptureMargins(*row).radius_m() for row in rows], rel=1e-12)
    broken = C.capture_radius_m(np.array([[-0.05, 0.3, 1.0, 0.5], [0.3, 0.2, -0.1, 0.5],
                                          [0.3, 0.2, 1.0, -0.02]]))
    assert broken == pytest.approx([-0.05, -0.1, -0.02])


def test_the_planner_keeps_the_margin_in_the_worst_direction(tmp_path) -> None:
    """A clear wall (16 cells cut for 5.5 m) with max_distance_m 7.5 m: for a 0.36 m
    hover margin every pose holds 0.36 m in its worst direction (the capture radius, as
    check-mission judges it; ranked by the scalar tolerance the planner took poses of
    tolerance 0.374 m holding only 0.353 m). For 0.38 m no candidate holds it (the
    radius peaks at 0.370 m, where the resolution's depth margin shrinks faster than the
    image margins grow): each cell takes its largest radius, 0.370 m (the tolerance's
    ranking: 0.362 m)."""
    scene = wall_scene(seed=4)
    points = None
    for hover, best in ((0.36, None), (0.38, 0.3699)):
        config = load_mission_config(wall_config(tmp_path / str(hover), scene,
                                                 hover_margin_m=hover, max_distance_m=7.5))
        if points is None:
            points = read_cloud(config.cloud_path, config.cloud)
        plan = plan_mission(points, config)
        assert len(plan.poses.poses) == 16 and not plan.poses.rejected
        radius = [CaptureMargins(*row).radius_m() for row in capture_margins_m(plan)]
        if best is None:
            assert min(radius) >= hover - 1e-9, min(radius)
        else:
            assert min(radius) == pytest.approx(best, abs=1e-4)


def test_grown_view_sets_the_distance_where_the_image_holds_the_margin() -> None:
    """A 2.0 x 1.5 m cell, hfov 30 deg (tan 0.2679; 4:3, vertical tan 0.2010), margin
    0.2 m: the image must hold 2.4 x 1.9 m, so the nearest candidate stands
    max(1.2 / 0.2679, 0.95 / 0.2010) = 4.727 m off, where the centred image is
    2.533 x 1.900 m: P7 = min(0.267, 0.200) = 0.200 m. Without the margin the nearest
    is min_distance_m 4.0 m (the cell alone needs 3.73 m): P7 = min(0.072, 0.054)."""
    camera = load_camera(CONFIGS / "camera.yaml")
    params = dataclasses.replace(load_planner_params(CONFIGS / "planner.yaml"),
                                 min_distance_m=4.0, max_distance_m=6.5)
    plane, cell = _wall(), _one_cell(1.0, 0.75)
    corners = np.array([[[-1.0, 0, -0.75], [1.0, 0, -0.75], [1.0, 0, 0.75],
                         [-1.0, 0, 0.75]]])
    expected = {0.0: (4.0, min(4.0 * TAN_H - 1.0, 4.0 * TAN_V - 0.75)),
                0.2: (0.95 / TAN_V, 0.2)}
    assert expected[0.2][0] == pytest.approx(4.7273, abs=1e-4)
    assert expected[0.0][1] == pytest.approx(0.0538, abs=1e-4)
    for margin, (distance, p7) in expected.items():
        pos, owner, dist, tilted = _candidates(plane, cell, camera, params,
                                               CandidateLattice(), margin)
        assert not tilted.any() and (owner == 0).all()
        assert dist.min() == pytest.approx(distance, rel=1e-5)
        assert dist.max() == pytest.approx(6.5)
        centred = np.flatnonzero((np.abs(pos[:, 0]) < 1e-12) & (np.abs(pos[:, 2]) < 1e-12)
                                 & (np.abs(dist - distance) < 1e-3))
        assert len(centred) == 1
        yaw = C.yaw_facing(pos[centred], np.zeros((1, 3)))
        got = C.p7_cell_margin(pos[centred], yaw, corners, plane.normal, camera)
        assert got[0] == pytest.approx(p7, abs=1e-5)
        # the shifts stay within the slack the grown view leaves: at 6.5 m the image is
        # 3.484 x 2.613 m, so the camera moves at most 3.484 / 2 - 1.2 = 0.542 m along u
        assert np.abs(pos[:, 0]).max() == pytest.approx(6.5 * TAN_H - 1.0 - margin)


def test_the_margin_comes_from_the_vehicle_unless_the_planner_gives_one(tmp_path) -> None:
    """planner.yaml's hover_margin_m null (the default): the vehicle's
    expected_hover_error_m, the number check-mission and fly-mission hold the plan's
    tolerances against; a number overrides it; a negative one is refused by name."""
    demo = load_mission_config(CONFIGS / "demo.yaml")
    assert demo.planner.hover_margin_m is None
    assert hover_margin_m(demo) == demo.vehicle.expected_hover_error_m == 0.2
    assert hover_margin_m(dataclasses.replace(demo, planner=dataclasses.replace(
        demo.planner, hover_margin_m=0.3))) == 0.3
    bad = tmp_path / "planner.yaml"
    bad.write_text(re.sub(r"(?m)^hover_margin_m:.*$", "hover_margin_m: -0.1",
                          (CONFIGS / "planner.yaml").read_text()))
    with pytest.raises(ConfigError, match="key 'hover_margin_m': -0.1 is out of range"):
        load_planner_params(bad)


def _demo_config(tmp_path: Path, hover_margin: str) -> Path:
    configs = tmp_path / "configs"
    shutil.copytree(CONFIGS, configs)
    planner = configs / "planner.yaml"
    text, count = re.subn(r"(?m)^hover_margin_m:.*$", f"hover_margin_m: {hover_margin}",
                          planner.read_text())
    assert count == 1
    planner.write_text(text)
    return configs / "demo.yaml"


def test_margin_zero_plans_the_demo_exactly_as_before(tmp_path) -> None:
    """hover_margin_m 0: main 998de49's demo plan (tests/data, planned before the
    margin existed, with the same vehicle.yaml): path.csv byte for byte in its columns
    (tolerances included; the per-axis margin columns came later), every pose with its
    margins and cost, the fixes and the tour."""
    out = tmp_path / "plan"
    assert main(["--config", str(_demo_config(tmp_path, "0.0")), "--out", str(out)]) == 0
    seven = "".join(",".join(line.split(",")[:7]) + "\n"
                    for line in (out / "path.csv").read_text().splitlines())
    assert seven == (DATA / "demo_998de49_path.csv").read_text()
    want = json.loads((DATA / "demo_998de49_plan.json").read_text())
    got = json.loads((out / "plan.json").read_text())
    assert_same_numbers([{k: p[k] for k in want["poses"][0]} for p in got["poses"]],
                        want["poses"], "poses")
    assert_same_numbers(got["fixes"], want["fixes"], "fixes")
    assert_same_numbers(got["rejected"], want["rejected"], "rejected")
    assert got["tour"]["order"] == want["tour_order"]
    assert_same_numbers(got["path"]["length_m"], want["path_length_m"], "path length")
    assert got["hover"]["margin_m"] == 0.0 and got["hover"]["below"] == []


@pytest.fixture(scope="module")
def demo(demo_plan_once) -> tuple[Path, str]:
    """The default demo plan, and what plan-mission printed on stderr (the session's one
    run of it: tests/conftest.py)."""
    return demo_plan_once.out, demo_plan_once.stderr


def test_demo_captures_keep_the_hover_error_or_are_named(demo: tuple[Path, str]) -> None:
    """Every capture's tolerance_m in path.csv is at least the vehicle's 0.2 m except at
    most 7 (5 of them within 1 cm of it, one a sub-view beside the chandelier; before
    the margin 10 of 32 were below, the tightest 0.09 m), and plan.json's
    ``hover.below`` names every capture a 0.2 m error in its worst direction puts beyond
    its margins (pose, path row, tolerance, radius, use), as check-mission judges
    path.csv: those 7 and 14 more whose vertical margin of 0.2008 m holds, with the
    footprint's shrinking toward the wall, only 0.197 m (use 1.016; no view of those
    full cells within max_distance_m holds more, and the planner's ranking is that
    radius, so it takes their best)."""
    out, err = demo
    doc = json.loads((out / "plan.json").read_text())
    path = read_path_csv(out / "path.csv")
    hover = doc["hover"]
    assert hover["margin_m"] == 0.2 and hover["from"] == "vehicle expected_hover_error_m"
    below = {b["path_row"]: b for b in hover["below"]}
    for row in path.captures:
        r = path.rows[row]
        use = r.margins.worst_use(0.2)
        if row in below:
            assert r.tolerance_m == pytest.approx(below[row]["tolerance_m"], abs=1e-4)
            assert below[row]["radius_m"] == pytest.approx(r.margins.radius_m(), abs=1e-4)
            assert use == pytest.approx(below[row]["use"], abs=1e-4) and use > 1
        else:
            assert r.tolerance_m >= 0.2 and use <= 1, f"row {row}: use {use} is not named"
    scalar = {row for row in path.captures if path.rows[row].tolerance_m < 0.2}
    assert scalar <= set(below) and len(scalar) <= 7
    assert min(b["tolerance_m"] for b in below.values()) >= 0.15
    assert sum(b["tolerance_m"] < 0.19 for b in below.values()) <= 1
    assert sum(b["use"] > 1.05 for b in below.values()) <= 1
    assert max(b["use"] for b in below.values()) == pytest.approx(1.33, abs=0.01)
    assert [p["tolerance_m"] for p in doc["poses"]] == pytest.approx(
        [path.rows[r].tolerance_m for r in sorted(path.captures,
                                                   key=lambda r: _pose_of(doc, path, r))],
        abs=1e-4)
    ver = doc["verification"]
    assert ver["passed"] and ver["coverage"] >= 0.999
    fixes = [f for f in doc["fixes"] if "for the hover margin" in f["outcome"]]
    assert fixes, "some cell was split to keep the margin"
    summary = _tolerance_text(hover, len(path.captures))
    assert (f"{len(below)} of {len(path.captures)} below the hover margin 0.20 m in the "
            "worst direction") in summary
    assert all(f"{b['pose']} ({b['radius_m']:.3f} m)" in summary for b in hover["below"][:6])
    assert (f"{len(below)} of {len(path.captures)} captures allow less position error in "
            "their worst direction") in err


def _pose_of(doc: dict, path, row: int) -> int:
    """The pose a capture row photographs (its planned position is the pose's)."""
    position = np.array(path.rows[row].position_m)
    return int(np.argmin([np.linalg.norm(np.array(p["position_m"]) - position)
                          for p in doc["poses"]]))
