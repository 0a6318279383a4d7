"""``fly-mission --mode mission --resume``: what the earlier sessions left, and where to go on.

A mission-mode client that died or lost its link does not stop the vehicle: the
autopilot flies its uploaded mission on and the camera items keep firing. The resumed
client reads the earlier sessions' flight log (``EarlierCaptures``: which captures are
logged, and which camera image index capture 0 got, so that every later image maps to
its capture by index), compares the vehicle's mission with the path's, and then either
follows the vehicle in the air or, when it has landed before the end, restarts the
mission at ``restart_item``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from mission.items import NAV_COMMANDS, MissionItem

LIVE_SOURCES = ("camera_image_captured", "camera_feedback")
"""Confirmations that carry the camera's own image index."""


@dataclass(frozen=True, slots=True)
class EarlierCaptures:
    """What the flight log of the earlier sessions says about this path's captures.

    ``logged`` are the capture indices (tour order) with a ``capture`` record;
    ``image_base`` is the camera's image index of capture 0 (PX4: CAMERA_IMAGE_CAPTURED's
    ``image_index``; ArduPilot: CAMERA_FEEDBACK's ``img_idx``), None when no earlier
    session learnt it. Capture k's image is then ``image_base + k``: the mission's camera
    items fire in order, one image each.
    """

    logged: frozenset[int]
    image_base: int | None


def earlier_captures(records: Sequence[dict]) -> EarlierCaptures:
    """``EarlierCaptures`` from the records of ``flight.jsonl`` (all sessions)."""
    logged = frozenset(int(r["index"]) for r in records
                       if r.get("event") == "capture" and isinstance(r.get("index"), int))
    bases: Counter[int] = Counter()
    for r in records:
        if (r.get("event") == "capture" and r.get("mode") == "mission"
                and r.get("confirmation") in LIVE_SOURCES
                and isinstance(r.get("image_index"), int) and isinstance(r.get("index"), int)):
            bases[r["image_index"] - r["index"]] += 1
        elif r.get("event") == "mission_started" and isinstance(r.get("image_base"), int):
            bases[r["image_base"]] += 1
    base = bases.most_common(1)[0][0] if bases else None
    return EarlierCaptures(logged=logged, image_base=base)


def restart_item(items: Sequence[MissionItem], camera_seqs: Sequence[int],
                 taken: set[int], first: int) -> int:
    """The first item not done, for a mission to be started again from the ground.

    That is the NAV item after the camera item of the last capture taken before the first
    one missing (ArduPilot's stay at the same pose skipped: its camera has fired), so the
    vehicle flies on along the path from where it stopped photographing; ``first`` (the
    mission's first item) if no capture was taken before the first missing one.
    """
    missing = [k for k in range(len(camera_seqs)) if k not in taken]
    if not missing or missing[0] == 0:
        return first
    camera = camera_seqs[missing[0] - 1]
    navs = [i for i in range(camera + 1, len(items)) if int(items[i].command) in NAV_COMMANDS]
    shot_at = max(i for i in range(first, camera) if int(items[i].command) in NAV_COMMANDS)
    for seq in navs:
        if items[seq].params[4:] != items[shot_at].params[4:]:
            return seq  # (build_mission writes ArduPilot's stay as a copy of the waypoint)
    return navs[-1] if navs else first
