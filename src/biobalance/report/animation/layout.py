"""The animation's figure: the side view of the robot next to its ankle-angle trace.

960 x 420 px (even, as yuv420p needs). Left, the robot at the frame's instant: the floor, the
feet's outlines, the links, the joints ankle blue, knee red, hip green as in the paper's
figures, the ground reaction arrows, the time stamp; or, rendered, MuJoCo's image under the
same joints, arrows and stamp. Right, the ankle angle [deg] over the whole run with a cursor at
the frame's time. What does not move is drawn once; each frame draws only the moving artists
over that background (blitting).

Which logged samples become frames: ``n = round((end - start) * fps / speed)`` frames at times
``start + k speed / fps``, each the nearest logged sample (:func:`frame_indices`), each
stamped with its time (:func:`stamp_format`).

The ground reaction arrows come from what a free-foot run logs about each foot's contact:
optional columns per foot ``<side>`` (a fixed-foot run has none) ``foot_<side>_normal_N``,
``foot_<side>_tangential_N``, ``foot_<side>_cop_x_m``, ``foot_<side>_contact``: the ground
reaction force on that foot (normal along +z, tangential along +x) and the world x of its
centre of pressure on the floor (z = 0). Each is drawn as an arrow at the centre of pressure,
body weight = :data:`WEIGHT_ARROW_M` long, when ``contact`` is non-zero (or has no column) and
the force is not zero (:func:`grf_arrows`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS
from biobalance.report.animation.kinematics import Pose
from biobalance.report.animation.run_folder import Run
from biobalance.report.figures import JOINT_COLOURS

__all__ = [
    "DPI",
    "FIGSIZE_IN",
    "WEIGHT_ARROW_M",
    "Scene",
    "View",
    "contact_sides",
    "fit_view",
    "frame_indices",
    "grf_arrows",
    "stamp_format",
]

DPI = 100
FIGSIZE_IN = (9.6, 4.2)  # 960 x 420 px at DPI


@dataclass(frozen=True)
class View:
    """The side view's window [m]: centre and size, in the x-z plane."""

    cx: float
    cz: float
    width: float
    height: float

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) [m], as matplotlib's ``extent``."""
        w, h = self.width / 2, self.height / 2
        return (self.cx - w, self.cx + w, self.cz - h, self.cz + h)


def fit_view(poses: Sequence[Pose], aspect: float) -> View:
    """The window that shows every pose and the floor with a margin.

    Parameters
    ----------
    poses : sequence of Pose
        The robot in every frame.
    aspect : float
        Width over height of the panel.

    Returns
    -------
    View
        Of that aspect, the margin 12 % of the larger span (at least 0.012 m) on each side.
    """
    pts = np.concatenate([np.vstack([p.chain(), *p.feet]) for p in poses])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[1] = min(lo[1], 0.0)  # the floor
    size = hi - lo
    margin = 0.12 * max(size.max(), 0.1)
    w, h = size[0] + 2 * margin, size[1] + 2 * margin
    if w / h < aspect:
        w = h * aspect
    else:
        h = w / aspect
    c = (lo + hi) / 2
    return View(float(c[0]), float(c[1]), float(w), float(h))


