"""The README runs as written: its Python examples and every shell command a user types.

Python blocks run from the repository root. Shell commands (the ```sh blocks, and commands
quoted inline in the prose) run block by block, in order, each block in a fresh folder under
tmp_path holding a copy of examples/ (nothing is written into the repository), as the
``biobalance`` console script of the environment running the tests runs them (each in its own
process, forked from a warm one: tests/cli_process.py). Every command has an
entry in PLANS; a command the README gains without one fails
test_every_readme_command_has_a_plan. A command runs as typed unless its plan swaps some of
its text (each swap exact, with its reason, and stale swaps fail), and each run must exit 0
and write the files the README (or, where the README names none, the command's --help) says.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import cli_process
import pytest
from stand_ins import URDF, FakeMaestro

from biobalance.analysis.outcome import OUTCOMES, STANDING

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()
FIGURE = ROOT / "docs" / "figures" / "robot-push-recovery.gif"  # the README's first figure
BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)


# What each Python example prints: the outcome of its run. The first is the default robot on
# fixed feet from a -0.01 rad ankle (20 s: it settles); the second stands it on the floor
# through the Maestro's actuator twin for 2 s (still decaying). A new example adds its label.
README_LABELS = ["settled", "decaying"]


def test_readme_has_python_examples():
    assert len(BLOCKS) == len(README_LABELS)


@pytest.mark.parametrize(
    ("code", "label"),
    list(zip(BLOCKS, README_LABELS, strict=False)),
    ids=[f"block{i}" for i in range(min(len(BLOCKS), len(README_LABELS)))],
)
def test_readme_python_block_runs(code, label):
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert label in OUTCOMES
    assert r.stdout.strip().splitlines()[-1] == label


# --- the README's shell commands ---------------------------------------------------------------


def shell_commands(block: str) -> list[str]:
    """A shell block's commands: continuations joined, comments and prompts dropped."""
    out = []
    for line in block.replace("\\\n", " ").splitlines():
        line = re.sub(r"(^|\s)#.*$", "", line).strip().removeprefix("$ ")
        if line:
            out.append(" ".join(line.split()))
    return out


SHELL_BLOCKS = [
    shell_commands(b) for b in re.findall(r"```(?:sh|bash|shell|console)\n(.*?)```", README, re.S)
]
# Commands quoted in the prose: a program a user runs, with at least one argument.
PROSE = re.sub(r"```.*?```", "", README, flags=re.S)
INLINE = list(
    dict.fromkeys(
        " ".join(span.split())
        for span in re.findall(r"`((?:biobalance|make|pip|python)\s[^`]+)`", PROSE)
    )
)
TYPED = [c for block in SHELL_BLOCKS for c in block] + [
    c for c in INLINE if c not in {c for b in SHELL_BLOCKS for c in b}
]

BIN = Path(sys.executable).parent  # the environment running the tests: make's .venv/bin
ENV = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}

AS_TYPED = "as typed"
SHORTENED = "shortened"  # the same command, less of it (fewer seconds, trials, evaluations)
STAND_IN = "stand-in"  # a user's file or a device replaced by one the test provides
SAME_AS = "same as"  # another README command that does the same; checked, not run twice
NOT_RUN = "not run"  # what is checked instead is in the named test


@dataclasses.dataclass(frozen=True)
class Plan:
    """How the test runs one README command."""

    kind: str = AS_TYPED
    reason: str = ""
    swap: tuple[tuple[str, str], ...] = ()  # (README text, what runs), "{cwd}" = the folder
    edit: tuple[tuple[str, str, str], ...] = ()  # (file in the folder, text, replacement)
    files: tuple[str, ...] = ()  # written, non-empty: the README's (or --help's) word
    check: Callable | None = None  # check(cwd, result) after the files
    before: Callable | None = None  # before(cwd): a file the README says comes from elsewhere
    runner: Callable | None = None  # runner(argv, cwd) -> CompletedProcess, instead of a process

    def __post_init__(self):
        assert self.kind == AS_TYPED or self.reason, "every departure from the README says why"


