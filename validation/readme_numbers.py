"""The README's quoted numbers, generated from the committed results they cite (issue 25 part 5).

    python validation/readme_numbers.py            # rewrite the generated passages of README.md
    python validation/readme_numbers.py --check    # exit 1, naming each passage that differs

A generated passage sits in README.md between ``<!-- numbers:NAME -->`` and ``<!-- /numbers -->``; NAME is a key
of :data:`BLOCKS`, whose function builds the passage's text from committed files only (the reports under
``validation/``, never a run).  tests/test_readme_numbers.py fails when a passage differs from what its files
give, so a report regenerated without the README (or a README edited by hand) is caught.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
REAL = ROOT / "validation" / "lv_realistic"
BEAT = ROOT / "validation" / "lv_beating"
BANDS = {"direct": (38, 4), "retained": (16, 4), "delayed": (16, 3), "residual": (30, 4)}  # Stoll et al. 2018, %


def _pct(x: float, digits: int = 3) -> str:
    return f"{100 * x:.{digits}g} %"


def _space_time(df: pd.DataFrame) -> float:
    """analysis.report.cycle_rel_rms, from the committed periodicity.csv."""
    den = float((df["rms_speed_m_s"] ** 2).sum())
    return math.sqrt(float((df["rms_diff_m_s"] ** 2).sum()) / den)


def _csvs(d: Path, *names: str) -> list[pd.DataFrame]:
    """The committed tables ``d/NAME.csv``."""
    return [pd.read_csv(d / f"{n}.csv") for n in names]


def lv_realistic_periodicity(root: Path = ROOT) -> str:
    p, c = _csvs(root / "validation" / "lv_realistic", "periodicity", "components")
    k = int(c["cycle"].max())
    return (f"The flow is not yet periodic after three cycles (the RMS velocity difference between equal phases of "
            f"cycles {k} and {k - 1}, over the whole cycle, is {_space_time(p):.2g} of the RMS speed: "
            f"{p['rms_diff_m_s'].mean():.2g} m/s on average against "
            f"{np.sqrt((p['rms_speed_m_s'] ** 2).mean()):.2g} m/s; frame by frame the ratio averages "
            f"{p['rel_rms'].mean():.2g}, up to {p['rel_rms'].max():.2g} in the slow phases), so these are pictures "
            f"of a developing flow, not of a periodic state.")


def lv_realistic_residence(root: Path = ROOT) -> str:
    w, c, km, ep, sg, eu = _csvs(root / "validation" / "lv_realistic", "washout", "components", "residence_km_cycles",
                                 "entry_phase", "stagnant", "residence_eulerian")
    ep = ep.set_index("entry phase")
    n = int(w["n"].max())
    last = w[w["n"] == n].iloc[0]
    ef = float(w["ef_of_cycle"].dropna().mean())
    k = int(c["cycle"].max())
    ck = c[c["cycle"] == k].iloc[0]
    inflow = c["inflow"].mean()
    err = float(np.max(np.abs(c["inflow"] / c["prescribed_inflow"] - 1)))
    k1 = km[km["cycle"].astype(str) == "1"].iloc[0]
    grid = sg[sg["from"].str.startswith("grid")].iloc[0]
    part = sg[sg["from"] == "particles"].iloc[0]
    e1 = eu.sort_values("grid spacing [m]").iloc[0]
    e2 = eu.sort_values("grid spacing [m]").iloc[-1]
    return (
        f"The washout's SV / V = EF = {ef:.2g} is the net stroke volume (outflow through the aortic outlet less the "
        f"backflow through it) over the volume.  The rigid chamber's blood leaves while new blood comes in, so its "
        f"well-mixed reference is that of a chamber with through-flow, exp(-n SV / V) "
        f"(`analysis.residence.well_mixed_through_flow`): it would keep {_pct(last['through_flow'])} of the first "
        f"fill after {n} cycles, the LV keeps {_pct(last['remaining'])}.  The batch formula (1 - EF)^n, "
        f"{_pct(last['well_mixed'], 2)}, is the reference of a chamber that fills and then ejects, and overstates the "
        f"gap for this one.  The mitral inflow, {inflow:.2g} m^2 per cycle, matches the prescribed one within "
        f"{_pct(err, 1)}; the blood that flows back in through the open aortic outlet ({c['backflow'].min():.1g}-"
        f"{c['backflow'].max():.2g} m^2 per cycle) is counted apart.  Cycle {k} splits into "
        f"{_pct(ck['direct_fraction'], 2)} direct flow, {_pct(ck['retained_fraction'])} retained inflow, "
        f"{_pct(ck['delayed_fraction'])} delayed ejection and {_pct(ck['residual_fraction'])} residual volume, "
        f"counted at the ends of the tracts.  The inflow of cycle 1 (after the start-up cycle) has a Kaplan-Meier "
        f"median residence time of {k1['median_s']:.2g} s, and {_pct(k1['S_T'], 2)} of it is still inside one cycle "
        f"after entry; E-wave blood stays longer than A-wave blood (medians {ep.loc['E wave', 'median_s']:.2g} and "
        f"{ep.loc['A wave', 'median_s']:.2g} s, cycles 1-{k}).  At the end of the run {_pct(grid['fraction'], 2)} of "
        f"the chamber ({grid['area']:.2g} m^2 on the age map; {_pct(part['fraction'], 2)} from the particles) holds "
        f"blood older than two cycles, in the apex.  The Eulerian residence time differs from the particles' ages by "
        f"{e1['RMS T - age, particles [s]']:.2g} s RMS on a {e1['grid spacing [m]'] * 1e3:g} mm grid "
        f"({e2['RMS T - age, particles [s]']:.2g} s on {e2['grid spacing [m]'] * 1e3:g} mm; mean age "
        f"{e1['mean age [s]']:.2g} s): {e1['RMS > 2 cells from the wall [s]']:.2g} s more than two cells from the "
        f"wall, where the front between the apex's old blood and the younger blood above it is smeared, and "
        f"{e1['RMS within 2 cells [s]']:.2g} s within them, where the gridded velocity falls to the wall's while the "
        f"particles beside it slip.")


def lv_beating_table(root: Path = ROOT) -> str:
    """The beating LV's table from validation/lv_beating/ and benchmarks/results/beating_cost.md."""
    d = root / "validation" / "lv_beating"
    led, comps, vort = _csvs(d, "ledger", "components", "vortex")
    rows = [("mass ledger", f"largest error {led['mass_ledger_max'].max():.1g} kg/m", "exact")]
    ps = d / "periodic_state.csv"
    k_per = None  # the first periodic cycle
    if ps.is_file():
        p = pd.read_csv(ps)
        hit = p[p["converged"].astype(bool)]
        last = hit.iloc[0] if len(hit) else p.iloc[-1]
        k_per = int(hit["cycle"].iloc[0]) if len(hit) else None
        verdict = (f"periodic from cycle {int(last['cycle'])}" if len(hit) else f"not periodic in {len(p)} cycles")
        rows.append(("periodic state (hemosph.run.periodic)", f"{verdict}: field difference {last['field_diff']:.2g} "
                     f"(noise floor {last['field_floor']:.2g}), kinetic energy {last['ke_change']:.2g}",
                     "every metric within max(tolerance, 2 x its noise floor)"))
    rng = led["vf_over_ac_range"]
    io = led["in_minus_out_over_stroke"].abs()
    rows += [("fluid volume / chamber area, range over each cycle", f"{100 * rng.min():.2g}-{100 * rng.max():.2g} %",
              "0.5 %" + (" (missed)" if rng.max() > 0.005 else "")),
             ("inflow - net outflow per cycle, of the stroke area",
              f"{100 * io.min():.2g}-{100 * io.max():.2g} %" + (
                  f"; {100 * io[led['cycle'] == k_per].iloc[0]:.2g} % in the periodic cycle {k_per}"
                  if k_per is not None and (led["cycle"] == k_per).any() else ""),
              "1 % once periodic" + (" (missed)" if k_per is None or io[led["cycle"] == k_per].max() > 0.01
                                    else " (met)")),
             ("largest density variation in the isovolumic phases (IVC / IVR)",
              f"{100 * led['ivc_max_drho'].max():.2g} / {100 * led['ivr_max_drho'].max():.2g} %", "reported"),
             ("E-wave peak / vortex formation time",
              f"{led['e_peak_speed'].iloc[-1]:.2g} m/s / {led['vft'].iloc[-1]:.3g}", "0.7-0.9 m/s / 3.5-5.5 (3-D)")]
    if "circulation" in vort:
        c = vort["circulation"].abs().dropna()
        rows.append(("diastolic vortex circulation", f"{c.min():.2g}-{c.max():.2g} m^2/s",
                     "0.006 +- 0.005 (Bermejo et al. 2014, 2-D Doppler)"))
    k = int(comps["cycle"].max())
    ck = comps[comps["cycle"] == k].iloc[0]
    rows.append((f"four components, beat {k}: direct / retained / delayed / residual",
                 " / ".join(f"{100 * ck[f'{c}_fraction']:.3g}" for c in BANDS) + " %",
                 " / ".join(str(v[0]) for v in BANDS.values()) + " % (Stoll et al. 2018)"))
    cost = re.search(r"\*\*([\d.]+)x\*\*", (root / "benchmarks" / "results" / "beating_cost.md").read_text())
    if cost:
        rows.append(("cost of a cycle against the rigid LV, 1 mm", f"{cost.group(1)}x",
                     "at most 1.3x (`benchmarks/results/beating_cost.md`)"))
    return "\n".join(["| quantity | lv_beating, 1 mm | target or healthy band |", "|---|---|---|",
                      *[f"| {a} | {b} | {c} |" for a, b, c in rows]])


