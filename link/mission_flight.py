"""``fly-mission --mode mission``: the autopilot flies the path as its own MAVLink mission.

The session (connect, pre-flight, camera check, logs, Ctrl-C, safe stop) is ``Flight``'s;
this sequencer replaces take-off, rows and landing:

1. Build the mission items of the vehicle's flavour (``mission.items``: NAV_WAYPOINT
   with hold and yaw, CONDITION_YAW on ArduPilot, the gimbal and camera items each one
   runs) from
   the mission file's georeference, upload them and download them back to compare
   (``link.mission_transfer``). A refusal (MISSION_ACK error) or a mismatch clears the
   vehicle's mission and ends the session REFUSED (exit 1).
2. ArduPilot: set FS_OPTIONS bit 1 (continue AUTO when the ground station is lost)
   and WPNAV_RADIUS to ``settle_position_m``; PX4: NAV_MC_ALT_RAD (a waypoint's height
   acceptance) to the items' acceptance radius (``mission.items.acceptance_radius_m``);
   read back.
3. Arm in the hold mode (PX4 HOLD, ArduPilot GUIDED) and send MISSION_START.
4. Follow MISSION_CURRENT and MISSION_ITEM_REACHED; log each camera confirmation as a
   capture of the next capture row, with the pose the vehicle reported, exactly as
   offboard mode logs it. A lost link does not stop the vehicle: the client waits up to
   ``link_loss_abort_s`` for it to come back, then picks up from the vehicle's current
   item; PX4 images confirmed while the link was down are asked for again by index
   (CAMERA_IMAGE_CAPTURED), ArduPilot's CAMERA_FEEDBACK cannot be, so those are logged
   as unconfirmed.
5. The mission ends with NAV_LAND (``end_action: land``; the vehicle disarms) or with
   its last item reached (``hover``).

With ``--resume`` (``link.mission_resume``) steps 1-3 become: download the vehicle's
mission and compare it with the path's (another mission is refused), read
MISSION_CURRENT, recognise the images taken while no client listened (by the camera's
image count and indices), then follow the vehicle if it is flying its mission, or, if
it has landed before the end, run the pre-flight checks and start the mission again at
the first item not done (MISSION_SET_CURRENT).
"""

from __future__ import annotations

import math
import threading

from link import autopilots, wire
from link.actions import MODE_CONFIRM_S, TAKEOFF_MARGIN_S
from link.capture_step import pose_dict, row_pose
from link.commands import CommandDenied, LinkTimeout, params
from link.flight import Flight
from link.mission_resume import EarlierCaptures, restart_item
from link.mission_transfer import MissionRejected, MissionTransfer, differences, vehicle_items
from link.preflight import preflight
from link.results import CaptureRecord, FlightOptions, MissingCapture, MissReason, Outcome
from link.session import Abort, LinkLost, Reporter
from mission.config import VehicleConfig
from mission.frames import wrap_pi
from mission.georef import Georef
from mission.items import (
    CAMERA_COMMANDS,
    NAV_COMMANDS,
    Command,
    acceptance_radius_m,
    build_mission,
)
from mission.path import MissionPath

FS_OPTIONS_CONTINUE_AUTO = 2  # ArduCopter FS_OPTIONS bit 1
_IMAGE_CAPTURED_MESSAGE_ID = 263
MISSION_END_MARGIN_S = 120.0
"""Vehicle seconds beyond the planned flight time before the client gives up waiting."""


