"""The real-SITL harness's own rules (tests/integration/sitl.py): instance numbers from
UAV_SITL_INSTANCE_BASE, ports per autopilot, and the skip reason when the SITLs are
absent. No SITL is started here."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.integration import sitl


def test_instances_come_from_the_base_and_stay_within_eight(monkeypatch):
    monkeypatch.delenv(sitl.INSTANCE_BASE_ENV, raising=False)
    assert sitl.instance(0) == 2 and sitl.instance(7) == 9
    monkeypatch.setenv(sitl.INSTANCE_BASE_ENV, "10")
    assert sitl.instance(3) == 13
    with pytest.raises(ValueError, match="outside 0..7"):
        sitl.instance(8)
    monkeypatch.setenv(sitl.INSTANCE_BASE_ENV, "ten")
    with pytest.raises(ValueError, match="not an integer"):
        sitl.instance(0)


def test_ports_and_system_ids_per_autopilot():
    proc = subprocess.Popen(["true"])
    proc.wait()
    ap = sitl.Sitl("ardupilot", 3, 10.0, True, Path("/nonexistent"), proc)
    px4 = sitl.Sitl("px4", 3, 8.0, True, Path("/nonexistent"), proc)
    assert (ap.link, ap.system_id) == ("udpin:127.0.0.1:14603", 1)
    assert (px4.link, px4.system_id) == ("udpin:127.0.0.1:14543", 4)
    assert px4.wall_s(8.0) == pytest.approx(1.0)


def test_missing_sitls_give_a_reason_naming_the_file(monkeypatch, tmp_path):
    monkeypatch.setattr(sitl, "SITL_DIR", tmp_path / "sitl")
    reason = sitl.missing_reason()
    assert reason is not None and str(tmp_path / "sitl" / "arducopter-sitl") in reason
