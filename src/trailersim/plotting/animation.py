"""Animations of runs: the bodies and wheels moving, their trails and swept envelope building up.

One panel per vehicle (the paper's experiment: passive and active side by side), each with the
reference path of P, the envelope swept so far by the tractor and the trailer bodies, the trails
of P and K, the bodies and wheels (:func:`trailersim.geometry.vehicle_outlines`), the time and
the hitch angle φ − θ, and below it the hitch angle against time with a cursor. A train draws
every cart, the trail of every K_i and every hitch angle (the stamp: the largest).

Written as an MP4 (H.264 through the ffmpeg that the ``imageio-ffmpeg`` package ships) and a GIF
made from it by the same ffmpeg. Speed: one figure, the static parts drawn once; every frame
restores that background, adds the bodies' footprints to it (so the envelope accumulates at
constant cost), draws the moving artists and hands the raw pixels straight to ffmpeg
(docs/report.md gives the measured time). matplotlib is imported inside the functions.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["Track", "track", "tracks_from_results", "animate", "render", "render_frame",
           "render_array", "ANIMATION_FILES"]

#: File names written into a run folder.
ANIMATION_FILES = ("animation.mp4", "animation.gif")

_DPI = 80
_PANEL_PX = (448, 496)  # width, height of one panel [px]: multiples of 16 (H.264 macroblocks)
_GIF_FPS = 5
#: Around the footprints added at a frame, the lines are drawn again within this margin [m]
#: (longer than a sample's step, so a segment crossing a footprint's edge is redrawn whole).
_REDRAW_MARGIN = 0.02
#: Colours of the envelope swept by each body.
_ENVELOPE = {"tractor": "#f7c9c4", "trailer": "#c9d6ea"}
_GIF_PANEL_WIDTH = 280


@dataclasses.dataclass(frozen=True)
class Track:
    """What one panel shows: a vehicle's motion sampled in time.

    Attributes
    ----------
    name : str
        The panel's title (the vehicle, e.g. "active").
    t : ndarray, shape (N,)
        Time [s].
    q : ndarray, shape (N, 3 + n)
        ``[x1, y1, φ, θ1 … θn]`` [m, m, rad, rad…] (n carts; ``[x1, y1, φ, θ]`` for one),
        headings continuous.
    ref : ndarray, shape (N, 2)
        The reference point of P ``[xr, yr]`` [m].
    d : float or tuple of float
        Hitch length P → K [m], or one per cart (``model.hitch_lengths``).
    geometry : VehicleGeometry or tuple of VehicleGeometry
        The outlines, for every cart or one per cart (:class:`~trailersim.geometry.VehicleLayout`).
    steered_trailer : bool
        The vehicle's hitch is driven (``model.steered_trailer``); unsteered ones are drawn
        first (on the left: the comparison reads passive → active).
    site : Site or None
        The walls, racks and keep-out zones of the run, drawn under everything.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    ref: np.ndarray
    d: float
    geometry: object
    steered_trailer: bool = True
    site: object = None

    @property
    def layout(self):
        """The bodies and their outlines (:class:`~trailersim.geometry.VehicleLayout`)."""
        from trailersim.geometry import VehicleLayout

        return VehicleLayout.of(self.d, self.geometry)

    @property
    def n_trailers(self) -> int:
        """The number of carts."""
        return self.q.shape[1] - 3


def track(name, scenario, t, q, ref) -> Track:
    """A track of ``scenario``'s vehicle: its hitch lengths and every cart's outlines."""
    from trailersim.geometry import VehicleLayout

    layout = VehicleLayout.for_scenario(scenario)
    return Track(name, t, q[:, :3 + layout.n_trailers], ref, layout.hitch_lengths,
                 layout.geometries, bool(scenario.model.steered_trailer), scenario.site)


def tracks_from_results(results, every: int = 10) -> list[Track]:
    """Tracks of :class:`~trailersim.SimulationResult` s: one result, or ``{name: result}``
    (every ``every``-th plant step, as the CSV files hold)."""
    if not isinstance(results, dict):
        results = {results.vehicle: results}
    tracks = [track(name, r.scenario, r.t[::every], r.q[::every], r.q_ref[::every, :2])
              for name, r in results.items()]
    return sorted(tracks, key=lambda tr: tr.steered_trailer)  # stable: given order otherwise


