"""Real autopilots in software-in-the-loop for integration tests: ArduPilot Copter SITL and
PX4 with its SIH simulator, from ``../shared/sitl`` (read its README).

`running_sitl()` starts one on its own instance number, waits until it is armable (its own
pre-arm checks pass and its estimator has an absolute position), hands it to the test and
stops it afterwards: SIGTERM to the process group it started, SIGKILL after 5 s, its temp
dir removed. Instances come from ``UAV_SITL_INSTANCE_BASE`` (default 2; a test run uses
base .. base+7), so parallel runs on one machine never share a port:

- ArduPilot instance N sends to the client on 127.0.0.1:14600+N (and binds its RC port
  5501+10N, which is why instances must differ);
- PX4 instance N sends to 127.0.0.1:14540+N (and to 14550, where nobody listens), for
  N <= 9 only: PX4's px4-rc.mavlink sends every instance above 9 to 14549, so a PX4
  run refuses such an instance rather than wait for a vehicle it can never hear.

Readiness is judged from the vehicle's own messages over a plain pymavlink socket that is
closed again before the test's client binds the same port. Times here are wall seconds
unless a name says ``sim``.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SITL_DIR = ROOT.parent / "shared" / "sitl"
INSTANCE_BASE_ENV = "UAV_SITL_INSTANCE_BASE"
DEFAULT_INSTANCE_BASE = 2
INSTANCES_PER_RUN = 8
AUTOPILOTS = ("ardupilot", "px4")
SCRIPTS = {"ardupilot": "arducopter-sitl", "px4": "px4-sitl"}
CLIENT_PORT_BASE = {"ardupilot": 14600, "px4": 14540}
PX4_MAX_INSTANCE = 9
"""Above it PX4 sends its offboard link to 14549 whatever the instance (px4-rc.mavlink)."""
SPEEDUP = {"ardupilot": 10.0, "px4": 8.0}
"""Default speed-ups: ArduPilot is reliable up to about 10 on 2 cores; PX4's lockstep SIH
keeps up with 8 (measured 8.6x real time at a requested 10, docs/simulator.md)."""

PREARM_CHECK_BIT = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK in SYS_STATUS health
EKF_POS_HORIZ_ABS = 0x10
EKF_CONST_POS_MODE = 0x80
READY_STABLE_SIM_S = 2.0
"""PX4's pre-arm result flips for a while after boot ("horizontal velocity unstable"):
ready means it held this long."""


def missing_reason() -> str | None:
    """Why real SITL tests cannot run here, or None when they can."""
    for script in SCRIPTS.values():
        if not os.access(SITL_DIR / script, os.X_OK):
            return f"real autopilot SITLs not available: {SITL_DIR / script} is missing"
    return None


def skip_without_sitl() -> pytest.MarkDecorator:
    """A skip marker for modules that need ../shared/sitl."""
    reason = missing_reason()
    return pytest.mark.skipif(reason is not None, reason=reason or "")


def instance_base() -> int:
    """First SITL instance number of this run (``UAV_SITL_INSTANCE_BASE``, default 2)."""
    raw = os.environ.get(INSTANCE_BASE_ENV, str(DEFAULT_INSTANCE_BASE))
    try:
        base = int(raw)
    except ValueError:
        raise ValueError(f"{INSTANCE_BASE_ENV}={raw!r} is not an integer") from None
    if not 0 <= base <= 80:
        raise ValueError(f"{INSTANCE_BASE_ENV}={base} is outside 0..80")
    return base


def instance(slot: int) -> int:
    """The SITL instance number of `slot` (0..7) in this run."""
    if not 0 <= slot < INSTANCES_PER_RUN:
        raise ValueError(f"SITL slot {slot} is outside 0..{INSTANCES_PER_RUN - 1}")
    return instance_base() + slot


@dataclass(frozen=True, slots=True)
class Sitl:
    """A running real SITL: what a client needs to fly it, and what the harness must stop."""

    autopilot: str
    instance: int
    speedup: float
    camera: bool
    workdir: Path
    proc: subprocess.Popen

    @property
    def port(self) -> int:
        """The 127.0.0.1 UDP port the SITL sends to (the client binds it)."""
        return CLIENT_PORT_BASE[self.autopilot] + self.instance

    @property
    def link(self) -> str:
        """fly-mission's ``--link`` for this SITL."""
        return f"udpin:127.0.0.1:{self.port}"

    @property
    def system_id(self) -> int:
        """The vehicle's MAVLink system id (PX4: instance + 1; ArduPilot: 1)."""
        return self.instance + 1 if self.autopilot == "px4" else 1

    def wall_s(self, sim_s: float) -> float:
        """Wall seconds for a span of simulated seconds (at the nominal speed-up)."""
        return sim_s / self.speedup


