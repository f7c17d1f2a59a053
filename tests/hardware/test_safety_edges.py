"""The device watchdog's verdict on a file with several boards: every problem of every board
in one line, in the file's order, and every good board's timeout named."""

from __future__ import annotations

from biobalance.hardware.config import example_path, load_hardware, validate_hardware
from biobalance.hardware.safety import device_watchdog


def with_boards(example, *specs):
    """An example hardware file with Maestro boards added: (name, serial_timeout_s) each,
    driving no servo."""
    data = load_hardware(example_path(example)).model_dump()
    maestro = load_hardware(example_path("maestro")).model_dump()["boards"][0]
    data["boards"] = [
        *data["boards"],
        *(
            {**maestro, "name": name, "serial_timeout_s": t, "device_number": 20 + i}
            for i, (name, t) in enumerate(specs)
        ),
    ]
    return validate_hardware(data)


def test_every_maestros_timeout_is_named_in_order():
    hw = with_boards("maestro", ("m2", None), ("m3", 0.25))
    dog = device_watchdog(hw, lambda b: 0.2)
    assert dog.ok and dog.can_have
    assert dog.line == (
        "device watchdog: serial timeout 'maestro' 0.5 s (hardware file), 'm2' 0.2 s (USB), "
        "'m3' 0.25 s (hardware file)"
    )


def test_each_problem_is_said_and_an_ssc_does_not_hide_the_maestros_after_it():
    hw = with_boards("pololu-ssc", ("m1", 0.0), ("m2", None))
    dog = device_watchdog(hw)
    assert not dog.ok and not dog.can_have
    assert dog.line == (
        "device watchdog: boards ssc0, ssc1, ssc2 (8-servo controllers) have no serial "
        "timeout; "
        "board 'm1': serial timeout off (hardware file); board 'm2': serial timeout unknown "
        "(not in the file, no USB): if this process dies the servos keep their last pulse"
    )
