"""Start-up: how long `hemosph` commands take before they do their work, first and second time.

    python benchmarks/startup.py [--scene cavity] [--set numerics.dx=0.05 ...]

* Commands that run no solver (``hemosph --help``, ``keys``, ``scenes``, ``show SCENE``, ``store info RUN``):
  wall time of the whole command (target: under 2 s).
* ``hemosph run``: a one-step run (``--t-end 1e-9``), twice, with one fresh numba cache directory: the first
  run compiles the engine, the second finds in the cache what numba could cache.  A one-step run's wall time
  is the time until the first step is done (start-up, set-up, compilation, one step, the store); both runs'
  times are reported and their ratio.

Rows go to benchmarks/results/startup.csv with the command line.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import commit, cpu_name, write_history

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "startup.csv"
FIELDS = ["date", "commit", "cpu", "command", "what", "wall_s"]
HEMOSPH = [sys.executable, "-m", "hemosph.app.cli"]


def timed(args: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if r.returncode:
        raise RuntimeError(f"{' '.join(args)} failed:\n{r.stderr[-2000:]}")
    return wall


def run_once(scene: str, sets: list[str], out: Path, env: dict) -> float:
    """Wall time of a one-step ``hemosph run`` of ``scene``."""
    shutil.rmtree(out, ignore_errors=True)
    args = [*HEMOSPH, "run", scene, *sum((["--set", s] for s in sets), []), "--t-end", "1e-9", "--out", str(out),
            "--no-progress"]
    return timed(args, env)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="cavity")
    ap.add_argument("--set", action="append", default=None, dest="sets")
    a = ap.parse_args(argv)
    sets = a.sets if a.sets is not None else ["numerics.dx=0.05", "fluid.nu=0.01"]
    command = "python benchmarks/startup.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
            "command": command}
    rows = []
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(d) / "numba-cache")}
        run_dir = Path(d) / "run"
        first = run_once(a.scene, sets, run_dir, env)
        second = run_once(a.scene, sets, run_dir, env)
        for what, wall in (("one-step run, first (cold cache)", first), ("one-step run, second (warm cache)", second)):
            rows.append({**base, "what": what, "wall_s": round(wall, 3)})
        for what, args in (("--help", ["--help"]), ("keys", ["keys"]), ("scenes", ["scenes"]),
                           ("show", ["show", a.scene]), ("store info", ["store", "info", str(run_dir)])):
            rows.append({**base, "what": what, "wall_s": round(timed([*HEMOSPH, *args], env), 3)})
    write_history(OUT, FIELDS, rows)
    for r in rows:
        print(f"{r['what']}: {r['wall_s']} s")
    print(f"first / second one-step run: {first / second:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
