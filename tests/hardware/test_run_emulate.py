"""``biobalance run`` against ``biobalance emulate`` over a real pseudo-terminal, and the
runner's safety: every stop sends the servos to slack and off and keeps the log.

This machine's scheduler stalls processes for tens of milliseconds at times (measured by
benchmarks/bench_hardware_loop.py), so these tests give the runner a watchdog of 1 s: they
test behaviour, not real-time performance (that is the benchmark's job).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import cli_process
import numpy as np
import pytest
from emulator_process import CLI, MAESTRO, SSC, start_emulator, stop_emulator

from biobalance.trajectory import COLUMNS

# Wall-clock loops over a pseudo-terminal run alone, not beside other tests (make test):
# each is marked realtime; a refusal before any loop starts is not.


def run_args(link: Path, log: Path, *extra: str) -> list[str]:
    return [
        *CLI,
        "run",
        "--hardware",
        str(MAESTRO),
        "--port",
        str(link),
        "--log",
        str(log),
        "--command-rate",
        "50",
        "--watchdog-ms",
        "500",  # the most --watchdog-ms takes: this machine stalls at times
        # behaviour, not real-time performance: a loaded machine's late samples do not stop
        "--max-overruns-pct",
        "100",
        *extra,
    ]


def read_log(path: Path) -> np.ndarray:
    header = path.read_text().splitlines()[0].split(",")
    assert header[: len(COLUMNS)] == list(COLUMNS)
    assert header[-2:] == ["period_s", "step_s"]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    assert data.shape[1] == len(header)  # every row complete
    return data


@pytest.mark.realtime
def test_run_against_emulator_keeps_the_robot_up(tmp_path):
    """Hardware in the loop: ``run`` drives ``emulate`` (the twin's physics, joint limits)
    through the Maestro profile at its serial budget, with the equilibrium-point realisation
    and the gains of its [control] section (the shipped default, nothing overridden), where the
    paper's torque realisation falls in the twin (tests/hardware/test_realisation.py): the
    robot stands 5 s with the ankle within 5 deg. The emulator adds 0.1 deg rms of noise to
    every potentiometer reading, as the twin's studies do, and records its truth
    (``--record-truth``): the robot stands by the twin's own verdict (feet down), and the
    run's log (what came over the line) is the truth plus the pots' noise and rounding,
    sqrt(0.1^2 + 0.264^2 / 12) = 0.125 deg rms."""
    link = tmp_path / "robot.tty"
    emu = start_emulator(
        link, "--ic-ankle", "0.01", "--sensor-noise-deg", "0.1,0.1,0.1", "--record-truth",
        str(tmp_path / "truth"),
    )  # fmt: skip
    try:
        r = cli_process.run(
            run_args(link, tmp_path / "log", "--duration", "5"),
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        emu_err = stop_emulator(emu)
    assert r.returncode == 0, r.stderr
    assert "gains from maestro.toml [control] (equilibrium realisation)" in " ".join(
        r.stderr.split()
    )
    data = read_log(tmp_path / "log" / "trajectory.csv")
    # 5 s of wall time: 5000 samples, fewer by what this shared machine's stalls took
    assert data.shape[0] >= 2500  # (a load average of 8 on 2 cores took 40 %)
    q_deg = np.degrees(data[:, 1:4])
    assert np.abs(q_deg[:, 0]).max() <= 5.0, (q_deg[:, 0].min(), q_deg[:, 0].max())
    # the emulator's pot answers the IC: within half a count (0.13 deg) and 3.5 sigma of its
    # 0.1 deg noise
    assert abs(q_deg[0, 0] - np.degrees(0.01)) < 0.5
    pulses = data[:, len(COLUMNS) : len(COLUMNS) + 20]
    assert np.all((pulses >= 1000) & (pulses <= 2000))  # the example file's pulse limits
    timing = json.loads((tmp_path / "log" / "timing.json").read_text())
    assert timing["reason"] == "completed" and timing["samples"] == data.shape[0]
    assert timing["extra"]["device_errors"] == []  # the Maestro's register after the stop
    # ... and read every 0.1 s of the run (every 100th sample, counting the samples whose
    # reading was late and not logged), beside the sensors' requests
    assert abs(timing["extra"]["device_checks"] - data.shape[0] / 100) <= 5
    assert timing["extra"]["device_errors_in_run"] == []
    assert "0 malformed or unknown" in emu_err
    assert "0 servos powered at the end" in emu_err  # the runner's stop switched all off
    verdict = json.loads((tmp_path / "truth" / "summary.json").read_text())["verdict"]
    assert verdict["stands"] and not verdict["feet_lifted"], verdict
    # From the first command to the stop's slack command: the whole run (5 s of wall time),
    # not the collapse after the off.
    assert verdict["controlled_s"] >= 4.5, verdict
    assert "the robot over the" in emu_err and "stands" in emu_err
    header = (tmp_path / "truth" / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    truth = np.loadtxt(tmp_path / "truth" / "trajectory.csv", delimiter=",", skiprows=1,
                       usecols=(header.index("t"), header.index("q_ankle")))  # fmt: skip
    # The log against the truth at the shift (whole ms) that aligns them best, on the
    # runner's own clock (its log's t counts samples; a stall of the machine delays them).
    ankle_deg = q_deg[:, 0]
    period = data[:, -2]
    t_log = np.cumsum(period) - period[0]
    errs = {}
    for shift in np.arange(-0.05, 0.0505, 0.001):
        q_true = np.interp(t_log + shift, truth[:, 0], np.degrees(truth[:, 1]))
        inside = (t_log + shift > 0.5) & (t_log + shift < truth[-1, 0] - 0.1)
        errs[shift] = ankle_deg[inside] - q_true[inside]
    e = min(errs.values(), key=lambda x: float(np.mean(x**2)))
    assert abs(e.mean()) < 0.03, e.mean()  # no bias on the nominal robot
    assert 0.125 * 0.85 < e.std() < 0.125 * 1.3, e.std()  # the pots' noise and rounding


@pytest.mark.realtime
def test_emulator_closing_mid_run_stops_the_runner_with_an_intact_log(tmp_path):
    link = tmp_path / "robot.tty"
    emu = start_emulator(link)
    run = cli_process.Popen(
        # a wide joint limit: the runner must still be running when the line goes
        run_args(link, tmp_path / "log", "--duration", "30", "--joint-limit-deg", "80"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        csv = tmp_path / "log" / "trajectory.csv"
        t_end = time.monotonic() + 60
        while not (csv.exists() and csv.stat().st_size > 20_000):  # running for a while
            assert run.poll() is None and time.monotonic() < t_end, run.stderr
            time.sleep(0.05)
        rows_seen = csv.read_bytes().count(b"\n") - 1  # complete rows, less the header
    finally:
        stop_emulator(emu)  # the emulator exits and its end of the line closes
    t_gone = time.monotonic()
    _, stderr = run.communicate(timeout=30)
    assert time.monotonic() - t_gone < 5.0  # it stopped when the line went, not at 30 s
    assert run.returncode == 1
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("stopped: serial error"), last
    timing = json.loads((tmp_path / "log" / "timing.json").read_text())
    assert timing["extra"]["stop_latency_ms"] < 100.0
    data = read_log(tmp_path / "log" / "trajectory.csv")
    # every sample run is on disk: those written before the line went, and the rest
    assert data.shape[0] == timing["samples"] >= rows_seen > 0
    assert data[-1, 0] < 25.0


@pytest.mark.parametrize(
    ("sig", "reason"),
    [(signal.SIGTERM, "terminated (SIGTERM)"), (signal.SIGINT, "interrupted (Ctrl-C)")],
)
@pytest.mark.realtime
def test_signals_stop_safely(tmp_path, sig, reason):
    link = tmp_path / "robot.tty"
    emu = start_emulator(link)
    try:
        run = cli_process.Popen(
            run_args(link, tmp_path / "log", "--duration", "60"),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        csv = tmp_path / "log" / "trajectory.csv"
        t_end = time.monotonic() + 60
        while not (csv.exists() and csv.stat().st_size > 20_000):  # running for a while
            assert run.poll() is None and time.monotonic() < t_end, run.stderr
            time.sleep(0.05)
        run.send_signal(sig)
        _, stderr = run.communicate(timeout=30)
    finally:
        emu_err = stop_emulator(emu)
    assert run.returncode == 1
    assert stderr.strip().splitlines()[-1] == f"stopped: {reason}"
    assert "0 servos powered at the end" in emu_err  # slack, then off
    data = read_log(tmp_path / "log" / "trajectory.csv")
    assert data.shape[0] == json.loads((tmp_path / "log" / "timing.json").read_text())["samples"]


@pytest.mark.realtime
def test_joint_limit_stops_at_once(tmp_path):
    link = tmp_path / "robot.tty"
    emu = start_emulator(link, "--ic-ankle", "0.6")  # 34 deg, beyond the 30 deg limit
    try:
        r = cli_process.run(
            run_args(link, tmp_path / "log", "--duration", "5"),
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        stop_emulator(emu)
    assert r.returncode == 1
    assert "stopped: joint limit: ankle at +34." in r.stderr


def test_watchdog_stops_when_no_sensor_answers(tmp_path):
    master, slave = os.openpty()  # a port where nobody answers
    try:
        r = cli_process.run(
            [
                *CLI,
                "run",
                "--hardware",
                str(MAESTRO),
                "--port",
                os.ttyname(slave),
                "--log",
                str(tmp_path / "log"),
                "--duration",
                "5",
                "--command-rate",
                "50",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        os.close(master)
        os.close(slave)
    assert r.returncode == 1
    assert "stopped: sensor watchdog: no reading at start" in r.stderr
    assert (tmp_path / "log" / "trajectory.csv").exists()


@pytest.mark.realtime
def test_dry_run_prints_bytes_and_opens_nothing(tmp_path):
    r = cli_process.run(
        [
            *CLI,
            "run",
            "--hardware",
            str(MAESTRO),
            "--dry-run",
            "--duration",
            "0.1",
            "--command-rate",
            "50",
            "--log",
            str(tmp_path / "log"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    # 0.1 s at 50 Hz: 5 command updates (fewer where a stall of this machine took part of
    # the 0.1 s of wall time), then slack pulses, then 20 "off" targets.
    samples = json.loads((tmp_path / "log" / "timing.json").read_text())["samples"]
    sets = [ln for ln in lines if " 9f " in f" {ln.split('B', 1)[1]} "]
    assert len(sets) == (samples + 19) // 20 + 1 and 2 <= len(sets) <= 6
    offs = [ln for ln in lines if ln.rstrip().endswith("00 00") and " 84 " in ln]
    assert len(offs) == 20
    assert lines.index(sets[-1]) < lines.index(offs[0])  # slack first, then off


def test_infeasible_command_rate_is_refused_with_the_highest_feasible(tmp_path):
    r = cli_process.run(
        [
            *CLI,
            "run",
            "--hardware",
            str(SSC),
            "--port",
            "/dev/null",
            "--duration",
            "1",
            "--command-rate",
            "1000",
            "--log",
            str(tmp_path / "log"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith("error: run: 1000 Hz of servo commands")
    best = int(line.rsplit("--command-rate ", 1)[1].split()[0])
    # 20 servos x 6 bytes (Pololu mode) = 120 B per update at 38400 baud: 32 updates/s.
    assert best == 32
    assert not (tmp_path / "log").exists()


def test_unreachable_port_exits_2(tmp_path):
    r = cli_process.run(
        [
            *CLI,
            "run",
            "--hardware",
            str(MAESTRO),
            "--port",
            "/dev/nonexistent",
            "--duration",
            "1",
            "--command-rate",
            "50",
            "--log",
            str(tmp_path / "l"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert r.stderr.startswith("error: /dev/nonexistent: cannot open serial port")
    assert not (tmp_path / "l").exists()


def LOG(tmp_path: Path) -> list[str]:  # noqa: N802
    return ["--log", str(tmp_path / "log")]


@pytest.mark.realtime
@pytest.mark.parametrize("hardware", [MAESTRO, SSC], ids=["maestro", "pololu-ssc"])
def test_every_shipped_profile_dry_runs_at_the_highest_rate_that_fits(tmp_path, hardware):
    r = cli_process.run(
        [
            *CLI,
            "run",
            "--hardware",
            str(hardware),
            "--dry-run",
            "--duration",
            "0.04",
            *LOG(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    # Worked out by hand: Maestro 43 B per update, 6 B each way per sample at 1000 Hz on
    # 11520 B/s -> 128.4 updates/s -> every 8th sample, 125 Hz; SSC 120 B on 3840 B/s ->
    # 32 /s -> every 32nd sample, 31.25 Hz.
    want = "command rate 125 Hz" if hardware == MAESTRO else "command rate 31.25 Hz"
    assert r.stderr.splitlines()[0].startswith(want)
    data = read_log(tmp_path / "log" / "trajectory.csv")
    # 0.04 s of wall time: 40 samples, fewer where this machine stalled
    assert (
        10
        <= data.shape[0]
        == json.loads((tmp_path / "log" / "timing.json").read_text())["samples"]
        <= 40
    )


def adc_link_of(link: Path) -> Path:
    """The emulated 8-servo controller's A/D line beside ``link``, once it is there."""
    adc = link.with_name(link.name + ".adc")
    t_end = time.monotonic() + 30
    while not adc.is_symlink():
        assert time.monotonic() < t_end, "no A/D line"
        time.sleep(0.05)
    return adc


@pytest.mark.realtime
def test_ssc_profile_runs_against_the_emulator_with_its_a_d_line(tmp_path):
    link = tmp_path / "robot.tty"
    emu = start_emulator(link, "--ic-ankle", "0.01", hardware=SSC)
    try:
        adc = adc_link_of(link)
        r = cli_process.run(
            [
                *CLI,
                *("run", "--hardware", str(SSC), "--port", str(link)),
                *("--adc-port", str(adc), *LOG(tmp_path), "--duration", "0.5"),
                # This tests the path (servo line + A/D line), not balance: at the 31 Hz this
                # line allows the paper's gains shake the emulated robot (docs/hardware.md).
                # 500 Hz: two round trips a sample over ptys keep it on a loaded machine.
                *("--watchdog-ms", "500", "--joint-limit-deg", "89", "--rate", "500"),
                *("--max-overruns-pct", "100"),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        emu_err = stop_emulator(emu)
    assert r.returncode == 0, r.stderr
    assert "have no serial timeout" in r.stderr  # the SSC has no device watchdog: said
    data = read_log(tmp_path / "log" / "trajectory.csv")
    assert data.shape[0] >= 125  # of 250: 0.5 s of wall time, less this machine's stalls
    # The 14-bit A/D reading of the emulated pot gives back the initial ankle angle.
    assert abs(np.degrees(data[0, 1]) - np.degrees(0.01)) < 0.1
    assert "0 servos powered at the end" in emu_err


@pytest.mark.realtime
def test_kill_9_of_the_runner_leaves_the_servos_off_by_the_maestros_own_timeout(tmp_path):
    """The device-side watchdog: ``run`` is killed with SIGKILL mid-run, so no
    safe stop of ours runs; the Maestro's serial timeout (maestro.toml: 0.5 s) must switch
    every servo off by itself."""
    link = tmp_path / "robot.tty"
    emu = start_emulator(link)
    runner = cli_process.Popen(
        # a wide joint limit: the runner must still be running when it is killed
        run_args(link, tmp_path / "log", "--duration", "30", "--joint-limit-deg", "80"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    log = tmp_path / "log" / "trajectory.csv"
    t_end = time.monotonic() + 60
    # Commanding for a while (past the bumpless start's 0.5 s ramp): servos are powered.
    while not (log.is_file() and log.read_text().count("\n") > 1500):
        assert runner.poll() is None, runner.communicate()[1]
        assert time.monotonic() < t_end, "the runner never logged 1.5 s"
        time.sleep(0.1)
    runner.send_signal(signal.SIGKILL)
    runner.wait(timeout=10)
    time.sleep(1.5)  # the 0.5 s timeout, with margin for this VM's stalls
    stderr = " ".join(stop_emulator(emu).split())  # rich wraps long lines
    assert " 0 servos powered at the end" in stderr, stderr


@pytest.mark.realtime
def test_a_serial_timeout_shorter_than_the_stops_wait_is_kept_alive_through_it(tmp_path):
    """maestro.toml with a 0.1 s serial timeout, shorter than the safe stop's wait (0.16 s
    from the standing robot's pulses): the stop sends its slack command again at least every
    0.05 s, so the emulated Maestro
    never times out during the wait (a Maestro that does sends its servos home, not to
    slack [MAESTRO 4.e]), and the run completes with its error register empty after the
    stop."""
    hardware = tmp_path / "maestro-short-timeout.toml"
    text = MAESTRO.read_text()
    assert text.count("serial_timeout_s = 0.5") == 1
    hardware.write_text(text.replace("serial_timeout_s = 0.5", "serial_timeout_s = 0.1"))
    link = tmp_path / "robot.tty"
    emu = start_emulator(link, hardware=hardware)
    try:
        args = run_args(link, tmp_path / "log", "--duration", "1")
        args[args.index(str(MAESTRO))] = str(hardware)
        r = subprocess.run(args, capture_output=True, text=True, timeout=120)
    finally:
        emu_err = stop_emulator(emu)
    assert r.returncode == 0, r.stderr
    timing = json.loads((tmp_path / "log" / "timing.json").read_text())
    assert timing["reason"] == "completed" and timing["extra"]["device_errors"] == []
    assert timing["extra"]["slack_wait_s"] > 0.1  # the wait is longer than the timeout
    assert "0 servos powered at the end" in " ".join(emu_err.split())


FAULT_TIMES = re.compile(
    r"first A/D reply lost at (\d+\.\d{3}) s, the slack command in at (\d+\.\d{3}) s "
    r"\((\d+) ms after\), the last servo off at (\d+\.\d{3}) s \((\d+) ms after\) "
    r"\(emulator time\)"
)


@pytest.mark.realtime
def test_a_flaky_a_d_line_stops_the_run_with_the_servos_off(tmp_path):
    """The SSC profile's A/D line loses every other reply after its 300th. The runner waits
    for a reply no longer than its watchdog (90 ms) and judges on the wall clock after the
    read, so the first lost reply stops the run at the watchdog; the servos go to slack, get
    the time the slowest needs from its last pulse, and go off; ``run`` exits 1. The emulator
    says on its own clock when it lost the first reply and when the last servo went off.

    The bound, by hand: the watchdog (90 ms) plus the stop's wait from the equilibrium rest
    (every wire 7 mm into its springs: degrees(0.007 / 0.012) = 33.4 deg at 316 deg/s, times
    the margin 1.25, plus a 20 ms servo frame: 152 ms) plus the slack command's 120 B at 38400
    baud (31 ms): 273 ms, and 50 ms for this machine's stalls. On the device the slack
    command is complete within 0.2 s of the first lost reply (90 ms + 31 ms); the servos go
    off once the slowest has had its travel's time: a 90 ms watchdog and that wait cannot have
    them off within 0.2 s (docs/servo-pipeline.md, "The lifecycle and the one safe stop")."""
    link = tmp_path / "robot.tty"
    emu = start_emulator(
        link, "--ic-ankle", "0.01", "--lose-adc-replies-after", "300", hardware=SSC
    )
    try:
        adc = adc_link_of(link)
        r = cli_process.run(
            [
                *CLI,
                *("run", "--hardware", str(SSC), "--port", str(link)),
                *("--adc-port", str(adc), *LOG(tmp_path), "--duration", "5"),
                *("--watchdog-ms", "90", "--joint-limit-deg", "89", "--max-overruns-pct", "100"),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        emu_err = " ".join(stop_emulator(emu).split())
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("stopped: sensor watchdog: no reading for"), last
    blind_ms = int(last.split("no reading for ", 1)[1].split(" ms", 1)[0])
    assert 90 <= blind_ms < 90 + 40, last  # at the watchdog, not at the line's 100 ms timeout
    timing = json.loads((tmp_path / "log" / "timing.json").read_text())
    data = read_log(tmp_path / "log" / "trajectory.csv")
    assert data.shape[0] == timing["samples"] <= 300  # the configure read is the 1st reply
    assert "0 servos powered at the end" in emu_err, emu_err
    # The stop's wait: from the rest's 33.4 deg of horn (every wire 7 mm in), plus a frame,
    # plus the line's bytes, 183.5 ms; and up to 12 ms more for an ankle within 1 deg of
    # upright (0.036 m x 1 deg winds one of its wires 0.63 mm, 3.0 deg of horn, farther in).
    wait_s = 1.25 * np.degrees(0.007 / 0.012) / 316.0 + 1 / 50 + 120 * 10 / 38400
    assert wait_s == pytest.approx(0.1835, abs=1e-4)
    assert wait_s - 1e-4 < timing["extra"]["slack_wait_s"] < wait_s + 0.012, timing["extra"]
    got = FAULT_TIMES.search(emu_err)
    assert got, emu_err
    lost_s, slack_s, off_s = float(got[1]), float(got[2]), float(got[4])
    assert int(got[3]) == round(1e3 * (slack_s - lost_s))
    assert int(got[5]) == round(1e3 * (off_s - lost_s))
    # On the device: the slack command complete within 0.2 s of the first lost reply (the
    # watchdog's 90 ms and the command's 31 ms of bytes), then the servos off once the slowest
    # has had the time its travel to slack needs.
    assert slack_s - lost_s < 0.2, (slack_s - lost_s, emu_err)
    bound_s = 0.090 + timing["extra"]["slack_wait_s"]
    assert off_s - lost_s < bound_s + 0.050, (off_s - lost_s, emu_err)
    # (the wait counts the command's 31 ms of bytes, which the emulator has seen by then)
    assert off_s - slack_s > timing["extra"]["slack_wait_s"] - 0.031 - 0.030, (slack_s, off_s)


COMPLIANT = MAESTRO.parent / "maestro-compliant.toml"
COMPLIANT_RUN_S = 10.0  # wall time driven [s]; unaided, the robot falls in its first quarter


@pytest.mark.realtime
@pytest.mark.parametrize("perturb", [None, 1])
def test_the_compliant_profile_stands_over_a_pty_balanced_by_the_controller(tmp_path, perturb):
    """The compliant profile (ankle springs 0.80 m g h: it falls with the controller off) over
    the pseudo-terminal: ``run`` with the profile's own [control] (the equilibrium realisation,
    its gains, the Kalman estimate of the pots) drives ``emulate --feet contact`` for
    :data:`COMPLIANT_RUN_S` of wall time from the paper's +0.02 rad, 0.1 deg rms noise on every
    pot, the nominal robot and one with hidden deviations (``--perturb``); the emulator's own
    truth says it stood, feet down, all the while it was driven. The same robot in the twin
    with the controller off falls (in-process, the deviations from the emulator's ``--truth``)
    within the run's first quarter (the nominal one at 1.2 s): balanced by the controller, not
    held by the springs, for several times as long as it stands without it.

    The loop samples at 500 Hz (``run --rate 500``). A robot its springs do not hold needs the
    loop to keep time: the runner re-anchors a late sample instead of bursting through it, so
    on a loaded machine the controller's filters, which assume samples T apart, run slow. On
    the shared 2-core machine at 1 kHz the robot stood where the loop's mean period was 1.2 ms
    and fell where it was 1.55-2.4 ms; at 500 Hz the mean period was 2.0 ms in most runs, and
    the twin at 500 Hz sways as at 1 kHz (docs/compliant-robot.md, "Over the pseudo-terminal",
    which also gives the one fall, at a mean period of 2.9 ms)."""
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot
    from biobalance.experiments.identify.deviation import load_physical
    from biobalance.experiments.trials import Trial, robot_output, run_trials
    from biobalance.hardware.config import load_hardware

    link = tmp_path / "robot.tty"
    extra = (
        []
        if perturb is None
        else ["--perturb", str(perturb), "--truth", str(tmp_path / "dev.json")]
    )
    emu = start_emulator(
        link, "--feet", "contact", "--ic-ankle", "0.02", "--sensor-noise-deg", "0.1,0.1,0.1",
        "--record-truth", str(tmp_path / "truth"), *extra, hardware=COMPLIANT,
    )  # fmt: skip
    try:
        r = cli_process.run(
            [*CLI, "run", "--hardware", str(COMPLIANT), "--port", str(link), "--log",
             str(tmp_path / "log"), "--duration", f"{COMPLIANT_RUN_S:g}", "--rate", "500",
             "--watchdog-ms", "500", "--max-overruns-pct", "100"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        emu_err = stop_emulator(emu)
    # a fall stops the run at the joint limit; the emulator's last line says how late it ran
    assert r.returncode == 0, (r.stderr[-300:], emu_err[-300:])
    verdict = json.loads((tmp_path / "truth" / "summary.json").read_text())["verdict"]
    assert verdict["stands"] and not verdict["feet_lifted"], (verdict, emu_err)
    assert verdict["controlled_s"] >= COMPLIANT_RUN_S - 0.5, verdict  # the whole run, driven
    # the same robot, the controller off: the twin's verdict on the emulator's deviations
    hw = load_hardware(COMPLIANT)
    dev = None if perturb is None else load_physical(tmp_path / "dev.json", hw, "test")
    off = Trial(
        {"initial.q_rad": [0.02, 0.0, 0.0], "simulation.duration_s": COMPLIANT_RUN_S,
         "plant.feet": "contact", "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
         "controller.variant": "off", "controller.rate_hz": 500.0, **hw.control.gain_updates()},
        hw, sensing=True, deviation=dev,
    )  # fmt: skip
    s = run_trials(load_params(), load_robot(), [off], robot_output(), threads=1)[0]
    assert s["fell"] and s["t_end_s"] < COMPLIANT_RUN_S / 4, (s["outcome"], s["t_end_s"])
