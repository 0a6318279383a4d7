"""Pre-flight checks, before anything moves: can this vehicle fly this mission now?

The mission's duration (climb and descent included) against ``battery_budget_s``, the
battery above ``battery_min_percent``, the vehicle not already armed (``--resume``: unless
it is flying, to be taken over in the air), a camera that can
take and confirm a photograph (``link.camera_check``; before the estimate's wait, which
can take a minute), and a valid position estimate within ``arm_timeout_s`` (else the
vehicle is asked to arm once, so that its own reasons are reported). A path that
pitches the camera needs a gimbal reaching every pitch (``link.gimbal_check``).
"""

from __future__ import annotations

import math

from link import camera_check, gimbal_check
from link.actions import Actions, in_air
from link.commands import CommandDenied, LinkTimeout
from link.gimbal import GimbalClient
from link.results import Outcome
from link.session import Abort, Session
from mission.path import MissionPath
from mission.trajectory import plan_timing


def preflight(session: Session, actions: Actions, path: MissionPath) -> None:
    """Run the checks above; raise ``Abort`` (or ``CommandDenied``) naming what failed."""
    s = session
    v = s.vehicle
    s.reporter.update(phase="pre-flight")
    state = s.telemetry.state()
    flying = state.armed and in_air(state)
    if s.options.resume and not flying and s.options.done_rows >= set(path.captures):
        raise Abort(Outcome.COMPLETED, "nothing left to fly: every capture is in the log")
    timing = plan_timing(path, v)
    climb_s = v.takeoff_height_m / v.max_speed_v_m_s
    needed_s = timing.duration_s + 2 * climb_s
    s.log.event("preflight", mission_s=round(timing.duration_s, 2),
                budget_s=v.battery_budget_s)
    if needed_s > v.battery_budget_s:
        raise Abort(Outcome.REFUSED, f"the mission needs about {needed_s:.0f} s of flight, "
                                     f"more than battery_budget_s = "
                                     f"{v.battery_budget_s:g} s")
    state = s.telemetry.state()
    if state.battery_percent is not None and state.battery_percent < v.battery_min_percent:
        raise Abort(Outcome.REFUSED, f"battery at {state.battery_percent:.0f} %, below "
                                     f"battery_min_percent = {v.battery_min_percent:g} %")
    if state.armed:
        if s.options.resume and in_air(state):
            s.log.event("flying_on_connect", time_s=s.clock.now_s())
        elif in_air(state):
            raise Abort(Outcome.REFUSED, "the vehicle is already flying: --resume LOG_DIR "
                                         "takes it over in the air; else land it first")
        else:
            raise Abort(Outcome.REFUSED, "the vehicle is already armed on the ground; let "
                                         "it disarm (or disarm it) before starting a mission")
    if s.options.camera_check:
        check_camera(s)  # before the estimate's wait: it can take a minute
    check_gimbal(s, path)  # never skipped: a pitched path flown level takes other images
    if not s.telemetry.position_valid():
        s.note("waiting for the vehicle's position estimate")
        got = s.wait(lambda st: s.telemetry.position_valid(st), v.arm_timeout_s)
        if got is None:
            actions.probe_arming()
    s.log.event("preflight_ok", battery_percent=state.battery_percent)


def check_camera(session: Session) -> None:
    """Refuse before arming when the vehicle cannot take and confirm a photograph."""
    s = session
    # ArduPilot triggers through its own camera library even with a camera component
    components = () if s.flavour.camera_on_autopilot else s.camera_components
    names = () if components else camera_check.PARAMS[s.flavour.name]
    values = s.read_params(names)
    verdict = camera_check.judge(s.flavour.name, components, values)
    s.log.event("camera_check", ok=verdict.ok, how=verdict.how, params=values)
    if not verdict.ok:
        raise Abort(Outcome.REFUSED, verdict.fix)
    s.note(f"camera: {verdict.how}")


def check_gimbal(session: Session, path: MissionPath) -> None:
    """Refuse before arming when the path pitches the camera and the vehicle has no gimbal
    reaching every planned pitch; on success the session gets its ``GimbalClient``.

    A level path needs no gimbal (a fixed camera is level), but a vehicle that has one is
    pointed level and confirmed at every capture like any other pitch: a gimbal left
    where it booted (ArduPilot's servo mount starts mid-range, about -35 deg) or where a
    pilot's stick put it would photograph the floor."""
    s = session
    client = GimbalClient(s.link, s.commander, s.clock, autopilot=s.flavour.name)
    info = client.discover(poll=s.poll)
    if info is None and not gimbal_check.pitched_captures(path):
        s.log.event("gimbal_check", ok=True, component_id=None, gimbal_device_id=None,
                    pitch_min_rad=None, pitch_max_rad=None)
        return  # a level path on a fixed camera flies as before
    limits = None if info is None else (info.pitch_min_rad, info.pitch_max_rad)
    verdict = gimbal_check.judge(path, s.flavour.name, limits)
    s.log.event("gimbal_check", ok=verdict.ok, component_id=None if info is None
                else info.component_id, gimbal_device_id=None if info is None
                else info.gimbal_device_id, pitch_min_rad=None if limits is None
                else round(limits[0], 5), pitch_max_rad=None if limits is None
                else round(limits[1], 5))
    if not verdict.ok:
        raise Abort(Outcome.REFUSED, verdict.message)
    first = path.rows[path.captures[0]].pitch_rad
    try:  # take control and point at the first capture while still on the ground
        client.point(first, poll=s.poll)
    except (CommandDenied, LinkTimeout) as error:
        raise Abort(Outcome.REFUSED, f"the gimbal would not take a pitch: {error}") from None
    s.gimbal = client
    s.note(f"gimbal: pitch {math.degrees(limits[0]):.0f} .. {math.degrees(limits[1]):.0f} "
           f"deg (component {info.component_id}, device {info.gimbal_device_id})")
