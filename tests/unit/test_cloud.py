"""Reading clouds: numpy's binary PLY/PCD reader agrees with open3d's, transforms are
applied column by column, and bad or over-budget files are one-line InputErrors."""

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from mission.cloud import read_cloud, source_transform, transform_columns
from mission.config import CloudSource
from mission.errors import InputError
from mission.pointfile import read_pcd_header, read_ply_header
from tests.scenes import SHARED_DATA

RNG = np.random.default_rng(3)
POINTS = RNG.normal(0, 10, (1000, 3))
COLOURS = RNG.integers(0, 256, (1000, 3)).astype(np.uint8)


def _ply(path: Path, fmt: str = "binary_little_endian", xyz: str = "float",
         before: str = "", after: bytes = b"", extra_header: str = "") -> Path:
    """A PLY with x, y, z (``xyz`` type), a uchar colour, optional elements around."""
    order = ">" if fmt == "binary_big_endian" else "<"
    kind = {"float": "f4", "double": "f8"}[xyz]
    record = np.dtype([("x", order + kind), ("y", order + kind), ("z", order + kind),
                       ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    data = np.empty(len(POINTS), record)
    for i, a in enumerate("xyz"):
        data[a] = POINTS[:, i]
    for i, c in enumerate(("red", "green", "blue")):
        data[c] = COLOURS[:, i]
    header = (f"ply\nformat {fmt} 1.0\ncomment test\n{before}element vertex {len(data)}\n"
              f"property {xyz} x\nproperty {xyz} y\nproperty {xyz} z\nproperty uchar red\n"
              f"property uchar green\nproperty uchar blue\n{extra_header}end_header\n")
    with path.open("wb") as handle:
        handle.write(header.encode())
        if before:
            handle.write(np.arange(4, dtype=order + "f4").tobytes())  # 2 x 2 floats
        if fmt == "ascii":
            for p, c in zip(data, COLOURS, strict=True):
                handle.write(f"{p['x']} {p['y']} {p['z']} {c[0]} {c[1]} {c[2]}\n".encode())
        else:
            handle.write(data.tobytes())
        handle.write(after)
    return path


def _open3d(path: Path) -> np.ndarray:
    return np.asarray(o3d.io.read_point_cloud(str(path)).points)


Z_UP = CloudSource(path="x", up_axis="+z")


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian", "ascii"])
@pytest.mark.parametrize("xyz", ["float", "double"])
def test_ply_reads_as_open3d_does(tmp_path, fmt, xyz):
    path = _ply(tmp_path / "c.ply", fmt, xyz)
    got = read_cloud(path, Z_UP)
    assert got.dtype == np.float64 and got.flags.f_contiguous and got.shape == (1000, 3)
    if fmt != "binary_big_endian":  # open3d has no big-endian reader to compare with
        assert np.array_equal(got, _open3d(path))
    expected = POINTS.astype(np.float32) if xyz == "float" else POINTS
    assert np.allclose(got, expected, rtol=1e-6 if fmt == "ascii" else 0, atol=0)
    assert (read_ply_header(path).record is None) == (fmt == "ascii")


def test_ply_with_elements_around_the_vertices(tmp_path):
    before = "element camera 2\nproperty float a\nproperty float b\n"
    faces = "element face 1\nproperty list uchar int vertex_indices\n"
    path = _ply(tmp_path / "c.ply", before=before, extra_header=faces,
                after=bytes([3]) + np.arange(3, dtype="<i4").tobytes())
    header = read_ply_header(path)
    assert header.count == 1000 and header.record is not None
    assert np.array_equal(read_cloud(path, Z_UP), POINTS.astype(np.float32))


def test_pcd_binary_and_the_real_clouds_read_as_open3d_does(tmp_path):
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(POINTS))
    path = tmp_path / "c.pcd"
    o3d.io.write_point_cloud(str(path), cloud, write_ascii=False, compressed=False)
    assert read_pcd_header(path).record is not None
    assert np.array_equal(read_cloud(path, Z_UP), _open3d(path))
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real clouds not available: {SHARED_DATA} is absent")
    for name in ("open3d_coloredicp_frag_115.ply", "pcl_office1.pcd"):  # binary, compressed
        real = SHARED_DATA / name
        expected = _open3d(real)
        expected = expected[np.isfinite(expected).all(axis=1)]
        assert np.array_equal(read_cloud(real, Z_UP), expected), name


@pytest.mark.parametrize("up", ["+x", "-x", "+y", "-y", "+z", "-z"])
def test_transform_columns_is_the_matrix_product(up):
    for source in (CloudSource(path="x", up_axis=up),
                   CloudSource(path="x", transform=tuple(map(tuple, _rigid())))):
        matrix = source_transform(source)
        cols = [POINTS[:, i].astype(np.float32) for i in range(3)]
        got = transform_columns(cols, matrix)
        want = np.column_stack(cols).astype(float) @ matrix[:3, :3].T + matrix[:3, 3]
        assert np.allclose(got, want, rtol=0, atol=1e-12)


def _rigid() -> np.ndarray:
    q, _ = np.linalg.qr(RNG.normal(size=(3, 3)))
    m = np.eye(4)
    m[:3, :3] = q * np.sign(np.linalg.det(q))
    m[:3, 3] = [1.5, -2.0, 30.0]
    return m


def test_non_finite_points_are_dropped(tmp_path):
    global POINTS
    saved = POINTS
    POINTS = saved.copy()
    POINTS[[3, 700], 1] = [np.nan, np.inf]
    try:
        got = read_cloud(_ply(tmp_path / "c.ply", xyz="double"), Z_UP)
    finally:
        POINTS = saved
    assert len(got) == 998 and np.isfinite(got).all()


def _error(path: Path, source: CloudSource = Z_UP) -> str:
    with pytest.raises(InputError) as caught:
        read_cloud(path, source)
    text = str(caught.value)
    assert "\n" not in text and text.startswith(str(path))
    return text


def test_bad_files_are_one_line_input_errors(tmp_path):
    good = _ply(tmp_path / "c.ply").read_bytes()
    cut = tmp_path / "cut.ply"
    cut.write_bytes(good[:-100])
    assert "truncated: the header declares 1,000 points" in _error(cut)
    (tmp_path / "junk.ply").write_bytes(b"not a cloud at all")
    assert "not a PLY file" in _error(tmp_path / "junk.ply")
    (tmp_path / "noend.ply").write_bytes(b"ply\nformat ascii 1.0\n")
    assert "no end of header" in _error(tmp_path / "noend.ply")
    (tmp_path / "bin.ply").write_bytes(b"ply\n\xff\xfe\nend_header\n")
    assert "is not text" in _error(tmp_path / "bin.ply")
    (tmp_path / "noxyz.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement "
                                         b"vertex 1\nproperty float a\nend_header\n0000")
    assert "no x, y, z" in _error(tmp_path / "noxyz.ply")
    (tmp_path / "bad.pcd").write_bytes(b"VERSION 0.7\nFIELDS x y z\nDATA binary\n")
    assert "not a PCD file" in _error(tmp_path / "bad.pcd")
    (tmp_path / "empty.ply").write_bytes(good.split(b"end_header\n")[0].replace(
        b"vertex 1000", b"vertex 0") + b"end_header\n")
    assert "no points" in _error(tmp_path / "empty.ply")


def test_a_cloud_over_the_budget_is_refused_before_it_is_read(tmp_path):
    path = _ply(tmp_path / "c.ply")
    small = CloudSource(path="x", max_points=999)
    assert "1,000 points is over the memory budget of max_points = 999" in _error(path, small)
    assert len(read_cloud(path, CloudSource(path="x", max_points=1000))) == 1000
    # a header claiming 10^12 points is refused on its word, before the file is mapped
    huge = tmp_path / "huge.ply"
    huge.write_bytes(path.read_bytes().replace(b"vertex 1000", b"vertex 1000000000000"))
    assert "over the memory budget" in _error(huge)
    text = tmp_path / "c.xyz"
    np.savetxt(text, POINTS)
    assert "over the memory budget" in _error(text, small)
    assert np.allclose(read_cloud(text, Z_UP), POINTS, rtol=1e-6, atol=1e-9)
