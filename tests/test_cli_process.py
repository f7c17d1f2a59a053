"""A command in a process forked from the warm server (tests/cli_process.py) gives what the same
command line gives in a real process: exit status, standard streams, files, signals."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cli_process
import pytest

CLI = [sys.executable, "-m", "biobalance.cli"]
MAESTRO = Path(__file__).resolve().parents[1] / "examples" / "hardware" / "maestro.toml"


def both(tmp_path, *args: str, **kwargs) -> tuple[subprocess.CompletedProcess, ...]:
    """The command in a real process (in tmp_path/real) and forked (in tmp_path/forked)."""
    out = []
    for name, run in (("real", subprocess.run), ("forked", cli_process.run)):
        cwd = tmp_path / name
        cwd.mkdir()
        out.append(run([*CLI, *args], cwd=cwd, capture_output=True, text=True, **kwargs))
    return tuple(out)


def test_a_run_writes_the_same_files_and_says_the_same(tmp_path):
    real, forked = both(tmp_path, "simulate", "--duration", "0.5", "--out", "run")
    assert real.returncode == forked.returncode == 0, (real.stderr, forked.stderr)
    assert forked.stdout == real.stdout and forked.stderr == real.stderr
    for name in ("trajectory.csv",):
        a, b = ((tmp_path / w / "run" / name).read_bytes() for w in ("real", "forked"))
        assert a == b


def test_bad_input_gives_the_same_status_and_line(tmp_path):
    real, forked = both(tmp_path, "simulate", "--duration", "-1", "--out", "run")
    assert real.returncode == forked.returncode == 2
    assert forked.stderr == real.stderr and "duration" in real.stderr


def test_an_unknown_command_gives_the_same_usage_error(tmp_path):
    real, forked = both(tmp_path, "no-such-command")
    assert real.returncode == forked.returncode == 2 and forked.stderr == real.stderr


def test_stdin_the_environment_and_the_folder_reach_the_child(tmp_path):
    (tmp_path / "my.toml").write_text("[simulation]\nduration_s = 3.0\n")
    real, forked = both(tmp_path, "params", "--params", "/dev/stdin",
                        input="[simulation]\nduration_s = 3.0\n")  # fmt: skip
    assert real.returncode == forked.returncode == 0, forked.stderr
    assert forked.stdout == real.stdout and "3.0" in real.stdout
    proc = cli_process.Popen([*CLI, "params", "--params", "my.toml"], cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "duration_s = 3.0" in out, err
    assert proc.pid not in (os.getpid(), *(s.proc.pid for s in cli_process._servers.values()))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_the_pid_ends_the_command_as_it_ends_a_real_one(tmp_path, sig):
    """``emulate`` serves its link until a signal: sent once the link is up, so that both
    processes are at the same point (a run's Ctrl-C ends it one way or another by when)."""
    ends = []
    for name, popen in (("real", subprocess.Popen), ("forked", cli_process.Popen)):
        link = tmp_path / f"{name}.tty"
        argv = [*CLI, "emulate", "--hardware", str(MAESTRO), "--link", str(link)]
        proc = popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t_end = time.monotonic() + 60
        while not link.is_symlink():
            assert proc.poll() is None and time.monotonic() < t_end, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        last = err.strip().splitlines()[-1]
        ends.append((proc.returncode, re.sub(r"\d+(\.\d+)?", "#", last), link.exists()))
    assert ends[0] == ends[1], ends
    assert "Traceback" not in err


def test_the_console_script_runs_as_itself(tmp_path):
    script = [cli_process.CONSOLE_SCRIPT, "simulate", "--help"]
    real = subprocess.run(script, capture_output=True, text=True, cwd=tmp_path)
    forked = cli_process.run(script, capture_output=True, text=True, cwd=tmp_path)
    assert real.returncode == forked.returncode == 0
    assert forked.stdout == real.stdout and "Usage: biobalance simulate" in real.stdout


def test_a_client_that_goes_away_ends_only_its_own_request(tmp_path):
    import socket

    server = cli_process._server_for(dict(os.environ))
    gone = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    gone.connect(server.path)
    gone.close()  # before sending anything
    r = cli_process.run([*CLI, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and server.proc.poll() is None
    with pytest.raises(FileNotFoundError):
        cli_process.run([*CLI, "--help"], cwd=tmp_path / "missing")


def test_another_environment_read_at_import_gets_its_own_server():
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": ""}
    assert cli_process._server_for(env) is not cli_process._server_for(dict(os.environ))
    assert cli_process._server_for(env) is cli_process._server_for(dict(env))
    r = cli_process.run([*CLI, "--help"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "simulate" in r.stdout


def test_any_other_command_line_is_a_real_process():
    proc = cli_process.Popen([sys.executable, "-c", "print(1)"], stdout=subprocess.PIPE)
    assert isinstance(proc, subprocess.Popen)
    proc.communicate()


def test_a_timeout_kills_the_child_and_raises(tmp_path):
    with pytest.raises(subprocess.TimeoutExpired):
        cli_process.run([*CLI, "simulate", "--duration", "600", "--engine", "python", "--out",
                         str(tmp_path / "o")], capture_output=True, timeout=0.5)  # fmt: skip
