"""The fast trajectory.csv writer against Python's own ``'%.10g' %`` (the independent
reference: C's printf rules with David Gay's correctly rounded conversion)."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.io.atomic import atomic_write
from biobalance.io.fast_format import format_rows
from biobalance.io.trajectory_csv import format_table


def python_rows(data: np.ndarray) -> str:
    return "".join(",".join("%.10g" % v for v in row) + "\n" for row in data)  # noqa: UP031


SPECIAL = [
    0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 1e-5, 1e-4, 9.99999999995e-5, 0.5, 1.0,
    9.9999999996, 9.99999999949, 123456789.0, 999999999.95, 1e9, 1e10, 123456789012.0, 1e16,
    1e-35, 9.99999999995e-36, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
    0.1, 0.2, 0.3, 1 / 3, 2 / 3, 1e22, 1e23, 0.000123456789012, 100.0, 1e5, 12345.6789,
]  # fmt: skip


def test_special_values_match_python():
    data = np.array([SPECIAL, [-v for v in SPECIAL]])
    assert format_rows(data) == python_rows(data)


def test_powers_of_ten_and_their_neighbours_match_python():
    """Where the decimal exponent changes: each power of ten, the doubles beside it, and the
    values that round up to it at 10 digits (9.9999999995 10**k) or just do not."""
    k = np.arange(-35, 9, dtype=float)
    p = 10.0**k
    near = [p, np.nextafter(p, 0), np.nextafter(p, np.inf), p * (1 - 5e-11), p * (1 - 4.9e-11)]
    data = np.column_stack([*near, *(-v for v in near)])
    assert format_rows(data) == python_rows(data)


@pytest.mark.parametrize("seed", range(4))
def test_random_magnitudes_match_python(seed):
    rng = np.random.default_rng(seed)
    exponent = rng.uniform(-40, 14, size=(3000, 40))
    data = rng.choice([-1.0, 1.0], size=exponent.shape) * 10.0**exponent
    # decimal-looking values (0.125, 12.5, 0.01): where rounding ties and zeros trail
    data[:, :10] = rng.integers(-(10**6), 10**6, size=(3000, 10)) / rng.choice(
        [1, 8, 10, 1000, 1024]
    )
    data[:, 10:15] = np.round(data[:, 10:15], int(rng.integers(0, 12)))
    assert format_rows(data) == python_rows(data)


def test_blocks_on_several_cores_join_to_the_same_bytes(monkeypatch):
    """Cut into blocks (here 5, as on a 5-core machine), the rows come back in order, and a
    value left to Python (NaN, 1e10) in a later block lands where it belongs."""
    from biobalance.io import fast_format

    rng = np.random.default_rng(11)
    data = rng.normal(size=(1003, 7)) * 10.0 ** rng.integers(-12, 12, size=(1003, 7))
    data[[3, 500, 1001], [0, 4, 6]] = [np.nan, 1e10, -np.inf]
    monkeypatch.setattr(fast_format, "_BLOCK_VALUES", 1000)
    monkeypatch.setattr(fast_format, "_cores", lambda: 5)
    assert format_rows(data) == python_rows(data)


def test_format_table_is_savetxts_bytes():
    import io

    rng = np.random.default_rng(7)
    data = rng.normal(size=(50, 4)) * 10.0 ** rng.integers(-8, 8, size=(50, 4))
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", fmt="%.10g", header="a,b,c,d", comments="")
    assert format_table(data, ["a", "b", "c", "d"]) == buf.getvalue()
    buf = io.StringIO()
    np.savetxt(buf, np.zeros((0, 2)), delimiter=",", fmt="%.10g", header="a,b", comments="")
    assert format_table(np.zeros((0, 2)), ["a", "b"]) == buf.getvalue()


def test_full_disk_is_one_input_error_and_leaves_nothing(tmp_path, monkeypatch):
    def full(fd, mode):
        os.close(fd)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fdopen", full)
    with pytest.raises(InputError, match="No space left on device"):
        atomic_write(tmp_path / "trajectory.csv", "x" * 100)
    assert list(tmp_path.iterdir()) == []
