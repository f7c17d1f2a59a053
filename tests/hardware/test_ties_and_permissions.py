"""Two rare inputs: a pulse exactly halfway between two units of the wire's grid (ties go to
the even unit in the compiled encoders, as Python's round() does in bus.nearest_units), and the
permissions of a file written atomically (those of a plain open, not mkstemp's 0600)."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from biobalance.hardware.bus import nearest_units
from biobalance.hardware.pololu.wire import minissc_rounded
from biobalance.io.atomic import atomic_write

TIES = [0.5, 1.5, 2.5, 3.5, 6000.5, 6001.5, -0.5, -1.5, -2.5, 254.5, 127.5]


def _rounded(kernel):
    """The encoders' rounding to the wire's grid, as Mini SSC positions: 127 + 127 (p - 0) /
    127 is 127 + p, so the position of pulse x - 127 is x itself, rounded."""
    f = minissc_rounded if kernel == "compiled" else minissc_rounded.py_func
    return lambda x: float(f(x - 127.0, 0.0, 127.0))


@pytest.mark.parametrize("kernel", ["compiled", "python"])
def test_ties_round_to_the_even_unit(kernel):
    f = _rounded(kernel)
    got = [f(x) for x in TIES]
    assert got == [0.0, 2.0, 2.0, 4.0, 6000.0, 6002.0, -0.0, -2.0, -2.0, 254.0, 128.0]
    assert got == [float(round(x)) for x in TIES] == np.rint(TIES).tolist()


@pytest.mark.parametrize("kernel", ["compiled", "python"])
def test_rounding_matches_pythons_round_off_the_ties(kernel):
    f = minissc_rounded if kernel == "compiled" else minissc_rounded.py_func
    x = np.random.default_rng(3).uniform(-3000.0, 9000.0, 2000)
    x = np.concatenate([x, np.nextafter(np.array(TIES), np.inf), np.nextafter(TIES, -np.inf)])
    position = [127 + 127 * (v - 1500.0) / 500.0 for v in x]  # the encoder's own expression
    assert [float(f(v, 1500.0, 500.0)) for v in x] == [float(round(v)) for v in position]


def test_the_drivers_round_a_half_quarter_microsecond_to_even():
    """A Maestro counts quarter-microseconds: 1500.125 us is 6000.5 units -> 6000; 1500.375
    is 6001.5 -> 6002 (as the compiled step writes them)."""
    assert nearest_units(1500.125, 4, 0, 10000) == 6000
    assert nearest_units(1500.375, 4, 0, 10000) == 6002
    assert nearest_units(1500.125, 4, 6001, 10000) == 6001  # clamped up to lo
    assert nearest_units(1500.375, 4, 0, 6001) == 6001  # clamped down to hi


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_an_atomic_write_has_the_permissions_of_a_plain_open(tmp_path, umask):
    old = os.umask(umask)
    try:
        atomic_write(tmp_path / "a.json", "{}\n")
        with open(tmp_path / "b.json", "w") as f:
            f.write("{}\n")
    finally:
        os.umask(old)
    mode = stat.S_IMODE((tmp_path / "a.json").stat().st_mode)
    assert mode == 0o666 & ~umask
    assert mode == stat.S_IMODE((tmp_path / "b.json").stat().st_mode)
    assert (tmp_path / "a.json").read_text() == "{}\n"
    assert {p.name for p in tmp_path.iterdir()} == {"a.json", "b.json"}  # no temporary left