def _command(autopilot: str, inst: int, speedup: float, camera: bool, workdir: Path,
             extra: list[str]) -> list[str]:
    cmd = [str(SITL_DIR / SCRIPTS[autopilot]), "--instance", str(inst),
           "--speedup", f"{speedup:g}", "--dir", str(workdir)]
    if autopilot == "ardupilot":
        cmd += ["--port", str(CLIENT_PORT_BASE["ardupilot"] + inst)]
    if not camera:
        cmd.append("--no-camera")
    return cmd + extra


def stop_sitl(proc: subprocess.Popen) -> None:
    """SIGTERM the SITL's process group (it runs in a session of its own), SIGKILL after 5 s."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
    else:  # the leader died; leave no child of its group behind
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def wait_ready(sitl: Sitl, timeout_s: float) -> float:
    """Block until `sitl` is armable; returns the vehicle's boot time in simulated s.

    Armable = SYS_STATUS's pre-arm check bit healthy for READY_STABLE_SIM_S, and on
    ArduPilot also EKF_STATUS_REPORT with an absolute horizontal position and not in
    constant-position mode (GUIDED needs it; the pre-arm bit alone comes ~18 s earlier).
    """
    conn = mavutil.mavlink_connection(sitl.link, source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    try:
        return _watch_until_ready(conn, sitl, timeout_s)
    finally:
        conn.close()


def _watch_until_ready(conn, sitl: Sitl, timeout_s: float) -> float:
    started = time.monotonic()
    deadline = started + timeout_s
    next_heartbeat = 0.0
    requested = False
    prearm_since_ms: int | None = None
    ekf_ok = sitl.autopilot == "px4"
    while time.monotonic() < deadline:
        if sitl.proc.poll() is not None:
            raise RuntimeError(f"{sitl.autopilot} SITL exited {sitl.proc.returncode} during boot"
                               f" (see {sitl.workdir})")
        now = time.monotonic()
        if now >= next_heartbeat:  # ArduPilot sends STATUSTEXT only to a client it heard
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_heartbeat = now + 0.2
        msg = conn.recv_match(blocking=True, timeout=0.1)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and not requested:
            for message_id in (1, 30, 193):  # SYS_STATUS, ATTITUDE, EKF_STATUS_REPORT, 5 Hz
                conn.mav.command_long_send(msg.get_srcSystem(), 1, 511, 0, message_id,
                                           200_000, 0, 0, 0, 0, 0)
            requested = True
        elif kind == "EKF_STATUS_REPORT":
            ekf_ok = bool(msg.flags & EKF_POS_HORIZ_ABS) and not msg.flags & EKF_CONST_POS_MODE
        elif kind == "ATTITUDE":
            _check_own_vehicle(sitl, int(msg.time_boot_ms), now - started)
        elif kind == "SYS_STATUS" and "ATTITUDE" in conn.messages:
            boot_ms = int(conn.messages["ATTITUDE"].time_boot_ms)  # SYS_STATUS has no time
            if not msg.onboard_control_sensors_health & PREARM_CHECK_BIT or not ekf_ok:
                prearm_since_ms = None
            elif prearm_since_ms is None:
                prearm_since_ms = boot_ms
            elif boot_ms - prearm_since_ms >= READY_STABLE_SIM_S * 1000:
                return boot_ms / 1000.0
    raise RuntimeError(f"{sitl.autopilot} SITL instance {sitl.instance} not armable within"
                       f" {timeout_s:g} s")


def _check_own_vehicle(sitl: Sitl, boot_ms: int, wall_since_start_s: float) -> None:
    """Refuse a vehicle that booted long before ours: another run's SITL on this instance
    (same ports) answers instead of the one we started (seen when two runs shared a base)."""
    if boot_ms / 1000.0 > (wall_since_start_s + 5.0) * sitl.speedup * 1.5 + 10.0:
        raise RuntimeError(
            f"a vehicle that booted {boot_ms / 1000:.0f} s ago answers on port {sitl.port}: "
            f"SITL instance {sitl.instance} is in use by another run (set "
            f"{INSTANCE_BASE_ENV} to a free range)")


def set_param(sitl: Sitl, name: str, value: int, timeout_s: float = 10.0) -> None:
    """PARAM_SET an integer parameter and wait for its PARAM_VALUE echo (PX4 packs ints
    byte-wise into the float, ArduPilot casts); nobody else may hold the client port."""
    conn = mavutil.mavlink_connection(sitl.link, source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    int32 = mavutil.mavlink.MAV_PARAM_TYPE_INT32
    wire = (struct.unpack("<f", struct.pack("<i", value))[0] if sitl.autopilot == "px4"
            else float(value))
    try:
        deadline = time.monotonic() + timeout_s
        next_send = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_send:
                conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                conn.mav.param_set_send(sitl.system_id, 1, name.encode(), wire, int32)
                next_send = time.monotonic() + 1.0
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if msg is not None and msg.param_id == name and msg.param_value == wire:
                return
        raise RuntimeError(f"{sitl.autopilot} SITL did not confirm {name} = {value}")
    finally:
        conn.close()


def wait_disarmed(sitl: Sitl, timeout_s: float) -> None:
    """Block until the SITL's heartbeat says disarmed (after a client died mid-flight, its
    own failsafe lands it); nobody else may have the client port bound meanwhile."""
    conn = mavutil.mavlink_connection(sitl.link, source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if (msg is not None and msg.get_srcComponent() == 1
                    and not msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED):
                return
        raise RuntimeError(f"{sitl.autopilot} SITL still armed after {timeout_s:g} s")
    finally:
        conn.close()


@contextmanager
def running_sitl(autopilot: str, slot: int, *, camera: bool = True,
                 speedup: float | None = None, ready: bool = True,
                 ready_timeout_s: float = 60.0, extra: list[str] | None = None
                 ) -> Iterator[Sitl]:
    """Start a real SITL on instance `instance(slot)`, wait until armable, always stop it."""
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot {autopilot!r} is not one of {AUTOPILOTS}")
    reason = missing_reason()
    if reason is not None:
        pytest.skip(reason)
    inst = instance(slot)
    if autopilot == "px4" and inst > PX4_MAX_INSTANCE:
        raise ValueError(f"PX4 SITL instance {inst} would send to 14549, not {14540 + inst} "
                         f"(px4-rc.mavlink caps the port above instance {PX4_MAX_INSTANCE}): "
                         f"set {INSTANCE_BASE_ENV} so that PX4's slots stay within 0..9")
    speed = SPEEDUP[autopilot] if speedup is None else speedup
    workdir = Path(tempfile.mkdtemp(prefix=f"uav-sitl-{autopilot}-{inst}-"))
    log = (workdir / "console.log").open("wb")
    proc = subprocess.Popen(_command(autopilot, inst, speed, camera, workdir, extra or []),
                            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, cwd=workdir)
    sitl = Sitl(autopilot, inst, speed, camera, workdir, proc)
    try:
        if ready:
            wait_ready(sitl, ready_timeout_s)
        yield sitl
    finally:
        stop_sitl(proc)
        log.close()
        shutil.rmtree(workdir, ignore_errors=True)


def read_tlog(path: Path) -> list:
    """Every message of a .tlog (fly-mission's: what it sent and what the vehicle sent)."""
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    try:
        while (msg := conn.recv_match()) is not None:
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
    finally:
        conn.close()
    return out


@dataclass(frozen=True, slots=True)
class TrackSample:
    """The vehicle's own LOCAL_POSITION_NED at one instant."""

    t_s: float
    position: tuple[float, float, float]
    speed_m_s: float


class TlogTrack:
    """What the autopilot itself reported, from a .tlog: position, arming, landing, photos."""

    def __init__(self, messages: list) -> None:
        own = [m for m in messages if m.get_srcComponent() == 1 and m.get_srcSystem() != 255]
        self.samples = [TrackSample(m.time_boot_ms / 1000.0, (m.x, m.y, m.z),
                                    math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2))
                        for m in own if m.get_type() == "LOCAL_POSITION_NED"]
        self.heartbeats = [m for m in own if m.get_type() == "HEARTBEAT"
                           and m.type != mavutil.mavlink.MAV_TYPE_GCS]
        self.landed = [m.landed_state for m in own if m.get_type() == "EXTENDED_SYS_STATE"]
        self._images = {m.img_idx for m in messages if m.get_type() == "CAMERA_FEEDBACK"}
        self._images |= {m.image_index for m in messages
                         if m.get_type() == "CAMERA_IMAGE_CAPTURED" and m.capture_result == 1}

    def at(self, t_s: float) -> TrackSample:
        """The sample nearest to vehicle time t_s (s since the vehicle booted)."""
        if not self.samples:
            raise ValueError("the tlog holds no LOCAL_POSITION_NED")
        return min(self.samples, key=lambda s: abs(s.t_s - t_s))

    def confirmations(self) -> int:
        """Distinct photographs the vehicle confirmed."""
        return len(self._images)

    def ever_armed(self) -> bool:
        """Any autopilot heartbeat with the armed flag."""
        return any(h.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                   for h in self.heartbeats)

    def last_armed(self) -> bool:
        """The last autopilot heartbeat's armed flag."""
        return bool(self.heartbeats[-1].base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def last_landed_state(self) -> int:
        """The last EXTENDED_SYS_STATE.landed_state (1 on ground)."""
        return self.landed[-1] if self.landed else 0


@dataclass(frozen=True, slots=True)
class Stub:
    """A running sim-vehicle that a probe addresses exactly like a real SITL."""

    autopilot: str
    port: int
    speedup: float
    proc: subprocess.Popen
    state_log: Path

    @property
    def link(self) -> str:
        """The client side's connection string (the stub sends to it)."""
        return f"udpin:127.0.0.1:{self.port}"

    @property
    def system_id(self) -> int:
        """sim-vehicle is always system 1."""
        return 1

    def wall_s(self, sim_s: float) -> float:
        """Wall seconds for a span of simulated seconds."""
        return sim_s / self.speedup


@contextmanager
def running_stub(autopilot: str, *args: str, speedup: float = 10.0) -> Iterator[Stub]:
    """sim-vehicle (``python -m sim.cli``) sending to a free port; always stopped."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    workdir = Path(tempfile.mkdtemp(prefix="uav-stub-"))
    state_log = workdir / "sim_state.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.cli", "--autopilot", autopilot, "--link",
         f"udpout:127.0.0.1:{port}", "--speedup", f"{speedup:g}", "--state-log",
         str(state_log), *args], cwd=ROOT, stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        yield Stub(autopilot, port, speedup, proc, state_log)
    finally:
        stop_sitl(proc)
        shutil.rmtree(workdir, ignore_errors=True)
