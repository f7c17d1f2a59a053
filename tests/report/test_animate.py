"""``biobalance animate``: the drawn robot against closed-form kinematics, the GIF it writes,
bad input through the command line, the offscreen renderer where an OpenGL backend exists.

The expected joint positions are built here from the robot file's body offsets (read with
MuJoCo) and plane trigonometry, not from biobalance.report.animation, so a wrong chain fails.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image

from biobalance.config.errors import InputError
from biobalance.config.robot import default_robot_path
from biobalance.report import animation as anim
from biobalance.report.animation import kinematics, layout, opengl, run_folder, video
from biobalance.trajectory import COLUMNS

# The command as cli.main runs it: register() on a Typer app, InputError -> one line, exit 2.
WRAPPER = """
import sys
import typer
from rich.console import Console
from biobalance.cli.show import register
from biobalance.config.errors import InputError

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
register(app)

@app.command("noop", hidden=True)
def _noop() -> None: ...

try:
    app()
except InputError as exc:
    Console(stderr=True).print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
    sys.exit(2)
"""


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", WRAPPER, "animate", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def write_run(folder: Path, t: np.ndarray, q: np.ndarray, extra: dict | None = None) -> Path:
    """A run folder as run_files writes it: COLUMNS (+ extra columns), summary.json."""
    folder.mkdir(parents=True, exist_ok=True)
    log = np.zeros((len(t), len(COLUMNS)))
    log[:, COLUMNS.index("t")] = t
    for i, joint in enumerate(("ankle", "knee", "hip")):
        log[:, COLUMNS.index(f"q_{joint}")] = q[:, i]
    header = list(COLUMNS)
    if extra:
        header += list(extra)
        log = np.column_stack([log, *extra.values()])
    np.savetxt(
        folder / "trajectory.csv", log, delimiter=",", fmt="%.12g", header=",".join(header),
        comments="",
    )  # fmt: skip
    summary = {"outcome": "sway", "robot": {"path": str(default_robot_path())}, "params": {}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


@pytest.fixture
def swaying(tmp_path) -> Path:
    """2 s at 1 kHz, all three joints swinging by tens of degrees."""
    t = np.arange(2001) * 1e-3
    q = np.column_stack([0.3 * np.sin(np.pi * t), -0.4 * np.sin(np.pi * t), 0.5 * t / 2])
    return write_run(tmp_path / "run", t, q)


def body_offsets(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """(x, z) of each body's origin in its parent's frame, from the compiled MJCF."""
    out = {}
    for name in ("feet", "shanks", "thighs", "trunk"):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        assert np.allclose(model.body_quat[b], (1, 0, 0, 0))  # no rotated frames
        out[name] = model.body_pos[b][[0, 2]].copy()
    return out


def rot(angle: float, v: np.ndarray) -> np.ndarray:
    """Turn the (x, z) vector v about +y by angle: positive tips +z towards +x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def closed_form(off: dict, q, foot=None) -> dict[str, np.ndarray]:
    """Joint anchors and the top of the trunk; foot = (x, z, pitch) of the foot body."""
    feet, pitch = (off["feet"], 0.0) if foot is None else (np.array(foot[:2]), foot[2])
    a, k, h = q
    ankle = feet + rot(pitch, off["shanks"])
    knee = ankle + rot(pitch + a, off["thighs"])
    hip = knee + rot(pitch + a + k, off["trunk"])
    top = hip + rot(pitch + a + k + h, np.array([0.0, 0.30]))
    return {"ankle": ankle, "knee": knee, "hip": hip, "top": top}


