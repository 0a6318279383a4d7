"""sim-vehicle behaves as the real autopilots do (issue 9): camera answers, and one mission.

The same plain probe (tests/integration/sitl_probe.py) asks a real SITL and sim-vehicle
for the camera parameters (ArduPilot CAM1_TYPE, PX4 TRIG_MODE / TRIG_INTERFACE), sends
IMAGE_START_CAPTURE and DO_DIGICAM_CONTROL, and records each ack (None: no ack at all) and
which confirmation came. With and without a camera, the answers must be identical, so a
pre-flight camera check behaves against the stub as against the real vehicle.

Then fly-mission flies one mission of the demo's shape (two rows of three captures, a
climb, the corners between) on each real SITL and on sim-vehicle at its DEFAULTS (same
flavour, same vehicle.yaml): the same outcome, the same log shape (milestones in order),
the same confirmation messages and image numbering, and the statistics that tell a real
hover from an ideal one (capture pose error, cross-track error) of the same order of
magnitude. Skips, saying so, when ../shared/sitl is absent.

A real SITL with a camera boots once per autopilot (``real_runs``): it flies the mission
first (image numbers from a fresh boot, as the stub's), then answers the camera questions
(acks, parameters and kinds of confirmation carry no image number). Each SITL without a
camera boots for its answers alone.
"""

from __future__ import annotations

import statistics
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    ROOT,
    VEHICLE_YAML,
    flight_records,
    fly_cmd,
    logged_captures,
)
from tests.integration.sitl import running_sitl, running_stub, skip_without_sitl
from tests.integration.sitl_probe import Probe, camera_answers

pytestmark = [pytest.mark.integration, skip_without_sitl()]
TEST_TIMEOUT_S = 300  # the module's fixture flies PX4 SIH (lockstep: 2-8x on a loaded machine)

STUB_ARGS = {  # the stub's flags for the real SITL's default (camera) and --no-camera
    ("ardupilot", True): [],
    ("ardupilot", False): ["--no-camera"],
    ("px4", True): ["--px4-camera", "trigger"],
    ("px4", False): ["--no-camera"],
}
SLOT = {("ardupilot", True): 4, ("ardupilot", False): 5, ("px4", True): 6, ("px4", False): 7}


def _answers(vehicle) -> dict[str, object]:
    probe = Probe(vehicle)
    try:
        probe.start()
        return camera_answers(probe)
    finally:
        probe.m.close()


def _booted_answers(autopilot: str, camera: bool) -> dict[str, object]:
    """A fresh real SITL's camera answers; the SITL is stopped and its files removed.

    ArduPilot is asked at boot. PX4 only once armable: early in its boot it answers both
    camera commands FAILED and no parameter, and its trigger confirms nothing before its
    estimate is ready (both seen on the real SITL)."""
    ready = autopilot == "px4"
    with running_sitl(autopilot, SLOT[autopilot, camera], camera=camera, ready=ready) as sitl:
        answers = _answers(sitl)
    assert sitl.proc.poll() is not None and not sitl.workdir.exists(), "stopped, cleaned"
    return answers


@pytest.mark.parametrize(("autopilot", "camera"), list(STUB_ARGS),
                         ids=[f"{a}-{'camera' if c else 'no-camera'}" for a, c in STUB_ARGS])
def test_camera_answers_of_the_stub_are_the_real_ones(autopilot: str, camera: bool,
                                                      real_runs: Callable[[str], RealRun]):
    if camera:  # the SITL that flew the mission, asked after it landed
        real = real_runs(autopilot).answers
    else:
        real = _booted_answers(autopilot, camera)
    with running_stub(autopilot, *STUB_ARGS[autopilot, camera]) as stub:
        simulated = _answers(stub)
    assert real == simulated
    assert bool(real["confirmations"]) == camera, real  # and the real one is as documented


SITL_PATH = Path(__file__).parent / "data" / "sitl_path.csv"
STUB_SPEEDUP = 20
SAME_ORDER = 3.0
""""The same order of magnitude": within this factor either way. The stub is one seeded
draw of a random hover, the real one another (stub/real seen: 0.65-1.7). An ideal stub
(--ideal) is caught against PX4 SIH: capture error max 0.05 (its floor) vs 0.26 m,
cross-track 0.05 vs 0.46 m (docs/simulator.md, "Stub vs SITL: one mission")."""
FLOOR_M = 0.05
"""Below this, errors count as this: half of settle_position_m, under which the capture
policy takes a photograph at once on either vehicle, so smaller differences mean nothing."""

MILESTONES = frozenset({"connected", "camera", "preflight_ok", "armed", "takeoff_done",
                        "waypoint", "capture", "land", "disarmed", "landed", "session_end"})
"""The flight log's events that make its shape; estimate, mode and text events differ in
number between vehicles by nature."""


def _shape(records: list[dict]) -> list[str]:
    """The flight's milestones in order, each run of one kind (a row of captures) once.

    "landed" and "disarmed" come from two messages (EXTENDED_SYS_STATE, HEARTBEAT) that
    change within one update of each other at touch-down; which the client hears first
    is timing (seen both ways on ArduPilot SITL), so that pair counts in one order."""
    kinds = [r["event"] for r in records if r["event"] in MILESTONES]
    shape = [k for i, k in enumerate(kinds) if i == 0 or kinds[i - 1] != k]
    for i in range(len(shape) - 1):
        if shape[i:i + 2] == ["disarmed", "landed"]:
            shape[i:i + 2] = ["landed", "disarmed"]
    return shape


