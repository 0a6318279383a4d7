"""Ask a real SITL's gimbal and sim-vehicle's the same questions (docs/simulator.md, "Gimbal").

    PYTHONPATH=$PWD python benchmarks/measure_gimbal.py            # all four configurations
    PYTHONPATH=$PWD python benchmarks/measure_gimbal.py px4 ardupilot-none

Configurations: ``px4`` (PX4 SITL with MNT_MODE_IN 4, MNT_MODE_OUT 0, set at boot; the stub
with ``--px4-gimbal aux``), ``px4-none`` (factory), ``ardupilot`` (MNT1_TYPE 1 and
SERVO9_FUNCTION 7, then a reboot; the stub with ``--gimbal-pitch-max 20``, ArduPilot's
default), ``ardupilot-none`` (factory). The real ones run on PX4 instance 0 and ArduPilot
instance 8 (the ports this helper may use; tests/integration/sitl.py's slots cannot name
instance 8, so this is a script, not a test). A plain pymavlink probe (255/190, unused
params 0, never NaN) records every ack (None: none came), which gimbal messages arrive
unasked and what the attitude reports say after each command. Prints one JSON object per
configuration: {"real": ..., "stub": ..., "equal": bool, "differences": {...}}.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.integration.sitl import (  # noqa: E402
    INSTANCE_BASE_ENV,
    running_sitl,
    running_stub,
    set_param,
    wait_ready,
)
from tests.integration.sitl_probe import Probe  # noqa: E402

INSTANCE = {"px4": 0, "ardupilot": 8}
SPEEDUP = {"px4": 4.0, "ardupilot": 5.0}
CONFIGS = {
    "px4": ("px4", True, ["--px4-gimbal", "aux"]),
    "px4-none": ("px4", False, ["--no-gimbal"]),
    "ardupilot": ("ardupilot", True, ["--gimbal-pitch-max", "20"]),
    "ardupilot-none": ("ardupilot", False, ["--no-gimbal"]),
}
PX4_GIMBAL_PARAMS = ["--param", "MNT_MODE_IN=4", "--param", "MNT_MODE_OUT=0"]


def _pitch_deg(msg) -> float:
    w, x, y, z = msg.q
    return round(math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))))


def _last(probe: Probe, t0: float, kind: str):
    found = [m for t, m in probe.log if t >= t0 and m.get_type() == kind]
    return found[-1] if found else None


def _attitude(probe: Probe, t0: float) -> dict | None:
    m = _last(probe, t0, "GIMBAL_DEVICE_ATTITUDE_STATUS")
    if m is None:
        return None
    return {"pitch_deg": _pitch_deg(m), "flags": m.flags, "device_id": m.gimbal_device_id,
            "compid": m.get_srcComponent()}


def gimbal_answers(probe: Probe) -> dict:
    """The gimbal questions, on the vehicle's clock."""
    out: dict[str, object] = {}
    t0 = probe.boot_ms / 1000.0
    probe.sim_wait(4.0)
    out["unasked"] = sorted({f"{m.get_type()}@{m.get_srcComponent()}" for t, m in probe.log
                             if t >= t0 and m.get_type().startswith("GIMBAL_")})
    t1 = probe.boot_ms / 1000.0
    out["request"] = {str(i): probe.command(512, i) for i in (280, 281, 283, 285, 158)}
    probe.sim_wait(1.0)
    info = _last(probe, t1, "GIMBAL_MANAGER_INFORMATION")
    out["manager_information"] = None if info is None else {
        "cap_flags": info.cap_flags, "device_id": info.gimbal_device_id,
        "pitch_deg": [round(math.degrees(info.pitch_min)), round(math.degrees(info.pitch_max))]}
    out["boot_attitude"] = _attitude(probe, t1)
    out["interval_285"] = probe.command(511, 285, 200_000)
    out["interval_158"] = probe.command(511, 158, 200_000)
    steps = [("pitchyaw_before_control", (1000, -40)),
             ("configure", (1001, 255, 190, -1, -1)),
             ("pitchyaw", (1000, -40)),
             ("pitchyaw_beyond_limit", (1000, -120)),
             ("mount_control", (205, -30, 0, 0, 0, 0, 0, 2)),
             ("mount_configure", (204, 2))]
    for name, (command, *params) in steps:
        t = probe.boot_ms / 1000.0
        result = probe.command(command, *params)
        probe.sim_wait(3.0)
        out[name] = {"result": result, "attitude": _attitude(probe, t + 2.0)}
    return out


def _ask(vehicle) -> dict:
    probe = Probe(vehicle)
    try:
        probe.start()
        return gimbal_answers(probe)
    finally:
        probe.m.close()


def _real(autopilot: str, gimbal: bool) -> dict:
    inst = INSTANCE[autopilot]
    os.environ[INSTANCE_BASE_ENV] = str(inst - 7 if inst > 7 else inst)
    slot = 7 if inst > 7 else 0
    extra = PX4_GIMBAL_PARAMS if autopilot == "px4" and gimbal else []
    with running_sitl(autopilot, slot, camera=False, speedup=SPEEDUP[autopilot],
                      ready=autopilot == "px4", extra=extra) as sitl:
        if autopilot == "ardupilot":
            if gimbal:  # mount backends are created at boot: set, then reboot in place
                set_param(sitl, "MNT1_TYPE", 1)
                set_param(sitl, "SERVO9_FUNCTION", 7)
                probe = Probe(sitl)
                try:
                    probe.start()
                    probe.command(246, 1)
                finally:
                    probe.m.close()
                time.sleep(2.0)
            wait_ready(sitl, 120.0)
        return _ask(sitl)


def _stub(autopilot: str, args: list[str]) -> dict:
    with running_stub(autopilot, "--estimate-delay", "1", *args, speedup=10.0) as stub:
        return _ask(stub)


def _differences(real: dict, stub: dict) -> dict:
    return {k: {"real": real.get(k), "stub": stub.get(k)}
            for k in sorted(set(real) | set(stub)) if real.get(k) != stub.get(k)}


def main(argv: list[str]) -> int:
    """Measure the named configurations (default all); print JSON lines."""
    names = argv or list(CONFIGS)
    for name in names:
        autopilot, gimbal, stub_args = CONFIGS[name]
        started = time.monotonic()
        real = _real(autopilot, gimbal)
        stub = _stub(autopilot, stub_args)
        diff = _differences(real, stub)
        print(json.dumps({"config": name, "equal": not diff, "differences": diff,
                          "real": real, "stub": stub,
                          "wall_s": round(time.monotonic() - started, 1)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
