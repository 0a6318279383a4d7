"""The simulated camera: projection worked examples, the analytic church render against
what its geometry says, depth-of-field blur, EXIF, and splatting of coloured clouds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from imaging.church_render import build_atlas, load_church, render_church
from imaging.exif import read_gps, read_optics, write_jpeg
from imaging.optics import blur_diameter_px
from imaging.pinhole import CameraPose, Intrinsics, PlaneFrame, plane_to_image, project
from imaging.splat import point_spacing_m, render_cloud
from mission.config import Camera
from scenes.church import META_NAME, TEXTURE_NAME, Window

ROOT = Path(__file__).resolve().parents[2]
SCAN = ROOT.parent / "shared" / "data" / "open3d_coloredicp_frag_115.ply"
INTR = Intrinsics(400, 300, 1000.0, 3.3e-5)
CAMERA = Camera(image_width_px=4000, image_height_px=3000, sensor_width_m=0.0132,
                hfov_rad=None, focal_length_m=0.0246, focus_distance_m=5.5, f_number=8.0,
                circle_of_confusion_m=1.1e-5)


def test_a_known_point_lands_on_a_known_pixel():
    pose = CameraPose(12.0, 6.0, 5.0, -math.pi / 2)  # looking at the wall y = 0
    pts = np.array([[12.0, 0.0, 5.0], [11.0, 0.0, 5.0], [12.0, 0.0, 6.0], [12.0, 9.0, 5.0]])
    pix, depth = project(pts, pose, INTR)
    c = ((INTR.width_px - 1) / 2, (INTR.height_px - 1) / 2)
    np.testing.assert_allclose(pix[0], c)
    # facing -y, +x is on the left: x = 11 is 1 m to the right at 6 m
    np.testing.assert_allclose(pix[1], (c[0] + 1000.0 / 6.0, c[1]))
    np.testing.assert_allclose(pix[2], (c[0], c[1] - 1000.0 / 6.0))  # up is row - ...
    np.testing.assert_allclose(depth[:3], 6.0)
    assert depth[3] < 0  # behind the camera


def test_pitch_tilts_the_view_up():
    pose = CameraPose(0.0, 0.0, 0.0, 0.0, pitch_rad=math.radians(10))
    ahead = np.array([[math.cos(math.radians(10)), 0.0, math.sin(math.radians(10))]]) * 5
    pix, depth = project(ahead, pose, INTR)
    np.testing.assert_allclose(pix[0], ((INTR.width_px - 1) / 2, (INTR.height_px - 1) / 2),
                               atol=1e-9)
    np.testing.assert_allclose(depth, 5.0)
    level = np.array([[5.0, 0.0, 0.0]])  # a level point is now below the centre
    assert project(level, pose, INTR)[0][0, 1] > (INTR.height_px - 1) / 2 + 100


def test_plane_homography_agrees_with_projection():
    pose = CameraPose(3.0, 7.0, 2.0, -1.4, 0.05)
    plane = PlaneFrame((1.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    ab = np.array([[0.3, 0.2], [2.0, 1.5], [-1.0, 0.7]])
    h = plane_to_image(plane, pose, INTR)
    q = np.column_stack((ab, np.ones(3))) @ h.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:], project(plane.to_world(ab), pose, INTR)[0])


def test_blur_is_zero_in_focus_and_grows_out_of_it():
    pitch = CAMERA.pixel_pitch_m
    d = blur_diameter_px(np.array([5.5, 3.0, 11.0]), CAMERA, pitch)
    f, n, s = 0.0246, 8.0, 5.5
    expected = f * f / (n * (s - f)) * abs(3.0 - s) / 3.0 / pitch
    assert d[0] == pytest.approx(0.0, abs=1e-12)
    assert d[1] == pytest.approx(expected)
    assert d[2] > 0


def test_exif_round_trip(tmp_path: Path):
    from datetime import UTC, datetime

    taken = datetime(2026, 12, 15, 10, 20, 30, tzinfo=UTC)
    write_jpeg(tmp_path / "a.jpg", np.zeros((30, 40, 3), np.uint8), 0.0246, 3.3e-6, 8.0, taken)
    optics = read_optics(tmp_path / "a.jpg")
    assert optics.focal_length_m == pytest.approx(0.0246)
    assert optics.pixel_pitch_m == pytest.approx(3.3e-6, rel=1e-4)
    assert (optics.width_px, optics.height_px) == (40, 30)
    assert optics.taken == datetime(2026, 12, 15, 10, 20, 30)
    assert read_gps(tmp_path / "a.jpg") is None  # no georef, no GPS tags


@pytest.mark.parametrize("datum", ["amsl", "ellipsoid"])
def test_gps_exif_of_a_capture_reads_back_where_georef_puts_it(tmp_path: Path, datum: str):
    """render-images' GPS tags: the capture's true pose through mission/georef.py, read
    back with Pillow within 1e-6 deg (a bearing of 30 deg, a site east of Greenwich and
    one south-west of it, below sea level)."""
    from imaging.captures import Capture
    from imaging.render_cli import gps_position
    from mission.config import Georeference
    from mission.georef import Georef

    for lat, lon, alt in ((49.5938, 17.2509, 219.0), (-33.8688, -70.6693, -12.5)):
        georef = Georef.from_config(Georeference(
            origin_lat_deg=lat, origin_lon_deg=lon, origin_alt_m=alt,
            x_bearing_rad=math.radians(30.0), altitude_datum=datum), "test")
        capture = Capture(image_index=3, t_s=1.0, true_pose=CameraPose(12.0, -4.5, 3.25, 0.7),
                          logged_pose=None, confirmed=True, wall_time=None)
        gps = gps_position(georef, capture)
        write_jpeg(tmp_path / "g.jpg", np.zeros((8, 8, 3), np.uint8), 0.02, 3e-6, 4.0, None,
                   gps)
        got = read_gps(tmp_path / "g.jpg")
        want = georef.to_wgs84(np.array([[12.0, -4.5, 3.25]]))[0]
        assert abs(got.lla[0] - want[0]) < 1e-6 and abs(got.lla[1] - want[1]) < 1e-6
        assert got.lla[2] == pytest.approx(want[2], abs=1e-3)
        assert got.ellipsoidal == (datum == "ellipsoid")
        bearing = float(georef.bearing_rad(0.7))  # 30 deg - 0.7 rad
        assert math.cos(got.bearing_rad - bearing) == pytest.approx(1.0, abs=1e-8)
    assert gps_position(None, capture) is None


def _tiny_church(tmp_path: Path) -> Path:
    """A known-answer church: one 1 m x 2 m window, a four-colour texture, a thin pillar."""
    win = Window(0.0, 1.0, 1.0, 3.0, -0.3, 10.0)  # spring above the top: a rectangle
    meta = {"nave": {"min_m": [-5.0, 0.0, 0.0], "max_m": [5.0, 10.0, 6.0]},
            "windows": [{k: getattr(win, k) for k in win.__slots__}],
            "obstacles": {"pillars": [{"start_m": [0.15, 2.0, 0.0], "end_m": [0.15, 2.0, 6.0],
                                       "radius_m": 0.05}],
                          "chandelier_rods": [], "pews": [],
                          "chandelier_ring": {"center_m": [0.0, 9.0, 5.9],
                                              "major_radius_m": 0.1, "minor_radius_m": 0.01}}}
    (tmp_path / META_NAME).write_text(json.dumps(meta))
    tex = np.zeros((20, 10, 3), np.uint8)
    tex[:10, :5] = (255, 0, 0)
    tex[:10, 5:] = (0, 255, 0)
    tex[10:, :5] = (0, 0, 255)
    tex[10:, 5:] = (255, 255, 0)
    cv2.imwrite(str(tmp_path / TEXTURE_NAME), cv2.cvtColor(tex, cv2.COLOR_RGB2BGR))
    return tmp_path


def test_render_matches_the_analytic_scene(tmp_path: Path):
    model = load_church(_tiny_church(tmp_path))
    atlas = build_atlas(model, (-5.0, 5.0), (0.0, 6.0))
    pose = CameraPose(0.5, 4.0, 2.0, -math.pi / 2)
    rgb, depth = render_church(model, atlas, pose, INTR)

    def pixel(x: float, z: float, y: float = -0.3) -> tuple[int, int]:
        p = project(np.array([[x, y, z]]), pose, INTR)[0][0]
        return int(round(p[1])), int(round(p[0]))

    # the four quadrants of the glass: upper-left of the texture is low x, high z
    for (x, z), colour in {(0.25, 2.5): (255, 0, 0), (0.75, 2.5): (0, 255, 0),
                           (0.25, 1.5): (0, 0, 255), (0.75, 1.5): (255, 255, 0)}.items():
        np.testing.assert_allclose(rgb[pixel(x, z)], colour, atol=3)
        assert depth[pixel(x, z)] == pytest.approx(4.0, abs=0.01)  # wall-plane depth
    # wall beside the window: stone (grey-beige), not glass
    r, c = pixel(1.2, 2.05, y=0.0)
    assert 120 < rgb[r, c, 0] < 190 and abs(int(rgb[r, c, 0]) - int(rgb[r, c, 2])) < 40
    assert depth[r, c] == pytest.approx(4.0, abs=0.01)
    # the thin pillar at x = 0.15, y = 2 stands in front of the wall: drawn, 2 m - r away
    r, c = pixel(0.15, 2.0, y=2.05)
    assert depth[r, c] == pytest.approx(4.0 - 2.0 - 0.05, abs=0.01)
    # seen head-on the pillar's surface faces the camera: full shade of its stone
    np.testing.assert_allclose(rgb[r, c], (158, 148, 133), atol=4)


def test_splat_keeps_the_nearest_surface():
    g = np.stack(np.meshgrid(np.linspace(-1, 1, 200), np.linspace(-1, 1, 200)), -1).reshape(-1, 2)
    far = np.column_stack((g[:, 0], np.full(len(g), -1.0), g[:, 1]))
    near = far + (0.0, 0.5, 0.0)
    near = near[np.abs(near[:, 0]) < 0.5]
    pts = np.vstack((far, near))
    colors = np.vstack((np.tile([0.0, 0.0, 1.0], (len(far), 1)),
                        np.tile([1.0, 0.0, 0.0], (len(near), 1))))
    pose = CameraPose(0.0, 3.0, 0.0, -math.pi / 2)
    rgb, depth = render_cloud(pts, colors, pose, INTR, spacing_m=0.01)
    cy, cx = (INTR.height_px - 1) // 2, (INTR.width_px - 1) // 2
    assert tuple(rgb[cy, cx]) == (255, 0, 0)  # the near red patch hides the blue
    assert depth[cy, cx] == pytest.approx(3.5, abs=0.02)
    edge = project(np.array([[0.8, -1.0, 0.0]]), pose, INTR)[0][0]
    assert tuple(rgb[int(round(edge[1])), int(round(edge[0]))]) == (0, 0, 255)


@pytest.mark.skipif(not SCAN.is_file(), reason=f"{SCAN} absent (../shared not checked out)")
def test_splat_renders_a_real_coloured_scan():
    import open3d as o3d

    cloud = o3d.io.read_point_cloud(str(SCAN))
    pts, colors = np.asarray(cloud.points), np.asarray(cloud.colors)
    centre = np.median(pts, axis=0)
    # look at the scan's centre from 3 m along +x, level, towards -x
    pose = CameraPose(centre[0] + 3.0, centre[1], centre[2], math.pi)
    rgb, depth = render_cloud(pts, colors, pose, INTR,
                              point_spacing_m(pts, np.random.default_rng(0)))
    seen = np.isfinite(depth)
    assert seen.mean() > 0.2
    pix, z = project(pts, pose, INTR)
    inside = (z > 0) & (pix[:, 0] >= 0) & (pix[:, 0] < 400) & (pix[:, 1] >= 0) & (pix[:, 1] < 300)
    # nearest visible points set the colours: the image's mean is close to theirs
    assert np.abs(rgb[seen].mean(axis=0) / 255 - colors[inside].mean(axis=0)).max() < 0.12
