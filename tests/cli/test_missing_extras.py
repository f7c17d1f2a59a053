"""A missing optional part ends in one line naming the command, the distribution pip knows
and the extra, before anything is written: simulate --rerun-save without rerun-sdk, run
without pyserial; importing the Gymnasium environments without gymnasium is an ImportError
that says which extra to install."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]

HIDE = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == {module!r}:
            raise ImportError("hidden by the test")
sys.meta_path.insert(0, Block())
"""
CLI = (
    HIDE
    + """
from biobalance.cli.main import main
sys.argv = ["biobalance", *{args!r}]
main()
"""
)


def hidden(module: str, code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", HIDE.format(module=module) + code],
        capture_output=True,
        text=True,
        timeout=300,
    )


def cli_without(module: str, *args: str) -> subprocess.CompletedProcess:
    code = CLI.format(module=module, args=list(args))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_simulate_rerun_save_without_rerun_writes_nothing(tmp_path):
    out = tmp_path / "run"
    r = cli_without("rerun", "simulate", "--duration", "0.05", "--out", str(out),
                    "--rerun-save", str(tmp_path / "a.rrd"))  # fmt: skip
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert "simulate --rerun-save needs rerun-sdk: pip install 'biobalance[viz]'" in line
    assert not out.exists() and not (tmp_path / "a.rrd").exists()


def test_run_without_pyserial_names_pyserial(tmp_path):
    r = cli_without("serial", "run", "--hardware", str(ROOT / "examples/hardware/maestro.toml"),
                    "--port", str(tmp_path / "no.tty"), "--duration", "0.1",
                    "--log", str(tmp_path / "log"))  # fmt: skip
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert "needs pyserial: pip install 'biobalance[hardware]'" in line, line


def test_the_environments_without_gymnasium_are_an_import_error():
    code = (
        "try:\n    import biobalance.envs\n"
        "except ImportError as exc:\n    print(type(exc).__name__, '|', exc)\n"
    )
    r = hidden("gymnasium", code)
    assert r.returncode == 0, r.stderr
    name, message = r.stdout.strip().split(" | ")
    assert name == "MissingExtraError"
    assert message == (
        "biobalance.envs (the Gymnasium environments) needs gymnasium: "
        "pip install 'biobalance[gym]'"
    )


def test_the_gymnasium_examples_say_what_to_install():
    for name in ("gym_policy_loop.py", "gym_vector_rollout.py"):
        path = str(ROOT / "examples" / name)
        code = f"import runpy; runpy.run_path({path!r}, run_name='__main__')"
        r = hidden("gymnasium", code)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        assert "pip install 'biobalance[gym]'" in r.stderr.strip().splitlines()[-1]