def test_default_robot_numbers_are_the_documented_ones(robot):
    off = body_offsets(robot.model)
    np.testing.assert_allclose(off["feet"], (0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(off["shanks"], (0.0, 0.05), atol=1e-12)  # ankle height
    np.testing.assert_allclose(off["thighs"], (0.0, 0.24), atol=1e-12)  # shank length
    np.testing.assert_allclose(off["trunk"], (0.0, 0.24), atol=1e-12)  # thigh length


@pytest.mark.parametrize("row", [700, 1900])
def test_drawn_chain_is_the_closed_form_planar_chain(robot, swaying, row):
    run = run_folder.load_run(swaying)
    q = run.q[row]
    assert np.abs(q).max() > 0.1  # a posture where a wrong sign or order shows
    pose = kinematics.Kinematics(run.robot).pose(q)
    want = closed_form(body_offsets(robot.model), tuple(q))
    for name in ("ankle", "knee", "hip", "top"):
        np.testing.assert_allclose(getattr(pose, name), want[name], rtol=0, atol=1e-9)
    np.testing.assert_allclose(pose.foot, (0.0, 0.0), atol=1e-12)
    # the feet: the two foot boxes, 0.18 m long, from the heel 0.05 m behind the ankle
    assert len(pose.feet) == 2
    for outline in pose.feet:
        np.testing.assert_allclose(outline.min(axis=0), (-0.05, 0.0), atol=1e-9)
        np.testing.assert_allclose(outline.max(axis=0), (0.13, 0.04), atol=1e-9)


def test_foot_pose_columns_place_the_whole_robot(robot):
    kin = kinematics.Kinematics(robot)
    q, foot = (0.2, -0.3, 0.25), (0.07, 0.015, -0.12)
    pose = kin.pose(q, foot)
    want = closed_form(body_offsets(robot.model), q, foot)
    np.testing.assert_allclose(pose.foot, foot[:2], atol=1e-9)
    for name in ("ankle", "knee", "hip", "top"):
        np.testing.assert_allclose(getattr(pose, name), want[name], rtol=0, atol=1e-9)
    # the next posture without a foot pose is back at the origin (the model was restored)
    np.testing.assert_allclose(
        kin.pose(q).ankle, closed_form(body_offsets(robot.model), q)["ankle"]
    )


def test_ground_reaction_arrows_at_the_centre_of_pressure():
    header = ["t", "foot_right_normal_N", "foot_right_tangential_N", "foot_right_cop_x_m",
              "foot_right_contact", "foot_left_normal_N", "foot_left_cop_x_m"]  # fmt: skip
    row = np.array([0.0, 10.0, -2.0, 0.03, 1.0, 4.0, -0.01])
    assert layout.contact_sides(header) == ["right", "left"]
    arrows = layout.grf_arrows(header, row, scale=0.01)
    assert arrows == [(0.03, 0.0, -0.02, 0.1), (-0.01, 0.0, 0.0, 0.04)]
    row[4] = 0.0  # right foot off the floor: no arrow
    assert layout.grf_arrows(header, row, scale=0.01) == [(-0.01, 0.0, 0.0, 0.04)]


def test_frames_are_span_times_fps_over_speed_from_the_nearest_samples():
    t = np.arange(4001) * 1e-3
    idx, times = layout.frame_indices(t, fps=30, speed=1.0, start=None, end=None)
    assert len(idx) == 120
    np.testing.assert_allclose(t[idx], np.round(times, 3), atol=1e-12)
    idx, times = layout.frame_indices(t, fps=30, speed=2.0, start=1.0, end=3.0)
    assert len(idx) == 30 and times[0] == 1.0 and times[1] == pytest.approx(1.0 + 2 / 30)
    with pytest.raises(InputError, match="--end"):
        layout.frame_indices(t, 30, 1.0, start=2.0, end=1.0)
    with pytest.raises(InputError, match="--speed"):
        layout.frame_indices(t, 30, 0.0, None, None)


def test_gif_is_written_with_the_expected_frames(swaying, tmp_path):
    out = tmp_path / "anim" / "run.gif"
    r = cli(str(swaying), "--out", str(out), "--fps", "10", "--speed", "0.5", "--end", "1.2")
    assert r.returncode == 0, r.stderr
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 24  # 1.2 s * 10 fps / 0.5
        assert im.size == (960, 420)
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(23)
        last = np.asarray(im.convert("RGB"), dtype=int)
    assert np.abs(first - last).sum() > 0  # the robot and the cursor moved
    assert sorted(p.name for p in out.parent.iterdir()) == ["run.gif"]  # no temp file left


def test_failure_midway_leaves_no_file(swaying, tmp_path, monkeypatch):
    out = tmp_path / "run.gif"
    real = video.movie_writer

    def failing(suffix, fps):
        w = real(suffix, fps)
        grab = w.grab_frame
        calls = []

        def grab_frame(**kw):
            calls.append(1)
            if len(calls) == 3:
                raise RuntimeError("disk full")
            grab(**kw)

        w.grab_frame = grab_frame
        return w

    monkeypatch.setattr(video, "movie_writer", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        anim.animate(swaying, out, fps=10, end=1.0)
    assert list(tmp_path.glob("*.gif")) == [] and list(tmp_path.glob(".run*")) == []


def _malformed(tmp_path: Path, swaying: Path) -> Path:
    (swaying / "trajectory.csv").write_text("time,ankle\n0,0\n")
    return swaying


def _robot_gone(tmp_path: Path, swaying: Path) -> Path:
    xml = tmp_path / "my_robot.xml"
    shutil.copy(default_robot_path(), xml)
    summary = json.loads((swaying / "summary.json").read_text())
    summary["robot"]["path"] = str(xml)
    (swaying / "summary.json").write_text(json.dumps(summary))
    xml.unlink()
    return swaying


@pytest.mark.parametrize(
    ("make_run", "out_name", "needle"),
    [
        (lambda tmp, run: tmp / "no_such_run", "a.gif", "no_such_run: no such run folder"),
        (lambda tmp, run: run, "a.avi", "a.avi: unsupported animation format"),
        (_malformed, "a.gif", "trajectory.csv: malformed header"),
        (_robot_gone, "a.gif", "my_robot.xml: robot file named in"),
    ],
    ids=["missing-dir", "bad-extension", "malformed-header", "robot-gone"],
)
def test_bad_input_exits_2_with_one_line(tmp_path, swaying, make_run, out_name, needle):
    run_dir = make_run(tmp_path, swaying)
    out = tmp_path / "out" / out_name
    r = cli(str(run_dir), "--out", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    assert not out.exists()


def test_mp4_without_ffmpeg_says_how_to_get_one(swaying, tmp_path, monkeypatch):
    monkeypatch.setattr(video.shutil, "which", lambda name: None)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    with pytest.raises(InputError, match="pip install imageio-ffmpeg"):
        anim.animate(swaying, tmp_path / "a.mp4")
    assert not (tmp_path / "a.mp4").exists()


def _have_ffmpeg() -> bool:
    try:
        video.ffmpeg_path()
    except InputError:
        return False
    return True


@pytest.mark.skipif(not _have_ffmpeg(), reason="no ffmpeg (system or imageio-ffmpeg) here")
def test_mp4_is_written(swaying, tmp_path):
    out = tmp_path / "run.mp4"
    result = anim.animate(swaying, out, fps=10, end=1.0)
    assert result.frames == 10
    assert out.read_bytes()[4:8] == b"ftyp"


def test_render_without_backend_is_a_clear_input_error(swaying, tmp_path, monkeypatch):
    monkeypatch.setattr(opengl, "probe_backend", lambda backend: False)
    with pytest.raises(InputError) as exc:
        anim.animate(swaying, tmp_path / "a.gif", render=True)
    msg = str(exc.value)
    assert "no OpenGL backend (EGL or OSMesa)" in msg and "leave out --render" in msg
    assert "\n" not in msg and not (tmp_path / "a.gif").exists()


def _backend() -> str | None:
    return opengl.opengl_backend()


@pytest.mark.skipif(
    _backend() is None,
    reason="no OpenGL backend for MuJoCo's offscreen renderer here (MUJOCO_GL=egl and "
    "MUJOCO_GL=osmesa both fail); the default line drawing is tested above",
)
def test_render_draws_the_robot_with_mujoco(swaying, tmp_path):
    out = tmp_path / "rendered.gif"
    result = anim.animate(swaying, out, fps=5, end=1.0, render=True)
    assert result.rendered in opengl.BACKENDS and result.frames == 5
    with Image.open(out) as im:
        assert im.n_frames == 5
        im.seek(2)
        rgb = np.asarray(im.convert("RGB"), dtype=int)
    panel = rgb[80:340, 80:380]  # inside the side view
    blue = (panel[..., 2] > panel[..., 0] + 60) & (panel[..., 2] > 120)  # the shank capsules
    red = (panel[..., 0] > panel[..., 2] + 60) & (panel[..., 0] > 120)  # the thigh capsules
    assert blue.sum() > 200 and red.sum() > 200
