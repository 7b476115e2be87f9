"""A/B throughput: this checkout against a reference commit, measured side by side in one run.

    python benchmarks/ab_throughput.py --ref 389d5f4 [--dx 80] [--steps 600] [--threads 1 2] [--rounds 3]
                                       [--formulation scene]

The reference commit is checked out into a temporary git worktree.  Each round runs, for each thread count,
one subprocess per tree (the reference first in odd rounds, this checkout first in even ones, so a drift of
the machine's speed does not favour either), and each subprocess calls its own tree's
``benchmarks/throughput.py::measure`` (the cavity at 1/dx with the scene's default numerics unless
``--formulation`` says otherwise; 20 warm-up steps, compile time excluded).  The ratio new / reference of
the time per step is reported per round and as the median over the rounds; rows go to
benchmarks/results/ab_throughput.csv with the command line.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _machine import commit, cpu_name, write_history

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "ab_throughput.csv"
FIELDS = ["date", "cpu", "command", "ref", "new", "threads", "round", "dx", "formulation", "ms_ref", "ms_new",
          "ratio_new_over_ref"]
DRIVER = """
import json, sys
sys.path.insert(0, {bench!r})
import throughput
from hemosph import Simulation  # noqa: F401  (the public name, present in every version)
row = throughput.measure({ndx}, {steps}, formulation={formulation!r})
print("RESULT " + json.dumps(row))
"""


def run_tree(tree: Path, threads: int, ndx: int, steps: int, formulation: str) -> float:
    """ms per step of ``tree``'s throughput.measure in a fresh process with ``threads`` threads."""
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_NUM_THREADS": str(threads),
           "NUMBA_CACHE_DIR": str(tree / ".numba-cache-ab")}
    code = DRIVER.format(bench=str(tree / "benchmarks"), ndx=ndx, steps=steps, formulation=formulation)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tree)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode or not line:
        raise RuntimeError(f"benchmark in {tree} failed:\n{r.stderr[-3000:]}")
    return float(json.loads(line[-1][7:])["ms_per_step"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", required=True, help="the reference commit (e.g. the commit before a change)")
    ap.add_argument("--dx", type=int, default=80, help="1/dx of the cavity")
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--formulation", default="scene")
    a = ap.parse_args(argv)
    command = "python benchmarks/ab_throughput.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    ref = subprocess.run(["git", "rev-parse", "--short", a.ref], capture_output=True, text=True, cwd=ROOT,
                         check=True).stdout.strip()
    new = commit()
    with tempfile.TemporaryDirectory() as d:
        ref_tree = Path(d) / "ref"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(ref_tree), ref], cwd=ROOT, check=True)
        try:
            rows, ratios = [], {t: [] for t in a.threads}
            base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "cpu": cpu_name(),
                    "command": command, "ref": ref, "new": new, "dx": f"1/{a.dx}", "formulation": a.formulation}
            for rnd in range(1, a.rounds + 1):
                for t in a.threads:
                    order = [("ref", ref_tree), ("new", ROOT)]
                    if rnd % 2 == 0:
                        order.reverse()
                    ms = {name: run_tree(tree, t, a.dx, a.steps, a.formulation) for name, tree in order}
                    ratio = ms["new"] / ms["ref"]
                    ratios[t].append(ratio)
                    row = {**base, "threads": t, "round": rnd, "ms_ref": ms["ref"], "ms_new": ms["new"],
                           "ratio_new_over_ref": round(ratio, 4)}
                    rows.append(row)
                    print(f"round {rnd}, {t} thread(s): ref {ms['ref']:.3f} ms/step, new {ms['new']:.3f} ms/step, "
                          f"new/ref {ratio:.3f}", flush=True)
            write_history(OUT, FIELDS, rows)
            for t in a.threads:
                print(f"{t} thread(s): median new/ref {statistics.median(ratios[t]):.3f} over {a.rounds} rounds")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(ref_tree)], cwd=ROOT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
