"""Reading one tracked particle's history from a large store: row-group statistics vs a full read.

    python benchmarks/store_history.py [--particles 20000] [--samples 500] [--flush-every 100]
                                       [--repeat 7] [--dir /tmp/hemosph-bench-store] [--keep]

Builds a synthetic store (hemosph.app.testing.write_synthetic_store, rotating cavity: every particle sampled
every 10 steps, all sample columns of the solver's schema, noisy doubles) written through the Recorder in
several flushes like a real run, so each samples part holds every particle over a window of steps.  Then
times, for randomly chosen particle ids:

* ``history``: ``open_store(run).history(id)`` -- a fresh Store each time (manifest + part footers read),
  only the row groups whose id min/max statistics can hold the id decoded;
* ``history (warm Store)``: the same Store object again (footers cached);
* ``samples(filters)``: ``Store.samples(filters=[("id", "==", id)])`` -- the pyarrow dataset's own pushdown;
* ``full read``: every samples part read whole with pandas, concatenated, then filtered on id;
* ``compact`` (once) and ``history`` on the compacted copy (samples sorted by id into bounded parts).

Writes benchmarks/results/store_history.csv (one row per method, appended with date and commit) and
benchmarks/results/store_history.md (the latest run), then deletes the store unless --keep.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import os
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _machine import commit, cpu_name

from hemosph.app.testing import write_synthetic_store
from hemosph.io.store import compact, open_store

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["date", "commit", "cpu", "method", "particles", "samples_per_particle", "rows", "parts", "row_groups",
          "bytes", "bytes_per_row", "row_groups_read", "rows_read", "time_s", "speedup_vs_full"]


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def fresh_history(run, i):
    """A new Store (manifest + footers) and one particle's history: (store, history)."""
    store = open_store(run)
    return store, store.history(i)


