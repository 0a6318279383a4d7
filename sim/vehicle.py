"""The simulated vehicle: wires the parts together and runs the single-threaded loop.

One thread, one socket, no locks: each wake-up integrates the kinematics up to "now" in
simulated time, handles what arrived, sends what is due, and sleeps until the next due
message (or MAX_STEP_S). Everything that happened is written to the state log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.autopilot import SEV_WARNING, AutopilotTiming, Window, make_autopilot
from sim.camera import Camera
from sim.clock import SimClock
from sim.commands import CommandHandler, RejectFaults, command_from_message, is_for_us
from sim.config import Home, VehicleLimits
from sim.estimate import HoverModel, HoverWander
from sim.gimbal import GimbalSpec
from sim.gimbal_manager import GIMBAL_COMPID, GimbalManager
from sim.kinematics import Battery, BatteryModel, Multicopter
from sim.mission import MissionServer
from sim.params import ParamStore
from sim.signing import SignatureChecker, refresh_outgoing, setup_outgoing, split_frames
from sim.state_log import StateLog
from sim.streams import StreamScheduler
from sim.telemetry import Telemetry, ned_to_global
from sim.transport import LinkFaults, LinkSpec, UdpTransport
from sim.wire import AUTOPILOT_COMPID, CAMERA_COMPID, SYSTEM_ID, mavlink, new_mav, new_parser

M = mavlink
MAX_STEP_S = 0.05
"""Longest simulated time between two loop wake-ups (timers resolve to this)."""
HOST_STALL_WALL_S = 0.1
"""Longest host (wall-clock) stall a loss timeout is stretched to cover at speed-up
(see ``AutopilotTiming.min_link_loss_s``)."""


@dataclass(frozen=True, slots=True)
class SimOptions:
    """Everything the command line decides."""

    link: LinkSpec
    flavour: str = "px4"
    speedup: float = 1.0
    seed: int = 0
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    home: Home = field(default_factory=Home)
    state_log: Path | None = None
    state_log_rate_hz: float = 10.0
    hover: HoverModel = field(default_factory=HoverModel)
    response: tuple[float, float] | None = None
    vertical_response: tuple[float, float, float] | None = None
    camera: bool = True
    px4_trigger: bool = False
    gps_early_s: float = 0.0
    estimate_ready_s: float = 5.0
    failsafe_land_after_s: float = 10.0
    nan_policy: str = "reject"
    duration_s: float | None = None
    link_faults: LinkFaults = field(default_factory=LinkFaults)
    reject_commands: float = 0.0
    mission_capacity: int = 0  # 0: no limit
    camera_fail: float = 0.0
    battery_sag: bool = False
    gps_glitches: tuple[Window, ...] = ()
    motor_stop_at_s: float | None = None
    signing_key: bytes | None = None
    require_signing: bool = False
    gimbal: GimbalSpec = field(default_factory=GimbalSpec)
    absent_params: tuple[str, ...] = ()  # --without-param
    read_only_params: tuple[str, ...] = ()  # --read-only-param


class Simulator:
    """A PX4- or ArduPilot-flavoured multicopter on one UDP link."""

    def __init__(self, opts: SimOptions) -> None:
        self.opts = opts
        self.clock = SimClock(opts.speedup)
        seeds = np.random.SeedSequence(opts.seed).spawn(6)
        rng_noise, rng_link, rng_camera, rng_cmd, _, rng_gimbal = (
            np.random.default_rng(s) for s in seeds)
        self.hover = HoverWander(opts.hover, rng_noise)
        self.log = StateLog(opts.state_log)
        self.transport = UdpTransport(opts.link, opts.link_faults, rng_link, self.clock.now_s)
        self.mav = new_mav(self.transport, AUTOPILOT_COMPID)
        component = opts.flavour == "px4" and opts.camera and not opts.px4_trigger
        self.mav_cam = new_mav(self.transport, CAMERA_COMPID) if component else None
        g = opts.gimbal
        device = opts.flavour == "px4" and g.present and g.px4_output == "mavlink"
        self.mav_gimbal = new_mav(self.transport, GIMBAL_COMPID) if device else None
        self.parser = new_parser()
        self.checker = SignatureChecker(opts.signing_key, opts.require_signing)
        if opts.signing_key is not None:
            setup_outgoing(self.mav, opts.signing_key, 0)
            if self.mav_cam is not None:
                setup_outgoing(self.mav_cam, opts.signing_key, 0)
            if self.mav_gimbal is not None:
                setup_outgoing(self.mav_gimbal, opts.signing_key, 0)
        self.vehicle = Multicopter(opts.limits)
        self.vehicle.response = opts.response
        self.vehicle.vertical_response = opts.vertical_response
        sag = 4.0 if opts.battery_sag else 1.0
        self.battery = Battery(BatteryModel(sag_factor=sag))
        self.gimbal = GimbalManager(opts.flavour, g, rng_gimbal, self.mav, self.mav_gimbal,
                                    self.clock.now_s, lambda: self.vehicle.yaw_rad, self.event)
        self.params = ParamStore(opts.flavour, opts.limits, opts.camera, opts.px4_trigger,
                                 self.gimbal.params(), opts.absent_params,
                                 opts.read_only_params)
        timing = AutopilotTiming(opts.estimate_ready_s, opts.failsafe_land_after_s,
                                 opts.gps_glitches, opts.motor_stop_at_s,
                                 min_link_loss_s=opts.speedup * HOST_STALL_WALL_S)
        self.ap = make_autopilot(opts.flavour, self.vehicle, self.params, timing, self.say,
                                 self.event)
        if opts.flavour == "px4":
            self.ap.set_home_alt(opts.home.alt_m)  # type: ignore[attr-defined]
        self.telemetry = Telemetry(self.mav, self.clock, self.ap, self.vehicle, self.battery,
                                   opts.home, self.hover,
                                   opts.gps_early_s if opts.flavour == "ardupilot" else 0.0)
        self.emitters = self.telemetry.emitters() | self.gimbal.emitters()
        self.streams = StreamScheduler(opts.flavour, self.emitters, self.gimbal.default_hz())
        self.camera = Camera(opts.flavour, self.mav_cam or self.mav, self.clock.now_s,
                             opts.home, self._camera_pose, rng_camera, opts.camera_fail,
                             self.event, present=opts.camera, trigger=opts.px4_trigger,
                             gimbal=self.gimbal.truth)
        self.commands = CommandHandler(self.ap, self.camera, self.streams, self.emitters,
                                       self.mav, self.mav_cam, rng_cmd,
                                       RejectFaults(opts.reject_commands), opts.nan_policy,
                                       self.event, self.gimbal, self.mav_gimbal)
        self.mission = MissionServer(opts.flavour, self.mav, self.ap, self.vehicle, self.camera,
                                     opts.home, self.event, opts.mission_capacity, self.gimbal,
                                     self.telemetry.estimated_position)
        self.ap.has_mission = self.mission.has_mission
        self.ap.on_land = self.gimbal.landing
        self.emitters[M.MAVLINK_MSG_ID_MISSION_CURRENT] = self.mission.send_current
        self.commands.mission = self.mission
        self._last_t_s = 0.0
        self._next_state_s = 0.0
        self._stop = False
        self.rejected_frames = 0

    # ----- outputs -------------------------------------------------------------------------
    def say(self, severity: int, text: str) -> None:
        """STATUSTEXT from the autopilot, also logged."""
        self.mav.statustext_send(severity, text[:50].encode())
        self.event("statustext", severity=severity, text=text)

    def event(self, event_name: str, /, **fields: object) -> None:
        """A state-log record for something that happened."""
        kind = "capture" if event_name == "capture" else "event"
        if kind == "event":
            fields = {"event": event_name, **fields}
        t_s = fields.pop("t_s", None)
        self.log.write(kind, self.clock.now_s() if t_s is None else float(t_s), **fields)

    def _camera_pose(self) -> tuple[tuple[float, float, float, float], tuple[float, float, float]]:
        p = self.vehicle.pos
        true = (float(p[0]), float(p[1]), float(p[2]), self.vehicle.yaw_rad)
        return true, self.telemetry.estimated_position()

    def _state_record(self, now_s: float) -> None:
        pose = self.vehicle.pose()
        g = ned_to_global(self.opts.home, pose.north_m, pose.east_m, pose.down_m)
        truth = self.gimbal.truth()
        gimbal = {} if truth is None else {"gimbal_pitch_rad": round(truth[0], 5),
                                           "gimbal_yaw_rad": round(truth[1], 5)}
        self.log.write(
            "state", now_s, north_m=round(pose.north_m, 4), east_m=round(pose.east_m, 4),
            down_m=round(pose.down_m, 4), yaw_rad=round(pose.yaw_rad, 4),
            v_north_m_s=round(pose.v_north_m_s, 3), v_east_m_s=round(pose.v_east_m_s, 3),
            v_down_m_s=round(pose.v_down_m_s, 3), lat_deg=g.lat_e7 / 1e7, lon_deg=g.lon_e7 / 1e7,
            mode=self.ap.mode, custom_mode=self.ap.custom_mode(), armed=self.ap.armed,
            landed_state=self.ap.landed_state(), on_ground=pose.on_ground,
            behaviour=self.ap.behaviour, estimate_ok=self.ap.estimate_ok(),
            battery_pct=round(self.battery.charge * 100.0, 2),
            battery_v=round(self.battery.voltage_v(), 3), **gimbal)

    # ----- inputs --------------------------------------------------------------------------
    def _datagram(self, data: bytes, addr: tuple[str, int], now_s: float) -> None:
        frames = split_frames(data) if self.opts.signing_key is not None else [data]
        for frame in frames:
            ok, why = self.checker.accept(frame)
            if not ok:
                self.rejected_frames += 1
                self.event("frame_rejected", reason=why, peer=f"{addr[0]}:{addr[1]}")
                continue
            try:
                if len(frame) == frame[1] + 12 and frame[0] == 0xFD and frame[2] == 0:
                    # one whole unsigned MAVLink 2 frame (what every client sends): decode
                    # it at once; the byte-wise parser took 40 us a setpoint, 2,000 of them
                    # a wall second at 100x (its CRC and length checks are in decode too)
                    msgs = [self.parser.decode(bytearray(frame))]
                else:
                    msgs = self.parser.parse_buffer(frame) or []
            except M.MAVError:
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    continue
                if msg.get_srcSystem() == SYSTEM_ID and msg.get_srcComponent() in (
                        AUTOPILOT_COMPID, CAMERA_COMPID, GIMBAL_COMPID):
                    continue  # our own echo
                self.transport.add_peer(addr)
                self._message(msg, now_s)

    def _message(self, msg: M.MAVLink_message, now_s: float) -> None:
        kind = msg.get_type()
        self.ap.note_gcs_traffic(now_s)
        cmd = command_from_message(msg)
        if cmd is not None:
            if is_for_us(msg.target_system):
                self.commands.handle(cmd, now_s)
            return
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            if is_for_us(msg.target_system) and msg.target_component in (0, AUTOPILOT_COMPID):
                self.ap.position_target(msg.coordinate_frame, msg.type_mask, msg.x, msg.y,
                                        msg.z, msg.yaw)
        elif kind == "PARAM_REQUEST_LIST":
            if is_for_us(msg.target_system) and msg.target_component in (0, AUTOPILOT_COMPID):
                for i in range(len(self.params)):
                    self._param_value(i)
        elif kind == "PARAM_REQUEST_READ":
            if is_for_us(msg.target_system) and msg.target_component in (0, AUTOPILOT_COMPID):
                index = msg.param_index
                if index < 0:
                    index = self.params.index_of(_param_name(msg.param_id))
                if index >= 0:
                    self._param_value(index)
        elif kind == "PARAM_SET":
            if is_for_us(msg.target_system) and msg.target_component in (0, AUTOPILOT_COMPID):
                name = _param_name(msg.param_id)
                if self.params.set_from_wire(name, msg.param_value, msg.param_type) is not None:
                    self.event("param_set", name=name, value=self.params.get(name))
                elif name in self.params.read_only:
                    self.say(SEV_WARNING, f"Param write denied ({name})")
                index = self.params.index_of(name)
                if index >= 0:
                    self._param_value(index)
        elif kind.startswith("MISSION_"):
            if is_for_us(getattr(msg, "target_system", 0)):
                self.mission.handle(msg, now_s)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.mav.timesync_send(int(now_s * 1e9), msg.ts1)
        elif kind == "PING":
            if msg.target_system == 0:
                self.mav.ping_send(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                   msg.get_srcComponent())
        elif kind == "REQUEST_DATA_STREAM":
            if self.opts.flavour == "ardupilot" and is_for_us(msg.target_system):
                self.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate,
                                                 bool(msg.start_stop), now_s)
        elif kind == "GIMBAL_MANAGER_SET_PITCHYAW":
            if is_for_us(msg.target_system) and msg.target_component in (0, AUTOPILOT_COMPID):
                self.gimbal.set_pitchyaw_message(msg)
        elif kind == "SETUP_SIGNING":
            self.event("setup_signing_ignored", src=msg.get_srcSystem())

    def _param_value(self, index: int) -> None:
        p = self.params.by_index(index)
        if p is None:
            return
        self.mav.param_value_send(p.name.encode(), self.params.encode(p), p.param_type,
                                  len(self.params), index)

    # ----- loop ----------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask the loop to end (safe from a signal handler)."""
        self._stop = True

    def _advance(self, now_s: float) -> None:
        dt = now_s - self._last_t_s
        if dt <= 0:
            return
        self._last_t_s = now_s
        if self.hover.active:
            self.vehicle.goal_offset = self.hover.goal_offset(now_s)
        self.vehicle.step(dt)
        self.gimbal.update(now_s, dt)
        speed = float(math.sqrt(float(self.vehicle.vel @ self.vehicle.vel)))
        self.battery.step(dt, self.ap.armed, speed)
        self.ap.update(now_s, self.battery.charge)
        self.mission.update(now_s)

    def run(self) -> None:
        """Serve until stop() or --duration."""
        o = self.opts
        self.log.write("start", 0.0, flavour=o.flavour, speedup=o.speedup, seed=o.seed,
                       link=f"{o.link.mode}:{o.link.host}:{o.link.port}",
                       system_id=SYSTEM_ID, autopilot_compid=AUTOPILOT_COMPID,
                       camera_compid=self.camera.component_id,
                       home_lat_deg=o.home.lat_deg, home_lon_deg=o.home.lon_deg,
                       home_alt_m=o.home.alt_m, signing=o.signing_key is not None,
                       require_signing=o.require_signing, camera=o.camera,
                       hover_wander_m=o.hover.wander_m, estimate_error_m=o.hover.error_m,
                       position_noise_m=o.hover.noise_m,
                       response=list(o.response) if o.response else None,
                       vertical_response=(list(o.vertical_response) if o.vertical_response
                                          else None),
                       gps_early_s=o.gps_early_s, gimbal=o.gimbal.present,
                       gimbal_compid=GIMBAL_COMPID if self.mav_gimbal is not None else (
                           AUTOPILOT_COMPID if o.gimbal.present else None),
                       gimbal_px4_output=o.gimbal.px4_output if o.flavour == "px4" else None,
                       gimbal_pitch_min_rad=o.gimbal.pitch_min_rad,
                       gimbal_pitch_max_rad=o.gimbal.pitch_max_rad,
                       gimbal_rate_rad_s=o.gimbal.rate_rad_s)
        state_period = 1.0 / o.state_log_rate_hz if o.state_log_rate_hz > 0 else math.inf
        try:
            while not self._stop:
                now = self.clock.now_s()
                if o.duration_s is not None and now >= o.duration_s:
                    break
                # Read what arrived before advancing: after a host stall the socket holds
                # setpoints sent in time, and advancing first would call them lost.
                for data, addr in self.transport.receive():
                    self._datagram(data, addr, now)
                self._advance(now)
                if o.signing_key is not None:
                    refresh_outgoing(self.mav)
                    if self.mav_cam is not None:
                        refresh_outgoing(self.mav_cam)
                    if self.mav_gimbal is not None:
                        refresh_outgoing(self.mav_gimbal)
                self.streams.emit_due(now)
                self.camera.update(now)
                self.transport.flush(now)
                if self.log.enabled and now >= self._next_state_s:
                    self._state_record(now)
                    self._next_state_s = max(self._next_state_s + state_period, now)
                wake = min(self.streams.next_due(), self.transport.next_due(),
                           now + MAX_STEP_S, self._next_state_s if self.log.enabled else math.inf)
                if self.mav_cam is not None:
                    wake = min(wake, self.camera.next_heartbeat_s)
                wake = min(wake, self.gimbal.next_due_s())
                self.transport.wait(self.clock.wall_delay_s(wake))
        finally:
            now = self.clock.now_s()
            if self.log.enabled:
                self._state_record(now)  # the last state is the final one, not 0.1 s old
            self.log.write("stop", now, armed=self.ap.armed, mode=self.ap.mode,
                           captures=sum(1 for c in self.camera.captures if c.result == 1),
                           commands_executed=self.commands.executed,
                           commands_deduplicated=self.commands.duplicates,
                           frames_rejected=self.rejected_frames,
                           signing={
                               k: getattr(self.checker.stats, k)
                               for k in self.checker.stats.__slots__},
                           datagrams_sent=self.transport.sent,
                           datagrams_received=self.transport.received)
            self.transport.close()
            self.log.close()


def _param_name(raw: object) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")
