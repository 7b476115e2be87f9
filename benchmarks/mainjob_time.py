"""How long `make run` takes: the main job end to end, timed.

    python benchmarks/mainjob_time.py [--threads 2] [--out DIR]

Runs the main job (``python -m hemosph.app.mainjob``: the beating LV at 1 mm, every particle tracked, until its
flow is periodic, then the report) in a subprocess into ``--out`` (default a temporary folder, removed after),
with the compiled loops already in numba's cache (a short warm-up run first, as a second ``make run`` finds
them), and measures its wall time, the solver's share (the run log's end summary) and the report's, the cycles
it ran and the periodic cycle.  The load average at the start and the end says how quiet the machine was.

Writes benchmarks/results/mainjob_time.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import commit, cpu_name

RES = Path(__file__).resolve().parent / "results"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="NUMBA_NUM_THREADS of the main job")
    ap.add_argument("--out", help="where the main job writes (default: a temporary folder, removed after)")
    a = ap.parse_args(argv)
    env = {**os.environ, "NUMBA_NUM_THREADS": str(a.threads)}
    tmp = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="hemosph-mainjob-"))
    try:
        warm = [sys.executable, "-m", "hemosph", "run", "lv_beating", "--t-end", "0.002", "--out", str(tmp / "warm"),
                "--no-progress"]
        subprocess.run(warm, check=True, env=env, capture_output=True)  # fills numba's cache, as make run's first
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "hemosph.app.mainjob", "--out", str(tmp / "main")], env=env,
                           check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()
        log = (tmp / "main" / "lv_beating" / "run.log").read_text()
    finally:
        if not a.out:
            shutil.rmtree(tmp, ignore_errors=True)
    out = p.stdout
    solver = float(re.search(r"in ([\d.]+) s wall \(first step", log).group(1))
    cycles = re.search(r"run: (\d+) steps, (\d+) cycles", out)
    periodic = re.search(r"periodic state: (.*)", out).group(1)
    lines = [f"# Main job time ({datetime.datetime.now().isoformat(timespec='seconds')}, commit {commit()})", "",
             f"Command: `python benchmarks/mainjob_time.py --threads {a.threads}`", "",
             f"Machine: {cpu_name()}, {os.cpu_count()} cores, NUMBA_NUM_THREADS = {a.threads}; load average "
             f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (other jobs on the machine count).", "",
             "| quantity | value |", "|---|---|",
             "| main job | `python -m hemosph.app.mainjob` (what `make run` runs after its install): lv_beating, "
             "dx = 1 mm, every fluid particle tracked every 0.01 s, until periodic (3-10 cycles), then the report |",
             f"| steps, cycles | {int(cycles.group(1)):,} steps, {cycles.group(2)} cycles after the settling; periodic "
             f"state: {periodic} |",
             f"| solver (run log) | {solver:.0f} s |",
             f"| report and the rest | {wall - solver:.0f} s |",
             f"| **main job, end to end** | **{wall:.0f} s** ({wall / 60:.1f} min; the issue's bound: 15 min) |"]
    RES.mkdir(parents=True, exist_ok=True)
    (RES / "mainjob_time.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
