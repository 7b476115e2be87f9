"""Peak memory of the exports against the store's size (issue 24): flat, not proportional to the samples.

    python benchmarks/export_memory.py [--sizes 1e6,1e7] [--particles 10000] [--exports xarray,vtk]
                                       [--dir /tmp/hemosph-bench-export] [--baseline /work/main] [--keep]

For each size N it writes a synthetic store of N samples (hemosph.app.testing.write_synthetic_store, the
rotating cavity: ``--particles`` particles, every one sampled N / particles times, a flush (part) every 15
samples and a frame every 10, through the store's own Recorder like a run), then runs each export as the CLI
does (``python -m hemosph export xarray|vtk STORE --out ... --no-progress``) in a subprocess and takes its
peak resident set size from ``os.wait4``'s rusage (``ru_maxrss`` of that one child), its wall time and the
size of what it wrote.  The RSS of ``python -m hemosph --version`` (the interpreter, numpy, pyarrow and the
CLI's imports) is measured too, as the floor.  ``--baseline DIR`` also runs the export of another checkout
(e.g. main before this change, ``PYTHONPATH=DIR``) on the smallest store, for the before/after.

Writes benchmarks/results/export_memory.md (the command line, the machine, the table) and appends to
export_memory.csv; deletes the stores unless --keep.  Target: peak RSS within 2x between 10^6 and 10^7.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

from _machine import commit, cpu_name, write_history

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["date", "commit", "cpu", "cores", "load", "export", "code", "samples", "particles", "parts",
          "store_mib", "peak_rss_mib", "wall_s", "out_mib", "rc"]


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.exists() else 0


def measure(cmd: list[str], env: dict, cwd: Path = ROOT) -> tuple[int, float, float]:
    """(exit status, peak RSS MiB, wall s) of one child process (run in ``cwd``: ``python -m`` imports from
    there first)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=cwd)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.returncode != 0:
        print(f"  exit {proc.returncode}: {err[-2000:]}", file=sys.stderr)
    return proc.returncode, usage.ru_maxrss / 1024.0, wall  # ru_maxrss: KiB on Linux


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e6,1e7", help="samples per store, comma-separated")
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--exports", default="xarray,vtk")
    ap.add_argument("--dir", default="/tmp/hemosph-bench-export")
    ap.add_argument("--baseline", help="another checkout whose exports to run on the smallest store (before/after)")
    ap.add_argument("--keep", action="store_true")
    ap.add_argument("--out", default=str(RESULTS / "export_memory.md"))
    a = ap.parse_args(argv)

    from hemosph.app.testing import write_synthetic_store
    from hemosph.io.store import Store

    sizes = [int(float(s)) for s in a.sizes.split(",")]
    exports = [e.strip() for e in a.exports.split(",") if e.strip()]
    base = Path(a.dir)
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    py = sys.executable
    rows, notes = [], []
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M")
    machine = {"date": date, "commit": commit(), "cpu": cpu_name(), "cores": os.cpu_count()}

    if a.baseline:
        base_commit = subprocess.run(["git", "-C", a.baseline, "rev-parse", "--short", "HEAD"], capture_output=True,
                                     text=True).stdout.strip() or "unknown"
        notes.append(f"baseline: the exports of {a.baseline} at commit {base_commit} (before this change), on the "
                     "smallest store only (they hold every sample in memory)")
    rc, floor, _ = measure([py, "-m", "hemosph", "--version"], env)
    notes.append(f"`python -m hemosph --version` (interpreter and the CLI's imports): {floor:.0f} MiB peak RSS")
    for n in sizes:
        samples_each = max(1, n // a.particles)
        run = base / f"store-{n:.0e}".replace("+", "")
        t0 = time.perf_counter()
        write_synthetic_store(run, "cavity", n_particles=a.particles, n_samples=samples_each)
        t_write = time.perf_counter() - t0
        info = Store(run).info()["samples"]
        print(f"store {run}: {info['rows']} samples, {info['parts']} parts, {info['bytes'] / 2**20:.1f} MiB "
              f"(written in {t_write:.0f} s)", flush=True)
        jobs = [(e, "this", ROOT) for e in exports]
        if a.baseline and n == min(sizes):
            jobs += [(e, "baseline", Path(a.baseline)) for e in exports]
        for export, code, tree in jobs:
            out = base / f"{run.name}-{export}-{code}" / ("t.nc" if export == "xarray" else "vtk")
            shutil.rmtree(out.parent, ignore_errors=True)
            out.parent.mkdir(parents=True)
            cmd = [py, "-m", "hemosph", "export", export, str(run), "--out", str(out)]
            if code == "this":
                cmd.append("--no-progress")
            rc, rss, wall = measure(cmd, {**env, "PYTHONPATH": str(tree)}, tree)
            load = os.getloadavg()[0]
            row = {**machine, "load": f"{load:.1f}", "export": export, "code": code, "samples": info["rows"],
                   "particles": a.particles, "parts": info["parts"], "store_mib": f"{info['bytes'] / 2**20:.1f}",
                   "peak_rss_mib": f"{rss:.0f}", "wall_s": f"{wall:.1f}", "out_mib": f"{_size(out) / 2**20:.1f}",
                   "rc": rc}
            rows.append(row)
            print(f"  {export:6s} {code:8s} rc {rc}  peak RSS {rss:7.0f} MiB  wall {wall:6.1f} s  "
                  f"out {_size(out) / 2**20:7.1f} MiB  (load {load:.1f})", flush=True)
            shutil.rmtree(out.parent, ignore_errors=True)
        if not a.keep:
            shutil.rmtree(run, ignore_errors=True)

    flat = []
    for export in exports:
        mine = [r for r in rows if r["export"] == export and r["code"] == "this" and r["rc"] == 0]
        if len(mine) >= 2:
            lo, hi = mine[0], mine[-1]
            ratio = float(hi["peak_rss_mib"]) / float(lo["peak_rss_mib"])
            flat.append(f"`export {export}`: peak RSS {lo['peak_rss_mib']} MiB at {lo['samples']} samples, "
                        f"{hi['peak_rss_mib']} MiB at {hi['samples']}: x{ratio:.2f} for x"
                        f"{int(hi['samples']) / int(lo['samples']):.0f} samples "
                        f"({'within' if ratio <= 2 else 'NOT within'} the 2x target)")
    command = "python benchmarks/export_memory.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:]))
    lines = [
        "# Export memory against store size (issue 24)", "",
        f"`{command.strip()}` on {date} UTC, commit {machine['commit']}, {machine['cpu']}, "
        f"{machine['cores']} cores (shared: the load average is in each row), Python {sys.version.split()[0]}.", "",
        "Synthetic stores (hemosph.app.testing.write_synthetic_store, rotating cavity, every particle sampled, "
        "a part every 15 samples, a frame every 10, written through the Recorder); each export run as the CLI "
        "(`python -m hemosph export ... --no-progress`) in a subprocess, peak RSS from os.wait4 (ru_maxrss of "
        "that child).", "",
        "| export | code | samples | particles | parts | store MiB | peak RSS MiB | wall s | output MiB | load | rc |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['export']} | {r['code']} | {r['samples']} | {r['particles']} | {r['parts']} | "
                     f"{r['store_mib']} | {r['peak_rss_mib']} | {r['wall_s']} | {r['out_mib']} | {r['load']} | "
                     f"{r['rc']} |")
    lines += ["", *[f"* {x}" for x in notes + flat], ""]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines), encoding="utf-8")
    write_history(out.with_suffix(".csv"), FIELDS, rows)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
