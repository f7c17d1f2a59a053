"""Start and stop ``biobalance emulate`` on a pseudo-terminal link, for the tests that run
the CLI against the emulated robot (runner, identification, calibration)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import cli_process

ROOT = Path(__file__).resolve().parents[1]
MAESTRO = ROOT / "examples" / "hardware" / "maestro.toml"
SSC = ROOT / "examples" / "hardware" / "pololu-ssc.toml"
CLI = [sys.executable, "-m", "biobalance.cli"]


def start_emulator(link: Path, *args: str, hardware: Path = MAESTRO) -> subprocess.Popen:
    proc = cli_process.Popen(
        [*CLI, "emulate", "--hardware", str(hardware), "--link", str(link), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 60
    while not link.is_symlink():
        if proc.poll() is not None or time.monotonic() > t_end:
            proc.kill()
            raise RuntimeError(f"emulator did not start: {proc.communicate()}")
        time.sleep(0.05)
    return proc


def stop_emulator(proc: subprocess.Popen, *, ends_itself: bool = False) -> str:
    """Stop the emulator with SIGTERM, or (``ends_itself``: it has a ``--duration``) wait for
    it: a signal sent while it exits on its own would race its exit."""
    if proc.poll() is None and not ends_itself:
        proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr
    return stderr
