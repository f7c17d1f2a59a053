"""The hardware file: the examples load, and every kind of bad file is refused on one line."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from biobalance.config.errors import InputError
from biobalance.hardware.config import (
    load_hardware,
    moment_arm,
    servos_on,
    slack_force,
    taut_angle_deg,
    validate_hardware,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "hardware"


def _servo(name, joint, side, board, channel, slack, direction, **over) -> dict[str, Any]:
    s = {
        "name": name,
        "joint": joint,
        "side": side,
        "leg": "right",
        "board": board,
        "channel": channel,
        "horn_radius_m": 0.01,
        "slack_angle_deg": slack,
        "neutral_us": 1500.0,
        "us_per_deg": 10.0,
        "direction": direction,
        "min_us": 1000.0,
        "max_us": 2000.0,
    }
    s.update(over)
    return s


def base() -> dict[str, Any]:
    """A small valid hardware description with round numbers (also used by test_pipeline)."""
    return {
        "serial": {"baud": 9600, "timeout_s": 0.05},
        "boards": [
            {
                "name": "A",
                "kind": "ssc",
                "protocol": "pololu",
                "device_number": 1,
                "first_servo": 0,
                "channels": 8,
            },
            {
                "name": "B",
                "kind": "ssc",
                "protocol": "minissc",
                "device_number": 1,
                "first_servo": 8,
                "channels": 8,
                "minissc_range_deg": 180,
            },
            {
                "name": "M",
                "kind": "maestro",
                "protocol": "compact",
                "device_number": 12,
                "channels": 12,
            },
        ],
        "spring": {"soft_N_per_m": 200.0, "stiff_N_per_m": 5000.0, "soft_travel_m": 0.005},
        "joints": {
            "ankle": {"attach_distance_m": 0.05, "wire_angle_deg": 30.0},  # arm 0.025
            "knee": {"attach_distance_m": 0.04, "wire_angle_deg": 90.0},  # arm 0.04
            "hip": {"attach_distance_m": 0.1, "wire_angle_deg": 150.0},  # arm 0.05
        },
        "servo_model": {"update_rate_hz": 50.0, "speed_deg_per_s": 300.0, "deadband_us": 4.0},
        "servos": [
            _servo("ankle_pos", "ankle", "pos", "A", 0, 30.0, 1),
            _servo("ankle_neg", "ankle", "neg", "A", 1, 31.0, -1),
            _servo("knee_pos_1", "knee", "pos", "A", 2, 29.0, 1),
            _servo("knee_pos_2", "knee", "pos", "B", 0, 32.0, 1, leg="left"),
            _servo("knee_neg_1", "knee", "neg", "B", 1, 30.0, -1),
            _servo("knee_neg_2", "knee", "neg", "M", 0, 30.5, -1, leg="left"),
            _servo("hip_pos", "hip", "pos", "M", 1, 30.0, 1, horn_radius_m=0.02),
            _servo("hip_neg", "hip", "neg", "M", 2, 30.0, -1),
        ],
        "potentiometers": [
            {
                "joint": "ankle",
                "source": "maestro",
                "board": "M",
                "channel": 5,
                "counts_at_zero": 512.0,
                "deg_per_count": 0.25,
                "sign": -1,
            },
            {
                "joint": "knee",
                "source": "adc",
                "channel": 1,
                "counts_at_zero": 8192.0,
                "deg_per_count": 0.04,
                "sign": 1,
                "counts_max": 16383,
            },
        ],
    }


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(v)


def to_toml(data: dict[str, Any], prefix: str = "") -> str:
    """Enough of a TOML writer for these files (tables, arrays of tables, scalars)."""
    out: list[str] = []
    scalars = {
        k: v
        for k, v in data.items()
        if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))
    }
    for k, v in scalars.items():
        out.append(f"{k} = {_value(v)}")
    for k, v in data.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.append(f"\n[{name}]")
            out.append(to_toml(v, name + "."))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                out.append(f"\n[[{name}]]")
                out.append(to_toml(item, name + "."))
    return "\n".join(out)


def write(tmp_path: Path, data: dict[str, Any], name: str = "hw.toml") -> Path:
    f = tmp_path / name
    f.write_text(to_toml(data) + "\n")
    return f


# --- valid files ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["pololu-ssc.toml", "maestro.toml"])
def test_examples_load_with_the_papers_robot(name):
    cfg = load_hardware(EXAMPLES / name)
    assert len(cfg.servos) == 20  # paper 3.1
    # 2 per ankle, 4 per knee, 4 per hip, per leg: per side and both legs 2, 4, 4
    for joint, n in (("ankle", 2), ("knee", 4), ("hip", 4)):
        for side in ("pos", "neg"):
            on = servos_on(cfg, joint, side)
            assert len(on) == n
            assert sorted(s.leg for s in on) == ["left"] * (n // 2) + ["right"] * (n // 2)
    assert cfg.spring.soft_N_per_m == 191.0 and cfg.spring.stiff_N_per_m == 6355.0  # paper 2.2
    assert sorted(p.joint for p in cfg.potentiometers) == ["ankle", "hip", "knee"]
    slack = {s.slack_angle_deg for s in cfg.servos}
    assert len(slack) > 1  # "not all series elastic elements can be tensioned" the same


def test_ssc_example_is_three_daisy_chained_boards():
    cfg = load_hardware(EXAMPLES / "pololu-ssc.toml")
    assert [(b.kind, b.first_servo, b.channels) for b in cfg.boards] == [
        ("ssc", 0, 8),
        ("ssc", 8, 8),
        ("ssc", 16, 8),
    ]
    assert {p.source for p in cfg.potentiometers} == {"adc"}


def test_maestro_example_is_one_mini_maestro_24_with_analog_pots():
    cfg = load_hardware(EXAMPLES / "maestro.toml")
    assert [(b.kind, b.channels) for b in cfg.boards] == [("maestro", 24)]
    assert {p.source for p in cfg.potentiometers} == {"maestro"}
    assert all(p.channel < 12 for p in cfg.potentiometers)  # analog-capable channels
    servo_channels = {s.channel for s in cfg.servos}
    assert not servo_channels & {p.channel for p in cfg.potentiometers}


def test_helpers_on_hand_numbers(tmp_path):
    cfg = load_hardware(write(tmp_path, base()))
    assert moment_arm(cfg, "ankle") == pytest.approx(0.05 * 0.5)  # sin 30 deg
    assert moment_arm(cfg, "knee") == pytest.approx(0.04)
    assert moment_arm(cfg, "hip") == pytest.approx(0.05)  # sin 150 deg = 0.5
    assert slack_force(cfg) == pytest.approx(200.0 * 0.005)
    assert [s.name for s in servos_on(cfg, "knee", "neg")] == ["knee_neg_1", "knee_neg_2"]
    # theta_taut = theta_s - degrees(travel / r) = 30 - degrees(0.5)
    assert taut_angle_deg(cfg, cfg.servos[0]) == pytest.approx(30.0 - 28.64788975654116)
    assert cfg.serial.port is None
    ankle_pot = cfg.potentiometers[0]
    assert ankle_pot.angle_deg(520.0) == pytest.approx(-1 * (520.0 - 512.0) * 0.25)


def test_models_are_frozen(tmp_path):
    cfg = load_hardware(write(tmp_path, base()))
    with pytest.raises(Exception):  # noqa: B017 (pydantic's ValidationError)
        cfg.servos[0].channel = 3  # type: ignore[misc]


# --- bad files ------------------------------------------------------------------------------


def _set(path: str, value: Any):
    def edit(d):
        *parents, last = path.split(".")
        node = d
        for p in parents:
            node = node[int(p)] if p.isdigit() else node[p]
        if value is _DELETE:
            del node[int(last) if last.isdigit() else last]
        else:
            node[int(last) if last.isdigit() else last] = value

    return edit


_DELETE = object()


def _both(*edits):
    def edit(d):
        for e in edits:
            e(d)

    return edit


BAD = [
    # unknown keys
    (_set("serial.parity", "none"), "'serial.parity': unknown key"),
    (_set("servos.2.gear", 2.0), "'servos.2.gear': unknown key"),
    (_set("extra_section", {"a": 1}), "'extra_section': unknown key"),
    # wrong types
    (_set("servos.1.channel", "1"), "'servos.1.channel'"),
    (_set("servos.1.channel", 1.0), "'servos.1.channel'"),
    (_set("serial.baud", 9600.5), "'serial.baud'"),
    (_set("spring.soft_N_per_m", "191"), "'spring.soft_N_per_m'"),
    (_set("servos.0.direction", 2), "'servos.0.direction': must be +1 or -1"),
    (_set("potentiometers.1.sign", 0), "'potentiometers.1.sign'"),
    # non-finite
    (_set("servos.3.horn_radius_m", float("nan")), "'servos.3.horn_radius_m'"),
    (_set("spring.stiff_N_per_m", float("inf")), "'spring.stiff_N_per_m'"),
    (_set("servos.0.slack_angle_deg", float("nan")), "'servos.0.slack_angle_deg'"),
    # negative / zero where meaningless
    (_set("servos.3.horn_radius_m", -0.01), "'servos.3.horn_radius_m'"),
    (_set("spring.soft_travel_m", 0.0), "'spring.soft_travel_m'"),
    (_set("serial.baud", 0), "'serial.baud'"),
    (_set("joints.knee.attach_distance_m", -0.04), "'joints.knee.attach_distance_m'"),
    (_set("joints.knee.wire_angle_deg", 180.0), "'joints.knee.wire_angle_deg'"),
    (_set("servo_model.deadband_us", -1.0), "'servo_model.deadband_us'"),
    (_set("boards.0.device_number", 128), "'boards.0.device_number'"),
    # missing
    (_set("joints.hip", _DELETE), "'joints.hip': missing"),
    (_set("servos.0.min_us", _DELETE), "'servos.0.min_us': missing"),
    # references and uniqueness
    (_set("servos.4.board", "Z"), "'servos.4.board': unknown board 'Z'"),
    (_set("servos.1.channel", 0), "'servos.1.channel': board 'A' channel 0 already used"),
    (_set("servos.1.name", "ankle_pos"), "'servos.1.name': duplicate servo name"),
    (_set("boards.1.name", "A"), "'boards.1.name': duplicate board name"),
    (_set("servos.1.channel", 8), "'servos.1.channel': channel 8 is outside board 'A'"),
    (_set("boards.1.first_servo", 0), "'boards.1.first_servo': servo numbers 0-7 also used"),
    (_set("boards.1.first_servo", 4), "'boards.1.first_servo': must be a multiple of 8"),
    # kinds and protocols
    (_set("servos.2.joint", "elbow"), "'servos.2.joint'"),
    (_set("servos.2.side", "up"), "'servos.2.side'"),
    (_set("servos.2.leg", "middle"), "'servos.2.leg'"),
    (_set("boards.0.protocol", "compact"), "'boards.0.protocol': an ssc board speaks"),
    (_set("boards.2.protocol", "minissc"), "'boards.2.protocol': a maestro board speaks"),
    (_set("boards.0.channels", 16), "'boards.0.channels': a Serial 8-Servo Controller"),
    (_set("boards.2.channels", 10), "'boards.2.channels': a Maestro has"),
    (_set("boards.0.minissc_range_deg", 90), "'boards.0.minissc_range_deg': only for"),
    (_set("boards.1.minissc_range_deg", _DELETE), "'boards.1.minissc_range_deg': required for"),
    (_set("boards.1.minissc_range_deg", 45), "'boards.1.minissc_range_deg'"),
    # pulse limits
    (_set("servos.5.min_us", 2000.0), "'servos.5.min_us': min_us 2000 must be below max_us"),
    (_set("servos.5.min_us", 2100.0), "'servos.5.min_us'"),
    (_set("servos.5.neutral_us", 2100.0), "'servos.5.neutral_us': 2100 is outside"),
    (_set("servos.5.neutral_us", 900.0), "'servos.5.neutral_us': 900 is outside"),
    (_set("servos.3.max_us", 2600.0), "'servos.3.max_us': board 'B' (ssc, minissc) carries"),
    # a joint side with no servo
    (_set("servos.7", _DELETE), "'servos': no servo on joint 'hip' side 'neg'"),
    (_set("servos.0.side", "neg"), "'servos': no servo on joint 'ankle' side 'pos'"),
    # potentiometers
    (_set("potentiometers.0.board", _DELETE), "'potentiometers.0.board': required when"),
    (_set("potentiometers.0.board", "A"), "'potentiometers.0.board': board 'A' is not a maestro"),
    (_set("potentiometers.0.channel", 12), "'potentiometers.0.channel': channel 12 is outside"),
    (
        _both(_set("boards.2.channels", 24), _set("potentiometers.0.channel", 12)),
        "'potentiometers.0.channel': channel 12 of a 24-channel Maestro cannot read analog",
    ),
    (_set("potentiometers.0.channel", 1), "'potentiometers.0.channel': board 'M' channel 1 is"),
    (_set("potentiometers.1.board", "M"), "'potentiometers.1.board': only for source 'maestro'"),
    (_set("potentiometers.1.joint", "ankle"), "'potentiometers.1.joint': a second"),
    (_set("potentiometers.1.source", "usb"), "'potentiometers.1.source'"),
    (_set("potentiometers.1.deg_per_count", 0.0), "'potentiometers.1.deg_per_count'"),
]


@pytest.mark.parametrize(("edit", "needle"), BAD, ids=[n for _, n in BAD])
def test_bad_file_is_refused_with_file_and_key_on_one_line(tmp_path, edit, needle):
    data = copy.deepcopy(base())
    edit(data)
    f = write(tmp_path, data)
    with pytest.raises(InputError) as exc:
        load_hardware(f)
    msg = str(exc.value)
    assert msg.startswith(f"{f}: '"), msg
    assert needle in msg, msg
    assert "\n" not in msg


def test_the_base_file_itself_is_valid(tmp_path):
    load_hardware(write(tmp_path, base()))  # the cases above each break exactly one thing


def test_unreadable_and_non_toml_files(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(InputError, match=r"nope\.toml: cannot read hardware file"):
        load_hardware(missing)
    broken = tmp_path / "broken.toml"
    broken.write_text("[serial\nbaud = 1\n")
    with pytest.raises(InputError, match=r"broken\.toml: not valid TOML"):
        load_hardware(broken)


def test_validate_hardware_names_its_source():
    data = base()
    data["serial"]["baud"] = -1
    with pytest.raises(InputError, match=r"^here: 'serial.baud': "):
        validate_hardware(data, "here")
