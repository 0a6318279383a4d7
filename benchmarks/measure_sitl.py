"""Measure what the real SITLs do, the behaviour sim-vehicle imitates (docs/simulator.md).

    PYTHONPATH=$PWD python benchmarks/measure_sitl.py ardupilot px4       # real, stub, ideal
    PYTHONPATH=$PWD python benchmarks/measure_sitl.py --vehicles stub px4 # sim-vehicle only
    UAV_SITL_INSTANCE_BASE=6 ... measure_sitl.py   # real ones on instances 6 (ArduPilot), 8 (PX4)

Vehicles (`--vehicles`, comma-separated, default all three): `real` (the SITL of
../shared/sitl), `stub` (sim-vehicle at its defaults), `ideal` (sim-vehicle --ideal);
`--seed N` for the stub's wander. Prints one JSON object per vehicle, then a markdown
table of the hover and tracking numbers side by side (docs/simulator.md holds one).

For each autopilot: boot to armable, the stream rates it sends unasked, the camera
parameters and the answers to the camera commands with and without a camera, then one
flight with a plain pymavlink client (not the project's link/): take off to 2 m, hover
30 s (estimate wander, true wander from the simulator's ground truth, the estimator's own
accuracy fields), a 2 m step north (rise time, overshoot), a setpoint moving at 1 m/s for
6 m (lag behind it), a 1 m step up and a setpoint climbing at 0.5 m/s for 6 s (the
vertical axis's own response), land. The real ones need ../shared/sitl. The camera and no-camera
runs of one autopilot use one SITL instance, one after the other.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.integration.sitl import running_sitl, running_stub  # noqa: E402
from tests.integration.sitl_probe import Probe, camera_answers  # noqa: E402

EARTH_RADIUS_M = 6_378_137.0
TRUTH = {"ardupilot": 164, "px4": 115}  # SIMSTATE, HIL_STATE_QUATERNION (ground truth)


def rates(probe: Probe, window_s: float) -> dict[str, float]:
    """Messages per simulated second of each kind, unasked, over the last window_s."""
    t_end = probe.boot_ms / 1000.0
    counts: dict[str, int] = {}
    for t, msg in probe.log:
        if t >= t_end - window_s and msg.get_srcComponent() == 1:
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    return {k: round(v / window_s, 1) for k, v in sorted(counts.items())}


def local_xyz(probe: Probe, t0: float, t1: float) -> list[tuple[float, float, float, float]]:
    """(t, n, e, d) of LOCAL_POSITION_NED in [t0, t1]."""
    return [(t, m.x, m.y, m.z) for t, m in probe.since(t0, "LOCAL_POSITION_NED") if t <= t1]


def truth_xyz(probe: Probe, t0: float, t1: float) -> list[tuple[float, float, float]]:
    """(t, n, e) of the simulator's ground truth in [t0, t1], metres from its first sample
    (sim-vehicle: its state log's true pose)."""
    state_log = getattr(probe.sitl, "state_log", None)
    if state_log is not None:
        rows = [json.loads(line) for line in Path(state_log).read_text().splitlines()]
        return [(r["t_s"], r["north_m"], r["east_m"]) for r in rows
                if r.get("kind") == "state" and t0 <= r["t_s"] <= t1]
    kind = "SIMSTATE" if probe.sitl.autopilot == "ardupilot" else "HIL_STATE_QUATERNION"
    rows = [(t, m) for t, m in probe.since(t0, kind) if t <= t1]
    if not rows:
        return []
    lat0 = rows[0][1].lat / 1e7
    lon0 = (rows[0][1].lng if kind == "SIMSTATE" else rows[0][1].lon) / 1e7
    out = []
    for t, m in rows:
        lon = (m.lng if kind == "SIMSTATE" else m.lon) / 1e7
        out.append((t, math.radians(m.lat / 1e7 - lat0) * EARTH_RADIUS_M,
                    math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return out


def hover_stats(probe: Probe, t0: float, t1: float, target: tuple[float, float, float]
                ) -> dict[str, float]:
    """Estimate wander about the target, true wander, estimate-minus-truth spread."""
    est = local_xyz(probe, t0, t1)
    out = {f"est_std_{a}_m": round(statistics.pstdev([r[i] for r in est]), 3)
           for i, a in ((1, "n"), (2, "e"), (3, "d"))}
    out["est_max_err_h_m"] = round(max(math.hypot(r[1] - target[0], r[2] - target[1])
                                       for r in est), 3)
    speeds = [math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2)
              for t, m in probe.since(t0, "LOCAL_POSITION_NED") if t <= t1]
    out["est_speed_median_m_s"] = round(statistics.median(speeds), 3)
    out["est_speed_max_m_s"] = round(max(speeds), 3)
    truth = truth_xyz(probe, t0, t1)
    if truth:
        out["true_std_n_m"] = round(statistics.pstdev([r[1] for r in truth]), 3)
        out["true_std_e_m"] = round(statistics.pstdev([r[2] for r in truth]), 3)
        diffs = []
        tn0, te0 = statistics.mean(r[1] for r in truth), statistics.mean(r[2] for r in truth)
        en0, ee0 = statistics.mean(r[1] for r in est), statistics.mean(r[2] for r in est)
        for t, n, e in truth:
            near = min(est, key=lambda r, t=t: abs(r[0] - t))
            diffs.append(math.hypot((near[1] - en0) - (n - tn0), (near[2] - ee0) - (e - te0)))
        out["est_minus_true_rms_h_m"] = round(math.sqrt(statistics.mean(d * d for d in diffs)), 3)
    acc = accuracy_fields(probe, t0, t1)
    out.update(acc)
    return out


def accuracy_fields(probe: Probe, t0: float, t1: float) -> dict[str, float]:
    """The estimator's own accuracy reports during hover (medians)."""
    out: dict[str, float] = {}
    ekf = probe.since(t0, "EKF_STATUS_REPORT")
    if ekf:
        out["ekf_pos_horiz_variance_median"] = round(
            statistics.median(m.pos_horiz_variance for _, m in ekf), 4)
    est = probe.since(t0, "ESTIMATOR_STATUS")
    if est:
        out["px4_pos_horiz_accuracy_median_m"] = round(
            statistics.median(m.pos_horiz_accuracy for _, m in est), 3)
        out["px4_pos_vert_accuracy_median_m"] = round(
            statistics.median(m.pos_vert_accuracy for _, m in est), 3)
    gps = probe.since(t0, "GPS_RAW_INT")
    if gps:
        out["gps_h_acc_median_m"] = round(statistics.median(m.h_acc for _, m in gps) / 1000, 3)
        out["gps_eph_median"] = statistics.median(m.eph for _, m in gps)
    return out


def step_stats(probe: Probe, t0: float, t1: float, start_n: float, step_m: float,
               up: bool = False) -> dict[str, float]:
    """Rise time (10-90 %), overshoot, settle time (within 0.1 m) of a north step (``up``:
    a step up, ``start_n`` then the starting height above the origin)."""
    est = local_xyz(probe, t0, t1)
    frac = [(t - t0, ((-d if up else n) - start_n) / step_m) for t, n, _, d in est]
    t10 = next((t for t, f in frac if f >= 0.1), None)
    t90 = next((t for t, f in frac if f >= 0.9), None)
    if t10 is None or t90 is None:  # never got there (a loaded machine, a stalled link)
        return {"rise_10_90_s": None, "overshoot_pct": None, "settle_0.1m_s": None}
    peak = max(f for _, f in frac)
    settle = max((t for t, f in frac if abs(f - 1) * abs(step_m) > 0.1), default=0.0)
    return {"rise_10_90_s": round(t90 - t10, 2), "overshoot_pct": round(100 * (peak - 1), 1),
            "settle_0.1m_s": round(settle, 2)}


def ramp_stats(probe: Probe, t0: float, t1: float, start_n: float, speed: float,
               up: bool = False) -> dict[str, float]:
    """Steady lag of the estimate behind a setpoint moving north at `speed` (``up``: up,
    ``start_n`` the starting height)."""
    est = local_xyz(probe, t0, t1)
    lags = [start_n + speed * (t - t0) - (-d if up else n) for t, n, _, d in est
            if t - t0 > 3.0]
    return {"lag_m_median": round(statistics.median(lags), 3),
            "lag_s": round(statistics.median(lags) / speed, 2)}


def fly(probe: Probe) -> dict[str, object]:
    """Take off, hover, step, ramp, land; the numbers of each phase."""
    ap = probe.sitl.autopilot
    for message_id, hz in ((32, 10), (193, 2), (230, 2), (24, 2), (TRUTH[ap], 10)):
        probe.interval(message_id, hz)
    probe.sim_wait(1.0)
    for _ in range(90):  # sim-vehicle --estimate-delay 41: as late as the real one
        if probe.since(probe.boot_ms / 1000.0 - 1.0, "LOCAL_POSITION_NED"):
            break
        probe.sim_wait(1.0)
    probe.sim_wait(2.0)
    pos = probe.since(0, "LOCAL_POSITION_NED")[-1][1]
    n0, e0, d_ground = pos.x, pos.y, pos.z
    hover = (n0, e0, d_ground - 2.0)
    if ap == "ardupilot":
        probe.command(176, 1, 4)  # GUIDED
        probe.command(400, 1)
        probe.command(22, 0, 0, 0, 0, 0, 0, 2.0)
        probe.sim_wait(8.0)
        probe.setpoint = hover
    else:
        probe.setpoint = hover
        probe.sim_wait(1.0)
        probe.command(176, 1, 6)  # OFFBOARD
        probe.command(400, 1)
    probe.sim_wait(12.0)
    t_hover = probe.boot_ms / 1000.0
    probe.sim_wait(30.0)
    result: dict[str, object] = {"hover": hover_stats(probe, t_hover, t_hover + 30.0, hover)}
    step_t = probe.boot_ms / 1000.0
    probe.setpoint = (n0 + 2.0, e0, hover[2])
    probe.sim_wait(10.0)
    result["step_2m"] = step_stats(probe, step_t, step_t + 10.0, n0, 2.0)
    ramp_t = probe.boot_ms / 1000.0
    start = n0 + 2.0
    while probe.boot_ms / 1000.0 < ramp_t + 6.0:
        probe.setpoint = (start + 1.0 * (probe.boot_ms / 1000.0 - ramp_t), e0, hover[2])
        probe.pump(probe.sitl.wall_s(0.05))
    result["ramp_1m_s"] = ramp_stats(probe, ramp_t, ramp_t + 6.0, start, 1.0)
    # the vertical axis, shaped separately (a climbing segment leaves its line when the
    # two lag differently): a 1 m step up, then a setpoint climbing at 0.5 m/s for 6 s
    north = start + 6.0
    probe.setpoint = (north, e0, hover[2])
    probe.sim_wait(8.0)
    step_t = probe.boot_ms / 1000.0
    probe.setpoint = (north, e0, hover[2] - 1.0)
    probe.sim_wait(10.0)
    result["step_up_1m"] = step_stats(probe, step_t, step_t + 10.0, -hover[2], 1.0, up=True)
    ramp_t = probe.boot_ms / 1000.0
    base = -hover[2] + 1.0
    while probe.boot_ms / 1000.0 < ramp_t + 6.0:
        probe.setpoint = (north, e0, -(base + 0.5 * (probe.boot_ms / 1000.0 - ramp_t)))
        probe.pump(probe.sitl.wall_s(0.05))
    result["ramp_up_0.5m_s"] = ramp_stats(probe, ramp_t, ramp_t + 6.0, base, 0.5, up=True)
    probe.setpoint = None
    probe.command(21)
    probe.sim_wait(15.0)
    return result


SLOT = {"ardupilot": 0, "px4": 2}
"""SITL slot of each autopilot (instance = UAV_SITL_INSTANCE_BASE + slot)."""


def measure(autopilot: str, vehicle: str, seed: int = 0) -> dict[str, object]:
    """All measurements of one autopilot (camera on), plus the no-camera answers, on the
    real SITL (`real`) or sim-vehicle at its defaults (`stub`) or ideal (`ideal`)."""
    if vehicle == "real":
        return _measure_on(autopilot, lambda camera: running_sitl(
            autopilot, SLOT[autopilot], camera=camera), {"vehicle": "real SITL"})
    stub_args = ["--seed", str(seed)] + (["--ideal"] if vehicle == "ideal" else [])
    return _measure_on(autopilot, lambda camera: running_stub(
        autopilot, *stub_args, *([] if camera else ["--no-camera"]), speedup=10.0),
        {"vehicle": f"sim-vehicle {' '.join(stub_args)}"})


def _measure_on(autopilot: str, start, out: dict[str, object]) -> dict[str, object]:
    out["autopilot"] = autopilot
    t = time.monotonic()
    with start(False) as sitl:
        probe = Probe(sitl)
        probe.start()
        out["no_camera"] = camera_answers(probe)
        probe.m.close()
    with start(True) as sitl:
        out["ready_wall_s"] = round(time.monotonic() - t, 1)
        probe = Probe(sitl)
        probe.start()
        probe.pump(sitl.wall_s(6.0))
        out["unasked_rates_hz"] = rates(probe, 5.0)
        out["camera"] = camera_answers(probe)
        wall0, sim0 = time.monotonic(), probe.boot_ms
        out.update(fly(probe))
        out["real_time_factor"] = round((probe.boot_ms - sim0) / 1000
                                        / (time.monotonic() - wall0), 1)
        probe.m.close()
    return out


TABLE_ROWS = (  # (label, phase, keys joined by " / ")
    ("hover: estimate std n / e / d (m)", "hover", ("est_std_n_m", "est_std_e_m", "est_std_d_m")),
    ("hover: estimate peak horizontal error (m)", "hover", ("est_max_err_h_m",)),
    ("hover: estimate speed median / max (m/s)", "hover",
     ("est_speed_median_m_s", "est_speed_max_m_s")),
    ("hover: true std n / e (m)", "hover", ("true_std_n_m", "true_std_e_m")),
    ("hover: estimate minus truth, rms horizontal (m)", "hover", ("est_minus_true_rms_h_m",)),
    ("PX4 pos_horiz_accuracy (m)", "hover", ("px4_pos_horiz_accuracy_median_m",)),
    ("2 m step: rise 10-90 % (s) / overshoot (%) / settle 0.1 m (s)", "step_2m",
     ("rise_10_90_s", "overshoot_pct", "settle_0.1m_s")),
    ("1 m/s ramp: lag (m) / (s)", "ramp_1m_s", ("lag_m_median", "lag_s")),
    ("1 m step up: rise 10-90 % (s) / overshoot (%) / settle 0.1 m (s)", "step_up_1m",
     ("rise_10_90_s", "overshoot_pct", "settle_0.1m_s")),
    ("0.5 m/s climb: lag (m) / (s)", "ramp_up_0.5m_s", ("lag_m_median", "lag_s")),
)


def table(results: list[dict[str, object]]) -> str:
    """The hover and tracking numbers of every measured vehicle, one column each."""
    heads = [f"{r['autopilot']}: {r['vehicle']}" for r in results]
    lines = ["| | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for label, phase, keys in TABLE_ROWS:
        cells = []
        for r in results:
            got = r.get(phase, {})
            values = [got.get(k) for k in keys] if isinstance(got, dict) else []
            cells.append(" / ".join("-" if v is None else f"{v:g}" for v in values))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    """Measure each autopilot on each vehicle asked for; JSON lines, then the table."""
    vehicles = ["real", "stub", "ideal"]
    seed = 0
    names = []
    args = iter(argv)
    for a in args:
        if a == "--vehicles":
            vehicles = next(args).split(",")
        elif a == "--seed":
            seed = int(next(args))
        else:
            names.append(a)
    results = []
    for name in names or ["ardupilot", "px4"]:
        for vehicle in vehicles:
            results.append(measure(name, vehicle, seed))
            print(json.dumps(results[-1]), flush=True)
    print(table(results))


if __name__ == "__main__":
    main(sys.argv[1:])
