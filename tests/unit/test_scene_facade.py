"""The facade demo scene: seeded, and where its parts are (the known answers the facade
plan is judged against)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scenes.facade import CLOUD_NAME, FacadeSpec, Label, ensure_facade, generate_facade, main


def test_same_seed_same_cloud_and_a_different_seed_differs() -> None:
    a, b = generate_facade(FacadeSpec(seed=3)), generate_facade(FacadeSpec(seed=3))
    assert np.array_equal(a.points, b.points) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.points[:100], generate_facade(FacadeSpec(seed=4)).points[:100])


def test_the_parts_are_where_the_spec_puts_them() -> None:
    spec = FacadeSpec()
    scene = generate_facade(spec)
    p, lab = scene.points, scene.labels
    wall = p[lab == Label.WALL]
    assert np.abs(wall[:, 1]).max() < 5 * spec.noise_m  # the plane y = 0
    assert wall[:, 0].min() > -0.05 and wall[:, 0].max() < spec.width_m + 0.05
    assert wall[:, 2].max() < spec.apex_m + 0.05
    corner = wall[(wall[:, 0] < 1.0)]
    assert corner[:, 2].max() < spec.eaves_m + 0.6  # the gable slopes down to the eaves
    for bx, _, bh in spec.buttresses_m:  # no wall face under a buttress
        under = (wall[:, 0] > bx + 0.05) & (wall[:, 0] < bx + 0.55) & (wall[:, 2] < bh - 0.05)
        assert not under.any()
    cable = p[lab == Label.CABLE]
    assert 1.4 < cable[:, 1].min() and cable[:, 1].max() < 6.1  # 1.5 to 6 m in front
    ground = p[lab == Label.GROUND]
    assert np.abs(ground[:, 2]).max() < 5 * spec.noise_m
    assert {Label(v) for v in np.unique(lab)} == set(Label)


def test_written_on_first_use_and_by_its_command(tmp_path: Path) -> None:
    cloud = ensure_facade(tmp_path / "a", FacadeSpec(seed=1))
    assert cloud.name == CLOUD_NAME and cloud.stat().st_size > 1_000_000
    stamp = cloud.stat().st_mtime_ns
    assert ensure_facade(tmp_path / "a", FacadeSpec(seed=1)).stat().st_mtime_ns == stamp
    assert main(["--out", str(tmp_path / "b"), "--seed", "1"]) == 0
    assert (tmp_path / "b" / CLOUD_NAME).read_bytes() == cloud.read_bytes()