def full_read(store, i):
    df = pd.concat([pd.read_parquet(p) for p in store.part_paths("samples")], ignore_index=True)
    return df[df["id"] == i]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--particles", type=int, default=20_000)
    ap.add_argument("--samples", type=int, default=500, help="samples per particle")
    ap.add_argument("--flush-every", type=int, default=100, help="samples between Recorder flushes")
    ap.add_argument("--repeat", type=int, default=7, help="ids timed per method (full read: 2)")
    ap.add_argument("--dir", default="/tmp/hemosph-bench-store", help="where the store is built (deleted after)")
    ap.add_argument("--keep", action="store_true", help="keep the store")
    a = ap.parse_args(argv)

    base = Path(a.dir)
    if base.exists():
        shutil.rmtree(base)
    run = base / "run"
    t_build, _ = timed(lambda: write_synthetic_store(run, "cavity", n_particles=a.particles, n_samples=a.samples,
                                                     frame_every=100, flush_every=a.flush_every))
    st = open_store(run)
    info = st.info()["samples"]
    rng = np.random.default_rng(1)
    ids = rng.choice(np.arange(a.particles) + 1000, size=a.repeat, replace=False)
    print(f"built {info['rows']:,} sample rows in {info['parts']} parts / {info['row_groups']} row groups, "
          f"{info['bytes'] / 2**20:.1f} MiB ({info['bytes'] / info['rows']:.1f} B/row) in {t_build:.1f} s")

    rows = []

    def record(method, store, times, read=None):
        inf = store.info()["samples"]
        rows.append({"method": method, "rows": inf["rows"], "parts": inf["parts"], "row_groups": inf["row_groups"],
                     "bytes": inf["bytes"], "bytes_per_row": round(inf["bytes"] / inf["rows"], 2),
                     "row_groups_read": "" if read is None else read["row_groups_read"],
                     "rows_read": "" if read is None else read["rows_read"],
                     "time_s": statistics.median(times)})
        print(f"  {method:<28} {statistics.median(times) * 1e3:10.1f} ms"
              + ("" if read is None else f"   row groups read {read['row_groups_read']}/{inf['row_groups']}, "
                 f"rows decoded {read['rows_read']:,}"))

    ref = {}
    times, last = [], None
    for i in ids:
        t, (s, h) = timed(lambda i=i: fresh_history(run, int(i)))
        times.append(t)
        ref[int(i)] = h
        last = s.last_read
        assert len(h) == a.samples
    record("history", st, times, last)

    times = []
    for i in ids:
        t, _ = timed(lambda i=i: st.history(int(i)))
        times.append(t)
    record("history (warm Store)", st, times, st.last_read)

    times = []
    for i in ids:
        t, df = timed(lambda i=i: st.samples(filters=[("id", "==", int(i))]))
        times.append(t)
        assert len(df) == a.samples
    record("samples(filters) pyarrow", st, times)

    times = []
    for i in ids[:2]:
        t, df = timed(lambda i=i: full_read(st, int(i)))
        times.append(t)
        h = ref[int(i)].reset_index()
        np.testing.assert_array_equal(df.sort_values("step")["tau"].to_numpy(), h["tau"].to_numpy())
        del df
    record("full read + filter (pandas)", st, times, {"row_groups_read": info["row_groups"],
                                                       "rows_read": info["rows"]})

    t_compact, out = timed(lambda: compact(run, base / "run-compact"))
    cst = open_store(out)
    cinfo = cst.info()["samples"]
    rows.append({"method": "compact()", "rows": cinfo["rows"], "parts": cinfo["parts"],
                 "row_groups": cinfo["row_groups"], "bytes": cinfo["bytes"],
                 "bytes_per_row": round(cinfo["bytes"] / cinfo["rows"], 2), "row_groups_read": "", "rows_read": "",
                 "time_s": t_compact})
    print(f"  {'compact()':<28} {t_compact * 1e3:10.1f} ms")
    times = []
    for i in ids:
        t, (s, h) = timed(lambda i=i: fresh_history(out, int(i)))
        times.append(t)
        pd.testing.assert_frame_equal(h, ref[int(i)])
        last = s.last_read
    record("history after compact", cst, times, last)

    full = next(r["time_s"] for r in rows if r["method"].startswith("full read"))
    stamp = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
             "particles": a.particles, "samples_per_particle": a.samples}
    for r in rows:
        r.update(stamp)
        r["speedup_vs_full"] = "" if r["method"] == "compact()" else round(full / r["time_s"], 1)
        r["time_s"] = round(r["time_s"], 5)

    RESULTS.mkdir(exist_ok=True)
    csv_path = RESULTS / "store_history.csv"
    new = not csv_path.exists()
    with open(csv_path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        if new:
            w.writeheader()
        w.writerows(rows)

    cmd = "python benchmarks/store_history.py " + " ".join(argv if argv is not None else sys.argv[1:])
    md = [f"# Store history benchmark ({stamp['date']}, commit {stamp['commit']})", "",
          f"Command: `{cmd.strip()}`", "",
          f"Machine: {stamp['cpu']}, {len(os.sched_getaffinity(0))} cores (shared with other jobs: "
          "timings are medians and only indicative).", "",
          f"Store: {a.particles:,} particles x {a.samples} samples = {info['rows']:,} sample rows, 16 columns, "
          f"written by the Recorder in {info['parts']} flushes (parts) of {info['row_groups']} row groups in all; "
          f"samples {info['bytes'] / 2**20:.1f} MiB on disk = {info['bytes'] / info['rows']:.1f} bytes per sample "
          f"row (zstd Parquet); built in {t_build:.1f} s.", "",
          "| method | parts | row groups read / total | rows decoded | time (median) | speed-up vs full read |",
          "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        rg = f"{r['row_groups_read']} / {r['row_groups']}" if r["row_groups_read"] != "" else f"- / {r['row_groups']}"
        rr = f"{r['rows_read']:,}" if r["rows_read"] != "" else "-"
        tm = f"{r['time_s'] * 1e3:.1f} ms" if r["time_s"] < 10 else f"{r['time_s']:.1f} s"
        md.append(f"| {r['method']} | {r['parts']} | {rg} | {rr} | {tm} | {r['speedup_vs_full'] or '-'} |")
    md += ["", "`history` opens a fresh Store per call (manifest and part footers read each time); "
           "`history (warm Store)` reuses one Store (footers cached). `full read` reads every samples part whole "
           "with pandas and filters on id. `history after compact` reads the copy written by `compact()` "
           "(samples sorted by id into parts of at most 2,000,000 rows). The store was deleted afterwards.", ""]
    (RESULTS / "store_history.md").write_text("\n".join(md))
    print("\n".join(md))
    if not a.keep:
        shutil.rmtree(base)
    return 0


if __name__ == "__main__":
    sys.exit(main())