class Scene:
    """The figure of an animation, ready to draw frame ``k``.

    Parameters
    ----------
    run : Run
        The run folder.
    poses : sequence of Pose
        The robot in each frame.
    arrows : sequence of list
        Each frame's ground reaction arrows (:func:`grf_arrows`) [m].
    times : ndarray
        Each frame's time [s].
    step : float
        Time between frames [s] (``speed / fps``), which sets the stamp's decimals.
    rendered : bool
        Leave room for MuJoCo's image under the overlays (:attr:`render_size`), instead of
        drawing the feet and links.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
        The figure, on an Agg canvas (no pyplot: no global state, no display).
    view : View
        The side view's window.
    render_size : tuple of int
        (width, height) [px] of the side view panel, rounded to even numbers.
    """

    def __init__(
        self,
        run: Run,
        poses: Sequence[Pose],
        arrows: Sequence[list],
        times: np.ndarray,
        step: float,
        rendered: bool,
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure  # no pyplot: no global state, no display

        self._poses, self._arrows, self._times = poses, arrows, times
        fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
        FigureCanvasAgg(fig)
        self.fig = fig
        grid = fig.add_gridspec(
            1, 2, width_ratios=(1.0, 1.35), left=0.07, right=0.98, bottom=0.13, top=0.9, wspace=0.2
        )
        ax = fig.add_subplot(grid[0])
        axt = fig.add_subplot(grid[1])
        bbox = ax.get_position()  # the panel in pixels
        panel_w = bbox.width * fig.get_figwidth() * DPI
        panel_h = bbox.height * fig.get_figheight() * DPI
        self.view = view = fit_view(poses, panel_w / panel_h)
        self.render_size = (round(panel_w / 2) * 2, round(panel_h / 2) * 2)
        x0, x1, z0, z1 = view.extent

        ax.set_xlim(x0, x1)
        ax.set_ylim(z0, z1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.tick_params(labelsize=7)
        ax.set_title("side view (x forward, z up)", fontsize=9)
        self._image = None
        if rendered:
            width, height = self.render_size
            self._image = ax.imshow(
                np.zeros((height, width, 3), np.uint8),
                extent=view.extent,
                origin="upper",
                interpolation="bilinear",
                zorder=0,
            )
        image = self._image
        floor = ax.axhline(0.0, color="0.35", lw=1.2, zorder=1)
        self._feet = [
            ax.fill([], [], fc="0.75", ec="0.3", lw=0.8, zorder=2)[0] for _ in poses[0].feet
        ]
        for poly in self._feet:
            poly.set_visible(image is None)
        (self._links,) = ax.plot([], [], color="0.25", lw=3.0, solid_capstyle="round", zorder=3)
        self._links.set_visible(image is None)
        self._markers = {
            name: ax.plot([], [], "o", ms=7, color=JOINT_COLOURS[name], mec="k", zorder=4)[0]
            for name in JOINTS
        }
        self._quiver = None
        self._n_sides = n_sides = len(contact_sides(run.header))
        if n_sides:
            self._quiver = ax.quiver(
                *np.zeros((4, n_sides)),  # X, Y, U, V: each frame sets them
                angles="xy",
                scale_units="xy",
                scale=1.0,
                color="tab:orange",
                width=0.012,
                zorder=5,
            )
        self._stamp_fmt = stamp_format(step)
        self._stamp = ax.text(
            0.03,
            0.96,
            "",
            transform=ax.transAxes,
            va="top",
            fontsize=10,
            family="monospace",
            color="w" if image else "k",
            zorder=6,
        )

        t_all = run.t
        axt.plot(t_all, np.degrees(run.col("q_ankle")), color=JOINT_COLOURS["ankle"], lw=0.9)
        axt.set_xlim(t_all[0], t_all[-1] if t_all[-1] > t_all[0] else t_all[0] + 1)
        axt.set_xlabel("time [s]")
        axt.set_ylabel("ankle angle [deg]")
        axt.set_title(f"{run.path.name}: ankle", fontsize=9)
        axt.grid(alpha=0.3)
        self._cursor = axt.axvline(times[0], color="k", lw=1.0)

        self._moving = [
            *([image] if image is not None else []),
            floor,
            *self._feet,
            self._links,
            *self._markers.values(),
            *([self._quiver] if self._quiver is not None else []),
            self._stamp,
            self._cursor,
        ]
        for artist in self._moving:
            artist.set_animated(True)
        fig.canvas.draw()  # everything that does not move, once
        self._background = fig.canvas.copy_from_bbox(fig.bbox)

    def _update(self, k: int, image: np.ndarray | None) -> None:
        p = self._poses[k]
        if image is not None:
            self._image.set_data(image)
        for poly, outline in zip(self._feet, p.feet, strict=True):
            poly.set_xy(outline if len(outline) else np.zeros((1, 2)))
        chain = p.chain()
        self._links.set_data(chain[:, 0], chain[:, 1])
        for name, pt in zip(JOINTS, (p.ankle, p.knee, p.hip), strict=True):
            self._markers[name].set_data([pt[0]], [pt[1]])
        if self._quiver is not None:
            arr = np.zeros((self._n_sides, 4))
            arr[: len(self._arrows[k])] = np.array(self._arrows[k]).reshape(-1, 4)
            self._quiver.set_offsets(arr[:, :2])
            self._quiver.set_UVC(arr[:, 2], arr[:, 3])
        self._stamp.set_text(self._stamp_fmt.format(self._times[k]))
        self._cursor.set_xdata([self._times[k], self._times[k]])

    def draw(self, k: int, image: np.ndarray | None = None) -> None:
        """Draw frame ``k`` on the canvas: the background, then the moving artists.

        Parameters
        ----------
        k : int
            The frame.
        image : ndarray, optional
            ``(height, width, 3)`` uint8: MuJoCo's image of the frame (``rendered`` only).
        """
        self._update(k, image)
        canvas = self.fig.canvas
        canvas.restore_region(self._background)
        for artist in self._moving:
            if artist.get_visible():
                self.fig.draw_artist(artist)


WEIGHT_ARROW_M = 0.25  # length of an arrow carrying the robot's whole weight [m]


def contact_sides(header: Sequence[str]) -> list[str]:
    """The feet with ground reaction columns.

    Parameters
    ----------
    header : sequence of str
        The column names of a trajectory.csv.

    Returns
    -------
    list of str
        The ``<side>`` of each ``foot_<side>_normal_N`` that has a ``foot_<side>_cop_x_m``,
        in column order.
    """
    sides = []
    for c in header:
        if c.startswith("foot_") and c.endswith("_normal_N"):
            side = c[len("foot_") : -len("_normal_N")]
            if f"foot_{side}_cop_x_m" in header:
                sides.append(side)
    return sides


def grf_arrows(
    header: Sequence[str], row: np.ndarray, scale: float
) -> list[tuple[float, float, float, float]]:
    """The reaction force on each foot in contact, as an arrow at its centre of pressure.

    Parameters
    ----------
    header : sequence of str
        The column names of a trajectory.csv.
    row : ndarray
        One sample of it.
    scale : float
        Arrow length per force [m/N].

    Returns
    -------
    list of (x0, z0, dx, dz)
        [m], one per foot in contact with a finite, non-zero force; ``z0`` is the floor, 0.
    """
    out = []
    for side in contact_sides(header):

        def val(name: str, default: float | None = None, side=side) -> float | None:
            c = f"foot_{side}_{name}"
            return float(row[header.index(c)]) if c in header else default

        contact = val("contact", 1.0)
        fn, ft, cop = val("normal_N"), val("tangential_N", 0.0), val("cop_x_m")
        if not contact or not np.isfinite([fn, ft, cop]).all() or (fn == 0 and ft == 0):
            continue
        out.append((cop, 0.0, ft * scale, fn * scale))
    return out


def frame_indices(
    t: np.ndarray, fps: float, speed: float, start: float | None, end: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The frames of the span ``[start, end]`` of a run logged at times ``t``.

    Parameters
    ----------
    t : ndarray
        Sample times [s], increasing.
    fps : float
        Frames per second of the file.
    speed : float
        Playback speed (0.5: slow motion, 2: twice as fast).
    start, end : float, optional
        First and last time shown [s] (default: the run's start and end).

    Returns
    -------
    idx : ndarray of int64
        The sample shown in each frame: the one nearest the frame's time.
    times : ndarray
        Each frame's time [s]: ``round((end - start) * fps / speed)`` of them, at least one.

    Raises
    ------
    InputError
        A non-positive fps or speed, a start or end outside the run, end not after start.
    """
    if not (fps > 0 and math.isfinite(fps)):
        raise InputError(f"--fps {fps:g}: must be positive")
    if not (speed > 0 and math.isfinite(speed)):
        raise InputError(f"--speed {speed:g}: must be positive")
    t0, t1 = float(t[0]), float(t[-1])
    s = t0 if start is None else float(start)
    e = t1 if end is None else float(end)
    eps = 1e-9 * max(1.0, abs(t1))
    if not (t0 - eps <= s <= t1 + eps):
        raise InputError(f"--start {s:g}: outside the run's time span [{t0:g}, {t1:g}] s")
    if not (t0 - eps <= e <= t1 + eps):
        raise InputError(f"--end {e:g}: outside the run's time span [{t0:g}, {t1:g}] s")
    if e <= s:
        raise InputError(f"--end {e:g} must be after --start {s:g}")
    n = max(1, round((e - s) * fps / speed))
    times = s + np.arange(n) * (speed / fps)
    idx = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    idx = np.where(np.abs(t[idx - 1] - times) <= np.abs(t[idx] - times), idx - 1, idx)
    if len(t) == 1:
        idx = np.zeros(n, dtype=np.int64)
    return idx.astype(np.int64), times


def stamp_format(step: float) -> str:
    """The format of each frame's time stamp.

    Parameters
    ----------
    step : float
        Time between frames [s].

    Returns
    -------
    str
        A ``str.format`` pattern with enough decimals to tell consecutive frames apart, at
        least two, e.g. ``"t = {:.2f} s"``.
    """
    decimals = max(2, math.ceil(-math.log10(step) + 1e-9)) if step > 0 else 3
    return f"t = {{:.{decimals}f}} s"
