"""Calibrate the emulated robot's potentiometers over the pty (docs/sim-to-real.md,
"Calibrate over the pty first"), as a user at two terminals would: ``emulate --jig`` holds
the robot at the posture typed on its standard input, ``calibrate`` asks for each joint at
each angle in turn.

    .venv/bin/python studies/calibrate_over_pty.py \
        --physical examples/deviations/ankle-bias.toml \
        --out results/closing-the-loop-ankle-bias/calibrated [--angles -8,0,8] [--samples 200]

It answers each of ``calibrate``'s prompts ("Hold the knee at +8 deg (others upright)") by
typing that posture into the emulator, waiting for its "jig: holding" and pressing Enter, and
writes ``pots.toml`` (``calibrate --out``) and ``hardware.toml``: the hardware file with its
``[[potentiometers]]`` tables replaced by the calibrated ones, the file a user then runs with.
The emulator adds 0.1 deg rms of noise to every reading (``--sensor-noise-deg``), which also
lets the averaged readings resolve a fraction of a count.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "biobalance.cli"]
HARDWARE = ROOT / "examples" / "hardware" / "maestro.toml"
JOINTS = ("ankle", "knee", "hip")


class Output:
    """A process's stderr, read in a thread, waited on for words."""

    def __init__(self, stream) -> None:
        self.text = ""
        self._cond = threading.Condition()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        while ch := stream.read(1):
            with self._cond:
                self.text += ch
                self._cond.notify_all()

    def wait_for(self, count: int, word: str, timeout_s: float = 60.0) -> None:
        """Until ``word`` has appeared ``count`` times."""
        with self._cond:
            if not self._cond.wait_for(lambda: self.text.count(word) >= count, timeout_s):
                raise SystemExit(f"calibrate_over_pty: no {word!r} #{count} in:\n{self.text}")


def calibrate(args) -> str:
    """Run the emulator in its jig and ``calibrate`` against it; the calibrate's tables."""
    link = args.out / "robot.tty"
    pots = args.out / "pots.toml"
    emu = subprocess.Popen(
        [*CLI, "emulate", "--hardware", str(args.hardware), "--link", str(link),
         "--physical", str(args.physical), "--feet", "fixed", "--jig",
         "--sensor-noise-deg", args.noise],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    emu_out = Output(emu.stderr)
    cal = None
    try:
        emu_out.wait_for(1, "emulating on")
        cal = subprocess.Popen(
            [*CLI, "calibrate", "--hardware", str(args.hardware), "--port", str(link),
             "--angles", args.angles, "--samples", str(args.samples), "--out", str(pots)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        cal_out = Output(cal.stderr)
        asked = re.compile(r"Hold the (\w+) at ([-+0-9.e]+) deg")
        for k in range(1, 1 + 3 * len(args.angles.split(","))):
            cal_out.wait_for(k, "press Enter")
            joint, angle = asked.findall(cal_out.text)[k - 1]
            posture = [0.0, 0.0, 0.0]
            posture[JOINTS.index(joint)] = float(angle)
            emu.stdin.write(",".join(f"{v:g}" for v in posture) + "\n")
            emu.stdin.flush()
            emu_out.wait_for(k, "jig: holding")
            cal.stdin.write("\n")
            cal.stdin.flush()
        if cal.wait(timeout=120) != 0:
            raise SystemExit(f"calibrate failed:\n{cal_out.text}")
        print("\n".join(ln for ln in cal_out.text.splitlines() if "deg/count" in ln))
    finally:
        if cal is not None and cal.poll() is None:
            cal.kill()
        emu.terminate()
        emu.wait(timeout=30)
    return pots.read_text()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--physical", type=Path, required=True)
    ap.add_argument("--hardware", type=Path, default=HARDWARE)
    ap.add_argument("--angles", default="-8,0,8")
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--noise", default="0.1,0.1,0.1")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    tables = calibrate(args)
    text = args.hardware.read_text()
    head = text[: text.index("[[potentiometers]]")]
    (args.out / "hardware.toml").write_text(
        head + f"# calibrated over the pty (studies/calibrate_over_pty.py)\n{tables}"
    )
    print(f"wrote {args.out / 'pots.toml'}, {args.out / 'hardware.toml'}")


if __name__ == "__main__":
    main()