def run_cli(argv: list[str], cwd: Path, stdin: str | None = None, timeout: float = 300):
    if argv[0] == "biobalance":
        argv = [str(BIN / "biobalance"), *argv[1:]]
    return cli_process.run(
        argv, cwd=cwd, env=ENV, capture_output=True, text=True, input=stdin, timeout=timeout
    )


def start_emulator(argv: list[str], cwd: Path) -> tuple[subprocess.Popen, Path]:
    link = Path(argv[argv.index("--link") + 1])
    proc = cli_process.Popen(
        [str(BIN / "biobalance"), *argv[1:]],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 60
    while not (cwd / link).is_symlink():
        if proc.poll() is not None or time.monotonic() > t_end:
            proc.kill()
            pytest.fail(f"emulator did not start: {proc.communicate()}")
        time.sleep(0.05)
    return proc, link


def stop_emulator(proc: subprocess.Popen) -> None:
    """Ctrl-C, as the README's user stops `emulate`."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "0 malformed or unknown" in stderr, stderr


# --- checks of what the README says a command gives -------------------------------------------


def summary(cwd: Path, run: str) -> dict:
    return json.loads((cwd / run / "summary.json").read_text())


def simulated(run: str, *, extra: Callable | None = None) -> Callable:
    def check(cwd, _r):
        # README: summary.json's engine is the engine that ran, never auto
        assert summary(cwd, run)["engine"] in {"compiled", "python", "batch"}
        if extra is not None:
            extra(cwd)

    return check


def first_run_as_described(cwd: Path) -> None:
    """README: 'That first run sways (`outcome: sway`, ankle between about 0.36 and 0.72 deg)'
    -- 'about': to the digits written."""
    m = re.search(r"`outcome: (\w+)`, ankle between about ([\d.]+) and ([\d.]+) deg", README)
    assert m, "the README's description of the first run moved; update this check"
    s = summary(cwd, "runs/first")
    assert s["outcome"] == m[1]
    for key, text in (("ankle_min_deg", m[2]), ("ankle_max_deg", m[3])):
        half_digit = 0.5 * 10.0 ** -len(text.split(".")[1])
        assert abs(s[key] - float(text)) <= half_digit + 1e-12, (key, s[key], text)


def paper_gains_hold_still(cwd: Path) -> None:
    """README: with the paper's gains (the defaults) the robot 'holds still (`settled`)'."""
    m = re.search(r"holds still \(`(\w+)`\)", README)
    assert m and summary(cwd, "runs/a")["outcome"] == m[1]


def own_robot_file(cwd: Path) -> None:
    """README: summary.json holds the robot file's sha256 -- here the user's URDF's."""
    digest = hashlib.sha256((cwd / "my_robot.urdf").read_bytes()).hexdigest()
    assert summary(cwd, "runs/c")["robot"]["sha256"] == digest


def parquet_instead(cwd: Path) -> None:
    # README: with --format parquet the log is trajectory.parquet *instead*
    assert not (cwd / "runs/e/trajectory.csv").exists()
    assert summary(cwd, "runs/e")["engine"] == "batch"


def default_parameter_file(_cwd, r) -> None:
    assert r.stdout == (ROOT / "src/biobalance/data/params.toml").read_text()


def my_toml_printed_and_marked(_cwd, r) -> None:
    assert tomllib.loads(r.stdout)["simulation"]["duration_s"] == 2.0  # MY_TOML's value
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("duration_s ="))
    assert "my.toml" in line  # its keys marked


def is_gif(path: str) -> Callable:
    def check(cwd, _r):
        assert (cwd / path).read_bytes()[:6] in (b"GIF87a", b"GIF89a")

    return check


def pushed_and_recovered(cwd: Path) -> None:
    """README: pushed at t = 1 s, 'it leans 5 deg and sways back to where it stood'."""
    import numpy as np

    table = np.genfromtxt(cwd / "runs/see/trajectory.csv", delimiter=",", names=True)
    ankle = np.degrees(table["q_ankle"])
    assert 4.5 <= ankle.max() <= 5.5 and table["t"][ankle.argmax()] > 1.0
    assert summary(cwd, "runs/see")["outcome"] in STANDING
    assert abs(ankle[-1]) < 1.5  # back near where it stood


