"""Seeded fault flags of sim-vehicle (issue 6, simulator side), checked on the wire."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tests.integration.conftest import free_udp_port, read_jsonl, start_sim
from tests.integration.sim_client import Gcs, mavlink

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 30.0
SPEEDUP = 10.0
M = mavlink


def _run(tmp_path: Path, *extra: str):
    port = free_udp_port()
    log = tmp_path / "state.jsonl"
    gcs = Gcs(port, speedup=SPEEDUP)
    args = ["--link", f"udpout:127.0.0.1:{port}", "--speedup", str(SPEEDUP), "--seed", "7",
            "--estimate-delay", "1", "--state-log", str(log), *extra]
    return gcs, log, start_sim(args)


def test_outage_silences_both_directions_then_recovers(tmp_path: Path) -> None:
    gcs, log, sim = _run(tmp_path, "--outage", "3:2")
    with sim:
        try:
            times = []
            deadline = time.monotonic() + gcs.wall_s(7.0)
            while time.monotonic() < deadline:
                msg = gcs.recv("ATTITUDE", 0.5)
                if msg is not None:
                    times.append(msg.time_boot_ms / 1000.0)
        finally:
            gcs.close()
    assert times and not [t for t in times if 3.05 < t < 4.95]
    assert any(t > 5.0 for t in times) and any(t < 3.0 for t in times)


def test_loss_latency_and_command_rejection_are_seeded(tmp_path: Path) -> None:
    gcs, log, sim = _run(tmp_path, "--loss", "0.3", "--latency", "100",
                         "--reject-commands", "1")
    with sim:
        try:
            assert gcs.wait_heartbeat(5.0) is not None
            results = []
            for _ in range(6):
                ack = gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=0.5)
                if ack is not None:
                    results.append(ack.result)
            assert results and set(results) <= {M.MAV_RESULT_TEMPORARILY_REJECTED,
                                                M.MAV_RESULT_DENIED}
        finally:
            gcs.close()
    stop = read_jsonl(log)[-1]
    assert stop["armed"] is False
    assert [r for r in read_jsonl(log) if r.get("event") == "command_rejected_fault"]


def test_camera_fail_and_gps_glitch(tmp_path: Path) -> None:
    gcs, log, sim = _run(tmp_path, "--camera-fail", "1", "--gps-glitch", "2:3")
    with sim:
        try:
            assert gcs.wait_heartbeat(5.0) is not None
            time.sleep(gcs.wall_s(2.5))  # inside the glitch
            ack = gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
            gps = gcs.recv("GPS_RAW_INT", 2.0)
            assert gps.fix_type < M.GPS_FIX_TYPE_3D_FIX
            for seq in range(1, 5):
                gcs.command_ack(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, seq,
                                target_component=100)
                img = gcs.recv("CAMERA_IMAGE_CAPTURED", gcs.wall_s(0.5))
                assert img is None or img.capture_result == 0
        finally:
            gcs.close()
    captures = [r for r in read_jsonl(log) if r["kind"] == "capture"]
    assert len(captures) == 4 and not any(c["confirmed"] for c in captures)
