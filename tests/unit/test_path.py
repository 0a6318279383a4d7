"""path.csv and the padded format: round trip, and every malformed case located."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mission.errors import InputError
from mission.margins import CaptureMargins
from mission.path import (
    MissionPath,
    PathRow,
    format_path_csv,
    parse_padded,
    parse_path_csv,
    read_any,
    read_padded,
    read_path_csv,
    write_path_csv,
)

HEADER = "x,y,z,yaw,hold_s,capture\n"
GOOD = HEADER + "12.0,9.5,1.5,0.0,0.0,0\n12.0,5.0,4.0,-1.570796,1.0,1\n"
PITCHED = "x,y,z,yaw,hold_s,capture,pitch\n"


def test_parse_good_file() -> None:
    path = parse_path_csv(GOOD, "path.csv")
    assert len(path.rows) == 2
    assert path.rows[1] == PathRow(12.0, 5.0, 4.0, -1.570796, 1.0, True)
    assert path.captures == (1,)
    assert path.rows[0].position_m == (12.0, 9.5, 1.5)
    assert path.source == "path.csv"


def test_round_trip(tmp_path: Path) -> None:
    rows = (PathRow(1.23456, -2.0, 3.5, math.pi / 3, 0.0, False),
            PathRow(-7.0001, 4.25, 10.0, -3.14159, 2.5, True))
    mission = MissionPath(rows, "mem")
    target = tmp_path / "path.csv"
    write_path_csv(target, mission)
    back = read_path_csv(target)
    assert back.source == str(target)
    for a, b in zip(rows, back.rows, strict=True):
        assert b.x_m == pytest.approx(a.x_m, abs=5e-5)
        assert b.yaw_rad == pytest.approx(a.yaw_rad, abs=5e-7)
        assert (b.hold_s, b.capture) == (a.hold_s, a.capture)
    assert format_path_csv(back) == target.read_text()  # stable after one trip


def test_pitch_column_optional_and_written_only_when_used(tmp_path: Path) -> None:
    assert all(r.pitch_rad == 0.0 for r in parse_path_csv(GOOD, "p").rows)
    assert format_path_csv(parse_path_csv(GOOD, "p")).splitlines()[0] == HEADER.strip()
    text = PITCHED + "1,2,3,0,0,0,0\n4,5,6,0.5,1,1,-0.785398\n"
    path = parse_path_csv(text, "p")
    assert path.rows[1].pitch_rad == -0.785398 and path.pitched == (1,)
    target = tmp_path / "path.csv"
    write_path_csv(target, path)
    assert target.read_text().splitlines()[0] == PITCHED.strip()
    assert read_path_csv(target).rows == path.rows


def test_blank_lines_and_spaces_are_allowed() -> None:
    text = "\n x , y , z , yaw , hold_s , capture \n\n1, 2, 3, 0, 0, 0\n\n"
    assert parse_path_csv(text, "p").rows[0].z_m == 3.0


MALFORMED = {
    "empty": ("", "p.csv: empty file"),
    "only header": (HEADER, "p.csv: no rows after the header"),
    "wrong header": ("x,y,z,yaw\n1,2,3,4\n", "p.csv: line 1: expected the header"),
    "few columns": (HEADER + "1,2,3,0,0\n", "p.csv: line 2: expected 6 columns"),
    "many columns": (HEADER + "1,2,3,0,0,0,9\n", "p.csv: line 2: expected 6 columns"),
    "not a number": (HEADER + "1,2,abc,0,0,0\n", "p.csv: line 2, column 'z': not a number"),
    "nan": (HEADER + "1,2,3,nan,0,0\n", "p.csv: line 2, column 'yaw': must be finite"),
    "inf": (HEADER + "inf,2,3,0,0,0\n", "p.csv: line 2, column 'x': must be finite"),
    "empty field": (HEADER + "1,,3,0,0,0\n", "p.csv: line 2, column 'y': not a number"),
    "negative hold": (HEADER + "1,2,3,0,-1,0\n", "p.csv: line 2, column 'hold_s': -1 is outside"),
    "capture 2": (HEADER + "1,2,3,0,0,2\n", "p.csv: line 2, column 'capture': must be 0 or 1"),
    "third line": (HEADER + "1,2,3,0,0,0\n\n1,2,3,0,0,x\n",
                   "p.csv: line 4, column 'capture': not a number"),
    "huge field": (HEADER + '1,2,3,0,0,"' + "9" * 200_000 + '"\n',
                   "p.csv: line 2: malformed CSV: field larger than field limit"),
    "nul byte": (HEADER + "1,2,3,0,\x000,0\n", "p.csv: line 2, column 'hold_s': not a number"),
    "pitch not a number": (PITCHED + "1,2,3,0,0,0,up\n",
                           "p.csv: line 2, column 'pitch': not a number: 'up'"),
    "pitch beyond vertical": (PITCHED + "1,2,3,0,0,0,1.6\n",
                              "p.csv: line 2, column 'pitch': 1.6 rad is outside"),
    "pitch missing in a row": (PITCHED + "1,2,3,0,0,0\n", "p.csv: line 2: expected 7 columns"),
    "unknown column": ("x,y,z,yaw,hold_s,capture,roll\n1,2,3,0,0,0,0\n",
                       "p.csv: line 1: expected the header"),
    "pitch twice": ("x,y,z,yaw,hold_s,capture,pitch,pitch\n1,2,3,0,0,0,0,0\n",
                    "p.csv: line 1: expected the header"),
}


@pytest.mark.parametrize("case", MALFORMED, ids=list(MALFORMED))
def test_malformed_names_file_line_and_column(case: str) -> None:
    text, expected = MALFORMED[case]
    with pytest.raises(InputError) as info:
        parse_path_csv(text, "p.csv")
    assert str(info.value).startswith(expected)
    assert "\n" not in str(info.value)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_path_csv(tmp_path / "missing.csv")
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match="not a text file"):
        read_path_csv(binary)
    with pytest.raises(InputError, match="cannot read"):
        read_path_csv(tmp_path)  # a directory


def _padded(rows: list[tuple[float, float, float, float]]) -> str:
    return "".join(f"{x},{y},{z},{yaw}\n" for x, y, z, yaw in rows)


def test_padded_hover_detection() -> None:
    # dt 0.5 s: A once, B five times (a 2.0 s hover), C twice (0.5 s), D once
    samples = ([(0, 0, 1, 0)] + [(1, 0, 1, 0.5)] * 5 + [(2, 0, 1, 0)] * 2 + [(3, 0, 1, 0)])
    path = parse_padded(_padded(samples), "pad.txt", dt_s=0.5, hold_s=1.0)
    assert [r.x_m for r in path.rows] == [0, 1, 2, 3]
    assert path.captures == (1,)
    assert path.rows[1].hold_s == pytest.approx(2.0)
    assert path.rows[2].capture is False and path.rows[2].hold_s == 0.0


def test_padded_hover_exactly_hold_s_is_a_capture() -> None:
    samples = [(0, 0, 1, 0)] + [(1, 0, 1, 0)] * 11  # 10 steps of 0.1 s = 1.0 s
    path = parse_padded(_padded(samples), "pad", dt_s=0.1, hold_s=1.0)
    assert path.captures == (1,)


@pytest.mark.parametrize(("text", "expected"), [
    ("", "pad: no rows"),
    ("1,2,3\n", "pad: line 1: expected 4 columns"),
    ("1,2,3,0\n1,2,z,0\n", "pad: line 2, column 'z': not a number"),
])
def test_padded_malformed(text: str, expected: str) -> None:
    with pytest.raises(InputError) as info:
        parse_padded(text, "pad", dt_s=0.2, hold_s=1.0)
    assert str(info.value).startswith(expected)


def test_padded_bad_dt() -> None:
    with pytest.raises(InputError, match="dt must be a positive"):
        parse_padded("1,2,3,0\n", "pad", dt_s=0.0, hold_s=1.0)


def test_read_any_picks_the_format(tmp_path: Path) -> None:
    csv_file = tmp_path / "path.csv"
    csv_file.write_text(GOOD)
    assert read_any(csv_file, None, 1.0).captures == (1,)
    pad = tmp_path / "pad.txt"
    pad.write_text(_padded([(0, 0, 1, 0)] + [(1, 1, 1, 0)] * 6))
    assert read_any(pad, 0.2, 1.0).captures == (1,)
    assert read_padded(pad, 0.2, 1.0).captures == (1,)
    with pytest.raises(InputError, match="pad.txt: line 1: no header .* give --dt"):
        read_any(pad, None, 1.0)


def test_optional_tolerance_column() -> None:
    text = ("x,y,z,yaw,hold_s,capture,tolerance_m\n"
            "12.0,9.5,1.5,0.0,0.0,0,\n12.0,5.0,4.0,-1.570796,1.0,1,0.1338\n")
    path = parse_path_csv(text, "p.csv")
    assert path.rows[0].tolerance_m is None
    assert path.rows[1].tolerance_m == pytest.approx(0.1338)
    assert format_path_csv(path) == ("x,y,z,yaw,hold_s,capture,tolerance_m\n"
                                     "12.0000,9.5000,1.5000,0.000000,0.000,0,\n"
                                     "12.0000,5.0000,4.0000,-1.570796,1.000,1,0.1338\n")
    # no tolerance anywhere: the six-column file, as before
    assert format_path_csv(parse_path_csv(GOOD, "p")).splitlines()[0] == HEADER.strip()


@pytest.mark.parametrize(("row", "message"), [
    ("12,5,4,0,1,1,-0.1", "p.csv: line 2, column 'tolerance_m': -0.1 is outside (0, 100] m"),
    ("12,5,4,0,1,1,wide", "p.csv: line 2, column 'tolerance_m': not a number: 'wide'"),
    ("12,5,4,0,1,1", "p.csv: line 2: expected 7 columns"),
])
def test_bad_tolerance_is_located(row: str, message: str) -> None:
    with pytest.raises(InputError) as error:
        parse_path_csv("x,y,z,yaw,hold_s,capture,tolerance_m\n" + row + "\n", "p.csv")
    assert str(error.value).startswith(message)


def test_unknown_extra_column_is_refused() -> None:
    with pytest.raises(InputError, match="expected the header"):
        parse_path_csv("x,y,z,yaw,hold_s,capture,speed\n1,2,3,0,0,0,1\n", "p.csv")


MARGIN_HEADER = ("x,y,z,yaw,hold_s,capture,tolerance_m,margin_along_m,margin_up_m,"
                 "margin_depth_m,margin_clear_m")


def test_optional_margin_columns_round_trip() -> None:
    text = (MARGIN_HEADER + "\n12.0,9.5,1.5,0.0,0.0,0,,,,,\n"
            "12.0,5.0,4.0,-1.570796,1.0,1,0.2001,0.2671,0.2001,0.9958,0.6464\n")
    path = parse_path_csv(text, "p.csv")
    assert path.rows[0].margins is None
    assert path.rows[1].margins == CaptureMargins(0.2671, 0.2001, 0.9958, 0.6464)
    assert format_path_csv(path) == (MARGIN_HEADER + "\n"
                                     "12.0000,9.5000,1.5000,0.000000,0.000,0,,,,,\n"
                                     "12.0000,5.0000,4.0000,-1.570796,1.000,1,0.2001,"
                                     "0.2671,0.2001,0.9958,0.6464\n")
    # an old file (tolerance only) still reads, without margins
    old = parse_path_csv("x,y,z,yaw,hold_s,capture,tolerance_m\n1,2,3,0,1,1,0.2\n", "o.csv")
    assert old.rows[0].margins is None and old.rows[0].tolerance_m == 0.2


@pytest.mark.parametrize(("header", "row", "message"), [
    (MARGIN_HEADER, "12,5,4,0,1,1,0.2,0.3,,1.0,0.6",
     "p.csv: line 2, column 'margin_up_m': empty, but the row gives other margins"),
    (MARGIN_HEADER, "12,5,4,0,1,1,0.2,0.3,0.2,0,0.6",
     "p.csv: line 2, column 'margin_depth_m': 0 is outside (0, 100] m"),
    ("x,y,z,yaw,hold_s,capture,margin_along_m,margin_up_m", "12,5,4,0,1,1,0.3,0.2",
     "p.csv: line 1: margin columns come together: no 'margin_depth_m'"),
])
def test_bad_margins_are_located(header: str, row: str, message: str) -> None:
    with pytest.raises(InputError) as error:
        parse_path_csv(header + "\n" + row + "\n", "p.csv")
    assert str(error.value).startswith(message)
