"""``hemosph animate RUN``: the particles of a store, moving, coloured by a stored field.

Contract
--------
* :func:`animate` renders one picture per stored frame in a time window (every ``every``-th frame) with
  matplotlib's Agg backend (headless): the fluid particles as dots coloured by ``field`` on one fixed colour
  scale over the whole animation (``vmin`` / ``vmax``, default the 1st and 99th percentiles of the field over the
  rendered frames), the store's outline, the time in the title.  It writes a GIF (Pillow, which matplotlib
  brings), an MP4 (needs an ffmpeg: the ``video`` extra, ``pip install 'hemosph[video]'``, provides one), and/or
  the PNG frames into a folder.  Frames are rendered one at a time: memory does not grow with the store.
* Fields: ``speed`` (|u|), ``u``, ``v``, ``rho``, ``p`` from the frames (every fluid particle); ``age``, ``tau``,
  ``omega``, ``sacc``, ``dose`` and ``cohort`` (tracked or not) from the tracked samples nearest to each frame's
  time (tracked particles only: a store that tracked nothing is refused with the key to set).
* Nothing read from the store leaves its run directory; the outputs go where the caller says.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

FRAME_FIELDS = ("speed", "u", "v", "rho", "p")
SAMPLE_FIELDS = ("age", "tau", "omega", "sacc", "dose", "cohort")
UNITS = {"speed": "m/s", "u": "m/s", "v": "m/s", "rho": "kg/m^3", "p": "Pa", "age": "s", "tau": "Pa",
         "omega": "1/s", "sacc": "Pa s", "dose": "", "cohort": ""}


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


def animate(run, out: str | Path | None = None, *, field: str = "speed", t0: float | None = None,
            t1: float | None = None, every: int = 1, fps: float = 10.0, vmin: float | None = None,
            vmax: float | None = None, frames_dir: str | Path | None = None, dpi: int = 100,
            progress: bool = True) -> dict:
    """Render the store at ``run`` (see the module docstring); returns what was written:
    ``{"frames": n, "out": path or None, "frames_dir": path or None, "vmin": .., "vmax": ..}``."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from hemosph.io.store import open_store

    if field not in FRAME_FIELDS + SAMPLE_FIELDS:
        raise ValueError(f"unknown field {field!r}; known: {', '.join(FRAME_FIELDS + SAMPLE_FIELDS)}")
    if every < 1:
        raise ValueError("every must be >= 1")
    if out is None and frames_dir is None:
        raise ValueError("nothing to write: give an output file (.gif or .mp4) and/or a frames folder")
    if out is not None and Path(out).suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"the animation file must end in .gif or .mp4, got {out}")
    store = open_store(run)
    frames = store.frames()
    if frames.empty:
        raise ValueError(f"store {store.path} has no frames to animate (output.frame_interval)")
    lo = frames["t"].min() if t0 is None else t0
    hi = frames["t"].max() if t1 is None else t1
    sel = frames[(frames["t"] >= lo - 1e-12) & (frames["t"] <= hi + 1e-12)].iloc[::every]
    if sel.empty:
        raise ValueError(f"no frames in [{lo:g}, {hi:g}] s; the store's frames span "
                         f"[{frames['t'].min():g}, {frames['t'].max():g}] s")
    sample_times = None
    if field in SAMPLE_FIELDS:
        sample_times = (np.unique(store.samples(columns=["t"])["t"].to_numpy()) if store.part_paths("samples")
                        else np.zeros(0))
        if sample_times.size == 0:
            raise ValueError(f"store {store.path} tracked no particles, so it has no {field!r}: run it with "
                             "tracking.select set (e.g. --set tracking.select=all)")
    writer = None
    if out is not None and Path(out).suffix.lower() == ".mp4":
        writer = _ffmpeg_writer(fps)
    if vmin is None or vmax is None:  # one colour scale for the whole animation
        probe = sel.iloc[np.linspace(0, len(sel) - 1, min(len(sel), 8)).astype(int)]
        vals = np.concatenate([_frame_values(store, int(s), float(t), field, sample_times)[2]
                               for s, t in zip(probe["step"], probe["t"])])
        vals = vals[np.isfinite(vals)]
        lo_v, hi_v = (np.percentile(vals, [1, 99]) if vals.size else (0.0, 1.0))
        vmin = float(lo_v) if vmin is None else vmin
        vmax = float(hi_v) if vmax is None or hi_v <= vmin else vmax
        if vmax <= vmin:
            vmax = vmin + 1.0
    outline = None
    try:
        outline = store.outline()
    except Exception:  # an outline is decoration: animate without one
        outline = None
    x0 = store.frame(int(sel["step"].iloc[0]), columns=["id", "x", "y"])
    bounds = (float(x0["x"].min()), float(x0["x"].max()), float(x0["y"].min()), float(x0["y"].max()))
    span = max(bounds[1] - bounds[0], bounds[3] - bounds[2])
    fig = Figure(figsize=(6.4, 6.4 * max(0.3, min(2.0, (bounds[3] - bounds[2]) / max(bounds[1] - bounds[0],
                                                                                       1e-12)))), dpi=dpi)
    ax = fig.add_subplot()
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
        sc = ax.scatter(x, y, c=c, s=max(1.0, 4000.0 / max(len(x), 1)), cmap="viridis", vmin=vmin, vmax=vmax,
                        linewidths=0)
        if outline is not None:
            ring = np.vstack([outline, outline[:1]])
            ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=0.8)
        ax.set_xlim(bounds[0] - 0.02 * span, bounds[1] + 0.02 * span)
        ax.set_ylim(bounds[2] - 0.02 * span, bounds[3] + 0.02 * span)
        ax.set_aspect("equal")
        ax.set_title(f"{store.path.name}: {field}" + (f" [{UNITS[field]}]" if UNITS[field] else "") +
                     f", t = {t:.4f} s")
        if n == 0:
            fig.colorbar(sc, ax=ax, shrink=0.8)
        if fdir is not None:
            fig.savefig(fdir / f"frame-{n:05d}.png")
        if writer is not None:
            writer.grab_frame()
        elif out is not None:
            images.append(_to_image(fig))
        n += 1
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    if writer is not None:
        writer.finish()
    elif out is not None:
        images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return {"frames": n, "out": Path(out) if out is not None else None, "frames_dir": fdir, "vmin": vmin,
            "vmax": vmax}


