"""Console entry point `sim-vehicle`: parse, load config, run the simulator, exit."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from sim.autopilot import Window
from sim.commands import VehicleAbort
from sim.config import IDEAL, REALISM, Home, SimConfigError, VehicleLimits, load_config
from sim.gimbal import PX4_OUTPUTS, GimbalSpec
from sim.params import ParamStore
from sim.signing import KeyFileError, make_key, read_key
from sim.transport import LinkFaults, LinkSpecError, parse_link

PROG = "sim-vehicle"
EXAMPLE = """\
example:
  sim-vehicle --config configs/vehicle.yaml --speedup 20 --state-log out/sim.jsonl &
  fly-mission out/plan/path.csv --config configs/demo.yaml --dry-run --speedup 20

  # the client listens on udpin:0.0.0.0:14540 (PX4 SITL's offboard port); an
  # ArduPilot-flavoured vehicle that waits for the client to speak first:
  sim-vehicle --autopilot ardupilot --link udpin:127.0.0.1:14550
"""


class UsageError(ValueError):
    """Bad command-line input; str() is the message after 'sim-vehicle: error: '."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as every front door here
        raise UsageError(message)


def _number(text: str) -> float:
    """The float an option's text spells, or the one-line error every number option gives."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _probability(text: str) -> float:
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be within 0..1")
    return value


def _non_negative(text: str) -> float:
    value = _number(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def _pitch_deg(text: str) -> float:
    value = _number(text)
    if not -90.0 <= value <= 90.0:
        raise argparse.ArgumentTypeError(f"{text} is outside -90..90 degrees")
    return value


def _positive(text: str) -> float:
    value = _number(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is not a positive number")
    return value


def _gimbal(args: argparse.Namespace) -> GimbalSpec:
    if args.gimbal_pitch_min > args.gimbal_pitch_max:
        raise UsageError(f"--gimbal-pitch-min {args.gimbal_pitch_min:g} is above "
                         f"--gimbal-pitch-max {args.gimbal_pitch_max:g}")
    return GimbalSpec(present=not args.no_gimbal,
                      pitch_min_rad=math.radians(args.gimbal_pitch_min),
                      pitch_max_rad=math.radians(args.gimbal_pitch_max),
                      rate_rad_s=math.radians(args.gimbal_rate),
                      report_hz=args.gimbal_report_rate, fail_probability=args.gimbal_fail,
                      px4_output=args.px4_gimbal)


def _speedup(text: str) -> float:
    value = _non_negative(text)
    if not 0.0 < value <= 1000.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be within (0, 1000]")
    return value


def _response(text: str) -> tuple[float, float]:
    wn, sep, zeta = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected WN:ZETA (rad/s : damping ratio)")
    value = (_non_negative(wn), _non_negative(zeta))
    if not (0.1 <= value[0] <= 20.0 and 0.1 <= value[1] <= 2.0):
        raise argparse.ArgumentTypeError(f"{text!r}: WN must be within 0.1..20, ZETA 0.1..2")
    return value


def _vertical_response(text: str) -> tuple[float, float, float]:
    wn, sep, rest = text.partition(":")
    zeta, sep2, gain = rest.partition(":")
    if not (sep and sep2):
        raise argparse.ArgumentTypeError(f"{text!r}: expected WN:ZETA:GAIN (rad/s : damping "
                                         "ratio : 1/s)")
    value = (*_response(f"{wn}:{zeta}"), _non_negative(gain))
    if not 0.1 <= value[2] <= 20.0:
        raise argparse.ArgumentTypeError(f"{text!r}: GAIN must be within 0.1..20")
    return value


def _window(text: str) -> Window:
    start, sep, duration = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected START:DURATION in seconds")
    return Window(_non_negative(start), _non_negative(duration))


def build_parser() -> argparse.ArgumentParser:
    """The full option set (also what --help shows)."""
    p = _Parser(
        prog=PROG,
        description="A kinematic software-in-the-loop multicopter that speaks MAVLink 2 over "
                    "UDP, flavoured as PX4 or ArduPilot Copter, so missions can be flown "
                    "without hardware. Times and rates are in simulated seconds.",
        epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_argument_group("vehicle")
    g.add_argument("--link", default="udpout:127.0.0.1:14540", metavar="CONNECTION",
                   help="udpout:HOST:PORT sends to a listening client (default "
                        "%(default)s, as PX4 SITL); udpin:HOST:PORT binds and waits")
    g.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="flavour: modes, result codes, streams, camera (default %(default)s)")
    g.add_argument("--speedup", type=_speedup, default=1.0, metavar="N",
                   help="simulated time runs N times faster (default 1)")
    g.add_argument("--seed", type=int, default=0, help="seed for noise and faults (default 0)")
    g.add_argument("--config", type=Path, metavar="vehicle.yaml",
                   help="read max_speed_*/max_accel/max_yaw_rate/home_* keys from it")
    g.add_argument("--state-log", type=Path, metavar="FILE",
                   help="write JSONL of the true pose, mode, armed state and captures")
    g.add_argument("--state-log-rate", type=_non_negative, default=10.0, metavar="HZ",
                   help="state records per simulated second (default %(default)s)")
    g.add_argument("--position-noise", type=_non_negative, metavar="M",
                   help="white noise on every reported position, std (default PX4 0.02, "
                        "ArduPilot 0.002)")
    r = p.add_argument_group(
        "imitating the real autopilots (docs/simulator.md); defaults: as the flavour's real "
        "SITL (PX4 SIH / ArduPilot), --ideal: all off")
    r.add_argument("--ideal", action="store_true",
                   help="an ideal vehicle: still hover, exact estimate, 0.15 s first-order "
                        "lag, estimate sources agree at boot (for tests that need exact "
                        "poses); the flags below override single values")
    r.add_argument("--like-real", action="store_true",
                   help="accepted for older scripts: the realistic behaviour is the default")
    r.add_argument("--hover-wander", type=_non_negative, metavar="M",
                   help="the vehicle wanders in hover and its estimate sees it: std per "
                        "horizontal axis (default PX4 0.22, ArduPilot 0.005)")
    r.add_argument("--estimate-error", type=_non_negative, metavar="M",
                   help="the estimate is wrong by a slowly varying error the vehicle flies: "
                        "std per horizontal axis (default PX4 0.2, ArduPilot 0.005)")
    r.add_argument("--response", type=_response, metavar="WN:ZETA",
                   help="second-order position-controller response, natural frequency "
                        "(rad/s) and damping (default PX4 1.2:0.45, ArduPilot 2.0:0.55)")
    r.add_argument("--vertical-response", type=_vertical_response, metavar="WN:ZETA:GAIN",
                   help="the vertical axis's own response and approach gain (1/s), as "
                        "ArduPilot shapes climbs apart (default ArduPilot 3.0:0.5:4, PX4 "
                        "as --response with gain 1.5)")
    r.add_argument("--gps-early", type=_non_negative, metavar="S",
                   help="ArduPilot: SYS_STATUS calls GPS healthy S s before EKF_STATUS_REPORT "
                        "has a position (default 3)")
    r.add_argument("--no-camera", action="store_true",
                   help="factory parameters, no camera: answer camera commands as the real "
                        "autopilot then does (PX4 TRIG_MODE 0, ArduPilot CAM1_TYPE 0)")
    r.add_argument("--px4-camera", choices=("component", "trigger"),
                   help="PX4: a MAVLink camera component (compid 100, the default) or PX4's "
                        "camera trigger on the autopilot (TRIG_MODE 4, as the real SITL)")
    g.add_argument("--estimate-delay", type=_non_negative, metavar="S",
                   help="position estimate (and arming) ready this long after boot "
                        "(default 5; the real ArduPilot SITL: 41)")
    g.add_argument("--failsafe-land-after", type=_non_negative, default=10.0, metavar="S",
                   help="PX4: land after this long in failsafe Hold (default %(default)s)")
    g.add_argument("--ardupilot-nan", choices=("reject", "abort"), default="reject",
                   help="ArduPilot flavour, NaN in a command param it does not define: "
                        "reject (DENIED + STATUSTEXT) or abort like the real SITL's FPE trap")
    g.add_argument("--without-param", action="append", default=[], metavar="NAME",
                   help="the firmware lacks this parameter (an older build): unlisted, reads "
                        "and sets unanswered (repeatable)")
    g.add_argument("--read-only-param", action="append", default=[], metavar="NAME",
                   help="a PARAM_SET of this parameter is denied: answered with the unchanged "
                        "value and \"Param write denied\" (repeatable)")
    g.add_argument("--duration", type=_non_negative, metavar="S",
                   help="exit after S simulated seconds (default: run until signalled)")
    f = p.add_argument_group("faults (seeded; issue 6)")
    f.add_argument("--loss", type=_probability, default=0.0, metavar="P",
                   help="drop each datagram with probability P, both directions")
    f.add_argument("--latency", type=_non_negative, default=0.0, metavar="MS",
                   help="delay each datagram MS simulated milliseconds, each direction")
    f.add_argument("--jitter", type=_non_negative, default=0.0, metavar="MS",
                   help="add uniform +-MS to the latency (order is kept)")
    f.add_argument("--outage", type=_window, action="append", default=[],
                   metavar="START:DURATION", help="link silent in both directions; repeatable")
    f.add_argument("--mission-capacity", type=int, default=0, metavar="N",
                   help="store at most N mission items (a longer upload is refused "
                        "NO_SPACE); 0: no limit")
    f.add_argument("--reject-commands", type=_probability, default=0.0, metavar="P",
                   help="ack a command TEMPORARILY_REJECTED or DENIED (not run) with "
                        "probability P")
    f.add_argument("--camera-fail", type=_probability, default=0.0, metavar="P",
                   help="a capture fails or its confirmation is lost with probability P")
    f.add_argument("--battery-sag", action="store_true",
                   help="battery drains four times faster and its voltage sags")
    f.add_argument("--gps-glitch", type=_window, action="append", default=[],
                   metavar="START:DURATION", help="position estimate invalid; repeatable")
    f.add_argument("--motor-stop-at", type=_non_negative, default=None, metavar="S",
                   help="the vehicle disarms itself at S simulated seconds, in the air too "
                        "(a kill switch, a crash detector); its mode stays as it was")
    gm = p.add_argument_group("gimbal (docs/simulator.md, \"Gimbal\")")
    gm.add_argument("--no-gimbal", action="store_true",
                    help="no gimbal: answer gimbal commands as the real autopilot without one "
                         "(PX4 MNT_MODE_IN -1: no ack; ArduPilot MNT1_TYPE 0: FAILED)")
    gm.add_argument("--px4-gimbal", choices=PX4_OUTPUTS, default="mavlink",
                    help="PX4: a MAVLink gimbal device, compid 154 (MNT_MODE_OUT 2, default) or "
                         "servos on AUX, the autopilot as device (MNT_MODE_OUT 0, as the SITL "
                         "recipe)")
    gm.add_argument("--gimbal-pitch-min", type=_pitch_deg, default=-90.0, metavar="DEG",
                    help="lowest pitch, degrees, negative down (default %(default)s)")
    gm.add_argument("--gimbal-pitch-max", type=_pitch_deg, default=30.0, metavar="DEG",
                    help="highest pitch, degrees (default %(default)s)")
    gm.add_argument("--gimbal-rate", type=_positive, default=90.0, metavar="DEG_S",
                    help="how fast the gimbal turns, degrees per second (default %(default)s)")
    gm.add_argument("--gimbal-report-rate", type=_non_negative, default=10.0, metavar="HZ",
                    help="PX4 MAVLink device: GIMBAL_DEVICE_ATTITUDE_STATUS rate "
                         "(default %(default)s)")
    gm.add_argument("--gimbal-fail", type=_probability, default=0.0, metavar="P",
                    help="an accepted pointing command stalls part of the way with "
                         "probability P (acked, target not reached; seeded)")
    s = p.add_argument_group("MAVLink 2 signing")
    s.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="32-byte key (raw, or 64 hex characters): sign what we send, check "
                        "signed packets")
    s.add_argument("--require-signing", action="store_true",
                   help="ignore unsigned, wrongly signed and replayed packets "
                        "(needs --signing-key)")
    s.add_argument("--make-key", type=Path, metavar="FILE",
                   help="write a new random key to FILE (mode 0600) and exit")
    return p


def _options(args: argparse.Namespace):  # -> SimOptions (import kept lazy for --help speed)
    from sim.estimate import HoverModel
    from sim.vehicle import SimOptions

    link = parse_link(args.link)
    limits, home = VehicleLimits(), Home()
    if args.config is not None:
        limits, home = load_config(args.config)
    if args.require_signing and args.signing_key is None:
        raise UsageError("--require-signing needs --signing-key FILE")
    key = read_key(args.signing_key) if args.signing_key is not None else None
    real = IDEAL if args.ideal else REALISM[args.autopilot]

    def pick(name: str, default: object) -> object:
        given = getattr(args, name)
        return default if given is None else given

    hover = HoverModel(pick("hover_wander", real.hover_wander_m),
                       pick("estimate_error", real.estimate_error_m),
                       pick("position_noise", real.position_noise_m))
    return SimOptions(
        link=link, flavour=args.autopilot, speedup=args.speedup, seed=args.seed, limits=limits,
        home=home, state_log=args.state_log, state_log_rate_hz=args.state_log_rate,
        hover=hover, response=pick("response", real.response),
        vertical_response=pick("vertical_response", real.vertical_response),
        camera=not args.no_camera,
        gps_early_s=min(pick("gps_early", real.gps_early_s), pick("estimate_delay", 5.0)),
        px4_trigger=pick("px4_camera", "component") == "trigger",
        estimate_ready_s=pick("estimate_delay", 5.0),
        failsafe_land_after_s=args.failsafe_land_after, nan_policy=args.ardupilot_nan,
        duration_s=args.duration,
        link_faults=LinkFaults(args.loss, args.latency / 1000.0, args.jitter / 1000.0,
                               tuple(args.outage)),
        reject_commands=args.reject_commands, camera_fail=args.camera_fail,
        mission_capacity=max(0, args.mission_capacity),
        battery_sag=args.battery_sag, gps_glitches=tuple(args.gps_glitch), signing_key=key,
        motor_stop_at_s=args.motor_stop_at,
        require_signing=args.require_signing, gimbal=_gimbal(args),
        absent_params=_param_names(args.without_param, args.autopilot, limits),
        read_only_params=_param_names(args.read_only_param, args.autopilot, limits))


def _param_names(names: list[str], flavour: str, limits: VehicleLimits) -> tuple[str, ...]:
    """--without-param / --read-only-param names, each one this flavour has (a typo would
    otherwise change nothing, silently)."""
    known = ParamStore(flavour, limits)
    for name in names:
        if known.index_of(name) < 0:
            raise UsageError(f"no parameter {name} in the {flavour} flavour")
    return tuple(names)


def main(argv: Sequence[str] | None = None) -> int:
    """Run sim-vehicle; 0 on a clean stop, 2 on bad input, 3 if the vehicle 'crashed'."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.make_key is not None:
            try:
                make_key(args.make_key)
            except FileExistsError:
                raise UsageError(f"{args.make_key}: exists; not overwriting a key") from None
            except OSError as exc:
                raise UsageError(f"{args.make_key}: {exc.strerror or exc}") from None
            print(f"{PROG}: wrote a 32-byte signing key to {args.make_key} (mode 0600)")
            return 0
        opts = _options(args)
        if opts.state_log is not None:
            try:
                opts.state_log.parent.mkdir(parents=True, exist_ok=True)
                opts.state_log.open("w").close()
            except OSError as exc:
                raise UsageError(f"--state-log {opts.state_log}: {exc.strerror or exc}") from None
        from sim.vehicle import Simulator

        sim = Simulator(opts)
    except (UsageError, SimConfigError, LinkSpecError, KeyFileError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGINT, lambda *_: sim.stop())
    signal.signal(signal.SIGTERM, lambda *_: sim.stop())
    link = f"{opts.link.mode}:{opts.link.host}:{opts.link.port}"
    print(f"{PROG}: {opts.flavour} flavour, system 1, on {link}, speed-up {opts.speedup:g}x",
          flush=True)
    try:
        sim.run()
    except VehicleAbort as exc:
        print(f"{PROG}: vehicle aborted: {exc}", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
