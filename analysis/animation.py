"""Animations of a store: the particles moving, coloured by a stored field (GIF, MP4, PNG frames).

Contract
--------
* :func:`animate` reads the store (read only, never the solver) and renders one picture per stored frame in
  a time window ``[t0, t1]`` (every ``every``-th frame, then at most ``max_frames`` of them, evenly spread)
  with matplotlib's object API (a :class:`matplotlib.figure.Figure` on the Agg canvas: no pyplot, the
  interactive backend is neither needed nor changed): the fluid particles as dots coloured by ``field`` on one
  fixed colour scale over the whole animation (``vmin`` / ``vmax``, default the 1st and 99th percentiles of
  the field over up to 8 of the rendered frames), the walls (the store's outline for a scene whose walls
  stand still; each frame's wall particles for a scene with ``motion``, whose walls move), the time in the
  title.  It writes a GIF (Pillow, which matplotlib brings), an MP4 (needs an ffmpeg: the ``video`` extra,
  ``pip install 'hemosph[video]'``, provides one), and/or the PNG frames into a folder.  Frames are rendered
  one at a time: memory does not grow with the store beyond the GIF's palette frames.
* Fields: ``speed`` (|u|), ``u``, ``v``, ``rho``, ``p`` from the frames (every fluid particle); ``age``, ``tau``,
  ``omega``, ``sacc``, ``dose`` and ``cohort`` (tracked or not) from the tracked samples nearest to each frame's
  time (tracked particles only: a store that tracked nothing is refused with the key to set).
* :func:`short_gif` is the small GIF that ``hemosph report`` embeds (:data:`SHORT`: speed, at most 60 frames,
  a 4-inch figure at 72 dpi, 64 colours) and ``hemosph animate --short`` writes: when the GIF comes out above
  ``max_bytes`` (default 2 MB) it is rendered again with half the frames, down to 2.
* Bad input (unknown field, empty window, no frames, no samples for a sample field) raises ValueError naming
  what to change.  Nothing read from the store leaves its run directory; the outputs go where the caller says.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

__all__ = ["FRAME_FIELDS", "SAMPLE_FIELDS", "UNITS", "SHORT", "animate", "short_gif"]

FRAME_FIELDS = ("speed", "u", "v", "rho", "p")
SAMPLE_FIELDS = ("age", "tau", "omega", "sacc", "dose", "cohort")
UNITS = {"speed": "m/s", "u": "m/s", "v": "m/s", "rho": "kg/m^3", "p": "Pa", "age": "s", "tau": "Pa",
         "omega": "1/s", "sacc": "Pa s", "dose": "", "cohort": ""}
#: the report's animation: colour by speed, at most 60 frames, small (4 in at 72 dpi, a 64-colour palette: the
#: beating LV's last cycle, 40 frames, comes to about 1.6 MB), 12 frames a second
SHORT = {"field": "speed", "max_frames": 60, "width": 4.0, "dpi": 72, "fps": 12.0, "colors": 64}
_MAX_BYTES = 2_000_000


def _frame_values(store, step: int, t: float, field: str, sample_times: np.ndarray | None):
    """x, y and the field's values of the fluid particles of one frame (tracked ones for sample fields)."""
    snap = store.frame(step, columns=["id", "kind", "x", "y", "u", "v", "rho", "p"])
    snap = snap[snap["kind"].astype(str) == "fluid"]
    if field in FRAME_FIELDS:
        vals = np.hypot(snap["u"], snap["v"]) if field == "speed" else snap[field]
        return snap["x"].to_numpy(), snap["y"].to_numpy(), np.asarray(vals, dtype=np.float64)
    ts = float(sample_times[np.argmin(np.abs(sample_times - t))])
    if field == "cohort":
        df = store.samples(columns=["id", "x", "y"], filters=[("t", "==", ts)])
        tracked = np.isin(snap["id"].to_numpy(), df["id"].to_numpy())
        return snap["x"].to_numpy(), snap["y"].to_numpy(), tracked.astype(np.float64)
    df = store.samples(columns=["x", "y", field], filters=[("t", "==", ts)])
    return df["x"].to_numpy(), df["y"].to_numpy(), df[field].to_numpy(np.float64)


def _spacing(store, frame, bounds) -> float:
    """The particle spacing, m: the scene's numerics.dx, else from the fluid particles' count over the view."""
    try:
        dx = float(store.scene().get("numerics", {}).get("dx", 0.0))
    except Exception:
        dx = 0.0
    if dx > 0:
        return dx
    n = max(1, int((frame["kind"].astype(str) == "fluid").sum()))
    return math.sqrt(max((bounds[1] - bounds[0]) * (bounds[3] - bounds[2]), 1e-30) / n)


