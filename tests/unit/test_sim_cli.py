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
    ["--without-param", "GUID_TIMEOUT"], ["--autopilot", "ardupilot", "--read-only-param",
                                          "GUID_TIMEOUX"],
    ["--vertical-response", "3:0.5"], ["--vertical-response", "3:0.5:50"],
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


def _resolved(*argv: str):
    from sim.cli import _options, build_parser

    return _options(build_parser().parse_args(list(argv)))


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_default_vehicle_is_the_real_one_and_ideal_turns_it_all_off(autopilot: str) -> None:
    from sim.config import REALISM

    real = REALISM[autopilot]
    got = _resolved("--autopilot", autopilot)
    assert (got.hover.wander_m, got.hover.error_m, got.hover.noise_m) == (
        real.hover_wander_m, real.estimate_error_m, real.position_noise_m)
    assert got.response == real.response and got.response is not None
    assert got.vertical_response == ((3.0, 0.5, 4.0) if autopilot == "ardupilot" else None)
    assert got.gps_early_s == (3.0 if autopilot == "ardupilot" else 0.0)
    assert _resolved("--autopilot", autopilot, "--like-real") == got, "a no-op alias"
    ideal = _resolved("--autopilot", autopilot, "--ideal")
    assert (ideal.hover.wander_m, ideal.hover.error_m, ideal.hover.noise_m) == (0.0, 0.0, 0.0)
    assert ideal.response is None and ideal.gps_early_s == 0.0
    assert ideal.vertical_response is None
    assert ideal.camera and ideal.estimate_ready_s == got.estimate_ready_s == 5.0


def test_single_flags_override_the_defaults_and_ideal() -> None:
    got = _resolved("--ideal", "--hover-wander", "0.1", "--response", "3:0.7")
    assert got.hover.wander_m == 0.1 and got.hover.error_m == 0.0
    assert got.response == (3.0, 0.7)
    assert _resolved("--autopilot", "px4", "--vertical-response", "3:0.5:2").vertical_response \
        == (3.0, 0.5, 2.0)
    early = _resolved("--autopilot", "ardupilot", "--estimate-delay", "2")
    assert early.gps_early_s == 2.0, "GPS cannot be healthy before boot"
    assert _resolved("--autopilot", "ardupilot", "--estimate-delay", "41",
                     "--gps-early", "31").gps_early_s == 31.0
