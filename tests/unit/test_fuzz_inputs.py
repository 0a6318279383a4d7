"""Any input either loads or is the one-line UserError; never another exception (issue 6)."""

from __future__ import annotations

import random
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mission.config import Camera, PlannerParams, VehicleConfig, build, load_vehicle
from mission.errors import UserError
from mission.path import HEADER, MissionPath, parse_padded, parse_path_csv

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
HEADER_LINE = ",".join(HEADER) + "\n"
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


def _one_line_error(error: UserError) -> None:
    message = str(error)
    assert message and "\n" not in message and "\r" not in message


def _csv_or_error(text: str) -> None:
    try:
        path = parse_path_csv(text, "fuzz.csv")
    except UserError as error:
        _one_line_error(error)
        assert str(error).startswith("fuzz.csv")
    else:
        assert isinstance(path, MissionPath) and path.rows


number = st.one_of(st.integers(-10**6, 10**6).map(str), st.floats().map(repr),
                   st.sampled_from(["", " ", "nan", "-inf", "1e999", "0x10", "1_0", "١"]))
csv_line = st.lists(number, min_size=0, max_size=8).map(",".join)


@FUZZ
@given(st.text())
@example('"a\nb",y\n')  # a quoted newline in the header must not reach the message
@example("x,y,z,yaw,hold_s,capture\n" + "1," * 5 + '"\r\n1"\n')
def test_any_text_for_the_csv_reader(text: str) -> None:
    _csv_or_error(text)
    _csv_or_error(HEADER_LINE + text)


@FUZZ
@given(st.lists(csv_line, max_size=6), st.sampled_from(["\n", "\r\n", "\r"]))
def test_number_like_rows_for_the_csv_reader(lines: list[str], newline: str) -> None:
    _csv_or_error(HEADER_LINE + newline.join(lines))


@FUZZ
@given(st.text(), st.floats(0.01, 5), st.floats(0, 10))
def test_any_text_for_the_padded_reader(text: str, dt_s: float, hold_s: float) -> None:
    try:
        parse_padded(text, "fuzz.txt", dt_s, hold_s)
    except UserError as error:
        _one_line_error(error)


huge = st.sampled_from([10**400, -10**400, 2**1024, 2**63])  # YAML ints are unbounded
scalar = st.one_of(st.none(), st.booleans(), st.integers(), huge, st.floats(),
                   st.text(max_size=10))
value = st.recursive(scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=5), inner, max_size=3)),
    max_leaves=10)


def _good(name: str) -> dict:
    return yaml.safe_load((CONFIGS / name).read_text())


def _build_or_error(cls: type, data: object) -> None:
    try:
        build(cls, data, "fuzz.yaml")
    except UserError as error:
        _one_line_error(error)
        assert str(error).startswith("fuzz.yaml")


@FUZZ
@given(st.sampled_from([("vehicle.yaml", VehicleConfig), ("planner.yaml", PlannerParams),
                        ("camera.yaml", Camera)]), st.data())
def test_mutated_config_mappings(target: tuple[str, type], data: st.DataObject) -> None:
    name, cls = target
    mapping = _good(name)
    keys = sorted(mapping)
    for key in data.draw(st.lists(st.sampled_from(keys), max_size=3)):
        mapping[key] = data.draw(value)
    for key in data.draw(st.lists(st.sampled_from(keys), max_size=1)):
        mapping.pop(key, None)
    if data.draw(st.booleans()):
        mapping[data.draw(st.one_of(st.text(max_size=8), st.integers()))] = data.draw(value)
    _build_or_error(cls, mapping)


@FUZZ
@given(value)
def test_any_value_as_a_whole_config(data: object) -> None:
    _build_or_error(VehicleConfig, data)


def test_huge_yaml_integers_are_config_errors() -> None:
    for key, huge_value in [("heading_deg", 10**400), ("hold_s", -10**400),
                            ("capture_retries", 10**400), ("origin_m", [10**400, 0, 0])]:
        _build_or_error(VehicleConfig, {**_good("vehicle.yaml"), key: huge_value})


@FUZZ
@given(st.one_of(st.text(), st.binary().map(lambda b: b.decode("latin-1"))))
def test_any_text_as_a_yaml_file(text: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "vehicle.yaml"
        path.write_text(text, encoding="utf-8")
        try:
            load_vehicle(path)
        except UserError as error:
            _one_line_error(error)
            assert str(error).startswith(str(path))


def _generated_bad_files(folder: Path) -> list[Path]:
    rng = random.Random(6)
    good_csv = HEADER_LINE + "12,9.5,1.5,0,0,0\n12,5,4,-1.57,1,1\n"
    files = {
        "random_bytes.csv": bytes(rng.randrange(256) for _ in range(300)),
        "truncated.csv": good_csv[:-9].encode(),
        "flipped.csv": good_csv.replace("5", "\x00", 1).replace(",", ";", 2).encode(),
        "wrong_header.csv": ("X,Y,Z\n" + good_csv).encode(),
        "nan.csv": good_csv.replace("-1.57", "nan").encode(),
    }
    paths = []
    for name, content in files.items():
        path = folder / name
        path.write_bytes(content)
        paths.append(path)
    bad_yaml = folder / "vehicle.yaml"
    bad_yaml.write_text("max_speed_h_m_s: [\n")
    paths.append(bad_yaml)
    return paths


def test_cli_exits_2_without_traceback_on_generated_bad_files(tmp_path: Path) -> None:
    files = _generated_bad_files(tmp_path)
    good_csv = tmp_path / "good.csv"
    good_csv.write_text(HEADER_LINE + "12,9.5,1.5,0,0,0\n12,5,4,-1.57,1,1\n")
    for bad in files:
        if bad.suffix == ".yaml":
            args = [str(good_csv), "--config", str(bad)]
        else:
            args = [str(bad), "--config", str(CONFIGS / "vehicle.yaml")]
        result = subprocess.run([sys.executable, "-m", "mission.cli", *args],
                                capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert result.returncode == 2, (bad.name, result.stderr)
        assert "Traceback" not in result.stderr, bad.name
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"check-mission: error: {bad}"), lines
