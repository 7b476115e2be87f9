"""``hemosph animate RUN``: the command line of the animations of a store (the particles moving, coloured by a
stored field).

Contract
--------
* The rendering is :mod:`analysis.animation` (in the analysis layer, so that ``hemosph report`` embeds the same
  animation without importing the app); this module is its command line and re-exports
  :func:`~analysis.animation.animate` and :func:`~analysis.animation.short_gif` for the callers of
  ``hemosph.app.animate.animate``.
* ``hemosph animate RUN [--field F] [--out FILE.gif|.mp4] [--frames-dir DIR] [--t0 --t1 --every --max-frames
  --fps --width --dpi --vmin --vmax] [--short]``: default output ``RUN-FIELD.gif`` beside the run directory;
  ``--short`` writes the report's small GIF (:data:`analysis.animation.SHORT`: at most 60 frames, at most
  2 MB; the options given override it).  Exit 0 written, 2 refused (the message says why).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from analysis.animation import FRAME_FIELDS, SAMPLE_FIELDS, UNITS, animate, short_gif

__all__ = ["FRAME_FIELDS", "SAMPLE_FIELDS", "UNITS", "animate", "short_gif", "add_cli"]


def add_cli(subparsers) -> argparse.ArgumentParser:
    """``hemosph animate RUN [--field F] [--out FILE.gif|.mp4] [--frames-dir DIR] [--t0 --t1 --every --fps]``."""
    p = subparsers.add_parser("animate", help="render the particles of a store, moving (GIF, MP4, PNG frames)")
    p.add_argument("run", help="run directory (store)")
    p.add_argument("--field", default=None, choices=FRAME_FIELDS + SAMPLE_FIELDS, help="colour (default speed)")
    p.add_argument("--out", help="animation file, .gif or .mp4 (default: RUN-FIELD.gif)")
    p.add_argument("--frames-dir", help="also write the PNG frames into this folder")
    p.add_argument("--t0", type=float, help="first time, s (default: the first frame)")
    p.add_argument("--t1", type=float, help="last time, s (default: the last frame)")
    p.add_argument("--every", type=int, default=1, help="render every N-th frame")
    p.add_argument("--max-frames", type=int, help="at most N frames, evenly spread over the window")
    p.add_argument("--fps", type=float, help="frames per second (default 10; --short: 12)")
    p.add_argument("--width", type=float, help="figure width, inches (default 6.4; --short: 4)")
    p.add_argument("--dpi", type=int, help="pixels per inch (default 100; --short: 80)")
    p.add_argument("--short", action="store_true",
                   help="the small GIF hemosph report embeds: speed, at most 60 frames and 2 MB")
    p.add_argument("--vmin", type=float, help="colour scale minimum (default: 1st percentile)")
    p.add_argument("--vmax", type=float, help="colour scale maximum (default: 99th percentile)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_animate)
    return p


def _cmd_animate(a) -> int:
    run = Path(a.run)
    field = a.field or "speed"
    out = a.out if a.out is not None else f"{run.resolve()}-{field}.gif"
    given = {k: v for k, v in (("field", a.field), ("max_frames", a.max_frames), ("fps", a.fps),
                                ("width", a.width), ("dpi", a.dpi)) if v is not None}
    try:
        if a.short:
            if a.frames_dir is not None:
                raise ValueError("--short writes one small GIF: no --frames-dir")
            res = short_gif(run, out, t0=a.t0, t1=a.t1, every=a.every, vmin=a.vmin, vmax=a.vmax,
                            progress=not a.no_progress, **given)
        else:
            res = animate(run, out, t0=a.t0, t1=a.t1, every=a.every, vmin=a.vmin, vmax=a.vmax,
                          frames_dir=a.frames_dir, progress=not a.no_progress, **given)
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        print(f"hemosph animate: {e}", file=sys.stderr)
        return 2
    print(f"wrote {res['frames']} frames (t = {res['t0']:.4g}-{res['t1']:.4g} s) to {res['out']}"
          + (f" and {res['frames_dir']}" if res["frames_dir"] else "")
          + f" ({res['field']} from {res['vmin']:.4g} to {res['vmax']:.4g})")
    return 0