def _moving_walls(store) -> bool:
    try:
        return str(store.scene().get("motion", {}).get("law", "none")) != "none"
    except Exception:  # an unreadable scene.toml: draw the outline if there is one
        return False


def _select(frames, t0, t1, every: int, max_frames: int | None):
    lo = frames["t"].min() if t0 is None else t0
    hi = frames["t"].max() if t1 is None else t1
    tol = 1e-9 * max(1.0, abs(hi))
    sel = frames[(frames["t"] >= lo - tol) & (frames["t"] <= hi + tol)].iloc[::every]
    if sel.empty:
        raise ValueError(f"no frames in [{lo:g}, {hi:g}] s; the store's frames span "
                         f"[{frames['t'].min():g}, {frames['t'].max():g}] s")
    if max_frames is not None and len(sel) > max_frames:
        sel = sel.iloc[np.unique(np.linspace(0, len(sel) - 1, max_frames).round().astype(int))]
    return sel


def animate(run, out: str | Path | None = None, *, field: str = "speed", t0: float | None = None,
            t1: float | None = None, every: int = 1, max_frames: int | None = None, fps: float = 10.0,
            vmin: float | None = None, vmax: float | None = None, frames_dir: str | Path | None = None,
            dpi: int = 100, width: float = 6.4, colors: int = 255, progress: bool = True) -> dict:
    """Render the store at ``run`` (a run directory or a Store; see the module docstring); returns what was
    written: ``{"frames": n, "out": path or None, "frames_dir": path or None, "vmin": .., "vmax": .., "t0": ..,
    "t1": .., "field": .., "walls": "outline" | "particles" | None}`` (t0, t1: the first and last rendered frame's
    time; walls: what was drawn as the walls)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    from hemosph.io.store import Store, open_store

    if field not in FRAME_FIELDS + SAMPLE_FIELDS:
        raise ValueError(f"unknown field {field!r}; known: {', '.join(FRAME_FIELDS + SAMPLE_FIELDS)}")
    if every < 1:
        raise ValueError("every must be >= 1")
    if not 2 <= colors <= 256:
        raise ValueError(f"colors must be 2-256, got {colors}")
    if max_frames is not None and max_frames < 1:
        raise ValueError("max_frames must be >= 1")
    if out is None and frames_dir is None:
        raise ValueError("nothing to write: give an output file (.gif or .mp4) and/or a frames folder")
    if out is not None and Path(out).suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"the animation file must end in .gif or .mp4, got {out}")
    store = run if isinstance(run, Store) else open_store(run)
    frames = store.frames()
    if frames.empty:
        raise ValueError(f"store {store.path} has no frames to animate (output.frame_interval)")
    sel = _select(frames, t0, t1, every, max_frames)
    sample_times = None
    if field in SAMPLE_FIELDS:
        sample_times = (np.unique(store.samples(columns=["t"])["t"].to_numpy()) if store.part_paths("samples")
                        else np.zeros(0))
        if sample_times.size == 0:
            raise ValueError(f"store {store.path} tracked no particles, so it has no {field!r}: run it with "
                             "tracking.select set (e.g. --set tracking.select=all)")
    writer = _ffmpeg_writer(fps) if out is not None and Path(out).suffix.lower() == ".mp4" else None
    probe = sel.iloc[np.unique(np.linspace(0, len(sel) - 1, min(len(sel), 8)).astype(int))]
    if vmin is None or vmax is None:  # one colour scale for the whole animation
        vals = np.concatenate([_frame_values(store, int(s), float(t), field, sample_times)[2]
                               for s, t in zip(probe["step"], probe["t"])])
        vals = vals[np.isfinite(vals)]
        lo_v, hi_v = (np.percentile(vals, [1, 99]) if vals.size else (0.0, 1.0))
        vmin = float(lo_v) if vmin is None else vmin
        vmax = float(hi_v) if vmax is None or hi_v <= vmin else vmax
        if vmax <= vmin:
            vmax = vmin + 1.0
    moving = _moving_walls(store)
    outline = None
    if not moving:
        try:
            outline = store.outline()
        except Exception:  # an outline is decoration: animate without one
            outline = None
    # the view: the fluid and wall particles of the probed frames (moving walls move; not the open
    # boundaries' buffers)
    xy = [d[d["kind"].astype(str).isin(("fluid", "wall"))] for d in
          (store.frame(int(s), columns=["id", "kind", "x", "y"]) for s in probe["step"])]
    bounds = (min(float(d["x"].min()) for d in xy), max(float(d["x"].max()) for d in xy),
              min(float(d["y"].min()) for d in xy), max(float(d["y"].max()) for d in xy))
    span = max(bounds[1] - bounds[0], bounds[3] - bounds[2])
    aspect = max(0.3, min(2.0, (bounds[3] - bounds[2]) / max(bounds[1] - bounds[0], 1e-12)))
    tall = aspect > 1.2  # a tall scene (the LV) gets its colour bar below, a wide one beside
    fig = Figure(figsize=(width, width * aspect * (0.85 if tall else 0.8) + (0.9 if tall else 0.5)), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    title_size = 10 if width >= 5 else 8
    label = field + (f" [{UNITS[field]}]" if UNITS[field] else "")

    def view():
        ax.set_xlim(bounds[0] - 0.02 * span, bounds[1] + 0.02 * span)
        ax.set_ylim(bounds[2] - 0.02 * span, bounds[3] + 0.02 * span)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{store.path.name}: {label}, t = {float(sel['t'].iloc[0]):.3f} s", fontsize=title_size)

    view()
    fig.colorbar(ScalarMappable(norm=Normalize(vmin, vmax), cmap="viridis"), ax=ax, label=label, shrink=0.8,
                 orientation="horizontal" if tall else "vertical", fraction=0.04 if tall else 0.05,
                 pad=0.08 if tall else 0.03)
    fig.tight_layout()
    fig.canvas.draw()
    # the dots: discs of about 0.9 particle spacings (marker area in points^2)
    px_per_m = ax.get_window_extent().width / (ax.get_xlim()[1] - ax.get_xlim()[0])
    dot = max(0.3, (0.9 * _spacing(store, xy[0], bounds) * px_per_m * 72.0 / dpi) ** 2)
    fdir = Path(frames_dir) if frames_dir is not None else None
    if fdir is not None:
        fdir.mkdir(parents=True, exist_ok=True)
    images = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(sel), unit="frame", desc="animate", file=sys.stderr)
    if writer is not None:
        writer.setup(fig, str(out), dpi=dpi)
    n = 0
    for step, t in zip(sel["step"], sel["t"]):
        x, y, c = _frame_values(store, int(step), float(t), field, sample_times)
        ax.clear()
        view()
        ax.set_title(f"{store.path.name}: {label}, t = {t:.3f} s", fontsize=title_size)
        ax.scatter(x, y, c=c, s=dot, cmap="viridis", vmin=vmin, vmax=vmax, linewidths=0)
        if outline is not None:
            ring = np.vstack([outline, outline[:1]])
            ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=0.8)
        elif moving:
            w = store.frame(int(step), columns=["id", "kind", "x", "y"])
            w = w[w["kind"].astype(str) == "wall"]
            ax.scatter(w["x"], w["y"], s=dot, color="0.6", linewidths=0)
        if fdir is not None:
            fig.savefig(fdir / f"frame-{n:05d}.png")
        if writer is not None:
            writer.grab_frame()
        elif out is not None:
            images.append(_to_image(fig, colors))
        n += 1
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    if writer is not None:
        writer.finish()
    elif out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return {"frames": n, "out": Path(out) if out is not None else None, "frames_dir": fdir, "vmin": vmin,
            "vmax": vmax, "t0": float(sel["t"].iloc[0]), "t1": float(sel["t"].iloc[-1]), "field": field,
            "walls": "outline" if outline is not None else "particles" if moving else None}


def short_gif(run, out: str | Path, *, t0: float | None = None, t1: float | None = None,
              max_bytes: int = _MAX_BYTES, progress: bool = False, **settings) -> dict:
    """The small GIF of ``[t0, t1]`` (:data:`SHORT`, overridden by ``settings``): rendered again with half the
    frames while the file is above ``max_bytes``, down to 2 frames.  Returns :func:`animate`'s dict with
    ``bytes`` added."""
    if Path(out).suffix.lower() != ".gif":
        raise ValueError(f"short_gif writes a .gif, got {out}")
    kw = {**SHORT, **settings}
    while True:
        res = animate(run, out, t0=t0, t1=t1, progress=progress, **kw)
        res["bytes"] = Path(out).stat().st_size
        if res["bytes"] <= max_bytes or res["frames"] <= 2:
            return res
        kw["max_frames"] = max(2, res["frames"] // 2)


def _to_image(fig, colors: int = 255):
    """The figure as a palette image (GIF frames: about 1/4 of the RGB memory)."""
    from PIL import Image

    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return Image.fromarray(rgba[..., :3]).convert("P", palette=Image.ADAPTIVE, colors=colors)


def _ffmpeg_writer(fps: float):
    import matplotlib
    from matplotlib.animation import FFMpegWriter

    try:
        import imageio_ffmpeg

        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    except ImportError:
        pass
    if not FFMpegWriter.isAvailable():
        raise RuntimeError("an MP4 needs ffmpeg: pip install 'hemosph[video]' (or write a .gif)")
    return FFMpegWriter(fps=fps)
