"""Every file reader answers bad bytes with one line (an InputError naming the file), never
a traceback: random bytes, binary (non-UTF-8) files, and valid files mutated at random."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.experiments.identify.deviation import read_deviation
from biobalance.experiments.sweep.spec import load_spec
from biobalance.hardware.config import load_hardware

ROOT = Path(__file__).resolve().parents[2]
READERS = {
    "params": (load_params, ROOT / "src" / "biobalance" / "data" / "params.toml"),
    "hardware": (load_hardware, ROOT / "examples" / "hardware" / "maestro.toml"),
    "sweep spec": (
        lambda f: load_spec(f, load_params()),
        ROOT / "examples" / "sweeps" / "gains.toml",
    ),
    "deviation": (read_deviation, ROOT / "examples" / "deviations" / "ankle-bias.toml"),
}


def _mutations(valid: bytes, rng: np.random.Generator, n: int):
    yield bytes(rng.integers(0, 256, 300, dtype=np.uint8))  # random bytes
    yield b"\xff\xfe" + valid  # a UTF-16 byte order mark: binary to a UTF-8 reader
    yield valid[: len(valid) // 2]  # cut short
    yield b"[" * 5000  # nested too deeply
    for _ in range(n):
        b = bytearray(valid)
        for _ in range(int(rng.integers(1, 6))):
            i = int(rng.integers(0, len(b)))
            kind = int(rng.integers(0, 3))
            if kind == 0:
                b[i] = int(rng.integers(0, 256))  # a byte changed
            elif kind == 1:
                del b[i : i + int(rng.integers(1, 40))]  # some bytes lost
            else:  # a line duplicated or a value made odd
                b[i:i] = rng.choice([b"nan", b"inf", b"true", b"-1e308", b"\n[x]\n", b'"'])
        yield bytes(b)


@pytest.mark.parametrize("what", list(READERS))
def test_every_reader_gives_one_line_for_bad_bytes(tmp_path, what):
    read, example = READERS[what]
    valid = example.read_bytes()
    rng = np.random.default_rng(sum(map(ord, what)))
    f = tmp_path / example.name
    for k, data in enumerate(_mutations(valid, rng, 40)):
        f.write_bytes(data)
        try:
            read(f)
        except InputError as exc:
            assert "\n" not in str(exc).strip(), (k, str(exc))
        except Exception as exc:  # anything else is a traceback for the user
            pytest.fail(f"{what} mutation {k}: {type(exc).__name__}: {exc}\n{data[:200]!r}")
