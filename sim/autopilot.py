"""Mode and arming state machines of the two flavours, PX4 and ArduPilot Copter.

The point is to refuse what the real autopilots refuse, with their result codes and a
STATUSTEXT reason (MAVLINK_NOTES sections 1, 2, 7, 9), so a client that works here has
already met the rules it will meet in the field. The motion itself is sim.kinematics.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sim.kinematics import Multicopter, Target, wrap_pi
from sim.params import ParamStore
from sim.wire import mavlink

R_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
R_TEMP = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
R_DENIED = mavlink.MAV_RESULT_DENIED
R_UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
R_FAILED = mavlink.MAV_RESULT_FAILED

SEV_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
SEV_WARNING = mavlink.MAV_SEVERITY_WARNING
SEV_INFO = mavlink.MAV_SEVERITY_INFO

MASK_POS_YAW = 0x09F8  # 2552: position + yaw, what MAVSDK set_position_ned sends
MASK_POS = 0x0DF8  # 3576: position only
MASK_POS_VEL_YAW = 0x09C0  # 2496: position + velocity feed-forward + yaw
MASK_POS_VEL_ACC_YAW = 0x0800  # 2048: position + velocity + acceleration + yaw
ACCEPTED_MASKS = (MASK_POS_YAW, MASK_POS, MASK_POS_VEL_YAW, MASK_POS_VEL_ACC_YAW)
"""What both real autopilots accept; the feed-forward is not modelled (the stub's
controller follows the position): it only tells a target without it
(``Target.position_only``: ArduPilot shapes its vertical axis apart)."""
FORCE_MAGIC = 21196
TAKEOFF_REACHED_M = 0.15
POSITION_LOSS_LAND_S = 1.0
"""Position estimate invalid this long in the air: land (PX4 and ArduPilot EKF failsafes)."""
BATTERY_CRITICAL = 0.05


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode for a PX4 main/sub mode (notes section 1)."""
    return (main << 16) | (sub << 24)


PX4_MODES: dict[tuple[int, int], str] = {
    (1, 0): "MANUAL", (2, 0): "ALTCTL", (3, 0): "POSCTL", (5, 0): "ACRO", (6, 0): "OFFBOARD",
    (7, 0): "STABILIZED", (8, 0): "RATTITUDE", (4, 1): "READY", (4, 2): "TAKEOFF",
    (4, 3): "LOITER", (4, 4): "MISSION", (4, 5): "RTL", (4, 6): "LAND",
}
PX4_MODE_IDS = {name: ids for ids, name in PX4_MODES.items()}
PX4_MANUAL = {"MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED", "RATTITUDE"}

AP_MODES: dict[int, str] = {
    0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND",
    16: "POSHOLD", 17: "BRAKE", 20: "GUIDED_NOGPS", 21: "SMART_RTL",
}
AP_MODE_IDS = {name: num for num, name in AP_MODES.items()}
AP_NEEDS_POSITION = {"AUTO", "GUIDED", "LOITER", "RTL", "POSHOLD", "BRAKE", "SMART_RTL"}


@dataclass(frozen=True, slots=True)
class Window:
    """A span of simulated time [start_s, start_s + duration_s)."""

    start_s: float
    duration_s: float

    def contains(self, t_s: float) -> bool:
        """True while t_s is inside the window."""
        return self.start_s <= t_s < self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class AutopilotTiming:
    """Simulator-only timings (the rest are parameters a client can read)."""

    estimate_ready_s: float = 5.0
    failsafe_land_after_s: float = 10.0
    gps_glitches: tuple[Window, ...] = ()
    motor_stop_at_s: float | None = None  # the vehicle disarms itself then, in the air or not
    # Loss timeouts (COM_OF_LOSS_T, FS_GCS_TIMEOUT) never shorter than this many
    # simulated seconds. At a high speed-up 1 s of vehicle time is a few ms of host time,
    # and a host scheduling stall (GC, a busy core) is not something a real vehicle's link
    # would see; the vehicle sets it to speed-up x 0.1 s, so it matters only above 10x.
    min_link_loss_s: float = 0.0

    def loss_timeout_s(self, configured_s: float) -> float:
        """The configured loss timeout, stretched to cover a host stall at speed-up."""
        return max(configured_s, self.min_link_loss_s)


