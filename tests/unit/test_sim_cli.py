"""sim-vehicle front door: bad input is one line on stderr and exit 2, never a traceback."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from sim.cli import main
from sim.config import load_config


@pytest.mark.parametrize("argv", [
    ["--speedup", "0"], ["--speedup", "nan"], ["--link", "tcp:1.2.3.4:5"],
    ["--link", "udpout:127.0.0.1:notaport"], ["--loss", "1.5"], ["--outage", "3"],
    ["--require-signing"], ["--autopilot", "inav"], ["--signing-key", "/nonexistent/key"],
])
def test_bad_arguments_are_one_line_and_exit_2(argv: list[str],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sim-vehicle: error: ")


@pytest.mark.parametrize("text", ["max_speed_h_m_s: fast\n", "[1, 2\n", "- a\n- b\n",
                                  "max_accel_m_s2: -1\n", "home_lat_deg: 123\n"])
def test_bad_config_is_one_line_and_exit_2(tmp_path: Path, text: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(text)
    assert main(["--config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sim-vehicle: error: {cfg}")


def test_project_vehicle_yaml_loads_and_client_keys_are_ignored() -> None:
    limits, home = load_config(Path(__file__).resolve().parents[2] / "configs/vehicle.yaml")
    assert limits.max_speed_h_m_s == 1.5 and limits.max_yaw_rate_rad_s == pytest.approx(0.785)
    assert home.lat_deg == pytest.approx(49.5938) and home.alt_m == 219.0


def test_make_key_writes_32_private_bytes_once(tmp_path: Path) -> None:
    key = tmp_path / "sim.key"
    assert main(["--make-key", str(key)]) == 0
    assert len(key.read_bytes()) == 32
    assert stat.S_IMODE(os.stat(key).st_mode) == 0o600
    assert main(["--make-key", str(key)]) == 2  # never overwrites a key


def test_help_ends_with_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "example:" in out and out.rstrip().splitlines()[-1].strip().startswith("sim-vehicle")