def _frame_times(tracks, fps: float) -> np.ndarray:
    end = max(float(tr.t[-1]) for tr in tracks)
    return np.arange(int(np.floor(end * fps + 1e-9)) + 1) / fps


def _limits(tracks):
    pts = []
    for tr in tracks:
        k = max(1, tr.t.size // 400)
        for corners in tr.layout.place(tr.q[::k]).values():
            pts.append(corners.reshape(-1, 2))
        pts.append(tr.ref)
        bounds = tr.site.bounds() if tr.site is not None else None
        if bounds is not None:
            pts.append(np.reshape(bounds, (2, 2)))
    pts = np.concatenate(pts)
    lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    pad = 0.06 * max(hi - lo) + 0.05
    return lo - pad, hi + pad


def _fill(lo, hi, box, width: float, height: float):
    """Limits around ``lo``–``hi`` with the aspect of the axes ``box`` (figure fraction) of a
    ``width`` × ``height`` px figure, so that equal scales fill the axes."""
    ratio = (box.width * width) / (box.height * height)
    (cx, cy), (dx, dy) = (lo + hi) / 2, hi - lo
    if dx < dy * ratio:
        dx = dy * ratio
    else:
        dy = dx / ratio
    return cx - dx / 2, cx + dx / 2, cy - dy / 2, cy + dy / 2


class _Scene:
    """The figure and its artists; :meth:`frame` draws one time and returns the RGBA pixels."""

    def __init__(self, tracks: list[Track]) -> None:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PolyCollection
        from matplotlib.colors import to_rgba
        from matplotlib.figure import Figure

        self.tracks = tracks
        n = len(tracks)
        w, h = _PANEL_PX[0] * n, _PANEL_PX[1]
        self.size = (w, h)
        fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI)
        self.canvas = FigureCanvasAgg(fig)
        grid = fig.add_gridspec(2, n, height_ratios=(4.2, 1.0), left=0.09 / n * 1.3,
                                right=1 - 0.02, bottom=0.08, top=0.91, wspace=0.25, hspace=0.25)
        lo, hi = _limits(tracks)
        self.panels = []
        with matplotlib.rc_context({"font.size": 8}):
            for i, tr in enumerate(tracks):
                ax = fig.add_subplot(grid[0, i])
                x0, x1, y0, y1 = _fill(lo, hi, ax.get_position(), w, h)
                ax.set_xlim(x0, x1)
                ax.set_ylim(y0, y1)
                ax.set_aspect("equal", adjustable="box")
                ax.grid(True, alpha=0.25)
                ax.set_xlabel("x [m]", labelpad=1)
                if i == 0:
                    ax.set_ylabel("y [m]", labelpad=1)
                hx = fig.add_subplot(grid[1, i])
                layout = tr.layout
                n_carts = layout.n_trailers
                hitch = np.degrees(tr.q[:, 2:2 + n_carts] - tr.q[:, 3:3 + n_carts])
                greys = np.linspace(0.55, 0.8, n_carts) if n_carts > 1 else [0.55]
                for j in range(n_carts):
                    hx.plot(tr.t, hitch[:, j], color=str(greys[j]), lw=0.8)
                hx.set_xlim(0, max(float(tr.t[-1]), 1e-3))
                span = np.nanmax(np.abs(hitch)) if hitch.size else 1.0
                hx.set_ylim(-1.15 * span - 1, 1.15 * span + 1)
                hx.set_xlabel("t [s]", labelpad=1)
                hx.set_ylabel("φ − θ [°]" if n_carts == 1 else "hitches [°]", labelpad=1)
                hx.grid(True, alpha=0.25)
                if tr.site is not None:
                    from trailersim.plotting.figures import plot_site

                    plot_site(ax, tr.site)  # static, under everything
                    ax.set_xlim(x0, x1)
                    ax.set_ylim(y0, y1)
                env = PolyCollection([], animated=True, lw=0, zorder=1)
                ax.add_collection(env)
                ref, = ax.plot(tr.ref[:, 0], tr.ref[:, 1], color="tab:blue", ls="-.",
                               lw=0.9, label="reference path of P")  # in the background
                trail_p, = ax.plot([], [], color="tab:red", lw=0.9, animated=True,
                                   label="tractor P")
                trails_k = [ax.plot([], [], color="k", lw=0.9, animated=True,
                                    label=("trailer K" if n_carts == 1 else
                                           f"carts K1 … K{n_carts}") if j == 0 else None)[0]
                            for j in range(n_carts)]
                link, = ax.plot([], [], color="0.3", lw=1.2, animated=True)
                names = list(layout.local_outlines())
                colors = [to_rgba("0.15") if "wheel" in n else
                          to_rgba("tab:red" if n == "tractor" else "tab:blue", 0.75)
                          for n in names]
                bodies = PolyCollection([np.zeros((4, 2))] * len(names), animated=True,
                                        facecolors=colors, edgecolors="k", lw=0.5, zorder=4)
                ax.add_collection(bodies)
                # above the axes (never under the envelope): static labels, animated numbers
                ax.text(0.0, 1.075, f"{tr.name} articulation" if tr.name in (
                    "active", "passive") else tr.name, transform=ax.transAxes, ha="left",
                    va="bottom", fontsize=9, fontweight="bold")
                for x, label in ((0.07, "t ="), (0.50, "φ − θ =" if n_carts == 1 else
                                                 "largest hitch =")):
                    ax.text(x, 1.015, label, transform=ax.transAxes, ha="right", va="bottom")
                stamp = [ax.text(x, 1.015, "", transform=ax.transAxes, ha="left",
                                 va="bottom", animated=True) for x in (0.085, 0.515)]
                cursor, = hx.plot([], [], "o", color="tab:red", ms=4, animated=True)
                ax.legend(handles=[ref, trail_p, trails_k[0]], loc="lower right", fontsize=7,
                          framealpha=0.85)
                frames = layout.frames(tr.q)
                self.panels.append({"ax": ax, "hx": hx, "env": env, "ref": ref,
                                    "trail_p": trail_p, "trails_k": trails_k, "link": link,
                                    "bodies": bodies, "names": names, "stamp": stamp,
                                    "cursor": cursor, "hitch": hitch, "layout": layout,
                                    "k": [frames[b][0] for b in layout.bodies[1:]]})
        self.fig = fig
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        self.last_t = None

    def _state(self, tr: Track, t: float):
        q = np.array([np.interp(t, tr.t, tr.q[:, j]) for j in range(tr.q.shape[1])])
        return q, t <= tr.t[-1] + 1e-9

    def frame(self, t: float) -> memoryview:
        """Draw time ``t`` [s] (times must not decrease between calls); the RGBA pixels.

        The background accumulates: the bodies' footprints since the previous frame, then —
        within the box those footprints cover — the reference path and the trails again, so
        that they stay on top of the envelope. Only the bodies, the link and the texts are
        drawn afresh on every frame.
        """
        canvas = self.canvas
        canvas.restore_region(self.background)
        prev = self.last_t if self.last_t is not None else t
        states = []
        for tr, pan in zip(self.tracks, self.panels):
            ax, layout = pan["ax"], pan["layout"]
            sel = (tr.t > prev) & (tr.t <= t) if self.last_t is not None else tr.t <= t
            times = np.concatenate([tr.t[sel], [min(t, tr.t[-1])]])
            qs = np.column_stack([np.interp(times, tr.t, tr.q[:, j])
                                  for j in range(tr.q.shape[1])])
            outl = layout.place(qs, layout.bodies)
            env = pan["env"]
            env.set_verts([c for b in layout.bodies for c in outl[b]])
            env.set_facecolor([_ENVELOPE["tractor" if b == "tractor" else "trailer"]
                               for b in layout.bodies for _ in times])
            ax.draw_artist(env)
            corners = np.concatenate([outl[b].reshape(-1, 2) for b in layout.bodies])
            lo, hi = corners.min(axis=0) - _REDRAW_MARGIN, corners.max(axis=0) + _REDRAW_MARGIN
            q, running = self._state(tr, t)
            frames = layout.frames(q)
            k_now = [frames[b][0] for b in layout.bodies[1:]]
            upto = int(np.searchsorted(tr.t, t, side="right"))
            lines = [(pan["ref"], tr.ref), (pan["trail_p"], np.vstack([tr.q[:upto, :2], q[:2]]))]
            lines += [(line, np.vstack([k[:upto], kn]))
                      for line, k, kn in zip(pan["trails_k"], pan["k"], k_now)]
            for line, xy in lines:
                inside = np.all((xy >= lo) & (xy <= hi), axis=1)
                idx = np.flatnonzero(inside)
                if idx.size:
                    part = np.where(inside[idx[0]: idx[-1] + 1, None],
                                    xy[idx[0]: idx[-1] + 1], np.nan)
                    line.set_data(part[:, 0], part[:, 1])
                    ax.draw_artist(line)
            states.append((q, running, k_now))
        self.background = canvas.copy_from_bbox(self.fig.bbox)
        self.last_t = t
        for tr, pan, (q, running, k_now) in zip(self.tracks, self.panels, states):
            ax, layout = pan["ax"], pan["layout"]
            chain = np.vstack([q[:2], *k_now])
            pan["link"].set_data(chain[:, 0], chain[:, 1])
            ax.draw_artist(pan["link"])
            outl = layout.place(q)
            pan["bodies"].set_verts([outl[n] for n in pan["names"]])
            ax.draw_artist(pan["bodies"])
            n = layout.n_trailers
            hitch = np.degrees(q[2:2 + n] - q[3:3 + n])
            worst = int(np.argmax(np.abs(hitch)))
            pan["stamp"][0].set_text(f"{t:.1f} s" + ("" if running else " (ended)"))
            pan["stamp"][1].set_text(f"{hitch[0]:+.1f}°" if n == 1 else
                                     f"{hitch[worst]:+.1f}° (hitch {worst + 1})")
            for text in pan["stamp"]:
                ax.draw_artist(text)
            pan["cursor"].set_data([min(t, tr.t[-1])] * n, hitch)
            pan["hx"].draw_artist(pan["cursor"])
        return canvas.buffer_rgba()


