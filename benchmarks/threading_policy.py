"""Two threads on a shared machine: the OpenMP wait policy against a competing process, side by side.

    python benchmarks/threading_policy.py [--dx 80] [--steps 1000] [--rounds 3] [--load 0 1]
                                          [--configs default ACTIVE PASSIVE spin10000]

numba's ``omp`` threading layer (GNU libgomp) makes a thread that waits for work spin before it sleeps
(``OMP_WAIT_POLICY`` unset: GOMP_SPINCOUNT = 300,000 iterations; ``ACTIVE``: spin for ever; ``PASSIVE``:
sleep at once).  On a machine whose cores are all busy, a spinning worker takes the core the other worker or
another program needs, and every parallel region of a step then waits for a thread that is not running.
Each config runs :func:`throughput.measure` (the cavity at 1/dx, the scene's default numerics, 2 threads,
``--steps`` steps from t = 0.25 L/U, a developed flow) in a fresh process with that environment, the
configs in a rotating order every round; ``--load N`` runs N busy-loop processes (pure Python, one core each)
beside it for the whole measurement, the contention a shared workstation or CI runner gives.  ``spinN`` is
``GOMP_SPINCOUNT=N`` with the policy unset.  Rows go to ``benchmarks/results/threading_policy.csv`` with the
command line.
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing as mp
import os
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _machine import commit, cpu_name, write_history

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "threading_policy.csv"
FIELDS = ["date", "commit", "cpu", "command", "load", "config", "round", "threads", "ms_per_step", "ms_rates"]
DRIVER = """
import json, sys
sys.path.insert(0, {bench!r})
import throughput
r = throughput.measure({ndx}, {steps}, formulation="scene", start_t=0.25)
print("RESULT " + json.dumps(r))
"""


def _env(config: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    env.update(PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="2", NUMBA_THREADING_LAYER="omp")
    if config in ("ACTIVE", "PASSIVE"):
        env["OMP_WAIT_POLICY"] = config
    elif config.startswith("spin"):
        env["GOMP_SPINCOUNT"] = config[4:]
    elif config != "default":
        raise ValueError(f"unknown config {config!r}")
    return env


def _busy(stop) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(100000):
            x += 1


def run(config: str, ndx: int, steps: int) -> dict:
    code = DRIVER.format(bench=str(HERE), ndx=ndx, steps=steps)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(config), cwd=ROOT)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode or not line:
        raise RuntimeError(f"{config} failed:\n{r.stderr[-3000:]}")
    return json.loads(line[-1][7:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, default=80)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--load", type=int, nargs="+", default=[0, 1], help="busy processes beside the run")
    ap.add_argument("--configs", nargs="+", default=["default", "ACTIVE", "PASSIVE", "spin10000"])
    a = ap.parse_args(argv)
    command = "python benchmarks/threading_policy.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
            "command": command, "threads": 2}
    summary = {}
    for load in a.load:
        stop = mp.Event()
        hogs = [mp.Process(target=_busy, args=(stop,), daemon=True) for _ in range(load)]
        for h in hogs:
            h.start()
        time.sleep(0.5 if load else 0.0)
        try:
            for rnd in range(1, a.rounds + 1):
                k = (rnd - 1) % len(a.configs)
                for cfg in a.configs[k:] + a.configs[:k]:
                    r = run(cfg, a.dx, a.steps)
                    summary.setdefault((load, cfg), []).append(r["ms_per_step"])
                    write_history(OUT, FIELDS, [{**base, "load": load, "config": cfg, "round": rnd,
                                                 "ms_per_step": r["ms_per_step"], "ms_rates": r["t_rates"]}])
                    print(f"load {load}, round {rnd}, {cfg:>10}: {r['ms_per_step']:.3f} ms/step "
                          f"(rates {r['t_rates']:.3f})", flush=True)
        finally:
            stop.set()
            for h in hogs:
                h.join(5)
    print(f"\nmedian ms/step (2 threads, cavity 1/{a.dx}, developed flow):")
    for (load, cfg), v in summary.items():
        print(f"  load {load}, {cfg:>10}: {statistics.median(v):.3f}  (rounds: {' '.join(f'{x:.2f}' for x in v)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