def the_readme_figure(cwd: Path, r) -> None:
    """The figure at the top of the README is this command's output: a GIF of the same frames
    and size (its bytes follow the plotting library's version)."""
    from PIL import Image

    is_gif("runs/see/robot.gif")(cwd, r)
    assert "docs/figures/robot-push-recovery.gif" in README.split("## Install")[0]
    made, shipped = (Image.open(f) for f in (cwd / "runs/see/robot.gif", FIGURE))
    assert made.size == shipped.size and made.n_frames == shipped.n_frames


def run_completed(log: str) -> Callable:
    def check(cwd, _r):
        assert json.loads((cwd / log / "timing.json").read_text())["reason"] == "completed"

    return check


def highest_rate_said(_cwd, r) -> None:
    assert "the highest that fits" in r.stdout + r.stderr  # README: "highest rate that fits"


def every_servo_shown(cwd, r) -> None:
    """README: 'every stage of Fig. 5' -- a row for every servo of the hardware file."""
    from biobalance.hardware.config import load_hardware

    hw = load_hardware(cwd / "examples/hardware/pololu-ssc.toml")
    assert [s.name for s in hw.servos if s.name not in r.stdout] == []


def settings_shown(_cwd, r) -> None:
    assert "serial timeout" in r.stdout  # the Maestro's own watchdog, as the README says


def deviation_file(cwd, _r) -> None:
    assert "deviation" in tomllib.loads((cwd / "identified.toml").read_text())


def excitation_log(cwd: Path) -> None:
    """runs/excite, which `identify` reads, comes from docs/sim-to-real.md steps 0 and 2: the
    held (feet fixed) emulated robot excited by `run --excite both`, shortened to 2 s of the
    schedule's 13.4 s (the fit only has to run here; tests/experiments/test_identify.py checks it
    fits)."""
    emu, link = start_emulator(
        ["biobalance", "emulate", "--hardware", "examples/hardware/maestro.toml", "--link",
         str(cwd / "held.tty"), "--feet", "fixed"],
        cwd,
    )  # fmt: skip
    try:
        r = run_cli(
            ["biobalance", "run", "--hardware", "examples/hardware/maestro.toml", "--port",
             str(link), "--command-rate", "50", "--watchdog-ms", "500", "--max-overruns-pct", "100",
             "--excite", "both",  # 2.2 s of wall time: >= 2 s of samples where the loop stalls
             "--duration", "2.2", "--log", "runs/excite"],
            cwd,
        )  # fmt: skip
    finally:
        stop_emulator(emu)
    assert r.returncode == 0, r.stderr[-2000:]