def render_frame(tracks, t: float, path=None) -> bytes:
    """One frame at time ``t`` [s] as PNG bytes (written atomically to ``path`` if given); the
    envelope is the one swept up to ``t``."""
    import io

    from matplotlib.image import imsave

    scene = _Scene(list(tracks))
    rgba = np.asarray(scene.frame(float(t)))
    buf = io.BytesIO()
    imsave(buf, rgba, format="png")
    if path is not None:
        from trailersim._atomic import atomic_write_bytes

        atomic_write_bytes(path, buf.getvalue())
    return buf.getvalue()


def render_array(scenario, t, q, ref, t_now: float, name: str = "") -> np.ndarray:
    """One frame of a run in progress as an RGB array (H, W, 3) of uint8: what a Gymnasium
    environment's ``render()`` returns (:mod:`trailersim.gym`).

    Parameters
    ----------
    scenario : Scenario
        Gives the hitch length, the outlines and the site.
    t : ndarray, shape (N,)
        Times recorded so far [s].
    q : ndarray, shape (N, n_q)
        Configurations ``[x1, y1, φ, θ1 …]`` at ``t``.
    ref : ndarray, shape (M, 2)
        The whole reference path of P [m] (it sets the view, so the frames of an episode share
        their axes).
    t_now : float
        The time shown [s].
    """
    tr = track(name or scenario.vehicle_name, scenario, np.asarray(t, dtype=float),
               np.asarray(q, dtype=float), np.asarray(ref, dtype=float))
    scene = _Scene([tr])
    return np.asarray(scene.frame(min(float(t_now), float(tr.t[-1]))))[..., :3].copy()


