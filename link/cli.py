"""Console entry point ``fly-mission``: fly a path.csv over MAVLink, photographing it.

Parse, load, fly, print, exit: 0 when every capture was confirmed, 1 when the vehicle
refused (arming, a command, a check), the link was lost or captures are missing, 2 for
bad input, 130 when interrupted. ``--dry-run`` starts the real ``sim-vehicle`` as its
own process on a free loopback port, flies against it and stops it.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import yaml

from mission.checks import check_mission
from mission.config import VehicleConfig, load_mission_config, load_vehicle_or_mission
from mission.errors import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_REFUSED,
    InputError,
    one_line,
    run_cli,
)
from mission.path import MissionPath, read_any

PROG = "fly-mission"
DEFAULT_LINK = "udpin:0.0.0.0:14540"  # PX4 SITL sends its offboard API link here
DEFAULT_CONFIG = Path("configs/demo.yaml")
SIM_START_TIMEOUT_S = 10.0
"""Wall seconds the simulator process gets to start and to stop."""

EPILOG = """\
connection strings (as pymavlink and MAVProxy write them):
  udpin:0.0.0.0:14540      listen (PX4 SITL's offboard port; the default)
  udpout:192.168.1.10:14550  send to an address
  tcp:127.0.0.1:5760       ArduPilot SITL's default
  /dev/ttyUSB0,57600       a serial telemetry radio and its baud rate

exit status: 0 every capture confirmed; 1 vehicle refused, link lost or captures
missing; 2 bad input; 130 interrupted. Ctrl-C holds position, then lands; a second
Ctrl-C lands at once.

examples:
  fly-mission out/plan/path.csv --dry-run --speedup 20 --plot
  fly-mission out/plan/path.csv --dry-run --autopilot ardupilot --log-dir out/flight-ap
  fly-mission out/plan/path.csv --link udpin:0.0.0.0:14540 --config configs/vehicle.yaml
  fly-mission out/plan/path.csv --link udpin:0.0.0.0:14540 --resume out/flight
  fly-mission out/plan/path.csv --mode mission --config configs/demo.yaml --dry-run
  fly-mission out/plan/path.csv --mode mission --config configs/demo.yaml --resume out/flight
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Fly a capture mission (path.csv) over MAVLink: take off, visit every "
                    "row, hover and photograph at each capture row, return and land. "
                    "Works with PX4 (OFFBOARD) and ArduPilot Copter (GUIDED).")
    p.add_argument("path", type=Path, help="path.csv (x,y,z,yaw,hold_s,capture), or the "
                   "headerless padded x,y,z,yaw format with --dt")
    p.add_argument("--link", default=DEFAULT_LINK, metavar="CONNECTION",
                   help=f"MAVLink connection string (default {DEFAULT_LINK})")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, metavar="FILE",
                   help="vehicle.yaml or a mission file naming one (default %(default)s)")
    p.add_argument("--log-dir", type=Path, default=Path("out/flight"), metavar="DIR",
                   help="where flight.jsonl, flight.tlog and flight.png go "
                        "(default %(default)s)")
    p.add_argument("--mode", choices=("offboard", "mission"), default="offboard",
                   help="offboard (default): stream setpoints from here; mission: upload the "
                        "path as a MAVLink mission the autopilot flies itself, through link "
                        "losses (needs --config naming a mission file with a georef)")
    p.add_argument("--dt", type=float, default=None, metavar="S",
                   help="sample period of the padded x,y,z,yaw format (s)")
    p.add_argument("--plot", action="store_true", help="write flight.png into the log dir")
    p.add_argument("--force", action="store_true",
                   help="fly even if check-mission finds errors")
    p.add_argument("--resume", type=Path, default=None, metavar="LOG_DIR",
                   help="fly only the captures not yet confirmed in LOG_DIR's flight log, "
                        "and append to it (--mode mission: pick up the vehicle's own "
                        "mission, or restart it at the first item not done if it landed)")
    p.add_argument("--no-camera-check", action="store_true",
                   help="fly even when the vehicle reports no camera (TRIG_MODE / CAM1_TYPE 0)")
    p.add_argument("--system-id", type=int, default=None, metavar="N",
                   help="fly the vehicle with MAVLink system id N (default: the one vehicle "
                        "heard; with several, fly-mission refuses to guess)")
    p.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key (32 bytes) shared with the vehicle")
    sim = p.add_argument_group("simulation (--dry-run)")
    sim.add_argument("--dry-run", action="store_true",
                     help="start sim-vehicle on a free loopback port and fly against it")
    sim.add_argument("--speedup", type=float, default=1.0, metavar="N",
                     help="simulator speed-up (default 1)")
    sim.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                     help="simulated flavour (default px4)")
    sim.add_argument("--seed", type=int, default=None, metavar="S",
                     help="simulator random seed")
    faults = p.add_argument_group("simulated faults (--dry-run; passed to sim-vehicle)")
    faults.add_argument("--loss", type=float, metavar="P",
                        help="drop each datagram with probability P")
    faults.add_argument("--latency", type=float, metavar="MS", help="one-way latency")
    faults.add_argument("--jitter", type=float, metavar="MS", help="latency jitter")
    faults.add_argument("--outage", action="append", default=[], metavar="START:DURATION",
                        help="link silent (simulated s); repeatable")
    faults.add_argument("--reject-commands", type=float, metavar="P",
                        help="ack commands TEMPORARILY_REJECTED or DENIED with probability P")
    faults.add_argument("--camera-fail", type=float, metavar="P",
                        help="a capture fails or its confirmation is lost with probability P")
    faults.add_argument("--battery-sag", action="store_true", help="battery drains fast")
    faults.add_argument("--gps-glitch", action="append", default=[],
                        metavar="START:DURATION", help="position estimate invalid; repeatable")
    faults.add_argument("--require-signing", action="store_true",
                        help="the simulator ignores unsigned packets (needs --signing-key)")
    sim.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                     help="pass ARG on to sim-vehicle (fault flags such as --loss=0.2); "
                          "repeatable")
    return p


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _vehicle_yaml(config: Path) -> Path:
    """The vehicle.yaml a mission file names (or the file itself)."""
    try:
        data = yaml.safe_load(config.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return config
    if isinstance(data, dict) and isinstance(data.get("vehicle"), str):
        return config.parent / data["vehicle"]
    return config


def _start_sim(args: argparse.Namespace, log_dir: Path) -> tuple[subprocess.Popen, str]:
    port = _free_udp_port()
    cmd = [sys.executable, "-m", "sim.cli", "--link", f"udpout:127.0.0.1:{port}",
           "--autopilot", args.autopilot, "--speedup", f"{args.speedup:g}",
           "--config", str(_vehicle_yaml(args.config)),
           "--state-log", str(log_dir / "sim_state.jsonl")]
    if args.seed is not None:
        cmd += ["--seed", str(args.seed)]
    if args.signing_key is not None:
        cmd += ["--signing-key", str(args.signing_key)]
    for flag in ("loss", "latency", "jitter", "reject_commands", "camera_fail"):
        value = getattr(args, flag)
        if value is not None:
            cmd += [f"--{flag.replace('_', '-')}", f"{value:g}"]
    for flag in ("outage", "gps_glitch"):
        for value in getattr(args, flag):
            cmd += [f"--{flag.replace('_', '-')}", value]
    if args.battery_sag:
        cmd.append("--battery-sag")
    if args.require_signing:
        cmd.append("--require-signing")
    cmd += list(args.sim_arg)
    sim_log = open(log_dir / "sim.stderr", "ab")  # noqa: SIM115
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=sim_log, stderr=sim_log,
                            start_new_session=True,  # Ctrl-C reaches only us
                            preexec_fn=_die_with_parent(os.getpid()))
    sim_log.close()
    return proc, f"udpin:127.0.0.1:{port}"


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent_pid: int):
    """preexec_fn: the simulator gets SIGTERM when fly-mission dies, even by SIGKILL.

    Without it a killed client (kill -9, an OOM kill) leaves its sim-vehicle running
    for ever, in its own session so that Ctrl-C does not reach it. Linux only; elsewhere
    a no-op.
    """
    def arm() -> None:
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            return
        if os.getppid() != parent_pid:
            os._exit(1)  # the parent died before prctl took effect

    return arm if sys.platform.startswith("linux") else None