class Autopilot(ABC):
    """Shared behaviour; subclasses hold the flavour's modes, result codes and wording."""

    flavour = "generic"
    autopilot_type = mavlink.MAV_AUTOPILOT_GENERIC

    def __init__(self, vehicle: Multicopter, params: ParamStore, timing: AutopilotTiming,
                 say: Callable[[int, str], None], event: Callable[..., None]) -> None:
        self.vehicle = vehicle
        self.params = params
        self.timing = timing
        self._say = say
        self._event = event
        self.armed = False
        self._motors_stopped = False  # --motor-stop-at has struck
        self.mode = "LOITER"
        self.behaviour = "idle"  # idle | hold | takeoff | land | rtl | track
        self.now_s = 0.0
        self.armed_at_s = 0.0
        self.airborne_since_arm = False
        self.touchdown_at_s: float | None = None
        self.last_setpoint_s = -math.inf
        self.setpoint: Target | None = None
        self.failsafe_hold_since_s: float | None = None
        self.position_lost_since_s: float | None = None
        self.last_gcs_s: float | None = None
        self.rtl_phase = ""
        self.battery_charge = 1.0
        self._estimate_was_ok = False
        # The mission engine (sim.mission) says whether a mission is stored.
        self.has_mission: Callable[[], bool] = lambda: False
        # Called when a landing starts (the gimbal manager levels the gimbal on PX4).
        self.on_land: Callable[[], None] = lambda: None

    # ----- shared state ------------------------------------------------------------------
    def estimate_ok(self) -> bool:
        """Position estimate valid: some seconds after boot and outside any GPS glitch."""
        if self.now_s < self.timing.estimate_ready_s:
            return False
        return not any(w.contains(self.now_s) for w in self.timing.gps_glitches)

    def in_air(self) -> bool:
        """Not resting on the ground."""
        return not self.vehicle.on_ground

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state."""
        if not self.in_air():
            if self.armed and self.behaviour == "takeoff":
                return mavlink.MAV_LANDED_STATE_TAKEOFF
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.behaviour == "takeoff":
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.behaviour == "land" or (self.behaviour == "rtl" and self.rtl_phase == "land"):
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def base_mode(self) -> int:
        """HEARTBEAT.base_mode: custom mode enabled, plus armed."""
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def system_status(self) -> int:
        """HEARTBEAT.system_status."""
        if self.failsafe_hold_since_s is not None:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    @abstractmethod
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode for the current mode."""
        ...

    def note_gcs_traffic(self, now_s: float) -> None:
        """A message from a ground station arrived (ArduPilot's GCS failsafe watches this)."""
        self.last_gcs_s = now_s

    def say(self, severity: int, text: str) -> None:
        """STATUSTEXT plus a state-log event."""
        self._say(severity, text)

    def _set_mode(self, mode: str, reason: str = "command") -> None:
        if mode != self.mode:
            self._event("mode", mode=mode, previous=self.mode, reason=reason)
        self.mode = mode

    # ----- behaviours --------------------------------------------------------------------
    def _hold(self) -> None:
        v = self.vehicle
        if not self.in_air():
            self.behaviour = "idle"
            v.set_target(None)
            return
        n, e, d = v.stopping_point()
        self.behaviour = "hold"
        v.set_target(Target(n, e, d, v.yaw_rad), restart_lag=True)

    def _land(self) -> None:
        v = self.vehicle
        if not self.in_air():
            self.behaviour = "idle"
            v.set_target(None)
            return
        n, e, _ = v.stopping_point()
        self.behaviour = "land"
        v.set_target(Target(n, e, 0.0, v.yaw_rad, land=True), restart_lag=True)
        self.on_land()

    def _takeoff(self, height_m: float) -> None:
        v = self.vehicle
        self.behaviour = "takeoff"
        n, e = float(v.pos[0]), float(v.pos[1])
        down = min(-height_m, float(v.pos[2]))
        v.set_target(Target(n, e, down, v.yaw_rad), restart_lag=True)

    def _rtl(self) -> None:
        if not self.in_air():
            self.behaviour = "idle"
            self.vehicle.set_target(None)
            return
        self.behaviour = "rtl"
        self.rtl_phase = "climb"
        v = self.vehicle
        down = min(float(v.pos[2]), -self._rtl_height_m())
        v.set_target(Target(float(v.pos[0]), float(v.pos[1]), down, v.yaw_rad),
                     restart_lag=True)

    def _rtl_height_m(self) -> float:
        return 10.0

    def _track_setpoint(self) -> None:
        self.behaviour = "track"
        if self.setpoint is not None:
            self.vehicle.set_target(self.setpoint)

    # ----- arming ------------------------------------------------------------------------
    def _do_arm(self) -> None:
        self.armed = True
        self.vehicle.motors_on = True
        self.armed_at_s = self.now_s
        self.airborne_since_arm = False
        self.touchdown_at_s = None
        self._event("armed", armed=True)

    def _do_disarm(self, reason: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self.vehicle.motors_on = False
        self.vehicle.set_target(None)
        self.behaviour = "idle"
        self.failsafe_hold_since_s = None
        self._event("armed", armed=False, reason=reason)

    # ----- periodic ----------------------------------------------------------------------
    def update(self, now_s: float, battery_charge: float) -> None:
        """Run timers: takeoff done, touchdown, auto-disarm, failsafes."""
        self.now_s = now_s
        self.battery_charge = battery_charge
        v = self.vehicle
        stop_at = self.timing.motor_stop_at_s
        if stop_at is not None and now_s >= stop_at and self.armed and not self._motors_stopped:
            # a kill switch, a crash detector or a pilot's forced disarm: nothing the
            # client asked for, and the mode stays what it was
            self._motors_stopped = True
            self.say(SEV_CRITICAL, "Emergency: motors stopped")
            self._do_disarm("motor stop")
        ok = self.estimate_ok()
        if ok != self._estimate_was_ok:
            self._estimate_was_ok = ok
            self._event("estimate", valid=ok)
            if ok:
                self.say(SEV_INFO, "Position estimate ready, home set")
            elif now_s >= self.timing.estimate_ready_s:
                self.say(SEV_CRITICAL, "GPS glitch: position estimate invalid")
        if not self.armed:
            return
        if self.in_air():
            self.airborne_since_arm = True
            self.touchdown_at_s = None
        if self.behaviour == "takeoff" and v.target is not None:
            if abs(float(v.pos[2]) - v.target.down_m) < TAKEOFF_REACHED_M:
                self._takeoff_done()
        if self.behaviour == "rtl":
            self._rtl_step()
        if self.in_air() and not ok:
            if self.position_lost_since_s is None:
                self.position_lost_since_s = now_s
            elif (now_s - self.position_lost_since_s >= POSITION_LOSS_LAND_S
                  and self.behaviour != "land"):
                self.say(SEV_CRITICAL, "Failsafe: no position estimate, landing")
                self._failsafe_land("position estimate lost")
        else:
            self.position_lost_since_s = None
        if self.in_air() and battery_charge < BATTERY_CRITICAL and self.behaviour != "land":
            self.say(SEV_CRITICAL, "Battery critical: landing")
            self._failsafe_land("battery critical")
        self._flavour_update(now_s)
        # Touchdown and auto-disarm.
        if not self.in_air():
            if self.airborne_since_arm:
                if self.touchdown_at_s is None:
                    self.touchdown_at_s = now_s
                    self._event("touchdown")
                    if self.behaviour in ("land", "rtl", "track", "hold", "mission"):
                        self.behaviour = "idle"
                        v.set_target(None)
                if now_s - self.touchdown_at_s >= self._disarm_after_landing_s():
                    self.say(SEV_INFO, "Landing detected, disarmed")
                    self._do_disarm("landed")
            elif self.behaviour != "takeoff" or v.target is None or v.target.down_m >= 0.0:
                if now_s - self.armed_at_s >= self._preflight_disarm_s():
                    self.say(SEV_INFO, self._preflight_disarm_text())
                    self._do_disarm("no takeoff after arming")

    def _rtl_step(self) -> None:
        v = self.vehicle
        t = v.target
        if t is None:
            return
        if self.rtl_phase == "climb" and abs(float(v.pos[2]) - t.down_m) < TAKEOFF_REACHED_M:
            self.rtl_phase = "return"
            v.set_target(Target(0.0, 0.0, t.down_m, v.yaw_rad))
        elif self.rtl_phase == "return" and math.hypot(float(v.pos[0]), float(v.pos[1])) < 0.3:
            self.rtl_phase = "land"
            v.set_target(Target(0.0, 0.0, 0.0, v.yaw_rad, land=True), restart_lag=True)

    def _failsafe_land(self, reason: str) -> None:
        self._set_mode(self._land_mode_name(), reason=reason)
        self.failsafe_hold_since_s = None
        self._land()

    # ----- hooks for the flavours ----------------------------------------------------------
    def _flavour_update(self, now_s: float) -> None:  # noqa: B027 (optional hook)
        """Per-step rules of one flavour only (ArduPilot's GCS failsafe); none by default."""

    @abstractmethod
    def _takeoff_done(self) -> None:
        ...

    @abstractmethod
    def _land_mode_name(self) -> str:
        ...

    @abstractmethod
    def _disarm_after_landing_s(self) -> float:
        ...

    @abstractmethod
    def _preflight_disarm_s(self) -> float:
        ...

    @abstractmethod
    def _preflight_disarm_text(self) -> str:
        ...

    # ----- commands (each returns a MAV_RESULT) -------------------------------------------
    arm_denied_prefix: str
    armed_text: str
    disarm_denied_text: str
    disarmed_text: str
    arm_refused_result: int

    def arm_disarm(self, params: Sequence[float]) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM: the same rules for both flavours, their words."""
        force = math.isfinite(params[1]) and int(params[1]) == FORCE_MAGIC
        if params[0] >= 0.5:
            if self.armed:
                return R_ACCEPTED
            if not force:
                reason = self._arm_refusal()
                if reason:
                    self.say(SEV_CRITICAL, self.arm_denied_prefix + reason)
                    return self.arm_refused_result
            self._do_arm()
            self.say(SEV_INFO, self.armed_text)
            self._after_arm()
            return R_ACCEPTED
        if not self.armed:
            return R_ACCEPTED
        if self.in_air() and not force:
            self.say(SEV_CRITICAL, self.disarm_denied_text)
            return self.arm_refused_result
        self._do_disarm("command")
        self.say(SEV_INFO, self.disarmed_text)
        return R_ACCEPTED

    def _after_arm(self) -> None:  # noqa: B027 (optional hook)
        """What the current mode does once armed (PX4 takes off or tracks); nothing here."""

    @abstractmethod
    def do_set_mode(self, params: Sequence[float]) -> int:
        """MAV_CMD_DO_SET_MODE."""
        ...

    @abstractmethod
    def nav_takeoff(self, params: Sequence[float]) -> int:
        """MAV_CMD_NAV_TAKEOFF."""
        ...

    def nav_land(self, params: Sequence[float]) -> int:
        """MAV_CMD_NAV_LAND: land where it is."""
        self._set_mode(self._land_mode_name())
        self.failsafe_hold_since_s = None
        self._land()
        self.say(SEV_INFO, "Landing at current position")
        return R_ACCEPTED

    def nav_rtl(self, params: Sequence[float]) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        if not self.estimate_ok():
            self.say(SEV_CRITICAL, "Return to launch denied: no position estimate")
            return self._refused_result()
        self._set_mode("RTL")
        self.failsafe_hold_since_s = None
        self._rtl()
        self.say(SEV_INFO, "Returning to launch")
        return R_ACCEPTED

    @abstractmethod
    def _refused_result(self) -> int:
        ...

    # ----- the mission engine's handles (sim.mission) ---------------------------------------
    mission_mode = "MISSION"

    def start_mission(self) -> bool:
        """MAV_CMD_MISSION_START: the mission mode, flown once armed."""
        if not self.estimate_ok():
            return False
        self._set_mode(self.mission_mode)
        self.failsafe_hold_since_s = None
        if self.armed:
            self.behaviour = "mission"
        return True

    def mission_land(self) -> None:
        """A NAV_LAND item: land where it is."""
        self._land()

    def mission_rtl(self) -> None:
        """A NAV_RETURN_TO_LAUNCH item."""
        self._rtl()

    @abstractmethod
    def position_target(self, frame: int, type_mask: int, x: float, y: float, z: float,
                        yaw: float) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED; True if honoured."""
        ...

    def _valid_target(self, frame: int, type_mask: int, x: float, y: float, z: float,
                      yaw: float) -> Target | None:
        if frame != mavlink.MAV_FRAME_LOCAL_NED or type_mask not in ACCEPTED_MASKS:
            return None
        if not all(math.isfinite(c) for c in (x, y, z)):
            return None
        plain = type_mask in (MASK_POS_YAW, MASK_POS)  # no feed-forward
        if type_mask != MASK_POS:  # the yaw is given
            if not math.isfinite(yaw):
                return None
            return Target(x, y, min(z, 0.0), wrap_pi(yaw), position_only=plain)
        return Target(x, y, min(z, 0.0), None, position_only=plain)


class Px4Autopilot(Autopilot):
    """PX4 multicopter: Commander's mode rules, offboard proof of life, failsafe to Hold."""

    flavour = "px4"
    autopilot_type = mavlink.MAV_AUTOPILOT_PX4

    def custom_mode(self) -> int:
        main, sub = PX4_MODE_IDS[self.mode]
        return px4_custom_mode(main, sub)

    def offboard_signal_ok(self) -> bool:
        """A setpoint younger than COM_OF_LOSS_T arrived."""
        timeout_s = self.timing.loss_timeout_s(self.params.get("COM_OF_LOSS_T"))
        return self.now_s - self.last_setpoint_s <= timeout_s

    def _refused_result(self) -> int:
        return R_TEMP

    def _land_mode_name(self) -> str:
        return "LAND"

    def _rtl_height_m(self) -> float:
        return self.params.get("RTL_RETURN_ALT")

    def _disarm_after_landing_s(self) -> float:
        return self.params.get("COM_DISARM_LAND")

    def _preflight_disarm_s(self) -> float:
        return self.params.get("COM_DISARM_PRFLT")

    def _preflight_disarm_text(self) -> str:
        return "Disarmed by auto preflight disarming"

    def _takeoff_height_m(self, p7: float) -> float:
        minimum = self.params.get("MIS_TAKEOFF_ALT")
        if math.isfinite(p7):
            # PX4's takeoff altitude is AMSL; below home + MIS_TAKEOFF_ALT it uses the minimum.
            return max(p7 - self._home_alt_m, minimum)
        return minimum

    _home_alt_m = 0.0

    def set_home_alt(self, alt_m: float) -> None:
        """AMSL altitude of home (NAV_TAKEOFF param7 is AMSL in PX4)."""
        self._home_alt_m = alt_m

    def _takeoff_done(self) -> None:
        self._set_mode("LOITER", reason="takeoff complete")
        self._hold()

    def _flavour_update(self, now_s: float) -> None:
        if self.mode == "OFFBOARD" and not self.offboard_signal_ok():
            action = int(self.params.get("COM_OBL_RC_ACT"))
            if action == 4 or action >= 6:
                self.say(SEV_CRITICAL, "Failsafe: offboard signal lost, landing")
                self._failsafe_land("offboard signal lost")
            elif action == 5:
                self.say(SEV_CRITICAL, "Failsafe: offboard signal lost, Hold")
                self._set_mode("LOITER", reason="offboard signal lost")
                self._hold()
                self.failsafe_hold_since_s = now_s
            else:
                self.say(SEV_CRITICAL, "Failsafe: offboard signal lost, Return")
                self._set_mode("RTL", reason="offboard signal lost")
                self._rtl()
        if (self.failsafe_hold_since_s is not None and self.mode == "LOITER"
                and now_s - self.failsafe_hold_since_s >= self.timing.failsafe_land_after_s):
            self.say(SEV_CRITICAL, "Failsafe: no offboard control for too long, landing")
            self._failsafe_land("failsafe hold timed out")

    # Arming wording and refusal codes, as each autopilot says them.
    arm_denied_prefix = "Arming denied: "
    armed_text = "Armed by external command"
    disarm_denied_text = "Disarming denied: not landed"
    disarmed_text = "Disarmed by external command"
    arm_refused_result = R_TEMP

    def _after_arm(self) -> None:
        if self.mode == "TAKEOFF":
            self._takeoff(self._takeoff_height_m(math.nan))
        elif self.mode == "MISSION":
            self.behaviour = "mission"
        elif self.mode == "OFFBOARD":
            self._track_setpoint()

    def _arm_refusal(self) -> str:
        if not self.estimate_ok():
            return "position estimate not ready"
        if self.battery_charge < 0.10:
            return "battery low"
        if self.mode in PX4_MANUAL:
            return "no manual control input"
        if self.mode == "OFFBOARD" and not self.offboard_signal_ok():
            return "no offboard signal"
        if self.mode == "MISSION" and not self.has_mission():
            return "no mission"
        return ""

    def do_set_mode(self, params: Sequence[float]) -> int:
        if not all(math.isfinite(p) for p in params[:3]):
            return R_DENIED
        if not int(params[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return R_UNSUPPORTED
        key = (int(params[1]), int(params[2]))
        if key == (4, 0):
            key = (4, 3)
        mode = PX4_MODES.get(key)
        if mode is None:
            self.say(SEV_CRITICAL, f"Unknown mode {key[0]}/{key[1]}")
            return R_DENIED
        if mode == self.mode and mode != "OFFBOARD":
            return R_ACCEPTED
        if not self.armed:
            # Commander: any mode change is allowed while disarmed.
            self._set_mode(mode)
            return R_ACCEPTED
        label = mode.capitalize()
        if mode == "MISSION" and self.has_mission() and self.estimate_ok():
            self.failsafe_hold_since_s = None
            self._set_mode("MISSION")
            self.behaviour = "mission"
            return R_ACCEPTED
        if mode in PX4_MANUAL or mode == "MISSION" or mode == "READY":
            self.say(SEV_CRITICAL, f"Switching to {label} is currently not possible")
            return R_TEMP
        if mode != "LAND" and not self.estimate_ok():
            self.say(SEV_CRITICAL, f"Switching to {label} is currently not possible: "
                                   "no position")
            return R_TEMP
        if mode == "OFFBOARD":
            if not self.offboard_signal_ok():
                self.say(SEV_CRITICAL, "Switching to Offboard is currently not possible")
                return R_TEMP
            self._set_mode("OFFBOARD")
            self.failsafe_hold_since_s = None
            self._track_setpoint()
            return R_ACCEPTED
        self.failsafe_hold_since_s = None
        self._set_mode(mode)
        if mode == "LOITER":
            self._hold()
        elif mode == "LAND":
            self._land()
        elif mode == "RTL":
            self._rtl()
        elif mode == "TAKEOFF":
            self._takeoff(self._takeoff_height_m(math.nan))
        return R_ACCEPTED

    def nav_takeoff(self, params: Sequence[float]) -> int:
        if not self.estimate_ok():
            self.say(SEV_CRITICAL, "Takeoff denied: no position estimate")
            return R_TEMP
        height = self._takeoff_height_m(params[6])
        if math.isfinite(params[6]) and params[6] - self._home_alt_m < height - 1e-6:
            self.say(SEV_INFO, f"Using minimum takeoff altitude: {height:.2f} m")
        self.failsafe_hold_since_s = None
        self._set_mode("TAKEOFF")
        if self.armed:
            self._takeoff(height)
        return R_ACCEPTED

    def position_target(self, frame: int, type_mask: int, x: float, y: float, z: float,
                        yaw: float) -> bool:
        target = self._valid_target(frame, type_mask, x, y, z, yaw)
        if target is None:
            return False
        if target.yaw_rad is None:
            target = dataclasses.replace(target, yaw_rad=self.vehicle.yaw_rad)
        self.setpoint = target
        self.last_setpoint_s = self.now_s
        if self.mode == "OFFBOARD" and self.armed:
            self._track_setpoint()
        return True


class ArduPilotAutopilot(Autopilot):
    """ArduCopter: GUIDED takeoff rules, position targets only in GUIDED, DISARM_DELAY."""

    flavour = "ardupilot"
    autopilot_type = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.mode = "STABILIZE"
        self._gcs_failsafe_done = False

    mission_mode = "AUTO"

    def custom_mode(self) -> int:
        return AP_MODE_IDS[self.mode]

    def _refused_result(self) -> int:
        return R_FAILED

    def _land_mode_name(self) -> str:
        return "LAND"

    def _rtl_height_m(self) -> float:
        return self.params.get("RTL_ALT") / 100.0

    def _disarm_after_landing_s(self) -> float:
        if self.mode in ("LAND", "RTL", "SMART_RTL"):
            return 1.0
        return self.params.get("DISARM_DELAY")

    def _preflight_disarm_s(self) -> float:
        delay = self.params.get("DISARM_DELAY")
        return delay if delay > 0 else math.inf

    def _preflight_disarm_text(self) -> str:
        return "Auto disarmed: no takeoff"

    def _takeoff_done(self) -> None:
        # GUIDED stays GUIDED and holds the takeoff point until a position target arrives.
        t = self.vehicle.target
        self.behaviour = "track"
        self.setpoint = t
        self._event("takeoff_complete")

    def _flavour_update(self, now_s: float) -> None:
        enabled = int(self.params.get("FS_GCS_ENABLE"))
        if not enabled or self.last_gcs_s is None or not self.in_air():
            return
        continue_auto = int(self.params.get("FS_OPTIONS")) & 2
        if self.mode == "AUTO" and continue_auto:
            return  # FS_OPTIONS bit 1: a mission goes on without the ground station
        silent_s = now_s - self.last_gcs_s
        if silent_s < self.timing.loss_timeout_s(self.params.get("FS_GCS_TIMEOUT")):
            self._gcs_failsafe_done = False
            return
        if self._gcs_failsafe_done:
            return
        self._gcs_failsafe_done = True
        if enabled in (4, 5, 7):
            self.say(SEV_CRITICAL, "GCS Failsafe: landing")
            self._failsafe_land("GCS failsafe")
        else:
            self.say(SEV_CRITICAL, "GCS Failsafe: RTL")
            self._set_mode("RTL", reason="GCS failsafe")
            self._rtl()

    arm_denied_prefix = ""
    armed_text = "Arming motors"
    disarm_denied_text = "Disarm: vehicle is flying"
    disarmed_text = "Disarming motors"
    arm_refused_result = R_FAILED

    def _arm_refusal(self) -> str:
        if not self.estimate_ok():
            return "PreArm: Need Position Estimate"
        if self.battery_charge < 0.10:
            return "PreArm: Battery below minimum"
        if self.mode == "AUTO":
            return "Arm: Mode not armable"
        if self.mode in ("RTL", "LAND", "SMART_RTL", "BRAKE"):
            return "Arm: Mode not armable"
        return ""

    def do_set_mode(self, params: Sequence[float]) -> int:
        if not int(params[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return R_UNSUPPORTED
        mode = AP_MODES.get(int(params[1]))
        if mode is None:
            self.say(SEV_WARNING, f"Mode change to {int(params[1])} failed: unknown mode")
            return R_FAILED
        if mode in AP_NEEDS_POSITION and not self.estimate_ok():
            self.say(SEV_WARNING, f"Mode change to {mode} failed: requires position")
            return R_FAILED
        if mode == "AUTO" and self.armed and not self.has_mission():
            self.say(SEV_WARNING, "Mode change to AUTO failed: no mission")
            return R_FAILED
        if mode == self.mode:
            return R_ACCEPTED
        self._set_mode(mode)
        self.failsafe_hold_since_s = None
        if not self.armed:
            return R_ACCEPTED
        if mode == "LAND":
            self._land()
        elif mode == "AUTO":
            self.behaviour = "mission"
        elif mode in ("RTL", "SMART_RTL"):
            self._rtl()
        else:
            # GUIDED without a target, LOITER/POSHOLD/BRAKE/ALT_HOLD with centred sticks, AUTO
            # without a mission: all hold where they are.
            self._hold()
            if mode == "GUIDED":
                self.setpoint = self.vehicle.target
        return R_ACCEPTED

    def nav_takeoff(self, params: Sequence[float]) -> int:
        height = params[6]
        if not self.armed:
            self.say(SEV_WARNING, "Takeoff failed: not armed")
            return R_FAILED
        if self.in_air():
            self.say(SEV_WARNING, "Takeoff failed: already flying")
            return R_FAILED
        if self.mode != "GUIDED":
            self.say(SEV_WARNING, f"Takeoff failed: {self.mode} does not support takeoff")
            return R_FAILED
        if not math.isfinite(height) or height <= -float(self.vehicle.pos[2]):
            self.say(SEV_WARNING, "Takeoff failed: target below current altitude")
            return R_FAILED
        self._takeoff(height)
        return R_ACCEPTED

    def position_target(self, frame: int, type_mask: int, x: float, y: float, z: float,
                        yaw: float) -> bool:
        if self.mode != "GUIDED" or not self.armed:
            return False  # dropped silently, as ArduCopter outside GUIDED
        if not self.in_air() and self.behaviour != "takeoff":
            return False  # on the ground a position target does not take off: NAV_TAKEOFF does
        target = self._valid_target(frame, type_mask, x, y, z, yaw)
        if target is None:
            # Unsupported frame or mask combination: the vehicle stops and holds.
            self._hold()
            self.setpoint = self.vehicle.target
            return False
        if target.yaw_rad is None:
            v = self.vehicle
            dn, de = target.north_m - float(v.pos[0]), target.east_m - float(v.pos[1])
            yaw = math.atan2(de, dn) if math.hypot(dn, de) > 0.5 else v.yaw_rad
            target = dataclasses.replace(target, yaw_rad=yaw)
        self.setpoint = target
        self.last_setpoint_s = self.now_s
        self._track_setpoint()  # a target during takeoff replaces the takeoff, as in GUIDED
        return True


def make_autopilot(flavour: str, vehicle: Multicopter, params: ParamStore,
                   timing: AutopilotTiming, say: Callable[[int, str], None],
                   event: Callable[..., None]) -> Autopilot:
    """The state machine for `flavour` ('px4' or 'ardupilot')."""
    cls = Px4Autopilot if flavour == "px4" else ArduPilotAutopilot
    return cls(vehicle, params, timing, say, event)