def _temp(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes 0600; give the usual permissions
    return Path(tmp)


@contextlib.contextmanager
def _interrupt_between_frames(on_signal=None):
    """Ctrl-C while a frame is drawn takes effect once the frame is done (``check()`` raises the
    KeyboardInterrupt): matplotlib's drawing code turns an interrupt raised inside it into an
    unrelated error ("Invalid bounding box"). ``on_signal()`` is called when it comes (to end a
    child process the code waits for). Only in the main thread (signals are delivered there);
    elsewhere ``check`` does nothing."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield lambda: None
        return
    pending: list[int] = []

    def check() -> None:
        if pending:
            pending.clear()
            raise KeyboardInterrupt

    def handler(signum, frame) -> None:
        pending.append(signum)
        if on_signal is not None:
            on_signal()

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield check
    finally:
        signal.signal(signal.SIGINT, previous)
    check()  # one that came after the last frame's check


def render(tracks, mp4, gif=None, fps: float = 10.0) -> list[Path]:
    """Render ``tracks`` to the MP4 file ``mp4`` (and the GIF ``gif``), atomically.

    Parameters
    ----------
    tracks : list of Track
    mp4, gif : path
        Output files; each is written to a temporary file in its folder and renamed.
    fps : float
        Frames per second of animation = of simulated time (real-time playback).

    Returns
    -------
    list of Path
        The files written.
    """
    import imageio_ffmpeg

    tracks = list(tracks)
    mp4 = Path(mp4)
    scene = _Scene(tracks)
    tmp = _temp(mp4)
    written = []
    try:
        writer = imageio_ffmpeg.write_frames(
            str(tmp), scene.size, pix_fmt_in="rgba", fps=fps, codec="libx264", quality=6,
            macro_block_size=16, ffmpeg_log_level="error",
            output_params=["-preset", "veryfast", "-movflags", "+faststart"])
        writer.send(None)
        try:
            with _interrupt_between_frames() as check:
                for t in _frame_times(tracks, fps):
                    frame = scene.frame(float(t))
                    check()
                    writer.send(frame)
        except BaseException:  # Ctrl-C or a failure: the writer's own complaint (no frame
            with contextlib.suppress(Exception):  # written yet) must not replace it
                writer.close()
            raise
        writer.close()
        if gif is None:
            os.replace(tmp, mp4)
            return [mp4]
        gif = Path(gif)
        gtmp = _temp(gif)
        try:
            width = _GIF_PANEL_WIDTH * len(tracks)
            _run_interruptibly(
                [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(tmp),
                 # flat colours: a 64-colour palette of the frames' differences, no
                 # dithering (half the time of lanczos + dithering, a smaller file)
                 "-vf", f"fps={min(fps, _GIF_FPS):g},scale={width}:-1:flags=bilinear,"
                        "split[a][b];[a]palettegen=max_colors=64:stats_mode=diff[p];"
                        "[b][p]paletteuse=dither=none",
                 "-f", "gif", str(gtmp)])
            # both complete: both in place (a Ctrl-C between the two renames waits for the
            # second, so the MP4 and the GIF are never of two different renderings)
            with _interrupt_between_frames():
                os.replace(tmp, mp4)
                os.replace(gtmp, gif)
            written += [mp4, gif]
        finally:
            with contextlib.suppress(FileNotFoundError):
                gtmp.unlink()
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return written


def _run_interruptibly(cmd: list[str]) -> None:
    """Run ``cmd`` to its end (``subprocess.CalledProcessError`` when it fails); Ctrl-C ends it
    and raises KeyboardInterrupt once it has ended — not the error of a process that a Ctrl-C
    to the whole group stopped."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        with _interrupt_between_frames(on_signal=proc.kill):
            _, err = proc.communicate()
    finally:
        if proc.poll() is None:  # (an error of this process's own)
            proc.kill()
            proc.wait()
    if proc.returncode:
        raise subprocess.CalledProcessError(proc.returncode, cmd, stderr=err)


def animate(source, out=None, fps: float = 10.0, gif: bool = True) -> list[Path]:
    """Animate a run: its tracks (one panel each, side by side), a
    :class:`~trailersim.SimulationResult`, or ``{name: result}``.

    An output folder is read by the caller:
    ``animate(tracks_from_folder(folder), folder / ANIMATION_FILES[0])``
    (:func:`trailersim.output.read.tracks_from_folder`).

    Parameters
    ----------
    source : list of Track, SimulationResult or dict of str to SimulationResult
    out : path
        The MP4 file (the GIF is written beside it, ``.gif``); required.
    fps : float
        Frames per second (each frame advances 1/fps s of simulated time).
    gif : bool
        Also write the GIF.

    Returns
    -------
    list of Path
        The MP4 (and GIF) written.

    Examples
    --------
    >>> import pathlib, shutil, tempfile
    >>> import trailersim as ts
    >>> res = ts.simulate(ts.Scenario.paper(duration=1.0))
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> [p.name for p in animate(res, folder / "run.mp4")]
    ['run.mp4', 'run.gif']
    >>> shutil.rmtree(folder)
    """
    if isinstance(source, (str, os.PathLike)):
        raise TypeError(f"animate({str(source)!r}): give tracks or results; read a folder with "
                        "trailersim.output.read.tracks_from_folder")
    if out is None:
        raise ValueError("out is required: give the MP4 file name")
    if isinstance(source, (list, tuple)) and all(isinstance(tr, Track) for tr in source):
        tracks = list(source)
    else:
        tracks = tracks_from_results(source)
    out = Path(out)
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps = {fps!r} is invalid: give a finite number > 0, e.g. 10")
    mp4 = out.with_suffix(".mp4")
    return render(tracks, mp4, mp4.with_suffix(".gif") if gif else None, fps=fps)
