"""plan-mission end to end on the demo config, the real clouds, and the bad inputs."""

import json

import numpy as np
import pytest

from mission.path import read_path_csv
from planner.cli import main
from tests.scenes import CONFIGS, SHARED_DATA, wall_config, wall_scene, write_config, write_ply


@pytest.fixture(scope="module")
def demo_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "plan"
    rc = main(["--config", str(CONFIGS / "demo.yaml"), "--out", str(out), "--plot",
               "--format", "padded", "--dt", "0.2", "--export", "plan", "--export", "geojson"])
    return rc, out


def test_demo_end_to_end(demo_plan):
    rc, out = demo_plan
    assert rc == 0
    assert {p.name for p in out.iterdir()} == {"path.csv", "plan.json", "plan.png",
                                               "path_padded.txt", "mission.plan",
                                               "mission.geojson"}
    doc = json.loads((out / "plan.json").read_text())
    ver = doc["verification"]
    assert ver["passed"] and ver["coverage"] >= 0.995
    assert ver["min_segment_clearance_m"] >= doc["inputs"]["planner"]["clearance_m"]
    assert len(doc["poses"]) >= 24 and not doc["rejected"]
    assert all(v >= 0 for v in ver["min_margins"].values())
    path = read_path_csv(out / "path.csv")
    first, last = path.rows[0], path.rows[-1]
    assert not first.capture and not last.capture
    assert first.position_m == pytest.approx(tuple(doc["inputs"]["start_m"]))
    assert last.position_m == pytest.approx(first.position_m)
    assert sum(r.capture for r in path.rows) == len(doc["poses"])
    assert all(r.hold_s == 1.0 for r in path.rows if r.capture)
    # georeferenced outputs: every row in WGS-84, the .plan with the flight volume as fence
    assert len(doc["georef"]["path_wgs84"]) == len(path.rows)
    qgc = json.loads((out / "mission.plan").read_text())
    assert len(qgc["geoFence"]["polygons"][0]["polygon"]) == 4
    assert sum(i["command"] == 2000 for i in qgc["mission"]["items"]) == len(path.captures)
    padded = (out / "path_padded.txt").read_text().splitlines()
    assert len(padded) > len(path.rows) and len(padded[0].split(",")) == 4
    assert sum(doc["times_s"][k] for k in ("poses", "tour", "paths")) < 2.0


