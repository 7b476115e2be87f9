"""The packed (vector) instructions of the compiled pair loops: the pair-once loop (``numerics.pair_loop =
"symmetric"``) and its chunked form (``"simd"``, hemosph.physics.rates_simd), from numba's ``inspect_asm``.

    python benchmarks/simd_asm.py [--out benchmarks/results/simd_asm.md]

For each loop and each of the cavity's two rates variants (the predictor's Adami + Molteni, the corrector's with
the shifting sums) it counts, in the whole compiled function and in its hot loop, the packed floating-point
instructions on zmm (AVX-512, 8 doubles) and ymm (AVX, 4) registers (FMA, multiply, add/subtract, divide, square
root, gathers) and their scalar counterparts (``sd``).  The hot loop is the innermost loop (the shortest stretch
of code from a label to a backward jump to it) that holds the loop's first square root: the vector loop's
``vsqrtpd``, the scalar pair loop's ``vsqrtsd``.  Numba shows no assembly for code loaded from its cache, so the
variants are compiled afresh into a temporary cache directory (about a minute).  numba compiles for the host
CPU: the counts are those of this machine's instruction set.
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import sys
import tempfile
from pathlib import Path

_TMP = tempfile.mkdtemp(prefix="hemosph-simd-asm-")
os.environ["NUMBA_CACHE_DIR"] = _TMP  # before numba is imported: a fresh compile that inspect_asm can show
os.environ.pop("HEMOSPH_CACHE_DIR", None)

import numba  # noqa: E402
import numpy as np  # noqa: E402
from _machine import commit, cpu_name  # noqa: E402

import hemosph  # noqa: E402
from hemosph.physics import neighbors  # noqa: E402
from hemosph.physics.rates import make_rates  # noqa: E402
from hemosph.physics.rates_args import RatesConstants, pack  # noqa: E402
from hemosph.physics.rates_symmetric import WORK_COLUMNS, n_blocks  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "simd_asm.md"
CLASSES = [  # (column, regex of the mnemonic and its first register operand)
    ("FMA zmm", r"vf(?:n?m(?:add|sub))\w*pd\s+[^,]*%zmm"),
    ("FMA ymm", r"vf(?:n?m(?:add|sub))\w*pd\s+[^,]*%ymm"),
    ("mul/add/sub zmm", r"v(?:mul|add|sub)pd\s+[^,]*%zmm"),
    ("div zmm", r"vdivpd\s+[^,]*%zmm"),
    ("sqrt zmm", r"vsqrtpd\s+[^,]*%zmm"),
    ("gather", r"vgather\w+"),
    ("FMA sd", r"vf(?:n?m(?:add|sub))\w*sd\b"),
    ("mul/add/sub sd", r"v(?:mul|add|sub)sd\b"),
    ("div sd", r"vdivsd\b"),
    ("sqrt sd", r"vsqrtsd\b"),
]
VARIANTS = {"predictor (adami, molteni)": dict(shifting=False), "corrector (+ shifting sums)": dict(shifting=True)}


def _instructions(lines):
    return [ln.strip() for ln in lines if ln.startswith("\t") and not ln.strip().startswith((".", "#"))]


def hot_loop(asm: str, first: str) -> list[str]:
    """The lines of the innermost loop holding the first instruction matching ``first``."""
    lines = asm.splitlines()
    labels = {ln.split(":")[0]: k for k, ln in enumerate(lines) if re.match(r"^\.LBB\w+:", ln)}
    at = next(k for k, ln in enumerate(lines) if re.search(first, ln))
    best = None
    for k, ln in enumerate(lines):
        m = re.match(r"^\s+j\w+\s+(\.LBB\w+)", ln)
        if m and m.group(1) in labels and labels[m.group(1)] <= at <= k:
            span = (labels[m.group(1)], k)
            if best is None or span[1] - span[0] < best[1] - best[0]:
                best = span
    return lines[best[0]:best[1] + 1]


def counts(lines) -> dict:
    ins = _instructions(lines)
    row = {name: sum(1 for i in ins if re.match(rx, i)) for name, rx in CLASSES}
    row["instructions"] = len(ins)
    return row


def compile_all():
    """Compile both loops for both variants on a tiny cavity (fresh, into the temporary cache)."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05})
    sim = hemosph.Simulation(scene)
    P = sim.P
    nl = neighbors.build("cell_list", P.x, P.y, sim.support + sim.skin)
    k = RatesConstants(sim.h, sim.nu, sim.c, sim.rho0)
    out = {}
    for vname, kw in VARIANTS.items():
        for pairing in ("symmetric", "simd"):
            fn = make_rates("quartic", "adami", "molteni", periodic=False, pairing=pairing, **kw)
            nl2 = neighbors.halve(neighbors.NeighborList(nl.offset, nl.index, nl.radius, nl.method), n_blocks(P.n),
                                  P.kind if pairing == "simd" else None)
            args = pack(P, nl2, k, (0.0, 0.0), np.zeros(P.n), np.zeros(P.n), np.zeros(P.n),
                        last_shift=np.zeros((2, P.n)), shift_sums=np.zeros((5, P.n)), half=True)
            extra = (np.empty((P.n, WORK_COLUMNS)),) + ((nl2.half_split,) if pairing == "simd" else ())
            fn(*args, *extra)
            out[(vname, pairing)] = fn.inspect_asm(fn.signatures[0])
    return out