class MissionModeFlight(Flight):
    """One session of flying ``path`` as an uploaded mission (see the module docstring)."""

    def __init__(self, path: MissionPath, vehicle: VehicleConfig, options: FlightOptions,
                 georef: Georef, reporter: Reporter | None = None,
                 resume: EarlierCaptures | None = None) -> None:
        super().__init__(path, vehicle, options, reporter)
        self.georef = georef
        self.resume = resume
        self._items: list = []
        self._picked_up: str | None = None  # --resume: "flying", "finished" or "restart"
        self._lock = threading.Lock()
        self._images: list[wire.ImageCaptured] = []  # confirmations not yet logged
        self._seen: set[tuple[str, int]] = set()
        self._pitch_at: dict[tuple[str, int], float | None] = {}  # gimbal pitch per image
        self._reached: list[int] = []
        self._current: int | None = None
        # the furthest item the vehicle has been at since MISSION_START (ArduPilot goes
        # back to item 1 once it has landed and disarmed)
        self._furthest = -1
        self._camera_seqs: list[int] = []  # seq of the k-th camera item
        self._camera_navs: list[int] = []  # seq of the NAV item that starts it
        self._logged: set[int] = set()  # capture indices logged (confirmed or not)
        self._last_seq = 0
        self._land_seq: int | None = None
        self._first_image: int | None = None
        self._image_base: int | None = None  # img_idx of capture 0 (ArduPilot)
        if resume is not None:
            self._logged |= resume.logged
            self._image_base = resume.image_base

    # ------------------------------------------------------------------ events

    def _on_event(self, event: wire.Event) -> None:
        with self._lock:
            if isinstance(event, wire.ImageCaptured) and event.ok:
                key = (event.source, event.index)
                if key not in self._seen:
                    self._seen.add(key)
                    self._images.append(event)
                    gimbal = self.session.gimbal
                    # the gimbal's last report before the confirmation, on the reader
                    # thread: by the time the capture is logged, the vehicle may have run
                    # the next row's gimbal item (ArduPilot SITL at 10x: 0.1 s later)
                    self._pitch_at[key] = None if gimbal is None else gimbal.measured_rad()
            elif isinstance(event, wire.MissionCurrent):
                self._current = event.seq
                if self.session.flight_start_s is not None:
                    self._furthest = max(self._furthest, event.seq)
            elif isinstance(event, wire.MissionItemReached):
                self._reached.append(event.seq)

    # ------------------------------------------------------------------ take-off

    def _prepare(self) -> list:
        """Listen, and build the vehicle's items and the indices the flight follows."""
        v, flavour = self.vehicle, self.session.flavour
        self.link.listen(self._on_event)
        plan = build_mission(self.path, v, self.georef, flavour.name)
        items = vehicle_items(plan, flavour.name)
        self._camera_seqs = [i for i, it in enumerate(items) if it.command in CAMERA_COMMANDS]
        navs = [i for i, it in enumerate(items) if int(it.command) in NAV_COMMANDS]
        self._camera_navs = [max(n for n in navs if n < seq) for seq in self._camera_seqs]
        self._last_seq = len(items) - 1
        lands = [i for i, it in enumerate(items) if it.command == Command.NAV_LAND]
        self._land_seq = lands[-1] if lands else None
        self._items = items
        return items

    def _take_off(self) -> None:
        if self.resume is not None:
            if self._picked_up == "restart":
                self._restart()
            return
        v, flavour = self.vehicle, self.session.flavour
        items = self._prepare()
        if flavour.name == "ardupilot":
            self._set_params({"FS_OPTIONS": (None, True),
                              "WPNAV_RADIUS": (v.settle_position_m * 100.0, False)})
        else:  # PX4 calls a waypoint reached within NAV_MC_ALT_RAD (0.8 m) of its height:
            # a 1 m climb was photographed at 0.3 m/s, 0.2 m short (sim-vehicle)
            self._set_params({"NAV_MC_ALT_RAD": (acceptance_radius_m(v, "px4"), False)})
        self.reporter.update(phase="upload")
        transfer = MissionTransfer(self.link, self.clock, v.command_timeout_s,
                                   v.command_retries, flavour.name)
        try:
            transfer.upload_and_verify(items)
        except MissionRejected as error:
            raise Abort(Outcome.REFUSED, f"{error}; the vehicle's mission was cleared"
                        ) from None
        self.log.event("mission_uploaded", items=len(items), resends=transfer.resends,
                       camera_items=self._camera_seqs, time_s=self.clock.now_s())
        count = self.camera.discover()
        if flavour.name == "px4":
            self._first_image = count  # PX4 cameras number images from 0: the next index
        elif count is not None:
            # ArduPilot's CAMERA_CAPTURE_STATUS image_count is its last img_idx (from 1):
            # capture 0's feedback will carry count + 1, every later one counts up
            self._image_base = count + 1
        self._stream_progress()
        self.actions.set_mode(flavour.control_mode if flavour.name == "ardupilot"
                                else flavour.hold_mode)
        self._start()

    def _stream_progress(self) -> None:
        try:  # progress at 1 Hz, also after an outage (ArduPilot streams only what is asked)
            self.commander.send(wire.Command.SET_MESSAGE_INTERVAL,
                                params(int(wire.Stream.MISSION_CURRENT), 1e6))
        except (CommandDenied, LinkTimeout) as error:
            self.log.event("stream_refused", stream="MISSION_CURRENT", reason=str(error))

    def _start(self, first_item: int = 0, armed: bool = False) -> None:
        """Arm (unless ``armed``) and send MISSION_START from ``first_item`` (PX4 makes
        param1 its current item: 0 would restart a mission from the beginning)."""
        if not armed:
            self.actions.arm()
        self.session.airborne = True
        self.session.flight_start_s = self.clock.now_s()
        self.commander.send(wire.Command.MISSION_START, params(first_item, 0))
        self.log.event("mission_started", time_s=self.clock.now_s(),
                       image_base=self._first_image if self.session.flavour.name == "px4"
                       else self._image_base)
        self.session.check_battery = True

    # ------------------------------------------------------------------ --resume

    def _preflight(self) -> None:
        if self.resume is None:
            super()._preflight()
            return
        self._pick_up()
        if self._picked_up == "restart":
            preflight(self.session, self.actions, self.path)  # the usual checks

    def _pick_up(self) -> None:
        """--resume: the vehicle's mission must be this path's; see where it stands."""
        s, flavour = self.session, self.session.flavour
        items = self._prepare()
        s.reporter.update(phase="download")
        transfer = MissionTransfer(self.link, self.clock, self.vehicle.command_timeout_s,
                                   self.vehicle.command_retries, flavour.name)
        try:
            got = transfer.download()
        except LinkTimeout as error:
            raise Abort(Outcome.REFUSED, f"--resume: cannot download the vehicle's mission: "
                                         f"{error}") from None
        problems = differences(items, got, flavour.name)
        if problems:
            raise Abort(Outcome.REFUSED, f"--resume: the vehicle's mission is not this "
                        f"path's ({problems[0]}); fly it anew without --resume")
        self._stream_progress()
        timeout_s = self.vehicle.command_timeout_s * (self.vehicle.command_retries + 1)
        if s.wait(lambda _s: self._current is not None, timeout_s) is None:
            raise Abort(Outcome.REFUSED, "--resume: the vehicle sends no MISSION_CURRENT")
        current = self._current
        state = self.telemetry.state()
        mission_mode = "AUTO" if flavour.name == "ardupilot" else "MISSION"
        flying = state.armed and flavour.in_mode(state.custom_mode, mission_mode)
        if state.armed and not flying:
            name = flavour.mode_name(state.custom_mode)
            raise Abort(Outcome.REFUSED, f"--resume: the vehicle is armed in {name}, not "
                                         f"flying its mission; land it first")
        if flavour.name == "px4":
            count = self.camera.discover()
            if self._image_base is not None:
                self._first_image = self._image_base
            elif count is not None:  # no earlier session learnt it: from the progress
                self._first_image = count - sum(1 for c in self._camera_seqs if c < current)
            if count is not None and self._first_image is not None:
                self._recover_images(max(0, min(count - self._first_image,
                                                len(self._camera_seqs))))
        self._furthest = current
        if flying:
            self._picked_up = "flying"
            s.airborne = True
            s.flight_start_s = self.clock.now_s()
            s.check_battery = True
        else:
            todo = [k for k in range(len(self._camera_seqs)) if k not in self._logged]
            self._picked_up = "restart" if todo else "finished"
        self.log.event("mission_picked_up", current=current, vehicle=self._picked_up,
                       armed=state.armed, logged=sorted(self._logged),
                       image_base=self._first_image if flavour.name == "px4"
                       else self._image_base, time_s=self.clock.now_s())
        s.note(f"resuming: the vehicle is at mission item {current} "
               f"({'flying it' if flying else 'on the ground'})")

    def _restart(self) -> None:
        """Start the mission again, from the ground, at the first item not done."""
        s, flavour = self.session, self.session.flavour
        first = 1 if flavour.name == "ardupilot" else 0
        taken = {k for k in self._logged if k not in {m.index for m in self._missing}}
        seq = restart_item(self._items, self._camera_seqs, taken, first)
        if flavour.name != "px4":
            # an image of a capture not logged may exist, unproven (its feedback was
            # missed): from here images map to captures by the vehicle's progress
            self._image_base = None
        self._set_current(seq)
        self.log.event("mission_restart", seq=seq, time_s=self.clock.now_s())
        self._furthest = seq
        if flavour.name == "ardupilot" and seq != first:
            # Copter takes off only with a NAV_TAKEOFF: climb in GUIDED, then AUTO
            self.actions.set_mode(flavour.control_mode)
            self.actions.arm()
            height = float(self._items[seq].params[6])
            self.commander.send(wire.Command.NAV_TAKEOFF, autopilots.takeoff_params(height))
            climb_s = height / self.vehicle.max_speed_v_m_s + TAKEOFF_MARGIN_S
            if s.wait(lambda st: st.pose is not None and abs(
                    -st.pose.down_m - height) < self.vehicle.settle_position_m,
                    climb_s) is None:
                raise Abort(Outcome.REFUSED, f"take-off did not reach {height:.2f} m")
            self._start(seq, armed=True)
            return
        self.actions.set_mode(flavour.control_mode if flavour.name == "ardupilot"
                              else flavour.hold_mode)
        self._start(seq)

    def _set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT until MISSION_CURRENT shows ``seq``."""
        v = self.vehicle
        for _ in range(v.command_retries + 1):
            self.link.send_mission_set_current(seq)
            if self.session.wait(lambda _s: self._current == seq, v.command_timeout_s):
                return
        raise Abort(Outcome.REFUSED, f"the vehicle did not set mission item {seq} current")

    def _set_params(self, wanted: dict[str, tuple[float | None, bool]]) -> None:
        """Set autopilot parameters (None: OR in ArduPilot's FS_OPTIONS continue-AUTO bit),
        read back."""
        component = self.telemetry.autopilot_component
        now = self.session.read_params(tuple(wanted))
        for name, (value, integer) in wanted.items():
            if value is None:
                value = float(int(now[name] or 0) | FS_OPTIONS_CONTINUE_AUTO)
            for _ in range(self.vehicle.command_retries + 1):
                self.link.send_param_set(component, name, value, integer)
                self.session.pause(self.vehicle.command_timeout_s)
                got = self.telemetry.param(component, name)
                if got is not None and math.isclose(got.value(False), value, abs_tol=1e-3):
                    break
            else:
                raise Abort(Outcome.REFUSED, f"could not set {name} to {value:g}")
            self.log.event("param_set", name=name, value=value)

    # ------------------------------------------------------------------ the mission

    def _fly_rows(self) -> None:
        self.reporter.update(phase="mission")
        if self._picked_up == "finished":  # --resume: landed, every capture accounted for
            self.session.in_control = False
            return
        budget_s = (self.vehicle.battery_budget_s + MISSION_END_MARGIN_S)
        deadline = self.clock.deadline(budget_s)
        while not self._mission_over():
            if deadline.expired():
                raise Abort(Outcome.INCOMPLETE, "the mission did not end in time")
            try:
                self.session.wait(lambda _s: self._mission_over() or self._has_images(), 1.0)
                self._log_images()
                self._check_mode()
            except LinkLost:
                self._ride_out_outage()
        self._log_images()
        self._recover_images(len(self._camera_seqs), final=True)  # every camera item ran
        self.session.in_control = False

    def _has_image(self, index: int) -> bool:
        with self._lock:
            return any(i.index == index for i in self._images)

    def _has_images(self) -> bool:
        with self._lock:
            return bool(self._images)

    def _mission_over(self) -> bool:
        state = self.telemetry.state()
        with self._lock:
            reached = set(self._reached)
        if self._land_seq is not None:
            landing = self._land_seq in reached or self._furthest >= self._land_seq
            return landing and not state.armed and self.session.flight_start_s is not None
        return self._last_seq in reached or (self._current is not None
                                             and self._current > self._last_seq)

    def _check_mode(self) -> None:
        state = self.telemetry.state()
        mission_mode = "AUTO" if self.session.flavour.name == "ardupilot" else "MISSION"
        if state.armed and not self.session.flavour.in_mode(state.custom_mode, mission_mode):
            started = self.session.flight_start_s is not None and \
                self.clock.now_s() - self.session.flight_start_s > MODE_CONFIRM_S
            if started:
                name = self.session.flavour.mode_name(state.custom_mode)
                raise Abort(Outcome.REFUSED, f"the vehicle left {mission_mode} for {name} "
                                             "(its failsafe or a pilot took over)")

    def _log_images(self) -> None:
        with self._lock:
            images, self._images = self._images, []
        for image in images:
            k = self._capture_of(image)
            if k is None:
                self.log.event("image_extra", image_index=image.index, source=image.source)
                continue
            if self._image_base is not None and image.source == "camera_feedback":
                self._recognise_before(k)
            self._record(k, image, "live")

    def _recognise_before(self, k: int) -> None:
        """ArduPilot: CAMERA_FEEDBACK's img_idx counts every image, so capture ``k``'s
        image proves those of the captures before it, whose feedback went out while no
        client listened (an outage, a killed client): log them by their index."""
        for j in range(k):
            if j not in self._logged:
                image = wire.ImageCaptured(component_id=self.camera.component_id,
                                           index=self._image_base + j, ok=True,
                                           time_boot_s=None, source="camera_feedback_index")
                self._record(j, image, "recognised")

    def _capture_of(self, image: wire.ImageCaptured) -> int | None:
        """Which capture a confirmation is: PX4's by image index; else the next one, or a
        later one when the vehicle's progress shows it has started that camera item."""
        if (self.session.flavour.name == "px4" and self._first_image is not None
                and image.source == "camera_image_captured"):
            k = image.index - self._first_image
        elif self._image_base is not None:
            k = image.index - self._image_base  # ArduPilot's img_idx counts every image
        else:
            k = min((j for j in range(len(self._capture_rows)) if j not in self._logged),
                    default=None)
            if k is None:
                return None
            current = self._current if self._current is not None else -1
            started = [j for j, nav in enumerate(self._camera_navs) if nav <= current]
            if started and started[-1] > k:
                k = started[-1]  # those before it were confirmed while the link was down
            self._image_base = image.index - k
        if not 0 <= k < len(self._capture_rows) or k in self._logged:
            return None
        return k

    def _record(self, k: int, image: wire.ImageCaptured, how: str) -> None:
        row_index = self._capture_rows[k]
        row = self.path.rows[row_index]
        state = self.telemetry.state()
        planned = row_pose(row)
        actual = self.alignment.to_cloud(state.pose) if state.pose is not None else None
        pos_err = yaw_err = None
        if actual is not None and how == "live":
            pos_err = math.dist((planned.x_m, planned.y_m, planned.z_m),
                                (actual.x_m, actual.y_m, actual.z_m))
            yaw_err = abs(wrap_pi(actual.yaw_rad - planned.yaw_rad))
        else:
            actual = None  # asked for again later: where the vehicle is now says nothing
        time_s = self.clock.now_s()
        self._logged.add(k)
        gimbal = self.session.gimbal  # the mission's gimbal items point it; this reads it
        commanded = None if gimbal is None else row.pitch_rad
        measured = (None if gimbal is None or how != "live"
                    else self._pitch_at.get((image.source, image.index)))
        self._captures.append(CaptureRecord(index=k, row=row_index, planned=planned,
                                            actual=actual, position_error_m=pos_err,
                                            yaw_error_rad=yaw_err, time_s=time_s,
                                            image_index=image.index, attempts=1,
                                            pitch_commanded_rad=commanded,
                                            pitch_measured_rad=measured))
        pitch = {} if commanded is None else {
            "pitch_commanded_rad": round(commanded, 5),
            "pitch_measured_rad": None if measured is None else round(measured, 5)}
        self.log.event("capture", index=k, row=row_index, image_index=image.index,
                       planned=pose_dict(planned), actual=pose_dict(actual),
                       position_error_m=None if pos_err is None else round(pos_err, 4),
                       yaw_error_rad=None if yaw_err is None else round(yaw_err, 5),
                       time_s=round(time_s, 3), confirmation=image.source, attempts=1,
                       mode="mission", recovered=how != "live", **pitch)

    # ------------------------------------------------------------------ link loss

    def _ride_out_outage(self) -> None:
        """The vehicle flies on: wait for the link, then catch up with the vehicle."""
        v = self.vehicle
        lost_at = self.clock.now_s()
        self.log.event("link_lost", time_s=lost_at, current=self._current)
        self.session.note("link lost: the vehicle flies its mission on; waiting", 4)
        back = self.telemetry.wait_for(
            lambda _s: (self.telemetry.silence_s() or 0.0) < v.heartbeat_timeout_s / 2,
            v.link_loss_abort_s, poll=self.session.drain_changes)
        if back is None:
            raise Abort(Outcome.LINK_LOST, f"link lost for {v.link_loss_abort_s:g} s; the "
                                           "vehicle flies its mission alone")
        self.session.pause(min(2.0, v.heartbeat_timeout_s))  # MISSION_CURRENT and images arrive
        self.log.event("link_recovered", time_s=self.clock.now_s(), current=self._current,
                       lost_s=round(self.clock.now_s() - lost_at, 2))
        self.session.note(f"link back; the vehicle is at mission item {self._current}")
        current = self._current if self._current is not None else 0
        self._recover_images(sum(1 for nav in self._camera_navs if nav < current))
        self._log_images()

    def _recover_images(self, passed: int, final: bool = False) -> None:
        """Confirmations of the first ``passed`` captures lost in an outage: PX4's are
        asked for by index; ArduPilot's cannot be: a later image's index proves them
        (``_recognise_before``), and at the end (``final``) those still unproven are
        logged unconfirmed."""
        for k in range(passed):
            if k in self._logged:
                continue
            row = self._capture_rows[k]
            if self.session.flavour.name == "px4" and self._first_image is not None:
                index = self._first_image + k
                try:
                    self.commander.send(wire.Command.REQUEST_MESSAGE,
                                        params(_IMAGE_CAPTURED_MESSAGE_ID, index),
                                        component_id=self.camera.component_id, retries=2)
                except (CommandDenied, LinkTimeout):
                    pass
                self.session.wait(lambda _s, i=index: self._has_image(i),
                                      self.vehicle.capture_timeout_s)
                with self._lock:
                    images, self._images = self._images, []
                match = [i for i in images if i.index == index]
                with self._lock:  # the others wait for their own turn
                    self._images = [i for i in images if i.index != index] + self._images
                if match:
                    self._record(k, match[0], "requested")
                    continue
            if self.session.flavour.name != "px4" and not final:
                continue  # a later CAMERA_FEEDBACK's img_idx may still prove it
            self._logged.add(k)
            self._missing.append(MissingCapture(k, row, "confirmation lost in a link outage",
                                                unconfirmed=True,
                                                kind=MissReason.NOT_CONFIRMED))
            self.log.event("capture_unconfirmed", index=k, row=row,
                           reason="the vehicle passed this camera item while the link was "
                                  "down; its confirmation cannot be asked for again")

    # ------------------------------------------------------------------ ending

    def _finish(self) -> None:
        self.session.airborne = self.telemetry.state().armed
        self.session.vehicle_left = "landed" if not self.session.airborne else "hovering"
        self.log.event("mission_over", time_s=self.clock.now_s(), reached=len(self._reached))

    def _final_outcome(self) -> tuple[Outcome, str]:
        earlier = len(self.resume.logged) if self.resume is not None else 0
        confirmed = len(self._captures) + earlier
        todo = len(self._capture_rows)
        before = f" ({earlier} in earlier sessions)" if earlier else ""
        if self._missing or confirmed < todo:
            rows = ", ".join(str(m.row) for m in self._missing)
            return (Outcome.INCOMPLETE, f"mission flown; {confirmed} of {todo} captures "
                    f"confirmed{before}" + (f"; unconfirmed at rows {rows}" if rows else ""))
        return Outcome.COMPLETED, f"mission flown; all {todo} captures confirmed{before}"
