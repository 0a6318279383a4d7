"""Which telemetry messages go out and how often, on simulated time.

PX4 streams its defaults unasked; ArduPilot starts at rate 0 and streams only what a client
requests (SET_MESSAGE_INTERVAL or the legacy REQUEST_DATA_STREAM), as its SR_* defaults do
(notes section 9). Slots missed by less than CATCH_UP_S are caught up (loop wake-up jitter at
high speed-ups); after a longer stall the missed slots are skipped, never sent as a flood.
"""

from __future__ import annotations

from collections.abc import Callable

from sim.wire import mavlink

M = mavlink
PX4_DEFAULT_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,  # real PX4 SIH: 1 Hz unasked
}
ARDUPILOT_DEFAULT_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
}
ARDUPILOT_REQUESTED_HZ: dict[int, float] = {
    msg_id: hz for msg_id, hz in PX4_DEFAULT_HZ.items() if msg_id not in ARDUPILOT_DEFAULT_HZ
} | {M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0}
"""Rate a message gets when SET_MESSAGE_INTERVAL asks for the default (interval 0)."""

DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                        M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
}
"""ArduPilot's SR_* groups, reduced to the messages this simulator emits."""

MIN_INTERVAL_S = 0.002
CATCH_UP_S = 0.25
"""Simulated seconds a stream may fall behind and still catch up (wake-up jitter at high
speed-ups is a few wall milliseconds)."""


class StreamScheduler:
    """Interval per message id and the next simulated time it is due."""

    def __init__(self, flavour: str, emitters: dict[int, Callable[[], None]],
                 extra_defaults: dict[int, float] | None = None) -> None:
        self.flavour = flavour
        self.emitters = emitters
        self._defaults = (PX4_DEFAULT_HZ if flavour == "px4" else ARDUPILOT_DEFAULT_HZ) | (
            extra_defaults or {})  # e.g. the gimbal's unasked streams (sim.gimbal_manager)
        self.interval_s: dict[int, float] = {}
        self.next_due_s: dict[int, float] = {}
        for msg_id, hz in self._defaults.items():
            self._set(msg_id, 1.0 / hz, 0.0)

    def _set(self, msg_id: int, interval_s: float, now_s: float) -> None:
        if interval_s <= 0:
            self.interval_s.pop(msg_id, None)
            self.next_due_s.pop(msg_id, None)
            return
        self.interval_s[msg_id] = max(MIN_INTERVAL_S, interval_s)
        self.next_due_s[msg_id] = now_s

    def set_message_interval(self, msg_id: int, interval_us: float, now_s: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, >0 microseconds."""
        if msg_id not in self.emitters or msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return False
        if interval_us < 0:
            self._set(msg_id, 0.0, now_s)
        elif interval_us == 0:
            hz = self._defaults.get(msg_id) or ARDUPILOT_REQUESTED_HZ.get(msg_id, 1.0)
            self._set(msg_id, 1.0 / hz, now_s)
        else:
            self._set(msg_id, interval_us / 1e6, now_s)
        return True

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, now_s: float) -> None:
        """Legacy REQUEST_DATA_STREAM (ArduPilot and MAVProxy use it)."""
        if stream_id == M.MAV_DATA_STREAM_ALL:
            groups = list(DATA_STREAM_GROUPS.values())
        else:
            groups = [DATA_STREAM_GROUPS.get(stream_id, ())]
        for group in groups:
            for msg_id in group:
                self._set(msg_id, 1.0 / rate_hz if start and rate_hz > 0 else 0.0, now_s)

    def emit_due(self, now_s: float) -> int:
        """Send every message that is due; returns how many went out."""
        sent = 0
        for msg_id, due in list(self.next_due_s.items()):
            if due <= now_s:
                self.emitters[msg_id]()
                sent += 1
                interval = self.interval_s[msg_id]
                due += interval
                if due < now_s - CATCH_UP_S:
                    due = now_s  # a real stall: skip the missed slots, never flood
                self.next_due_s[msg_id] = due
        return sent

    def next_due(self) -> float:
        """Earliest due time of any stream (inf if none)."""
        return min(self.next_due_s.values(), default=float("inf"))
