"""The device watchdog's verdict (``safety.device_watchdog``, what ``run`` asks) on a file with
several boards: every problem of every board in one line, in the file's order, and every good
board's timeout named with where it was read."""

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
    on_usb = {"maestro": 0.5, "m2": 0.2, "m3": None}  # m3: no USB access to it
    dog = device_watchdog(hw, lambda b: on_usb[b.name])
    assert dog.ok and dog.can_have
    assert dog.line == (
        "device watchdog: 'maestro' switches its servos off 0.5 s after the last command "
        "(read from the device over USB), 'm2' switches its servos off 0.2 s after the last "
        "command (read from the device over USB), 'm3' 0.25 s by the hardware file, not read "
        "from the device (no USB access): unverified"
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


def _maestro_with(timeout_s):
    """The Maestro example with its board's serial timeout replaced, as a validated file."""
    data = load_hardware(example_path("maestro")).model_dump()
    data["boards"][0]["serial_timeout_s"] = timeout_s
    return validate_hardware(data)


def test_the_device_watchdog_verdict_line_by_line():
    """Each verdict's flags (is it on; could it be) and its whole line."""
    on = device_watchdog(_maestro_with(0.5))
    assert (on.ok, on.can_have) == (True, True)
    assert on.line == (
        "device watchdog: 'maestro' 0.5 s by the hardware file, not read from the device "
        "(no USB access): unverified"
    )
    # Read over USB, the device is believed: a file that disagrees is a problem.
    other = device_watchdog(_maestro_with(0.5), lambda b: 9.0)
    assert (other.ok, other.can_have) == (False, True)
    assert other.line == (
        "device watchdog: board 'maestro': the file says 0.5 s (0.5 s in the device's 10 ms "
        "units), the device is set to 9 s (read over USB): if this process dies the servos "
        "keep their last pulse"
    )
    usb = device_watchdog(_maestro_with(None), lambda b: 0.25)
    assert (usb.ok, usb.can_have) == (True, True)
    assert usb.line.endswith(
        "'maestro' switches its servos off 0.25 s after the last command (read from the "
        "device over USB)"
    )
    off = device_watchdog(_maestro_with(0.0))
    assert (off.ok, off.can_have) == (False, True)
    assert off.line == (
        "device watchdog: board 'maestro': serial timeout off (hardware file): "
        "if this process dies the servos keep their last pulse"
    )
    usb_off = device_watchdog(_maestro_with(None), lambda b: 0.0)
    assert (usb_off.ok, usb_off.can_have) == (False, True)
    assert "board 'maestro': serial timeout off (read over USB)" in usb_off.line
    unknown = device_watchdog(_maestro_with(None))
    assert unknown.ok is False and unknown.can_have is True
    assert "board 'maestro': serial timeout unknown (not in the file, no USB)" in unknown.line
    ssc_hw = load_hardware(example_path("pololu-ssc"))
    ssc = device_watchdog(ssc_hw)
    names = ", ".join(b.name for b in ssc_hw.boards)
    assert ssc.ok is False and ssc.can_have is False
    assert ssc.line == (
        f"device watchdog: boards {names} (8-servo controllers) have no serial timeout: "
        "if this process dies the servos keep their last pulse"
    )