def _stop_sim(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=SIM_START_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=SIM_START_TIMEOUT_S)


def _last_line(path: Path) -> str:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    except OSError:
        return "(no output)"
    return lines[-1] if lines else "(no output)"


def _read_key(path: Path) -> bytes:
    try:
        key = path.read_bytes()
    except OSError as error:
        raise InputError(f"{path}: cannot read the signing key: "
                         f"{error.strerror or error}") from None
    if len(key) == 64:
        try:
            key = bytes.fromhex(key.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(key) != 32:
        raise InputError(f"{path}: a signing key is 32 bytes, this file has {len(key)}")
    return key


def _check(path: MissionPath, vehicle: VehicleConfig, config: Path, force: bool,
           console) -> None:
    """Refuse a mission that check-mission rejects, unless --force."""
    planner = None
    if _vehicle_yaml(config) != config:
        planner = load_mission_config(config).planner
    errors = [f for f in check_mission(path, vehicle, planner=planner)
              if f.severity == "error"]
    if not errors:
        return
    first = errors[0]
    where = f"row {first.row}: " if first.row is not None else ""
    text = one_line(f"{where}{first.message} [{first.code}]")
    if force:
        console.print(f"{PROG}: warning: flying despite {len(errors)} check-mission "
                      f"error(s) (--force), e.g. {text}")
        return
    raise _Refused(f"check-mission found {len(errors)} error(s), e.g. {text}; fix the "
                   "mission or fly with --force")


class _Refused(Exception):
    pass


def _mission_georef(config: Path):
    """The georeference mission mode needs (WGS-84 items), from a mission file."""
    from mission.export import require_georef
    from mission.georef import georef_of

    if _vehicle_yaml(config) == config:
        raise InputError(f"{config}: --mode mission needs a mission file (such as "
                         "configs/demo.yaml) with a 'georef' section, not a vehicle.yaml")
    mission = load_mission_config(config)
    return require_georef(georef_of(mission.georef, f"{mission.source}: georef"),
                          str(mission.source), "--mode mission")


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    from link.flight import Flight
    from link.flight_log import done_capture_rows, read_records
    from link.progress import LiveProgress, plain_console, print_summary
    from link.results import FlightOptions, Outcome, path_digest

    console = plain_console()
    vehicle = load_vehicle_or_mission(args.config)
    path = read_any(args.path, args.dt, vehicle.hold_s)
    if args.system_id is not None and not 1 <= args.system_id <= 255:
        raise InputError(f"--system-id must be 1..255, got {args.system_id}")
    if args.speedup <= 0:
        raise InputError(f"--speedup must be positive, got {args.speedup:g}")
    key = _read_key(args.signing_key) if args.signing_key is not None else None
    log_dir = args.log_dir
    done: frozenset[int] = frozenset()
    records: list[dict] = []
    if args.resume is not None:
        log_dir = args.resume
        records = read_records(args.resume)
        done = frozenset(done_capture_rows(records, path_digest(path)))
        left = [r for r in path.captures if r not in done]
        console.print(f"resuming: {len(done)} captures done, {len(left)} to fly")
        if not left:  # the client may have died on the way home: is it still flying?
            console.print("every capture is in the log: connecting only to bring the "
                          "vehicle home if it is still flying")
    georef = None
    if args.mode == "mission":
        georef = _mission_georef(args.config)
    try:
        _check(path, vehicle, args.config, args.force, console)
    except _Refused as error:
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return EXIT_REFUSED
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"{log_dir}: cannot create the log directory: "
                         f"{error.strerror or error}") from None
    sim = None
    link = args.link
    if args.dry_run:
        sim, link = _start_sim(args, log_dir)
    info = {"dry_run": args.dry_run, "argv": list(argv) if argv is not None else sys.argv[1:]}
    options = FlightOptions(connection=link, log_dir=log_dir, done_rows=done,
                            signing_key=key, system_id=args.system_id, session_info=info,
                            camera_check=not args.no_camera_check,
                            resume=args.resume is not None)
    try:
        with LiveProgress(console) as progress:
            if georef is not None:
                from link.mission_flight import MissionModeFlight
                from link.mission_resume import earlier_captures
                resume = earlier_captures(records) if args.resume is not None else None
                flight = MissionModeFlight(path, vehicle, options, georef, progress, resume)
            else:
                flight = Flight(path, vehicle, options, progress)
            result = flight.run()
    finally:
        if sim is not None:
            died = sim.poll()
            _stop_sim(sim)
            if died is not None:
                console.print(f"{PROG}: sim-vehicle exited early with code {died}: "
                              f"{_last_line(log_dir / 'sim.stderr')}")
    print_summary(result, console)
    if args.plot:
        from link.plot import write_flight_plot
        out = write_flight_plot(path, result, log_dir / "flight.png")
        console.print(f"plot: {out}")
    if result.outcome is Outcome.COMPLETED:
        return EXIT_OK
    if result.outcome is Outcome.INTERRUPTED:
        return EXIT_INTERRUPTED
    print(f"{PROG}: error: {one_line(result.message)} (vehicle {result.vehicle_left})",
          file=sys.stderr)
    return EXIT_REFUSED


def main(argv: Sequence[str] | None = None) -> int:
    """``fly-mission``: see ``--help``."""
    return run_cli(PROG, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
