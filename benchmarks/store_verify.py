"""What checking digests costs the store's readers (issue 26): reads with and without verification.

    python benchmarks/store_verify.py [--particles 10000] [--samples 200] [--flush-every 20] [--repeat 5]
                                      [--dir /tmp/hemosph-bench-verify] [--keep]

Builds a synthetic store (hemosph.app.testing.write_synthetic_store, rotating cavity, every particle sampled,
written through the Recorder in several flushes like a real run), then times, each ``--repeat`` times
(median; the files are in the page cache throughout, so this is the CPU cost of hashing, not of the disk):

* ``samples()``: every samples row read by a fresh Store -- with verification and an empty digest cache
  (every part hashed first), with the cache warm (a part verified before in this process, unchanged on disk,
  is not hashed again), and with verification switched off (``file_problem`` stubbed out);
* ``history(id)``: one particle's rows by a fresh Store: the worst case, as the row-group-selective read
  decodes a few row groups but the first check hashes every samples part whole;
* ``verify_store``: ``hemosph store verify``'s full check (hash + full read of every part and checkpoint);
* the write side: hashing every part once, as the Recorder does after each part's fsync, against the time
  the store took to write.

Writes benchmarks/results/store_verify.md, then deletes the store unless --keep.
"""

from __future__ import annotations

import argparse
import datetime
import shutil
import statistics
import sys
import time
from pathlib import Path

from _machine import commit, cpu_name

from hemosph.app.testing import write_synthetic_store
from hemosph.io import store as store_mod
from hemosph.io.store import Store, verify_store

RESULTS = Path(__file__).resolve().parent / "results"


def median_time(fn, repeat: int, before=None) -> float:
    times = []
    for _ in range(repeat):
        if before is not None:
            before()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def cold():
    store_mod._VERIFIED.clear()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--flush-every", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--dir", default="/tmp/hemosph-bench-verify")
    ap.add_argument("--keep", action="store_true")
    ap.add_argument("--out", default=str(RESULTS / "store_verify.md"))
    a = ap.parse_args(argv)

    base = Path(a.dir)
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True)
    run = base / "run"
    t0 = time.perf_counter()
    write_synthetic_store(run, "cavity", n_particles=a.particles, n_samples=a.samples, flush_every=a.flush_every)
    t_write = time.perf_counter() - t0
    st = Store(run)
    parts = st.part_paths("samples")
    rows = int(sum(store_mod.pq.read_metadata(p).num_rows for p in parts))
    all_files = [p for t in st.manifest["parts"] for p in st._parts(t)]
    nbytes = sum(p.stat().st_size for p in parts)
    all_bytes = sum(p.stat().st_size for p in all_files)
    pid = a.particles // 2

    def samples():
        return Store(run).samples()

    def history():
        return Store(run).history([pid])

    results, spread = {}, {}
    real = store_mod.file_problem
    for name, fn in (("samples()", samples), ("history(id)", history)):
        fn()  # the footers and data in the page cache
        times = {"off": [], "cold": [], "warm": []}
        for _ in range(a.repeat):  # the three modes interleaved, so that load from others hits each alike
            store_mod.file_problem = lambda *args, **kw: None
            try:
                times["off"].append(median_time(fn, 1))
            finally:
                store_mod.file_problem = real
            times["cold"].append(median_time(fn, 1, before=cold))
            times["warm"].append(median_time(fn, 1))
        results[name] = tuple(statistics.median(times[k]) for k in ("off", "cold", "warm"))
        spread[name] = (min(times["off"]), max(times["off"]))
    t_verify = median_time(lambda: verify_store(run), max(1, a.repeat // 2))
    t_hash = median_time(lambda: [store_mod._file_digest(p) for p in all_files], a.repeat)

    def pct(x, ref):
        return f"{100 * (x - ref) / ref:+.0f} %" if ref > 0 else "-"

    lines = [
        "# Store verification cost (issue 26)",
        "",
        f"{datetime.date.today()}, commit {commit()}, {cpu_name()}; `python benchmarks/store_verify.py "
        + " ".join(sys.argv[1:] if argv is None else argv) + "`",
        "",
        f"Synthetic cavity store: {a.particles} particles x {a.samples} samples = {rows} sample rows in "
        f"{len(parts)} samples parts ({nbytes / 2**20:.1f} MiB; {all_bytes / 2**20:.1f} MiB in all "
        f"{len(all_files)} parts). Median of {a.repeat}, files in the page cache (the CPU cost of hashing, "
        "sha256 here).",
        "",
        "| read (fresh Store each time) | no verification | verified, empty digest cache | verified, cache warm |",
        "|---|---|---|---|",
    ]
    for name, (off_t, cold_t, warm_t) in results.items():
        lines.append(f"| `{name}` | {off_t * 1e3:.1f} ms | {cold_t * 1e3:.1f} ms ({pct(cold_t, off_t)}) | "
                     f"{warm_t * 1e3:.1f} ms ({pct(warm_t, off_t)}) |")
    lines += [
        "",
        "* Spread of the unverified timings over the repeats (the machine's noise): "
        + ", ".join(f"`{n}` {lo * 1e3:.0f}-{hi * 1e3:.0f} ms" for n, (lo, hi) in spread.items())
        + "; a warm cache costs one stat per part, so warm and unverified differ by noise only.",
        f"* `hemosph store verify` (hash and full read of every part and checkpoint): {t_verify:.2f} s.",
        f"* Hashing every part once ({all_bytes / 2**20:.1f} MiB): {t_hash * 1e3:.0f} ms "
        f"({all_bytes / 2**20 / t_hash:.0f} MiB/s); the Recorder does this once per part after its fsync, "
        f"against {t_write:.1f} s to write the store ({100 * t_hash / t_write:.1f} % of it).",
        "* The digest cache is per process, keyed on path, size, mtime, inode and ctime: the first reader of "
        "a part pays the hash, later Stores in that process do not; `store verify` always hashes.",
        "",
    ]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))
    if not a.keep:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