def _bad(tmp_path, capsys, argv):
    out = tmp_path / "out"
    rc = main(argv + ["--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith("plan-mission: error: ") and "\n" not in err
    assert not out.exists()
    return err


def test_bad_inputs(tmp_path, capsys):
    scene = wall_scene(seed=6)
    good = wall_config(tmp_path / "good", scene)
    cloud = tmp_path / "good" / "wall.ply"
    err = _bad(tmp_path, capsys, ["--config", str(good), "--cloud", str(tmp_path / "no.ply")])
    assert "no.ply" in err
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a cloud at all")
    assert "junk.ply" in _bad(tmp_path, capsys, ["--config", str(good), "--cloud", str(junk)])
    budget = write_config(tmp_path / "budget", cloud, (-0.2, -0.1, 0.9), (8.2, 0.1, 7.1),
                          planner={"start_m": [4.0, 8.0, 2.0]}, cloud_extra={"max_points": 1000})
    assert "over the memory budget of max_points = 1,000" in _bad(tmp_path, capsys,
                                                                  ["--config", str(budget)])
    empty = write_config(tmp_path / "empty", cloud, (50, 50, 50), (51, 51, 51),
                         planner={"start_m": [4.0, 8.0, 2.0]})
    assert "no points inside the box" in _bad(tmp_path, capsys, ["--config", str(empty)])
    floor_only = write_config(tmp_path / "noplane", write_ply(
        tmp_path / "blob.ply", np.vstack([np.random.default_rng(0).random((4000, 3)),
                                          [[-5, -5, -5], [5, 5, 5]]])),
        (0, 0, 0), (1, 1, 1), planner={"start_m": [3.0, 3.0, 3.0]})
    assert "no plane" in _bad(tmp_path, capsys, ["--config", str(floor_only)])
    overlap = write_config(tmp_path / "overlap", cloud, (-0.2, -0.1, 0.9), (8.2, 0.1, 7.1),
                           planner={"start_m": [4.0, 8.0, 2.0], "overlap_x": 1.0})
    assert "overlap_x" in _bad(tmp_path, capsys, ["--config", str(overlap)])
    camera = write_config(tmp_path / "camera", cloud, (-0.2, -0.1, 0.9), (8.2, 0.1, 7.1),
                          planner={"start_m": [4.0, 8.0, 2.0], "max_gsd_m": 0.0001})
    assert "impossible camera" in _bad(tmp_path, capsys, ["--config", str(camera)])
    pillar = write_ply(tmp_path / "pillar.ply", wall_scene(seed=6, pillar_xy_m=(4.0, 6.0)).points)
    inside = write_config(tmp_path / "inside", pillar, (-0.2, -0.1, 0.9), (8.2, 0.1, 7.1),
                          planner={"start_m": [4.1, 6.0, 3.0]})
    assert "inside an obstacle" in _bad(tmp_path, capsys, ["--config", str(inside)])


# ------------------------------------------------------------------ the real clouds


def _needs_data():
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real clouds not available: {SHARED_DATA} is absent")


def _rotation_to(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation taking unit a to unit b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(a @ b)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def test_office_wall(tmp_path):
    """The office's back wall, a single Kinect frame at ~5 m: its depth is quantised in
    steps of ~9 cm, so the flat wall (tilted ~7 degrees to the sensor) is a staircase of
    terraces. An inlier distance below half a step (3 cm) fits one terrace, and the
    other terraces, 8-27 cm in front of it, block the views as "clutter" (96-98 %
    coverage, cells rejected for P5): an artefact of the fit, not an occlusion. 6 cm
    holds the staircase: the plane is the wall itself. Cells left without a pose must
    still be reported, never dropped silently."""
    _needs_data()
    # Kinect frame (x right, y down, z forward): up is -y; the back wall is y ~ 5.05
    config = write_config(tmp_path, SHARED_DATA / "pcl_office1.pcd", (-1.2, 4.97, -0.2),
                          (0.7, 5.13, 1.4), cloud_extra={"up_axis": "-y"},
                          planner={"start_m": [0.0, 2.6, 0.3], "clearance_m": 0.3,
                                   "desired_distance_m": 1.6, "min_distance_m": 1.2,
                                   "max_distance_m": 2.2, "voxel_size_m": 0.1,
                                   "ransac_distance_m": 0.06},
                          camera={"focus_distance_m": 1.8})
    out = tmp_path / "plan"
    rc = main(["--config", str(config), "--out", str(out)])
    doc = json.loads((out / "plan.json").read_text())
    assert abs(doc["plane"]["normal"][1]) > 0.99  # the wall stands vertical, faces -y
    assert doc["plane"]["normal"][1] < 0  # toward the start
    assert abs(doc["plane"]["normal"][0]) > 0.05  # the wall, not a terrace facing the sensor
    ver = doc["verification"]
    assert rc == 0 and ver["passed"] and ver["coverage"] >= 0.995
    assert all(v >= 0 for v in ver["min_margins"].values())  # every placed pose is valid
    assert ver["min_segment_clearance_m"] >= 0.3
    assert {r["constraint"] for r in doc["rejected"]} <= {"P1", "P5", "P7"}
    assert all(r["detail"].startswith(f"cell {r['cell']}: ") for r in doc["rejected"])


def test_fragment_rotated_upright(tmp_path):
    _needs_data()
    n = np.array([0.423, -0.121, 0.898])
    n /= np.linalg.norm(n)
    rot = _rotation_to(n, np.array([0.0, 1.0, 0.0]))  # its plane stands vertical, faces +y
    centre = np.array([1.7, 1.87, 1.09])
    matrix = np.eye(4)
    matrix[:3, :3] = rot
    matrix[:3, 3] = -rot @ centre + [0, 0, 2.0]  # plane through (0, 0, 2)
    config = write_config(tmp_path, SHARED_DATA / "open3d_coloredicp_frag_115.ply",
                          (-1.3, -0.1, 0.7), (1.3, 0.1, 3.3),
                          cloud_extra={"transform": matrix.tolist()},
                          planner={"start_m": [0.0, 2.5, 1.5], "clearance_m": 0.3,
                                   "desired_distance_m": 1.2, "min_distance_m": 1.0,
                                   "max_distance_m": 1.6, "voxel_size_m": 0.05,
                                   "ransac_distance_m": 0.02,
                                   "flight_volume_min_m": [-2.5, 0.3, 0.5],
                                   "flight_volume_max_m": [2.5, 3.5, 3.5]},
                          camera={"focus_distance_m": 1.3})
    out = tmp_path / "plan"
    assert main(["--config", str(config), "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert abs(doc["plane"]["normal"][1]) > 0.99
    assert doc["verification"]["coverage"] >= 0.995
    assert len(doc["poses"]) >= 4