def with_a_fake_maestro(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """`maestro-settings` talks to a Maestro on USB: the fake one of tests/stand_ins.py
    (its settings memory, Pololu's request table) stands in, the command runs in-process."""
    from typer.testing import CliRunner

    from biobalance.cli.main import app
    from biobalance.hardware.pololu.maestro_usb import MaestroUsb

    dev = FakeMaestro()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(MaestroUsb, "find", classmethod(lambda cls, sn=None: cls(dev, 24)))
        mp.chdir(cwd)
        r = CliRunner().invoke(app, argv[1:])
    return subprocess.CompletedProcess(argv, r.exit_code, r.output, "")


def activate(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """`. .venv/bin/activate` is a shell builtin: source it in bash, then ask which
    `biobalance` the shell now finds."""
    script = f"{shlex.join(argv)} && command -v biobalance"
    return subprocess.run(["bash", "-c", script], cwd=cwd, capture_output=True, text=True)


def finds_this_environments_biobalance(_cwd, r) -> None:
    assert Path(r.stdout.strip()) == BIN / "biobalance"


# The user's own files the README's commands name; the test writes these stand-ins.
MY_TOML = "[simulation]\nduration_s = 2.0\n"  # a subset of keys, as the README allows


def write_user_files(cwd: Path) -> None:

    (cwd / "my.toml").write_text(MY_TOML)
    (cwd / "my_robot.urdf").write_text(URDF)


REAL_TIME = (
    "the hardware loop runs in real time: 1 s of the 10 s is the same code; the watchdog at 1 s "
    "as in tests/hardware/test_run_emulate.py (this machine stalls processes for tens of ms at "
    "times)"
)
SIM = ("trajectory.csv", "summary.json")
RESULTS = ("results.parquet", "heatmap.png", "summary.md")  # sweep --help's words

PLANS: dict[str, Plan] = {
    "make reproduce": Plan(
        SAME_AS,
        "its recipe is `biobalance reproduce --out results/paper`, run in the Command line "
        "block (test_make_reproduce_is_the_readme_reproduce_command)",
    ),
    "make test": Plan(
        NOT_RUN,
        "it runs this test suite: inside it, it would recurse (test_make_test_lints_and_tests)",
    ),
    "make test-latest": Plan(
        NOT_RUN,
        "it builds another environment and runs this whole suite in it: inside the suite it "
        "would recurse (test_the_range_end_targets_run_the_whole_suite)",
    ),
    "make test-lowest": Plan(
        NOT_RUN,
        "it builds another environment and runs this whole suite in it: inside the suite it "
        "would recurse (test_the_range_end_targets_run_the_whole_suite)",
    ),
    "make lock": Plan(
        NOT_RUN,
        "it resolves today's newest versions from the package index and rewrites the lock the "
        "suite runs on (test_make_lock_resolves_the_extras_the_environment_installs)",
    ),
    ". .venv/bin/activate": Plan(
        STAND_IN,
        "the environment is the one running the tests (make's .venv when run by make)",
        swap=((".venv", str(BIN.parent)),),
        runner=activate,
        check=finds_this_environments_biobalance,
    ),
    "biobalance simulate --gains searched --ic-ankle 0.02 --duration 20 --out runs/first --plot": (
        Plan(
            files=tuple(f"runs/first/{f}" for f in (*SIM, "trajectory.png")),
            check=simulated("runs/first", extra=first_run_as_described),
        )
    ),
    "biobalance simulate --gains searched --push trunk,5,0,1,0.1 --duration 4 --out runs/see": (
        Plan(
            files=tuple(f"runs/see/{f}" for f in SIM),
            check=simulated("runs/see", extra=pushed_and_recovered),
        )
    ),
    "biobalance animate runs/see --out runs/see/robot.gif --fps 15": Plan(
        files=("runs/see/robot.gif",), check=the_readme_figure
    ),
    "biobalance view runs/see --save runs/see/see.rrd": Plan(files=("runs/see/see.rrd",)),
    "pip install -e '.[all]'": Plan(
        NOT_RUN,
        "it installs into the environment running the tests, from the package index "
        "(test_the_all_extra_is_every_extra_a_user_installs)",
    ),
    "make docs": Plan(
        NOT_RUN,
        "sphinx-build -W of the whole site, executing the tutorial notebook "
        "(tests/docs/test_notebook.py runs the notebook; test_make_docs_builds_strict, "
        "tests/docs/test_site.py)",
    ),
    "biobalance simulate --out runs/a --ic-ankle -0.01 --duration 20 --plot": Plan(
        files=tuple(f"runs/a/{f}" for f in (*SIM, "trajectory.png")),
        check=simulated("runs/a", extra=paper_gains_hold_still),
    ),
    "biobalance simulate --out runs/b --controller constant": Plan(
        files=tuple(f"runs/b/{f}" for f in SIM), check=simulated("runs/b")
    ),
    "biobalance simulate --out runs/c --no-passive --params my.toml --robot my_robot.urdf": Plan(
        STAND_IN,
        "my.toml and my_robot.urdf are the user's: the test writes MY_TOML and "
        "tests/sim/test_plant.py's three-link URDF",
        files=tuple(f"runs/c/{f}" for f in SIM),
        check=simulated("runs/c", extra=own_robot_file),
    ),
    "biobalance simulate --out runs/c --overwrite --gains searched": Plan(
        files=tuple(f"runs/c/{f}" for f in SIM), check=simulated("runs/c")
    ),
    "biobalance simulate --out runs/d --muscles sampled": Plan(
        files=tuple(f"runs/d/{f}" for f in SIM), check=simulated("runs/d")
    ),
    "biobalance simulate --out runs/e --engine batch --format parquet": Plan(
        files=("runs/e/trajectory.parquet", "runs/e/summary.json"),
        check=simulated("runs/e", extra=parquet_instead),
    ),
    "biobalance reproduce --out results/paper": Plan(
        SHORTENED,
        "the full experiment (262 runs of 20 s, then 8 twin runs of 5-20 s for 'On the robot') "
        "took 17 s here; 1 s runs without that section, 4 s, write the same report.md",
        swap=(("--out results/paper", "--out results/paper --duration 1 --no-on-robot"),),
        files=("results/paper/report.md",),
    ),
    "biobalance params --show": Plan(check=default_parameter_file),
    "biobalance params --params my.toml": Plan(
        STAND_IN, "my.toml is the user's: the test writes MY_TOML", check=my_toml_printed_and_marked
    ),
    "biobalance simulate --out runs/s --feet contact --suspend": Plan(
        files=tuple(f"runs/s/{f}" for f in SIM), check=simulated("runs/s")
    ),
    "biobalance simulate --out runs/t --feet contact --actuators servo --hardware "
    "examples/hardware/pololu-ssc.toml": Plan(
        files=tuple(f"runs/t/{f}" for f in SIM), check=simulated("runs/t")
    ),
    "biobalance simulate --out runs/p --feet contact --push trunk,10,0,0.5,0.1 "
    "--sensor-noise-deg 0.1,0.1,0.1": Plan(
        files=tuple(f"runs/p/{f}" for f in SIM), check=simulated("runs/p")
    ),
    "biobalance diagnose --out results/diagnose": Plan(
        SHORTENED,
        "60 runs (every change x gains x ICs) of 20 s, then the 8 twin runs; 1 s runs "
        "without 'On the robot', 5 s here, write the same report.md",
        swap=(("--out results/diagnose", "--out results/diagnose --duration 1 --no-on-robot"),),
        files=("results/diagnose/report.md",),
    ),
    "biobalance animate runs/s --out runs/s/robot.gif": Plan(
        SHORTENED,
        "600 frames of GIF took 5 s here; the first 2 s (60 frames) are the same code",
        swap=(("--out runs/s/robot.gif", "--out runs/s/robot.gif --end 2"),),
        files=("runs/s/robot.gif",),
        check=is_gif("runs/s/robot.gif"),
    ),
    "biobalance pipeline --hardware examples/hardware/pololu-ssc.toml --torque 0.1,0.2,0.05": (
        Plan(check=every_servo_shown)
    ),
    "biobalance emulate --hardware examples/hardware/maestro.toml --link /tmp/robot.tty &": Plan(
        STAND_IN,
        "a fixed /tmp/robot.tty would be shared by concurrent test runs: a link in the folder",
        swap=(("/tmp/robot.tty", "{cwd}/robot.tty"),),
    ),
    "biobalance identify --log runs/excite --hardware examples/hardware/maestro.toml --out "
    "identified.toml": Plan(
        STAND_IN,
        "runs/excite comes from docs/sim-to-real.md (excitation_log)",
        before=excitation_log,
        files=("identified.toml",),
        check=deviation_file,
    ),
    "biobalance run --hardware examples/hardware/maestro.toml --port /tmp/robot.tty --duration "
    "10 --command-rate 50 --log runs/hw1": Plan(
        SHORTENED,
        REAL_TIME,
        swap=(
            ("/tmp/robot.tty", "{cwd}/robot.tty"),
            ("--duration 10", "--duration 1 --watchdog-ms 500 --max-overruns-pct 100"),
        ),
        files=("runs/hw1/trajectory.csv", "runs/hw1/timing.json"),  # run --help's words
        check=run_completed("runs/hw1"),
    ),
    "biobalance run --hardware examples/hardware/maestro.toml --dry-run --duration 0.1 --log "
    "runs/dry": Plan(
        files=("runs/dry/trajectory.csv", "runs/dry/timing.json"), check=highest_rate_said
    ),
    "biobalance maestro-settings --show": Plan(
        STAND_IN,
        "a Maestro on USB: tests/hardware/test_maestro_usb.py's fake Maestro (with_a_fake_maestro)",
        runner=with_a_fake_maestro,
        check=settings_shown,
    ),
    "biobalance sweep --spec examples/sweeps/robot-robust.toml --out results/robot-robust": Plan(
        SHORTENED,
        "1000 trials of 20 s of the twin (20 000 s simulated); 2 trials of 1 s run the same "
        "spec, the same code (the folder's copy of the spec is edited, the command is not)",
        edit=(
            ("examples/sweeps/robot-robust.toml", "\nn = 1000\n", "\nn = 2\n"),
            (
                "examples/sweeps/robot-robust.toml",
                "simulation.duration_s = 20.0",
                "simulation.duration_s = 1.0",
            ),
        ),
        files=tuple(f"results/robot-robust/{f}" for f in RESULTS),
    ),
    "biobalance tune --spec examples/sweeps/robot-robust.toml --duration 60 --out "
    "results/robot-tune": Plan(
        SHORTENED,
        "up to 120 gain sets x 4 ICs x 60 s of the twin (28 800 s simulated); 2 gain sets "
        "of 0.5 s run the same search",
        swap=(("--duration 60", "--duration 0.5 --budget 2 --popsize 2"),),
        files=("results/robot-tune/tune.json", "results/robot-tune/report.md"),  # tune --help
    ),
    "biobalance calibrate --hardware my_robot.toml --port /dev/ttyACM0 --angles 0,10,-10": Plan(
        NOT_RUN,
        "a person holds each joint of the real robot at each angle; the emulated robot cannot "
        "be posed (test_calibrate_reaches_its_prompts_on_the_emulator)",
    ),
    "biobalance reproduce": Plan(
        SAME_AS,
        "--out defaults to results/paper: `biobalance reproduce --out results/paper`, run in "
        "the Command line block (test_plain_reproduce_is_reproduce_into_results_paper)",
    ),
    "pip install 'biobalance[sweep]'": Plan(
        NOT_RUN,
        "it changes the environment and needs the network (test_the_sweep_extra_is_installed)",
    ),
    "make bench": Plan(
        NOT_RUN,
        "a timing benchmark of minutes; a test times nothing (test_make_bench_runs_bench_trial)",
    ),
}


def test_every_readme_command_has_a_plan():
    assert len(SHELL_BLOCKS) >= 4 and len(TYPED) >= 25
    missing = [c for c in TYPED if c not in PLANS]
    assert not missing, f"README commands PLANS does not classify: {missing}"
    stale = [c for c in PLANS if c not in TYPED]
    assert not stale, f"PLANS entries for commands the README no longer has: {stale}"


def test_readme_commands_do_not_write_over_each_other():
    """A user typing the README's commands in order: a run folder already holding another
    command's run is refused (exit 2) unless the later command says --overwrite."""
    written: dict[str, str] = {}
    for cmd in TYPED:
        argv = shlex.split(cmd)
        opts = ["--out"] + (["--log"] if argv[:2] == ["biobalance", "run"] else [])
        for opt in opts:
            if opt in argv:
                target = argv[argv.index(opt) + 1]
                prior = written.setdefault(target, cmd)
                assert prior == cmd or "--overwrite" in argv, (target, prior, cmd)


def command_text(cmd: str, plan: Plan, cwd: Path) -> str:
    text = cmd
    for old, new in plan.swap:
        assert old in text, f"stale swap {old!r} for {cmd!r}"
        text = text.replace(old, new.replace("{cwd}", str(cwd)))
    return text


@pytest.mark.parametrize("index", range(len(SHELL_BLOCKS)), ids=lambda i: f"sh{i}")
def test_readme_shell_block_runs(index, tmp_path):
    """The block's commands in order, in one folder, as a user types them there."""
    cwd = tmp_path
    shutil.copytree(ROOT / "examples", cwd / "examples")
    write_user_files(cwd)
    block = SHELL_BLOCKS[index]
    texts = {c: command_text(c, PLANS[c], cwd) for c in block}
    background: list[tuple[subprocess.Popen, str]] = []
    try:
        for i, cmd in enumerate(block):
            plan = PLANS[cmd]
            if plan.kind in (SAME_AS, NOT_RUN):
                continue  # their own tests below
            for name, old, new in plan.edit:
                text = (cwd / name).read_text()
                assert text.count(old) == 1, f"stale edit {old!r} of {name} for {cmd!r}"
                (cwd / name).write_text(text.replace(old, new))
            if plan.before is not None:
                plan.before(cwd)
            argv = shlex.split(texts[cmd])
            if argv[-1] == "&":
                background.append(start_emulator(argv[:-1], cwd))
                continue
            r = (plan.runner or run_cli)(argv, cwd)
            said = f"{r.stdout[-1500:]}{r.stderr[-2500:]}"
            assert r.returncode == 0, f"{cmd!r} ran as {argv}:\n{said}"
            for f in plan.files:
                assert (cwd / f).is_file() and (cwd / f).stat().st_size > 0, (cmd, f)
            if plan.check is not None:
                plan.check(cwd, r)
            # a background emulator goes once no later command of the block uses its link
            later = " ".join(texts[c] for c in block[i + 1 :])
            for proc, link in list(background):
                if str(link) not in later:
                    background.remove((proc, link))
                    stop_emulator(proc)
    finally:
        for proc, _ in background:
            stop_emulator(proc)


# --- the commands checked instead of run -------------------------------------------------------


def make_recipe(target: str) -> list[str]:
    text = (ROOT / "Makefile").read_text()
    m = re.search(rf"^{target}:.*\n((?:\t.*\n)+)", text, re.M)
    assert m, f"Makefile has no target {target}"
    return [ln.strip().replace("$(BIN)/", "") for ln in m[1].splitlines()]


def test_a_plain_make_installs():
    """The README's "`make` installs into `.venv/`": the goal of a bare `make` is install."""
    r = subprocess.run(
        ["make", "-n", "-p", "-f", str(ROOT / "Makefile")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
        # as typed at a shell, not as a child of `make test` (whose flags make would inherit)
        env={k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")},
    )
    goal = re.search(r"^\.DEFAULT_GOAL := (\S+)$", r.stdout, re.M)
    assert goal is not None and goal[1] == "install", r.stderr[-500:]
    assert re.search(r"^install: \$\(STAMP\)$", (ROOT / "Makefile").read_text(), re.M)


def test_make_reproduce_is_the_readme_reproduce_command():
    recipe = make_recipe("reproduce")
    assert recipe == ["biobalance reproduce --out results/paper"]
    assert recipe[0] in TYPED and PLANS[recipe[0]].kind != SAME_AS  # run in its block


def test_plain_reproduce_is_reproduce_into_results_paper():
    r = run_cli(["biobalance", "reproduce", "--help"], ROOT)
    assert r.returncode == 0
    assert "[default: results/paper]" in " ".join(r.stdout.split())


def test_make_test_lints_and_tests():
    """What the README says `make test` does: lint and the whole test suite."""
    assert make_recipe("test") == ["$(MAKE) --no-print-directory check BIN=$(BIN)"]
    recipe = make_recipe("check")
    assert any(ln.startswith("ruff check") for ln in recipe)
    assert "lint-imports" in recipe
    runs = [ln for ln in recipe if ln.startswith("python -m pytest")]
    # the whole suite: the tests not marked realtime on two processes, then the realtime ones
    assert len(runs) == 2 and runs == recipe[-2:], recipe
    assert runs[0].endswith('-m "not realtime"') and "-n 2" in runs[0], runs
    assert runs[1].endswith("-m realtime") and "-n" not in runs[1].split(), runs
    assert not any("--ignore" in r or "-k" in r.split() for r in runs)


def test_the_range_end_targets_run_the_whole_suite():
    """`make test-latest` and `make test-lowest`: a fresh environment, then `make check`."""
    for target, venv in (("test-latest", ".venv-latest"), ("test-lowest", ".venv-lowest")):
        recipe = make_recipe(target)
        assert recipe[0] == f"rm -rf {venv}", recipe  # never a stale environment
        assert recipe[-1] == f"$(MAKE) --no-print-directory check BIN={venv}/bin", recipe
    assert any("--upgrade" in ln for ln in make_recipe("test-latest"))
    assert any("--resolution lowest-direct" in ln for ln in make_recipe("test-lowest"))


def test_make_lock_resolves_the_extras_the_environment_installs():
    """The lock holds every extra the environment installs, pinned, and nothing unpinned."""
    recipe = " ".join(make_recipe("lock"))
    assert "--all-extras" in recipe and "--universal" in recipe
    lines = [
        ln.split(";")[0].strip()
        for ln in (ROOT / "requirements.lock").read_text().splitlines()
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    assert lines and all("==" in ln for ln in lines), lines
    names = {ln.split("==")[0].lower() for ln in lines}
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    extras = pyproject["project"]["optional-dependencies"]
    for req in pyproject["project"]["dependencies"] + extras["test"] + extras["docs"]:
        name = re.split(r"[<>=\[; ]", req, maxsplit=1)[0].lower()
        assert name in names, f"{name} is not in requirements.lock: run `make lock`"


def test_the_all_extra_is_every_extra_a_user_installs():
    """`pip install -e '.[all]'`: 'the package with every extra' -- every extra but the
    developers' (docs, test) and the README's list of extras is the same set."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = set(project["optional-dependencies"]) - {"all", "docs", "test"}
    (line,) = project["optional-dependencies"]["all"]
    assert set(re.search(r"\[(.*)\]", line)[1].split(",")) == extras
    m = re.search(r"says which extra to install \(([^)]*)\)", README)
    assert m and set(re.findall(r"`(\w+)`", m[1])) == extras


def test_make_docs_builds_strict():
    """`make docs`: Sphinx from a fresh read (-E), every warning an error (-W), all of them
    reported (--keep-going), into the ignored site/ (what it builds is the docs CI's)."""
    (recipe,) = make_recipe("docs")
    assert recipe.split() == ["sphinx-build", "-E", "-W", "--keep-going", "-q", "-j", "auto",
                              "-b", "html", "-d", "site/doctrees", "docs", "site/html"]  # fmt: skip
    assert "site/" in (ROOT / ".gitignore").read_text().splitlines()


def test_readme_points_at_nothing_outside_the_repository():
    """No ../shared, no SPEC.md, no notes a user does not have; every relative link exists."""
    for banned in ("../shared", "SPEC.md", "issue", "notes"):
        assert banned not in README, banned
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if "://" not in target:
            assert (ROOT / target).exists(), target


def test_readme_gives_every_outcome_label():
    labels = re.findall(r"^\| `(\w+)` \|", README, re.M)
    assert sorted(set(labels) & set(OUTCOMES)) == sorted(OUTCOMES)


def test_make_bench_runs_bench_trial():
    assert make_recipe("bench") == ["python benchmarks/bench_trial.py"]  # the README's file
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_trial.py", "--help"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr


def test_the_sweep_extra_is_installed():
    """`pip install 'biobalance[sweep]'` gives pyarrow, which --format parquet needs."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    sweep = pyproject["project"]["optional-dependencies"]["sweep"]
    assert any(req.startswith("pyarrow") for req in sweep)
    import pyarrow  # noqa: F401  (make installs every extra; the parquet run needs it)


@pytest.mark.realtime  # a wall-clock loop over a pseudo-terminal
def test_calibrate_reaches_its_prompts_on_the_emulator(tmp_path):
    """The README's calibrate with its stand-ins (the shipped Maestro profile for
    my_robot.toml, the emulator's link for /dev/ttyACM0), Enter at every prompt: it asks
    for the ankle at each of the three angles, then refuses in one line (exit 2), since no
    one moved the emulated ankle."""
    cmd = next(c for c in TYPED if c.startswith("biobalance calibrate"))
    link = tmp_path / "robot.tty"
    text = cmd.replace("my_robot.toml", str(ROOT / "examples/hardware/maestro.toml"))
    text = text.replace("/dev/ttyACM0", str(link))
    assert text.count(str(tmp_path)) == 1 and str(ROOT) in text  # both swaps applied
    emu, _ = start_emulator(
        ["biobalance", "emulate", "--hardware", str(ROOT / "examples/hardware/maestro.toml"),
         "--link", str(link)],
        tmp_path,
    )  # fmt: skip
    try:
        r = run_cli(shlex.split(text), tmp_path, stdin="\n" * 9, timeout=120)
        assert run_cli([*shlex.split(text)[:2], "--help"], tmp_path).returncode == 0
    finally:
        stop_emulator(emu)
    assert r.returncode == 2, r.stderr
    for angle in ("+0", "+10", "-10"):
        assert f"Hold the ankle at {angle} deg" in r.stderr
    assert r.stderr.strip().splitlines()[-1].endswith("need at least two distinct readings")
    assert "Traceback" not in r.stderr