@dataclass(frozen=True, slots=True)
class Flown:
    """One fly-mission run: exit code, its log, the numbers compared."""

    autopilot: str
    code: int
    output: str
    records: list[dict]

    def stats(self) -> dict[str, float]:
        """Capture pose error (the client's, on the vehicle's estimate) median and max,
        the largest cross-track error of a segment, and the time from arming to landing
        on the vehicle's clock."""
        errors = [c["position_error_m"] for c in logged_captures(self.records)]
        end = self.records[-1]
        times = [r["time_s"] for r in self.records
                 if "time_s" in r and r["event"] in ("armed", "landed", "disarmed")]
        return {"capture_error_median_m": statistics.median(errors),
                "capture_error_max_m": max(errors),
                "cross_track_max_m": end["max_cross_track_m"],
                "mission_time_s": max(times) - min(times)}


def _fly(log_dir: Path, autopilot: str, *args: str, timeout_s: float) -> Flown:
    done = subprocess.run(fly_cmd(log_dir, "--autopilot", autopilot, *args,
                                  config=VEHICLE_YAML, path=SITL_PATH),
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    return Flown(autopilot, done.returncode, done.stdout[-2000:] + done.stderr[-2000:],
                 flight_records(log_dir))


@dataclass(frozen=True, slots=True)
class RealRun:
    """What one real SITL with a camera did: the mission flown, then its camera answers."""

    flown: Flown
    answers: dict[str, object]


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], RealRun]:
    """The real SITL's run per autopilot, made on first use (one boot for both uses)."""
    runs: dict[str, RealRun] = {}

    def run(autopilot: str) -> RealRun:
        if autopilot not in runs:
            tmp = tmp_path_factory.mktemp(f"vs-{autopilot}")
            with running_sitl(autopilot, SLOT[autopilot, True]) as sitl:
                real = _fly(tmp / "real", autopilot, "--link", sitl.link, timeout_s=240)
                answers = _answers(sitl)
            assert sitl.proc.poll() is not None and not sitl.workdir.exists(), \
                "stopped, cleaned"
            runs[autopilot] = RealRun(real, answers)
        return runs[autopilot]

    return run


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def flown(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
          real_runs: Callable[[str], RealRun]) -> tuple[Flown, Flown]:
    """The mission on the real SITL (camera on) and on sim-vehicle at its defaults."""
    autopilot = request.param
    tmp = tmp_path_factory.mktemp(f"vs-stub-{autopilot}")
    real = real_runs(autopilot).flown
    stub = _fly(tmp / "stub", autopilot, "--dry-run", "--speedup", str(STUB_SPEEDUP),
                timeout_s=120)
    print(f"{autopilot}: real {real.stats()}; stub {stub.stats()}")  # -s shows the numbers
    return real, stub


def test_stub_flies_the_mission_as_the_real_autopilot_does(flown: tuple[Flown, Flown]):
    """Same outcome, log shape, confirmation messages and image numbering.

    Real hover is random: either vehicle may miss a capture at first and retake it as a
    second chance before home, so captures are compared as the set of rows each took, and
    the numbering by its first index (the autopilot's) and its order (one up per image)."""
    real, stub = flown
    assert real.code == stub.code == 0, f"real: {real.output}\nstub: {stub.output}"
    assert _shape(stub.records) == _shape(real.records)
    real_caps, stub_caps = logged_captures(real.records), logged_captures(stub.records)
    assert sorted(c["row"] for c in stub_caps) == sorted(c["row"] for c in real_caps)
    assert {c["confirmation"] for c in stub_caps} == {c["confirmation"] for c in real_caps}
    for caps in (real_caps, stub_caps):
        indices = [c["image_index"] for c in caps]
        assert indices == sorted(indices) and len(set(indices)) == len(indices), indices
    assert stub_caps[0]["image_index"] == real_caps[0]["image_index"]
    assert real.records[-1]["outcome"] == stub.records[-1]["outcome"]


BOUNDED = {
    "ardupilot": ("capture_error_median_m", "capture_error_max_m", "mission_time_s"),
    "px4": ("capture_error_median_m", "capture_error_max_m", "cross_track_max_m",
            "mission_time_s"),
}
"""The statistics compared per autopilot. ArduPilot's cross-track is not: on this path
(straight segments, stops at every row) the real SITL left the line by up to 0.19 m
(climbs shift it sideways), 0.07 m on 2026-12-22, following the setpoints' feed-forward,
which the stub does not model (0.02 m: it lags the same on every axis; position-only,
its ArduPilot vertical response leaves the climb as the SITL does, 0.17 against 0.18 m;
docs/simulator.md, "Stub vs SITL: one mission" and "The vertical axis")."""


@pytest.mark.parametrize("key", sorted({k for keys in BOUNDED.values() for k in keys}))
def test_stub_hover_and_tracking_errors_are_of_the_real_order(flown: tuple[Flown, Flown],
                                                              key: str):
    """The stub's default hovers and cuts corners as much as the real autopilot, and takes
    as long, within SAME_ORDER (errors below FLOOR_M count as FLOOR_M): not equal, not
    ideal."""
    real_flight, stub_flight = flown
    autopilot = real_flight.autopilot
    if key not in BOUNDED[autopilot]:
        pytest.skip(f"{key} is not comparable on {autopilot} (see BOUNDED)")
    floor = FLOOR_M if key.endswith("_m") else 0.0
    real, stub = (max(f.stats()[key], floor) for f in flown)
    ratio = stub / real
    assert 1 / SAME_ORDER <= ratio <= SAME_ORDER, (
        f"{key}: stub {stub:.3f} vs real {real:.3f} (ratio {ratio:.2f})")
