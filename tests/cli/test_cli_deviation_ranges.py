"""Every command that reads a deviation file (``simulate --physical``, ``emulate --physical``,
``tune --physical``, ``sweep --physical``) and a sweep spec's axes on the robot's unknowns
refuse a value outside its physical range in one line naming the file and the key, exit 2,
nothing written (sim/unknowns.py: value_problem, physical_hardware). In process: each
command is refused before it builds a robot."""

from __future__ import annotations

import pytest
from one_line_refusal import refused as _refused

from biobalance.hardware.config import example_path

MAESTRO = str(example_path("maestro"))

#: (file text, the key the line must name, the reason): mass x1e9, slack 500 deg, offset
#: 90 deg, a bool as a number, and a slack inside +-90 deg but past its servo's travel.
BAD = [
    ("mass_scale.trunk = 1e9", "'deviation.mass_scale.trunk'", "not in [0.1, 10]"),
    ("slack_error_deg = [500.0" + ", 0.0" * 19 + "]", "slack_error_deg[0]", "+-90 deg"),
    ("sensor_offset_deg.knee = 90.0", "'deviation.sensor_offset_deg.knee'", "+-90 deg"),
    ("soft_scale = true", "'deviation.soft_scale' (spring_scale.soft)", "True is not a number"),
    ("slack_error_deg = [true" + ", 0.0" * 19 + "]", "slack_error_deg[0]", "not a number"),
    ("slack_error_deg.r_ankle_pos = 60.0", "'slack_error_deg.r_ankle_pos'", "outside its range"),
    ("servo_speed_scale = nan", "'deviation.servo_speed_scale'", "not a finite number"),
]


def _commands(tmp_path, dev):
    out = tmp_path / "out"
    spec = tmp_path / "spec.toml"
    spec.write_text(f'actuators = "servo"\nhardware = "{MAESTRO}"\n[grid]\nkp_ankle = [0.02]\n')
    twin = ["--actuators", "servo", "--hardware", MAESTRO]
    return out, {
        "simulate": ["simulate", *twin, "--physical", str(dev), "--out", str(out)],
        "emulate": ["emulate", "--hardware", MAESTRO, "--physical", str(dev), "--link", str(out)],
        "tune": ["tune", *twin, "--physical", str(dev), "--budget", "2", "--out", str(out)],
        "sweep": ["sweep", "--spec", str(spec), "--physical", str(dev), "--out", str(out)],
    }


@pytest.mark.parametrize(("text", "key", "why"), BAD, ids=[b[0][:24] for b in BAD])
def test_simulate_refuses_each_unphysical_deviation(tmp_path, capsys, monkeypatch, text, key, why):
    dev = tmp_path / "identified.toml"
    dev.write_text(f"[deviation]\n{text}\n")
    out, commands = _commands(tmp_path, dev)
    _refused(commands["simulate"], capsys, monkeypatch, str(dev), key, why)
    assert not out.exists()


@pytest.mark.parametrize("command", ["emulate", "tune", "sweep"])
def test_every_command_reading_a_deviation_file_refuses_it(tmp_path, capsys, monkeypatch, command):
    dev = tmp_path / "identified.toml"
    out, commands = _commands(tmp_path, dev)
    for text, key, why in (BAD[0], BAD[3], BAD[5]):  # a range, a bool, the servo's travel
        dev.write_text(f"[deviation]\n{text}\n")
        _refused(commands[command], capsys, monkeypatch, str(dev), key, why)
        assert not out.exists() and not out.is_symlink()


@pytest.mark.parametrize(
    ("axes", "needle"),
    [
        ('[grid]\n"mass_scale.trunk" = [1.0, 1e9]\n', "'grid.mass_scale.trunk' = 1000000000.0"),
        ("[grid]\nspring_scale = [true]\n", "'grid.spring_scale' = True"),
        ('[grid]\n"sensor_offset_deg.knee" = [90.0]\n', "+-90 deg"),
        (
            '[random]\nn = 4\nseed = 0\n"mass_scale.trunk" = [0.5, 1e9]\n',
            "'random.mass_scale.trunk'",
        ),
        ("[random]\nn = 4\nseed = 0\nslack_error_deg = [-60.0, 60.0]\n", "outside its range"),
        ('[grid]\n"slack_error_deg.r_ankle_pos" = [0.0, 60.0]\n', "'slack_error_deg.r_ankle_pos'"),
    ],
    ids=["grid-mass", "grid-bool", "grid-offset", "random-mass", "random-slack", "grid-slack"],
)
def test_a_sweep_specs_axes_on_the_unknowns_hold_physical_values(
    tmp_path, capsys, monkeypatch, axes, needle
):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'actuators = "servo"\nhardware = "{MAESTRO}"\n{axes}')
    out = tmp_path / "out"
    _refused(
        ["sweep", "--spec", str(spec), "--out", str(out)], capsys, monkeypatch, str(spec), needle
    )
    assert not out.exists()
