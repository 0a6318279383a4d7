"""sim-vehicle's parameter store: a firmware that lacks a parameter, or denies its write."""

from __future__ import annotations

from sim.config import VehicleLimits
from sim.params import REAL32, ParamStore


def test_an_absent_parameter_is_unlisted_and_unsettable() -> None:
    full = ParamStore("ardupilot", VehicleLimits())
    older = ParamStore("ardupilot", VehicleLimits(), absent=("GUID_TIMEOUT",))
    assert full.index_of("GUID_TIMEOUT") >= 0 and older.index_of("GUID_TIMEOUT") == -1
    assert len(older) == len(full) - 1
    assert older.by_name("GUID_TIMEOUT") is None
    assert older.set_from_wire("GUID_TIMEOUT", 0.25, REAL32) is None


def test_a_read_only_parameter_keeps_its_value() -> None:
    store = ParamStore("ardupilot", VehicleLimits(), read_only=("GUID_TIMEOUT",))
    assert store.set_from_wire("GUID_TIMEOUT", 0.25, REAL32) is None
    assert store.get("GUID_TIMEOUT") == 3.0
    assert store.set_from_wire("FS_GCS_TIMEOUT", 7.0, REAL32) is not None  # others still do
    assert store.get("FS_GCS_TIMEOUT") == 7.0
