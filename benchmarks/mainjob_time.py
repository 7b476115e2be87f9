"""How long `make run` takes: the main job end to end, timed.

    python benchmarks/mainjob_time.py [--threads 2] [--out DIR]
    python benchmarks/mainjob_time.py --clean-clone [--threads 2]

``--clean-clone``: what a newcomer's first `make run` costs.  The checkout is cloned into a temporary folder,
``make install`` is timed there (the virtual environment and the pip install), then ``make run`` (numba's cache
empty: the first run compiles), and both are written to the results file.  Without it:

runs the main job (``python -m hemosph.app.mainjob``: the beating LV at 1 mm, every particle tracked, until its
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

from _machine import commit, cpu_name, write_result

RES = Path(__file__).resolve().parent / "results"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="NUMBA_NUM_THREADS of the main job")
    ap.add_argument("--out", help="where the main job writes (default: a temporary folder, removed after)")
    ap.add_argument("--clean-clone", action="store_true", help="time make install and make run in a fresh clone")
    a = ap.parse_args(argv)
    env = {**os.environ, "NUMBA_NUM_THREADS": str(a.threads)}
    if a.clean_clone:
        return clean_clone(a, env)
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
    write_result(RES / "mainjob_time.md", lines)


def clean_clone(a, env) -> None:
    """make install, then make run, in a fresh clone of this checkout (see the module docstring)."""
    root = Path(__file__).resolve().parent.parent
    tmp = Path(tempfile.mkdtemp(prefix="hemosph-clone-"))
    env = {k: v for k, v in env.items() if k not in ("NUMBA_CACHE_DIR", "VIRTUAL_ENV", "PYTHONPATH")}
    try:
        subprocess.run(["git", "clone", "-q", str(root), str(tmp / "check")], check=True)
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        subprocess.run(["make", "install"], cwd=tmp / "check", env=env, check=True, capture_output=True)
        t_install = time.perf_counter() - t0
        t1 = time.perf_counter()
        p = subprocess.run(["make", "run"], cwd=tmp / "check", env=env, check=True, capture_output=True, text=True)
        t_run = time.perf_counter() - t1
        load1 = os.getloadavg()
        log = (tmp / "check" / "runs" / "main" / "lv_beating" / "run.log").read_text()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    solver = float(re.search(r"in ([\d.]+) s wall \(first step", log).group(1))
    compiling = re.search(r"first step, compiling: ([\d.]+) s", log)
    cycles = re.search(r"run: (\d+) steps, (\d+) cycles", p.stdout)
    periodic = re.search(r"periodic state: (.*)", p.stdout).group(1)
    lines = [f"# make run from a clean clone ({datetime.datetime.now().isoformat(timespec='seconds')}, commit "
             f"{commit()})", "",
             f"Command: `python benchmarks/mainjob_time.py --clean-clone --threads {a.threads}`", "",
             f"Machine: {cpu_name()}, {os.cpu_count()} cores, NUMBA_NUM_THREADS = {a.threads}; load average "
             f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (other jobs on the machine count).", "",
             "| step | wall |", "|---|---|",
             f"| `make install` (python -m venv, pip install -e '.[dev]') | {t_install:.0f} s |",
             f"| `make run`: the main job (lv_beating, 1 mm, {cycles.group(2)} cycles after the settling, periodic "
             f"state: {periodic}; {int(cycles.group(1)):,} steps) and its report | {t_run:.0f} s |",
             f"| of which the solver (run log; its first step compiles: "
             f"{compiling.group(1) if compiling else '?'} s) | {solver:.0f} s |",
             f"| **first `make run`, install included** | **{t_install + t_run:.0f} s** "
             f"({(t_install + t_run) / 60:.1f} min) |", "",
             "pip took its wheels from this machine's pip cache; on a machine that downloads them the install takes "
             "longer."]
    write_result(RES / "mainjob_time.md", lines)


if __name__ == "__main__":
    main()