def table(asms) -> str:
    cols = ["instructions"] + [c for c, _ in CLASSES]
    head = "| variant | loop | where | " + " | ".join(cols) + " |\n|" + "---|" * (3 + len(cols)) + "\n"
    rows = []
    for (vname, pairing), asm in asms.items():
        first = r"vsqrtpd\s+[^,]*%zmm" if pairing == "simd" else r"vsqrtsd"
        for where, lines in (("whole function", asm.splitlines()), ("hot loop", hot_loop(asm, first))):
            c = counts(lines)
            rows.append(f"| {vname} | {pairing} | {where} | " + " | ".join(str(c[k]) for k in cols) + " |")
    return head + "\n".join(rows) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    asms = compile_all()
    text = table(asms)
    print(text)
    date = datetime.datetime.now().isoformat(timespec="seconds")
    flags = sorted(f for f in Path("/proc/cpuinfo").read_text().split() if f.startswith(("avx", "fma")))
    doc = (f"# Packed instructions of the pair loops\n\n"
           f"`python benchmarks/simd_asm.py` ({date}, commit {commit()}, {cpu_name()}, "
           f"{' '.join(sorted(set(flags)))}; numba {numba.__version__}, "
           f"Python {sys.version.split()[0]}).  Counts of instructions in the assembly numba generates "
           f"(`inspect_asm`) for the cavity's two rates variants; the hot loop is the innermost loop that holds "
           f"the first square root (see the script's docstring).  In the simd loop one pass of the hot loop "
           f"evaluates 8 pairs per `vsqrtpd` on zmm (LLVM unrolls the predictor's loop twice: 16 pairs a pass); "
           f"in the pair-once loop one pass is one list entry.\n\n" + text)
    a.out.write_text(doc + NOTES)
    print(f"written to {a.out}")


NOTES = """
Reading (the corrector; the loops' sizes from the assembly by hand): the pair-once loop (`symmetric`) has no
packed floating-point instruction at all: every pair is one lane (`sd`), about 100 instructions a list entry
in its hot loop.  The simd loop's hot loop is the chunk's pair terms on zmm registers, without a scalar
floating-point instruction: 143 instructions for 8 pairs (18 a pair), its square root and division packed (in
the predictor the second `vdivpd` a `vsqrtpd` is the artificial viscosity's, skipped at alpha = 0).  What stays
scalar is the data movement around it: the gather of j's ten quantities into the chunk buffer (60 instructions
for two pairs, unrolled: 30 a pair) and the scatter of j's eight terms into j's accumulator row with i's nine
sums (42 a pair), indexed loads and stores that LLVM does not vectorise (the stores may alias the indexed
loads); so a common pair costs about 90 instructions instead of about 100.  The pairs with a wall, ghost or
buffer particle or across two blocks run the pair-once loop's own scalar code (about 200 instructions a
pass).  The packed gathers and scatters in the whole function are the per-call packing of the block's
particles into rows (ten quantities a particle), outside the pair loop.  An earlier version tested each
common pair's kind in the loop; LLVM vectorised that test into byte gathers built of inserts, slower than the
vector loop saved: the split now carries the kinds it was made with, compared once a particle.
"""


if __name__ == "__main__":
    main()
