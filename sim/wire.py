"""The one place sim/ pins the MAVLink dialect and version.

MAVLink 2 is forced before pymavlink is imported, and the ardupilotmega dialect is used for
both flavours because it is common.xml plus CAMERA_FEEDBACK (ArduPilot's capture confirmation).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

__all__ = ["mavlink", "new_mav"]

SYSTEM_ID = 1
AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
CAMERA_COMPID = mavlink.MAV_COMP_ID_CAMERA  # 100


def new_mav(writer: object, component_id: int) -> mavlink.MAVLink:
    """A pymavlink packer for one of our components; `writer.write(bytes)` gets each frame."""
    mav = mavlink.MAVLink(writer, srcSystem=SYSTEM_ID, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


def new_parser() -> mavlink.MAVLink:
    """A parser for incoming frames (signature checks are done before it, in sim.signing)."""
    parser = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=AUTOPILOT_COMPID)
    parser.robust_parsing = True
    return parser
