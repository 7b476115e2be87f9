"""Start-up: how long `hemosph` commands take before they do their work, first and second time.

    python benchmarks/startup.py [--scene cavity] [--set numerics.dx=0.05 ...] [--ref COMMIT]

``--ref COMMIT`` measures that commit instead (checked out into a temporary git worktree and run with its own
``hemosph`` CLI module), for a before/after pair measured in one session.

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
ROOT = HERE.parent


def cli(tree: Path) -> list[str]:
    """The command line of the ``hemosph`` CLI of the checkout ``tree`` (the module moved in the layered package)."""
    module = "hemosph.app.cli" if (tree / "hemosph" / "app" / "cli.py").is_file() else "hemosph.cli"
    return [sys.executable, "-m", module]


def timed(args: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, env=env, cwd=env["PYTHONPATH"])
    wall = time.perf_counter() - t0
    if r.returncode:
        raise RuntimeError(f"{' '.join(args)} failed:\n{r.stderr[-2000:]}")
    return wall


def run_once(hemosph: list[str], scene: str, sets: list[str], out: Path, env: dict) -> float:
    """Wall time of a one-step ``hemosph run`` of ``scene``."""
    shutil.rmtree(out, ignore_errors=True)
    args = [*hemosph, "run", scene, *sum((["--set", s] for s in sets), []), "--t-end", "1e-9", "--out", str(out),
            "--no-progress"]
    return timed(args, env)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="cavity")
    ap.add_argument("--set", action="append", default=None, dest="sets")
    ap.add_argument("--ref", help="measure this commit instead of the checkout")
    a = ap.parse_args(argv)
    sets = a.sets if a.sets is not None else ["numerics.dx=0.05", "fluid.nu=0.01"]
    command = "python benchmarks/startup.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tree, ref = ROOT, commit()
        if a.ref:
            tree = Path(d) / "ref"
            subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), a.ref], cwd=ROOT, check=True)
            ref = subprocess.run(["git", "rev-parse", "--short", a.ref], capture_output=True, text=True, cwd=ROOT,
                                 check=True).stdout.strip()
        base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": ref, "cpu": cpu_name(),
                "command": command}
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(d) / "numba-cache"), "PYTHONPATH": str(tree)}
        hemosph = cli(tree)
        run_dir = Path(d) / "run"
        try:
            first = run_once(hemosph, a.scene, sets, run_dir, env)
            second = run_once(hemosph, a.scene, sets, run_dir, env)
            for what, args in (("--help", ["--help"]), ("keys", ["keys"]), ("scenes", ["scenes"]),
                               ("show", ["show", a.scene]), ("store info", ["store", "info", str(run_dir)])):
                rows.append({**base, "what": what, "wall_s": round(timed([*hemosph, *args], env), 3)})
        finally:
            if a.ref:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
        for what, wall in (("one-step run, first (cold cache)", first), ("one-step run, second (warm cache)", second)):
            rows.insert(0 if "first" in what else 1, {**base, "what": what, "wall_s": round(wall, 3)})
    write_history(OUT, FIELDS, rows)
    for r in rows:
        print(f"{r['what']}: {r['wall_s']} s")
    print(f"first / second one-step run: {first / second:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