BLOCKS = {"lv_realistic_periodicity": lv_realistic_periodicity, "lv_realistic_residence": lv_realistic_residence,
          "lv_beating_table": lv_beating_table}
#: passages that are tables: written as they are, not re-wrapped
TABLES = {"lv_beating_table"}
_BLOCK = re.compile(r"(<!-- numbers:(?P<name>[a-z_]+) -->\n)(?P<body>.*?)(\n<!-- /numbers -->)", re.S)


def _wrap(text: str, width: int = 110) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False))


def render(readme: str, root: Path = ROOT) -> tuple[str, list[str]]:
    """(the README with every generated passage rebuilt, the names of those that changed)."""
    changed: list[str] = []

    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise KeyError(f"README.md: unknown generated passage {name!r}; known: {sorted(BLOCKS)}")
        body = BLOCKS[name](root) if name in TABLES else _wrap(BLOCKS[name](root))
        if body != m.group("body"):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return _BLOCK.sub(sub, readme), changed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="only check; exit 1 when a passage differs")
    a = ap.parse_args(argv)
    text = README.read_text(encoding="utf-8")
    new, changed = render(text)
    if a.check:
        for name in changed:
            print(f"README.md: the passage numbers:{name} differs from the committed results it is built from "
                  f"(python validation/readme_numbers.py rewrites it)", file=sys.stderr)
        return 1 if changed else 0
    if changed:
        README.write_text(new, encoding="utf-8")
    print(f"README.md: {len(changed)} passage(s) rewritten: {', '.join(changed) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
