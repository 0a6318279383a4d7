"""The mosaic's file: a large mosaic goes to a tiled, pyramidal TIFF that reads back
exactly, with the plane transform of mosaic.json in its GeoTIFF tags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import tifffile

from imaging import mosaic_file
from imaging.compose import make_grid
from imaging.mosaic_file import LARGE_PX, TILE_PX, file_name, read_mosaic, write_mosaic


def _picture(h: int = 1300, w: int = 1100) -> np.ndarray:
    rng = np.random.default_rng(4)
    smooth = np.add.outer(np.arange(h), 2 * np.arange(w)) % 256
    return (smooth[..., None] + rng.integers(0, 40, (h, w, 3))).astype(np.uint8)


def test_large_mosaics_go_to_tiff():
    assert file_name(7001, 7834) == "mosaic.png"  # the demo's 55 Mpx
    assert file_name(LARGE_PX // 1000 + 1, 1000) == "mosaic.tif"
    assert file_name(100, 100, "tiff") == "mosaic.tif"
    assert file_name(50_000, 50_000, "png") == "mosaic.png"
    with pytest.raises(ValueError):
        file_name(10, 10, "jpeg")


def test_tiff_is_tiled_pyramidal_and_exact(tmp_path: Path):
    bgr = _picture()
    grid = make_grid((-0.6, 0.2, 0.72, 1.76), 0.0012, flip_v=True)
    to_plane = np.linalg.inv(grid.to_pixel)
    path = tmp_path / "mosaic.tif"
    write_mosaic(path, bgr, to_plane)
    assert np.array_equal(read_mosaic(path), bgr)
    with tifffile.TiffFile(path) as tif:
        assert not tif.is_bigtiff
        pages = list(tif.pages)
        assert [p.shape[:2] for p in pages] == [(1300, 1100), (650, 550), (325, 275)]
        assert all(p.is_tiled and (p.tilelength, p.tilewidth) == (TILE_PX, TILE_PX)
                   for p in pages)
        assert [p.subfiletype for p in pages] == [0, 1, 1]  # reduced-resolution overviews
        assert pages[0].photometric == tifffile.PHOTOMETRIC.RGB
        assert np.array_equal(pages[0].asarray(), bgr[..., ::-1])
        geo = pages[0].geotiff_tags
        model = np.asarray(geo["ModelTransformation"])
        assert geo["GTModelTypeGeoKey"] == 32767 and geo["GTRasterTypeGeoKey"] == 1
    # a pixel's centre (PixelIsArea: raster col + 0.5) lands where mosaic.json puts it
    for col, row in [(0, 0), (1099, 0), (517, 1299)]:
        want = to_plane @ [col, row, 1.0]
        got = model @ [col + 0.5, row + 0.5, 0.0, 1.0]
        assert got[:2] == pytest.approx(want[:2], abs=1e-9)
    assert model[:2, 3] == pytest.approx([-0.6, 1.76])  # the extent's top-left corner


def test_tiff_without_a_plane_has_no_georeference_and_big_goes_bigtiff(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    bgr = _picture(300, 200)
    monkeypatch.setattr(mosaic_file, "_BIGTIFF_BYTES", bgr.nbytes - 1)
    write_mosaic(tmp_path / "mosaic.tif", bgr, None)
    with tifffile.TiffFile(tmp_path / "mosaic.tif") as tif:
        assert tif.is_bigtiff
        assert len(tif.pages) == 1  # one tile holds it: no overview
        assert "ModelTransformationTag" not in tif.pages[0].tags
        assert np.array_equal(tif.pages[0].asarray(), bgr[..., ::-1])


def test_png_reads_back_exactly(tmp_path: Path):
    bgr = _picture(200, 300)
    write_mosaic(tmp_path / "mosaic.png", bgr, None)
    assert np.array_equal(read_mosaic(tmp_path / "mosaic.png"), bgr)