def _to_image(fig):
    """The figure as a palette image (GIF frames: about 1/4 of the RGB memory)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return Image.fromarray(rgba[..., :3]).convert("P", palette=Image.ADAPTIVE, colors=255)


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


def add_cli(subparsers) -> argparse.ArgumentParser:
    """``hemosph animate RUN [--field F] [--out FILE.gif|.mp4] [--frames-dir DIR] [--t0 --t1 --every --fps]``."""
    p = subparsers.add_parser("animate", help="render the particles of a store, moving (GIF, MP4, PNG frames)")
    p.add_argument("run", help="run directory (store)")
    p.add_argument("--field", default="speed", choices=FRAME_FIELDS + SAMPLE_FIELDS, help="colour (default speed)")
    p.add_argument("--out", help="animation file, .gif or .mp4 (default: RUN-FIELD.gif)")
    p.add_argument("--frames-dir", help="also write the PNG frames into this folder")
    p.add_argument("--t0", type=float, help="first time, s (default: the first frame)")
    p.add_argument("--t1", type=float, help="last time, s (default: the last frame)")
    p.add_argument("--every", type=int, default=1, help="render every N-th frame")
    p.add_argument("--fps", type=float, default=10.0)
    p.add_argument("--vmin", type=float, help="colour scale minimum (default: 1st percentile)")
    p.add_argument("--vmax", type=float, help="colour scale maximum (default: 99th percentile)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_animate)
    return p


def _cmd_animate(a) -> int:
    run = Path(a.run)
    out = a.out if a.out is not None else f"{run.resolve()}-{a.field}.gif"
    try:
        res = animate(run, out, field=a.field, t0=a.t0, t1=a.t1, every=a.every, fps=a.fps, vmin=a.vmin,
                      vmax=a.vmax, frames_dir=a.frames_dir, progress=not a.no_progress)
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        print(f"hemosph animate: {e}", file=sys.stderr)
        return 2
    print(f"wrote {res['frames']} frames to {res['out']}" + (f" and {res['frames_dir']}" if res["frames_dir"] else "")
          + f" ({a.field} from {res['vmin']:.4g} to {res['vmax']:.4g})")
    return 0
