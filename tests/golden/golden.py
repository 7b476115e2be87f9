"""Golden stores: short runs of every built-in scene, reduced to one digest per stored column.

The digests in ``hashes.json`` were written by ``python tests/golden/golden.py --write`` before the
architecture change of issue 20; ``tests/test_golden_stores.py`` reruns the same runs and asks for the
same digests, so a refactor that moves one bit of any stored number fails.  A column that a later
change adds is allowed (it is not in the file); a column that is in the file must match exactly.
Columns that hold wall-clock time (``wall_s``) are not results and are left out.

The one deliberate update since: tau took the traceless strain rate (issue 25), which changed the digests of
the shear columns (tau, sacc, dose, final_sacc, final_dose) and of nothing else; those five were rewritten, every
other digest is the original.

Run it as a script to print (or, with ``--write``, replace) the digests.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

HERE = Path(__file__).resolve().parent
HASHES = HERE / "hashes.json"

# one short run per built-in scene: coarse spacing, every particle tracked, every step recorded
RECORD_EVERY = {"output.frame_interval": 1e-9, "output.globals_interval": 1e-9, "tracking.interval": 1e-9,
                "tracking.select": "all", "run.max_steps": 12, "output.progress": False}
RUNS = {
    "cavity": {"numerics.dx": 0.1, "fluid.nu": 0.01},
    "channel": {"numerics.dx": 0.00005},
    "duct": {"numerics.dx": 0.0002},
    "lv_simplified": {"numerics.dx": 0.0025},
    "lv_realistic": {"numerics.dx": 0.0025},
}
TABLES = ("frames", "samples", "particles", "events", "globals")
SORT = {"frames": ("step", "id"), "samples": ("id", "step"), "particles": ("id",), "events": ("id", "t", "kind"),
        "globals": ("step",)}
SKIP = {"wall_s"}


def column_digest(values) -> str:
    """sha256 of a column: the raw bytes of a numeric column, the UTF-8 text of any other."""
    arr = np.asarray(values)
    if arr.dtype.kind in "biuf":
        return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()
    return hashlib.sha256("\x1f".join(map(str, arr.tolist())).encode()).hexdigest()


def store_digests(run: Path) -> dict[str, dict[str, str]]:
    """Per table, per column, the digest of every committed row, sorted by the table's key."""
    out: dict[str, dict[str, str]] = {}
    for table in TABLES:
        parts = sorted((run / table).glob("part-*.parquet"))
        if not parts:
            out[table] = {}
            continue
        df = pq.read_table(parts).to_pandas()
        keys = [k for k in SORT[table] if k in df.columns]
        df = df.sort_values(keys, kind="stable").reset_index(drop=True)
        out[table] = {c: column_digest(df[c].to_numpy()) for c in df.columns if c not in SKIP}
        out[table]["_rows"] = str(len(df))
    return out


def run_all(workdir: Path, names=None) -> dict[str, dict]:
    """Run each golden scene into ``workdir / name`` and return its digests."""
    import hemosph

    result = {}
    for name in names or RUNS:
        scene = hemosph.load_scene(name, {**RECORD_EVERY, **RUNS[name]})
        out = workdir / name
        hemosph.simulate(scene, out=out, t_end=10.0, progress=False)
        result[name] = store_digests(out)
    return result


def main(argv=None) -> int:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="replace hashes.json with this build's digests")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        digests = run_all(Path(d))
    text = json.dumps(digests, indent=1, sort_keys=True) + "\n"
    if args.write:
        HASHES.write_text(text, encoding="utf-8")
        print(f"wrote {HASHES}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
