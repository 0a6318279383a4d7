"""One position-estimate source, with hysteresis: changes, not flips."""

from __future__ import annotations

from link.estimate import PREFERRED_SOURCE, EstimateFilter


def test_the_first_report_is_the_state_and_a_change_must_last() -> None:
    f = EstimateFilter(hysteresis_s=1.0, preferred="ekf_status_report")
    first = f.offer(False, "ekf_status_report", 10.0)
    assert first is not None and first.valid is False
    assert f.offer(True, "ekf_status_report", 10.5) is None  # pending
    assert f.offer(True, "ekf_status_report", 11.0) is None  # 0.5 s so far
    change = f.offer(True, "ekf_status_report", 11.5)  # lasted 1.0 s
    assert change is not None and change.valid is True and change.time_s == 11.5
    assert f.valid is True


def test_flips_shorter_than_the_hysteresis_are_counted_not_reported() -> None:
    f = EstimateFilter(hysteresis_s=1.0, preferred="ekf_status_report")
    f.offer(False, "ekf_status_report", 0.0)
    changes = []
    for k in range(20):  # valid for 0.5 s, invalid for 0.5 s, ten times
        changes.append(f.offer(k % 2 == 0, "ekf_status_report", 0.5 + 0.5 * k))
    assert [c for c in changes if c is not None] == []
    f.offer(True, "ekf_status_report", 20.0)
    change = f.offer(True, "ekf_status_report", 21.0)
    assert change is not None and change.flips == 10


def test_once_the_preferred_source_speaks_the_others_are_ignored() -> None:
    f = EstimateFilter(hysteresis_s=0.0, preferred=PREFERRED_SOURCE["ardupilot"])
    assert f.offer(True, "sys_status", 0.0) is not None  # fallback until it is heard
    f.offer(True, "ekf_status_report", 0.1)
    assert f.offer(False, "sys_status", 0.2) is None  # SYS_STATUS disagrees: ignored
    assert f.valid is True
    change = f.offer(False, "ekf_status_report", 0.3)
    assert change is not None and change.valid is False
