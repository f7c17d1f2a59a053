"""Rerun beyond this machine's screen: --rerun-connect to a viewer elsewhere (a headless
``rerun --save`` server stands in for it), a served web viewer, ``run --rerun`` streaming the
log while it is written, and ``view`` on a machine without a display failing at once."""

from __future__ import annotations

import os
import resource
import socket
import subprocess
import sys
import threading
import time
import urllib.request
import warnings
from pathlib import Path

import cli_process
import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from biobalance.config.errors import InputError  # noqa: E402
from biobalance.report.rerun.follow import follow  # noqa: E402
from biobalance.report.rerun.viewer import Viewer, connect_url  # noqa: E402

CLI = [sys.executable, "-m", "biobalance.cli"]
MAESTRO = Path(__file__).parents[2] / "examples" / "hardware" / "maestro.toml"
HEADLESS = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
HEADLESS["RERUN_ANALYTICS"] = "false"


def run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return cli_process.run(
        [*CLI, *args], capture_output=True, text=True, timeout=timeout, env=HEADLESS
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def entities(path: Path) -> dict[str, int]:
    """Each temporal entity's number of rows in an .rrd file."""
    with warnings.catch_warnings():  # the server's file has no footer; streaming reads it
        warnings.simplefilter("ignore")
        store = RrdReader(path).stream().collect()
    rows: dict[str, int] = {}
    for chunk in store.stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.fixture
def remote_viewer(tmp_path):
    """A Rerun server listening on a free port and saving what it receives (a viewer on
    another machine, as far as the sender can tell); yields its URL and the file."""
    port = free_port()
    rrd = tmp_path / "received.rrd"
    rerun_bin = Path(sys.executable).parent / "rerun"
    proc = subprocess.Popen(
        [str(rerun_bin), "--port", str(port), "--save", str(rrd)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=HEADLESS,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.1)
    else:
        proc.kill()
        pytest.fail("the rerun server did not start")
    yield f"rerun+http://127.0.0.1:{port}/proxy", rrd, proc
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=30)


def _received(rrd: Path, proc: subprocess.Popen) -> dict[str, int]:
    proc.terminate()  # the server writes out what it received
    proc.wait(timeout=30)
    return entities(rrd)


def test_connect_url_takes_what_a_user_types():
    assert connect_url("rerun+http://lab-pc:9876/proxy") == "rerun+http://lab-pc:9876/proxy"
    assert connect_url("lab-pc:9877") == "rerun+http://lab-pc:9877/proxy"
    assert connect_url("lab-pc") == "rerun+http://lab-pc:9876/proxy"
    assert connect_url("9877") == "rerun+http://127.0.0.1:9877/proxy"
    for bad in ("http://lab-pc:9876", "lab-pc:port", "lab pc:1", "rerun+http://x:1/other"):
        with pytest.raises(InputError, match="not a Rerun URL"):
            connect_url(bad)


def test_view_without_a_display_says_save_in_one_line_at_once(tmp_path):
    sim = run("simulate", "--duration", "0.05", "--out", str(tmp_path / "run"))
    assert sim.returncode == 0, sim.stderr
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    r = run("view", str(tmp_path / "run"))
    took = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--save" in lines[0] and "display" in lines[0], r.stderr
    # the interpreter's start and the command line's imports only: no viewer, no rerun-sdk
    assert cpu < 2.0 and took < 10, (cpu, took)


def test_simulate_rerun_without_a_display_writes_nothing(tmp_path):
    r = run("simulate", "--duration", "0.05", "--out", str(tmp_path / "run"), "--rerun")
    assert r.returncode == 2 and "--rerun-save" in r.stderr
    assert not (tmp_path / "run").exists()


def test_a_viewer_elsewhere_that_does_not_answer_is_refused_before_the_run(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens there once closed
    out = tmp_path / "run"
    r = run("simulate", "--duration", "0.05", "--out", str(out), "--rerun-connect", str(port))
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert "no Rerun viewer answers" in line and f"127.0.0.1:{port}" in line
    assert not out.exists()


def test_simulate_sends_the_run_to_a_viewer_elsewhere(tmp_path, remote_viewer):
    url, rrd, proc = remote_viewer
    r = run("simulate", "--duration", "0.2", "--out", str(tmp_path / "run"), "--rerun-connect", url)
    assert r.returncode == 0, r.stderr
    got = _received(rrd, proc)
    assert got.get("/angles/measured/ankle") == 201  # every sample, t = 0 .. 0.2 s
    assert any(e.startswith("/robot") for e in got)


def test_view_connect_sends_a_run_folder(tmp_path, remote_viewer):
    url, rrd, proc = remote_viewer
    sim = run("simulate", "--duration", "0.1", "--out", str(tmp_path / "run"))
    assert sim.returncode == 0, sim.stderr
    port = url.rsplit(":", 1)[1].split("/")[0]
    r = run("view", str(tmp_path / "run"), "--connect", port)  # a bare port: this machine
    assert r.returncode == 0, r.stderr
    assert "sent" in r.stdout
    assert _received(rrd, proc).get("/angles/measured/ankle") == 101


def test_run_streams_its_log_while_it_runs(tmp_path, remote_viewer):
    url, rrd, proc = remote_viewer
    r = run(
        "run",
        "--hardware",
        str(MAESTRO),
        "--dry-run",
        "--duration",
        "0.5",
        "--log",
        str(tmp_path / "hw"),
        "--rerun-connect",
        url,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    logged = np.loadtxt(tmp_path / "hw" / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    got = _received(rrd, proc)
    assert got.get("/angles/measured/ankle") == logged.shape[0] > 100


def test_follow_sends_blocks_while_the_log_grows(tmp_path):
    """The follower reads complete lines as they are appended: blocks arrive before the
    writer has finished, a half-written line waits for its end, and nothing is lost."""
    path = tmp_path / "trajectory.csv"
    done = threading.Event()
    sent: list[tuple[float, np.ndarray]] = []

    class Recorder:
        def send(self, rows):
            sent.append((time.monotonic(), rows))

    def write():
        with open(path, "w") as f:
            f.write("t,q_ankle\n")
            f.flush()
            for k in range(30):
                f.write(f"{k * 0.01:.2f},{k}")  # a row written in two parts
                f.flush()
                time.sleep(0.005)
                f.write("\n")
                f.flush()
                time.sleep(0.02)
        done.set()

    writer = threading.Thread(target=write)
    writer.start()
    follow(path, lambda cols: Recorder(), done.is_set, poll_s=0.02)
    writer.join()
    finished = time.monotonic()
    rows = np.vstack([r for _, r in sent])
    np.testing.assert_array_equal(rows[:, 1], np.arange(30))
    assert len(sent) > 3 and sent[0][0] < finished - 0.3  # live: early blocks, not one at the end


def test_follow_ignores_an_older_log_and_a_run_that_never_logged(tmp_path):
    path = tmp_path / "trajectory.csv"
    path.write_text("t,q_ankle\n0,1\n")
    old = time.time_ns() + 10**9  # the file predates the run
    assert follow(path, lambda cols: pytest.fail("opened"), lambda: True, after_ns=old) is None


def test_a_served_web_viewer_answers_browsers(tmp_path):
    from biobalance import load_params, load_robot, simulate
    from biobalance.report.rerun import record_run

    p = load_params().with_updates({"simulation.duration_s": 0.05})
    robot = load_robot()
    traj = simulate(p, robot)
    viewer = Viewer(serve_web=True, bind="127.0.0.1", grpc_port=free_port(), web_port=free_port())
    pages = []

    def hold(url: str) -> None:
        assert f":{viewer.web_port}/" in url and f":{viewer.grpc_port}/proxy" in url
        with urllib.request.urlopen(f"http://127.0.0.1:{viewer.web_port}/", timeout=30) as r:
            pages.append((r.status, r.read(2000)))

    record_run(traj, p, robot, viewer=viewer, hold=hold)
    assert pages and pages[0][0] == 200 and b"<html" in pages[0][1].lower()
    with socket.socket() as s:  # the port is taken: refused in one line
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = Viewer(serve_web=True, bind="127.0.0.1", grpc_port=s.getsockname()[1])
        with pytest.raises(InputError, match="in use"):
            record_run(traj, p, robot, viewer=taken)


def _transforms(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """An entity's times [s] and quaternions (x, y, z, w) in a recording."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        store = RrdReader(path).stream().collect()
    t, quat = [], []
    for chunk in store.stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        t += [v.total_seconds() for v in batch.column(names.index("time")).to_pylist()]
        (qname,) = [n for n in names if n.endswith("quaternion")]
        quat += [v[0] for v in batch.column(names.index(qname)).to_pylist()]
    order = np.argsort(t)
    return np.array(t)[order], np.array(quat, dtype=float)[order]


def test_view_robot_file_draws_the_mjcf_with_rerun_s_loader(tmp_path):
    pytest.importorskip("rerun.mjcf")
    sim = run("simulate", "--duration", "0.1", "--ic-ankle", "0.05", "--out", str(tmp_path / "r"))
    assert sim.returncode == 0, sim.stderr
    rrd = tmp_path / "r.rrd"
    r = run("view", str(tmp_path / "r"), "--save", str(rrd), "--robot-file")
    assert r.returncode == 0, r.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths = {c.entity_path for c in RrdReader(rrd).stream().collect().stream()}
    # the file's own geoms, as Rerun's loader names them, and no drawing of biobalance's
    assert any(p.endswith("visual_geometries/shanks/shank_left") for p in paths), paths
    assert "/robot/shanks" not in paths
    t, quat = _transforms(rrd, "/robot/joints/ankle")
    logged = np.loadtxt(tmp_path / "r" / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(t) == logged.shape[0]
    # a hinge about +y by q: quaternion (0, sin q/2, 0, cos q/2)
    angle = 2 * np.arctan2(quat[:, 1], quat[:, 3])
    np.testing.assert_allclose(angle, logged[:, 1], atol=1e-6)


def test_view_robot_file_keeps_the_default_drawing_where_the_feet_move(tmp_path):
    sim = run("simulate", "--duration", "0.05", "--feet", "contact", "--out", str(tmp_path / "c"))
    assert sim.returncode == 0, sim.stderr
    rrd = tmp_path / "c.rrd"
    r = run("view", str(tmp_path / "c"), "--save", str(rrd), "--robot-file")
    assert r.returncode == 0, r.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths = {c.entity_path for c in RrdReader(rrd).stream().collect().stream()}
    assert "/robot/shanks" in paths and "/robot/joints/ankle" not in paths
